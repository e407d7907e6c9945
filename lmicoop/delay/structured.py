"""Agent-block-diagonal Lyapunov-Krasovskii certificates for heterogeneous networks.

For a network of ``N`` agents with ``q`` states each (``n = N q``), every LK decision matrix
is restricted to the agents' pattern: a matrix made of ``b x b`` blocks of order ``n``
(``P`` of the augmented state, ``S_j``, ``R_j``, ``Q``, ...) only couples coordinates of the
same agent, ``X = sum_i E_i^T Y_i E_i`` with ``Y_i`` of order ``b q``.  The LMIs then inherit
the graph's sparsity (the data ``A_k`` are sparse), the number of unknowns drops from
``O(n^2)`` to ``O(N q^2)``, and the program is handed to a first-order solver (SCS by
default; the solver only proposes, every point is re-checked without it as in
:func:`lmicoop.delay.certify_max_delay`).  The restriction is conservative in general
(exact for networks that decouple), the check is the usual one: the certificate is an
ordinary ``delay-max-h`` certificate of the network's LMI with the (block-diagonal) decision
matrices stored in full.
"""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ..errors import DimensionError, InputValueError
from . import solve
from .bound import DelayBound, _make_bound
from .lk import _program_for, _spec
from .search import (
    _check_rtol,
    _default_h_max,
    _require_delay_free_stable,
    _search,
    _search_options,
    search_ends,
)
from .solve import _margin_for, _PartSolver, _SolverCache, _test_point, ipm_memory_estimate
from .systems import DelaySystem

__all__ = ["certify_max_delay_structured", "SOLVERS"]

#: Solvers that may propose points here.
SOLVERS = ("SCS", "CLARABEL")


class _AgentBlockSolver(_PartSolver):
    """:class:`_PartSolver` with agent-block-diagonal decision matrices and sparse data."""

    #: agent of each coordinate of the part (set by :class:`_StructuredCache`)
    labels: tuple = ()

    def _variable(self, name, r, c, symm):
        n = self.n
        labels = np.asarray(self.labels)
        if r % n or c % n or len(labels) != n:
            return super()._variable(name, r, c, symm)
        br, bc = r // n, c // n
        rows_all, cols_all, idx_all = [], [], []
        count = 0
        for a in np.unique(labels):
            own = np.flatnonzero(labels == a)
            ri = np.array([b * n + k for b in range(br) for k in own])
            ci = np.array([b * n + k for b in range(bc) for k in own])
            R, C = np.meshgrid(ri, ci, indexing="ij")
            if symm:
                iu = np.triu_indices(len(ri))
                k = np.zeros((len(ri), len(ri)), dtype=int)
                k[iu] = count + np.arange(len(iu[0]))
                k = np.triu(k) + np.triu(k, 1).T
                count += len(iu[0])
            else:
                k = count + np.arange(R.size).reshape(R.shape)
                count += R.size
            rows_all.append(R.ravel())
            cols_all.append(C.ravel())
            idx_all.append(k.ravel())
        rows_all = np.concatenate(rows_all)
        cols_all = np.concatenate(cols_all)
        idx_all = np.concatenate(idx_all)
        y = cp.Variable(count, name=f"{name}_agents")
        # vec(X) in column-major order: entry (i, j) -> j * r + i
        M = sp.csr_matrix((np.ones(len(idx_all)), (cols_all * r + rows_all, idx_all)),
                          shape=(r * c, count))
        return cp.reshape(M @ y, (r, c), order="F")

    def _const(self, M):
        return sp.csr_matrix(M)


def _choose(solver: str, prog) -> str:
    """``"auto"``: Clarabel while its dense scaling fits the memory limit (measured faster:
    43.6 s vs 305.5 s at N = 10, bench_delay_scale), else SCS."""
    if solver != "auto":
        return solver
    return "CLARABEL" if ipm_memory_estimate(prog) <= solve.MEMORY_LIMIT else "SCS"


def _solver_class(labels, solver: str):
    if solver not in SOLVERS:
        raise InputValueError(f"solver must be one of auto, {', '.join(SOLVERS)}, got "
                              f"{solver!r}")
    order = (solver,)  # no fallback: an interior-point fallback could exhaust the memory

    class Solver(_AgentBlockSolver):
        solvers = order

    Solver.labels = tuple(int(a) for a in labels)
    Solver.n = len(labels)
    return Solver


class _StructuredCache(_SolverCache):
    """Compiled agent-block-diagonal part SDPs; ``parts_idx`` are the current parts'
    coordinates (agent of coordinate ``k``: ``k // q``)."""

    def __init__(self, q, solver):
        super().__init__(parametrized=True)
        self.q, self.solver = q, solver
        self.parts_idx: list = []
        if solver != "auto":
            _solver_class((), solver)  # validates the solver name

    def get(self, i, prog):
        from .solve import _signature

        s = self.solvers.get(i)
        if s is None or s.signature != _signature(prog):
            labels = [k // self.q for k in self.parts_idx[i]]
            s = _solver_class(labels, _choose(self.solver, prog))(prog, self.parametrized)
            self.solvers[i] = s
        return s


def certify_max_delay_structured(
    system: DelaySystem,
    q: int,
    *,
    solver: str = "auto",
    **search,
) -> DelayBound:
    """Largest verified ``h`` with agent-block-diagonal LK matrices (heterogeneous networks).

    Same search, verification rules and certificate (kind ``delay-max-h``) as
    :func:`lmicoop.delay.certify_max_delay`; the decision matrices only couple coordinates
    of the same agent (``q`` states each), and ``solver`` proposes the points.  Exactly
    decoupled parts (:meth:`DelaySystem.components`) are still solved separately.

    Parameters
    ----------
    system : DelaySystem
        ``n = N q`` states, agent ``i`` on coordinates ``i q .. i q + q - 1``.
    q : int
        States per agent.
    solver : {"auto", "SCS", "CLARABEL"}
        ``"auto"``: Clarabel while :func:`lmicoop.delay.solve.ipm_memory_estimate` is
        within the memory limit (it was faster where both fit), SCS beyond.
    **search
        The search keywords of :func:`lmicoop.delay.certify_max_delay` (``variation``,
        ``rate``, ``method``, ``order``, ``h_max``, ``h_lo``, ``rtol``, ``max_steps``,
        ``margin``), as there except the defaults ``method="jensen"``, ``rtol=1e-2``.
    """
    variation, rate, method, order, h_max, h_lo, rtol, max_steps, margin = _search_options(
        search, where="certify_max_delay_structured", method="jensen", rtol=1e-2)
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    if isinstance(q, bool) or not isinstance(q, int | np.integer) or q < 1:
        raise InputValueError(f"q (states per agent) must be a positive integer, got {q!r}")
    if system.n % q:
        raise DimensionError(f"{system.n} states are not N agents of q = {q} states")
    spec = _spec(variation, rate, method, order)
    rtol = _check_rtol(rtol)
    m = _margin_for(system, margin)
    t0 = time.perf_counter()
    floor = system.h_min if spec["variation"] != "constant" else 0.0
    if h_lo is None and floor == 0.0:
        _require_delay_free_stable(system)
    exact_top = h_max is None
    if h_max is None:
        h_max, exact_top = _default_h_max(system)
    h_max, h_lo, explicit_lo = search_ends(h_max, h_lo, floor)
    log: list = []
    cache = _StructuredCache(int(q), solver)

    def program(h):
        prog = _program_for(system, h, spec)
        cache.parts_idx = [idx for idx, _p in prog.parts]
        return prog

    def test(h):
        return _test_point(lambda: program(h), m, log, h, "h", cache)

    bis = _search(test, h_lo, h_max, rtol=rtol, max_steps=max_steps, test_hi=not exact_top)
    search = {"h_lo": h_lo, "h_max": h_max, "h_lo_given": explicit_lo, "rtol": rtol,
              "max_steps": max_steps, "h_max_is_exact_margin": exact_top,
              "structure": f"agent-block-diagonal LK matrices (q = {int(q)})",
              "solver": solver}
    return _make_bound("h", bis.best, bis, log, spec, m, t0, system, search=search)
