"""Rigorous decisions about the definiteness of symmetric matrices.

A *claim* about a symmetric matrix ``F`` has a sense and a margin ``m``:

=========  =======================  ==========================
sense      claim                    margin
=========  =======================  ==========================
``"<"``    ``F <= -m I``            ``m > 0`` (F neg. definite)
``">"``    ``F >= m I``             ``m > 0`` (F pos. definite)
``"<="``   ``F`` neg. semidefinite  ``m = 0``
``">="``   ``F`` pos. semidefinite  ``m = 0``
=========  =======================  ==========================

With ``H = -F`` for ``"<"``/``"<="`` and ``H = F`` otherwise, the claim is
``G = H - m I >= 0`` (positive semidefinite).  :func:`decide` returns a
:class:`Decision`; its ``certified_margin`` is a rigorous *lower bound* of
``lambda_min(H)`` (that is of ``-lambda_max(F)`` resp. ``lambda_min(F)``).

Methods
-------
*Exact mode* (``F`` an :class:`~lmicoop.verification.numbers.ExactMatrix`):

1. exact symmetry check (an asymmetric ``F`` is *refuted*: the claims are
   only defined for symmetric matrices and a certificate must state them so);
2. ``exact-residual-cholesky``: for a shift ``s`` just below a float estimate
   of ``lambda_min(G)``, a float Cholesky ``G_f - s I ~ L L^T`` and the exact
   residual ``E = G - s I - L L^T`` (``L`` rounded to a dyadic grid, ``G``
   rounded to a finer dyadic grid with the rounding accounted for, integer
   matrix product in ``flint.fmpz_mat``).  Since ``L L^T >= 0``,
   ``lambda_min(G) >= s - ||E||_2 >= s - ||E||_F`` (Weyl), with ``||E||_F``
   bounded above by an integer square root;
3. ``exact-eigen-refute``: a float eigenvector ``v`` of the smallest
   eigenvalue with ``v^T G v < 0`` computed exactly refutes the claim;
4. ``exact-charpoly`` (python-flint) / ``exact-ldl`` (pure Python): an exact
   PSD decision.  For a symmetric (real-rooted) characteristic polynomial
   ``sum c_k x^k`` all roots are ``>= 0`` iff ``(-1)^(n-k) c_k >= 0`` for all
   ``k`` (Descartes); the LDL^T variant is a fraction-free symmetric
   elimination in which a zero pivot requires a zero remaining row.

*Fast mode* (``F`` given as float value and rigorous error bound): Rump's
test (S. M. Rump, *Verification of positive definiteness*, BIT Numerical
Mathematics 46 (2006) 433-452; INTLAB ``isspd``), in the self-contained form

    if the float Cholesky of ``A' = fl(G~ - c I)`` runs to completion then
    ``lambda_min(G) >= c - kappa (tr A' + n U) - n U - u/(1-u) max|A'_ii| - ||G - G~||_2``

with ``kappa = k u / (1 - 2 k u)``, ``k = n + 3`` (Higham, *Accuracy and
Stability*, Thm 10.3, ``|R^T R - A'| <= gamma_{n+1} |R^T||R|``, plus one
extra rounding for reciprocal-based triangular solves and one of slack),
``U`` a generous underflow term and ``||G - G~||_2`` bounded by the
Frobenius or the infinity norm of the error-bound matrix.  Every quantity is
accumulated in exact rational arithmetic from the computed doubles.  Powers
of two diagonal scaling ``D G D`` (exact) is tried for badly scaled matrices;
the margin is then converted back as ``lambda_min(G) >= beta / max d_i^2``.
A floating-point environment self-test (:func:`fp_environment_ok`) runs
before the first fast decision; if it fails, nothing is proved.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from lmicoop.errors import CertificateFormatError, DimensionError, InputValueError
from lmicoop.verification import numbers as _nb
from lmicoop.verification.expr import (
    ETA,
    eval_exact,
    eval_float,
    float_up,
    gamma,
    infer_shape,
    structurally_symmetric,
)
from lmicoop.verification.numbers import ExactMatrix, parse_number

__all__ = [
    "SENSES",
    "STATUSES",
    "Decision",
    "decide",
    "decide_norm_bound",
    "decide_constraint",
    "decide_norm_constraint",
    "decimal_floor",
    "fp_environment_ok",
]

SENSES = ("<", ">", "<=", ">=")
STATUSES = ("proved", "refuted", "within_tolerance", "unknown")

_U = Fraction(1, 2**53)
_U_OVER = Fraction(1, 2**53 - 1)  # u / (1 - u)
_ETA = Fraction(1, 2**1074)
_U_REL = float_up(_U_OVER)

DEFAULT_EXACT_LIMIT = 400
DEFAULT_FALLBACK_LIMIT = 250
DEFAULT_TIME_BUDGET = 30.0


# --------------------------------------------------------------------------
# Decision
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Decision:
    """Outcome of a rigorous check.

    Attributes
    ----------
    status : str
        ``"proved"`` (mathematical proof), ``"refuted"`` (mathematical
        disproof), ``"within_tolerance"`` (the claim is proved only up to the
        tolerance stated in ``tolerance``; not a proof) or ``"unknown"``.
    certified_margin : Fraction or None
        Rigorous lower bound of ``lambda_min(H)`` (``H = -F`` for ``<``/``<=``,
        ``H = F`` for ``>``/``>=``); for norm claims a lower bound of
        ``bound - ||M||_F``.  May be negative when refuted; None when unknown
        (or when no eigenvalue bound applies, e.g. asymmetric input).
    margin_decimal : str or None
        ``certified_margin`` as a decimal string rounded toward ``-inf``
        (~6 significant digits); never larger than ``certified_margin``.
    method : str
        E.g. ``"exact-residual-cholesky"``, ``"exact-charpoly"``,
        ``"exact-ldl"``, ``"exact-eigen-refute"``, ``"rump-isspd"``.
    tolerance : str
        What the result tolerates / how far it holds.
    detail : str
        One-line explanation.
    sense : str
        The claim's sense (``"norm<="`` for norm claims).
    claimed_margin : Fraction
        The claimed margin (the bound for norm claims).
    estimate : float or None
        Float estimate of the quantity bounded by ``certified_margin``.
    """

    status: str
    certified_margin: Fraction | None
    margin_decimal: str | None
    method: str
    tolerance: str
    detail: str
    sense: str = ""
    claimed_margin: Fraction = field(default=Fraction(0))
    estimate: float | None = None

    @property
    def proved(self) -> bool:
        """True iff ``status == "proved"``."""
        return self.status == "proved"

    def to_dict(self) -> dict:
        """JSON-friendly dict (Fractions written as ``"p/q"`` strings)."""
        cm = self.certified_margin
        return {
            "status": self.status,
            "certified_margin": None if cm is None else _nb.format_fraction(cm),
            "margin_decimal": self.margin_decimal,
            "method": self.method,
            "tolerance": self.tolerance,
            "detail": self.detail,
            "sense": self.sense,
            "claimed_margin": _nb.format_fraction(self.claimed_margin),
            "estimate": self.estimate,
        }


def decimal_floor(q: Fraction, digits: int = 6) -> str:
    """Decimal string of ``q`` rounded toward ``-inf`` to ``digits`` significant digits.

    Parameters
    ----------
    q : Fraction
    digits : int

    Returns
    -------
    str
        E.g. ``"1.23456e-3"``; exact value ``<= q``; parses with
        :func:`~lmicoop.verification.numbers.parse_number`.
    """
    q = Fraction(q)
    if q == 0:
        return "0"
    a = abs(q)
    e = len(str(a.numerator)) - len(str(a.denominator))
    # fix e so that 10^e <= a < 10^(e+1)
    while Fraction(10) ** e > a:
        e -= 1
    while Fraction(10) ** (e + 1) <= a:
        e += 1
    shift = digits - 1 - e
    scaled = q * Fraction(10) ** shift
    mant = math.floor(scaled)
    exp10 = -shift
    neg = mant < 0
    ds = str(abs(mant))
    exp10 += len(ds) - 1
    body = ds[0] + ("." + ds[1:].rstrip("0") if ds[1:].rstrip("0") else "")
    return f"{'-' if neg else ''}{body}e{exp10}"


def _decision(
    status: str,
    cm: Fraction | None,
    method: str,
    tolerance: str,
    detail: str,
    sense: str,
    m: Fraction,
    estimate: float | None = None,
) -> Decision:
    if status == "unknown":
        cm = None
    if cm is not None:
        cm = Fraction(cm)
        simple = _simplify_down(cm)
        # a proved claim keeps its threshold (m, or 0) as a valid lower bound
        floor = m if status == "proved" and sense in ("<", ">") else Fraction(0)
        if status == "proved" and cm >= floor > simple:
            simple = floor
        cm = simple
    md = None if cm is None else decimal_floor(cm)
    est = None if estimate is None or not math.isfinite(estimate) else float(estimate)
    return Decision(status, cm, md, method, tolerance, detail, sense, m, est)


def _simplify_down(q: Fraction, bits: int = 96) -> Fraction:
    """A rational <= q with a power-of-two denominator, relative loss < 2^-(bits-2).

    Keeps certified margins readable (Rump bounds carry 2^-1074 terms).
    """
    if q == 0 or q.denominator.bit_length() <= 2 * bits:
        return q
    e = q.numerator.bit_length() - q.denominator.bit_length()
    k = bits - e
    return math.floor(q * _pow2(k)) * _pow2(-k)


def _strict_tolerance(sense: str, cm: Fraction) -> str:
    kind = "negative" if sense == "<" else "positive"
    return (
        f"any symmetric perturbation of F with spectral norm < {decimal_floor(cm)} "
        f"keeps F {kind} definite"
    )


# --------------------------------------------------------------------------
# floating-point environment
# --------------------------------------------------------------------------

_FP_STATE: tuple[bool, str] | None = None


def _fp_selftest() -> tuple[bool, str]:
    u = 2.0**-53
    one = 1.0
    checks: list[tuple[bool, str]] = [
        (one + u == one, "1 + 2^-53 != 1 (not round-to-nearest-even)"),
        (one + 2 * u != one, "1 + 2^-52 == 1"),
        ((one + 2 * u) + u == one + 4 * u, "ties are not rounded to even"),
        (one - u / 2 == one, "1 - 2^-54 != 1 (directed rounding?)"),
        (one + 3 * u / 2 == one + 2 * u, "1 + 3*2^-54 not rounded to nearest"),
        (-one - 3 * u / 2 == -one - 2 * u, "-1 - 3*2^-54 not rounded to nearest"),
        (math.ldexp(1.0, -1074) > 0.0, "smallest subnormal flushed to zero"),
        (math.ldexp(1.0, -1022) / 2 == math.ldexp(1.0, -1023), "subnormal division wrong"),
    ]
    with np.errstate(all="ignore"):
        a = np.array([math.ldexp(1.0, -1022), 1.0])
        checks.append((bool((a / 2)[0] > 0), "numpy flushes subnormal results to zero"))
        b = np.array([math.ldexp(1.0, -1060)])
        checks.append(
            (bool((b * 1024.0)[0] == math.ldexp(1.0, -1050)), "numpy treats subnormals as 0")
        )
        X = np.full((4, 4), math.ldexp(1.0, -540))
        Y = X @ X
        checks.append((bool(Y[0, 0] == math.ldexp(1.0, -1078)), "BLAS flushes subnormals (FTZ)"))
        S = np.full((3, 3), math.ldexp(1.0, -1070)) @ np.full((3, 3), 1.0)
        checks.append(
            (bool(S[0, 0] == 3 * math.ldexp(1.0, -1070)), "BLAS treats subnormal inputs as 0")
        )
        Z = np.array([[1.0, u]]) @ np.array([[1.0], [1.0]])
        checks.append((bool(Z[0, 0] == 1.0), "BLAS dot not round-to-nearest"))
        L, info = lapack.dpotrf(np.array([[4.0, 2.0], [2.0, 5.0]]), lower=1)
        checks.append(
            (info == 0 and np.array_equal(np.tril(L), [[2.0, 0.0], [1.0, 2.0]]), "LAPACK dpotrf")
        )
    for ok, why in checks:
        if not ok:
            return False, why
    return True, "IEEE double, round-to-nearest-even, gradual underflow"


def fp_environment_ok(refresh: bool = False) -> tuple[bool, str]:
    """Self-test of the floating-point environment (cached).

    Checks round-to-nearest-even, no flush-to-zero / denormals-are-zero in
    Python, numpy, BLAS and LAPACK.

    Parameters
    ----------
    refresh : bool
        Re-run instead of using the cached result.

    Returns
    -------
    (bool, str)
        Whether the environment is fit for rigorous float bounds, and why.
    """
    global _FP_STATE
    if _FP_STATE is None or refresh:
        _FP_STATE = _fp_selftest()
    return _FP_STATE


# --------------------------------------------------------------------------
# small exact helpers
# --------------------------------------------------------------------------


def _pow2(k: int) -> Fraction:
    return Fraction(1 << k) if k >= 0 else Fraction(1, 1 << (-k))


def _sqrt_up(q: Fraction) -> Fraction:
    """Rational upper bound of sqrt(q) (relative excess < 2^-60)."""
    if q <= 0:
        return Fraction(0)
    a, b = q.numerator, q.denominator
    x = a * b
    t = max(0, (130 - x.bit_length()) // 2 + 1)
    x <<= 2 * t
    r = math.isqrt(x)
    if r * r != x:
        r += 1
    return Fraction(r, b << t)


def _sqrt_down(q: Fraction) -> Fraction:
    """Rational lower bound of sqrt(q)."""
    if q <= 0:
        return Fraction(0)
    a, b = q.numerator, q.denominator
    x = a * b
    t = max(0, (130 - x.bit_length()) // 2 + 1)
    r = math.isqrt(x << (2 * t))
    return Fraction(r, b << t)


def _frac(x: float) -> Fraction:
    return Fraction(float(x))


def _sum_up(a: np.ndarray) -> Fraction | None:
    """Upper bound of the exact sum of a non-negative float array (None if inf)."""
    n = a.size
    if n == 0:
        return Fraction(0)
    s = float(np.sum(a, dtype=np.float64))
    if not math.isfinite(s):
        return None
    g = Fraction(gamma(n))
    return Fraction(s) / (1 - g)


def _sumsq_up(a: np.ndarray) -> Fraction | None:
    """Upper bound of the exact sum of squares of a float array."""
    n = a.size
    if n == 0:
        return Fraction(0)
    with np.errstate(over="ignore", under="ignore"):
        s = float(np.sum(np.square(a), dtype=np.float64))
    if not math.isfinite(s):
        return None
    g = Fraction(gamma(n))
    return (Fraction(s) / (1 - g) + n * _ETA) / (1 - _U)


def _sumsq_down(a: np.ndarray) -> Fraction:
    """Lower bound of the exact sum of squares of a non-negative float array."""
    n = a.size
    if n == 0:
        return Fraction(0)
    with np.errstate(over="ignore", under="ignore"):
        s = float(np.sum(np.square(a), dtype=np.float64))
    if math.isinf(s):
        s = float(np.finfo(np.float64).max)
    g = Fraction(gamma(n))
    return max(Fraction(0), (Fraction(s) / (1 + g) - n * _ETA) / (1 + _U))


def _spec_norm_up(B: np.ndarray) -> Fraction | None:
    """Upper bound of ||X||_2 for every X with |X| <= B entrywise (B symmetric)."""
    if B.size == 0 or not B.any():
        return Fraction(0)
    fro = _sumsq_up(B)
    best = None if fro is None else _sqrt_up(fro)
    n = B.shape[0]
    rows = np.sum(B, axis=1)
    rmax = float(np.max(rows))
    if math.isfinite(rmax):
        inf_norm = Fraction(rmax) / (1 - Fraction(gamma(n)))
        best = inf_norm if best is None else min(best, inf_norm)
    return best


# --------------------------------------------------------------------------
# input normalisation
# --------------------------------------------------------------------------


def _check_claim(sense: str, margin: Any) -> Fraction:
    if sense not in SENSES:
        raise CertificateFormatError(f"unknown sense {sense!r} (expected one of {SENSES})")
    if isinstance(margin, str):
        m = parse_number(margin)
    elif isinstance(margin, bool):
        raise CertificateFormatError("margin must be a number")
    elif isinstance(margin, (int, Fraction)):
        m = Fraction(margin)
    elif isinstance(margin, float):
        if not math.isfinite(margin):
            raise CertificateFormatError(f"margin {margin!r} is not finite")
        m = Fraction(margin)
    else:
        raise CertificateFormatError(f"margin must be a number, got {type(margin).__name__}")
    if sense in ("<", ">") and m <= 0:
        raise CertificateFormatError(f"strict claim {sense!r} needs a margin > 0, got {m}")
    if sense in ("<=", ">=") and m != 0:
        raise CertificateFormatError(f"semidefinite claim {sense!r} needs margin 0, got {m}")
    return m


def _as_float_pair(F: Any) -> tuple[np.ndarray, np.ndarray]:
    try:
        V, E = F
    except (TypeError, ValueError):
        raise InputValueError("F must be an ExactMatrix or a (value, error bound) pair") from None
    V = np.asarray(V, dtype=np.float64)
    E = np.asarray(E, dtype=np.float64)
    if V.ndim != 2 or V.shape != E.shape:
        raise DimensionError(
            f"value and error bound must be 2-D of equal shape, got {V.shape}, {E.shape}"
        )
    if np.any(E < 0):
        raise InputValueError("error bound has negative entries")
    return V, E


def _exact_to_float_pair(F: ExactMatrix) -> tuple[np.ndarray, np.ndarray]:
    V = F.to_float()
    if F.is_float_exact:
        return V, np.zeros_like(V)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        E = np.abs(V) * _U_REL * (1 + 2.0**-50) + ETA
    E[~np.isfinite(V)] = np.inf
    return V, E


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


def _inverse_iteration(U: np.ndarray, iters: int = 12) -> float:
    """Estimate lambda_min(U^T U) by inverse iteration with Rayleigh quotients (heuristic)."""
    n = U.shape[0]
    rng = np.random.default_rng(12345)
    x = rng.standard_normal(n)
    x /= np.linalg.norm(x)
    rq_old = 0.0
    rq = 0.0
    for _ in range(iters):
        y = sla.solve_triangular(U, x, lower=False, trans="T", check_finite=False)
        z = sla.solve_triangular(U, y, lower=False, check_finite=False)
        rq = float(x @ z)
        nz = float(np.linalg.norm(z))
        if not (math.isfinite(nz) and nz > 0 and rq > 0):
            return 0.0
        x = z / nz
        if abs(rq - rq_old) <= 1e-3 * rq:
            break
        rq_old = rq
    return 1.0 / rq if rq > 0 else 0.0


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
    mu = _inverse_iteration(U)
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
            "e.g. from expr.structurally_symmetric)",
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
    # cheap rigorous refutation by a diagonal entry: G_ii <= dg_i + E_ii + extra_i
    eii = np.zeros(n) if Es is None else np.diagonal(Es)
    with np.errstate(all="ignore"):
        cand = np.nonzero(dg + eii + extra < 0)[0]
    for i in cand[:5].tolist():
        if Fraction(float(dg[i])) + Fraction(float(eii[i])) + Fraction(float(extra[i])) < 0:
            Gl, _ = _materialize(W, Es, extra)
            lb = _lower_bound_fast(W, dg, bnorm, Gl, None)
            cm = None if lb is None else m + lb
            return _decision(
                "refuted",
                cm,
                "float-diagonal-refute",
                "",
                f"diagonal entry {i} of G = H - mI is provably < 0",
                sense,
                m,
                float(dg[i]) + mf,
            )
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
        lb = _lower_bound_fast(W, dg, bnorm, Gl, lam)
        cm = None if lb is None else m + lb
        return _decision(
            "refuted",
            cm,
            "float-witness-refute",
            "",
            f"float eigenvector v with rigorous v^T G v / v^T v <= {float(wit):.3e} < 0",
            sense,
            m,
            est,
        )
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


def _ceil_str(t: Fraction) -> str:
    """Decimal string whose value is >= t (the negated floor of -t)."""
    s = decimal_floor(-t)
    if s == "0":
        return s
    return s[1:] if s.startswith("-") else "-" + s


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


# --------------------------------------------------------------------------
# public entry points
# --------------------------------------------------------------------------


def decide(
    F: ExactMatrix | tuple[np.ndarray, np.ndarray],
    sense: str,
    margin: Fraction | int | str = 0,
    *,
    mode: str = "auto",
    exact_limit: int = DEFAULT_EXACT_LIMIT,
    fallback_limit: int = DEFAULT_FALLBACK_LIMIT,
    time_budget: float = DEFAULT_TIME_BUDGET,
    symmetric: bool | None = None,
    improve_margin: bool = True,
) -> Decision:
    """Decide a definiteness claim about a symmetric matrix rigorously.

    Parameters
    ----------
    F : ExactMatrix or (numpy.ndarray, numpy.ndarray)
        The exact matrix, or a float value with an entrywise rigorous error
        bound (e.g. from :func:`~lmicoop.verification.expr.eval_float`).
    sense : {"<", ">", "<=", ">="}
        See the module docstring.
    margin : Fraction, int or str
        ``m > 0`` for strict senses, ``0`` for semidefinite ones.
    mode : {"auto", "exact", "fast"}
        ``auto``: exact for an ExactMatrix with at most ``exact_limit`` rows,
        fast otherwise.
    exact_limit : int
        Largest order handled in exact mode (residual bound).
    fallback_limit : int
        Largest order for the exact charpoly / LDL decision.
    time_budget : float
        Seconds; the exact fallback is not started if its estimated cost
        exceeds the remaining budget.
    symmetric : bool, optional
        For float input only: True when exact symmetry of F is established
        elsewhere.  Without it a float pair can be refuted (provably
        asymmetric) but never proved.
    improve_margin : bool
        Fast mode: spend extra Cholesky factorizations on a larger margin.

    Returns
    -------
    Decision

    Raises
    ------
    CertificateFormatError
        Unknown sense, wrong margin, non-square or empty F.
    """
    t0 = time.perf_counter()
    m = _check_claim(sense, margin)
    if mode not in ("auto", "exact", "fast"):
        raise InputValueError(f"unknown mode {mode!r}")
    if isinstance(F, ExactMatrix):
        r, c = F.shape
        if r != c:
            raise CertificateFormatError(f"definiteness claim on a non-square {r}x{c} matrix")
        if r == 0:
            raise CertificateFormatError("definiteness claim on an empty matrix")
        if mode == "exact" or (mode == "auto" and r <= exact_limit):
            return _decide_exact(F, sense, m, exact_limit, fallback_limit, time_budget, t0)
        sym_ok = F.is_symmetric()
        if not sym_ok:
            return _decision(
                "refuted",
                None,
                "exact-symmetry",
                "",
                f"F is not symmetric: entry {F.asymmetric_entry()} differs from its transpose",
                sense,
                m,
            )
        V, E = _exact_to_float_pair(F)
        return _decide_fast(V, E, sense, m, True, improve_margin)
    if mode == "exact":
        raise InputValueError("exact mode needs an ExactMatrix, got a float pair")
    V, E = _as_float_pair(F)
    r, c = V.shape
    if r != c:
        raise CertificateFormatError(f"definiteness claim on a non-square {r}x{c} matrix")
    if r == 0:
        raise CertificateFormatError("definiteness claim on an empty matrix")
    return _decide_fast(V, E, sense, m, bool(symmetric), improve_margin)


def _check_bound(bound: Any) -> Fraction:
    if isinstance(bound, str):
        b = parse_number(bound)
    elif isinstance(bound, (int, Fraction)) and not isinstance(bound, bool):
        b = Fraction(bound)
    elif isinstance(bound, float) and math.isfinite(bound):
        b = Fraction(bound)
    else:
        raise CertificateFormatError(f"norm bound must be a number, got {bound!r}"[:100])
    if b < 0:
        raise CertificateFormatError(f"norm bound must be >= 0, got {b}")
    return b


def decide_norm_bound(
    M: ExactMatrix | tuple[np.ndarray, np.ndarray],
    bound: Fraction | int | str,
    *,
    mode: str = "auto",
    exact_limit: int = 2000,
) -> Decision:
    """Decide ``||M||_F <= bound`` rigorously.

    Parameters
    ----------
    M : ExactMatrix or (numpy.ndarray, numpy.ndarray)
        Exact matrix or float value with a rigorous entrywise error bound.
    bound : Fraction, int or str
        Non-negative bound.
    mode : {"auto", "exact", "fast"}
        ``auto``: exact for an ExactMatrix with at most ``exact_limit**2``
        entries.
    exact_limit : int

    Returns
    -------
    Decision
        ``certified_margin`` is a lower bound of ``bound - ||M||_F``.
    """
    b = _check_bound(bound)
    sense = "norm<="
    if mode not in ("auto", "exact", "fast"):
        raise InputValueError(f"unknown mode {mode!r}")
    if isinstance(M, ExactMatrix):
        r, c = M.shape
        if mode == "exact" or (mode == "auto" and r * c <= exact_limit**2):
            N, d = M.numer_denom()
            S = sum(x * x for x in N)
            nrm_up = _sqrt_up(Fraction(S, d * d))
            cm = b - nrm_up
            try:  # float estimate for the report only; huge norms overflow a double
                est = math.sqrt(float(Fraction(S, d * d))) if S else 0.0
            except OverflowError:
                est = math.inf
            if S * b.denominator**2 <= b.numerator**2 * d * d:
                return _decision(
                    "proved",
                    max(cm, Fraction(0)),
                    "exact-frobenius",
                    f"||M||_F <= {decimal_floor(b)} holds exactly",
                    "exact comparison of ||M||_F^2 with bound^2",
                    sense,
                    b,
                    est,
                )
            return _decision(
                "refuted",
                cm,
                "exact-frobenius",
                "",
                "exact ||M||_F^2 exceeds bound^2",
                sense,
                b,
                est,
            )
        V, E = _exact_to_float_pair(M)
    else:
        if mode == "exact":
            raise InputValueError("exact mode needs an ExactMatrix, got a float pair")
        V, E = _as_float_pair(M)
    ok, why = fp_environment_ok()
    if not ok:
        return _decision(
            "unknown", None, "fp-selftest", "", f"floating-point self-test failed: {why}", sense, b
        )
    with np.errstate(all="ignore"):
        hi = (np.abs(V) + E) * float_up(1 + Fraction(4, 2**53))
        lo = np.maximum(np.abs(V) - E, 0.0) * (1 - 2.0**-51)
    up = _sumsq_up(hi)
    if up is None or not np.all(np.isfinite(V)):
        return _decision(
            "unknown", None, "float-frobenius", "", "non-finite value or bound", sense, b
        )
    nrm_up = _sqrt_up(up)
    nrm_lo = _sqrt_down(_sumsq_down(lo))
    est = float(np.linalg.norm(V))
    if nrm_up <= b:
        return _decision(
            "proved",
            b - nrm_up,
            "float-frobenius",
            f"||M||_F <= {decimal_floor(b)} with rigorous rounding bounds",
            f"rigorous upper bound of ||M||_F is {float(nrm_up):.6e}",
            sense,
            b,
            est,
        )
    if nrm_lo > b:
        return _decision(
            "refuted",
            b - nrm_up,
            "float-frobenius",
            "",
            f"rigorous lower bound of ||M||_F is {float(nrm_lo):.6e} > bound",
            sense,
            b,
            est,
        )
    return _decision(
        "unknown",
        None,
        "float-frobenius",
        "",
        f"bound {float(b):.6e} lies within [{float(nrm_lo):.6e}, {float(nrm_up):.6e}]",
        sense,
        b,
        est,
    )


def decide_constraint(
    tree: Any,
    env: dict[str, ExactMatrix],
    sense: str,
    margin: Fraction | int | str = 0,
    *,
    mode: str = "auto",
    exact_limit: int = DEFAULT_EXACT_LIMIT,
    fallback_limit: int = DEFAULT_FALLBACK_LIMIT,
    time_budget: float = DEFAULT_TIME_BUDGET,
    context: str = "expression",
) -> Decision:
    """Evaluate a constraint expression and :func:`decide` its claim.

    Exact mode (or auto with at most ``exact_limit`` rows) evaluates the tree
    exactly; fast mode evaluates it in floating point with rigorous error
    bounds and needs the symmetry of the value to follow from the structure
    (:func:`~lmicoop.verification.expr.structurally_symmetric`).

    Parameters
    ----------
    tree : object
    env : dict of str to ExactMatrix
    sense, margin, mode, exact_limit, fallback_limit, time_budget
        As in :func:`decide`.
    context : str
        Prefix of error messages.

    Returns
    -------
    Decision
    """
    shapes = {k: v.shape for k, v in env.items()}
    r, c = infer_shape(tree, shapes, context=context)
    if mode == "exact" or (mode == "auto" and r <= exact_limit):
        F = eval_exact(tree, env, context=context)
        return decide(
            F,
            sense,
            margin,
            mode="exact",
            exact_limit=exact_limit,
            fallback_limit=fallback_limit,
            time_budget=time_budget,
        )
    V, E = eval_float(tree, env, context=context)
    sym = structurally_symmetric(tree, env, context=context)
    return decide((V, E), sense, margin, mode="fast", symmetric=sym)


def decide_norm_constraint(
    tree: Any,
    env: dict[str, ExactMatrix],
    bound: Fraction | int | str,
    *,
    mode: str = "auto",
    exact_limit: int = 2000,
    context: str = "expression",
) -> Decision:
    """Evaluate an expression and decide ``||value||_F <= bound`` (:func:`decide_norm_bound`)."""
    shapes = {k: v.shape for k, v in env.items()}
    r, c = infer_shape(tree, shapes, context=context)
    if mode == "exact" or (mode == "auto" and r * c <= exact_limit**2):
        return decide_norm_bound(eval_exact(tree, env, context=context), bound, mode="exact")
    return decide_norm_bound(eval_float(tree, env, context=context), bound, mode="fast")
