"""Well-conditioned Lyapunov matrices for exponential envelopes of cascades.

A certified envelope ``|x(t)| <= kappa e^{-alpha t} |x(0)|`` rests on a matrix
``X`` with ``gamma I < X < beta I`` and ``X A + A^T X + 2 alpha X < 0``; then
``kappa = sqrt(beta / gamma)``.  The Lyapunov *equation* solution (``-I`` on the
right) proves the decay but can be conditioned like ``1e17``.  Here ``X`` is built
for conditioning:

* each diagonal block ``A_k`` of a block upper-triangular ``A`` (the closed loop
  (2.16) is one: decoupled agents driven by the observer error) gets the best
  conditioned ``X_k`` of a small SDP, ``min t`` s.t. ``I <= X_k <= t I``,
  ``X_k (A_k + alpha_k I) + (.)^T X_k <= 0`` with ``alpha_k`` between the claimed
  rate and the block's own decay (so the block keeps a strict margin);
* the blocks are combined as ``X = blkdiag(s_1 X_1, ..., s_K X_K)`` with the
  scalings chosen by the Schur complement so that the coupling terms are dominated
  (the classic scaled block-diagonal Lyapunov function of a cascade);
* the claimed rate is a fraction of the *true* decay (spectral abscissa), so the
  certificate is tight.

Nothing here is trusted: the caller writes ``X`` into a certificate that is
verified solver-free.  These functions only propose.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

__all__ = ["conditioned_block_lyapunov", "cascade_lyapunov"]

#: Largest block handed to the conditioning SDP (larger ones use Lyapunov equations);
#: Clarabel's dense PSD scaling costs ~1.5 s at 30 and ~30 s at 48 on a 2-core machine.
SDP_BLOCK_MAX = 30


def _abscissa(A: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(A).real))


def _lyap_X(As: np.ndarray) -> np.ndarray:
    """``X`` solving ``As^T X + X As = -I`` (normalised to ``lambda_min = 1``)."""
    n = As.shape[0]
    X = solve_continuous_lyapunov(As.T, -np.eye(n))
    X = (X + X.T) / 2
    lo = float(np.min(np.linalg.eigvalsh(X)))
    return X / lo if lo > 0 else X


def _sdp_X(As: np.ndarray) -> np.ndarray | None:
    """Best conditioned ``X`` with ``X As + As^T X <= 0``: ``max s``, ``s I <= X <= I`` (SDP).

    The bounded form (rather than ``min t``, ``I <= X <= t I``) keeps the feasible set
    compact, which interior-point solvers need on ill-conditioned blocks.
    """
    import cvxpy as cp

    from .. import sdp

    n = As.shape[0]
    # scale for the solver: As / ||As|| has the same Lyapunov matrices
    nrm = float(np.linalg.norm(As, 2)) or 1.0
    Asn = As / nrm
    X = cp.Variable((n, n), symmetric=True)
    s = cp.Variable()
    cons = [X >> s * np.eye(n), X << np.eye(n), sdp.sym(X @ Asn) << 0]
    # SCS (first order) only as a quick second opinion on small blocks: the candidate is
    # re-checked in floating point and certified solver-free anyway
    res = sdp.solve(cp.Maximize(s), cons, variables={"X": X},
                    solvers=("CLARABEL",) if n > 12 else ("CLARABEL", "SCS"),
                    settings={"SCS": {"max_iters": 4000, "eps_abs": 1e-6, "eps_rel": 1e-6}})
    if "X" not in res.values:
        return None
    Xv = res.values["X"]
    Xv = (Xv + Xv.T) / 2
    lo = float(np.min(np.linalg.eigvalsh(Xv)))
    if not lo > 0:
        return None
    return Xv / lo


def _negdef_margin(X: np.ndarray, As: np.ndarray) -> float:
    F = X @ As + As.T @ X
    return float(-np.max(np.linalg.eigvalsh((F + F.T) / 2)))


def conditioned_block_lyapunov(A: np.ndarray, alpha: float, *, target: float | None = None
                               ) -> np.ndarray:
    """``X > 0`` (``lambda_min = 1``) with ``X (A + alpha I) + (.)^T X < 0``, well conditioned.

    Parameters
    ----------
    A : ndarray
        Hurwitz with decay rate ``> alpha``.
    alpha : float
        Rate that must hold strictly.
    target : float, optional
        Rate used inside the conditioning SDP (between ``alpha`` and the decay of ``A``);
        default halfway.

    Returns the better conditioned of the SDP candidate and the Lyapunov-equation one
    among those that satisfy the strict inequality in floating point.
    """
    n = A.shape[0]
    a = -_abscissa(A)
    if not a > alpha:
        raise ValueError(f"block decay {a:.6g} does not exceed the rate {alpha:.6g}")
    if target is None:
        target = alpha + 0.5 * (a - alpha)
    I = np.eye(n)
    cands = []
    if n == 1:
        return np.ones((1, 1))
    if n <= SDP_BLOCK_MAX:
        Xs = _sdp_X(A + target * I)
        if Xs is not None:
            cands.append(Xs)
    cands.append(_lyap_X(A + target * I))
    cands.append(_lyap_X(A + alpha * I))
    best, best_c = None, math.inf
    if not any(_negdef_margin(X, A + alpha * I) > 0 for X in cands):
        # ill-conditioned block: Lyapunov equations at rates between alpha and the decay
        for f in (0.05, 0.3, 0.6, 0.9):
            cands.append(_lyap_X(A + (alpha + f * (a - alpha)) * I))
    for X in cands:
        if _negdef_margin(X, A + alpha * I) <= 0:
            continue
        ev = np.linalg.eigvalsh(X)
        if ev[0] <= 0:
            continue
        c = ev[-1] / ev[0]
        if c < best_c:
            best, best_c = X, c
    if best is None:
        raise ValueError("no Lyapunov matrix with a strict margin was found for a block")
    return best


def _cond(X: np.ndarray) -> float:
    ev = np.linalg.eigvalsh(X)
    return float(ev[-1] / ev[0]) if ev[0] > 0 else math.inf


def _block_candidates(Ab: np.ndarray, alpha: float) -> list:
    """Strictly valid, well conditioned ``X`` for one diagonal block, at two inner rates.

    A rate close to ``alpha`` gives the best conditioning; one halfway to the block's
    decay leaves a larger decrease to dominate couplings.  Both are offered.
    """
    a = -_abscissa(Ab)
    out = []
    for f in (0.15, 0.5):
        try:
            out.append(conditioned_block_lyapunov(Ab, alpha, target=alpha + f * (a - alpha)))
        except ValueError:
            continue
    if not out:
        raise ValueError("no Lyapunov matrix with a strict margin was found for a block")
    return out


def _scalar_search(fun, lo: float, hi: float, n: int = 24) -> tuple[float, float]:
    """Minimise ``fun`` over ``log s`` in ``[lo, hi]`` (grid, then golden refinement)."""
    from .numerics import log_search

    return log_search(fun, lo, hi, maximize=False, grid=13, steps=n, xtol=1e-2)


def _combine(A: np.ndarray, nU: int, XU: np.ndarray, XL: np.ndarray, alpha: float):
    """Best ``X`` for ``A = [[A_UU, A_UL], [0, A_LL]]`` from block matrices ``XU``, ``XL``.

    A partial Sylvester decoupling ``T_t = [[I, t Pi], [0, I]]`` (``A_UU Pi - Pi A_LL =
    -A_UL``) leaves the coupling ``(1 - t) A_UL``, which the scaling ``s`` of ``XL``
    dominates (Schur complement); ``X = T_t^{-T} blkdiag(XU, s XL) T_t^{-1}``.  ``t = 0``
    is the classic scaled cascade, ``t = 1`` full block diagonalisation (best when the
    driver is slow and the driven part follows it quasi-statically).
    """
    from scipy.linalg import solve_sylvester

    n = A.shape[0]
    As = A + alpha * np.eye(n)
    AUU, AUL, ALL = As[:nU, :nU], As[:nU, nU:], As[nU:, nU:]
    QU = -(XU @ AUU + AUU.T @ XU)
    QU = (QU + QU.T) / 2
    QL = -(XL @ ALL + ALL.T @ XL)
    QL = (QL + QL.T) / 2
    LiL = np.linalg.inv(np.linalg.cholesky(QL))
    try:
        Pi = solve_sylvester(A[:nU, :nU], -A[nU:, nU:], -A[:nU, nU:])
        if not np.all(np.isfinite(Pi)):
            Pi = None
    except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - common spectra
        Pi = None
    ts = (0.0,) if Pi is None or not np.any(AUL) else (0.0, 0.5, 0.8, 0.95, 1.0)
    best, best_c = None, math.inf
    for t in ts:
        T = np.eye(n)
        if t > 0:
            T[:nU, nU:] = t * Pi
        Ti = np.linalg.inv(T)
        C = XU @ ((1 - t) * AUL)
        if np.any(C):
            W = C.T @ np.linalg.solve(QU, C)
            r = float(np.max(np.linalg.eigvalsh(LiL @ ((W + W.T) / 2) @ LiL.T)))
            lo = 1.25 * r
        else:
            lo = 0.0
        scaleU = float(np.max(np.linalg.eigvalsh(XU)))
        scaleL = float(np.max(np.linalg.eigvalsh(XL)))
        ref = scaleU / scaleL
        lo = max(lo, 1e-8 * ref) if lo > 0 else 1e-6 * ref

        def make(sv, Ti=Ti):
            Xp = np.zeros((n, n))
            Xp[:nU, :nU] = XU
            Xp[nU:, nU:] = sv * XL
            X = Ti.T @ Xp @ Ti
            return (X + X.T) / 2

        sv, c = _scalar_search(lambda sv, make=make: _cond(make(sv)), lo, max(lo, ref) * 1e6)
        X = make(sv)
        if c < best_c and _negdef_margin(X, As) > 0:
            best, best_c = X, c
    return best, best_c


def cascade_lyapunov(A: np.ndarray, blocks: list, alpha: float) -> np.ndarray:
    """Well conditioned ``X`` for a block upper-triangular ``A`` (a cascade).

    Parameters
    ----------
    A : ndarray
        Block upper triangular with respect to ``blocks``: ``A[b_j, b_k] = 0`` for ``j > k``
        (a block is driven only by blocks after it).
    blocks : list of index arrays
    alpha : float
        Rate to certify (below the decay of every diagonal block).

    Returns
    -------
    X : ndarray
        With ``X (A + alpha I) + (.)^T X < 0`` in floating point.  Built by peeling the
        last (driving) block off recursively with :func:`_combine`; mutually uncoupled
        leading blocks (the agents) are combined as one block diagonal matrix.
    """
    order = np.concatenate(blocks)
    Ap = A[np.ix_(order, order)]
    sizes = [len(b) for b in blocks]
    offs = np.cumsum([0] + sizes)
    # leading blocks with no coupling among them: one block-diagonal start
    k0 = 1
    while k0 < len(blocks) and not np.any(Ap[:offs[k0], offs[k0]:offs[k0 + 1]]):
        k0 += 1
    X = np.zeros((offs[k0], offs[k0]))
    for k in range(k0):
        sl = slice(offs[k], offs[k + 1])
        cands = _block_candidates(Ap[sl, sl], alpha)
        Xk = min(cands, key=_cond)
        X[sl, sl] = Xk / float(np.min(np.linalg.eigvalsh(Xk)))
    for k in range(k0, len(blocks)):
        nU = offs[k]
        sub = Ap[:offs[k + 1], :offs[k + 1]]
        best, best_c = None, math.inf
        for XL in _block_candidates(Ap[offs[k]:offs[k + 1], offs[k]:offs[k + 1]], alpha):
            Xc, c = _combine(sub, nU, X, XL, alpha)
            if Xc is not None and c < best_c:
                best, best_c = Xc, c
        if best is None:
            raise ValueError("could not combine the cascade blocks")
        X = best
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    return X[np.ix_(inv, inv)]
