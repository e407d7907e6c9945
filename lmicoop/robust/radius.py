"""Robustness radius of a robust CORP design: how far the perturbation may grow (ch. 3).

:func:`stability_limit_along` finds the exact first ``t`` at which ``A0 + t A1`` stops being
Hurwitz (eigenvalue crossing, bracketed and refined); :func:`certify_common_lyapunov`
certifies a common Lyapunov matrix on the vertices of the perturbation box up to a radius;
:func:`check_robust` adds the ch. 3 assumptions ((3.7), Remark 3.4.1, 3.5.1) to the ch. 2
report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
from scipy.optimize import brentq

from .. import sdp
from ..corp.checks import CheckItem, CheckReport, _failures_item, _pbh_failures, check
from ..corp.stabilize import spectral_abscissa
from ..model.problems import CORP
from .internal_model import exosystem_spectrum_on_axis, internal_model, internal_model_checks

__all__ = [
    "check_robust", "StabilityLimit", "stability_limit_along", "AgentRobustness",
    "certify_common_lyapunov",
]


# --------------------------------------------------------------------------------------
# exact limit along a ray (eigenvalue path + root-crossing refinement)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StabilityLimit:
    """First loss of stability of ``A0 + t A1`` for ``t`` in ``(0, t_max]``.

    Attributes
    ----------
    t_star : float
        Crossing value (``inf`` when the path stays Hurwitz on the whole grid).
    omega : float or None
        ``|Im lambda|`` of the crossing eigenvalue (0 for a real crossing).
    speed : float or None
        ``d Re(lambda) / dt`` at the crossing (first-order eigenvalue perturbation).
    t_max : float
    t, abscissa : ndarray
        The sampled eigenvalue path (spectral abscissa), for plots.
    """

    t_star: float
    omega: float | None
    speed: float | None
    t_max: float
    t: np.ndarray
    abscissa: np.ndarray

    @property
    def found(self) -> bool:
        return math.isfinite(self.t_star)


def stability_limit_along(A0: np.ndarray, A1: np.ndarray, *, t_max: float, grid: int = 1200
                          ) -> StabilityLimit:
    """Exact stability limit of ``A0 + t A1`` along ``t >= 0``.

    The spectral abscissa is sampled on ``grid`` points of ``[0, t_max]``; the first sign
    change is bracketed and refined by Brent's method on the abscissa and then by Newton
    steps on the real part of the crossing eigenvalue, ``d lambda/dt = v^H A1 u /
    (v^H u)`` (left/right eigenvectors).  A loss of stability shorter than the grid step
    can be missed; the grid is reported with the result.
    """
    t = np.linspace(0.0, t_max, grid + 1)
    absc = np.array([spectral_abscissa(A0 + tk * A1) for tk in t])
    if absc[0] >= 0:
        return StabilityLimit(0.0, None, None, t_max, t, absc)
    idx = np.flatnonzero(absc >= 0)
    if idx.size == 0:
        return StabilityLimit(math.inf, None, None, t_max, t, absc)
    k = int(idx[0])
    def f(s):
        return spectral_abscissa(A0 + s * A1)

    ts = brentq(f, t[k - 1], t[k], xtol=1e-15, rtol=1e-15, maxiter=200)
    speed = omega = None
    for _ in range(4):
        lam, V = np.linalg.eig(A0 + ts * A1)
        j = int(np.argmax(lam.real))
        lamL, W = np.linalg.eig((A0 + ts * A1).conj().T)
        jl = int(np.argmin(np.abs(lamL.conj() - lam[j])))
        u, v = V[:, j], W[:, jl]
        den = v.conj() @ u
        if abs(den) < 1e-14:
            break
        dl = (v.conj() @ A1 @ u) / den
        speed, omega = float(dl.real), float(abs(lam[j].imag))
        if dl.real <= 0:
            break
        tn = ts - lam[j].real / dl.real
        if not (t[k - 1] <= tn <= t[k]) or abs(f(tn)) >= abs(f(ts)):
            break
        ts = tn
    return StabilityLimit(float(ts), omega, speed, t_max, t, absc)


# --------------------------------------------------------------------------------------
# common Lyapunov matrix over the vertices (bisection on eps)
# --------------------------------------------------------------------------------------
def _vertex_lmi(mats: list, solvers) -> tuple:
    """Feasibility of ``I <= Y <= 1e6 I``, ``sym(Y A_v) <= -I`` at every vertex ``v``.

    Returns ``(verdict, Y)`` with verdict True (candidate passes the solver-free check),
    False (the solver proved infeasibility) or None (unknown).
    """
    n = mats[0].shape[0]
    Y = cp.Variable((n, n), symmetric=True)
    cons = [Y >> np.eye(n), Y << 1e6 * np.eye(n)]
    for Av in mats:
        cons.append(sdp.sym(Y @ Av) << -np.eye(n))
    res = sdp.solve(None, cons, variables={"Y": Y}, solvers=solvers)
    if res.status == "infeasible":
        return False, None
    if not res.ok or "Y" not in res.values:
        return None, None
    Yv = res.values["Y"]
    Yv = (Yv + Yv.T) / 2
    if np.min(np.linalg.eigvalsh(Yv)) <= 0:
        return None, None
    for Av in mats:
        if np.max(np.linalg.eigvalsh(Yv @ Av + Av.T @ Yv)) >= 0:
            return None, None
    return True, Yv


def certify_common_lyapunov(A0: np.ndarray, rays: list, *, lo: float, hi: float,
                            rtol: float = 1e-3, solvers=("CLARABEL",)) -> sdp.BisectionResult:
    """Largest ``eps`` in ``[lo, hi]`` with a common Lyapunov matrix at ``A0 + eps A1_v``.

    ``rays`` are the matrices ``A1_v`` (one per vertex ``v`` of ``U``; ``A_c`` is affine,
    so the vertex of ``eps U`` is ``A0 + eps A1_v``).  Uses :func:`lmicoop.sdp.bisect`
    (unknown counts as not verified); the payload is the Lyapunov matrix ``Y``.
    """
    def test(eps):
        return _vertex_lmi([A0 + eps * A1 for A1 in rays], solvers)

    return sdp.bisect(test, lo, hi, rtol=rtol, max_steps=30)


@dataclass(frozen=True)
class AgentRobustness:
    """Robustness of one agent's loop against ``eps * U``.

    Attributes
    ----------
    agent : int
    given_abscissa : float or None
        Spectral abscissa of ``A_c_i`` under the given perturbation (None: none given).
    given_limit : StabilityLimit or None
        Exact limit along the given perturbation (``t = 1`` is the given one).
    vertex_limits : tuple of StabilityLimit
        Exact limits along the rays through the vertices of ``U``.
    eps_exact : float
        Smallest vertex-ray limit: the exact robustness limit of ``eps U`` when at most
        one parameter touches the loop (``exact`` True), else an upper bound.  ``inf``
        when no ray loses stability up to the search bound.
    exact : bool
    eps_certified : float or None
        Largest ``eps`` certified by the common Lyapunov matrix ``Y`` (None: not even the
        lower end of the search interval; ``inf``: the loop is not perturbed at all).
    Y : ndarray or None
    vertices : tuple of dict
        ``{generator index: theta}`` per vertex.
    rays : tuple of ndarray
        ``A1_v`` with ``A_c_i(eps v) = A0 + eps A1_v``.
    steps : list
        Bisection steps (provenance).
    segment : SegmentMargin or None
        One uncertain parameter: the exact margin by the guardian map
        (:mod:`lmicoop.robust.segment`), ``segment.certified <= exact <= segment.refuted``
        (both sides certified in the design's certificate); None with several parameters.
    """

    agent: int
    given_abscissa: float | None
    given_limit: StabilityLimit | None
    vertex_limits: tuple
    eps_exact: float
    exact: bool
    eps_certified: float | None
    Y: np.ndarray | None
    vertices: tuple
    rays: tuple
    steps: list = field(default_factory=list)
    segment: object = None

    @property
    def eps_lower(self) -> float | None:
        """Best certified ``eps``: the exact segment decision where it applies, else the
        common-Lyapunov value."""
        vals = [v for v in (self.eps_certified,
                            None if self.segment is None else self.segment.certified)
                if v is not None]
        return max(vals) if vals else None

    @property
    def eps_refuted(self) -> float | None:
        """Proved unstable beyond (None: nothing refuted in the searched range)."""
        return None if self.segment is None else self.segment.refuted

    @property
    def given_hurwitz(self) -> bool | None:
        return None if self.given_abscissa is None else self.given_abscissa < 0


# --------------------------------------------------------------------------------------
# checks
# --------------------------------------------------------------------------------------
def check_robust(problem: CORP, *, feedback: str = "state", ims=None) -> CheckReport:
    """Standing assumptions of Chapter 3 as a :class:`~lmicoop.corp.checks.CheckReport`.

    Assumption 2.3.1 (exact, on the minimal polynomial), 2.3.2, the rank condition (3.7),
    the augmented pair of Remark 3.4.1, 2.3.3-2.3.5, the spanning tree and, for output
    feedback, Assumption 3.5.1 ((A_i, C_i) detectable: the measurement is ``y_i = C_i x_i``).
    """
    base = check(problem, feedback="state")
    ok_axis, off = exosystem_spectrum_on_axis(problem.S)
    reason = "" if ok_axis else (
        "eigenvalue(s) " + ", ".join(sorted({f"{z.real:g}{z.imag:+g}j" for z in off}))
        + " of S are off the imaginary axis (exact test on the minimal polynomial)")
    items = [CheckItem("exosystem spectrum on the imaginary axis",
                       "Assumption 2.3.1 (exact)", ok_axis, reason),
             base["(A_i, B_i) stabilizable"]]
    if ims is None:
        ims = [internal_model(problem.S, ag.p) for ag in problem.agents]
    items += internal_model_checks(problem.agents, ims)
    for name in ("regulator equations solvable", "combined detectability of (S, col(Cw_active))",
                 "active agents strongly connected with a leader child",
                 "spanning tree rooted at the leader"):
        items.append(base[name])
    if feedback == "output":
        bad = _pbh_failures([(f"agent {i}", ag.A, ag.C) for i, ag in
                             enumerate(problem.agents, start=1)], "output")
        items.append(_failures_item("(A_i, C_i) detectable", "Assumption 3.5.1", bad,
                                    "(A_i, C_i) not detectable"))
    return CheckReport(tuple(items))
