"""Random valid CORP problems (Chapter 2 family) for robustness tests and benchmarks.

The family is the one a new user brings: ``N`` agents of state dimension 1..4,
a leader with zero / imaginary spectrum (optionally with a Jordan block, i.e. ramp
signals), sometimes expressed in an integer change of basis, leader measurements
split so that **no agent detects the leader alone** while the active agents detect
it jointly (Assumption 2.3.4), a strongly connected active part with leader links
exactly at the measuring agents (Assumption 2.3.5) and passive agents that only
listen.  Every problem returned passes :func:`lmicoop.check` (for the requested
feedback), which the generator asserts.

Everything is seeded (``numpy.random.default_rng(seed)``).
"""

from __future__ import annotations

import numpy as np

from ..model.graphs import Digraph
from ..model.problems import CORP
from ..model.systems import Agent, Exosystem

__all__ = ["random_leader", "random_corp"]


def _rng(seed):
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def _unimodular(rng, q: int) -> np.ndarray:
    """An integer matrix with determinant +-1 (product of elementary integer shears)."""
    T = np.eye(q)
    for _ in range(2 * q):
        i, j = rng.choice(q, size=2, replace=False) if q > 1 else (0, 0)
        if i == j:
            continue
        E = np.eye(q)
        E[i, j] = rng.integers(-2, 3)
        T = T @ E
    return T


def random_leader(q: int | None = None, *, jordan: bool = False, basis_change=None, seed=None
                  ) -> np.ndarray:
    """Leader matrix ``S`` with spectrum on the imaginary axis (Assumption 2.3.1).

    Blocks: rotations ``omega [[0, -1], [1, 0]]`` with ``omega`` in ``[0.3, 3]``, and
    zeros; with ``jordan`` one ``[[0, 1], [0, 0]]`` (ramp) block is included.  With
    ``basis_change`` (default: random) ``S`` is expressed as ``T S T^{-1}`` for an
    integer unimodular ``T``.
    """
    rng = _rng(seed)
    if q is None:
        q = int(rng.integers(2, 5))
    blocks = []
    left = q
    if jordan and left >= 2:
        blocks.append(np.array([[0.0, 1.0], [0.0, 0.0]]))
        left -= 2
    while left > 0:
        if left >= 2 and rng.random() < 0.75:
            w = float(np.round(rng.uniform(0.3, 3.0), 2))
            blocks.append(np.array([[0.0, -w], [w, 0.0]]))
            left -= 2
        else:
            blocks.append(np.zeros((1, 1)))
            left -= 1
    from scipy.linalg import block_diag

    S = block_diag(*blocks)
    if basis_change is None:
        basis_change = rng.random() < 0.4
    if basis_change:
        T = _unimodular(rng, q)
        S = T @ S @ np.linalg.inv(T)
        S = np.round(S, 12)
    return S


def _detectable(S, C) -> bool:
    """(S, C) detectable, by the PBH test of :func:`lmicoop.corp.checks.pbh_test`."""
    from .checks import pbh_test

    return C.shape[0] > 0 and not any(pbh_test(S, C, side="output", unstable_only=False))


def _split_by_modes(rng, S, n_meas: int) -> list:
    """Split by leader modes: each agent sees (a mix of) a strict subset of the modes."""
    q = S.shape[0]
    from scipy.linalg import schur

    T, Z = schur(S, output="real")
    # blocks of the real Schur form
    starts, k = [], 0
    while k < q:
        size = 2 if (k + 1 < q and abs(T[k + 1, k]) > 1e-12) else 1
        starts.append((k, size))
        k += size
    for _ in range(200):
        owners = [rng.integers(0, n_meas) for _ in starts]
        Cs = []
        for a in range(n_meas):
            cols = [Z[:, s:s + z] for (s, z), o in zip(starts, owners) if o == a]
            if rng.random() < 0.3:  # extra redundancy: see one more block
                j = int(rng.integers(0, len(starts)))
                s, z = starts[j]
                cols.append(Z[:, s:s + z])
            if not cols:
                Cs.append(np.zeros((1, q)))
                continue
            W = np.hstack(cols)  # q x r, orthonormal columns spanning seen modes
            # observe through the left: y = M W^T w, with random full-rank mixing M
            r = W.shape[1]
            M = rng.normal(size=(int(rng.integers(1, r + 1)), r))
            # seeing only part of a Jordan chain: keep at least the full block visible
            Cs.append(np.round(M @ W.T, 4))
        if any(not np.any(C) for C in Cs):
            continue
        if all(not _detectable(S, C) for C in Cs) and _detectable(S, np.vstack(Cs)):
            return Cs
    return None


def _random_agent(rng, q: int, *, n: int | None = None, output: bool, name: str,
                  S: np.ndarray) -> Agent:
    for _ in range(100):
        n_ = int(rng.integers(1, 5)) if n is None else n
        m = int(rng.integers(1, n_ + 1))
        p = int(rng.integers(1, min(m, 2) + 1))
        A = np.round(rng.normal(size=(n_, n_)), 2)
        B = np.round(rng.normal(size=(n_, m)), 2)
        C = np.round(rng.normal(size=(p, n_)), 2)
        D = np.zeros((p, m)) if rng.random() < 0.7 else np.round(rng.normal(size=(p, m)), 2)
        E = np.round(rng.normal(size=(n_, q)), 2)
        F = np.round(rng.normal(size=(p, q)), 2)
        Cx = None
        if output:
            r = int(rng.integers(1, n_ + 1))
            Cx = np.round(rng.normal(size=(r, n_)), 2)
        # regulator rank condition and stabilizability/detectability (generic)
        ok = True
        for lam in np.linalg.eigvals(S):
            M = np.block([[A - lam * np.eye(n_), B], [C, D]])
            s = np.linalg.svd(M, compute_uv=False)
            if np.sum(s > 1e-6 * max(1.0, s[0])) < n_ + p:
                ok = False
        if ok:
            return Agent(A=A, B=B, C=C, D=D, E=E, F=F, Cx=Cx, name=name)
    raise RuntimeError("could not draw an agent")  # pragma: no cover


def random_corp(seed=None, *, N: int | None = None, q: int | None = None,
                feedback: str = "state", jordan: bool | None = None,
                passive_fraction: float | None = None, basis_change=None) -> CORP:
    """A random valid CORP of the issue-11 family (see module docstring).

    Parameters
    ----------
    seed : int or Generator
    N : int, optional
        Number of agents (default: random in 2..6).
    q : int, optional
        Leader dimension (default: random in 2..4).
    feedback : {"state", "output"}
        With ``"output"`` every agent gets a measured output ``Cx`` (detectable).
    jordan : bool, optional
        Include a ``[[0, 1], [0, 0]]`` block in ``S`` (default: False).
    passive_fraction : float, optional
        Share of passive agents (default random in {0, 1/3}).
    """
    from .checks import check

    rng = _rng(seed)
    for _attempt in range(50):
        N_ = int(rng.integers(2, 7)) if N is None else int(N)
        q_ = int(rng.integers(2, 5)) if q is None else int(q)
        jd = bool(jordan) if jordan is not None else False
        S = random_leader(q_, jordan=jd, basis_change=basis_change, seed=rng)
        pf = passive_fraction if passive_fraction is not None else float(rng.choice([0.0, 0.34]))
        n_pass = min(N_ - 2, int(np.floor(pf * N_))) if N_ > 2 else 0
        n_act = N_ - n_pass
        n_meas = int(rng.integers(2, n_act + 1)) if n_act >= 2 else 1
        Cs = _split_by_modes(rng, S, n_meas)
        if Cs is None:
            continue
        # the measuring agents are a random subset of the active ones
        meas = sorted(rng.choice(np.arange(1, n_act + 1), size=n_meas, replace=False).tolist())
        agents = []
        for i in range(1, N_ + 1):
            ag = _random_agent(rng, q_, output=(feedback == "output"), name=f"agent {i}", S=S)
            Cw = Cs[meas.index(i)] if i in meas else None
            agents.append(Agent(A=ag.A, B=ag.B, C=ag.C, D=ag.D, E=ag.E, F=ag.F, Cw=Cw,
                                Cx=ag.Cx, name=ag.name))
        edges = []
        w = lambda: float(np.round(rng.uniform(0.5, 2.0), 2))  # noqa: E731
        for i in meas:
            edges.append((0, i, w()))
        # active part: a directed cycle through all active agents plus random chords
        perm = rng.permutation(np.arange(1, n_act + 1)).tolist()
        pairs = set()
        if n_act > 1:
            for k in range(n_act):
                pairs.add((perm[k], perm[(k + 1) % n_act]))
            for _ in range(int(rng.integers(0, n_act + 1))):
                a, b = rng.choice(np.arange(1, n_act + 1), size=2, replace=False)
                pairs.add((int(a), int(b)))
        # passive agents listen to one or two earlier agents
        for i in range(n_act + 1, N_ + 1):
            srcs = rng.choice(np.arange(1, i), size=min(i - 1, int(rng.integers(1, 3))),
                              replace=False)
            for s in srcs:
                pairs.add((int(s), i))
        edges += [(s, t, w()) for (s, t) in sorted(pairs)]
        graph = Digraph.from_edges(N_, edges)
        prob = CORP(Exosystem(S), agents, graph, name=f"random-{N_}x{q_}")
        if check(prob, feedback=feedback).ok:
            return prob
    raise RuntimeError("could not draw a valid problem")  # pragma: no cover
