"""Exact mode of the definiteness decision: integer LDL^T or characteristic polynomial.

The matrix is scaled to integers (:class:`_IntSym`); positive semidefiniteness is decided by
an exact LDL^T factorisation or by the signs of the characteristic polynomial (python-flint
when available), whichever is cheaper for the size and bit length; witnesses refute.
"""

from __future__ import annotations

import math
import time
from fractions import Fraction
from typing import Any

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from lmicoop.verification import numbers as _nb

from .decision import Decision, _ceil_str, _decision, _pow2, _strict_tolerance, decimal_floor
from .exact_matrix import ExactMatrix

__all__ = []


# --------------------------------------------------------------------------
# exact mode
# --------------------------------------------------------------------------


class _IntSym:
    """Exact symmetric matrix ``G = N / d`` with integer N (row-major) and d > 0."""

    def __init__(self, n: int, N: list[int], d: int) -> None:
        self.n = n
        self.N = N
        self.d = d
        self._fz: Any = None
        self._rounded: dict[tuple[int, bytes | None], tuple[list[int], bool]] = {}

    def fmpz(self) -> Any:
        if self._fz is None:
            self._fz = _nb._flint.fmpz_mat(self.n, self.n, self.N)
        return self._fz

    def bits(self) -> int:
        return max((abs(x).bit_length() for x in self.N), default=0) + self.d.bit_length()

    def rounded(self, K: int, ex: np.ndarray | None) -> tuple[list[int], bool]:
        """round(G_s * 2^K) entrywise with G_s = D G D, D = diag(2^ex); flag: exact."""
        key = (K, None if ex is None else ex.tobytes())
        hit = self._rounded.get(key)
        if hit is not None:
            return hit
        n, d, N = self.n, self.d, self.N
        exl = [0] * n if ex is None else [int(x) for x in ex.tolist()]
        dpow = d.bit_length() - 1 if d & (d - 1) == 0 else None
        out: list[int] = []
        exact = True
        for i in range(n):
            ei = exl[i]
            row = N[i * n : (i + 1) * n]
            for j in range(n):
                t = K + ei + exl[j]
                x = row[j]
                if dpow is not None and t >= dpow:
                    out.append(x << (t - dpow))
                    continue
                num, den = (x << t, d) if t >= 0 else (x, d << (-t))
                q, r = divmod(2 * num + den, 2 * den)
                if r != den:  # r == den <=> exact division
                    exact = False
                out.append(q)
        self._rounded[key] = (out, exact)
        return out, exact


def _residual_bound(
    Gi: _IntSym, Gf: np.ndarray, s: float, ex: np.ndarray | None, use_flint: bool
) -> Fraction | None:
    """lambda_min(G_s) >= s - ||G_s - s I - L L^T||_F, everything exact."""
    n = Gi.n
    A = np.array(Gf, copy=True)
    A[np.diag_indices(n)] -= s
    L, info = lapack.dpotrf(A, lower=1, clean=1)
    if info != 0 or not np.all(np.isfinite(L)):
        return None
    lmax = float(np.max(np.abs(L))) if n else 0.0
    if lmax == 0.0:
        return None
    k = 62 - math.frexp(lmax)[1]
    Li = np.rint(np.ldexp(L, k)).astype(np.int64)
    K = 2 * k
    Nr, exact = Gi.rounded(K, ex)
    s_q = Fraction(s)
    s_int = round(s_q * _pow2(K))
    if use_flint:
        Lz = _nb._flint.fmpz_mat(n, n, Li.ravel().tolist())
        Ez = _nb._flint.fmpz_mat(n, n, Nr) - Lz * Lz.transpose()
        ents = Ez.entries()
        S = 0
        for i, x in enumerate(ents):
            if i % (n + 1) == 0:
                x = x - s_int
            S += x * x
        S = int(S)
    else:
        LL = _py_gram(Li)
        S = 0
        for i, (a, b) in enumerate(zip(Nr, LL, strict=True)):
            x = a - b - (s_int if i % (n + 1) == 0 else 0)
            S += x * x
    r = math.isqrt(S)
    if r * r != S:
        r += 1
    bound = Fraction(s_int - r) * _pow2(-K)
    if not exact:
        bound -= Fraction(n) * _pow2(-K - 1)
    return bound


def _py_gram(Li: np.ndarray) -> list[int]:
    Lo = np.array(Li.tolist(), dtype=object)
    return (Lo @ Lo.T).ravel().tolist()


def _exact_witness(Gi: _IntSym, v: np.ndarray, use_flint: bool) -> Fraction | None:
    """Exact v^T G v / v^T v for a dyadic rounding of v, if negative."""
    n = Gi.n
    vi = np.rint(np.ldexp(v, 52 - math.frexp(float(np.max(np.abs(v))))[1])).astype(np.int64)
    vl = [int(x) for x in vi.tolist()]
    if not any(vl):
        return None
    if use_flint:
        fz = _nb._flint.fmpz_mat
        w = Gi.fmpz() * fz(n, 1, vl)
        q = int((fz(1, n, vl) * w)[0, 0])
    else:
        q = 0
        N = Gi.N
        for i in range(n):
            row = N[i * n : (i + 1) * n]
            q += vl[i] * sum(a * b for a, b in zip(row, vl, strict=True))
    if q < 0:
        return Fraction(q, Gi.d * sum(x * x for x in vl))
    return None


def _exact_gershgorin(Gi: _IntSym) -> Fraction:
    n, N = Gi.n, Gi.N
    best = None
    for i in range(n):
        row = N[i * n : (i + 1) * n]
        lb = row[i] - (sum(abs(x) for x in row) - abs(row[i]))
        best = lb if best is None else min(best, lb)
    return Fraction(best if best is not None else 0, Gi.d)


def _psd_charpoly(Gi: _IntSym) -> tuple[bool, bool, str]:
    """(psd, pd, reason) from the sign pattern of the characteristic polynomial."""
    n = Gi.n
    coeffs = [int(c) for c in Gi.fmpz().charpoly().coeffs()]
    coeffs += [0] * (n + 1 - len(coeffs))
    for k in range(n + 1):
        c = coeffs[k]
        if c != 0 and (c > 0) != ((n - k) % 2 == 0):
            return False, False, f"coefficient of x^{k} of det(xI - G) breaks the sign pattern"
    zeros = next((k for k in range(n + 1) if coeffs[k] != 0), n)
    return True, zeros == 0, f"{zeros} zero eigenvalue(s), all others > 0"


def _psd_ldl(Gi: _IntSym) -> tuple[bool, bool, str]:
    """(psd, pd, reason) by fraction-free symmetric elimination (Bareiss)."""
    n = Gi.n
    A = [Gi.N[i * n : (i + 1) * n] for i in range(n)]
    A = [list(r) for r in A]
    alive = list(range(n))
    prev = 1
    rank = 0
    while alive:
        k = alive.pop(0)
        p = A[k][k]
        if p < 0:
            return False, False, f"negative pivot at index {k}"
        if p == 0:
            if any(A[k][j] != 0 for j in alive):
                return False, False, f"zero pivot with a nonzero remaining row at index {k}"
            continue
        rank += 1
        rowk = A[k]
        for i in alive:
            ai = A[i]
            aik = ai[k]
            for j in alive:
                if j < i:
                    continue
                val = (p * ai[j] - aik * rowk[j]) // prev
                ai[j] = val
                A[j][i] = val
        prev = p
    return True, rank == n, f"rank {rank}, pivots all >= 0"


def _charpoly_cost(n: int, bits: int) -> float:
    return 0.9 * (n / 120) ** 4 * max(bits, 64) / 137 + 1e-3


def _ldl_cost(n: int, bits: int) -> float:
    return 4e-7 * n**3 * max(1.0, n * max(bits, 64) / 3000) + 1e-3


def _exact_scaled_bound(Gi: _IntSym, Gf: np.ndarray, use_flint: bool) -> Fraction | None:
    """Residual bound for D G D (D = diag(2^e), diagonal ~1), converted back to G.

    Returns a lower bound of lambda_min(G) when it is non-negative, else None.
    """
    n = Gi.n
    dg = np.diagonal(Gf)
    if not np.all(dg > 0):
        return None
    ex = np.clip(-(np.frexp(dg)[1] // 2), -500, 500).astype(np.int64)
    if int(np.max(ex) - np.min(ex)) < 2:
        return None
    with np.errstate(all="ignore"):
        Gs = np.ldexp(Gf, ex[:, None] + ex[None, :])
        if not np.all(np.isfinite(Gs)):
            return None
        ws = float(sla.eigh(Gs, eigvals_only=True, subset_by_index=[0, 0], check_finite=False)[0])
        gap_s = 4 * n * 2.0**-53 * float(np.linalg.norm(Gs))
    if not (ws > 0 and math.isfinite(gap_s)):
        return None
    s = ws - max(0.01 * ws, 16 * gap_s)
    if s <= 0:
        return None
    bs = _residual_bound(Gi, Gs, s, ex, use_flint)
    if bs is None or bs < 0:
        return None
    # x^T G x = y^T (D G D) y with y = D^-1 x, |y| >= |x| / max d_i
    return bs * _pow2(-2 * int(np.max(ex)))


def _decide_exact(
    F: ExactMatrix,
    sense: str,
    m: Fraction,
    exact_limit: int,
    fallback_limit: int,
    budget: float,
    t0: float,
) -> Decision:
    n = F.shape[0]
    strict = sense in ("<", ">")
    use_flint = F.backend == "flint" and _nb.flint_available()
    if not F.is_symmetric():
        ij = F.asymmetric_entry()
        return _decision(
            "refuted",
            None,
            "exact-symmetry",
            "",
            f"F is not symmetric: entry {ij} differs from its transpose "
            f"(claims are about symmetric matrices)",
            sense,
            m,
        )
    if n > exact_limit:
        return _decision(
            "unknown",
            None,
            "size-guard",
            "",
            f"gave up: exact mode limited to {exact_limit} rows, F has {n}",
            sense,
            m,
        )
    sgn = -1 if sense in ("<", "<=") else 1
    mf = _nb.fraction_to_float(m)
    G = F.scale(sgn) - ExactMatrix.identity(n, F.backend).scale(m)
    N, d = G.numer_denom()
    Gi = _IntSym(n, N, d)
    with np.errstate(all="ignore"):
        Gf = sgn * F.to_float()
        Gf[np.diag_indices(n)] -= mf
    finite = bool(np.all(np.isfinite(Gf)))
    beta: Fraction | None = None
    lam: float | None = None
    v = None
    if finite:
        w, vv = sla.eigh(Gf, subset_by_index=[0, 0], check_finite=False)
        lam, v = float(w[0]), vv[:, 0]
        with np.errstate(all="ignore"):
            gap = 4 * n * 2.0**-53 * float(np.linalg.norm(Gf))
        if not math.isfinite(gap):
            gap = 4 * n * 2.0**-53 * float(np.max(np.abs(Gf))) * n
        for rel, absf in ((0.01, 16.0), (0.1, 256.0), (0.5, 4096.0)):
            s = lam - max(rel * abs(lam), absf * gap)
            if not math.isfinite(s):
                break
            beta = _residual_bound(Gi, Gf, s, None, use_flint)
            if beta is not None:
                break
    est = None if lam is None else lam + mf
    if beta is not None and beta >= 0:
        return _exact_proved(
            sense,
            m,
            m + beta,
            "exact-residual-cholesky",
            "float Cholesky of G - sI with exact residual: lambda_min(H) >= "
            f"{decimal_floor(m + beta)} (n={n})",
            est,
        )
    # refutation by an exact witness
    if v is not None and lam is not None and lam <= 0:
        wit = _exact_witness(Gi, v, use_flint)
        if wit is not None:
            lb = beta if beta is not None else _exact_gershgorin(Gi)
            return _decision(
                "refuted",
                m + lb,
                "exact-eigen-refute",
                "",
                f"exact v^T G v / v^T v = {float(wit):.6e} < 0 for a float eigenvector v",
                sense,
                m,
                est,
            )
    # power-of-two scaling for badly scaled matrices
    bs = _exact_scaled_bound(Gi, Gf, use_flint) if finite and n > 1 else None
    if bs is not None and bs >= 0:
        return _exact_proved(
            sense,
            m,
            m + bs,
            "exact-residual-cholesky-scaled",
            f"exact residual bound after power-of-two diagonal scaling (n={n})",
            est,
        )
    # exact fallback decision
    bits = Gi.bits()
    cost = _charpoly_cost(n, bits) if use_flint else _ldl_cost(n, bits)
    remaining = budget - (time.perf_counter() - t0)
    if n <= fallback_limit and cost <= remaining:
        psd, pd, why = _psd_charpoly(Gi) if use_flint else _psd_ldl(Gi)
        method = "exact-charpoly" if use_flint else "exact-ldl"
        if psd:
            return _exact_proved(
                sense, m, m, method, f"exact decision: G = H - mI is PSD ({why})", est
            )
        lb = beta if beta is not None else _exact_gershgorin(Gi)
        return _decision(
            "refuted",
            m + lb,
            method,
            "",
            f"exact decision: G = H - mI is not PSD ({why})",
            sense,
            m,
            est,
        )
    why = (
        f"exact fallback limited to {fallback_limit} rows (n={n})"
        if n > fallback_limit
        else f"exact fallback estimated {cost:.1f} s > remaining budget {remaining:.1f} s"
    )
    if not strict and beta is not None:
        return _decision(
            "within_tolerance",
            beta,
            "exact-residual-cholesky",
            f"H + t I is PSD for t = {_ceil_str(-beta)}",
            f"not decided ({why}); proved lambda_min(H) >= {decimal_floor(beta)}",
            sense,
            m,
            est,
        )
    extra = "" if beta is None else f"; proved lambda_min(H) >= {decimal_floor(m + beta)} only"
    return _decision("unknown", None, "size-guard", "", f"gave up: {why}{extra}", sense, m, est)


def _exact_proved(
    sense: str, m: Fraction, cm: Fraction, method: str, detail: str, est: float | None
) -> Decision:
    if sense in ("<", ">"):
        tol = _strict_tolerance(sense, cm)
    else:
        tol = "semidefiniteness proved exactly"
    return _decision("proved", cm, method, tol, detail, sense, m, est)
