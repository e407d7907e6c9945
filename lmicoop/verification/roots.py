"""Rigorous enclosure of a characteristic root of a delay system (Krawczyk test, ball arithmetic).

For ``x' = A_0 x + sum_k A_k x(t - tau_k)`` (constant delays) the characteristic matrix is

.. math::

    \\Delta(s) = sI - A_0 - \\sum_k A_k e^{-s \\tau_k}

and ``s`` is a characteristic root iff ``Delta(s) v = 0`` for some ``v != 0``.  A certificate of
kind ``delay-instability`` stores the data ``A_k``, ``tau_k`` and a complex box ``B``; the
claim (constraint sense ``"root"``, op ``delay_char``) is

    *there is a characteristic root* ``s in B`` *with* ``Re s >= margin > 0``,

which proves that the delay system is unstable (a solution ``e^{st} v`` that grows like
``e^{margin t}``).  :func:`decide_delay_root` re-derives the enclosure from the data alone:

1. ``B' = B  cap  {Re s >= margin}``; empty: **refuted**.
2. *Existence* (Krawczyk 1969, Moore 1977; Rump's form for nonlinear systems): unknowns
   ``x = (s, v_j, j != k)`` with the normalisation ``v_k = 1``, ``F(x) = Delta(s) v`` (``n``
   complex equations in ``n`` complex unknowns, holomorphic).  Around a floating-point
   Newton point ``x~`` (a guess, nothing is trusted) a box ``X`` is formed and, in complex
   ball arithmetic (python-flint ``acb``, 128 bits),

   .. math::  K(X) = \\tilde x - Y F(\\tilde x) + (I - Y J(X))(X - \\tilde x)

   with ``J(X)`` an enclosure of the Jacobian ``[Delta'(s) v, Delta(s) e_j]`` over ``X``
   and ``Y`` a floating-point inverse of ``J(x~)`` (proved invertible).  ``F`` is
   holomorphic, so ``F(x) - F(x~) = int_0^1 J(x~ + t(x - x~)) dt (x - x~)`` and the
   integral lies entrywise in the convex enclosure ``J(X)``; hence ``g(x) = x - Y F(x)``
   maps ``X`` into ``K(X)``.  ``K(X) subset int X`` then gives a fixed point of ``g``
   (Brouwer), i.e. a root ``s`` in the ``s``-component of ``K(X)``; if that box lies in
   ``B'`` the claim is **proved** and the certified margin is the exact lower end of
   ``Re`` over it.
3. *Exclusion*: if ``Delta(s)`` is proved nonsingular on all of ``B'`` (ball Gaussian
   elimination on ``Delta(B'_j)`` over at most :data:`MAX_BOXES` sub-boxes), ``B'`` holds no
   root: **refuted** (a moved root, an edited matrix, a box without a root, a root with
   ``Re s < margin``).
4. Otherwise **unknown**.

All comparisons are between exact rationals (the mid-points and radii of arb balls are
dyadic numbers).  The floating-point steps (Newton, SVD, the inverse ``Y``) only choose the
box; they never enter a conclusion.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from ..errors import CertificateFormatError, VerificationError
from .decision import Decision, decimal_floor

__all__ = ["decide_delay_root", "decide_root_constraint", "enclose_delay_root", "PREC",
           "MAX_BOXES"]

#: working precision of the ball arithmetic [bits]
PREC = 128
#: largest number of sub-boxes of the exclusion test
MAX_BOXES = 1024


# --------------------------------------------------------------------------
# exact <-> ball helpers
# --------------------------------------------------------------------------

def _flint():
    import flint

    return flint


def _frac_of(man_exp) -> Fraction:
    m, e = int(man_exp[0]), int(man_exp[1])
    return Fraction(m * 2**e) if e >= 0 else Fraction(m, 2**-e)


def _bounds(x) -> tuple[Fraction, Fraction] | None:
    """Exact ``(lo, hi)`` of an arb ball, or None when it is not finite."""
    if not x.is_finite():
        return None
    mid = _frac_of(x.mid().man_exp())
    rad = _frac_of(x.rad().man_exp())
    return mid - rad, mid + rad


def _arb_q(q: Fraction):
    fl = _flint()
    return fl.arb(fl.fmpq(q.numerator, q.denominator))


def _arb_hull(lo: Fraction, hi: Fraction):
    """An arb ball containing the interval ``[lo, hi]``."""
    return _arb_q(lo).union(_arb_q(hi))


def _acb_mat_of(M) -> object:
    """``flint.acb_mat`` enclosing an exact matrix (list of lists of Fractions)."""
    fl = _flint()
    return fl.acb_mat([[fl.acb(_arb_q(x)) for x in row] for row in M])


def _float(x: Fraction) -> float:
    try:
        return float(x)
    except OverflowError:
        return math.inf if x > 0 else -math.inf


def _acb_point(z: complex):
    fl = _flint()
    return fl.acb(fl.arb(float(z.real)), fl.arb(float(z.imag)))


def _acb_ball(z: complex, r: float):
    fl = _flint()
    return fl.acb(fl.arb(float(z.real), r), fl.arb(float(z.imag), r))


def _inside(inner, outer) -> bool:
    """``inner`` (acb) lies in the interior of ``outer`` (acb), real and imaginary parts."""
    for part in ("real", "imag"):
        a, b = _bounds(getattr(inner, part)), _bounds(getattr(outer, part))
        if a is None or b is None or not (b[0] < a[0] and a[1] < b[1]):
            return False
    return True


# --------------------------------------------------------------------------
# the characteristic matrix in ball arithmetic
# --------------------------------------------------------------------------

class _Char:
    """``Delta(s)`` and ``Delta'(s)`` in ball arithmetic and in floating point."""

    def __init__(self, mats, taus):
        self.n = len(mats[0])
        self.exact = mats
        self.balls = [_acb_mat_of(M) for M in mats]
        self.taus = list(taus)
        self.tau_balls = [_arb_q(t) for t in taus]
        self.floats = [np.array([[_float(x) for x in row] for row in M]) for M in mats]
        self.tau_f = [_float(t) for t in taus]

    def ball(self, s):
        fl = _flint()
        n = self.n
        eye = fl.acb_mat([[1 if i == j else 0 for j in range(n)] for i in range(n)])
        D = eye * s - self.balls[0]
        Dp = eye
        for A, t in zip(self.balls[1:], self.tau_balls):
            e = (-s * t).exp()
            D = D - A * e
            Dp = Dp + A * (e * t)
        return D, Dp

    def flt(self, s: complex):
        n = self.n
        D = s * np.eye(n) - self.floats[0]
        Dp = np.eye(n, dtype=complex)
        for A, t in zip(self.floats[1:], self.tau_f):
            e = np.exp(-s * t)
            D = D - A * e
            Dp = Dp + t * A * e
        return D, Dp

    def newton(self, s0: complex, maxit: int = 60) -> complex | None:
        """Floating-point Newton on ``det Delta`` (``s <- s - 1/tr(Delta^-1 Delta')``)."""
        s = complex(s0)
        for _ in range(maxit):
            D, Dp = self.flt(s)
            if not np.all(np.isfinite(D)):
                return None
            try:
                tr = np.trace(np.linalg.solve(D, Dp))
            except np.linalg.LinAlgError:
                return s
            if tr == 0 or not np.isfinite(tr):
                return None
            step = 1.0 / tr
            s = s - step
            if abs(step) <= 1e-15 * (1.0 + abs(s)):
                break
        return s if np.isfinite(s) else None


def _krawczyk(ch: _Char, s_t: complex, rad: float):
    """Krawczyk test around the float guess ``s_t``; returns the acb enclosure of the root
    (the ``s``-component of ``K(X)``, inside ``X``) or None."""
    fl = _flint()
    n = ch.n
    D, _ = ch.flt(s_t)
    try:
        _, sv, Vh = np.linalg.svd(D)
    except np.linalg.LinAlgError:
        return None
    v = Vh[-1].conj()
    k = int(np.argmax(np.abs(v)))
    if abs(v[k]) == 0:
        return None
    v = v / v[k]
    idx = [j for j in range(n) if j != k]
    xt = [s_t] + [complex(v[j]) for j in idx]
    # floating-point Jacobian at x~ and its inverse Y (only a preconditioner)
    Df, Dpf = ch.flt(s_t)
    Jf = np.column_stack([Dpf @ v] + [Df[:, j] for j in idx])
    try:
        Yf = np.linalg.inv(Jf)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(Yf)):
        return None
    Y = fl.acb_mat([[_acb_point(complex(Yf[i, j])) for j in range(n)] for i in range(n)])
    try:
        Y.inv()  # Y must be invertible (Y F(x) = 0 => F(x) = 0)
    except ZeroDivisionError:
        return None
    vnorm = max(1.0, float(np.max(np.abs(v))))
    X = [_acb_ball(xt[0], rad * (1.0 + abs(s_t)))] + [_acb_ball(z, rad * vnorm) for z in xt[1:]]
    Xt = [_acb_point(z) for z in xt]

    def full_v(comp):
        out = [fl.acb(1)] * n
        for pos, j in enumerate(idx):
            out[j] = comp[1 + pos]
        return fl.acb_mat([[z] for z in out])

    D_t, _ = ch.ball(Xt[0])
    F_t = D_t * full_v(Xt)
    D_X, Dp_X = ch.ball(X[0])
    vX = full_v(X)
    col0 = Dp_X * vX
    J = fl.acb_mat([[col0[i, 0]] + [D_X[i, j] for j in idx] for i in range(n)])
    eye = fl.acb_mat([[1 if i == j else 0 for j in range(n)] for i in range(n)])
    dX = fl.acb_mat([[X[i] - Xt[i]] for i in range(n)])
    K = fl.acb_mat([[z] for z in Xt]) - Y * F_t + (eye - Y * J) * dX
    for i in range(n):
        if not _inside(K[i, 0], X[i]):
            return None
    return K[0, 0]


def enclose_delay_root(mats, taus, s_guess: complex):
    """Rigorous enclosure of a characteristic root near ``s_guess`` (producer side).

    Parameters
    ----------
    mats : list of list of list of Fraction
        ``A_0, A_1, ..., A_K`` exactly.
    taus : list of Fraction
        ``tau_1, ..., tau_K``.
    s_guess : complex
        Approximate root (e.g. from spectral collocation).

    Returns
    -------
    tuple or None
        ``(re_lo, re_hi, im_lo, im_hi)`` exact Fractions of a box holding a root, or None
        when the Krawczyk test fails at every radius tried.
    """
    fl = _flint()
    old = fl.ctx.prec
    fl.ctx.prec = PREC
    try:
        ch = _Char(mats, taus)
        s = ch.newton(s_guess) or s_guess
        for rad in (1e-13, 1e-11, 1e-9, 1e-7):
            K = _krawczyk(ch, s, rad)
            if K is not None:
                re, im = _bounds(K.real), _bounds(K.imag)
                return re[0], re[1], im[0], im[1]
        return None
    finally:
        fl.ctx.prec = old


def _excluded(ch: _Char, box) -> bool:
    """``Delta(s)`` is proved nonsingular for every ``s`` in the box (no root there)."""
    fl = _flint()
    pending = [box]
    used = 0
    while pending:
        rl, rh, il, ih = pending.pop()
        used += 1
        if used > MAX_BOXES:
            return False
        s = fl.acb(_arb_hull(rl, rh), _arb_hull(il, ih))
        D, _ = ch.ball(s)
        try:
            D.inv()
            continue
        except ZeroDivisionError:
            pass
        if rh - rl >= ih - il:
            m = (rl + rh) / 2
            pending += [(rl, m, il, ih), (m, rh, il, ih)]
        else:
            m = (il + ih) / 2
            pending += [(rl, rh, il, m), (rl, rh, m, ih)]
    return True


def decide_delay_root(mats, taus, box, margin: Fraction) -> Decision:
    """Decide "a characteristic root ``s`` in ``box`` with ``Re s >= margin``" (see module).

    Parameters
    ----------
    mats : list of list of list of Fraction
        ``A_0, ..., A_K`` (square, equal size).
    taus : list of Fraction
        ``tau_1, ..., tau_K`` (``>= 0``).
    box : tuple of Fraction
        ``(re_lo, re_hi, im_lo, im_hi)``.
    margin : Fraction
        ``> 0``.

    Returns
    -------
    Decision
        ``proved`` with the certified margin (exact lower bound of ``Re s``), ``refuted``
        (no root in the part of the box with ``Re s >= margin``) or ``unknown``.
    """
    def dec(status, cm=None, detail="", method="krawczyk-arb"):
        return Decision(status, cm, None if cm is None else decimal_floor(cm), method,
                        "", detail, "root", margin)

    if any(t < 0 for t in taus):
        return dec("refuted", detail="a delay tau_k is negative")
    rl, rh, il, ih = box
    if rl > rh or il > ih:
        return dec("refuted", detail="the box is empty (lower end above upper end)")
    rl = max(rl, margin)
    if rl > rh:
        return dec("refuted", detail=f"the box lies left of Re s = {float(margin):.6g}: no "
                                     "root in it has Re s >= margin")
    fl = _flint()
    old = fl.ctx.prec
    fl.ctx.prec = PREC
    try:
        ch = _Char(mats, taus)
        inner = (rl, rh, il, ih)
        centre = complex(_float((rl + rh) / 2), _float((il + ih) / 2))
        width = max(_float(rh - rl), _float(ih - il))
        guesses = [centre]
        s_n = ch.newton(centre)
        if s_n is not None and abs(s_n - centre) <= 2 * width + 1e-300:
            guesses.insert(0, s_n)
        for s0 in guesses:
            for rad in (1e-13, 1e-11, 1e-9, 1e-7):
                if rad * (1.0 + abs(s0)) > width:
                    break
                K = _krawczyk(ch, s0, rad)
                if K is None:
                    continue
                re, im = _bounds(K.real), _bounds(K.imag)
                if re[0] >= rl and re[1] <= rh and im[0] >= il and im[1] <= ih:
                    return dec("proved", re[0],
                               f"Krawczyk: a unique root in Re [{float(re[0]):.12g}, "
                               f"{float(re[1]):.12g}], Im [{float(im[0]):.12g}, "
                               f"{float(im[1]):.12g}] inside the box")
        if _excluded(ch, inner):
            return dec("refuted", detail="Delta(s) is nonsingular on the whole box (part with "
                                         "Re s >= margin): it holds no characteristic root",
                       method="exclusion-arb")
        return dec("unknown", detail="the Krawczyk test failed and the box could not be "
                                     "excluded")
    finally:
        fl.ctx.prec = old


def decide_root_constraint(con, env, margin: Fraction) -> Decision:
    """Decide a ``"root"`` constraint (op ``delay_char``) over the certificate's matrices."""
    from . import expr as E

    node = con.expr
    ctx = f"constraint '{con.name}'"
    try:
        mats = [E.eval_exact(a, env, context=ctx).to_fractions() for a in node["A"]]
        taus = [E.eval_exact(t, env, context=ctx).entry(0, 0) for t in node["tau"]]
        B = E.eval_exact(node["box"], env, context=ctx).to_fractions()
    except (CertificateFormatError, VerificationError) as exc:
        return Decision("unknown", None, None, "krawczyk-arb", "", str(exc)[:200], "root",
                        margin)
    box = (B[0][0], B[0][1], B[1][0], B[1][1])
    if not all(math.isfinite(_float(x)) for M in mats for r in M for x in r) or not all(
            math.isfinite(_float(x)) for x in (*taus, *box)):
        return Decision("unknown", None, None, "krawczyk-arb", "", "data beyond double range",
                        "root", margin)
    return decide_delay_root(mats, taus, box, margin)
