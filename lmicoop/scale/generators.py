"""Benchmark families: random sparse digraphs with leader links, random measurement splits.

Everything is seeded (``numpy.random.default_rng(seed)``) and sparse, so instances of
thousands of agents are built in milliseconds.

Graph kinds (:func:`random_digraph`), each with a strongly connected *active* part:

``"local"``
    Agents on a ring; agent ``i`` listens to ``i - 1`` (a directed Hamiltonian cycle, so
    the active part is strongly connected) and to ``mean_degree - 1`` random agents
    within ``+-window`` positions.  Bounded bandwidth after reverse Cuthill-McKee
    ordering: the sparse certificate check is linear in ``N``.
``"uniform"``
    A random directed Hamiltonian cycle plus uniformly random extra edges (an expander:
    Cholesky fill grows superlinearly, see ``docs/scale.md``).

Passive agents (indices after the active ones) each listen to ``mean_degree`` earlier
agents (a DAG, reachable from the active part, never listened to by an active agent).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InputValueError
from ..model.systems import Agent, Exosystem

__all__ = [
    "Topology",
    "random_digraph",
    "random_measurement_split",
    "combined_detectable",
    "thesis_exosystem",
    "agent_family",
    "random_large_problem",
]


@dataclass(frozen=True)
class Topology:
    """A follower digraph: ``adjacency[target, source]`` (``N x N``, 0-based followers),
    with the active agents first (``n_active``) and the passive ones after them."""

    adjacency: sp.csr_matrix
    n_active: int

    @property
    def N(self) -> int:
        return self.adjacency.shape[0]


def _rng(seed):
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def _weights(rng, k, weight_range):
    lo, hi = weight_range
    if lo == hi:
        return np.full(k, float(lo))
    return rng.uniform(lo, hi, size=k)


def random_digraph(N: int, *, mean_degree: float = 3.0, kind: str = "local",
                   passive_fraction: float = 0.0, window: int = 4,
                   weight_range=(1.0, 1.0), seed=None) -> Topology:
    """Random sparse follower digraph with a strongly connected active part.

    Parameters
    ----------
    N : int
        Number of followers (>= 1).
    mean_degree : float
        Mean number of agents each agent listens to (>= 1).
    kind : {"local", "uniform"}
    passive_fraction : float in [0, 1)
        Fraction of passive agents (listen only; placed after the active ones).
    window : int
        Locality of the ``"local"`` kind.
    weight_range : (float, float)
        Edge weights uniform in this range (``(1, 1)``: unit weights).
    seed : int or numpy Generator
    """
    if isinstance(N, bool) or not isinstance(N, int | np.integer) or N < 1:
        raise InputValueError(f"N must be a positive integer, got {N!r}")
    if kind not in ("local", "uniform"):
        raise InputValueError(f"kind must be 'local' or 'uniform', got {kind!r}")
    if not mean_degree >= 1:
        raise InputValueError(f"mean_degree must be >= 1, got {mean_degree}")
    if not 0 <= passive_fraction < 1:
        raise InputValueError(f"passive_fraction must be in [0, 1), got {passive_fraction}")
    lo, hi = weight_range
    if not 0 < lo <= hi:
        raise InputValueError(f"weight_range must satisfy 0 < lo <= hi, got {weight_range}")
    rng = _rng(seed)
    n_p = int(round(passive_fraction * N))
    n_a = max(N - n_p, 1)
    n_p = N - n_a
    rows, cols = [], []
    if n_a > 1:
        order = np.arange(n_a) if kind == "local" else rng.permutation(n_a)
        rows.append(order)  # order[k] listens to order[k-1]
        cols.append(np.roll(order, 1))
        extra = max(int(round((mean_degree - 1) * n_a)), 0)
        if extra:
            tgt = rng.integers(0, n_a, size=extra)
            if kind == "local":
                off = rng.integers(1, max(window, 1) + 1, size=extra) * \
                    rng.choice([-1, 1], size=extra)
                src = (tgt + off) % n_a
            else:
                src = rng.integers(0, n_a, size=extra)
            keep = src != tgt
            rows.append(tgt[keep])
            cols.append(src[keep])
    for k in range(n_p):
        i = n_a + k
        deg = max(1, int(rng.poisson(mean_degree - 1)) + 1)
        if kind == "local":
            lo_i = max(0, i - 2 * max(window, 1))
            src = rng.integers(lo_i, i, size=deg)
        else:
            src = rng.integers(0, i, size=deg)
        rows.append(np.full(src.size, i))
        cols.append(src)
    r = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
    A = sp.csr_matrix((np.ones(r.size), (r, c)), shape=(N, N))
    A.sum_duplicates()
    A.data = _weights(rng, A.nnz, weight_range)
    return Topology(A.tocsr(), n_a)


def thesis_exosystem() -> Exosystem:
    """The dual-frequency harmonic oscillator of Section 2.6 (``q = 4``)."""
    S = np.zeros((4, 4))
    S[0, 1], S[1, 0], S[2, 3], S[3, 2] = -1.0, 1.0, -2.0, 2.0
    return Exosystem(S)


def combined_detectable(S: np.ndarray, Cws) -> bool:
    """PBH test of ``(S, col(Cw_1, ..., Cw_k))`` (Assumption 2.3.4)."""
    from ..corp.checks import pbh_defects

    q = S.shape[0]
    Cs = [np.atleast_2d(C) for C in Cws if np.size(C)]
    C = np.vstack(Cs) if Cs else np.zeros((0, q))
    return not pbh_defects(S, C, side="output", unstable_only=True)


def random_measurement_split(S: np.ndarray, n_groups: int, *, seed=None,
                             individually_undetectable: bool = True, full_rank: bool = True,
                             max_tries: int = 200) -> list:
    """Random partial leader measurements ``Cw_g`` (rows of the identity on a random support,
    random signs) whose *combination* is detectable while (when possible and asked) no single
    group detects the leader alone (Remark 2.3.3).

    With ``full_rank`` (default) the supports cover every component of ``w``, so
    ``col(Cw_g)`` has full column rank: the per-agent LMIs of Lemma 2.4.3 can only hold then
    when some active agent is a relay (``Cw_i = 0``) and ``S`` is diagonalizable with
    imaginary spectrum (docs/scale.md, "A note on Lemma 2.4.3").

    Raises
    ------
    InputValueError
        When no such split is found in ``max_tries`` draws.
    """
    rng = _rng(seed)
    S = np.asarray(S, dtype=float)
    q = S.shape[0]
    if n_groups < 1:
        raise InputValueError("n_groups must be >= 1")
    if full_rank and n_groups > q:
        raise InputValueError(f"a full-rank split of q = {q} components has at most {q} groups")
    for _ in range(max_tries):
        if full_rank:
            lab = np.concatenate([np.arange(n_groups), rng.integers(0, n_groups, q - n_groups)])
            lab = rng.permutation(lab)
            supports = [np.flatnonzero(lab == g) for g in range(n_groups)]
        else:
            supports = [rng.choice(q, size=int(rng.integers(1, max(q // 2, 1) + 1)),
                                   replace=False) for _ in range(n_groups)]
        Cws = []
        for supp in supports:
            C = np.zeros((supp.size, q))
            C[np.arange(supp.size), supp] = rng.choice([-1.0, 1.0], size=supp.size)
            Cws.append(C)
        if not combined_detectable(S, Cws):
            continue
        if individually_undetectable and n_groups > 1 and \
                any(combined_detectable(S, [C]) for C in Cws):
            continue
        return Cws
    raise InputValueError(f"no measurement split with {n_groups} groups found in {max_tries} "
                          "tries (is (S, I) detectable?)")


def agent_family(kind: int) -> dict:
    """Agent dynamics of benchmark type ``kind`` (``0``: the thesis's double integrator)."""
    E = np.array([[0.0, 0, 0, 0], [1, 0, 1, 0]])
    F = np.array([[0.0, 1, 0, 1]])
    if kind == 0:
        A = np.array([[0.0, 1], [0, 0]])
    elif kind == 1:
        A = np.array([[0.0, 1], [-1.5, -0.5]])  # damped oscillator
    elif kind == 2:
        A = np.array([[0.0, 1], [0.5, 0.25]])  # unstable
    else:
        k = 0.25 * (kind - 2)
        A = np.array([[0.0, 1], [-k, 0.1 * kind]])
    return dict(A=A, B=np.array([[0.0], [1.0]]), C=np.array([[1.0, 0]]), D=np.zeros((1, 1)),
                E=E, F=F, Cx=np.array([[1.0, 0]]))


def random_large_problem(N: int, *, n_dyn_types: int = 2, n_meas_groups: int = 2,
                         measuring_fraction: float = 0.05, mean_degree: float = 3.0,
                         kind: str = "local", passive_fraction: float = 0.2, window: int = 4,
                         weight_range=(1.0, 1.0), leader_weight: float = 1.0, seed=None,
                         name: str | None = None):
    """A random :class:`~lmicoop.scale.LargeCORP` on the thesis exosystem (``q = 4``).

    Agent types: ``n_dyn_types`` dynamics x (``n_meas_groups`` measurement groups + none).
    Measuring agents (a fraction of the active ones, at least one per group) get a leader
    link of weight ``leader_weight``; the measurement split is combined-detectable.
    """
    from .problem import LargeCORP

    rng = _rng(seed)
    top = random_digraph(N, mean_degree=mean_degree, kind=kind, passive_fraction=passive_fraction,
                         window=window, weight_range=weight_range, seed=rng)
    leader = thesis_exosystem()
    Cws = random_measurement_split(leader.S, n_meas_groups, seed=rng)
    n_a = top.n_active
    n_meas = min(n_a, max(n_meas_groups, int(round(measuring_fraction * n_a))))
    meas_agents = rng.choice(n_a, size=n_meas, replace=False)
    group = np.full(N, -1)
    group[meas_agents] = np.arange(n_meas) % n_meas_groups
    dyn = rng.integers(0, n_dyn_types, size=N)
    types, keys, type_of = [], {}, np.zeros(N, dtype=np.int64)
    for i in range(N):
        key = (int(dyn[i]), int(group[i]))
        if key not in keys:
            d = agent_family(key[0])
            Cw = Cws[key[1]] if key[1] >= 0 else None
            keys[key] = len(types)
            types.append(Agent(**d, Cw=Cw, name=f"dyn{key[0]}-meas{key[1]}"))
        type_of[i] = keys[key]
    A = sp.lil_matrix((N + 1, N + 1))
    A[1:, 1:] = top.adjacency
    A[meas_agents + 1, 0] = leader_weight
    return LargeCORP(leader, tuple(types), type_of, A.tocsr(),
                     name=name or f"random-{kind}-N{N}",
                     meta={"seed": None if isinstance(seed, np.random.Generator) else seed,
                           "kind": kind, "n_active": n_a})
