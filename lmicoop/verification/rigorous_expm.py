"""Rigorous enclosures of matrix exponentials and products of them (python-flint ``arb_mat``).

Arb's contract: every function returns balls that contain the exact result for *every* point
input inside the input balls.  ``arb_mat.exp`` (scaling and squaring with a rigorous Taylor
remainder) therefore encloses ``expm(A t)`` for an exact rational ``A`` and ``t`` (converted to
balls at the working precision) and, for a ball input, for every matrix in the ball.

Results leave this module as ``(center, radius)``: ``center`` a float64 array (the nearest
doubles of the ball midpoints) and ``radius`` a float64 array with
``|exact - center| <= radius`` entrywise; the conversion is exact rational arithmetic on the
midpoints and radii (``man_exp``), rounded up.

Functions
---------
:func:`expm_enclosure`        ``expm(A t)`` as (center, radius)
:func:`expm_ball`             the same as an ``arb_mat`` (for chaining)
:func:`monodromy_enclosure`   ``expm(A_m t_m) ... expm(A_1 t_1)``
:func:`spectral_radius_bounds`  rigorous ``lo <= max |eig| <= hi`` of a ball matrix
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from contextlib import contextmanager
from fractions import Fraction

import numpy as np

from ..errors import InputValueError, VerificationError

__all__ = [
    "DEFAULT_PREC",
    "to_arb_mat",
    "expm_ball",
    "expm_enclosure",
    "ball_to_float",
    "monodromy_enclosure",
    "spectral_radius_bounds",
    "eigenvalue_enclosures",
]

#: Working precision (bits) of the enclosures.
DEFAULT_PREC = 128


def _flint():
    try:
        import flint
    except ImportError as exc:  # pragma: no cover - python-flint is a dependency
        raise VerificationError("rigorous matrix exponentials need python-flint") from exc
    return flint


@contextmanager
def _prec(bits: int):
    flint = _flint()
    old = flint.ctx.prec
    flint.ctx.prec = int(bits)
    try:
        yield flint
    finally:
        flint.ctx.prec = old


def _to_fraction(x) -> Fraction:
    if isinstance(x, Fraction):
        return x
    if isinstance(x, str):
        from .numbers import parse_number

        return parse_number(x)
    if isinstance(x, int | np.integer) and not isinstance(x, bool):
        return Fraction(int(x))
    if isinstance(x, float | np.floating):
        if not math.isfinite(float(x)):
            raise InputValueError(f"non-finite number {x}")
        return Fraction(float(x))
    raise InputValueError(f"cannot read {x!r} as an exact number")


def _arb_of(flint, q: Fraction, rad: float = 0.0):
    if q.denominator == 1:
        a = flint.arb(flint.fmpz(q.numerator))
    else:
        a = flint.arb(flint.fmpq(q.numerator, q.denominator))
    if rad:
        a = a + flint.arb(0, float(rad))
    return a


def to_arb_mat(M, radius=None, *, prec: int = DEFAULT_PREC):
    """An ``arb_mat`` containing the exact matrix ``M`` (plus ``radius`` entrywise).

    ``M``: an :class:`~lmicoop.verification.exact_matrix.ExactMatrix`, a float array (its doubles
    are exact) or a 2-D sequence of ints / Fractions / number strings.
    """
    from .exact_matrix import ExactMatrix

    if isinstance(M, ExactMatrix):
        rows = M.to_fractions()
    else:
        arr = M if isinstance(M, list | tuple) else np.asarray(M)
        if isinstance(arr, np.ndarray) and arr.ndim != 2:
            raise InputValueError(f"expected a 2-D matrix, got {arr.ndim}-D")
        rows = [[_to_fraction(x) for x in row] for row in arr]
    r = len(rows)
    c = len(rows[0]) if r else 0
    R = None if radius is None else np.asarray(radius, dtype=float)
    with _prec(prec) as flint:
        out = flint.arb_mat(r, c)
        for i in range(r):
            for j in range(c):
                out[i, j] = _arb_of(flint, rows[i][j], 0.0 if R is None else R[i, j])
    return out


def expm_ball(A, t=1, *, radius=None, prec: int = DEFAULT_PREC):
    """Ball ``arb_mat`` enclosing ``expm(A t)`` (``A`` exact, or a ball with ``radius``)."""
    Ab = A if _is_arb_mat(A) else to_arb_mat(A, radius, prec=prec)
    tq = _to_fraction(t)
    with _prec(prec) as flint:
        if Ab.nrows() != Ab.ncols():
            raise InputValueError(f"expm needs a square matrix, got {Ab.nrows()}x{Ab.ncols()}")
        return (Ab * _arb_of(flint, tq)).exp()


def _is_arb_mat(x) -> bool:
    flint = _flint()
    return isinstance(x, flint.arb_mat)


def _exact_parts(a) -> tuple[Fraction, Fraction]:
    """Exact (midpoint, radius) of an arb as Fractions."""
    if not a.is_finite():
        raise VerificationError("an enclosure is not finite (overflow or too little precision)")
    m, e = a.mid().man_exp()
    r, er = a.rad().man_exp()
    m, e, r, er = int(m), int(e), int(r), int(er)
    mid = Fraction(m) * (Fraction(2) ** e)
    rad = Fraction(r) * (Fraction(2) ** er)
    return mid, rad


def _float_up(q: Fraction) -> float:
    try:
        f = float(q)
    except OverflowError:
        return math.inf
    if math.isfinite(f) and Fraction(f) < q:
        f = math.nextafter(f, math.inf)
    return f


def ball_to_float(B) -> tuple[np.ndarray, np.ndarray]:
    """``(center, radius)`` float arrays with ``|x - center| <= radius`` for every x in ``B``."""
    r, c = B.nrows(), B.ncols()
    C = np.zeros((r, c))
    R = np.zeros((r, c))
    for i in range(r):
        for j in range(c):
            mid, rad = _exact_parts(B[i, j])
            try:
                f = float(mid)
            except OverflowError:
                f = math.inf
            if not math.isfinite(f):
                raise VerificationError("an enclosure midpoint overflows double precision")
            C[i, j] = f
            R[i, j] = _float_up(rad + abs(mid - Fraction(f)))
    return C, R


def expm_enclosure(A, t=1, *, radius=None, prec: int = DEFAULT_PREC
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Rigorous ``(center, radius)`` of ``expm(A t)``.

    Parameters
    ----------
    A : ExactMatrix, float array (exact doubles) or 2-D sequence of exact numbers
    t : int, Fraction, float (exact) or number string
    radius : array, optional
        Entrywise radius around ``A``: the enclosure then holds for every matrix in the ball.
    prec : int
        Working precision in bits.

    Examples
    --------
    >>> C, R = expm_enclosure([[0, 1], [0, 0]], 1)
    >>> C.tolist(), bool(R.max() <= 1e-30)
    ([[1.0, 1.0], [0.0, 1.0]], True)
    """
    return ball_to_float(expm_ball(A, t, radius=radius, prec=prec))


def monodromy_enclosure(matrices: Sequence, durations: Sequence, *, prec: int = DEFAULT_PREC):
    """Ball ``arb_mat`` enclosing ``expm(A_m d_m) ... expm(A_1 d_1)`` (first factor acts first)."""
    if len(matrices) != len(durations) or not matrices:
        raise InputValueError("monodromy_enclosure needs as many durations as matrices (>= 1)")
    out = None
    with _prec(prec):
        for A, d in zip(matrices, durations):
            E = expm_ball(A, d, prec=prec)
            out = E if out is None else E * out
    return out


def eigenvalue_enclosures(B, *, prec: int = DEFAULT_PREC) -> list:
    """Rigorous ``acb`` enclosures of the eigenvalues of every matrix in the ball ``B``.

    Raises
    ------
    VerificationError
        When the eigenvalues cannot be isolated (multiple or clustered eigenvalues).
    """
    flint = _flint()
    with _prec(prec):
        M = flint.acb_mat(B)
        for kw in ({}, {"multiple": True}):
            try:
                return list(M.eig(**kw))
            except ValueError:
                continue
    raise VerificationError("the eigenvalues could not be enclosed (clustered eigenvalues)")


def spectral_radius_bounds(B, *, prec: int = DEFAULT_PREC) -> tuple[float, float]:
    """Rigorous ``(lo, hi)`` with ``lo <= max |eig(M)| <= hi`` for every ``M`` in the ball ``B``."""
    eigs = eigenvalue_enclosures(B, prec=prec)
    lo = -math.inf
    hi = -math.inf
    for z in eigs:
        a = abs(z)
        lo_z = float(a.lower())
        hi_z = float(a.upper())
        lo_z = math.nextafter(lo_z, -math.inf)
        hi_z = math.nextafter(hi_z, math.inf)
        lo, hi = max(lo, lo_z), max(hi, hi_z)
    return max(lo, 0.0), hi
