"""The one module that talks to cvxpy and the SDP solvers.

Everything that solves an LMI/SDP goes through :func:`solve`, so a solver change
or a status quirk is one edit.  Statuses are translated once into a small
vocabulary; only ``"optimal"`` counts as solved, and even then the answer is a
*candidate*: certificates re-check it without any solver (:mod:`lmicoop.verify`).

Solvers: Clarabel first, SCS as fallback when Clarabel fails or is inaccurate.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from .errors import InfeasibleError, InputValueError, SolverError

__all__ = [
    "SolveResult",
    "BisectionResult",
    "solve",
    "require_optimal",
    "sym",
    "lmi_lt",
    "lmi_gt",
    "bisect",
    "solver_versions",
    "solve_problem",
]

#: cvxpy status -> lmicoop status.  Anything not listed maps to "error".
STATUS_MAP = {
    cp.OPTIMAL: "optimal",
    cp.OPTIMAL_INACCURATE: "inaccurate",
    cp.INFEASIBLE: "infeasible",
    cp.INFEASIBLE_INACCURATE: "inaccurate",
    cp.UNBOUNDED: "unbounded",
    cp.UNBOUNDED_INACCURATE: "inaccurate",
    cp.USER_LIMIT: "inaccurate",
}

DEFAULT_SOLVERS = ("CLARABEL", "SCS")

DEFAULT_SETTINGS = {
    "CLARABEL": {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "max_iter": 400},
    "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 200_000},
}


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one SDP solve.

    Attributes
    ----------
    status : str
        ``"optimal"``, ``"inaccurate"``, ``"infeasible"``, ``"unbounded"`` or ``"error"``.
    values : dict
        Variable name -> numpy value (only when a value exists).
    objective : float or None
    solver : str
        Solver that produced this result.
    attempts : list of dict
        Every solver tried, with its raw status, time and settings (provenance).
    """

    status: str
    values: dict
    objective: float | None
    solver: str
    attempts: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True only for status ``"optimal"``."""
        return self.status == "optimal"


def solver_versions() -> dict:
    """Versions of cvxpy and the solvers (for certificate provenance)."""
    out = {"cvxpy": cp.__version__}
    for mod in ("clarabel", "scs"):
        try:
            m = __import__(mod)
            out[mod] = getattr(m, "__version__", "unknown")
        except ImportError:  # pragma: no cover
            out[mod] = "not installed"
    return out


def sym(X):
    """Symmetric part ``(X + X^T) / 2`` of a cvxpy expression."""
    return (X + X.T) / 2


def lmi_lt(F, margin: float = 0.0):
    """Constraint ``sym(F) <= -margin I`` (negative definite with a margin)."""
    n = F.shape[0]
    return sym(F) << -margin * np.eye(n)


def lmi_gt(F, margin: float = 0.0):
    """Constraint ``sym(F) >= margin I``."""
    n = F.shape[0]
    return sym(F) >> margin * np.eye(n)


def solve(
    objective,
    constraints: Sequence,
    *,
    variables: dict | None = None,
    solvers: Sequence[str] = DEFAULT_SOLVERS,
    settings: dict | None = None,
) -> SolveResult:
    """Solve ``objective`` s.t. ``constraints``, Clarabel first, then SCS.

    Parameters
    ----------
    objective : cvxpy objective (``cp.Minimize``/``cp.Maximize``) or None (feasibility)
    constraints : sequence of cvxpy constraints
    variables : dict, optional
        Name -> cvxpy variable whose values to return.
    solvers : sequence of str
        Tried in order; the next is tried when one errors or is not optimal.
    settings : dict, optional
        Per-solver settings overriding :data:`DEFAULT_SETTINGS`.

    Returns
    -------
    SolveResult
        Never raises for solver trouble; use :func:`require_optimal`.
    """
    if objective is None:
        objective = cp.Minimize(0)
    prob = cp.Problem(objective, list(constraints))
    return solve_problem(prob, variables=variables, solvers=solvers, settings=settings)


def require_optimal(res: SolveResult, what: str) -> SolveResult:
    """Return ``res`` if optimal; otherwise raise a specific one-line error."""
    if res.status == "optimal":
        return res
    tried = "; ".join(f"{a['solver']}: {a['status']}" for a in res.attempts)
    if res.status == "infeasible":
        raise InfeasibleError(f"{what}: the LMI problem is infeasible ({tried})")
    raise SolverError(f"{what}: no solver returned an optimal solution ({tried})")


@dataclass(frozen=True)
class BisectionResult:
    """Result of :func:`bisect`: the largest verified value and every step."""

    best: float | None
    best_payload: object
    bracket: tuple[float, float]
    steps: list


def bisect(
    test: Callable[[float], tuple[bool | None, object]],
    lo: float,
    hi: float,
    *,
    rtol: float = 1e-3,
    max_steps: int = 40,
) -> BisectionResult:
    """Largest ``x`` in ``[lo, hi]`` for which ``test(x)`` is verified true.

    ``test(x)`` returns ``(verdict, payload)`` with verdict ``True`` (verified),
    ``False`` (refuted) or ``None`` (unknown: solver trouble, or a candidate that
    failed the solver-free check).  Unknown counts as *not verified*: the bound
    moves down, never up.  ``lo`` is tested first; if it fails, ``best`` is None.
    """
    if not (np.isfinite(lo) and np.isfinite(hi)) or not lo < hi:
        raise InputValueError(f"bisection needs finite lo < hi, got [{lo}, {hi}]")
    steps = []
    ok, payload = test(lo)
    steps.append({"x": lo, "verdict": ok})
    if ok is not True:
        return BisectionResult(None, None, (lo, lo), steps)
    best, best_payload = lo, payload
    ok_hi, payload_hi = test(hi)
    steps.append({"x": hi, "verdict": ok_hi})
    if ok_hi is True:
        return BisectionResult(hi, payload_hi, (hi, hi), steps)
    a, b = lo, hi
    for _ in range(max_steps):
        if b - a <= rtol * max(abs(a), abs(b), 1e-12):
            break
        mid = 0.5 * (a + b)
        ok, payload = test(mid)
        steps.append({"x": mid, "verdict": ok})
        if ok is True:
            a, best, best_payload = mid, mid, payload
        else:
            b = mid
    return BisectionResult(best, best_payload, (a, b), steps)


def solve_problem(
    prob: cp.Problem,
    *,
    variables: dict | None = None,
    solvers: Sequence[str] = DEFAULT_SOLVERS,
    settings: dict | None = None,
) -> SolveResult:
    """:func:`solve` for an already built ``cp.Problem`` (e.g. one with cvxpy Parameters).

    Same solver order, settings, status mapping and fallback as :func:`solve`;
    re-solving a parametrized problem after changing its Parameters reuses
    cvxpy's compiled form.  Never raises for solver trouble.
    """
    variables = variables or {}
    attempts = []
    last = None
    for name in solvers:
        if name not in cp.installed_solvers():
            attempts.append({"solver": name, "status": "not installed"})
            continue
        opts = dict(DEFAULT_SETTINGS.get(name, {}))
        opts.update((settings or {}).get(name, {}))
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=name, **opts)
            raw = prob.status
        except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
            raw = f"solver error: {type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
        dt = time.perf_counter() - t0
        status = STATUS_MAP.get(raw, "error")
        attempts.append(
            {"solver": name, "status": str(raw), "time_s": round(dt, 4), "settings": opts}
        )
        vals = {}
        if status in ("optimal", "inaccurate"):
            for k, v in variables.items():
                if v.value is not None:
                    vals[k] = np.array(v.value, dtype=float)
        obj = float(prob.value) if status == "optimal" and prob.value is not None else None
        last = SolveResult(status, vals, obj, name, attempts)
        if status in ("optimal", "infeasible"):
            return SolveResult(status, vals, obj, name, list(attempts))
    if last is None:
        return SolveResult("error", {}, None, "none", attempts)
    return SolveResult(last.status, last.values, last.objective, last.solver, list(attempts))
