"""Stabilizing state-feedback and observer gains by LMIs with a decay rate."""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from .. import sdp
from ..errors import AssumptionError

__all__ = ["state_feedback_gain", "observer_gain", "spectral_abscissa"]


def spectral_abscissa(A: np.ndarray) -> float:
    """``max Re lambda(A)``."""
    return float(np.max(np.linalg.eigvals(A).real))


def state_feedback_gain(
    A: np.ndarray,
    B: np.ndarray,
    *,
    decay: float = 1.0,
    gain_bound: float | None = None,
    who: str = "agent",
) -> np.ndarray:
    """``K`` with ``A + B K`` Hurwitz with decay rate ``decay`` (Remark 2.4.3).

    Solves ``A Q + Q A^T + B Y + Y^T B^T + 2 decay Q <= -eps I``, ``Q >= I`` and
    returns ``K = Y Q^{-1}``.  The norm bound ``||Y||_2 <= k`` (so ``||K||_2 <= k``)
    is minimised, or imposed when ``gain_bound`` is given.

    Raises
    ------
    InfeasibleError, SolverError
        From :mod:`lmicoop.sdp` when the LMI is infeasible or the solvers fail.
    AssumptionError
        If the returned gain does not make ``A + B K`` Hurwitz with the decay
        (checked by eigenvalues, independently of the solver).
    """
    n, m = B.shape
    Q = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    k = cp.Variable()
    eps = 1e-6
    cons = [
        sdp.lmi_lt(A @ Q + Q @ A.T + B @ Y + Y.T @ B.T + 2 * decay * Q, eps),
        Q >> np.eye(n),
        cp.bmat([[k * np.eye(m), Y], [Y.T, k * np.eye(n)]]) >> 0,
    ]
    if gain_bound is not None:
        cons.append(k <= gain_bound)
    cons.append(Q << 1e4 * np.eye(n))
    res = sdp.solve(cp.Minimize(k), cons, variables={"Q": Q, "Y": Y})
    sdp.require_optimal(res, f"{who}: state-feedback LMI (decay {decay})")
    K = np.linalg.solve(res.values["Q"].T, res.values["Y"].T).T
    a = spectral_abscissa(A + B @ K)
    if not a < 0:
        raise AssumptionError(f"{who}: the LMI gain does not stabilize A + B K (abscissa {a:.3g})")
    return K


def observer_gain(A: np.ndarray, Cx: np.ndarray, *, decay: float = 1.0, who: str = "agent"
                  ) -> np.ndarray:
    """``H`` with ``A + H Cx`` Hurwitz (eq. (2.24)), by duality with :func:`state_feedback_gain`."""
    return state_feedback_gain(A.T, Cx.T, decay=decay, who=who).T
