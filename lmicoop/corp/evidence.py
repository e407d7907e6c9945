"""Small helpers shared by the claim builders: Lyapunov evidence, margins, tree snippets."""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from ..verification import expr as E

__all__ = ["lyapunov_evidence", "margin_lt", "margin_gt", "sel"]


def lyapunov_evidence(A: np.ndarray, alpha: float = 0.0) -> np.ndarray:
    """``X`` solving ``(A + alpha I)^T X + X (A + alpha I) = -I`` in balanced coordinates.

    The Lyapunov equation is solved for ``T^{-1} (A + alpha I) T`` (``T = diag(2^d)``
    from geometric balancing, exact) and mapped back, ``X = T^{-T} X_b T^{-1}``, so badly
    scaled but stable matrices (an entry 1e10 beside entries 1) still get a matrix whose
    decrease is resolved in floating point.  Scaled to ``lambda_max = 1``.
    """
    from .numerics import state_scaling

    n = A.shape[0]
    As = A + alpha * np.eye(n)
    d, _, _ = state_scaling(As)
    Ab = np.ldexp(As, d[None, :] - d[:, None])
    Xb = solve_continuous_lyapunov(Ab.T, -np.eye(n))
    Xb = (Xb + Xb.T) / 2
    X = np.ldexp(Xb, -d[None, :] - d[:, None])
    return X / float(np.max(np.linalg.eigvalsh(X)))


def _jacobi_extreme(F: np.ndarray, largest: bool) -> float:
    """Extreme eigenvalue estimate robust to bad scaling.

    With ``D = diag(2^k)`` near ``sqrt|diag F|`` (exact), ``F = D F_s D``; then
    ``lambda_max(F) <= lambda_max(F_s) min(D)^2`` when ``lambda_max(F_s) < 0`` and
    ``lambda_min(F) >= lambda_min(F_s) min(D)^2`` when ``lambda_min(F_s) > 0``.
    """
    F = (F + F.T) / 2
    dg = np.abs(np.diag(F))
    if F.size == 0 or not np.all(dg > 0) or dg.max() <= 1e6 * dg.min():
        ev = np.linalg.eigvalsh(F)
        return float(ev[-1] if largest else ev[0])
    k = np.round(0.5 * np.log2(dg)).astype(int)
    Fs = np.ldexp(F, -k[None, :] - k[:, None])
    ev = np.linalg.eigvalsh(Fs)
    m2 = float(2.0 ** (2 * int(k.min())))
    if largest:
        return float(ev[-1]) * m2 if ev[-1] < 0 else float(ev[-1])
    return float(ev[0]) * m2 if ev[0] > 0 else float(ev[0])


def margin_lt(F: np.ndarray) -> float:
    """Claimed margin for ``F < 0``: half of ``-lambda_max(sym F)`` (0 when not negative)."""
    lam = _jacobi_extreme(F, largest=True)
    return 0.5 * -lam if lam < 0 else 0.0


def margin_gt(F: np.ndarray) -> float:
    """Claimed margin for ``F > 0``: half of ``lambda_min(sym F)`` (0 when not positive)."""
    lam = _jacobi_extreme(F, largest=False)
    return 0.5 * lam if lam > 0 else 0.0


def sel(name: str, rows, cols) -> dict:
    """Tree selecting ``rows x cols`` of the stored matrix ``name``."""
    return {"op": "select", "arg": E.mat(name), "rows": list(rows), "cols": list(cols)}
