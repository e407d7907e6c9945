"""Model objects: exosystem, agents, digraphs and problems."""

from .graphs import Digraph
from .problems import CORP
from .systems import Agent, Exosystem

__all__ = ["Agent", "CORP", "Digraph", "Exosystem"]
