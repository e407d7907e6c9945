"""Small helpers shared by the claim builders: Lyapunov evidence, margins, tree snippets."""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from ..verification import expr as E

__all__ = ["lyapunov_evidence", "margin_lt", "margin_gt", "sel"]


def lyapunov_evidence(A: np.ndarray, alpha: float = 0.0) -> np.ndarray:
    """``X`` solving ``(A + alpha I)^T X + X (A + alpha I) = -I``, scaled to ``lambda_max = 1``."""
    n = A.shape[0]
    As = A + alpha * np.eye(n)
    X = solve_continuous_lyapunov(As.T, -np.eye(n))
    X = (X + X.T) / 2
    return X / float(np.max(np.linalg.eigvalsh(X)))


def margin_lt(F: np.ndarray) -> float:
    """Claimed margin for ``F < 0``: half of ``-lambda_max(sym F)`` (0 when not negative)."""
    lam = float(np.max(np.linalg.eigvalsh((F + F.T) / 2)))
    return 0.5 * -lam if lam < 0 else 0.0


def margin_gt(F: np.ndarray) -> float:
    """Claimed margin for ``F > 0``: half of ``lambda_min(sym F)`` (0 when not positive)."""
    lam = float(np.min(np.linalg.eigvalsh((F + F.T) / 2)))
    return 0.5 * lam if lam > 0 else 0.0


def sel(name: str, rows, cols) -> dict:
    """Tree selecting ``rows x cols`` of the stored matrix ``name``."""
    return {"op": "select", "arg": E.mat(name), "rows": list(rows), "cols": list(cols)}
