"""Problem files (YAML or JSON) <-> problem objects, with clear errors.

Format (all matrices as nested lists; see ``docs/problem-files.md``)::

    name: thesis-ch2
    leader: {S: [[0, -1], [1, 0]]}
    defaults: {A: ..., B: ..., C: ..., D: 0, E: ..., F: ..., Cx: ...}   # optional
    agents:                      # one entry per agent, overriding the defaults
      - {Cw: [[1, 0]]}
      - {}                       # no Cw: measures nothing of the leader
    graph:
      edges: [[0, 1, 1.0], [1, 2, 1.0]]   # (source, target, weight): target listens to source
      # or  laplacian: [[...]]  /  adjacency: [[...]]   (thesis convention, node 0 = leader)
    gains: {K1: ..., G: [...], H: ..., P: ...}   # optional: check these instead of designing
    design: {feedback: state, mu: 1.0}          # optional: default design options

YAML is read with ``yaml.safe_load`` only: loading never executes anything.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from ..errors import InputValueError
from .graphs import Digraph
from .problems import CORP
from .systems import Agent, Exosystem

__all__ = ["load_problem_file", "problem_from_dict", "ProblemFile", "as_problem"]

_TOP = {"name", "leader", "defaults", "agents", "graph", "gains", "thesis_gains", "design",
        "description"}
_AGENT = {"A", "B", "C", "D", "E", "F", "Cw", "Cx", "name"}
MAX_PROBLEM_BYTES = 16 * 1024 * 1024


class ProblemFile:
    """A parsed problem file: the :class:`CORP` plus optional ``gains`` and ``design`` options."""

    def __init__(self, problem: CORP, gains: dict | None, design: dict, raw: dict):
        self.problem = problem
        self.gains = gains
        self.design = design
        self.raw = raw


def _need(d: dict, key: str, where: str):
    if not isinstance(d, dict) or key not in d:
        raise InputValueError(f"problem file: {where} needs the key '{key}'")
    return d[key]


def problem_from_dict(data: dict, *, source: str = "problem") -> ProblemFile:
    """Build a :class:`ProblemFile` from a parsed YAML/JSON mapping."""
    if not isinstance(data, dict):
        raise InputValueError(f"{source}: the top level must be a mapping")
    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise InputValueError(f"{source}: unknown top-level key(s) {unknown}; known: "
                              f"{sorted(_TOP)}")
    leader = _need(data, "leader", "the top level")
    S = _need(leader, "S", "'leader'")
    defaults = data.get("defaults") or {}
    if not isinstance(defaults, dict) or set(defaults) - _AGENT:
        raise InputValueError(f"{source}: 'defaults' may only hold {sorted(_AGENT)}")
    agents_raw = _need(data, "agents", "the top level")
    if not isinstance(agents_raw, list) or not agents_raw:
        raise InputValueError(f"{source}: 'agents' must be a non-empty list")
    agents = []
    for k, a in enumerate(agents_raw, start=1):
        a = a or {}
        if not isinstance(a, dict):
            raise InputValueError(f"{source}: agent {k} must be a mapping")
        bad = sorted(set(a) - _AGENT)
        if bad:
            raise InputValueError(f"{source}: agent {k}: unknown key(s) {bad}")
        spec = {**defaults, **a}
        for key in ("A", "B", "C", "E", "F"):
            if key not in spec:
                raise InputValueError(f"{source}: agent {k} has no '{key}' (and no default)")
        agents.append(Agent(A=spec["A"], B=spec["B"], C=spec["C"], D=spec.get("D", 0),
                            E=spec["E"], F=spec["F"], Cw=spec.get("Cw"), Cx=spec.get("Cx"),
                            name=spec.get("name", f"agent {k}")))
    graph = _need(data, "graph", "the top level")
    if not isinstance(graph, dict) or len(set(graph) & {"edges", "laplacian", "adjacency"}) != 1:
        raise InputValueError(f"{source}: 'graph' needs exactly one of edges, laplacian, adjacency")
    if "edges" in graph:
        g = Digraph.from_edges(len(agents), [tuple(e) for e in graph["edges"]])
    elif "laplacian" in graph:
        g = Digraph.from_laplacian(graph["laplacian"])
    else:
        g = Digraph.from_adjacency(graph["adjacency"])
    problem = CORP(Exosystem(S), agents, g, name=str(data.get("name", "corp")))
    design = data.get("design") or {}
    if not isinstance(design, dict):
        raise InputValueError(f"{source}: 'design' must be a mapping")
    return ProblemFile(problem, data.get("gains"), design, data)


def load_problem_file(path) -> ProblemFile:
    """Read a YAML (``.yaml``/``.yml``) or JSON problem file safely."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_PROBLEM_BYTES:
            raise InputValueError(f"{path}: problem file too large")
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputValueError(f"cannot read problem file {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise InputValueError(f"{path}: not UTF-8 text") from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            data = yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputValueError(f"{path}: cannot parse ({first})") from None
    return problem_from_dict(data, source=str(path))


def as_problem(obj, *, where: str = "this function") -> CORP:
    """A :class:`CORP` from a CORP, a :class:`ProblemFile` or the path of a problem file.

    Raises
    ------
    InputValueError
        Anything else (named), or a problem file that does not load.
    """
    if isinstance(obj, CORP):
        return obj
    if isinstance(obj, ProblemFile):
        return obj.problem
    if isinstance(obj, str | Path):
        return load_problem_file(obj).problem
    raise InputValueError(f"{where} needs an lmicoop.CORP problem or the path of a problem "
                          f"file, got {type(obj).__name__}")
