"""A decided claim (:class:`Decision`) and the one routine that decides a margin.

Every definiteness or norm check of :mod:`lmicoop.verification` ends in :func:`_decision`:
given the claimed sense and margin and a rigorous bound on the true margin it returns
``proved``, ``refuted``, ``within_tolerance`` or ``unknown`` (never "proved" on a float
estimate). Also here: the floating-point environment self-test (:func:`fp_environment_ok`),
decimal reporting (:func:`decimal_floor`) and the small exact helpers (rounded-up square
roots and sums) the fast and exact modes share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
from scipy.linalg import lapack

from lmicoop.errors import CertificateFormatError, DimensionError, InputValueError
from lmicoop.verification import numbers as _nb
from lmicoop.verification.expr_float import float_up, gamma

from .exact_matrix import ExactMatrix
from .expr import ETA
from .numbers import parse_number

__all__ = ["SENSES", "STATUSES", "Decision", "decimal_floor", "fp_environment_ok"]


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
    return Decision(status, cm, md, method, tolerance, detail, sense, Fraction(m), est)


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


def _isqrt_scaled(q: Fraction) -> tuple[int, int, bool]:
    """``(r, d, exact)`` with ``r = floor(sqrt(q) d)`` for ``q > 0`` and a power-of-two
    multiple ``d`` of q's denominator that keeps about 65 significant bits."""
    a, b = q.numerator, q.denominator
    x = a * b
    t = max(0, (130 - x.bit_length()) // 2 + 1)
    x <<= 2 * t
    r = math.isqrt(x)
    return r, b << t, r * r == x


def _sqrt_up(q: Fraction) -> Fraction:
    """Rational upper bound of sqrt(q) (relative excess < 2^-60)."""
    if q <= 0:
        return Fraction(0)
    r, d, exact = _isqrt_scaled(q)
    return Fraction(r if exact else r + 1, d)


def _sqrt_down(q: Fraction) -> Fraction:
    """Rational lower bound of sqrt(q)."""
    if q <= 0:
        return Fraction(0)
    r, d, _exact = _isqrt_scaled(q)
    return Fraction(r, d)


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


def _ceil_str(t: Fraction) -> str:
    """Decimal string whose value is >= t (the negated floor of -t)."""
    s = decimal_floor(-t)
    if s == "0":
        return s
    return s[1:] if s.startswith("-") else "-" + s
