"""The robust closed loop of one agent, its regulator equations and the residual error (ch. 3).

:func:`robust_closed_loop` is the per-agent closed loop ``A_c_i`` of (3.9) (state feedback)
or (3.20) (output feedback) with the p-copy internal model, for a perturbation ``delta``;
:func:`solve_robust_regulator` solves its regulator equations; :func:`residual_error` bounds
what remains of the regulated error when the perturbation leaves the internal model's reach
(the thesis's residual table of Example 3.6); :func:`internal_model_gain` stabilizes the
augmented pair (Remark 3.4.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from scipy.linalg import expm, solve_sylvester

from ..corp.stabilize import state_feedback_gain
from ..model.systems import Agent
from .internal_model import InternalModel, augmented_pair

__all__ = [
    "robust_closed_loop", "internal_model_gain", "RobustRegulatorSolution",
    "solve_robust_regulator", "ResidualError", "residual_error", "common_period", "stability_keys",
]


#: Matrices whose perturbation changes the closed-loop matrix, per feedback.
_STAB_KEYS = {"state": ("A", "B"), "output": ("A", "B", "C")}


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
