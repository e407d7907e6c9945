"""Solving a Lyapunov-Krasovskii program and re-checking its point without the solver.

The solver only proposes a point: :func:`_check_point` decides it with the rigorous
definiteness test of :mod:`lmicoop.verification.definiteness` (fast mode, with an exact
re-check of any LMI fast mode does not prove). :class:`_SolverCache` compiles a program's
structure once per search (cvxpy Parameters for the powers of the delay scale), and
:func:`_test_point` is one probe of the search: solve, then check at the margin.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction

import cvxpy as cp
import numpy as np

from .. import sdp
from ..errors import InputValueError, SolverError
from ..validation import check_scalar
from ..verification.definiteness import decide_constraint
from ..verification.exact_matrix import ExactMatrix
from ..verification.expr import contains_expm
from .gevp import affine_power, margin_slope
from .lk import _assemble, _Program
from .systems import DelaySystem

__all__ = []


#: Mode of the rigorous point check (:func:`lmicoop.verification.definiteness.decide_constraint`):
#: ``"fast"`` (Rump's test with rigorous floating-point error bounds, ~10x faster here),
#: with an exact re-check of any LMI fast mode does not prove.
CHECK_MODE = "fast"


MARGIN_REL = 1e-9  # symmetric decision matrices: sum of traces <= sum of sizes


#: :func:`_check_point` decides, so Clarabel's tolerances are relaxed to 1e-7 (at
#: 1e-9 it often stops "almost solved" on these badly scaled LMIs, a status we must
#: treat as unknown), and the SCS fallback gets few iterations.
SOLVER_SETTINGS = {
    "CLARABEL": {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7, "max_iter": 200},
    "SCS": {"max_iters": 2000},
}


SAFETY = 10.0


# ---------------------------------------------------------------------------
# solving and the solver-free check
# ---------------------------------------------------------------------------


# ---------------------------------------------------------------------------
# solving (cvxpy, compiled once per search) and the rigorous check
# ---------------------------------------------------------------------------


class _PartSolver:
    """The SDP of one part: maximise the common margin ``t`` of its LMIs.

    Each LMI is ``sum_p g^p F_p(X)`` (divided by ``g^shift``); with
    ``parametrized=True`` the ``g^p`` are cvxpy Parameters, so the problem is
    compiled once and re-solved for every ``h`` of a search.  Symmetric
    decision matrices are normalised by the sum of their traces (the LMIs are
    homogeneous), and ``t <= 1``.
    """

    #: solvers tried in order (:func:`lmicoop.sdp.solve_problem`)
    solvers: tuple = sdp.DEFAULT_SOLVERS

    def __init__(self, prog: _Program, parametrized: bool = True):
        self.signature = _signature(prog)
        self.parametrized = parametrized
        self.variables = dict(prog.variables)
        _memory_guard(prog, self.solvers)
        X = {}
        for name, (r, c, symm) in prog.variables.items():
            X[name] = self._variable(name, r, c, symm)
        t = cp.Variable()
        self.X, self.t = X, t
        self.params: dict = {}
        self.power = affine_power(prog)
        self.slope_exprs: list = []
        #: each LMI's symmetric expression (``cons[i]`` is ``exprs[i] +- t I`` against 0)
        self.exprs: list = []
        gf = float(prog.g)
        cons = []
        for lmi in prog.lmis:
            by_q: dict = {}
            for term in lmi.terms:
                Xv = X[term.var]
                for p, pairs in term.parts().items():
                    for c, La, Rb in pairs:
                        e = self._const(La.T) @ Xv @ self._const(Rb)
                        if term.he:
                            e = e + e.T
                        by_q.setdefault(p - lmi.shift, []).append(c * e)
            F = 0
            fk = None
            for q, exprs in sorted(by_q.items()):
                Fq = cp.sum(exprs) if len(exprs) > 1 else exprs[0]
                if q == self.power:
                    fk = Fq
                if q == 0:
                    F = F + Fq
                elif parametrized:
                    if q not in self.params:
                        self.params[q] = cp.Parameter(nonneg=True, value=gf**q)
                    F = F + self.params[q] * Fq
                else:
                    F = F + gf**q * Fq
            Fs = sdp.sym(F)
            eye = np.eye(lmi.size)
            cons.append(Fs + t * eye << 0 if lmi.sense == "<" else Fs - t * eye >> 0)
            self.exprs.append(Fs)
            self.slope_exprs.append(fk)
        sym_names = [k for k, (_r, _c, symm) in prog.variables.items() if symm]
        cons.append(sum(cp.trace(X[k]) for k in sym_names)
                    <= sum(prog.variables[k][0] for k in sym_names))
        cons.append(t <= 1)
        self.lmis, self.cons = list(prog.lmis), cons
        self.prob = cp.Problem(cp.Maximize(t), cons)
        self.slope: float | None = None

    def _variable(self, name, r, c, symm):
        """The decision matrix ``name`` (hook: :mod:`lmicoop.delay.structured` restricts it)."""
        return cp.Variable((r, c), symmetric=True) if symm else cp.Variable((r, c))

    def _const(self, M):
        """A constant factor of an LMI term (hook: sparse for structured programs)."""
        return M

    def solve(self, g: Fraction):
        gf = float(g)
        for q, par in self.params.items():
            par.value = gf**q
        res = sdp.solve_problem(self.prob, variables={**self.X, "t": self.t},
                                solvers=self.solvers, settings=SOLVER_SETTINGS)
        values = {}
        for name, (_r, _c, symm) in self.variables.items():
            if name in res.values:
                v = np.array(res.values[name], dtype=float)
                values[name] = (v + v.T) / 2 if symm else v
        tval = float(res.values["t"]) if "t" in res.values else None
        self.slope = None
        if self.power is not None and res.status == "optimal":
            self.slope = margin_slope(self.lmis, self.cons, self.slope_exprs, self.power)
        return res, values, tval


#: Memory an interior-point solve may use (bytes); above it the LMI is refused with a clear
#: message instead of exhausting the machine (``LMICOOP_MEMORY_LIMIT_GB`` overrides).
MEMORY_LIMIT = float(os.environ.get("LMICOOP_MEMORY_LIMIT_GB", "4")) * 2**30


def ipm_memory_estimate(prog: _Program) -> float:
    """Bytes of the dense Nesterov-Todd scaling blocks of an interior-point solve.

    Clarabel (and every primal-dual IPM with dense PSD scaling) puts a dense block of order
    ``d(d+1)/2`` in its KKT system for each PSD cone of order ``d``, plus its factor:
    about ``2 * 8 * (d(d+1)/2)^2`` bytes per LMI.
    """
    return float(sum(16.0 * (lmi.size * (lmi.size + 1) / 2) ** 2 for lmi in prog.lmis))


def _memory_guard(prog: _Program, solvers) -> None:
    ipm = [s for s in solvers if s in ("CLARABEL", "CVXOPT", "SDPA", "MOSEK")]
    if not ipm or solvers[0] not in ipm:
        return
    need = ipm_memory_estimate(prog)
    if need > MEMORY_LIMIT:
        big = max(lmi.size for lmi in prog.lmis)
        raise SolverError(
            f"the LK program has a {big}-row LMI: an interior-point solve would need about "
            f"{need / 2**30:.1f} GB (limit {MEMORY_LIMIT / 2**30:.1f} GB); refused. Use "
            "solver='ipm' (lmicoop.delay.ipm: normal equations, ~8 m^2 bytes), a "
            "lower Bessel-Legendre order or method='jensen', the decoupled path "
            "(lmicoop.delay.decouple) or the structured first-order path "
            "(lmicoop.delay.structured)")


def _signature(prog: _Program):
    # an exponentially weighted program's coefficients depend on alpha and h beyond powers
    # of g: a compiled problem is reused only at the same (alpha, h)
    weights = (float(prog.data["alpha"][0, 0]), float(prog.data["h"][0, 0])) \
        if "alpha" in prog.data else ()
    return (tuple(sorted(prog.variables.items())),
            tuple((lmi.name, lmi.size, lmi.sense, lmi.shift, len(lmi.terms)) for lmi in prog.lmis),
            weights)


#: solver choices of the LK searches: ``"clarabel"`` (cvxpy, Clarabel then SCS),
#: ``"ipm"`` (:mod:`lmicoop.delay.ipm`, CVXOPT ``conelp`` with the structured KKT solver),
#: ``"auto"`` (by size, :func:`choose_solver`)
SOLVER_CHOICES = ("auto", "clarabel", "ipm")

#: ``"auto"`` takes :mod:`lmicoop.delay.ipm` from this many rows of the largest LMI on
#: (single solves, 2026-12-18, load ~10: 24 rows Clarabel 0.44 s vs 0.58 s, 36 rows
#: 1.92 s vs 1.64 s, 48 rows 5.6 s vs 2.4 s, 72 rows ~18 s vs ~5 s; docs/delay.md)
AUTO_IPM_ROWS = 36


def check_solver(solver) -> str:
    """Validate a solver choice (one of :data:`SOLVER_CHOICES`)."""
    if solver not in SOLVER_CHOICES:
        raise InputValueError(f"solver must be one of {', '.join(SOLVER_CHOICES)}, "
                              f"got {solver!r}")
    return solver


def choose_solver(prog: _Program, solver: str = "auto") -> tuple[str, str]:
    """The backend for ``prog`` (``"clarabel"`` or ``"ipm"``) and why.

    ``"auto"``: the structured interior-point backend when the largest LMI has at least
    :data:`AUTO_IPM_ROWS` rows (or the LMIs' ``sum rows^4`` is at least its fourth power:
    many vertex LMIs), or when Clarabel's dense scaling would not fit the memory
    limit and the backend's normal matrix does; Clarabel otherwise.
    """
    from . import ipm

    check_solver(solver)
    if solver == "ipm" and not ipm.available():
        raise InputValueError("solver='ipm' needs CVXOPT: pip install 'lmicoop[ipm]' "
                              "(or cvxopt>=1.3)")
    if solver != "auto":
        return solver, "given"
    if not ipm.available():
        return "clarabel", "cvxopt not installed (pip install 'lmicoop[ipm]')"
    rows = max(lmi.size for lmi in prog.lmis)
    fits = ipm.memory_estimate(prog) <= MEMORY_LIMIT
    if not fits:
        return "clarabel", "the normal matrix exceeds the memory limit"
    if rows >= AUTO_IPM_ROWS:
        return "ipm", (f"largest LMI {rows} rows >= {AUTO_IPM_ROWS}: structured normal "
                       f"equations ({ipm.NAME})")
    # many LMIs below that size (vertex conditions): Clarabel's scaling blocks cost ~ d^4 each
    # (16 derivative LMIs of 32 rows, 2026-12-18: Clarabel 11.1 s, the ipm backend 3.3 s)
    quartic = sum(lmi.size**4 for lmi in prog.lmis)
    if quartic >= AUTO_IPM_ROWS**4:
        return "ipm", (f"{len(prog.lmis)} LMIs with sum of rows^4 >= {AUTO_IPM_ROWS}^4: "
                       f"structured normal equations ({ipm.NAME})")
    if ipm_memory_estimate(prog) > MEMORY_LIMIT:
        return "ipm", "Clarabel's dense scaling exceeds the memory limit"
    return "clarabel", f"largest LMI {rows} rows < {AUTO_IPM_ROWS}"


def _make_solver(prog: _Program, solver: str, parametrized: bool):
    from . import ipm

    if choose_solver(prog, solver)[0] == "ipm":
        return ipm.CvxoptKktSolver(prog, parametrized)
    return _PartSolver(prog, parametrized)


class _SolverCache:
    """Compiled part SDPs of one search (reused while the program structure is the same).

    ``solver``: one of :data:`SOLVER_CHOICES`, chosen per part (:func:`choose_solver`).
    """

    def __init__(self, parametrized: bool = True, solver: str = "auto"):
        self.parametrized = parametrized
        self.solver = check_solver(solver)
        self.solvers: dict = {}

    def get(self, i: int, prog: _Program) -> _PartSolver:
        s = self.solvers.get(i)
        if s is None or s.signature != _signature(prog):
            s = _make_solver(prog, self.solver, self.parametrized)
            self.solvers[i] = s
        return s


def _solve_program(prog: _Program, cache: _SolverCache | None = None):
    """Solve every exactly decoupled part; assemble the whole system's decision matrices.

    The status is ``"optimal"`` only when every part's is, and ``t`` is the
    smallest margin of the parts (in the solver's scaling).
    """
    parts = prog.parts or [(list(range(prog.n)), prog)]
    part_values, ts, statuses, solvers, attempts, slopes = [], [], [], [], [], []
    for i, (idx, part) in enumerate(parts):
        solver = (cache.get(i, part) if cache is not None
                  else _make_solver(part, "auto", False))
        res, vals, tval = solver.solve(part.g)
        part_values.append((idx, vals))
        ts.append(tval)
        slopes.append(getattr(solver, "slope", None))
        statuses.append(res.status)
        solvers.append(res.solver)
        attempts.extend(res.attempts)
    status = "optimal" if all(st == "optimal" for st in statuses) else next(
        st for st in statuses if st != "optimal")
    tval = None if any(t is None for t in ts) else min(ts)
    slope = None if tval is None else slopes[ts.index(tval)]
    complete = all(set(vals) == set(part.variables) for (_i, vals), (_j, part)
                   in zip(part_values, parts))
    if not complete:
        values = {}
    elif len(parts) == 1:
        values = part_values[0][1]
    else:
        values = _assemble(prog, part_values)
    res = sdp.SolveResult(status, {}, None, "+".join(sorted(set(solvers))), attempts)
    return res, values, tval, slope


def _exact_env(prog: _Program, values: dict) -> dict | None:
    env = {}
    for name, v in {**prog.data, **values}.items():
        a = np.atleast_2d(np.asarray(v, dtype=float))
        if not np.all(np.isfinite(a)):
            return None
        env[name] = ExactMatrix.from_floats(a)
    return env


def _check_point(prog: _Program, values: dict, margin: float, *,
                 mode: str | None = None) -> tuple[bool, dict]:
    """Rigorous, solver-free check of every LMI of ``prog`` at the decision matrices ``values``.

    The system data and the decision matrices are read as exact rationals
    (:meth:`ExactMatrix.from_floats`); each LMI's expression tree is decided by
    :func:`lmicoop.verification.definiteness.decide_constraint` with the margin
    ``margin * g^shift`` (the tree of a ``shift = 1`` LMI is ``g`` times the
    solver's LMI).  A point passes only when every LMI is ``"proved"``.

    Returns
    -------
    ok : bool
    slack : dict
        LMI name -> certified margin (in the solver's scaling; the float
        estimate when nothing was certified), positive when it holds.
    """
    mode = CHECK_MODE if mode is None else mode
    missing = [k for k in prog.variables if k not in values]
    if missing:
        return False, {missing[0]: float("nan")}
    env = _exact_env(prog, values)
    if env is None:
        return False, {"values": float("nan")}
    slack = {}
    ok = True
    for lmi in prog.lmis:
        scale = prog.g**lmi.shift
        tree = lmi.tree()
        d = decide_constraint(tree, env, lmi.sense, Fraction(margin) * scale, mode=mode,
                              context=f"LMI '{lmi.name}'")
        if d.status != "proved" and mode == "fast":
            if contains_expm(tree):  # weighted functionals: expm has no exact value, a ball
                from types import SimpleNamespace

                from ..verify import _decide_ball
                d = _decide_ball(SimpleNamespace(expr=tree, sense=lmi.sense), env,
                                 Fraction(margin) * scale, f"LMI '{lmi.name}'")
            else:
                d = decide_constraint(tree, env, lmi.sense, Fraction(margin) * scale,
                                      mode="exact", context=f"LMI '{lmi.name}'")
        if d.certified_margin is not None:
            s = float(d.certified_margin / scale)
        elif d.estimate is not None:
            s = float(d.estimate) / float(scale)
        else:
            s = float("nan")
        slack[lmi.name] = s
        if d.status != "proved":
            ok = False
    return ok, slack


@dataclass
class _Point:
    program: _Program
    values: dict
    t: float | None
    slack: dict
    status: str
    attempts: list = field(default_factory=list)
    #: ``dt/d(g^power)`` from the duals (programs affine in ``g^power`` only)
    slope: float | None = None
    power: int | None = None


def _test_point(prog_fn: Callable[[], _Program], margin: float, log: list, x: float, label,
                cache: _SolverCache | None = None):
    t0 = time.perf_counter()
    prog = prog_fn()
    res, values, tval, slope = _solve_program(prog, cache)
    t1 = time.perf_counter()
    entry = {label: x, "status": res.status, "t": tval}
    verdict: bool | None
    slack: dict = {}
    # the solver only proposes: a point it calls "inaccurate" (CVXOPT stopping short of its
    # tolerances) is still checked, and passes only by the rigorous check; only an accurate
    # solve says "infeasible" (t < 0)
    if tval is None or not values or res.status not in ("optimal", "inaccurate"):
        verdict = None
    elif tval < 0:
        verdict = False if res.status == "optimal" else None
    elif tval < SAFETY * margin:
        verdict = None
    else:
        ok, slack = _check_point(prog, values, margin)
        verdict = True if ok else None
        finite = [v for v in slack.values() if np.isfinite(v)]
        entry["min_slack"] = min(finite) if finite else None
        entry["check_s"] = round(time.perf_counter() - t1, 4)
    entry["verdict"] = verdict
    entry["time_s"] = round(time.perf_counter() - t0, 4)
    entry["solver"] = res.solver
    log.append(entry)
    return verdict, _Point(prog, values, tval, slack, res.status, list(res.attempts), slope,
                           affine_power(prog) if slope is not None else None)


def _margin_for(system: DelaySystem, margin) -> float:
    if margin is None:
        return MARGIN_REL * system.scale
    return check_scalar(margin, name="margin", low=0.0, strict_low=True)
