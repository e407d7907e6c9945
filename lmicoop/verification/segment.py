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
polynomial, "no root in ``[lo, hi]``" by rigorous real-root isolation of the exact integer
polynomial (Arb's ``arb_fmpz_poly_complex_roots`` via python-flint: isolating balls, the real
roots with imaginary part exactly zero; the precision is raised until no root straddles
``lo`` or ``hi``, and roots at ``lo`` or ``hi`` are found by exact evaluation).  (Sturm
sequences were the first implementation: over Q their coefficients explode -- 42 s for one
sequence at degree 36, against 0.04 s for the isolation.)  Constraint senses ``"segment-hurwitz"`` /
``"segment-unstable"`` (op ``segment``, margin 0) are decided here, identically in every mode.
"""

from __future__ import annotations

from fractions import Fraction

from ..errors import CertificateFormatError, VerificationError
from .decision import Decision

__all__ = ["bialternate_sum", "guardian_polynomial", "hurwitz_exact", "roots_in",
           "first_root_bracket", "decide_segment", "decide_segment_constraint", "MAX_ORDER"]

#: largest matrix order decided (the bialternate sum has order n(n-1)/2)
MAX_ORDER = 24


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


#: precisions [bits] tried by the real-root isolation before giving up on separating a root
#: from an end point
_PRECS = (128, 512, 2048, 8192)


def _real_roots(p, prec: int):
    """Isolating intervals ``(lo, hi)`` (exact Fractions) of the real roots of ``p``.

    Arb's ``arb_fmpz_poly_complex_roots`` (python-flint ``fmpz_poly.complex_roots``) returns
    isolating balls of all complex roots, the real ones with imaginary part exactly zero
    (a ball that isolates one root of a real polynomial and meets the real axis holds a real
    root).  A non-real ball whose imaginary part contains 0 would be ambiguous: reported as
    None.
    """
    from .roots import _bounds

    fl = _flint()
    old = fl.ctx.prec
    fl.ctx.prec = prec
    try:
        roots = p.numer().complex_roots()
    finally:
        fl.ctx.prec = old
    out = []
    for c, _m in roots:
        if c.imag.is_zero():
            b = _bounds(c.real)
            if b is None:
                return None
            out.append(b)
        elif c.imag.contains(0):
            return None
    return sorted(out)


def _isolated(p, cuts):
    """Real-root intervals of ``p`` none of which straddles a point of ``cuts`` (precision
    raised as needed); raises VerificationError when a root cannot be separated."""
    for prec in _PRECS:
        iv = _real_roots(p, prec)
        if iv is None:
            continue
        if all(not (a < c < b) and not (a == c < b) and not (a < c == b)
               for a, b in iv for c in cuts):
            return iv
    exact = [c for c in cuts if p(_q(c)) == 0]
    raise VerificationError("a real root of the guardian polynomial could not be separated "
                            f"from the end point(s) {[float(c) for c in cuts]}"
                            + (" (it is a root there)" if exact else ""))


def roots_in(p, lo: Fraction, hi: Fraction) -> int:
    """Number of distinct real roots of ``p`` in ``[lo, hi]`` (rigorous isolation, exact
    evaluation at the end points)."""
    if p == 0:
        raise VerificationError("the guardian polynomial vanishes identically")
    if p.degree() <= 0 or lo > hi:
        return 0
    n = sum(1 for c in (lo, hi) if p(_q(c)) == 0) - (1 if lo == hi and p(_q(lo)) == 0 else 0)
    iv = [(a, b) for a, b in _isolated(p, [lo, hi]) if not (a == b and a in (lo, hi))]
    return n + sum(1 for a, b in iv if lo <= a and b <= hi)


def first_root_bracket(p, lo: Fraction, hi: Fraction, *, rtol: float = 1e-12):
    """``(a, b)`` (doubles, as Fractions) with no root of ``p`` in ``[lo, a]`` and a root in
    ``(a, b)``; None when ``p`` has no root in ``(lo, hi]``.  ``p(lo) != 0`` is required.

    The bracket comes from the isolating interval of the first root (width ~ 2^-128
    relative), widened to the neighbouring doubles; ``rtol`` only caps it.
    """
    import numpy as np

    if p(_q(lo)) == 0:
        raise VerificationError("the guardian vanishes at the start of the segment")
    iv = [(a, b) for a, b in _isolated(p, [lo, hi]) if a > lo and b <= hi]
    if not iv and p(_q(hi)) != 0:
        return None
    if not iv:  # the first root is hi itself (p(hi) = 0, no other root inside)
        a0 = b0 = hi
    else:
        a0, b0 = iv[0]
    a = Fraction(float(np.nextafter(float(a0), -np.inf)))
    while a >= a0:
        a = Fraction(float(np.nextafter(float(a), -np.inf)))
    b = Fraction(float(np.nextafter(float(b0), np.inf)))
    while b <= b0:
        b = Fraction(float(np.nextafter(float(b), np.inf)))
    a = max(a, lo)
    if b - a > Fraction(rtol) * max(abs(a), abs(b)):  # pragma: no cover - arb is tighter
        raise VerificationError("the first root could not be bracketed to rtol")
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
               f"root in [{float(lo):.12g}, {float(hi):.12g}] (exact)")
        return dec("proved" if sense == "segment-hurwitz" else "refuted", why)
    why = (f"the guardian det(M) det(M (+) M) has {k} root(s) in [{float(lo):.12g}, "
           f"{float(hi):.12g}]: A + t D is not Hurwitz there (exact)")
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
