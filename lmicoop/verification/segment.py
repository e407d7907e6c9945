"""Exact decision of "``A + t D`` is Hurwitz for every ``t in [lo, hi]``" (guardian map).

Saydy, Tits & Abed (Math. Control Signals Systems 3, 1990): the map

.. math::  \\nu(M) = \\det M \\cdot \\det(M \\oplus M)

(``M (+) M`` the bialternate sum, eigenvalues ``lambda_i + lambda_j``, ``i < j``) *guards*
the Hurwitz matrices: for ``M`` Hurwitz ``nu(M) != 0``, and on the boundary of the Hurwitz set
(an eigenvalue ``0`` or a pair ``+-j omega``) ``nu(M) = 0``.  Along a segment
``M(t) = A + t D`` the guardian ``nu(t)`` is a polynomial in ``t`` of degree at most
``n + n(n-1)/2``, computed exactly (rational data, python-flint ``fmpq_mat`` determinants at
integer points, exact interpolation).  Hence, exactly:

* ``M(t)`` Hurwitz on ``[lo, hi]``  iff  ``M(lo)`` is Hurwitz and ``nu`` has no root in
  ``[lo, hi]`` (a path of Hurwitz matrices can only leave the set through its boundary;
  conversely a root ``t0`` means ``M(t0)`` has eigenvalues with ``lambda_i + lambda_j = 0``
  or ``lambda_i = 0``: on the axis, or one of a real pair ``+-lambda`` positive);
* ``M(t)`` not Hurwitz for some ``t in [lo, hi]``  iff  ``M(lo)`` is not Hurwitz or ``nu``
  has a root in ``[lo, hi]``.

"``M(lo)`` Hurwitz" is decided by the Routh–Hurwitz criterion on the exact characteristic
polynomial, "no root in ``[lo, hi]``" by a Sturm sequence of the square-free part of ``nu``
(exact rational arithmetic).  Constraint senses ``"segment-hurwitz"`` /
``"segment-unstable"`` (op ``segment``, margin 0) are decided here, identically in every mode.
"""

from __future__ import annotations

from fractions import Fraction

from ..errors import CertificateFormatError, VerificationError
from .decision import Decision

__all__ = ["bialternate_sum", "guardian_polynomial", "hurwitz_exact", "roots_in",
           "first_root_bracket", "decide_segment", "decide_segment_constraint"]

#: largest matrix order decided (the bialternate sum has order n(n-1)/2)
MAX_ORDER = 40


def _flint():
    import flint

    return flint


def _q(x: Fraction):
    fl = _flint()
    return fl.fmpq(x.numerator, x.denominator)


def _F(x) -> Fraction:
    return Fraction(int(x.p), int(x.q))


def bialternate_sum(M):
    """``M (+) M`` (order ``n(n-1)/2``) of an exact matrix given as a list of rows.

    Basis ``e_p ^ e_q`` (``p > q``, ordered by ``p`` then ``q``); column ``(r, s)`` is the
    image ``(M e_r) ^ e_s + e_r ^ (M e_s)`` of the basis vector ``e_r ^ e_s``.
    """
    n = len(M)
    pairs = [(p, q) for p in range(1, n) for q in range(p)]
    index = {pq: k for k, pq in enumerate(pairs)}
    m = len(pairs)
    B = [[Fraction(0)] * m for _ in range(m)]

    def put(i, j, col, val):  # += val * (e_i ^ e_j)
        if i == j or val == 0:
            return
        if i > j:
            B[index[(i, j)]][col] += val
        else:
            B[index[(j, i)]][col] -= val

    for col, (r, s) in enumerate(pairs):
        for i in range(n):
            put(i, s, col, M[i][r])
            put(r, i, col, M[i][s])
    return B


def _det_poly(M0, M1):
    """``det(M0 + t M1)`` as an exact ``fmpq_poly`` (interpolation at ``t = 0..n``)."""
    fl = _flint()
    n = len(M0)
    if n == 0:
        return fl.fmpq_poly([1])
    A = fl.fmpq_mat([[_q(x) for x in row] for row in M0])
    D = fl.fmpq_mat([[_q(x) for x in row] for row in M1])
    pts = list(range(n + 1))
    vals = [(A + D * k).det() for k in pts]
    p = fl.fmpq_poly([0])
    for k, yk in zip(pts, vals):
        if yk == 0:
            continue
        term = fl.fmpq_poly([yk])
        for j in pts:
            if j != k:
                term = term * fl.fmpq_poly([-j, 1]) / (k - j)
        p = p + term
    return p


def guardian_polynomial(A, D):
    """``nu(t) = det(A + t D) det((A + t D) (+) (A + t D))`` exactly (``fmpq_poly``)."""
    return _det_poly(A, D) * _det_poly(bialternate_sum(A), bialternate_sum(D))


def _routh(coeffs) -> bool:
    """Routh–Hurwitz: all roots of ``coeffs`` (highest degree first, leading > 0) in Re < 0."""
    c = [Fraction(x) for x in coeffs]
    if c[0] < 0:
        c = [-x for x in c]
    if any(x <= 0 for x in c):
        return False
    n = len(c) - 1
    if n == 0:
        return True
    r0, r1 = c[0::2], c[1::2]
    width = len(r0)
    r0 += [Fraction(0)] * (width - len(r0) + 1)
    r1 += [Fraction(0)] * (width - len(r1) + 1)
    for _ in range(n - 1):
        if r1[0] <= 0:
            return False
        nxt = [(r1[0] * r0[i + 1] - r0[0] * r1[i + 1]) / r1[0] for i in range(width)]
        nxt.append(Fraction(0))
        r0, r1 = r1, nxt
    return r1[0] > 0


def hurwitz_exact(M) -> bool:
    """Exact: every eigenvalue of the rational matrix ``M`` has negative real part."""
    fl = _flint()
    cp = fl.fmpq_mat([[_q(x) for x in row] for row in M]).charpoly()
    coeffs = [_F(cp[k]) for k in range(cp.degree(), -1, -1)]
    return _routh(coeffs)


def _sturm(p):
    fl = _flint()
    g = p.gcd(p.derivative())
    sf = p / g if g.degree() > 0 else p
    if not isinstance(sf, fl.fmpq_poly):  # pragma: no cover - defensive
        sf = fl.fmpq_poly(sf)
    seq = [sf, sf.derivative()]
    while seq[-1].degree() > 0:
        r = seq[-2] % seq[-1]
        if r == 0:
            break
        seq.append(-r)
    return seq


def _variations(seq, x: Fraction) -> int:
    xq = _q(x)
    signs = [s for s in ((1 if v > 0 else -1 if v < 0 else 0) for v in (p(xq) for p in seq))
             if s != 0]
    return sum(1 for a, b in zip(signs, signs[1:]) if a != b)


def roots_in(p, lo: Fraction, hi: Fraction, seq=None) -> int:
    """Number of distinct real roots of ``p`` in ``[lo, hi]`` (exact; Sturm)."""
    if p == 0:
        raise VerificationError("the guardian polynomial vanishes identically")
    if p.degree() == 0 or lo > hi:
        return 0
    seq = seq or _sturm(p)
    sf = seq[0]
    # square-free Sturm sequence, zeros dropped: V(a) - V(b) counts the roots in (a, b]
    # whether or not a or b is a root
    at_lo = int(sf(_q(lo)) == 0)
    if lo == hi:
        return at_lo
    return at_lo + _variations(seq, lo) - _variations(seq, hi)


def _float_guess(p, lo: Fraction, hi: Fraction):
    """Smallest real root of ``p`` in ``[lo, hi]`` by numpy (a guess, nothing is trusted)."""
    import numpy as np

    c = [float(_F(x)) for x in reversed(p.coeffs())]
    big = max(abs(x) for x in c) or 1.0
    try:
        r = np.roots([x / big for x in c])
    except (np.linalg.LinAlgError, ValueError):
        return None
    real = sorted(x.real for x in r if abs(x.imag) <= 1e-9 * (1 + abs(x)) and
                  float(lo) <= x.real <= float(hi))
    return Fraction(real[0]) if real else None


def first_root_bracket(p, lo: Fraction, hi: Fraction, *, rtol: float = 1e-12):
    """``(a, b)`` (dyadic) with no root of ``p`` in ``[lo, a]`` and a root in ``(a, b]``,
    ``b - a <= rtol * |b|``; None when ``p`` has no root in ``[lo, hi]``."""
    seq = _sturm(p)
    if roots_in(p, lo, hi, seq) == 0:
        return None
    a, b = lo, hi
    g = _float_guess(p, lo, hi)
    if g is not None:  # a floating-point guess, accepted only when two Sturm counts agree
        ga = Fraction(float(g * (1 - rtol / 4)) if g > 0 else float(g * (1 + rtol / 4)))
        gb = Fraction(float(g * (1 + rtol / 4)) if g > 0 else float(g * (1 - rtol / 4)))
        if lo <= ga < gb <= hi and roots_in(p, lo, ga, seq) == 0 and \
                roots_in(p, lo, gb, seq) > 0:
            a, b = ga, gb
    while b - a > Fraction(rtol) * max(abs(a), abs(b)):
        m = Fraction((float(a) + float(b)) / 2)
        if not a < m < b:
            m = (a + b) / 2
        if roots_in(p, lo, m, seq) > 0:
            b = m
        else:
            a = m
    return a, b


def decide_segment(A, D, lo: Fraction, hi: Fraction, sense: str) -> Decision:
    """Decide ``segment-hurwitz`` / ``segment-unstable`` for ``A + t D``, ``t in [lo, hi]``."""
    def dec(status, detail):
        cm = Fraction(0) if status == "proved" else None
        return Decision(status, cm, None if cm is None else "0", "guardian-sturm", "",
                        detail, sense, Fraction(0))

    n = len(A)
    if n > MAX_ORDER:
        return dec("unknown", f"order {n} exceeds {MAX_ORDER}")
    if lo > hi:
        return dec("refuted", "empty interval (lo > hi)")
    Alo = [[a + lo * d for a, d in zip(ra, rd)] for ra, rd in zip(A, D)]
    if not hurwitz_exact(Alo):
        why = f"A + t D is not Hurwitz at t = lo = {float(lo):.12g} (Routh-Hurwitz, exact)"
        return dec("proved" if sense == "segment-unstable" else "refuted", why)
    nu = guardian_polynomial(A, D)
    k = roots_in(nu, lo, hi)
    if k == 0:
        why = (f"A + t D is Hurwitz at t = lo and its guardian (degree {nu.degree()}) has no "
               f"root in [{float(lo):.12g}, {float(hi):.12g}] (Sturm, exact)")
        return dec("proved" if sense == "segment-hurwitz" else "refuted", why)
    why = (f"the guardian det(M) det(M (+) M) has {k} root(s) in [{float(lo):.12g}, "
           f"{float(hi):.12g}]: A + t D is not Hurwitz there (Sturm, exact)")
    return dec("proved" if sense == "segment-unstable" else "refuted", why)


def decide_segment_constraint(con, env) -> Decision:
    """Decide a ``segment-hurwitz`` / ``segment-unstable`` constraint (op ``segment``)."""
    from . import expr as E

    node = con.expr
    ctx = f"constraint '{con.name}'"
    try:
        A = E.eval_exact(node["A"], env, context=ctx).to_fractions()
        D = E.eval_exact(node["D"], env, context=ctx).to_fractions()
        lo = E.eval_exact(node["lo"], env, context=ctx).entry(0, 0)
        hi = E.eval_exact(node["hi"], env, context=ctx).entry(0, 0)
        return decide_segment(A, D, lo, hi, con.sense)
    except (CertificateFormatError, VerificationError) as exc:
        return Decision("unknown", None, None, "guardian-sturm", "", str(exc)[:200], con.sense,
                        Fraction(0))
