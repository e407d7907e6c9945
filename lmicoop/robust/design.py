"""Robust CORP with a p-copy internal model (thesis Chapter 3).

Control laws
------------
State feedback (3.4) with the estimated error (3.6)::

    u_i = K1_i x_i + K2_i z_i,   z_i' = T1 z_i + T2 e^_i,   e^_i = C_i x_i + D_i u_i + F_i eta_i

Output feedback (3.19) with ``y_i = C*_i x_i`` and ``z_i = col(x^_i, zeta_i)``::

    u_i  = K1_i x^_i + K2_i zeta_i,          e^_i = y_i + F_i eta_i
    x^_i' = (A_i + B_i K1_i + J_i C_i) x^_i + B_i K2_i zeta_i - J_i e^_i + E_i eta_i
    zeta_i' = T1 zeta_i + T2 e^_i + T2 D_i u_i

The controller only knows the nominal matrices; the plant has ``A* = A + dA``,
``B* = B + dB``, ``E* = E + dE`` (3.2) and, after Fig. 3.2, ``C* , D*, F*``.  The
per-agent closed loops are (3.9) and (3.20)::

    (3.9)  A_c = [[A* + B* K1, B* K2], [T2 (C + D K1), T1 + T2 D K2]]
    (3.20) A_c = [[A*, B* K1, B* K2], [-J C*, A + B K1 + J C, B K2], [T2 C*, T2 D K1, T1 + T2 D K2]]

(in (3.20) the measurement ``y = C* x`` carries ``C*``; the thesis prints ``C`` because
its Section 3.5 first assumes ``C`` known).  Both are *affine* in the perturbation,
which is what makes the vertex LMI below a proof for a whole polytope.

What is certified
-----------------
- ``A_nc`` (3.8) and the nominal loop Hurwitz (Remark 3.4.1, (3.22)), with a decay rate;
- (a) the loop with the given perturbation (e.g. (3.27)) Hurwitz, by a Lyapunov matrix;
- (b) the largest ``eps`` (bisected with :func:`lmicoop.sdp.bisect`) such that one
  *common* Lyapunov matrix ``Y_i`` satisfies ``sym(Y_i A_c_i(v)) < 0`` at every vertex
  ``v`` of ``eps * U``: since ``A_c_i`` is affine in the perturbation, the inequality
  then holds on the whole polytope (quadratic stability).  This is a sufficient
  condition only;
- (c) not a certificate but a measurement: the exact limit along each vertex ray
  (for a single direction, the exact robustness limit) from the eigenvalue path and a
  root-crossing refinement, to show how conservative (b) is;
- the regulator-type equations (3.12)/(3.23) for the given perturbation and the
  residual error (3.26) ``e_i(t) -> R_i w(t)`` when ``C, D, F`` are uncertain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction

import cvxpy as cp
import numpy as np
from scipy.linalg import expm, solve_sylvester
from scipy.optimize import brentq

from .. import sdp
from ..certificate import Certificate
from ..claims import Claim, Constraint, number_str
from ..corp.checks import CheckItem, CheckReport, check, pbh_defects
from ..corp.evidence import lyapunov_evidence, margin_gt, margin_lt, sel
from ..corp.gains import observer_gains, per_agent
from ..corp.observer import design_observer, fit_lyapunov_for_observer, observer_error_matrix
from ..corp.stabilize import observer_gain, spectral_abscissa, state_feedback_gain
from ..errors import (
    AssumptionError,
    CertificateError,
    DimensionError,
    InputValueError,
)
from ..model.problems import CORP
from ..model.systems import Agent
from ..validation import check_matrix, check_options, check_scalar
from .internal_model import (
    InternalModel,
    augmented_pair,
    exosystem_spectrum_on_axis,
    internal_model,
    internal_model_checks,
)
from .uncertainty import Uncertainty

__all__ = [
    "RobustDesign",
    "design_robust_corp",
    "robust_closed_loop",
    "internal_model_gain",
    "check_robust",
    "RobustRegulatorSolution",
    "solve_robust_regulator",
    "ResidualError",
    "residual_error",
    "common_period",
    "StabilityLimit",
    "stability_limit_along",
    "AgentRobustness",
    "certify_common_lyapunov",
    "stability_keys",
]

#: Matrices whose perturbation changes the closed-loop matrix, per feedback.
_STAB_KEYS = {"state": ("A", "B"), "output": ("A", "B", "C")}

_OPTIONS = {
    "mu", "gains", "decay", "decay_J", "observer_decay", "gain_bound", "observer_gain_bound",
    "decay_fraction", "verify_mode", "check_assumptions", "eps_range", "eps_rtol",
    "limit_grid", "margin_solvers",
}


class _LazyExpr:
    """Defers importing the expression builders until a claim is built."""

    def __getattr__(self, name):
        from ..verification import expr

        return getattr(expr, name)


E = _LazyExpr()


def stability_keys(feedback: str) -> tuple:
    """Agent matrices whose uncertainty enters ``A_c`` ((3.9): A, B; (3.20): A, B, C)."""
    return _STAB_KEYS[feedback]


# --------------------------------------------------------------------------------------
# closed-loop matrices
# --------------------------------------------------------------------------------------
def _star(agent: Agent, delta: dict | None) -> dict:
    d = delta or {}
    return {k: getattr(agent, k) + d[k] if k in d else getattr(agent, k)
            for k in ("A", "B", "C", "D", "E", "F")}


def robust_closed_loop(agent: Agent, gains: dict, im: InternalModel, feedback: str,
                       delta: dict | None = None) -> np.ndarray:
    """Per-agent closed loop ``A_c_i`` (3.9) (state) or (3.20) (output feedback).

    Parameters
    ----------
    agent : Agent
        Nominal data.
    gains : dict
        ``K1`` (m x n), ``K2`` (m x n_z) and, for output feedback, ``J`` (n x p).
    im : InternalModel
    feedback : {"state", "output"}
    delta : dict, optional
        Perturbation ``{"A": dA, "B": dB, "C": dC, ...}``; ``None`` is the nominal loop,
        which for state feedback is ``A_nc`` of (3.8).
    """
    s = _star(agent, delta)
    A, B, C, D = agent.A, agent.B, agent.C, agent.D
    K1, K2 = gains["K1"], gains["K2"]
    T1, T2 = im.T1, im.T2
    if feedback == "state":
        return np.block([[s["A"] + s["B"] @ K1, s["B"] @ K2],
                         [T2 @ (C + D @ K1), T1 + T2 @ D @ K2]])
    J = gains["J"]
    return np.block([
        [s["A"], s["B"] @ K1, s["B"] @ K2],
        [-J @ s["C"], A + B @ K1 + J @ C, B @ K2],
        [T2 @ s["C"], T2 @ D @ K1, T1 + T2 @ D @ K2],
    ])


def _input_matrix(agent: Agent, gains: dict, im: InternalModel, feedback: str,
                  delta: dict | None) -> np.ndarray:
    """``B_c_i`` of (3.12) / (3.23)."""
    s = _star(agent, delta)
    if feedback == "state":
        return np.vstack([s["E"], im.T2 @ agent.F])
    return np.vstack([s["E"], agent.E - gains["J"] @ agent.F, im.T2 @ agent.F])


def _internal_output(agent: Agent, gains: dict, feedback: str, delta: dict | None) -> np.ndarray:
    """``C_c_i`` of (3.12)/(3.23): the map the internal model drives to ``-F_i`` (what it sees)."""
    s = _star(agent, delta)
    K1, K2, D = gains["K1"], gains["K2"], agent.D
    if feedback == "state":
        return np.hstack([agent.C + D @ K1, D @ K2])
    return np.hstack([s["C"], D @ K1, D @ K2])


def _actual_output(agent: Agent, gains: dict, feedback: str, delta: dict | None) -> np.ndarray:
    """The true regulated output map ``e_i = C_act x_c + F*_i w`` (with ``C*, D*``)."""
    s = _star(agent, delta)
    K1, K2 = gains["K1"], gains["K2"]
    if feedback == "state":
        return np.hstack([s["C"] + s["D"] @ K1, s["D"] @ K2])
    return np.hstack([s["C"], s["D"] @ K1, s["D"] @ K2])


# --------------------------------------------------------------------------------------
# regulator-type equations and the residual error
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobustRegulatorSolution:
    """Solution ``X_c`` of ``X_c S = A_c X_c + B_c`` ((3.12)/(3.23)) for one agent.

    Attributes
    ----------
    Xc : ndarray
        ``col(X_i, Z_i)``; for output feedback ``Z_i`` stacks ``(x^, zeta)`` rows.
    X, Z : ndarray
        Plant and controller parts.
    residual_state : float
        ``||X_c S - A_c X_c - B_c||_F``.
    residual_internal : float
        ``||C_c X_c + F||_F``, the internal-model identity (second line of (3.12)/(3.23)).
    """

    Xc: np.ndarray
    X: np.ndarray
    Z: np.ndarray
    residual_state: float
    residual_internal: float


def solve_robust_regulator(agent: Agent, gains: dict, im: InternalModel, S: np.ndarray,
                           feedback: str, delta: dict | None = None) -> RobustRegulatorSolution:
    """Solve the Sylvester equation ``X_c S = A_c X_c + B_c`` of (3.12) / (3.23).

    The solution is unique when ``A_c`` is Hurwitz and ``S`` has its spectrum on the
    imaginary axis (Lemma 3.4.1 / 3.5.1).  The internal model then forces
    ``C_c X_c + F = 0`` (reported as ``residual_internal``).
    """
    Ac = robust_closed_loop(agent, gains, im, feedback, delta)
    Bc = _input_matrix(agent, gains, im, feedback, delta)
    Xc = solve_sylvester(-Ac, S, Bc)
    r1 = float(np.linalg.norm(Xc @ S - Ac @ Xc - Bc))
    r2 = float(np.linalg.norm(_internal_output(agent, gains, feedback, delta) @ Xc + agent.F))
    n = agent.n
    return RobustRegulatorSolution(Xc=Xc, X=Xc[:n], Z=Xc[n:], residual_state=r1,
                                   residual_internal=r2)


def common_period(S: np.ndarray) -> tuple[float, bool]:
    """A common period of the oscillating modes of ``w' = S w``.

    Returns ``(T, exact)``; ``exact`` is False when the frequencies are not (close to)
    commensurate, in which case ``T`` is a long window (50 slowest periods).
    """
    freqs = sorted({round(abs(z.imag), 12) for z in np.linalg.eigvals(S) if abs(z.imag) > 1e-9})
    if not freqs:
        return 1.0, True
    w0 = freqs[0]
    L = 1
    for w in freqs[1:]:
        r = Fraction(w / w0).limit_denominator(64)
        if abs(float(r) - w / w0) > 1e-9 * (w / w0):
            return 50 * 2 * math.pi / w0, False
        L = L * r.denominator // math.gcd(L, r.denominator)
    return 2 * math.pi / w0 * L, True


@dataclass(frozen=True)
class ResidualError:
    """Steady-state regulated error ``e_i(t) -> R w(t)`` (eq. (3.26)) of one agent.

    Attributes
    ----------
    agent : int
    R : ndarray, shape (p, q)
        ``C_act X_c + F*``; for output feedback equal to ``[dD K1, dD K2] Z + dF`` (3.26).
    regulator : RobustRegulatorSolution
    period : float
        Common period of ``w`` used for the norms.
    """

    agent: int
    R: np.ndarray
    regulator: RobustRegulatorSolution
    S: np.ndarray
    period: float

    def signal(self, t: np.ndarray, w0) -> np.ndarray:
        """``R e^{S t} w0`` at the times ``t`` (shape ``(len(t), p)``)."""
        t = np.asarray(t, dtype=float)
        w0 = np.asarray(w0, dtype=float).ravel()
        return np.array([self.R @ (expm(self.S * tk) @ w0) for tk in t])

    def norms(self, w0=None, *, samples: int = 20000) -> dict:
        """Candidate norms of the residual, for comparison with the thesis.

        ``peak``: ``sup_t ||R w(t)||_inf`` (over one common period, refined);
        ``rms``: ``sqrt(mean_t ||R w(t)||_2^2)``; ``l2_period``: ``sqrt(int_0^T ||R w||^2)``;
        ``coef_inf``, ``coef_fro``, ``coef_max``: matrix norms of ``R`` itself
        (independent of ``w0``).  ``w0`` defaults to all ones.
        """
        q = self.S.shape[0]
        w0 = np.ones(q) if w0 is None else np.asarray(w0, dtype=float).ravel()
        T = self.period
        dt = T / samples
        Phi = expm(self.S * dt)
        W = np.empty((samples, q))
        w = w0.copy()
        for k in range(samples):
            W[k] = w
            w = Phi @ w
        e = W @ self.R.T
        a = np.max(np.abs(e), axis=1)
        k = int(np.argmax(a))
        peak = float(a[k])
        # refine the peak by golden-section search around the best sample
        lo, hi = (k - 1) * dt, (k + 1) * dt
        def f(t):
            return -float(np.max(np.abs(self.R @ (expm(self.S * t) @ w0))))

        g = (math.sqrt(5) - 1) / 2
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = f(x1), f(x2)
        for _ in range(60):
            if f1 < f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = f(x1)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = f(x2)
        peak = max(peak, -f1, -f2)
        ms = float(np.mean(np.sum(e**2, axis=1)))
        return {
            "peak": peak,
            "rms": math.sqrt(ms),
            "l2_period": math.sqrt(ms * T),
            "coef_inf": float(np.max(np.sum(np.abs(self.R), axis=1))),
            "coef_fro": float(np.linalg.norm(self.R)),
            "coef_max": float(np.max(np.abs(self.R))),
        }


def residual_error(agent: Agent, gains: dict, im: InternalModel, S: np.ndarray, feedback: str,
                   delta: dict | None, *, who: int = 1) -> ResidualError:
    """Residual regulated error (3.26) for the perturbation ``delta`` (needs ``A_c`` Hurwitz)."""
    reg = solve_robust_regulator(agent, gains, im, S, feedback, delta)
    Fs = _star(agent, delta)["F"]
    R = _actual_output(agent, gains, feedback, delta) @ reg.Xc + Fs
    T, _ = common_period(S)
    return ResidualError(agent=who, R=R, regulator=reg, S=np.asarray(S, dtype=float), period=T)


# --------------------------------------------------------------------------------------
# gains
# --------------------------------------------------------------------------------------
def internal_model_gain(agent: Agent, im: InternalModel, *, decay: float = 0.5,
                        gain_bound: float | None = None, who: str = "agent"
                        ) -> tuple[np.ndarray, np.ndarray]:
    """``K1, K2`` with ``A_nc`` (3.8) Hurwitz with decay rate ``decay`` (Remark 3.4.1).

    The LMI of :func:`lmicoop.corp.stabilize.state_feedback_gain` on the augmented
    pair ``([[A, 0], [T2 C, T1]], [[B], [T2 D]])``: ``Aa Q + Q Aa^T + Ba Y + Y^T Ba^T +
    2 decay Q < 0``, ``Q >= I``, ``K = Y Q^{-1} = [K1, K2]``, minimising ``||K||_2``.
    """
    Aa, Ba = augmented_pair(agent, im)
    K = state_feedback_gain(Aa, Ba, decay=decay, gain_bound=gain_bound, who=who)
    return K[:, :agent.n], K[:, agent.n:]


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
        bad = []
        for i, ag in enumerate(problem.agents, start=1):
            d = pbh_defects(ag.A, ag.C, side="output", unstable_only=True)
            if d:
                bad.append(f"agent {i} at eigenvalue(s) {', '.join(f'{z:.4g}' for z in d)}")
        items.append(CheckItem("(A_i, C_i) detectable", "Assumption 3.5.1", not bad,
                               "" if not bad else "(A_i, C_i) not detectable: " + "; ".join(bad)))
    return CheckReport(tuple(items))


# --------------------------------------------------------------------------------------
# certificate claims
# --------------------------------------------------------------------------------------
def _matpow(name: str, k: int, q: int) -> dict:
    if k == 0:
        return E.eye(q)
    if k == 1:
        return E.mat(name)
    return E.matmul(*[E.mat(name)] * k)


def _loop_tree(i: int, feedback: str, p: int, pert: dict) -> dict:
    """Tree of ``A_c_i`` (3.9)/(3.20) with perturbation trees ``pert[key]`` (or absent)."""
    def star(key):
        base = E.mat(f"{key}_{i}")
        return E.add(base, pert[key]) if pert.get(key) is not None else base

    A, B, C, D = (E.mat(f"{k}_{i}") for k in "ABCD")
    K1, K2 = E.mat(f"K1_{i}"), E.mat(f"K2_{i}")
    T1 = E.kron(E.eye(p), E.mat("gamma"))
    T2 = E.kron(E.eye(p), E.mat("beta"))
    As, Bs = star("A"), star("B")
    if feedback == "state":
        return E.block([
            [E.add(As, E.matmul(Bs, K1)), E.matmul(Bs, K2)],
            [E.matmul(T2, E.add(C, E.matmul(D, K1))), E.add(T1, E.matmul(T2, D, K2))],
        ])
    J = E.mat(f"J_{i}")
    Cs = star("C")
    return E.block([
        [As, E.matmul(Bs, K1), E.matmul(Bs, K2)],
        [E.neg(E.matmul(J, Cs)), E.add(A, E.matmul(B, K1), E.matmul(J, C)), E.matmul(B, K2)],
        [E.matmul(T2, Cs), E.matmul(T2, D, K1), E.add(T1, E.matmul(T2, D, K2))],
    ])


def _hurwitz(name, ref, statement, Xname, tree, A, X, alpha=None, values=None) -> Claim:
    """``X > 0`` and ``sym(X A) (+ 2 alpha X) < 0`` with margins from the float data."""
    F = X @ A + A.T @ X
    dec = E.sym(E.matmul(E.mat(Xname), tree))
    if alpha is not None:
        aname, aval = alpha
        F = F + 2 * aval * X
        dec = E.add(dec, E.kron(E.scale(2, E.mat(aname)), E.mat(Xname)))
    return Claim(name=name, reference=ref, statement=statement, kind="hurwitz",
                 values=values or {},
                 constraints=(Constraint("lyapunov_pos", E.mat(Xname), ">",
                                         number_str(margin_gt(X))),
                              Constraint("lyapunov_decrease", dec, "<",
                                         number_str(margin_lt(F)))))


def _observer_tree(problem: CORP) -> dict:
    """``I kron S - mu blkdiag(a_i0 G_i Cw_i) - mu (L_f kron I_q)`` (eqs. (2.10), (2.14))."""
    N, q = problem.N, problem.q
    blocks = []
    for i, ag in enumerate(problem.agents, start=1):
        if ag.measures_leader:
            blocks.append(E.kron(E.mat("mu"), E.kron(sel("Adj", [i], [0]),
                                                     E.matmul(E.mat(f"G_{i}"),
                                                              E.mat(f"Cw_{i}")))))
        else:
            blocks.append(E.zeros(q, q))
    Lf = {"op": "laplacian", "arg": sel("Adj", list(range(1, N + 1)), list(range(1, N + 1)))}
    return E.sub(E.sub(E.kron(E.eye(N), E.mat("S")), E.blkdiag(*blocks)),
                 E.kron(E.mat("mu"), E.kron(Lf, E.eye(q))))


def _tol(*norms: float) -> float:
    return 1e-9 * max(1.0, *norms)


def robust_claims(problem: CORP, feedback: str, ims, gains, mu: float, P, observer_M,
                  uncertainty: Uncertainty | None, robustness, residuals, *,
                  decay_fraction: float = 0.5) -> tuple[dict, list, dict]:
    """``(matrices, claims, values)`` of a robust CORP certificate (see module docstring).

    Every claim is an inequality or residual over the stored nominal data, gains,
    internal model and perturbation generators, so tampering with any of them (or with
    ``eps_i``, or with a Lyapunov matrix) changes what the verifier checks.
    """
    S = problem.S
    q = problem.q
    im0 = ims[0]
    d = im0.degree
    mats: dict = {"S": S, "gamma": im0.gamma, "beta": im0.beta,
                  "mcoef": np.array([[float(c) for c in im0.coefficients]]),
                  "Adj": problem.graph.adjacency, "mu": np.array([[mu]])}
    if P is not None:
        mats["P"] = P
    claims: list = []
    values: dict = {}
    # internal model: companion of the minimal polynomial, m(S) = 0
    if d > 1:
        comp = E.block([[E.zeros(d - 1, 1), E.eye(d - 1)],
                        [E.neg(sel("mcoef", [0], [0])),
                         E.neg(sel("mcoef", [0], list(range(1, d))))]])
        unit = E.block([[E.zeros(d - 1, 1)], [E.eye(1)]])
    else:
        comp, unit = E.neg(E.mat("mcoef")), E.eye(1)
    mS = E.add(_matpow("S", d, q), *[E.kron(sel("mcoef", [0], [k]), _matpow("S", k, q))
                                     for k in range(d)])
    sn = float(np.linalg.norm(S, 2)) if S.size else 0.0
    tol_m = _tol(sn**d, *(abs(float(c)) * sn**k for k, c in enumerate(im0.coefficients)))
    claims.append(Claim(
        name="internal_model", reference="eq. (3.5), Remark 3.4.1", kind="residual",
        statement=(f"gamma is the companion matrix of m(s) = {im0.polynomial} (coefficients "
                   "mcoef), beta the last unit vector, and m(S) = 0; T1 = I_p kron gamma and "
                   "T2 = I_p kron beta enter every closed-loop claim"),
        constraints=(Constraint("companion", E.sub(E.mat("gamma"), comp), "norm<=", "1e-12"),
                     Constraint("input_vector", E.sub(E.mat("beta"), unit), "norm<=", "1e-12"),
                     Constraint("annihilates_S", mS, "norm<=", number_str(tol_m)))))
    # observer error dynamics (2.10), (2.14)
    for i, ag in enumerate(problem.agents, start=1):
        if ag.measures_leader:
            mats[f"Cw_{i}"] = ag.Cw
            mats[f"G_{i}"] = gains[i - 1]["G"]
    XO = lyapunov_evidence(observer_M)
    mats["XO"] = XO
    claims.append(_hurwitz(
        "observer_error_hurwitz", "Lemma 2.4.3, eqs. (2.10), (2.14); A_c4 of Section 3.4",
        "the distributed observer error matrix A_c4 (all agents) is Hurwitz, so eta_i -> w",
        "XO", _observer_tree(problem), observer_M, XO))
    keys = stability_keys(feedback)
    eps_cert_all = []
    for i, (ag, g, im) in enumerate(zip(problem.agents, gains, ims), start=1):
        p = im.p
        mats.update({f"A_{i}": ag.A, f"B_{i}": ag.B, f"C_{i}": ag.C, f"D_{i}": ag.D,
                     f"E_{i}": ag.E, f"F_{i}": ag.F, f"K1_{i}": g["K1"], f"K2_{i}": g["K2"]})
        if feedback == "output":
            mats[f"J_{i}"] = g["J"]
        # (3.8) A_nc Hurwitz with decay
        Anc = robust_closed_loop(ag, g, im, "state")
        a = spectral_abscissa(Anc)
        alpha = decay_fraction * -a
        Xn = lyapunov_evidence(Anc, alpha)
        mats[f"XN_{i}"] = Xn
        mats[f"alphaN_{i}"] = np.array([[alpha]])
        claims.append(_hurwitz(
            f"Anc_{i}_hurwitz", "Remark 3.4.1, eq. (3.8)",
            f"A_nc_{i} = [[A+BK1, BK2], [T2(C+DK1), T1+T2DK2]] is Hurwitz with decay rate "
            f"alphaN_{i}", f"XN_{i}", _loop_tree(i, "state", p, {}), Anc, Xn,
            alpha=(f"alphaN_{i}", alpha), values={"decay_rate": alpha}))
        if feedback == "output":
            A0 = robust_closed_loop(ag, g, im, "output")
            a0 = spectral_abscissa(A0)
            al0 = decay_fraction * -a0
            X0 = lyapunov_evidence(A0, al0)
            mats[f"X0_{i}"] = X0
            mats[f"alpha0_{i}"] = np.array([[al0]])
            claims.append(_hurwitz(
                f"nominal_loop_{i}_hurwitz", "eqs. (3.20), (3.22) with d_w = 0",
                f"the nominal output-feedback loop (3.20) of agent {i} is Hurwitz with decay "
                f"rate alpha0_{i}", f"X0_{i}", _loop_tree(i, "output", p, {}), A0, X0,
                alpha=(f"alpha0_{i}", al0), values={"decay_rate": al0}))
        if uncertainty is None:
            continue
        rob = robustness[i - 1]
        giv = uncertainty.given_for(i)
        for key, M in giv.items():
            mats[f"g{key}_{i}"] = M
        # (a) the given perturbation
        if rob.given_hurwitz:
            Ag = robust_closed_loop(ag, g, im, feedback, giv)
            Xg = lyapunov_evidence(Ag)
            mats[f"XG_{i}"] = Xg
            pert = {k: E.mat(f"g{k}_{i}") for k in giv if k in keys}
            claims.append(_hurwitz(
                f"perturbed_{i}_hurwitz",
                "Lemma 3.4.1 / 3.5.1 (eqs. (3.9) / (3.20)) for the given perturbation",
                f"with the given perturbation (g*_{i}) the closed loop of agent {i} is Hurwitz",
                f"XG_{i}", _loop_tree(i, feedback, p, pert), Ag, Xg,
                values={"abscissa_upper": rob.given_abscissa}))
            res = residuals[i - 1]
            if res is not None:
                reg = res.regulator
                mats[f"Xc_{i}"] = reg.Xc
                mats[f"Rres_{i}"] = res.R
                Bc_rows = [E.add(E.mat(f"E_{i}"), E.mat(f"gE_{i}")) if "E" in giv
                           else E.mat(f"E_{i}")]
                T2 = E.kron(E.eye(p), E.mat("beta"))
                if feedback == "output":
                    Bc_rows.append(E.sub(E.mat(f"E_{i}"),
                                         E.matmul(E.mat(f"J_{i}"), E.mat(f"F_{i}"))))
                Bc_rows.append(E.matmul(T2, E.mat(f"F_{i}")))
                Bc = E.block([[r] for r in Bc_rows])
                Xc = E.mat(f"Xc_{i}")
                r_state = E.sub(E.matmul(Xc, E.mat("S")),
                                E.add(E.matmul(_loop_tree(i, feedback, p, pert), Xc), Bc))

                def star(key, _i=i, _giv=giv):
                    base = E.mat(f"{key}_{_i}")
                    return E.add(base, E.mat(f"g{key}_{_i}")) if key in _giv else base

                K1, K2, D = E.mat(f"K1_{i}"), E.mat(f"K2_{i}"), E.mat(f"D_{i}")
                if feedback == "state":
                    Cint = E.block([[E.add(E.mat(f"C_{i}"), E.matmul(D, K1)), E.matmul(D, K2)]])
                    Cact = E.block([[E.add(star("C"), E.matmul(star("D"), K1)),
                                     E.matmul(star("D"), K2)]])
                else:
                    Cint = E.block([[star("C"), E.matmul(D, K1), E.matmul(D, K2)]])
                    Cact = E.block([[star("C"), E.matmul(star("D"), K1),
                                     E.matmul(star("D"), K2)]])
                r_int = E.add(E.matmul(Cint, Xc), E.mat(f"F_{i}"))
                r_res = E.sub(E.mat(f"Rres_{i}"), E.add(E.matmul(Cact, Xc), star("F")))
                Ac_f = robust_closed_loop(ag, g, im, feedback, giv)
                nrm = float(np.linalg.norm(Ac_f, 2) * np.linalg.norm(reg.Xc, 2))
                tol = number_str(_tol(nrm, float(np.linalg.norm(reg.Xc, 2))))
                ref = "eq. (3.12)" if feedback == "state" else "eq. (3.23)"
                claims.append(Claim(
                    name=f"regulator_{i}", reference=f"{ref}, eq. (3.26)", kind="residual",
                    statement=(f"Xc_{i} S = A_c Xc_{i} + B_c and C_c Xc_{i} + F_{i} = 0 for the "
                               f"given perturbation, and Rres_{i} = C_act Xc_{i} + F*_{i}; with "
                               f"perturbed_{i}_hurwitz, e_{i}(t) - Rres_{i} w(t) -> 0 "
                               "(residual error (3.26); zero when C, D, F are exact)"),
                    values={"residual_coef_fro": float(np.linalg.norm(res.R))},
                    constraints=(Constraint("sylvester", r_state, "norm<=", tol),
                                 Constraint("internal_model_identity", r_int, "norm<=", tol),
                                 Constraint("residual_map", r_res, "norm<=", tol))))
        # (b) common Lyapunov matrix over the vertices of eps U
        if rob.eps_certified is not None and math.isfinite(rob.eps_certified) \
                and rob.Y is not None:
            eps = rob.eps_certified
            mats[f"eps_{i}"] = np.array([[eps]])
            mats[f"Y_{i}"] = rob.Y
            rel = uncertainty.relevant(i, keys)
            for k in rel:
                for key, G in uncertainty.generators[k].for_agent(i).items():
                    if key in keys:
                        mats[f"d{key}_{i}_{k}"] = G
            A0 = robust_closed_loop(ag, g, im, feedback)
            cons = [Constraint("Y_pos", E.mat(f"Y_{i}"), ">", number_str(margin_gt(rob.Y)))]
            for vi, (v, A1) in enumerate(zip(rob.vertices, rob.rays)):
                pert = {}
                for key in keys:
                    terms = [E.scale(number_str(float(th)), E.mat(f"d{key}_{i}_{k}"))
                             for k, th in v.items()
                             if th != 0 and key in uncertainty.generators[k].for_agent(i)]
                    if terms:
                        pert[key] = E.kron(E.mat(f"eps_{i}"), E.add(*terms))
                Av = A0 + eps * A1
                F = rob.Y @ Av + Av.T @ rob.Y
                cons.append(Constraint(f"vertex_{vi}",
                                       E.sym(E.matmul(E.mat(f"Y_{i}"),
                                                      _loop_tree(i, feedback, p, pert))),
                                       "<", number_str(margin_lt(F))))
            vtxt = "; ".join("(" + ", ".join(f"{uncertainty.generators[k].name}={th:g}"
                                             for k, th in v.items()) + ")"
                             for v in rob.vertices)
            claims.append(Claim(
                name=f"robust_margin_{i}",
                reference="Lemma 3.4.1 / 3.5.1 (the neighbourhood W, quantified)",
                kind="lmi",
                statement=(f"every perturbation eps_{i} * theta with theta in U keeps the loop "
                           f"of agent {i} Hurwitz: Y_{i} > 0 and sym(Y_{i} A_c(v)) < 0 at every "
                           f"vertex v of eps_{i} U (common Lyapunov matrix; A_c is affine in the"
                           f" perturbation, so this covers the polytope). Vertices: {vtxt}")[:2000],
                values={"eps": eps},
                constraints=tuple(cons)))
            eps_cert_all.append(eps)
    values["eps_certified"] = min(eps_cert_all) if eps_cert_all else None
    return mats, claims, values


# --------------------------------------------------------------------------------------
# the design
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobustDesign:
    """A robust CORP design (Chapter 3) with its verified certificate.

    Attributes
    ----------
    problem : CORP
    feedback : {"state", "output"}
    internal_model : InternalModel
        Of agent 1 (all agents share it when their ``p`` agree).
    internal_models : tuple of InternalModel
        One per agent.
    mu : float
    gains : tuple of dict
        Per agent ``K1``, ``K2``, ``G`` and, for output feedback, ``J``.
    P : ndarray or None
        Lyapunov matrix of Lemma 2.4.3 (observer design).
    nominal_abscissa : tuple of float
        Spectral abscissa of the nominal loop per agent ((3.8) / (3.20) at ``d_w = 0``).
    observer_matrix : ndarray
        ``A_c4``, the observer error matrix of all agents.
    uncertainty : Uncertainty or None
    robustness : tuple of AgentRobustness
        Empty without uncertainty.
    residuals : tuple of (ResidualError or None)
        Residual (3.26) under the given perturbation (None when that loop is unstable).
    eps_certified : float or None
        Smallest certified ``eps`` over the agents (``inf``: no loop is perturbed).
    eps_exact : float or None
        Smallest exact (vertex-ray) limit over the agents.
    certificate : Certificate
    verification : VerificationReport
    report : CheckReport
    info : dict
    """

    problem: CORP
    feedback: str
    internal_model: InternalModel
    internal_models: tuple
    mu: float
    gains: tuple
    P: np.ndarray | None
    nominal_abscissa: tuple
    observer_matrix: np.ndarray
    uncertainty: Uncertainty | None
    robustness: tuple
    residuals: tuple
    eps_certified: float | None
    eps_exact: float | None
    certificate: Certificate
    verification: object
    report: CheckReport
    info: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        eps = "n/a" if self.eps_certified is None else f"{self.eps_certified:.4g}"
        ex = "n/a" if self.eps_exact is None else f"{self.eps_exact:.4g}"
        return (f"RobustDesign(feedback={self.feedback!r}, N={self.problem.N}, "
                f"internal model {self.internal_model.polynomial}, eps certified {eps}, "
                f"exact {ex}, verified={self.verification.ok})")


def _given(problem: CORP, gains: dict, feedback: str, ims) -> dict:
    check_options(gains, {"K1", "K2", "J", "G", "P"}, where="gains")
    N, q = problem.N, problem.q
    out = {}
    if ("K1" in gains) != ("K2" in gains):
        raise InputValueError("gains: give K1 and K2 together (K2 acts on the internal model "
                              "state, it is not the ch. 2 feedforward gain)")
    if "K1" in gains:
        K1s, K2s = per_agent(gains["K1"], N, "K1"), per_agent(gains["K2"], N, "K2")
        for i, (ag, im, K1, K2) in enumerate(zip(problem.agents, ims, K1s, K2s), start=1):
            if K1.shape != (ag.m, ag.n):
                raise DimensionError(f"K1 of agent {i} must be {ag.m}x{ag.n}, got "
                                     f"{K1.shape[0]}x{K1.shape[1]}")
            if K2.shape != (ag.m, im.nz):
                raise DimensionError(f"K2 of agent {i} must be {ag.m}x{im.nz} (n_z = p x deg m "
                                     f"= {im.nz}), got {K2.shape[0]}x{K2.shape[1]}")
        out["K1"], out["K2"] = K1s, K2s
    if "J" in gains:
        Js = per_agent(gains["J"], N, "J")
        for i, (ag, Ji) in enumerate(zip(problem.agents, Js), start=1):
            if Ji.shape == (ag.p, ag.n) and ag.p != ag.n:
                Ji = Ji.T
                Js[i - 1] = Ji
            if Ji.shape != (ag.n, ag.p):
                raise DimensionError(f"J of agent {i} must be {ag.n}x{ag.p}, got "
                                     f"{Ji.shape[0]}x{Ji.shape[1]}")
        out["J"] = Js
    if "G" in gains:
        out["G"] = observer_gains(problem, gains["G"])
    if "P" in gains:
        out["P"] = check_matrix(gains["P"], name="P", shape=(q, q), symmetric=True)
    return out


def _robustness(problem, feedback, ims, gains, unc: Uncertainty, *, eps_lo, eps_hi, rtol,
                grid, solvers) -> tuple:
    keys = stability_keys(feedback)
    out = []
    for i, (ag, g, im) in enumerate(zip(problem.agents, gains, ims), start=1):
        A0 = robust_closed_loop(ag, g, im, feedback)
        giv = unc.given_for(i)
        gabs = glim = None
        if giv:
            Ag = robust_closed_loop(ag, g, im, feedback, giv)
            gabs = spectral_abscissa(Ag)
            if any(k in keys for k in giv):
                glim = stability_limit_along(A0, Ag - A0, t_max=max(eps_hi, 1.0), grid=grid)
        rel = unc.relevant(i, keys)
        if not rel:
            out.append(AgentRobustness(i, gabs, glim, (), math.inf, True, math.inf, None,
                                       (), (), []))
            continue
        verts = unc.vertices(i, keys)
        rays, vlims, vkeep = [], [], []
        for v in verts:
            dv = unc.realize(i, v, 1.0)
            A1 = robust_closed_loop(ag, g, im, feedback, dv) - A0
            rays.append(A1)
            vkeep.append(v)
            if np.any(A1 != 0):
                vlims.append(stability_limit_along(A0, A1, t_max=eps_hi, grid=grid))
        eps_exact = min((lim.t_star for lim in vlims), default=math.inf)
        hi = min(eps_hi, eps_exact)
        steps, Y, eps_c = [], None, None
        if hi > eps_lo:
            b = certify_common_lyapunov(A0, rays, lo=eps_lo, hi=hi, rtol=rtol, solvers=solvers)
            steps = b.steps
            if b.best is not None:
                eps_c, Y = float(b.best), b.best_payload
        out.append(AgentRobustness(i, gabs, glim, tuple(vlims), float(eps_exact), len(rel) <= 1,
                                   eps_c, Y, tuple(vkeep), tuple(rays), steps))
    return tuple(out)


def design_robust_corp(problem: CORP, feedback: str = "state",
                       uncertainty: Uncertainty | None = None, **options) -> RobustDesign:
    """Design (or check given) internal-model gains for the robust CORP (Chapter 3).

    Flow: checks (Assumptions 2.3.1-2.3.5, (3.7), Remark 3.4.1, 3.5.1) -> internal model
    (3.5) -> ``K1, K2`` (LMI with decay on the augmented pair), ``J`` (output feedback),
    ``G_i, P`` (Lemma 2.4.3) -> with an uncertainty: the given perturbation, exact limits
    along the vertex rays, certified ``eps`` (common Lyapunov matrix, bisection), the
    residual error (3.26) -> certificate -> verification without solver.

    Parameters
    ----------
    problem : CORP
        Nominal data (``A_i, B_i, E_i, C_i, D_i, F_i``, ``Cw_i``, digraph).
    feedback : {"state", "output"}
        State feedback (3.4) or output feedback (3.19) with ``y_i = C*_i x_i``.
    uncertainty : Uncertainty, optional
        Perturbation set ``eps U`` and the given perturbation (e.g. (3.27)).
    mu : float, default 1.0
        Observer coupling gain of (2.4)-(2.5).
    gains : dict, optional
        Gains to *check* instead of design: ``K1`` and ``K2`` together (one matrix for
        all agents or a list), ``J``, ``G`` (list per agent, ``q x p_i``), ``P``.
    decay : float, default 0.5
        Decay rate imposed on ``A_nc`` (3.8) when designing ``K1, K2``.
    decay_J : float, default 2.0
        Decay rate of ``A_i + J_i C_i`` when designing ``J``.
    observer_decay, observer_gain_bound : float, default 1.0, 20.0
        Options of :func:`~lmicoop.corp.observer.design_observer`.
    gain_bound : float, optional
        Bound on ``||[K1, K2]||_2`` in the gain LMI (default: minimised, unbounded).
    decay_fraction : float, default 0.5
        Certified decay rate of the nominal loops as a fraction of the true one.
    eps_range : (float, float), default (0.0, 10.0)
        Search interval of the margin ``eps`` (``0 <= lo < hi``); the exact limits are
        searched up to ``hi`` too.
    eps_rtol : float, default 1e-3
        Relative bracket width at which the bisection stops.
    limit_grid : int, default 1200
        Points of the eigenvalue path per ray.
    margin_solvers : tuple of str, default ("CLARABEL",)
        Solvers for the bisection LMIs (an inaccurate answer counts as not verified).
    verify_mode : {"exact", "fast", "auto"}, default "exact"
    check_assumptions : bool, default True

    Returns
    -------
    RobustDesign

    Raises
    ------
    AssumptionError, InfeasibleError, SolverError, DimensionError, InputValueError,
    CertificateError

    Examples
    --------
    >>> import lmicoop as lc  # doctest: +SKIP
    >>> from lmicoop.robust.thesis import ch3_problem, ch3_uncertainty  # doctest: +SKIP
    >>> d = design_robust_corp(ch3_problem(), "output", ch3_uncertainty())  # doctest: +SKIP
    >>> d.verification.ok, d.eps_certified <= d.eps_exact  # doctest: +SKIP
    (True, True)
    """
    check_options(options, _OPTIONS, where="design_robust_corp")
    if not isinstance(problem, CORP):
        raise InputValueError("design_robust_corp needs an lmicoop.CORP problem")
    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    if uncertainty is not None:
        if not isinstance(uncertainty, Uncertainty):
            raise InputValueError("uncertainty must be an lmicoop Uncertainty (see "
                                  "Uncertainty.along / Uncertainty.boxes)")
        uncertainty.check_problem(problem)
    mu = check_scalar(options.get("mu", 1.0), name="mu", low=0.0, strict_low=True)
    decay = check_scalar(options.get("decay", 0.5), name="decay", low=0.0)
    decay_J = check_scalar(options.get("decay_J", 2.0), name="decay_J", low=0.0)
    obs_decay = check_scalar(options.get("observer_decay", 1.0), name="observer_decay",
                             low=0.0, strict_low=True)
    obs_bound = check_scalar(options.get("observer_gain_bound", 20.0),
                             name="observer_gain_bound", low=0.0, strict_low=True)
    gain_bound = options.get("gain_bound")
    if gain_bound is not None:
        gain_bound = check_scalar(gain_bound, name="gain_bound", low=0.0, strict_low=True)
    frac = check_scalar(options.get("decay_fraction", 0.5), name="decay_fraction", low=0.0,
                        high=0.99, strict_low=True)
    er = options.get("eps_range", (0.0, 10.0))
    if not isinstance(er, list | tuple) or len(er) != 2:
        raise InputValueError(f"eps_range must be a pair (lo, hi), got {er!r}")
    eps_lo = check_scalar(er[0], name="eps_range lo")
    eps_hi = check_scalar(er[1], name="eps_range hi")
    if eps_lo < 0 or eps_hi < 0:
        raise InputValueError(f"eps_range ({eps_lo:g}, {eps_hi:g}) is negative: eps scales "
                              "the uncertainty set and must be >= 0")
    if not eps_lo < eps_hi:
        raise InputValueError(f"eps_range needs lo < hi, got ({eps_lo:g}, {eps_hi:g})")
    rtol = check_scalar(options.get("eps_rtol", 1e-3), name="eps_rtol", low=0.0,
                        strict_low=True)
    grid = options.get("limit_grid", 1200)
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 10:
        raise InputValueError(f"limit_grid must be an integer >= 10, got {grid!r}")
    solvers = tuple(options.get("margin_solvers", ("CLARABEL",)))
    vmode = options.get("verify_mode", "exact")
    if vmode not in ("exact", "fast", "auto"):
        raise InputValueError(f"verify_mode must be 'exact', 'fast' or 'auto', got {vmode!r}")

    by_p: dict = {}
    ims = []
    for ag in problem.agents:
        if ag.p not in by_p:
            by_p[ag.p] = internal_model(problem.S, ag.p)
        ims.append(by_p[ag.p])
    report = check_robust(problem, feedback=feedback, ims=ims)
    if options.get("check_assumptions", True) and not report.ok:
        fails = report.failures
        more = "" if len(fails) == 1 else "; also failing: " + ", ".join(f.name for f in fails[1:])
        raise AssumptionError(report.first_failure() + more, report)
    given = _given(problem, options.get("gains") or {}, feedback, ims)

    gains = []
    for i, (ag, im) in enumerate(zip(problem.agents, ims), start=1):
        if "K1" in given:
            K1, K2 = given["K1"][i - 1], given["K2"][i - 1]
        else:
            K1, K2 = internal_model_gain(ag, im, decay=decay, gain_bound=gain_bound,
                                         who=f"agent {i}")
        g = {"K1": np.asarray(K1), "K2": np.asarray(K2)}
        if feedback == "output":
            g["J"] = np.asarray(given["J"][i - 1]) if "J" in given else \
                observer_gain(ag.A, ag.C, decay=decay_J, who=f"agent {i}")
        gains.append(g)
    info: dict = {}
    if "G" in given:
        G = given["G"]
        P = given.get("P")
        if P is None:
            P = fit_lyapunov_for_observer(problem, G, mu)
        info["observer"] = "given gains"
    else:
        od = design_observer(problem, mu=mu, gain_bound=obs_bound, max_decay=obs_decay)
        G, P = od.G, given.get("P", od.P)
        info["observer"] = {"decay_R": od.decay_R}
    for g, Gi in zip(gains, G):
        g["G"] = np.asarray(Gi)
    M = observer_error_matrix(problem, G, mu)
    if not spectral_abscissa(M) < 0:
        raise CertificateError(f"the observer error matrix A_c4 is not Hurwitz (abscissa "
                               f"{spectral_abscissa(M):.4g}); no certificate can be written")
    nom = []
    for i, (ag, g, im) in enumerate(zip(problem.agents, gains, ims), start=1):
        for fb in ("state", feedback):
            a = spectral_abscissa(robust_closed_loop(ag, g, im, fb))
            if not a < 0:
                what = "A_nc (3.8)" if fb == "state" else "the nominal loop (3.20)"
                raise CertificateError(f"agent {i}: {what} is not Hurwitz (abscissa {a:.4g}); "
                                       "no certificate can be written")
        nom.append(spectral_abscissa(robust_closed_loop(ag, g, im, feedback)))

    robustness, residuals = (), ()
    if uncertainty is not None:
        robustness = _robustness(problem, feedback, ims, gains, uncertainty, eps_lo=eps_lo,
                                 eps_hi=eps_hi, rtol=rtol, grid=grid, solvers=solvers)
        res = []
        for i, (ag, g, im, rob) in enumerate(zip(problem.agents, gains, ims, robustness),
                                            start=1):
            if rob.given_hurwitz is False:
                res.append(None)
            else:
                res.append(residual_error(ag, g, im, problem.S, feedback,
                                          uncertainty.given_for(i), who=i))
        residuals = tuple(res)

    mats, claims, vals = robust_claims(problem, feedback, ims, gains, mu, P, M, uncertainty,
                                       robustness, residuals, decay_fraction=frac)
    eps_c = None
    eps_x = None
    if robustness:
        cs = [r.eps_certified for r in robustness]
        eps_c = None if any(c is None for c in cs) else min(cs)
        eps_x = min(r.eps_exact for r in robustness)

    def _num(x):
        if x is None:
            return None
        return x if math.isfinite(x) else "inf"

    prob_meta = {
        "name": problem.name, "N": problem.N, "q": problem.q, "feedback": feedback,
        "active": problem.active, "passive": problem.passive,
        "agent_dims": [{"n": a.n, "m": a.m, "p": a.p} for a in problem.agents],
        "internal_model": {"polynomial": ims[0].polynomial,
                           "factors": [list(f) for f in ims[0].factors],
                           "p": [im.p for im in ims]},
    }
    if uncertainty is not None:
        prob_meta["uncertainty"] = {
            "name": uncertainty.name, "kind": uncertainty.kind,
            "parameters": [{"name": gg.name, "low": gg.low, "high": gg.high,
                            "touches": [f"{k}_{a}" for (a, k), _ in gg.matrices]}
                           for gg in uncertainty.generators],
            "note": ("eps * U, U = {sum_k theta_k G_k : theta_k in [low_k, high_k]}; "
                     "robust_margin_i certifies eps_i by a common Lyapunov matrix over "
                     "the vertices (sufficient only)"),
        }
        prob_meta["robustness"] = [
            {"agent": r.agent, "eps_certified": _num(r.eps_certified),
             "eps_exact_along_vertex_rays": _num(r.eps_exact), "exact": r.exact,
             "given_abscissa": r.given_abscissa,
             "given_destabilizes": r.given_hurwitz is False}
            for r in robustness]
        prob_meta["eps_certified"] = _num(eps_c)
    cert = Certificate.build(
        kind=f"robust-corp-{feedback}",
        title=f"{problem.name}: robust {feedback} feedback CORP with internal model (thesis ch. 3)",
        matrices=mats, claims=claims, problem=prob_meta,
        provenance={"solvers": sdp.solver_versions(), "design_options": {
            "mu": mu, "decay": decay, "decay_J": decay_J, "observer_decay": obs_decay,
            "decay_fraction": frac, "eps_range": [eps_lo, eps_hi], "eps_rtol": rtol,
            "limit_grid": grid, "margin_solvers": list(solvers),
            "given_gains": sorted(given)}},
    )
    ver = cert.verify(mode=vmode)
    if not ver.ok:
        raise CertificateError("the design's own certificate does not verify; failing "
                               "claim(s): " + ", ".join(ver.failed))
    return RobustDesign(problem=problem, feedback=feedback, internal_model=ims[0],
                        internal_models=tuple(ims), mu=mu, gains=tuple(gains), P=P,
                        nominal_abscissa=tuple(nom), observer_matrix=M,
                        uncertainty=uncertainty, robustness=robustness, residuals=residuals,
                        eps_certified=eps_c, eps_exact=eps_x, certificate=cert,
                        verification=ver, report=report, info=info)
