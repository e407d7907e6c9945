r"""Exact number and matrix codec of lmicoop certificates.

A number in a certificate is a JSON *string* that spells an exact rational:

* decimal: ``"-1.25"``, ``"3"``, ``"1e-3"``, ``"2.5E+4"`` (grammar
  ``-?[0-9]+(\.[0-9]+)?([eE][+-]?[0-9]+)?``; no leading ``+``, no ``"1."`` or
  ``".5"``);
* rational: ``"p/q"`` such as ``"-7/3"`` (``-?[0-9]+/[0-9]+`` with ``q > 0``);
* C99 / Python hexadecimal float: ``"0x1.8p+0"``, ``"-0x1.999999999999ap-4"``
  (as written by :meth:`float.hex`; the binary exponent is mandatory).

Everything else (whitespace, ``nan``, ``inf``, underscores, non-ASCII digits,
empty strings, over-long strings, huge exponents) is rejected with
:class:`~lmicoop.errors.CertificateFormatError`.  The value is always the
exact rational spelled by the string, never a rounded double.

Matrices are encoded as ``{"shape": [r, c], "data": [r*c strings]}`` in
row-major order and decoded to :class:`ExactMatrix`, an immutable exact
rational matrix backed by ``flint.fmpq_mat`` (python-flint) or, when
python-flint is missing or the pure-Python backend is forced, by tuples of
:class:`fractions.Fraction`.  Set the environment variable
``LMICOOP_EXACT_BACKEND=python`` (read at import) or call
:func:`set_backend` to force the fallback.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from fractions import Fraction
from typing import Any

import numpy as np

from lmicoop.errors import CertificateFormatError, InputValueError

__all__ = [
    "MAX_NUMBER_LENGTH", "MAX_DECIMAL_EXPONENT", "MAX_BINARY_EXPONENT", "MAX_DIM", "MAX_ENTRIES",
    "parse_number", "parse_ratio", "format_float", "format_fraction", "fraction_to_float",
    "flint_available", "get_backend", "set_backend", "use_backend",
]


try:  # pragma: no cover - exercised implicitly
    import flint as _flint

    _FLINT_AVAILABLE = True
except ImportError:  # pragma: no cover - depends on the environment
    _flint = None
    _FLINT_AVAILABLE = False


MAX_NUMBER_LENGTH = 400


"""Longest accepted number string (characters)."""


MAX_DECIMAL_EXPONENT = 400


"""Largest accepted ``|e|`` of a decimal exponent ``...e<e>``."""


MAX_BINARY_EXPONENT = 1100


"""Largest accepted ``|p|`` of a hexadecimal exponent ``...p<p>``."""


MAX_DIM = 5000


"""Largest accepted number of rows or columns of a decoded matrix."""


MAX_ENTRIES = 4_000_000


"""Largest accepted number of entries of a decoded matrix."""


_DEC_RE = re.compile(r"(-?)([0-9]+)(?:\.([0-9]+))?(?:[eE]([+-]?[0-9]+))?")


_RAT_RE = re.compile(r"(-?)([0-9]+)/([0-9]+)")


_HEX_RE = re.compile(r"(-?)0[xX]([0-9a-fA-F]+)(?:\.([0-9a-fA-F]*))?[pP]([+-]?[0-9]+)")


_BACKEND = "flint" if _FLINT_AVAILABLE else "python"


if os.environ.get("LMICOOP_EXACT_BACKEND", "").strip().lower() == "python":
    _BACKEND = "python"


# --------------------------------------------------------------------------
# backend switch
# --------------------------------------------------------------------------


def flint_available() -> bool:
    """Return whether python-flint could be imported."""
    return _FLINT_AVAILABLE


def get_backend() -> str:
    """Return the backend used for new :class:`ExactMatrix` objects.

    Returns
    -------
    str
        ``"flint"`` or ``"python"``.
    """
    return _BACKEND


def set_backend(name: str) -> None:
    """Select the backend of new :class:`ExactMatrix` objects.

    Parameters
    ----------
    name : {"flint", "python"}
        ``"flint"`` requires python-flint.

    Raises
    ------
    InputValueError
        Unknown name, or ``"flint"`` without python-flint.
    """
    global _BACKEND
    if name not in ("flint", "python"):
        raise InputValueError(f"unknown exact backend {name!r} (use 'flint' or 'python')")
    if name == "flint" and not _FLINT_AVAILABLE:
        raise InputValueError("python-flint is not installed; only the 'python' backend exists")
    _BACKEND = name


@contextmanager
def use_backend(name: str) -> Iterator[None]:
    """Context manager that temporarily selects a backend (see :func:`set_backend`)."""
    old = _BACKEND
    set_backend(name)
    try:
        yield
    finally:
        set_backend(old)


# --------------------------------------------------------------------------
# numbers
# --------------------------------------------------------------------------


def _bad(s: object, reason: str) -> CertificateFormatError:
    shown = repr(s) if len(repr(s)) <= 60 else repr(s)[:57] + "..."
    return CertificateFormatError(f"bad number {shown}: {reason}")


def parse_ratio(s: str) -> tuple[int, int]:
    """Parse a number string into ``(p, q)`` with ``q > 0`` (not necessarily reduced).

    Parameters
    ----------
    s : str
        Number string (see module docstring for the grammar).

    Returns
    -------
    tuple of int
        Numerator and positive denominator.

    Raises
    ------
    CertificateFormatError
        If ``s`` is not a valid number string.
    """
    if type(s) is not str:
        raise _bad(s, f"expected a string, got {type(s).__name__}")
    if not s:
        raise _bad(s, "empty string")
    if len(s) > MAX_NUMBER_LENGTH:
        raise _bad(s, f"longer than {MAX_NUMBER_LENGTH} characters")
    if "x" in s or "X" in s:
        m = _HEX_RE.fullmatch(s)
        if m is None:
            raise _bad(s, "not a hexadecimal float of the form [-]0x<hex>[.<hex>]p<exp>")
        sign, ip, fp, ex = m.groups()
        fp = fp or ""
        e = int(ex)
        if abs(e) > MAX_BINARY_EXPONENT:
            raise _bad(s, f"binary exponent beyond +-{MAX_BINARY_EXPONENT}")
        p = int(ip + fp, 16)
        e -= 4 * len(fp)
        if e >= 0:
            num, den = p << e, 1
        else:
            num, den = p, 1 << (-e)
    elif "/" in s:
        m = _RAT_RE.fullmatch(s)
        if m is None:
            raise _bad(s, "not a rational of the form [-]<digits>/<digits>")
        sign, ps, qs = m.groups()
        num, den = int(ps), int(qs)
        if den == 0:
            raise _bad(s, "zero denominator")
    else:
        m = _DEC_RE.fullmatch(s)
        if m is None:
            raise _bad(s, "not a decimal, rational p/q or hexadecimal float")
        sign, ip, fp, ex = m.groups()
        fp = fp or ""
        e = int(ex) if ex is not None else 0
        if abs(e) > MAX_DECIMAL_EXPONENT:
            raise _bad(s, f"decimal exponent beyond +-{MAX_DECIMAL_EXPONENT}")
        p = int(ip + fp)
        e -= len(fp)
        if e >= 0:
            num, den = p * 10**e, 1
        else:
            num, den = p, 10 ** (-e)
    if sign:
        num = -num
    return num, den


def parse_number(s: str) -> Fraction:
    """Parse a certificate number string into the exact rational it spells.

    Parameters
    ----------
    s : str
        Decimal (``"-1.25"``, ``"1e-3"``), rational (``"-7/3"``) or hexadecimal
        float (``"0x1.8p+0"``).

    Returns
    -------
    fractions.Fraction
        The exact value.

    Raises
    ------
    CertificateFormatError
        With a one-line reason naming the bad string.
    """
    p, q = parse_ratio(s)
    return Fraction(p, q)


def format_float(x: float) -> str:
    """Encode a double exactly as a hexadecimal float string (:meth:`float.hex`).

    Parameters
    ----------
    x : float
        A finite double (Python or numpy float, or an int that is exactly a double).

    Returns
    -------
    str
        ``float.hex(x)``; :func:`parse_number` returns exactly ``Fraction(x)``.

    Raises
    ------
    InputValueError
        For NaN, infinities, non-real input or ints that are not doubles.
    """
    if isinstance(x, bool):
        raise InputValueError("format_float: bool is not a number")
    if isinstance(x, (int, np.integer)):
        f = float(x)
        if math.isfinite(f) and int(f) == int(x):
            return f.hex()
        raise InputValueError(f"format_float: integer {x} is not exactly a double")
    if not isinstance(x, (float, np.floating)):
        raise InputValueError(f"format_float: expected a float, got {type(x).__name__}")
    f = float(x)
    if not math.isfinite(f):
        raise InputValueError(f"format_float: {f!r} is not finite")
    return f.hex()


def format_fraction(q: Fraction | int) -> str:
    """Encode a rational exactly as ``"p/q"`` (or ``"p"`` for integers).

    Parameters
    ----------
    q : Fraction or int

    Returns
    -------
    str
    """
    if isinstance(q, bool):
        raise InputValueError("format_fraction: bool is not a number")
    if isinstance(q, (int, np.integer)):
        return str(int(q))
    if isinstance(q, Fraction):
        if q.denominator == 1:
            return str(q.numerator)
        return f"{q.numerator}/{q.denominator}"
    if _FLINT_AVAILABLE and isinstance(q, (_flint.fmpq, _flint.fmpz)):
        return format_fraction(_to_fraction(q))
    raise InputValueError(f"format_fraction: expected Fraction or int, got {type(q).__name__}")


def fraction_to_float(q: Fraction) -> float:
    """Round a rational to the nearest double (ties to even), with overflow to +-inf.

    Parameters
    ----------
    q : Fraction

    Returns
    -------
    float
        Correctly rounded value (CPython's int/int true division is
        correctly rounded, subnormals included).
    """
    return _ratio_to_float(q.numerator, q.denominator)


def _ratio_to_float(p: int, q: int) -> float:
    try:
        return p / q
    except OverflowError:
        return math.inf if (p > 0) == (q > 0) else -math.inf


def _to_fraction(x: Any) -> Fraction:
    """Exact conversion of int / Fraction / float / fmpq / fmpz / str to Fraction."""
    if isinstance(x, Fraction):
        return x
    if isinstance(x, bool):
        raise InputValueError("bool is not a matrix entry")
    if isinstance(x, (int, np.integer)):
        return Fraction(int(x))
    if isinstance(x, (float, np.floating)):
        f = float(x)
        if not math.isfinite(f):
            raise InputValueError(f"non-finite entry {f!r}")
        return Fraction(f)
    if isinstance(x, str):
        return parse_number(x)
    if _FLINT_AVAILABLE and isinstance(x, _flint.fmpq):
        return Fraction(int(x.p), int(x.q))
    if _FLINT_AVAILABLE and isinstance(x, _flint.fmpz):
        return Fraction(int(x))
    raise InputValueError(f"cannot use {type(x).__name__} as an exact matrix entry")


def _to_fmpq(x: Any) -> Any:
    if _FLINT_AVAILABLE and isinstance(x, (_flint.fmpq, _flint.fmpz)):
        return _flint.fmpq(x)
    f = _to_fraction(x)
    return _flint.fmpq(f.numerator, f.denominator)
