"""Stability of a delay system for *every* constant delay in an interval (ball arithmetic).

For the retarded system ``x' = A_0 x + sum_k A_k x(t - r_k h)`` (real ``A_k``, ratios
``r_k >= 0``, constant delay scale ``h``) the characteristic function is

.. math::

    f(s, h) = \\det \\Delta(s, h), \\qquad \\Delta(s, h) = sI - A_0 - \\sum_k A_k e^{-s r_k h}.

A constraint of sense ``"interval-stable"`` (op ``delay_interval``) with margin ``alpha >= 0``
claims

    *for every* ``h in [h_lo, h_hi]`` *every characteristic root has* ``Re s < -alpha``,

i.e. exponential stability with decay rate ``alpha`` for every constant delay scale of the
interval (for a retarded system the growth bound is the spectral abscissa).
:func:`decide_interval_stability` proves it from the stored data alone:

1. **Root bound.** A root with ``Re s >= -alpha`` satisfies ``s v = (A_0 + sum_k A_k
   e^{-s r_k h}) v`` with ``|e^{-s r_k h}| <= e^{alpha r_k h_hi}``, so
   ``|s| <= R = ||A_0||_inf + sum_k ||A_k||_inf e^{alpha r_k h_hi}`` (induced max-row-sum
   norm, exact rationals; the exponential bounded above in ball arithmetic).  The stored
   ``omega`` must be ``>= R``.
2. **No crossing of the line** ``Re s = -alpha``.  The stored subdivision tree (a matrix
   read row by row, in preorder: ``0`` leaf, ``1`` split the ``omega`` range at its midpoint,
   ``2`` split the ``h`` range; ``3`` pads the last row after the tree) cuts
   ``[0, omega] x [h_lo, h_hi]`` into boxes; the tree describes a
   cover by construction (entries left over or missing: refuted).  On every leaf box
   ``Delta(-alpha + i w, h)`` is evaluated as a ball matrix (python-flint ``acb_mat``, all
   ``(w, h)`` of the box at once) and proved nonsingular (ball Gaussian elimination,
   ``acb_mat.inv``), block by block where the joint sparsity pattern of the ``A_k`` splits
   ``Delta`` into a direct sum (found here from the exact zeros).  Real data give
   ``f(conj s) = conj f(s)``: negative ``w`` is covered too.
3. **No root at one point** ``h0 in [h_lo, h_hi]`` (stored) with ``Re s >= -alpha``: the
   argument principle on the rectangle ``[-alpha, X] x [-W, W]``, ``X = W = omega + 1 > R``.
   By the symmetry the winding number is ``Delta arg / pi`` along the upper half
   ``X -> X + iW -> -alpha + iW -> -alpha``.  That path is cut adaptively into segments on
   which the ball ``f(segment)`` excludes 0 (a convex set: the change of ``arg f`` along the
   segment is the principal ``Arg(f(b) / f(a))``); the sum of these ball arguments must lie
   in ``(-pi, pi)``, i.e. the count is 0.  No root lies on the rectangle's edges: the left
   edge by these very balls, the others by ``|s| > R``.

Why this proves the claim: for ``h`` in the interval every root with ``Re s >= -alpha`` lies
in ``|s| <= R``, so in the rectangle or on its left edge; by 2. (and ``|s| > R`` beyond
``omega``) no root ever lies on the rectangle's boundary.  The number of roots inside is the
argument-principle integral of the continuous, nonvanishing ``f`` over the boundary: an
integer depending continuously on ``h``, hence constant, and 0 at ``h0`` by 3.  (Roots of a
retarded system cannot enter ``Re s >= -alpha`` from infinity: that is the bound ``R``.)

All conclusions are drawn from ball enclosures with exact rational end points; floating
point is used nowhere in a decision.
"""

from __future__ import annotations

import math
from fractions import Fraction
from functools import cached_property

from ..errors import CertificateFormatError, VerificationError
from .decision import Decision, decimal_floor

__all__ = ["decide_interval_stability", "decide_interval_constraint", "root_bound",
           "IntervalData", "LEAF", "SPLIT_OMEGA", "SPLIT_H", "PAD", "TREE_WIDTH", "MAX_TREE",
           "MAX_DEPTH", "MAX_PIECES", "PREC"]

#: working precision of the ball arithmetic [bits]
PREC = 128
#: tree symbols: a leaf box, a split of the omega range, a split of the h range
LEAF, SPLIT_OMEGA, SPLIT_H = 0, 1, 2
#: padding after the tree (last row only) and the row width the producer uses
PAD, TREE_WIDTH = 3, 4096
#: largest tree (entries) and depth the verifier accepts
MAX_TREE = 400_000
MAX_DEPTH = 80
#: largest number of contour segments of the argument-principle count
MAX_PIECES = 40_000


def _flint():
    import flint

    return flint


def _arb_q(q: Fraction):
    fl = _flint()
    return fl.arb(fl.fmpq(q.numerator, q.denominator))


def _hull(lo: Fraction, hi: Fraction):
    return _arb_q(lo).union(_arb_q(hi))


def _upper(x) -> Fraction | None:
    """Exact upper end of an arb ball (None when not finite)."""
    from .roots import _bounds

    b = _bounds(x)
    return None if b is None else b[1]


class IntervalData:
    """The system of a ``delay_interval`` constraint in ball arithmetic (exact inputs).

    Parameters
    ----------
    mats : list of list of list of Fraction
        ``A_0, A_1, ..., A_K`` (real, square, equal size).
    ratios : list of Fraction
        ``r_1, ..., r_K >= 0`` (delays ``r_k h``).
    alpha : Fraction
        Decay rate (``>= 0``): the line ``Re s = -alpha``.
    """

    def __init__(self, mats, ratios, alpha: Fraction):
        from .roots import _acb_mat_of

        self.n = len(mats[0])
        self.mats, self.ratios, self.alpha = mats, list(ratios), alpha
        self.blocks = _components(mats)
        self.balls = [[_acb_mat_of([[M[i][j] for j in blk] for i in blk]) for M in mats]
                      for blk in self.blocks]
        self.r_balls = [_arb_q(r) for r in ratios]
        fl = _flint()
        self.eyes = [fl.acb_mat([[1 if i == j else 0 for j in range(len(blk))]
                                 for i in range(len(blk))]) for blk in self.blocks]
        self.a_ball = _arb_q(alpha)
        self.norms = [max(sum(abs(x) for x in row) for row in M) for M in mats]

    def delta(self, s, h) -> list:
        """The diagonal blocks of ``Delta(s, h)`` for an acb ``s`` and an arb ``h`` (every
        point of the balls); ``Delta`` is their direct sum up to a permutation."""
        es = [(-s * (r * h)).exp() for r in self.r_balls]
        out = []
        for eye, balls in zip(self.eyes, self.balls):
            D = eye * s - balls[0]
            for A, e in zip(balls[1:], es):
                D = D - A * e
            out.append(D)
        return out

    def det(self, s, h):
        """``det Delta(s, h)`` (the product of the blocks' determinants)."""
        f = None
        for D in self.delta(s, h):
            f = D.det() if f is None else f * D.det()
        return f

    def line_point(self, w_lo: Fraction, w_hi: Fraction):
        """``-alpha + i [w_lo, w_hi]`` as an acb ball."""
        fl = _flint()
        return fl.acb(-self.a_ball, _hull(w_lo, w_hi))

    @cached_property
    def sweep(self):
        """The float data of the small-gain test (:mod:`.frequency_sweep`), when the matrices
        are exact doubles, else None."""
        import numpy as np

        from .frequency_sweep import sweep_data

        try:
            A = [[[float(x) for x in row] for row in M] for M in self.mats]
        except OverflowError:
            return None
        if not all(Fraction(x) == q for M, Mq in zip(A, self.mats)
                   for row, rq in zip(M, Mq) for x, q in zip(row, rq)):
            return None
        try:
            return sweep_data([np.array(M) for M in A], self.ratios)
        except VerificationError:
            return None

    def excluded(self, w_lo, w_hi, h_lo, h_hi) -> bool:
        """``Delta(-alpha + i w, h)`` proved nonsingular for every ``(w, h)`` of the box.

        For ``alpha = 0`` the small-gain test of :mod:`.frequency_sweep` (rigorous floating
        point: ``sigma_min`` at the centre against the variation over the box) is tried
        first; it does not widen with the box like the ball evaluation does.  Then (or for
        ``alpha > 0``) ball Gaussian elimination on ``Delta`` over the box.
        """
        if self.alpha == 0 and (sd := self.sweep) is not None:
            from .frequency_sweep import enclosing_box_test

            if enclosing_box_test(sd, w_lo, w_hi, h_lo, h_hi):
                return True
        for D in self.delta(self.line_point(w_lo, w_hi), _hull(h_lo, h_hi)):
            try:
                D.inv()
            except ZeroDivisionError:
                return False
        return True


def _components(mats) -> list:
    """Index blocks of the joint sparsity pattern of ``A_0, ..., A_K`` (exact zeros): no
    matrix couples two blocks, so ``Delta`` is block diagonal after a permutation (the weakly
    connected components of the pattern's graph, ``scipy.sparse.csgraph``)."""
    import numpy as np
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(mats[0])
    pattern = np.zeros((n, n), dtype=bool)
    for M in mats:
        pattern |= np.array([[x != 0 for x in row] for row in M], dtype=bool)
    _, labels = connected_components(csr_matrix(pattern), directed=True, connection="weak")
    return sorted([int(i) for i in np.flatnonzero(labels == lab)] for lab in set(labels))


def root_bound(data: IntervalData, h_hi: Fraction) -> Fraction | None:
    """Exact upper bound ``R`` of ``|s|`` over roots with ``Re s >= -alpha``, ``h <= h_hi``."""
    total = _arb_q(Fraction(data.norms[0]))
    for nrm, r in zip(data.norms[1:], data.ratios):
        total = total + _arb_q(Fraction(nrm)) * (_arb_q(data.alpha * r * h_hi)).exp()
    return _upper(total)


def walk_tree(tree, omega: Fraction, h_lo: Fraction, h_hi: Fraction, leaf):
    """Walk the preorder tree; call ``leaf(w_lo, w_hi, h_lo, h_hi)`` on every leaf box.

    Returns ``(ok, detail, leaves)``: ``ok`` False at the first leaf ``leaf`` rejects or when
    the tree is malformed (a wrong symbol, too deep, entries missing or left over).
    """
    stack = [(Fraction(0), omega, h_lo, h_hi, 0)]
    pos, leaves, L = 0, 0, len(tree)
    while stack:
        wl, wh, hl, hh, depth = stack.pop()
        if pos >= L:
            return False, (f"the subdivision tree ends after {L} entries with boxes left "
                           "uncovered (a box was removed)"), leaves
        sym = tree[pos]
        pos += 1
        if depth > MAX_DEPTH:
            return False, f"the subdivision tree is deeper than {MAX_DEPTH}", leaves
        if sym == LEAF:
            leaves += 1
            if not leaf(wl, wh, hl, hh):
                return False, (f"Delta(-alpha + i w, h) is not proved nonsingular on the box "
                               f"w in [{float(wl):.6g}, {float(wh):.6g}], h in "
                               f"[{float(hl):.6g}, {float(hh):.6g}] (a root may cross the "
                               "line there)"), leaves
        elif sym == SPLIT_OMEGA:
            m = (wl + wh) / 2
            stack += [(m, wh, hl, hh, depth + 1), (wl, m, hl, hh, depth + 1)]
        elif sym == SPLIT_H:
            m = (hl + hh) / 2
            stack += [(wl, wh, m, hh, depth + 1), (wl, wh, hl, m, depth + 1)]
        else:
            return False, f"entry {pos - 1} of the subdivision tree is {sym}, not 0, 1 or 2 " \
                "(3 pads the end only)", leaves
    if pos != L and (L - pos >= TREE_WIDTH or any(x != PAD for x in tree[pos:])):
        return False, (f"the subdivision tree has {L - pos} entries beyond a complete cover "
                       "other than the last row's padding (malformed)"), leaves
    return True, "", leaves


def _contour(data: IntervalData, h0: Fraction, X: Fraction, W: Fraction):
    """Winding count at ``h0``: ``(count or None, pieces, detail)`` (see module step 3)."""
    fl = _flint()
    a = -data.alpha
    h = _arb_q(h0)
    # the upper half path as three straight edges, each (start, end) in exact coordinates
    edges = [((X, Fraction(0)), (X, W)), ((X, W), (a, W)), ((a, W), (a, Fraction(0)))]
    cache: dict = {}

    def f_point(z):
        if z not in cache:
            cache[z] = data.det(fl.acb(_arb_q(z[0]), _arb_q(z[1])), h)
        return cache[z]

    total = fl.arb(0)
    pieces = 0
    for za, zb in edges:
        todo = [(za, zb)]
        while todo:
            p, q = todo.pop()
            pieces += 1
            if pieces > MAX_PIECES:
                return None, pieces, f"more than {MAX_PIECES} contour segments"
            box = fl.acb(_hull(min(p[0], q[0]), max(p[0], q[0])),
                         _hull(min(p[1], q[1]), max(p[1], q[1])))
            F = data.det(box, h)
            arg = None
            if not F.contains(0):
                arg = (f_point(q) / f_point(p)).arg()
                if not (arg.is_finite() and arg.rad() < 0.05):
                    arg = None
            if arg is None:
                m = ((p[0] + q[0]) / 2, (p[1] + q[1]) / 2)
                if m == p or m == q:
                    return None, pieces, "contour segment too small"
                todo += [(m, q), (p, m)]  # p -> m first
                continue
            total = total + arg
        # end of edge
    pi = fl.arb.pi()
    t = total / pi
    lo, hi = _lohi(t)
    if lo is None:
        return None, pieces, "the argument sum is not finite"
    k = math.floor(hi)
    if hi - k < 0.25 and k - lo < 0.25 and k == math.ceil(lo):
        return k, pieces, ""
    return None, pieces, f"the argument sum / pi in [{lo:.6g}, {hi:.6g}] is not an integer"


def _lohi(x):
    from .roots import _bounds

    b = _bounds(x)
    return (None, None) if b is None else (float(b[0]), float(b[1]))


def decide_interval_stability(mats, ratios, h_lo: Fraction, h_hi: Fraction, h0: Fraction,
                              omega: Fraction, tree, alpha: Fraction) -> Decision:
    """Decide "every root has ``Re s < -alpha`` for every ``h in [h_lo, h_hi]``" (module).

    Parameters
    ----------
    mats : list of list of list of Fraction
        ``A_0, ..., A_K``.
    ratios : list of Fraction
        ``r_1, ..., r_K``.
    h_lo, h_hi, h0 : Fraction
        The interval and the point of the argument-principle count.
    omega : Fraction
        Top of the covered frequency range (``>= R``).
    tree : sequence of Fraction
        Preorder subdivision tree (:data:`LEAF`, :data:`SPLIT_OMEGA`, :data:`SPLIT_H`).
    alpha : Fraction
        ``>= 0``.

    Returns
    -------
    Decision
        ``proved`` (certified margin ``alpha``), ``refuted`` (bad data, a malformed tree, a
        nonzero root count at ``h0``) or ``unknown`` (a box not proved, a budget).
    """
    method = "interval-exclusion-arb"

    def dec(status, detail, cm=None):
        return Decision(status, cm, None if cm is None else decimal_floor(cm), method, "",
                        detail[:300], "interval-stable", alpha)

    if alpha < 0:
        return dec("refuted", "the decay rate (margin) is negative")
    if any(r < 0 for r in ratios):
        return dec("refuted", "a delay ratio r_k is negative")
    if not (0 <= h_lo <= h0 <= h_hi):
        return dec("refuted", "the interval data violate 0 <= h_lo <= h0 <= h_hi")
    if not omega > 0:
        return dec("refuted", "the frequency range omega is not positive")
    if len(tree) > MAX_TREE:
        return dec("unknown", f"the subdivision tree has more than {MAX_TREE} entries")
    fl = _flint()
    old = fl.ctx.prec
    fl.ctx.prec = PREC
    try:
        data = IntervalData(mats, ratios, alpha)
        R = root_bound(data, h_hi)
        if R is None:
            return dec("unknown", "the root bound R is not finite")
        if omega < R:
            return dec("refuted", f"the covered frequencies [0, {_f(omega):.6g}] stop below "
                                  f"the root bound R = {_f(R):.6g}")
        ok, detail, leaves = walk_tree(tree, omega, h_lo, h_hi, data.excluded)
        if not ok:
            status = "unknown" if detail.startswith("Delta") else "refuted"
            return dec(status, detail)
        X = W = omega + 1
        count, pieces, why = _contour(data, h0, X, W)
        if count is None:
            return dec("unknown", f"argument principle at h0 = {float(h0):.6g}: {why}")
        if count != 0:
            return dec("refuted", f"at h0 = {float(h0):.6g} {count} root(s) have "
                                  f"Re s > -{float(alpha):.6g} (argument principle)")
        return dec("proved", f"no root on Re s = -{float(alpha):.6g} for h in "
                             f"[{float(h_lo):.6g}, {float(h_hi):.6g}] ({leaves} boxes, "
                             f"|w| <= {float(omega):.6g}) and none to its right at h0 = "
                             f"{float(h0):.6g} ({pieces} contour segments)", alpha)
    finally:
        fl.ctx.prec = old


def decide_interval_constraint(con, env, margin: Fraction) -> Decision:
    """Decide an ``"interval-stable"`` constraint (op ``delay_interval``)."""
    from . import expr as E

    node = con.expr
    ctx = f"constraint '{con.name}'"

    def scalar(t):
        return E.eval_exact(t, env, context=ctx).entry(0, 0)

    try:
        mats = [E.eval_exact(a, env, context=ctx).to_fractions() for a in node["A"]]
        ratios = [scalar(t) for t in node["r"]]
        h_lo, h_hi, h0, omega = (scalar(node[k]) for k in ("lo", "hi", "h0", "omega"))
        T = E.eval_exact(node["tree"], env, context=ctx)
        if T.shape[0] * T.shape[1] > MAX_TREE:
            return Decision("unknown", None, None, "interval-exclusion-arb", "",
                            f"the subdivision tree has more than {MAX_TREE} entries",
                            "interval-stable", margin)
        tree = T.to_fractions()
    except (CertificateFormatError, VerificationError) as exc:
        return Decision("unknown", None, None, "interval-exclusion-arb", "", str(exc)[:200],
                        "interval-stable", margin)
    flat = [x for row in tree for x in row]
    nums = [x for M in mats for row in M for x in row] + [*ratios, h_lo, h_hi, h0, omega,
                                                          margin]
    if not all(math.isfinite(_f(x)) and abs(x) < 2**64 for x in nums):
        return Decision("unknown", None, None, "interval-exclusion-arb", "",
                        "data beyond the range of this decider", "interval-stable", margin)
    codes = []
    for x in flat:
        if x not in (0, 1, 2, 3):
            return Decision("refuted", None, None, "interval-exclusion-arb", "",
                            f"the subdivision tree holds the entry {float(x):.6g}, not 0, 1, "
                            "2 or 3", "interval-stable", margin)
        codes.append(int(x))
    return decide_interval_stability(mats, ratios, h_lo, h_hi, h0, omega, codes, margin)


def _f(x: Fraction) -> float:
    try:
        return float(x)
    except OverflowError:
        return math.inf
