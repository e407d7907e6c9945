"""Problem objects (frozen dataclasses).

:class:`CORP` is the cooperative output regulation problem of Chapter 2:
leader (2.2), agents (2.1) and a static digraph with the leader as node 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import DimensionError, InputValueError
from .graphs import Digraph
from .systems import Agent, Exosystem

__all__ = ["CORP", "LeaderFacts", "check_leader_agents"]


def check_leader_agents(leader, agents, *, what: str) -> tuple:
    """The agents of a problem over ``leader`` as a tuple, checked the same way for every
    problem class: an :class:`Exosystem`, at least one :class:`Agent`, each with
    ``E`` of ``q`` columns (``what`` names the problem in the message, e.g. ``"a CORP"``)."""
    if not isinstance(leader, Exosystem):
        raise InputValueError("leader must be an lmicoop.Exosystem")
    if isinstance(agents, Agent):
        agents = (agents,)
    else:
        try:
            agents = tuple(agents)
        except TypeError:
            raise InputValueError(
                f"agents must be an lmicoop.Agent or a sequence of them, got "
                f"{type(agents).__name__}") from None
    if not agents:
        raise InputValueError(f"{what} needs at least one agent")
    q = leader.q
    for k, ag in enumerate(agents, start=1):
        if not isinstance(ag, Agent):
            raise InputValueError(f"agent {k} is not an lmicoop.Agent")
        if ag.q != q:
            raise DimensionError(f"agent {k}: E has {ag.q} columns but S is {q}x{q}")
    return agents


class LeaderFacts:
    """``q`` and ``S`` of a problem that has a ``leader`` (every problem class)."""

    @property
    def q(self) -> int:
        """Exosystem dimension."""
        return self.leader.q

    @property
    def S(self) -> np.ndarray:
        """Exosystem matrix."""
        return self.leader.S


@dataclass(frozen=True, eq=False)
class CORP(LeaderFacts):
    """Cooperative output regulation problem on a static digraph (Problem 2.3.1).

    Parameters
    ----------
    leader : Exosystem
    agents : Agent or sequence of Agent
        Agent ``i`` (1-based in the thesis) is ``agents[i - 1]`` and node ``i``; a single
        :class:`Agent` means a one-agent problem.
    graph : Digraph
        Node 0 is the leader; ``a_i0 > 0`` is the leader link of agent ``i``.
    name : str
        Used in reports and certificates.
    """

    leader: Exosystem
    agents: tuple[Agent, ...]
    graph: Digraph
    name: str = "corp"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        agents = check_leader_agents(self.leader, self.agents, what="a CORP")
        if not isinstance(self.graph, Digraph):
            raise InputValueError("graph must be an lmicoop.Digraph")
        if self.graph.N != len(agents):
            raise DimensionError(
                f"the graph has {self.graph.N} followers but {len(agents)} agents were given"
            )
        object.__setattr__(self, "agents", agents)

    @property
    def N(self) -> int:
        """Number of agents."""
        return len(self.agents)

    @cached_property
    def measuring(self) -> list[int]:
        """Agents (1-based) with ``Cw_i != 0``."""
        return [i for i, ag in enumerate(self.agents, start=1) if ag.measures_leader]

    @cached_property
    def active(self) -> list[int]:
        """Active agents (Section 2.3), found automatically.

        The active set is the strongly connected part of the follower graph that
        contains the agents measuring the leader.  When the measuring agents lie
        in different strongly connected parts there is no valid split; the set
        returned is then the union of those parts and :func:`lmicoop.check`
        reports the failure of Assumption 2.3.5.
        """
        parts = self.graph.strongly_connected_parts()
        meas = set(self.measuring)
        act = sorted({v for c in parts if meas & set(c) for v in c})
        return act

    @cached_property
    def passive(self) -> list[int]:
        """Agents that only listen (all agents outside :attr:`active`)."""
        act = set(self.active)
        return [i for i in range(1, self.N + 1) if i not in act]

    @cached_property
    def zeta(self) -> np.ndarray:
        """Left null vector of the active Laplacian ``calL`` (Lemma 2.4.2), on :attr:`active`."""
        return self.graph.zeta(self.active)

    def agent(self, i: int) -> Agent:
        """Agent ``i`` (1-based, as in the thesis)."""
        return self.agents[i - 1]
