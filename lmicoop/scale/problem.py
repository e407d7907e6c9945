"""Large CORP problems stored by agent *type* with a sparse digraph.

:class:`LargeCORP` is the cooperative output regulation problem of Chapter 2
(Problem 2.3.1) for thousands of agents: the agents are grouped into distinct types
(identical ``A, B, C, D, E, F, Cw, Cx`` up to exact equality) and the graph is a
``scipy.sparse`` adjacency matrix with the thesis convention ``a[target, source] > 0``
(the target listens to the source; node 0 is the leader).  Nothing here is ``O(N^2)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ..corp.checks import (
    AXIS_TOL,
    CheckItem,
    CheckReport,
    _check_exosystem,
    _distinct,
    _failures_item,
    _fmt,
    _pbh_failures,
    _rank_deficient,
)
from ..errors import DimensionError, InputValueError
from ..model.graphs import Digraph
from ..model.problems import CORP, LeaderFacts
from ..model.systems import Agent, Exosystem

__all__ = ["LargeCORP", "as_large", "check_large", "agent_key"]


def agent_key(ag: Agent) -> tuple:
    """Exact identity of an agent's data (shapes and bytes of A, B, C, D, E, F, Cw, Cx)."""
    parts = []
    for nm in ("A", "B", "C", "D", "E", "F", "Cw", "Cx"):
        M = getattr(ag, nm)
        if M is None:
            parts.append(None)
        else:
            M = np.ascontiguousarray(M, dtype=np.float64) + 0.0  # -0.0 == 0.0
            parts.append((M.shape, M.tobytes()))
    return tuple(parts)


@dataclass(frozen=True, eq=False)
class LargeCORP(LeaderFacts):
    """CORP with agents grouped by type and a sparse digraph (Problem 2.3.1).

    Parameters
    ----------
    leader : Exosystem
    types : sequence of Agent
        The distinct agent types.
    type_of : array_like of int, shape (N,)
        ``type_of[i - 1]`` is the type of agent ``i``.
    adjacency : scipy sparse, shape (N+1, N+1)
        ``adjacency[i, j] = a_ij > 0`` iff node ``i`` receives from node ``j``; row 0 is zero.
    name : str
    """

    leader: Exosystem
    types: tuple
    type_of: np.ndarray
    adjacency: sp.csr_matrix
    name: str = "large-corp"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.leader, Exosystem):
            raise InputValueError("leader must be an lmicoop.Exosystem")
        types = tuple(self.types)
        if not types or not all(isinstance(t, Agent) for t in types):
            raise InputValueError("types must be a non-empty sequence of lmicoop.Agent")
        for k, t in enumerate(types):
            if t.q != self.leader.q:
                raise DimensionError(f"type {k}: E has {t.q} columns but S is "
                                     f"{self.leader.q}x{self.leader.q}")
        idx = np.asarray(self.type_of)
        if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
            raise InputValueError("type_of must be a non-empty 1-D integer array")
        if idx.min() < 0 or idx.max() >= len(types):
            raise InputValueError(f"type_of has entries outside 0..{len(types) - 1}")
        N = idx.size
        A = sp.csr_matrix(self.adjacency, dtype=np.float64)
        if A.shape != (N + 1, N + 1):
            raise DimensionError(f"adjacency must be {(N + 1)}x{(N + 1)} for {N} agents, got "
                                 f"{A.shape[0]}x{A.shape[1]}")
        A.sum_duplicates()
        A.eliminate_zeros()
        if A.nnz and (not np.all(np.isfinite(A.data)) or np.any(A.data < 0)):
            raise InputValueError("edge weights must be finite and non-negative")
        if A.diagonal().any():
            raise InputValueError("self-loops are not allowed")
        if A[0].nnz:
            raise InputValueError("the leader (node 0) cannot listen to other nodes")
        idx = idx.astype(np.int64)
        idx.setflags(write=False)
        object.__setattr__(self, "types", types)
        object.__setattr__(self, "type_of", idx)
        object.__setattr__(self, "adjacency", A)

    # sizes ---------------------------------------------------------------------
    @property
    def N(self) -> int:
        return int(self.type_of.size)

    def agent(self, i: int) -> Agent:
        """Agent ``i`` (1-based): its type."""
        return self.types[int(self.type_of[i - 1])]

    # graph -------------------------------------------------------------------
    @cached_property
    def leader_weights(self) -> np.ndarray:
        """``a_i0`` for ``i = 1..N``."""
        return np.asarray(self.adjacency[1:, 0].toarray()).ravel()

    @cached_property
    def follower_adjacency(self) -> sp.csr_matrix:
        """``a_ij`` among followers (``N x N``, 0-based)."""
        return self.adjacency[1:, 1:].tocsr()

    @cached_property
    def follower_laplacian(self) -> sp.csr_matrix:
        """``L_f = diag(row sums) - A_f`` (leader links excluded)."""
        Af = self.follower_adjacency
        return (sp.diags(np.asarray(Af.sum(axis=1)).ravel()) - Af).tocsr()

    @cached_property
    def measuring(self) -> list:
        """Agents (1-based) whose type measures the leader."""
        meas_t = np.array([t.measures_leader for t in self.types])
        return (np.flatnonzero(meas_t[self.type_of]) + 1).tolist()

    @cached_property
    def _scc(self):
        n, lab = csgraph.connected_components(self.follower_adjacency, directed=True,
                                              connection="strong")
        return n, lab

    @cached_property
    def active(self) -> list:
        """Strongly connected part(s) of the follower graph containing the measuring agents."""
        _, lab = self._scc
        meas = np.array(self.measuring, dtype=np.int64) - 1
        labs = np.unique(lab[meas]) if meas.size else np.array([], dtype=np.int64)
        return (np.flatnonzero(np.isin(lab, labs)) + 1).tolist()

    @cached_property
    def passive(self) -> list:
        act = np.zeros(self.N, dtype=bool)
        act[np.array(self.active, dtype=np.int64) - 1] = True
        return (np.flatnonzero(~act) + 1).tolist()

    @cached_property
    def zeta(self) -> np.ndarray:
        """Positive left null vector of the active Laplacian, summing to 1 (Lemma 2.4.2)."""
        a = np.array(self.active, dtype=np.int64) - 1
        if a.size == 1:
            return np.ones(1)
        Aa = self.follower_adjacency[a][:, a]
        La = (sp.diags(np.asarray(Aa.sum(axis=1)).ravel()) - Aa).tocsc()
        M = La.T.tolil()
        M[-1, :] = np.ones(a.size)
        rhs = np.zeros(a.size)
        rhs[-1] = 1.0
        from scipy.sparse.linalg import spsolve

        z = spsolve(M.tocsc(), rhs)
        if not np.all(np.isfinite(z)) or np.any(z <= 0):
            raise InputValueError("the active agents are not strongly connected: zeta is "
                                  "undefined (Lemma 2.4.2)")
        return z / z.sum()

    def unreachable(self) -> list:
        """Followers the leader cannot reach (information flows source -> target)."""
        G = self.adjacency.T.tocsr()  # G[source, target]
        order = csgraph.breadth_first_order(G, 0, directed=True, return_predecessors=False)
        seen = np.zeros(self.N + 1, dtype=bool)
        seen[order] = True
        return (np.flatnonzero(~seen[1:]) + 1).tolist()

    # conversions ---------------------------------------------------------------
    @classmethod
    def from_corp(cls, problem: CORP) -> LargeCORP:
        """Group identical agents of a :class:`~lmicoop.CORP` into types."""
        keys: dict = {}
        types, idx = [], []
        for ag in problem.agents:
            k = agent_key(ag)
            if k not in keys:
                keys[k] = len(types)
                types.append(ag)
            idx.append(keys[k])
        return cls(problem.leader, tuple(types), np.array(idx, dtype=np.int64),
                   sp.csr_matrix(problem.graph.adjacency), name=problem.name,
                   meta=dict(problem.meta))

    def to_corp(self) -> CORP:
        """Dense :class:`~lmicoop.CORP` (for small N: dense designs, the dense simulator)."""
        if self.N > 3000:
            raise InputValueError(f"to_corp builds a dense (N+1)^2 adjacency; N = {self.N} is "
                                  "too large")
        agents = tuple(self.agent(i) for i in range(1, self.N + 1))
        return CORP(self.leader, agents, Digraph(self.adjacency.toarray()), name=self.name)

    def __repr__(self) -> str:
        return (f"LargeCORP(name={self.name!r}, N={self.N}, q={self.q}, types={len(self.types)}, "
                f"edges={self.adjacency.nnz})")


def as_large(problem) -> LargeCORP:
    """A :class:`LargeCORP` from a LargeCORP or a CORP."""
    if isinstance(problem, LargeCORP):
        return problem
    if isinstance(problem, CORP):
        return LargeCORP.from_corp(problem)
    raise InputValueError(f"expected an lmicoop.CORP or LargeCORP, got {type(problem).__name__}")


# --------------------------------------------------------------------------
# assumptions, checked once per type (same items as lmicoop.check)
# --------------------------------------------------------------------------


def _types_used(p: LargeCORP, agents=None):
    idx = p.type_of if agents is None else p.type_of[np.asarray(agents, dtype=np.int64) - 1]
    return sorted(set(idx.tolist()))


def _who(p: LargeCORP, t: int) -> str:
    first = int(np.flatnonzero(p.type_of == t)[0]) + 1
    cnt = int(np.sum(p.type_of == t))
    return f"type {t} (agent {first}{' and ' + str(cnt - 1) + ' more' if cnt > 1 else ''})"


def check_large(problem: LargeCORP, *, feedback: str = "state") -> CheckReport:
    """Assumptions 2.3.1-2.3.5 (and 2.5.1) checked per agent type; sparse graph checks.

    Returns a :class:`~lmicoop.corp.checks.CheckReport` with the items of :func:`lmicoop.check`.
    """
    p = problem
    items = [_check_exosystem(p)]
    # 2.3.2
    bad = _pbh_failures([(_who(p, t), p.types[t].A, p.types[t].B) for t in _types_used(p)],
                        "input")
    items.append(_failures_item("(A_i, B_i) stabilizable", "Assumption 2.3.2", bad,
                                "(A_i, B_i) not stabilizable"))
    # 2.3.3
    bad = []
    eigs = _distinct(np.linalg.eigvals(p.S))
    for t in _types_used(p):
        ag = p.types[t]
        fails = [lam for lam in eigs if _rank_deficient(
            np.block([[ag.A - lam * np.eye(ag.n), ag.B], [ag.C, ag.D]]), ag.n + ag.p)]
        if fails:
            bad.append(f"{_who(p, t)}: rank [A-lam I, B; C, D] < n+p at eigenvalue "
                       f"{', '.join(_fmt(v) for v in fails)} of S")
    items.append(CheckItem("regulator equations solvable", "Assumption 2.3.3 / Remark 2.3.2",
                           not bad, "; ".join(bad)))
    # 2.3.4
    act_types = [t for t in _types_used(p, p.active) if p.types[t].measures_leader] \
        if p.active else []
    q = p.q
    Cwa = np.vstack([p.types[t].Cw for t in act_types]) if act_types else np.zeros((0, q))
    bad = []
    for lam in _distinct(np.linalg.eigvals(p.S)):
        if lam.real < -AXIS_TOL:
            continue
        if _rank_deficient(np.vstack([p.S - lam * np.eye(q), Cwa]), q):
            bad.append(f"leader mode {_fmt(lam)}")
    if not p.measuring:
        items.append(CheckItem("combined detectability of (S, col(Cw_active))",
                               "Assumption 2.3.4", False,
                               "no agent measures the leader (every Cw_i is zero)"))
    else:
        items.append(CheckItem("combined detectability of (S, col(Cw_active))",
                               "Assumption 2.3.4", not bad,
                               "" if not bad else "no active agent detects " + "; ".join(bad)))
    # 2.3.5
    name, ref = "active agents strongly connected with a leader child", "Assumption 2.3.5"
    if not p.measuring:
        items.append(CheckItem(name, ref, False, "no agent measures the leader"))
    else:
        _, lab = p._scc
        meas = np.array(p.measuring) - 1
        issues = []
        if np.unique(lab[meas]).size > 1:
            issues.append(f"the agents measuring the leader lie in {np.unique(lab[meas]).size} "
                          "different strongly connected parts")
        a0 = p.leader_weights
        ismeas = np.zeros(p.N, dtype=bool)
        ismeas[meas] = True
        nolink = np.flatnonzero(ismeas & (a0 <= 0)) + 1
        if nolink.size:
            issues.append(f"agent(s) {nolink[:5].tolist()} measure the leader but have no "
                          "leader link")
        linkonly = np.flatnonzero(~ismeas & (a0 > 0)) + 1
        if linkonly.size:
            issues.append(f"agent(s) {linkonly[:5].tolist()} have a leader link but Cw = 0")
        act = np.array(p.active) - 1
        pas = np.array(p.passive, dtype=np.int64) - 1
        if pas.size:
            blk = p.follower_adjacency[act][:, pas]
            if blk.nnz:
                i = int(act[blk.tocoo().row[0]]) + 1
                issues.append(f"active agent {i} listens to a passive agent")
        items.append(CheckItem(name, ref, not issues, "; ".join(issues)))
    un = p.unreachable()
    items.append(CheckItem("spanning tree rooted at the leader", "Theorem 2.4.4 / Lemma 2.4.1",
                           not un, "" if not un else
                           f"the leader cannot reach agent(s) {un[:10]}"
                           f"{' ...' if len(un) > 10 else ''}: no spanning tree rooted at 0"))
    if feedback == "output":
        bad = _pbh_failures([(_who(p, t), p.types[t].A, p.types[t].Cx)
                             for t in _types_used(p)], "output", "Cx")
        items.append(_failures_item("(A_i, Cx_i) detectable", "Assumption 2.5.1", bad,
                                    "(A_i, Cx_i) not detectable"))
    return CheckReport(tuple(items))
