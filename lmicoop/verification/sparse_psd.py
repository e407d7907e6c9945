"""Rigorous definiteness and norm decisions for large sparse symmetric matrices.

:func:`decide_sparse` orders ``H`` by reverse Cuthill-McKee, runs a banded Cholesky
factorisation of ``H - s I`` with a rigorous bound on its rounding (the banded form of Rump's
test) and refutes with a vector from inverse iteration; the margin is decided by the one
routine :func:`lmicoop.verification.decision._decision`. :func:`decide_norm_sparse` decides
Frobenius-norm bounds.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_solve_banded, lapack

from lmicoop.errors import CertificateFormatError
from lmicoop.verification import expr_float as _exf

from .decision import Decision, _decision, decimal_floor, fp_environment_ok
from .numbers import parse_number
from .rump import _inverse_iteration
from .sparse import _ETAQ, _UQ, DENSE_FALLBACK, MAX_BAND_FLOPS, U
from .sparse_float import _infl, _row_nnz_max

__all__ = ["decide_sparse", "decide_norm_sparse"]


# --------------------------------------------------------------------------
# rigorous definiteness of sparse symmetric matrices
# --------------------------------------------------------------------------


def _fsum_up(x: np.ndarray) -> Fraction:
    """Upper bound of the exact sum of non-negative finite doubles."""
    t = math.fsum(x.tolist())
    return Fraction(t) * (1 + Fraction(1, 2**51)) + _ETAQ


def _max_up(x: np.ndarray) -> Fraction:
    return Fraction(float(np.max(x))) if x.size else Fraction(0)


def _rowsum_up(M: sp.csr_matrix) -> Fraction:
    """Upper bound of max_i sum_j M_ij for a non-negative sparse matrix."""
    if not M.nnz:
        return Fraction(0)
    rs = np.asarray(M.sum(axis=1)).ravel()
    k = _row_nnz_max(M)
    if not np.all(np.isfinite(rs)):
        return Fraction(10**400)
    return Fraction(float(np.max(rs))) * Fraction(_infl(k)) + (k + 2) * _ETAQ


def _sym_lower(V: sp.csr_matrix) -> sp.csr_matrix:
    """The symmetric matrix whose lower triangle is that of ``V`` (values or error bounds)."""
    L = sp.tril(V, format="csr")
    return (L + sp.tril(L, -1).T).tocsr()


@dataclass
class _Band:
    perm: np.ndarray
    b: int
    ab: np.ndarray  # (b+1, n) lower band storage of H~ (before the shift)


def _band(Hs: sp.csr_matrix) -> _Band:
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    n = Hs.shape[0]
    perm = reverse_cuthill_mckee(Hs, symmetric_mode=True) if n > 1 else np.arange(n)
    Hp = Hs[perm][:, perm].tocoo()
    low = Hp.row >= Hp.col
    r, c, v = Hp.row[low], Hp.col[low], Hp.data[low]
    b = int(np.max(r - c)) if r.size else 0
    ab = np.zeros((b + 1, n))
    ab[r - c, c] = v
    return _Band(np.asarray(perm), b, ab)


def _chol_bound(ab: np.ndarray, s: float):
    """Factor fl(band - sI); returns (lower bound of lambda_min(band) as Fraction, factor)
    or None when the factorization breaks down."""
    bp1, n = ab.shape
    b = bp1 - 1
    A = ab.copy(order="F")
    with np.errstate(all="ignore"):
        d = ab[0] - s
    A[0] = d
    if not np.all(np.isfinite(A)):
        return None
    c, info = lapack.dpbtrf(A, lower=1, overwrite_ab=1)
    if info != 0 or not np.all(np.isfinite(c)):
        return None
    Lab = np.abs(c)
    # column sums of |L|: L[i, j] = c[i - j, j]
    colsum = Lab.sum(axis=0) * _infl(b + 2)
    # r_i = sum_j |L_ij| colsum_j = sum_k |c[k, i-k]| colsum[i-k]
    r = np.zeros(n)
    for k in range(bp1):
        if k == 0:
            r += Lab[0] * colsum
        else:
            r[k:] += Lab[k, : n - k] * colsum[: n - k]
    rmax = Fraction(float(np.max(r))) * Fraction(_infl(2 * b + 4)) if n else Fraction(0)
    kk = b + 4
    gam = Fraction(kk, 2**53) / (1 - Fraction(kk, 2**53))
    amax = Fraction(float(np.max(np.abs(d)))) if n else Fraction(0)
    under = (2 * b + 1) * 4 * (b + 2) * (2 + amax) * _ETAQ
    lower = Fraction(s) - gam * rmax - under - _UQ / (1 - _UQ) * amax
    return lower, c


def _inverse_vector_band(c: np.ndarray, iters: int = 30):
    n = c.shape[1]
    x = np.random.default_rng(7).standard_normal(n)
    for _ in range(iters):
        z = cho_solve_banded((c, True), x, check_finite=False)
        nz = float(np.linalg.norm(z))
        if not (math.isfinite(nz) and nz > 0):
            return None
        x = z / nz
    return x


def _refute(Hs: sp.csr_matrix, Es: sp.csr_matrix, m: Fraction, v: np.ndarray | None = None):
    """Rigorous refutation of lambda_min(H) >= m: a diagonal entry, or a trial vector
    (inverse-iteration vector from a banded factor, else Lanczos)."""
    dg = Hs.diagonal()
    de = Es.diagonal()
    bad = np.flatnonzero(dg + de * (1 + 2.0**-40) < float(m) * (1 - 2.0**-40) - 1e-300)
    for i in bad[:5].tolist():
        if Fraction(float(dg[i])) + Fraction(float(de[i])) < m:
            return Fraction(float(dg[i])) + Fraction(float(de[i])), f"diagonal entry {i}"
    n = Hs.shape[0]
    if v is None:
        if n < 3:
            return None
        try:
            from scipy.sparse.linalg import eigsh

            _, vecs = eigsh(Hs, k=1, which="SA", tol=1e-8, maxiter=max(300, n // 10))
        except Exception:  # noqa: BLE001 - ARPACK failures mean "no refutation"
            return None
        v = vecs[:, 0]
    if not np.all(np.isfinite(v)) or not np.any(v):
        return None
    v = v / np.max(np.abs(v))
    Hv = Hs @ v
    val = float(v @ Hv)
    # |fl(v^T H v) - v^T H v| <= gamma_{k+n} |v|^T |H| |v| (k = max row length)
    # v^T G v with G = H - m I:  |fl(v^T H~ v) - v^T H~ v| <= gamma_k |v|^T |H~| |v|
    # (k = longest row + n for the final dot product), |v^T (H - H~) v| <= |v|^T E |v|
    k = _row_nnz_max(Hs) + n
    av = np.abs(v)
    mag = float(av @ (abs(Hs) @ av))
    err = (Fraction(float(av @ (Es @ av))) + 2 * Fraction(_exf.gamma(k)) * Fraction(mag)) \
        * Fraction(_infl(2 * k)) + (k + 4) * n * _ETAQ
    vv = Fraction(math.fsum((v * v).tolist()))  # correctly rounded
    vv_lo = vv * (1 - Fraction(n + 2, 2**52))
    vv_hi = vv * (1 + Fraction(n + 2, 2**52))
    quot_hi = Fraction(val) + err  # >= v^T H v
    rhs = m * vv_lo if m >= 0 else m * vv_hi  # <= m v^T v
    if vv_lo > 0 and quot_hi < rhs:
        return quot_hi / vv_lo if quot_hi >= 0 else quot_hi / vv_hi, "trial vector"
    return None


def decide_sparse(V: sp.spmatrix, E: sp.spmatrix, sense: str, margin=0, *,
                  symmetric: bool, improve_margin: bool = True,
                  max_band_flops: float = MAX_BAND_FLOPS) -> Decision:
    """Decide a definiteness claim about a large sparse symmetric matrix rigorously.

    Parameters
    ----------
    V, E : scipy sparse
        Float value and entrywise bound ``|V - F| <= E`` (``F`` the exact matrix).
    sense : {"<", ">", "<=", ">="}
    margin : Fraction, int or str
    symmetric : bool
        True when the exact ``F`` is known to be symmetric (structure).
    improve_margin : bool
        Spend one more factorization on a margin close to ``lambda_min``.

    Returns
    -------
    Decision
        Methods ``"sparse-band-cholesky"``, ``"sparse-refute"``.
    """
    m = Fraction(parse_number(margin) if isinstance(margin, str) else margin)
    strict = sense in ("<", ">")
    if sense not in ("<", ">", "<=", ">="):
        raise CertificateFormatError(f"unknown sense {sense!r}")
    if (strict and m <= 0) or (not strict and m != 0):
        raise CertificateFormatError(f"sense {sense!r} with margin {m} is not a valid claim")
    V = sp.csr_matrix(V, dtype=np.float64)
    E = sp.csr_matrix(E, dtype=np.float64)
    n = V.shape[0]
    if V.shape[0] != V.shape[1] or n == 0:
        raise CertificateFormatError(f"definiteness claim on a {V.shape} matrix")
    if not symmetric:
        return _decision("unknown", None, "sparse", "", "symmetry of F does not follow from its "
                   "structure; a float matrix cannot be proved symmetric", sense, m)
    ok, why = fp_environment_ok()
    if not ok:
        return _decision("unknown", None, "sparse", "", f"floating-point environment: {why}",
                         sense, m)
    H = -V if sense in ("<", "<=") else V
    Hs = _sym_lower(H.tocsr())
    Es = _sym_lower(E)
    if Es.nnz and not np.all(np.isfinite(Es.data)) or not np.all(np.isfinite(Hs.data)):
        return _decision("unknown", None, "sparse", "", "non-finite value or error bound", sense, m)
    bnorm = _rowsum_up(Es)
    t0 = time.perf_counter()
    band = _band(Hs)
    b = band.b
    if n * (b + 1) ** 2 > max_band_flops or (b > n // 3 and n <= DENSE_FALLBACK):
        if n <= DENSE_FALLBACK:
            from lmicoop.verification import definiteness

            d = definiteness.decide((V.toarray(), E.toarray()), sense, m, mode="fast",
                                    symmetric=True, improve_margin=improve_margin)
            return Decision(d.status, d.certified_margin, d.margin_decimal,
                            "dense-fallback:" + d.method, d.tolerance,
                            d.detail + f" (bandwidth {b} after RCM: dense Rump test)", d.sense,
                            d.claimed_margin, d.estimate)
        return _decision("unknown", None, "sparse-band-cholesky", "",
                   f"bandwidth {b} after RCM ordering makes the banded factorization too costly "
                   f"(n b^2 = {n * (b + 1) ** 2:.3g} > {max_band_flops:.3g})", sense, m)
    dmax = float(np.max(np.abs(band.ab[0]))) if n else 0.0
    kk = b + 4
    need = (float(_exf.gamma(kk)) * (b + 1) * 4 * max(dmax, 1e-300) + float(bnorm)
            + 2 * U * dmax + 1e-300)
    best = None
    note = ""
    est = math.nan
    s0 = float(m) + 4 * need
    res = _chol_bound(band.ab, s0)
    if res is not None:
        lower, c = res
        best = lower - bnorm
        note = f"shift {s0:.3g}"
        if improve_margin:
            mu = _inverse_iteration(lambda x: cho_solve_banded((c, True), x, check_finite=False),
                                    c.shape[1], iters=15, rtol=1e-4)
            est = s0 + mu
            for frac in (0.9, 0.6):
                s1 = s0 + frac * mu
                if not s1 > s0:
                    break
                r1 = _chol_bound(band.ab, s1)
                if r1 is not None and r1[0] - bnorm > best:
                    best = r1[0] - bnorm
                    note = f"shift {s1:.6g}"
                    break
    dt = time.perf_counter() - t0
    detail_sz = f"n = {n}, bandwidth {b} (RCM), {dt:.2f} s"
    if best is not None and best >= m and (strict or best >= 0):
        kind = "negative" if sense in ("<", "<=") else "positive"
        return _decision("proved", best, "sparse-band-cholesky",
                   f"any symmetric perturbation of F with spectral norm < {decimal_floor(best)} "
                   f"keeps F {kind} definite",
                   f"banded Cholesky of H - sI succeeded ({note}); {detail_sz}; "
                   f"||E|| <= {float(bnorm):.3g}", sense, m, est)
    # not proved: a certified lower bound from a lower shift, then refute with the
    # inverse-iteration vector of that factor (in the RCM order; mapped back)
    lb = None
    vec = None
    scale = max(dmax, 1.0)
    for c in (float(m) - 1e-8 * scale, -1e-8 * scale, -1e-4 * scale, -scale, -1e4 * scale):
        r = _chol_bound(band.ab, c)
        if r is not None:
            lb = r[0] - bnorm
            vp = _inverse_vector_band(r[1])
            if vp is not None:
                vec = np.empty_like(vp)
                vec[band.perm] = vp
            break
    ref = _refute(Hs, Es, m, vec)
    if ref is None and vec is None and n <= 50_000:
        ref = _refute(Hs, Es, m, None)
    if ref is not None:
        val, how = ref
        return _decision("refuted", val, "sparse-refute", "", f"{how} shows lambda_min(H) < {m} "
                   f"({detail_sz})", sense, m)
    if not strict and lb is not None and lb > -Fraction(1, 10**6) * max(int(dmax), 1):
        t = -lb
        return _decision("within_tolerance", lb, "sparse-band-cholesky",
                   f"H + {decimal_floor(t) if t > 0 else '0'} I is positive semidefinite",
                   f"semidefinite claim proved only up to a tolerance; {detail_sz}", sense, m)
    return _decision("unknown", None, "sparse-band-cholesky", "",
               f"neither proved nor refuted (best certified bound "
               f"{'none' if lb is None else decimal_floor(lb)}); {detail_sz}", sense, m)


def decide_norm_sparse(V: sp.spmatrix, E: sp.spmatrix, bound) -> Decision:
    """Decide ``||F||_F <= bound`` for a sparse ``F`` with ``|V - F| <= E``."""
    bq = Fraction(parse_number(bound) if isinstance(bound, str) else bound)
    V = sp.csr_matrix(V)
    E = sp.csr_matrix(E)
    if bq < 0:
        raise CertificateFormatError("a norm bound must be >= 0")
    if not V.nnz and not E.nnz:
        return _decision("proved", bq, "sparse-norm", f"||F||_F = 0 <= {bq}", "F is exactly zero",
                   "norm<=", bq)
    hi = (abs(V) + E).tocsr()
    sq = hi.multiply(hi).data
    if not np.all(np.isfinite(sq)):
        return _decision("unknown", None, "sparse-norm", "", "non-finite entries", "norm<=", bq)
    up = _fsum_up(sq) * Fraction(_infl(4))
    if up <= bq * bq:
        slack = bq - _sqrt_up(up)
        return _decision("proved", max(slack, Fraction(0)), "sparse-norm",
                   f"||F||_F <= {decimal_floor(_sqrt_up(up))}", "norm bound proved",
                   "norm<=", bq)
    lo = (abs(V) - E).tocsr()
    lo.data = np.maximum(lo.data, 0.0)
    sq = lo.multiply(lo).data
    low = Fraction(math.fsum(sq.tolist())) * (1 - Fraction(len(sq) + 4, 2**52)) \
        if sq.size else Fraction(0)
    if low > bq * bq:
        return _decision("refuted", bq - _sqrt_up(low), "sparse-norm", "",
                   "||F||_F exceeds the bound", "norm<=", bq)
    return _decision("unknown", None, "sparse-norm", "", "norm bound neither proved nor refuted",
               "norm<=", bq)


def _sqrt_up(q: Fraction) -> Fraction:
    if q <= 0:
        return Fraction(0)
    num = math.isqrt(q.numerator * q.denominator * 4**60) + 1
    return Fraction(num, q.denominator * 2**60)
