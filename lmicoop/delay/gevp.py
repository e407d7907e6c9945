"""Programs affine in a power of the delay: the generalized-eigenvalue lift and a Newton search.

For the Jensen-based conditions (constant delays, Bessel-Legendre order 0, with ``R~ = R/h``;
time-varying delays with the reciprocally convex combination) every LMI of the program is
``L0(X) + g^k L1(X)`` with one power ``k`` (``k = 2``; ``g = h`` or ``h - h_min``).  Then:

* **the lift**: for *any* decision matrices ``X`` (a solver's point at some ``g``, accurate
  or not), the largest ``g`` at which ``X`` itself satisfies every LMI is a symmetric-definite
  generalized eigenvalue problem, ``lambda_X = min_l 1 / lambda_max(L1_l(X), -L0_l(X))``,
  ``g_X = lambda_X^(1/k)``.  The search re-checks ``X`` (solver-free, as every point) at
  ``g_X (1 - kappa)``, a point above the one solved;
* **a Newton step**: the solver's margin ``t(lambda)`` (``lambda = g^k``) has the derivative
  ``dt/dlambda = -<Z, L1(X)>`` (``Z`` the dual of the LMI, envelope theorem), so one solve
  predicts the edge ``lambda - t / (dt/dlambda)`` of the certifiable set.

The search :func:`lift_search` probes just below the predicted edge (a verified point is
lifted), then just above the largest verified point, so that a failure there closes the
bracket to ``rtol``.  Neither the lift nor the prediction is trusted: the point reported is
the largest one whose LMIs pass the rigorous check, as in
:func:`lmicoop.delay.search.certify_max_delay` (the solver only proposes).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as sla

from .. import sdp
from .lk import _Program

__all__ = []

#: largest LMI (rows) the lift decomposes (a dense generalized eigenvalue problem)
LIFT_MAX_ROWS = 1500

#: a predicted edge further than ``FAR * rtol`` (relative) above the largest verified point
#: is probed ``SHORT`` of the way to it
FAR, SHORT = 20.0, 0.8

#: a predicted edge beyond the bracket's top ``b`` is probed at ``b - TOP_SKEW (b - a)``
TOP_SKEW = 0.2

#: relative back-off of a lifted point below ``g_X`` (tried in turn)
KAPPAS = (1e-6, 1e-4)


def affine_power(prog: _Program) -> int | None:
    """The power ``k >= 1`` with every LMI ``= L0 + g^k L1`` (solver scaling), else ``None``."""
    powers = set()
    for lmi in prog.lmis:
        for term in lmi.terms:
            for p in term.parts():
                powers.add(p - lmi.shift)
    powers.discard(0)
    if len(powers) != 1:
        return None
    (k,) = powers
    return int(k) if k >= 1 else None


def lmi_powers(lmi, values: dict) -> dict:
    """``{q: F_q}`` (floats) with the LMI ``= sum_q g^q F_q`` at the decision matrices."""
    out: dict = {}
    for term in lmi.terms:
        X = np.asarray(values[term.var], dtype=float)
        for p, pairs in term.parts().items():
            for c, La, Rb in pairs:
                e = c * (La.T @ X @ Rb)
                if term.he:
                    e = e + e.T
                q = p - lmi.shift
                out[q] = out[q] + e if q in out else e
    return {q: (M + M.T) / 2 for q, M in out.items()}


def lift_limit(prog: _Program, values: dict, k: int) -> float | None:
    """Largest ``g`` at which ``values`` satisfy every LMI of ``prog`` strictly (float estimate).

    ``None`` when they fail already for ``g -> 0`` (or are missing), ``inf`` when no LMI
    tightens as ``g`` grows.
    """
    if any(name not in values for name in prog.variables):
        return None
    if max(lmi.size for lmi in prog.lmis) > LIFT_MAX_ROWS:
        return None
    lam = np.inf
    for lmi in prog.lmis:
        F = lmi_powers(lmi, values)
        sign = 1.0 if lmi.sense == "<" else -1.0  # as  M0 + lambda Mk < 0
        M0 = sign * F.get(0, np.zeros((lmi.size, lmi.size)))
        Mk = sign * F[k] if k in F else None
        try:
            if Mk is None:
                if np.linalg.eigvalsh(M0)[-1] >= 0:
                    return None
                continue
            w = sla.eigh(Mk, -M0, eigvals_only=True)
        except (np.linalg.LinAlgError, ValueError):  # -M0 not positive definite
            return None
        if w[-1] > 0:
            lam = min(lam, 1.0 / float(w[-1]))
    return float(lam ** (1.0 / k)) if np.isfinite(lam) else np.inf


def margin_slope(lmis, cons, exprs, k: int) -> float | None:
    """``dt/d(g^k)`` of a solved max-margin SDP from its duals (envelope theorem).

    ``exprs[i]``: the cvxpy expression of the ``g^k`` part of LMI ``i`` (``None``: no such
    part); ``cons[i]`` its constraint (``F + t I << 0`` or ``F - t I >> 0``).
    """
    s = 0.0
    for lmi, con, ex in zip(lmis, cons, exprs):
        if ex is None:
            continue
        Z, F = con.dual_value, ex.value
        if Z is None or F is None:
            return None
        v = float(np.sum(np.asarray(Z) * (np.asarray(F) + np.asarray(F).T) / 2))
        s += -v if lmi.sense == "<" else v
    return s


def lift_search(test, lift, lo: float, hi: float, *, rtol: float, max_steps: int,
                test_hi: bool = True, first: float = 0.75, tries: int = 6):
    """Largest verified point in ``[lo, hi]`` by lifts and Newton steps (see module doc).

    ``test(x)`` returns ``(verdict, point)`` as for :func:`lmicoop.delay.search._search`,
    ``point`` with attributes ``t``, ``slope`` (``dt/d(x^k)``, or ``None``) and ``power``
    (``k``); ``lift(x, point)`` returns ``(x', point')``, a verified point ``x' > x`` made
    from ``point``'s decision matrices, or ``(None, None)``.

    The first probe is ``lo + first (hi - lo)`` (halving towards ``lo`` while nothing is
    verified); ``hi`` (only when ``test_hi``) is probed once, when the prediction reaches
    it or there is none, not first: a lift search rarely needs it.  Then, with ``e`` the
    predicted edge (:func:`predict_edge`) and ``a`` the largest verified point, the next
    probe is ``e (1 - rtol/4)`` while that is ``rtol/2`` above ``a`` (its lift lands near
    ``e``; ``a + 0.8 (e - a)`` when ``e`` is more than ``20 rtol`` above ``a``; ``b - 0.2
    (b - a)`` when ``e`` is beyond the bracket's top ``b``), else ``a / (1 - 0.9 rtol)``,
    where a failure closes the bracket; after a failed prediction (a failure below ``e``,
    a success above it), or without one, the midpoint.  The result is a
    :class:`lmicoop.sdp.BisectionResult` whose bracket is (largest verified, smallest not
    verified above it).
    """
    steps: list = []
    fails: list = []
    pts: list = []  # (x, t, slope, k) of solves with a positive margin
    state = {"a": None, "payload": None}

    def accept(x, payload):
        if state["a"] is None or x > state["a"]:
            state["a"], state["payload"] = x, payload

    def run(x):
        x = float(x)
        ok, payload = test(x)
        steps.append({"x": x, "verdict": ok})
        if ok is True:
            accept(x, payload)
        else:
            fails.append(x)
        xl, pl = lift(x, payload)
        if xl is not None and xl > x:
            steps.append({"x": xl, "verdict": True, "lifted_from": x})
            accept(xl, pl)
        t, s, k = (getattr(payload, a, None) for a in ("t", "slope", "power"))
        if t is not None and s is not None and k and np.isfinite(t) and t > 0 and s < 0:
            pts.append((x, float(t), float(s), int(k)))
        return ok

    def upper():
        a = state["a"]
        above = [f for f in fails if a is None or f > a]
        return min(above) if above else hi

    x0 = lo + first * (hi - lo)
    for x in [lo + (x0 - lo) * 0.5**j for j in range(tries + 1)] + [lo]:
        run(x)
        if state["a"] is not None:
            break
    if state["a"] is None:
        return sdp.BisectionResult(None, None, (lo, lo), steps)
    missed = False
    for _ in range(max_steps):
        a, b = state["a"], upper()
        if b - a <= rtol * max(abs(a), abs(b), 1e-12):
            break
        close = a / (1.0 - 0.9 * rtol)  # a failure at or below it closes the bracket
        e = None if missed else predict_edge(pts)
        if test_hi and b == hi and (e is None or e >= hi):  # hi itself, once, when in reach
            test_hi = False
            if run(hi) is True:
                break
            continue
        below = e is not None and e * (1.0 - 0.25 * rtol) > a * (1.0 + 0.5 * rtol)
        if e is None:
            kind, x = "mid", 0.5 * (a + b)
        elif not below:
            kind, x = "close", close
        elif e * (1.0 - 0.25 * rtol) >= b:  # predicted beyond the bracket: near its top
            kind, x = "top", b - TOP_SKEW * (b - a)
        elif e - a > FAR * rtol * e:  # a far prediction is less accurate: stop short of it
            kind, x = "below", a + SHORT * (e - a)
        else:
            kind, x = "below", e * (1.0 - 0.25 * rtol)
        if not a < x < b:
            kind, x = "mid", (close if close < b else 0.5 * (a + b))
        ok = run(x) is True
        # a failed prediction, or a closing probe that succeeded (the prediction was low):
        # the next probe bisects
        missed = (kind == "below" and not ok) or (kind == "close" and ok)
    return sdp.BisectionResult(state["a"], state["payload"], (state["a"], upper()), steps)


def predict_edge(pts: list) -> float | None:
    """Edge of the certifiable set predicted from solves ``(x, t, dt/d(x^k), k)``, ``t > 0``.

    Model ``t = c (lambda* - lambda)^p`` in ``lambda = x^k``: one solve gives
    ``lambda* = lambda + p t / |t'|`` with ``p = 1`` (Newton); two give ``p`` too (the
    margin vanishes linearly or quadratically at the edge, depending on the program),
    clamped to ``[1, 2]``.
    """
    if not pts:
        return None
    pts = sorted(pts)
    x2, t2, s2, k = pts[-1]
    lam2, d2 = x2**k, t2 / -s2
    p = 1.0
    if len(pts) >= 2:
        x1, t1, s1, _k = pts[-2]
        d1 = t1 / -s1
        if d1 > d2:
            p = min(2.0, max(1.0, (lam2 - x1**k) / (d1 - d2)))
    lam = lam2 + p * d2
    return float(lam ** (1.0 / k))


def make_lift(build, margin: float, cap: float, log: list, label: str = "h", report=None):
    """The ``lift(x, point)`` of :func:`lift_search` for programs ``build(x)``.

    Lifts ``point``'s decision matrices to ``x' = x_min + g_X (1 - kappa)`` (``x_min = x - g``;
    below ``cap``), re-checks them there with
    :func:`lmicoop.delay.solve._check_point` (solver-free) and logs the step.
    """
    from .solve import _check_point, _Point

    def lift(x, point):
        if point is None or point.status != "optimal" or not point.values:
            return None, None  # only an optimal solve is lifted (as only one is verified)
        prog = point.program
        k = affine_power(prog)
        if k is None:
            return None, None
        t0 = time.perf_counter()
        gx = lift_limit(prog, point.values, k)
        if gx is None:
            return None, None
        x_min = x - float(prog.g)
        for kappa in KAPPAS:
            xl = x_min + gx * (1.0 - kappa) if np.isfinite(gx) else cap
            xl = min(xl, x + (cap - x) * (1.0 - kappa))
            if not xl > x * (1.0 + 1e-12):
                return None, None
            prog2 = build(xl)
            ok, slack = _check_point(prog2, point.values, margin)
            finite = [v for v in slack.values() if np.isfinite(v)]
            entry = {label: xl, "status": "lifted", "t": None, "verdict": True if ok else None,
                     "lifted_from": x, "min_slack": min(finite) if finite else None,
                     "time_s": round(time.perf_counter() - t0, 4), "solver": "lift"}
            log.append(entry)
            if report is not None:
                report(entry, xl)
            if ok:
                # the solver attempts are those of the solve that produced the matrices
                return xl, _Point(prog2, point.values, point.t, slack, "lifted",
                                  list(point.attempts))
        return None, None

    return lift
