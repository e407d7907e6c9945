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

A ``kind:`` key (default ``corp``) names the problem class; :func:`load_problem` reads a file
of any kind through :mod:`lmicoop.model.kinds`, :func:`load_problem_file` keeps returning a
:class:`ProblemFile` for ``corp`` files. The helpers :func:`read_mapping`,
:func:`leader_and_agents`, :func:`graph_from_spec` and :func:`reject_unknown` are shared by the
rooms' problem-file readers, so every kind words its errors the same way.

YAML is read with ``yaml.safe_load`` only: loading never executes anything.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ..errors import DimensionError, InputValueError
from .files import read_mapping as _read_mapping
from .files import reject_unknown
from .graphs import Digraph
from .problems import CORP
from .systems import Agent, Exosystem

__all__ = ["load_problem_file", "load_problem", "problem_from_dict", "ProblemFile", "KindFile",
           "as_problem",
           "read_mapping", "leader_and_agents", "graph_from_spec", "reject_unknown",
           "agent_index"]

_TOP = {"name", "leader", "defaults", "agents", "graph", "gains", "thesis_gains", "design",
        "description"}
_AGENT = {"A", "B", "C", "D", "E", "F", "Cw", "Cx", "name"}


@dataclass(frozen=True, eq=False)
class ProblemFile:
    """A parsed ``corp`` problem file: the :class:`CORP`, optional ``gains`` and ``design`` options.

    Attributes
    ----------
    problem : CORP
    gains : dict or None
        Gains to check instead of designing (the file's ``gains`` key).
    design : dict
        Default options of :func:`lmicoop.design_corp` (the file's ``design`` key).
    raw : dict
        The parsed mapping (``thesis_gains`` is read from here).
    kind : str
        ``"corp"`` (the ``kind:`` key of :mod:`lmicoop.model.kinds`).
    """

    problem: CORP
    gains: dict | None
    design: dict
    raw: dict = field(repr=False)
    kind: str = "corp"

    @property
    def name(self) -> str:
        return self.problem.name


@dataclass(frozen=True, eq=False, kw_only=True)
class KindFile:
    """What the parsed files of the rooms' kinds share (``robust``, ``switching``, ...).

    Attributes
    ----------
    gains, thesis_gains : dict or None
        Gains to check instead of designing (the file's ``gains`` / ``thesis_gains``).
    design : dict
        Default design options (the file's ``design`` key, ``feedback`` included).
    raw : dict
        The parsed mapping.
    kind : str
    """

    gains: dict | None = None
    thesis_gains: dict | None = None
    design: dict = field(default_factory=dict)
    raw: dict = field(default_factory=dict, repr=False)
    kind: str = ""

    def feedback_of(self, feedback: str | None = None) -> str:
        """``feedback`` if given, else the file's ``design.feedback``, else ``"state"``."""
        fb = feedback or self.design.get("feedback", "state")
        if fb not in ("state", "output"):
            raise InputValueError(f"feedback must be 'state' or 'output', got {fb!r}")
        return fb

    def design_options(self, options: dict) -> dict:
        """The file's ``design`` options (without ``feedback``), updated by ``options``."""
        return {**{k: v for k, v in self.design.items() if k != "feedback"}, **options}

    def gains_to_check(self, feedback: str, use_thesis_gains: bool, *, output_only=()) -> dict:
        """The gains to check (``thesis_gains`` with ``use_thesis_gains``), without the
        output-feedback gains ``output_only`` under state feedback; ``{}``: design them."""
        gains = self.gains
        if use_thesis_gains:
            if not self.thesis_gains:
                raise InputValueError("this problem file has no 'thesis_gains'")
            gains = self.thesis_gains
        g = dict(gains or {})
        if feedback == "state":
            for k in output_only:
                g.pop(k, None)
        return g


def _need(d: dict, key: str, where: str, source: str = "problem file"):
    if not isinstance(d, dict) or key not in d:
        raise InputValueError(f"{source}: {where} needs the key '{key}'")
    return d[key]


def agent_index(i, N: int, where: str, source: str) -> int:
    """A 1-based agent number from a file (an int, or a digit string as YAML keys may be)."""
    if isinstance(i, str) and i.strip().isdigit():
        i = int(i)
    if isinstance(i, bool) or not isinstance(i, int) or not 1 <= i <= N:
        raise InputValueError(f"{source}: {where}: agent {i!r} is not one of the agents 1..{N}")
    return i


def leader_and_agents(data: dict, source: str, *, agent_keys=None) -> tuple:
    """``(Exosystem, [Agent, ...])`` from the ``leader``, ``defaults`` and ``agents`` keys."""
    allowed = _AGENT if agent_keys is None else set(agent_keys)
    leader = _need(data, "leader", "the top level", source)
    if isinstance(leader, dict):
        reject_unknown(leader, {"S"}, "'leader'", source)
    S = _need(leader, "S", "'leader'", source)
    defaults = data.get("defaults") or {}
    if not isinstance(defaults, dict) or set(defaults) - allowed:
        raise InputValueError(f"{source}: 'defaults' may only hold {sorted(allowed)}")
    agents_raw = _need(data, "agents", "the top level", source)
    if not isinstance(agents_raw, list) or not agents_raw:
        raise InputValueError(f"{source}: 'agents' must be a non-empty list")
    agents = []
    for k, a in enumerate(agents_raw, start=1):
        a = a or {}
        if not isinstance(a, dict):
            raise InputValueError(f"{source}: agent {k} must be a mapping")
        bad = sorted(set(a) - allowed)
        if bad:
            raise InputValueError(f"{source}: agent {k}: unknown key(s) {bad}")
        spec = {**defaults, **a}
        for key in ("A", "B", "C", "E", "F"):
            if key not in spec:
                raise InputValueError(f"{source}: agent {k} has no '{key}' (and no default)")
        try:
            agents.append(Agent(A=spec["A"], B=spec["B"], C=spec["C"], D=spec.get("D", 0),
                                E=spec["E"], F=spec["F"], Cw=spec.get("Cw"),
                                Cx=spec.get("Cx"), name=spec.get("name", f"agent {k}")))
        except (InputValueError, DimensionError) as exc:
            raise type(exc)(f"{source}: agent {k}: {exc}") from None
    try:
        leader_sys = Exosystem(S)
    except (InputValueError, DimensionError) as exc:
        raise type(exc)(f"{source}: leader: {exc}") from None
    return leader_sys, agents


def graph_from_spec(graph, N: int, source: str, where: str = "'graph'") -> Digraph:
    """A :class:`Digraph` from ``{edges: ...}``, ``{laplacian: ...}`` or ``{adjacency: ...}``."""
    if not isinstance(graph, dict) or len(set(graph) & {"edges", "laplacian", "adjacency"}) != 1:
        raise InputValueError(f"{source}: {where} needs exactly one of edges, laplacian, "
                              "adjacency")
    reject_unknown(graph, {"edges", "laplacian", "adjacency"}, where, source)
    try:
        if "edges" in graph:
            edges = graph["edges"]
            if not isinstance(edges, list) or not all(isinstance(e, list | tuple)
                                                      for e in edges):
                raise InputValueError("edges must be a list of [source, target(, weight)]")
            return Digraph.from_edges(N, [tuple(e) for e in edges])
        if "laplacian" in graph:
            return Digraph.from_laplacian(graph["laplacian"])
        return Digraph.from_adjacency(graph["adjacency"])
    except (InputValueError, DimensionError) as exc:
        raise type(exc)(f"{source}: {where}: {exc}") from None


def problem_from_dict(data: dict, *, source: str = "problem") -> ProblemFile:
    """Build a :class:`ProblemFile` from a parsed YAML/JSON mapping (kind ``corp``)."""
    if not isinstance(data, dict):
        raise InputValueError(f"{source}: the top level must be a mapping")
    if data.get("kind", "corp") != "corp":
        raise InputValueError(f"{source}: kind {data.get('kind')!r} is not a corp problem "
                              "(read it with lmicoop.load_problem)")
    unknown = sorted(set(data) - _TOP - {"kind"})
    if unknown:
        raise InputValueError(f"{source}: unknown top-level key(s) {unknown}; known: "
                              f"{sorted(_TOP | {'kind'})}")
    leader, agents = leader_and_agents(data, source)
    g = graph_from_spec(_need(data, "graph", "the top level", source), len(agents), source)
    problem = CORP(leader, agents, g, name=str(data.get("name", "corp")))
    design = data.get("design") or {}
    if not isinstance(design, dict):
        raise InputValueError(f"{source}: 'design' must be a mapping")
    gains = data.get("gains")
    if gains is not None and not isinstance(gains, dict):
        raise InputValueError(f"{source}: 'gains' must be a mapping like {{K1: ..., G: ...}}")
    return ProblemFile(problem, gains, design, data)


def read_mapping(path) -> dict:
    """The parsed mapping of a YAML (``.yaml``/``.yml``) or JSON problem file, read safely."""
    return _read_mapping(path, what="problem file")


def load_problem(path):
    """Read a problem file of any kind (the ``kind:`` key, default ``corp``).

    Returns the kind's frozen problem object; it has a ``.kind`` attribute
    (:class:`ProblemFile` for ``corp``, :class:`lmicoop.robust.problem_file.RobustProblemFile`,
    ... see :mod:`lmicoop.model.kinds`).

    Raises
    ------
    InputValueError
        An unreadable file, an unknown kind, unknown keys or bad values (one line, naming
        the key or agent).
    """
    from .kinds import kind_module, kind_of

    data = read_mapping(path)
    kind = kind_of(data, source=str(path))
    return kind_module(kind).parse(data, source=str(path))


def load_problem_file(path):
    """Read a YAML (``.yaml``/``.yml``) or JSON problem file safely.

    A ``corp`` file (no ``kind`` key, or ``kind: corp``) gives a :class:`ProblemFile` as it
    always did; a file of another kind gives that kind's object (as :func:`load_problem`).
    """
    data = read_mapping(path)
    if data.get("kind", "corp") == "corp":
        return problem_from_dict(data, source=str(path))
    return load_problem(path)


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
        pf = load_problem_file(obj)
        if not isinstance(pf, ProblemFile):
            raise InputValueError(f"{obj}: a problem of kind {pf.kind!r}, not a CORP")
        return pf.problem
    raise InputValueError(f"{where} needs an lmicoop.CORP problem or the path of a problem "
                          f"file, got {type(obj).__name__}")


# ---------------------------------------------------------------------------
# writing problem files (the thesis examples in examples/ are generated from the runners' data)
# ---------------------------------------------------------------------------

def plain(x):
    """JSON/YAML-ready numbers: arrays to nested lists, floats to 15 significant digits."""
    import numpy as np

    if isinstance(x, np.ndarray):
        return plain(x.tolist())
    if isinstance(x, bool | str) or x is None:
        return x
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        v = float(f"{float(x):.15g}")
        return int(v) if v.is_integer() and abs(v) < 2**53 else v
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [plain(v) for v in x]
    raise InputValueError(f"cannot write {type(x).__name__} into a problem file")


def agents_mapping(agents, *, keys=("A", "B", "C", "D", "E", "F", "Cw", "Cx")) -> dict:
    """``{"defaults": ..., "agents": [...]}`` of agents: entries equal for all agents become
    defaults, the rest stay per agent (``Cw``/``Cx`` absent where the agent has none)."""
    per = []
    for ag in agents:
        d = {}
        for k in keys:
            M = getattr(ag, k, None)
            if M is None or (k in ("Cw", "Cx") and M.size == 0):
                continue
            d[k] = plain(M)
        per.append(d)
    defaults = {k: v for k, v in per[0].items() if all(p.get(k) == v for p in per[1:])}
    rest = [{k: v for k, v in p.items() if k not in defaults} for p in per]
    return {"defaults": defaults, "agents": rest}


def edges_mapping(graph: Digraph) -> dict:
    """``{"edges": [[source, target, weight], ...]}`` (weight omitted when 1)."""
    return {"edges": [[s, t] if w == 1 else [s, t, plain(w)] for s, t, w in graph.edges()]}


def dump_problem(mapping: dict, *, header: str = "") -> str:
    """YAML text of a problem mapping: block style, each matrix on one line (flow style)."""

    class _Dumper(yaml.SafeDumper):
        pass

    def _is_matrix(v):
        return isinstance(v, list) and all(
            not isinstance(r, dict | list) or (isinstance(r, list) and all(
                not isinstance(c, dict | list) for c in r)) for r in v)

    def _list(dumper, data):
        flow = _is_matrix(data) or (isinstance(data, list) and data
                                    and all(_is_matrix(x) or x is None for x in data)
                                    and any(isinstance(x, list) and x and isinstance(x[0], list)
                                            for x in data))
        return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=bool(flow))

    _Dumper.add_representer(list, _list)
    text = yaml.dump(mapping, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     width=1000, allow_unicode=False)
    head = "".join(f"# {ln}\n" if ln else "#\n" for ln in header.splitlines())
    return head + text
