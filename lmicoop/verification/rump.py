"""Fast mode of the definiteness decision: Rump's test with rigorous floating-point bounds.

A floating-point Cholesky factorisation of ``c I - F`` (or ``F - c I``) with the a-priori error
bound of Rump (BIT 2006) proves definiteness when it succeeds; Gershgorin and float witnesses
refute; anything else is ``unknown`` and goes to the exact mode (:mod:`.exact_psd`).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from lmicoop.verification import numbers as _nb
from lmicoop.verification.expr_float import float_up, gamma

from .decision import (
    _ETA,
    _U_OVER,
    _U_REL,
    Decision,
    _ceil_str,
    _decision,
    _frac,
    _pow2,
    _spec_norm_up,
    _strict_tolerance,
    _sumsq_up,
    decimal_floor,
    fp_environment_ok,
)
from .expr import ETA

__all__ = []


# --------------------------------------------------------------------------
# fast mode (Rump)
# --------------------------------------------------------------------------


def _kappa(n: int) -> Fraction:
    k = n + 3
    return Fraction(k, 2**53) / (1 - Fraction(2 * k, 2**53))


def _underflow_term(n: int, amax: Fraction) -> Fraction:
    return 4 * (n + 2) * (2 + amax) * _ETA


def _fsum_up(x: list[float]) -> Fraction | None:
    """Upper bound of the exact sum of finite doubles (None on overflow)."""
    try:
        t = math.fsum(x)  # correctly rounded
    except OverflowError:
        return None
    if not math.isfinite(t):
        return None
    return Fraction(t) + abs(Fraction(t)) * Fraction(1, 2**51) + _ETA


def _rump(W: np.ndarray, c: float, bnorm: Fraction) -> tuple[Fraction, np.ndarray] | None:
    """Rump's bound for the symmetric matrix defined by the lower triangle of ``W``.

    If the float Cholesky of ``fl(W - cI)`` runs to completion, returns
    ``(beta, U)`` with ``lambda_min(G) >= beta`` for every symmetric ``G``
    with ``||G - sym_lower(W)||_2 <= bnorm`` and the computed upper factor
    ``U`` (``U^T U ~ W - cI``); otherwise None.
    """
    n = W.shape[0]
    # W.T is F-contiguous; its upper triangle (Fortran view) is W's lower triangle.
    A = np.array(W.T, order="F", copy=True)
    with np.errstate(all="ignore"):
        d = np.diagonal(W) - c
    A[np.diag_indices(n)] = d
    U, info = lapack.dpotrf(A, lower=0, clean=1, overwrite_a=1)
    if info != 0 or not np.all(np.isfinite(U)):
        return None
    tr = _fsum_up(d.tolist())
    if tr is None:
        return None
    amax = Fraction(float(np.max(np.abs(d))))
    Uf = _underflow_term(n, amax)
    beta = (
        Fraction(c) - _kappa(n) * (max(tr, Fraction(0)) + n * Uf) - n * Uf - _U_OVER * amax - bnorm
    )
    return beta, U


def _needed_shift(dg: np.ndarray, bnorm: Fraction) -> Fraction | None:
    """Shift c for which a successful Cholesky of W - cI gives beta >= 0 (approximately)."""
    n = dg.shape[0]
    trp = _fsum_up([x for x in dg.tolist() if x > 0])
    if trp is None:
        return None
    amax = Fraction(float(np.max(np.abs(dg))))
    Uf = _underflow_term(n, amax)
    return _kappa(n) * (trp + n * Uf) * (1 + Fraction(1, 2**40)) + n * Uf + _U_OVER * amax + bnorm


def _inverse_iteration(solve, n: int, *, iters: int, rtol: float) -> float:
    """Estimate lambda_min(M) of a positive definite ``M`` by inverse iteration with Rayleigh
    quotients (heuristic; a proof never rests on it); ``solve(x) = M^{-1} x``."""
    x = np.random.default_rng(12345).standard_normal(n)
    x /= np.linalg.norm(x)
    rq_old = 0.0
    rq = 0.0
    for _ in range(iters):
        z = solve(x)
        rq = float(x @ z)
        nz = float(np.linalg.norm(z))
        if not (math.isfinite(nz) and nz > 0 and rq > 0):
            return 0.0
        x = z / nz
        if abs(rq - rq_old) <= rtol * rq:
            break
        rq_old = rq
    return 1.0 / rq if rq > 0 else 0.0


def _chol_solve(U: np.ndarray):
    """``x -> (U^T U)^{-1} x`` for an upper triangular Cholesky factor ``U``."""
    def solve(x):
        y = sla.solve_triangular(U, x, lower=False, trans="T", check_finite=False)
        return sla.solve_triangular(U, y, lower=False, check_finite=False)
    return solve


def _prove_fast(
    W: np.ndarray, dg: np.ndarray, bnorm: Fraction, improve: bool
) -> tuple[Fraction, str, float] | None:
    """Try to prove G >= 0; returns (lower bound of lambda_min(G), note, estimate)."""
    need = _needed_shift(dg, bnorm)
    if need is None:
        return None
    c0 = float_up(need * (1 + Fraction(1, 2**20)) + _ETA * 4)
    if not math.isfinite(c0):
        return None
    res = _rump(W, c0, bnorm)
    if res is None or res[0] < 0:
        return None
    beta, U = res
    if not improve:
        return beta, f"shift {c0:.3g}", math.nan
    mu = _inverse_iteration(_chol_solve(U), U.shape[0], iters=12, rtol=1e-3)
    est = c0 + mu
    for frac in (0.9, 0.6, 0.3):
        c1 = c0 + frac * mu
        if not (math.isfinite(c1) and c1 > c0):
            break
        r1 = _rump(W, c1, bnorm)
        if r1 is not None and r1[0] > beta:
            return r1[0], f"shift {c1:.6g}", est
    return beta, f"shift {c0:.3g}", est


def _lower_bound_fast(
    W: np.ndarray, dg: np.ndarray, bnorm: Fraction, Gl: np.ndarray, lam_est: float | None
) -> Fraction | None:
    """Some rigorous lower bound of lambda_min(G) (shifted Cholesky, else Gershgorin)."""
    need_q = _needed_shift(dg, bnorm)
    if need_q is not None:
        need = float(need_q)
        if lam_est is not None and math.isfinite(lam_est):
            cands = [
                lam_est - max(0.05 * abs(lam_est), 4 * need),
                lam_est - max(0.5 * abs(lam_est), 40 * need),
            ]
        else:
            cands = [-2 * need, -20 * need, -2000 * need]
        for c in cands:
            if not math.isfinite(c):
                continue
            r = _rump(W, c, bnorm)
            if r is not None:
                return r[0]
    return _gershgorin_fast(Gl, bnorm)


def _gershgorin_fast(Gl: np.ndarray, bnorm: Fraction) -> Fraction | None:
    n = Gl.shape[0]
    rows = np.sum(np.abs(Gl), axis=1)
    if not np.all(np.isfinite(rows)):
        return None
    g = 1 - Fraction(gamma(n))
    best = None
    for gii, ri in zip(np.diagonal(Gl).tolist(), rows.tolist(), strict=True):
        lb = Fraction(gii) - (Fraction(ri) / g - abs(Fraction(gii)))
        if best is None or lb < best:
            best = lb
    return None if best is None else best - bnorm


def _float_witness(Gl: np.ndarray, B: np.ndarray) -> tuple[Fraction | None, float | None]:
    """(rigorous upper bound of v^T G v / v^T v if negative, lambda_min estimate)."""
    n = Gl.shape[0]
    try:
        if n <= 1500:
            w, v = sla.eigh(Gl, subset_by_index=[0, 0], check_finite=False)
        else:
            from scipy.sparse.linalg import eigsh

            w, v = eigsh(Gl, k=1, which="SA", tol=1e-8, maxiter=20 * n)
    except Exception:  # noqa: BLE001 - any failure just means "no witness"
        return None, None
    lam = float(w[0])
    x = np.asarray(v[:, 0], dtype=np.float64)
    with np.errstate(all="ignore"):
        q = float(x @ (Gl @ x))
        ax = np.abs(x)
        err = gamma(2 * n + 2) * float(ax @ (np.abs(Gl) @ ax)) + float(ax @ (B @ ax))
        err = err * float_up(1 + Fraction(4 * n + 20, 2**53)) + (8 * n + 16) * ETA
    if not (math.isfinite(q) and math.isfinite(err)):
        return None, lam
    ub = Fraction(q) + Fraction(err)
    if ub < 0:
        nrm2 = _sumsq_up(x)
        return ub / nrm2, lam
    return None, lam


def _provable_asymmetry(V: np.ndarray, E: np.ndarray) -> tuple[int, int] | None:
    with np.errstate(all="ignore"):
        gap = np.abs(V - V.T) - (E + E.T)
    idx = np.argwhere(gap > 0)
    for i, j in idx[:50].tolist():
        lo_i, hi_i = _frac(V[i, j]) - _frac(E[i, j]), _frac(V[i, j]) + _frac(E[i, j])
        lo_j, hi_j = _frac(V[j, i]) - _frac(E[j, i]), _frac(V[j, i]) + _frac(E[j, i])
        if lo_i > hi_j or lo_j > hi_i:
            return i, j
    return None


def _scaled_attempt(
    W: np.ndarray,
    dg: np.ndarray,
    Es: np.ndarray | None,
    extra: np.ndarray,
    improve: bool,
) -> tuple[Fraction, str, float] | None:
    """Prove with D G D, D = diag(2^e) chosen to make the diagonal ~1; convert back."""
    n = W.shape[0]
    if n < 2 or not np.all(dg > 0):
        return None
    ex = np.clip(-(np.frexp(dg)[1] // 2), -500, 500).astype(np.int64)
    if np.all(ex == ex[0]):
        return None
    with np.errstate(all="ignore"):
        tot = ex[:, None] + ex[None, :]
        Ws = np.ldexp(W, tot)
        dgs = np.ldexp(dg, 2 * ex)
        exs = np.ldexp(extra, 2 * ex) + ETA
        Ess = None if Es is None else np.ldexp(Es, tot) + ETA
    if not (np.all(np.isfinite(Ws)) and np.all(np.isfinite(exs))):
        return None
    bE = Fraction(0) if Ess is None else _spec_norm_up(Ess)
    if bE is None:
        return None
    bnorm = bE + Fraction(float(np.max(exs))) + n * _ETA
    rs = _prove_fast(Ws, dgs, bnorm, improve)
    if rs is None:
        return None
    conv = _pow2(-2 * int(np.max(ex)))
    est = rs[2] * 2.0 ** (-2 * int(np.max(ex))) if math.isfinite(rs[2]) else math.nan
    return rs[0] * conv, rs[1] + ", power-of-two diagonal scaling", est


def _decide_fast(
    V: np.ndarray,
    E: np.ndarray,
    sense: str,
    m: Fraction,
    symmetric: bool,
    improve: bool,
) -> Decision:
    n = V.shape[0]
    strict = sense in ("<", ">")
    ok, why = fp_environment_ok()
    if not ok:
        return _decision(
            "unknown", None, "fp-selftest", "", f"floating-point self-test failed: {why}", sense, m
        )
    if not (np.all(np.isfinite(V)) and np.all(np.isfinite(E))):
        return _decision(
            "unknown",
            None,
            "rump-isspd",
            "",
            "non-finite float value or error bound (overflow?)",
            sense,
            m,
        )
    if not symmetric:
        ij = _provable_asymmetry(V, E)
        if ij is not None:
            return _decision(
                "refuted",
                None,
                "float-symmetry",
                "",
                f"F is provably not symmetric at entry {ij}",
                sense,
                m,
            )
        return _decision(
            "unknown",
            None,
            "rump-isspd",
            "",
            "exact symmetry of F not established (pass symmetric=True only if it is known, "
            "e.g. from expr_symmetry.structurally_symmetric)",
            sense,
            m,
        )
    # W: its lower triangle defines G~ = sym_lower(+-V) - m_f I
    mf = _nb.fraction_to_float(m)
    dm = float_up(abs(m - Fraction(mf))) if math.isfinite(mf) else math.inf
    W = np.negative(V) if sense in ("<", "<=") else np.array(V, copy=True)
    W = np.ascontiguousarray(W)
    di = np.diag_indices(n)
    with np.errstate(all="ignore"):
        W[di] = W[di] - mf
        dg = W[di].copy()
        extra = (dm + np.abs(dg) * _U_REL) * float_up(1 + Fraction(8, 2**53)) + 2 * ETA
    if not (np.all(np.isfinite(dg)) and np.all(np.isfinite(extra))):
        return _decision(
            "unknown", None, "rump-isspd", "", "overflow while forming F -+ m I", sense, m
        )
    Es = np.maximum(E, E.T) if E.any() else None
    bE = Fraction(0) if Es is None else _spec_norm_up(Es)
    if bE is None:
        return _decision("unknown", None, "rump-isspd", "", "error bound too large", sense, m)
    bnorm = bE + Fraction(float(np.max(extra)))

    def refuted(Gl, lam, method: str, why: str, est) -> Decision:
        lb = _lower_bound_fast(W, dg, bnorm, Gl, lam)
        return _decision("refuted", None if lb is None else m + lb, method, "", why, sense, m,
                         est)

    # cheap rigorous refutation by a diagonal entry: G_ii <= dg_i + E_ii + extra_i
    eii = np.zeros(n) if Es is None else np.diagonal(Es)
    with np.errstate(all="ignore"):
        cand = np.nonzero(dg + eii + extra < 0)[0]
    for i in cand[:5].tolist():
        if Fraction(float(dg[i])) + Fraction(float(eii[i])) + Fraction(float(extra[i])) < 0:
            return refuted(_materialize(W, Es, extra)[0], None, "float-diagonal-refute",
                           f"diagonal entry {i} of G = H - mI is provably < 0", float(dg[i]) + mf)
    res = _prove_fast(W, dg, bnorm, improve)
    method = "rump-isspd"
    if res is None:
        res = _scaled_attempt(W, dg, Es, extra, improve)
        method = "rump-isspd-scaled"
    if res is not None:
        beta, note, est0 = res
        cm = m + beta
        est = est0 + mf if math.isfinite(est0) else None
        if strict:
            return _decision(
                "proved",
                cm,
                method,
                _strict_tolerance(sense, cm),
                f"float Cholesky with {note} proves lambda_min(H) >= {decimal_floor(cm)} (n={n})",
                sense,
                m,
                est,
            )
        return _decision(
            "proved",
            cm,
            method,
            "semidefiniteness proved (in fact definiteness)",
            f"float Cholesky with {note} proves H positive definite (n={n})",
            sense,
            m,
            est,
        )
    # not proved: try a rigorous refutation, then a tolerance statement
    Gl, B = _materialize(W, Es, extra)
    wit, lam = _float_witness(Gl, B)
    est = None if lam is None else lam + mf
    if wit is not None:
        return refuted(Gl, lam, "float-witness-refute",
                       f"float eigenvector v with rigorous v^T G v / v^T v <= {float(wit):.3e} < 0",
                       est)
    if not strict:
        lb = _lower_bound_fast(W, dg, bnorm, Gl, lam)
        if lb is not None and lb < 0:
            return _decision(
                "within_tolerance",
                lb,
                "rump-isspd",
                f"H + t I is PSD for t = {_ceil_str(-lb)}",
                "not decided; proved lambda_min(H) >= -t only",
                sense,
                m,
                est,
            )
    return _decision(
        "unknown",
        None,
        "rump-isspd",
        "",
        "float Cholesky at the needed shift failed and no rigorous witness was found "
        f"(lambda_min(H) estimate {est})",
        sense,
        m,
        est,
    )


def _materialize(
    W: np.ndarray, Es: np.ndarray | None, extra: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric G~ = sym_lower(W) and its symmetric error-bound matrix."""
    Gl = np.tril(W)
    Gl = Gl + np.tril(Gl, -1).T
    B = np.zeros_like(W) if Es is None else np.array(Es, copy=True)
    di = np.diag_indices(W.shape[0])
    with np.errstate(all="ignore"):
        B[di] = (B[di] + extra) * float_up(1 + Fraction(4, 2**53))
    return Gl, B
