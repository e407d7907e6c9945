"""No imaginary-axis root over a delay range: a rigorous frequency sweep (constant delays).

For ``x' = A_0 x + sum_k A_k x(t - r_k h)`` (constant delays, retarded type) the
characteristic matrix on the imaginary axis is

.. math::

    M(\\omega, h) = i \\omega I - A_0 - \\sum_k A_k e^{-i \\omega r_k h}.

A constraint of sense ``"no-crossing"`` (op ``delay_sweep``) claims

    ``M(omega, h)`` *is nonsingular for every* ``omega in [0, wmax]`` *and every*
    ``h in [0, h_max]``,

and stores a cover of that rectangle by boxes.  With ``wmax`` at least
``||A_0||_2 + sum_k ||A_k||_2`` (an imaginary root ``i omega`` with eigenvector ``v`` has
``|omega| = ||(A_0 + sum_k A_k e^{-i omega r_k h}) v||``, so ``|omega|`` is at most that), and
the real data making ``M(-omega, h)`` the conjugate of ``M(omega, h)``, the claim says: *no
characteristic root on the imaginary axis for any* ``h in [0, h_max]``.  Since the rightmost
roots of a retarded equation depend continuously on ``h`` (and enter ``Re s >= 0`` only
across the axis), this together with a Hurwitz ``A_0 + sum_k A_k`` proves exponential
stability for every constant ``h in [0, h_max]`` (:mod:`lmicoop.delay.sweep`).

:func:`decide_sweep` re-derives everything from the stored data:

1. ``wmax`` is at least a rigorous upper bound of ``||A_0||_2 + sum_k ||A_k||_2``
   (Frobenius and ``sqrt(||.||_1 ||.||_inf)`` bounds, rounded up).
2. The boxes partition ``[0, wmax] x [0, h_max]``: the partition is rebuilt by halving
   (every box lies in one half of its parent, and a node is a leaf exactly when one box
   equals it), so no gap and no overlap can pass.
3. Each box ``[w_c +- dw] x [h_c +- dh]`` is excluded by a small-gain test:
   ``|e^{-ia} - e^{-ib}| <= |a - b|`` gives
   ``||M(w, h) - M(w_c, h_c)||_2 <= p = dw + sum_k ||A_k||_2 r_k (|w_c| dh + h_c dw + dw dh)``
   on the box, so ``sigma_min(M(w_c, h_c)) > p`` proves ``M`` nonsingular on it.  The
   centre matrix is formed in floating point with an a-priori bound of its error (the
   exponentials enclosed in arb balls), and ``sigma_min`` is bounded below by Rump's
   Cholesky test on the Gram matrix ``R^T R`` of its real form ``R = [[Re, -Im], [Im, Re]]``
   (product error ``gamma_{2n} ||R||_F^2``).

Floating-point steps choose nothing that enters a conclusion unbounded; every comparison is
between exact rationals.  The decision is the same in every verification mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

import numpy as np

from ..errors import CertificateFormatError, VerificationError
from .decision import _ETA, Decision, _sqrt_up, _sumsq_up
from .expr_float import float_up, gamma

__all__ = ["SweepData", "sweep_data", "box_test", "enclosing_box_test", "variation_bound",
           "exact_midpoint", "partition_ok",
           "decide_sweep", "decide_sweep_constraint", "MAX_SWEEP_BOXES"]

#: largest number of boxes a certificate may store (the decider refuses more)
MAX_SWEEP_BOXES = 400_000

#: working precision of the exponentials [bits]
_PREC = 80


def _norm2_loose(A: np.ndarray) -> Fraction:
    """Rigorous upper bound of ``||A||_2``: ``min(||A||_F, sqrt(||A||_1 ||A||_inf))``."""
    if A.size == 0 or not A.any():
        return Fraction(0)
    best = None
    fro = _sumsq_up(A)
    if fro is not None:
        best = _sqrt_up(fro)
    n = max(A.shape)
    g = Fraction(gamma(n))
    absA = np.abs(A)
    r1, ri = float(np.max(absA.sum(axis=0))), float(np.max(absA.sum(axis=1)))
    if math.isfinite(r1) and math.isfinite(ri):
        both = _sqrt_up(Fraction(r1) * Fraction(ri) / (1 - g) ** 2 + 2 * n * _ETA)
        best = both if best is None else min(best, both)
    if best is None:
        raise VerificationError("a matrix norm overflows")
    return best


def _norm2_up(A: np.ndarray) -> Fraction:
    """Rigorous, nearly tight upper bound of ``||A||_2``.

    ``t = (1 + 1e-7)^2 s^2`` from the float largest singular value ``s``; Rump's Cholesky
    test on ``fl(t I - A^T A)`` (with the a-priori bound of the product and of the diagonal
    subtraction) proves ``t I - A^T A >= 0``, i.e. ``||A||_2 <= sqrt(t)``.  Falls back to the
    Frobenius / ``sqrt(||A||_1 ||A||_inf)`` bound.
    """
    from .rump import _rump

    loose = _norm2_loose(A)
    if loose == 0:
        return loose
    try:
        s = float(np.linalg.norm(A, 2))
    except np.linalg.LinAlgError:
        return loose
    t = (s * (1 + 1e-7) + 1e-300) ** 2
    if not (math.isfinite(t) and Fraction(t) < loose * loose):
        return loose
    n = A.shape[1]
    G = A.T @ A
    fro2 = _sumsq_up(A)
    if fro2 is None or not np.all(np.isfinite(G)):
        return loose
    W = -G
    W[np.diag_indices(n)] += t
    dmax = Fraction(float(np.max(np.diagonal(G))))
    bnorm = Fraction(gamma(A.shape[0])) * fro2 + n * A.shape[0] * _ETA \
        + Fraction(1, 2**52) * (Fraction(t) + abs(dmax)) + _ETA
    res = _rump(W, 0.25 * (t - s * s), bnorm)
    if res is None or res[0] < 0:
        return loose
    return min(loose, _sqrt_up(Fraction(t)))


def _fro_up(A: np.ndarray) -> Fraction:
    s = _sumsq_up(A)
    if s is None:
        raise VerificationError("a matrix norm overflows")
    return _sqrt_up(s)


@dataclass(frozen=True)
class SweepData:
    """The delay system in the form the box test uses (floats, exact norm bounds)."""

    A: tuple          # A_0, ..., A_K as float arrays (exact doubles)
    ratios: tuple     # r_1, ..., r_K as Fractions (>= 0)
    norm2: tuple      # rigorous upper bounds of ||A_k||_2, k = 0..K (Fractions)
    fro: tuple        # rigorous upper bounds of ||A_k||_F, k = 0..K (Fractions)
    n: int

    @property
    def wmax_bound(self) -> Fraction:
        """Rigorous upper bound of ``||A_0||_2 + sum_k ||A_k||_2`` (imaginary roots)."""
        return sum(self.norm2, Fraction(0))

    @cached_property
    def consts(self) -> _Consts:
        """The box test's per-size constants (computed once per system)."""
        return _Consts(self)


def sweep_data(mats, ratios) -> SweepData:
    """:class:`SweepData` of ``A_0, ..., A_K`` (float arrays) and the ratios ``r_k``."""
    A = tuple(np.ascontiguousarray(np.asarray(a, dtype=float)) for a in mats)
    n = A[0].shape[0]
    if len(A) < 2 or any(a.shape != (n, n) for a in A):
        raise VerificationError("delay_sweep: A0, ..., AK must be square of equal size")
    if not all(np.all(np.isfinite(a)) for a in A):
        raise VerificationError("delay_sweep: non-finite matrix entry")
    r = tuple(Fraction(x) for x in ratios)
    if len(r) != len(A) - 1 or any(x < 0 for x in r):
        raise VerificationError("delay_sweep: one ratio r_k >= 0 per delayed matrix")
    return SweepData(A, r, tuple(_norm2_up(a) for a in A), tuple(_fro_up(a) for a in A), n)


_INFL = 1.0 + 2.0**-40   # covers < 2^12 roundings of a computation of non-negative terms
_TINY = 2.0**-1000       # absolute room for underflow in the same computations


def _up(x: float) -> float:
    """Upper bound of the exact value of a float computation of ``x`` from non-negative terms
    (fewer than 4096 roundings; see ``_INFL``)."""
    return x * _INFL + _TINY


def _exp_ball(w: float, r: float, h: float) -> tuple[complex, float]:
    """``(c, rad)`` with ``|e^{-i w r h} - c| <= rad`` (arb enclosure, float centre)."""
    import flint

    old = flint.ctx.prec
    flint.ctx.prec = _PREC
    try:
        t = flint.arb(w) * flint.arb(r) * flint.arb(h)
        co, si = t.cos(), t.sin()
        cm, sm = float(co.mid()), float(si.mid())
        rad = float(co.rad()) + float(si.rad())
    finally:
        flint.ctx.prec = old
    if not (math.isfinite(cm) and math.isfinite(sm) and math.isfinite(rad)):
        raise VerificationError("an exponential could not be enclosed")
    # float(mid) rounds to nearest: |mid - cm| <= 2^-53 |mid| <= 2^-53 (|cos|, |sin| <= 1)
    return complex(cm, -sm), _up(rad + 2.0**-52)


def _float_up(q: Fraction) -> float:
    return float_up(q)


def _kappa_f(n: int) -> float:
    return float_up(Fraction(n + 3, 2**53) / (1 - Fraction(2 * (n + 3), 2**53)))


class _Consts:
    """Per-size constants of the box test (floats, rounded up)."""

    def __init__(self, data: SweepData):
        n, K = data.n, len(data.A) - 1
        m = 2 * n
        self.nrm = [_float_up(x) for x in data.norm2]
        self.fro = [_float_up(x) for x in data.fro]
        self.r = [float(x) for x in data.ratios]
        self.g_acc = gamma(2 * K + 3)          # entries of the centre matrix
        self.g_gram = gamma(m)                 # the Gram product R^T R
        self.g_sum = gamma(2 * m * m)          # the sum of squares of R
        self.kappa = _kappa_f(m)               # Rump's Cholesky bound, order m
        self.sqrt_n = _up(math.sqrt(n))
        self.m = m
        self.K = K


def variation_bound(data: SweepData, wc: float, dw: float, hc: float, dh: float) -> float:
    """Upper bound of ``||M(w, h) - M(w_c, h_c)||_2`` on ``[w_c +- dw] x [h_c +- dh]``:
    ``dw + sum_k ||A_k|| r_k (|w_c| dh + |h_c| dw + dw dh)`` (``|e^{-ia} - e^{-ib}| <=
    |a - b|``, any signs), rounded up."""
    C = data.consts
    return _up(dw + sum(a * r * (abs(wc) * dh + abs(hc) * dw + dw * dh)
                        for a, r in zip(C.nrm[1:], C.r)))


def exact_midpoint(lo: float, hi: float) -> float | None:
    """``(lo + hi) / 2`` when it is an exact double (halving covers stay exact), else None."""
    return (lo + hi) / 2 if _exact_sum(lo, hi) else None


def _sigma_min_exceeds(data: SweepData, w: float, h: float, target: float) -> bool:
    """Rigorous: ``sigma_min(M(w, h)) > target`` (``w, h`` exact doubles, ``target`` an upper
    bound of the wanted value)."""
    from scipy.linalg import lapack

    C = data.consts
    n = data.n
    Mr = -data.A[0].copy()
    Mi = np.zeros_like(Mr)
    err = 0.0       # upper bound of ||M_exact - M_float||_2 (non-negative terms)
    absc = 0.0
    for k in range(1, C.K + 1):
        c, rad = _exp_ball(w, C.r[k - 1], h)
        Mr -= c.real * data.A[k]
        Mi -= c.imag * data.A[k]
        err += rad * C.fro[k]
        absc += (abs(c.real) + abs(c.imag)) * C.fro[k]
    Mi[np.diag_indices(n)] += w
    if not (np.all(np.isfinite(Mr)) and np.all(np.isfinite(Mi))):
        return False
    # each entry: at most 2K + 2 roundings (products and sums)
    err = _up(err + C.g_acc * (C.fro[0] + abs(w) * C.sqrt_n + absc) + 4 * n * (C.K + 2)
              * 2.0**-1074)
    need2 = _up(_up(target + err) ** 2)
    R = np.empty((2 * n, 2 * n))
    R[:n, :n] = Mr
    R[n:, n:] = Mr
    R[:n, n:] = -Mi
    R[n:, :n] = Mi
    W = R.T @ R
    if not np.all(np.isfinite(W)):
        return False
    m = C.m
    fro2 = float(np.sum(R * R))
    if not math.isfinite(fro2):
        return False
    fro2 = _up(fro2 * (1 + C.g_sum))
    bnorm = _up(C.g_gram * fro2 + m * m * 2.0**-1074)   # ||fl(R^T R) - R^T R||_2
    dg = np.diagonal(W)
    # Rump (BIT 2006): a float Cholesky of W - cI that runs to completion proves
    # lambda_min >= c - kappa (tr(W - cI)_+ + m Uf) - m Uf - u/(1-u) max|d| - bnorm
    tr_pos = _up(math.fsum(x for x in dg.tolist() if x > 0))
    amax0 = float(np.max(np.abs(dg)))
    uf = _up(4 * (m + 2) * (2 + amax0 + abs(need2) * 2) * 2.0**-1074)
    shift = _up(C.kappa * (tr_pos + m * uf) + m * uf + 2.0**-52 * amax0 + bnorm)
    c = _up(need2 + 1.0000001 * shift)
    if not math.isfinite(c):
        return False
    d = dg - c
    A = np.array(W.T, order="F", copy=True)
    A[np.diag_indices(m)] = d
    U, info = lapack.dpotrf(A, lower=0, clean=1, overwrite_a=1)
    if info != 0 or not np.all(np.isfinite(U)):
        return False
    tr = _up(math.fsum(max(x, 0.0) for x in d.tolist()))
    amax = float(np.max(np.abs(d)))
    uf = _up(4 * (m + 2) * (2 + amax) * 2.0**-1074)
    loss = _up(C.kappa * (tr + m * uf) + m * uf + 2.0**-52 * amax + bnorm)
    beta = (c - loss) * (1 - 2.0**-50)          # lower bound of the exact c - loss
    return beta > need2


def _exact_sum(a: float, b: float) -> bool:
    """``a + b`` is an exact double, and halving it is exact (TwoSum error term 0)."""
    s = a + b
    if not math.isfinite(s) or (s != 0 and abs(s) < 2.0**-1020):
        return False
    bb = s - a
    return (a - (s - bb)) + (b - bb) == 0


def box_test(data: SweepData, wlo: float, whi: float, hlo: float, hhi: float,
             *, slack: float = 0.0) -> bool:
    """Rigorous: ``M(w, h)`` is nonsingular on the box (``slack``: extra relative room).

    The box ends must be doubles whose centre and half-widths are exact doubles (the halving
    covers of :mod:`lmicoop.delay.sweep`); otherwise the box is not excluded.
    """
    if not (_exact_sum(wlo, whi) and _exact_sum(hlo, hhi) and _exact_sum(whi, -wlo)
            and _exact_sum(hhi, -hlo)) or whi < wlo or hhi < hlo or hlo < 0:
        return False
    wc, hc = (wlo + whi) / 2, (hlo + hhi) / 2
    dw, dh = (whi - wlo) / 2, (hhi - hlo) / 2
    return _sigma_min_exceeds(data, wc, hc,
                              _up(variation_bound(data, wc, dw, hc, dh) * (1 + slack)))


def enclosing_box_test(data: SweepData, wlo: Fraction, whi: Fraction, hlo: Fraction,
                       hhi: Fraction) -> bool:
    """Rigorous: ``M(w, h)`` nonsingular on the box with exact rational ends (any box).

    The small-gain test of :func:`box_test` on a centred double box that contains it (the
    centre is any double, the half-widths are rounded up); used by the interval certificate
    (:mod:`lmicoop.verification.delay_interval`), whose boxes are halvings of arbitrary
    rational intervals.
    """
    wc, hc = float((wlo + whi) / 2), float((hlo + hhi) / 2)
    if not (math.isfinite(wc) and math.isfinite(hc)):
        return False
    dw = float_up(max(whi - Fraction(wc), Fraction(wc) - wlo, Fraction(0)))
    dh = float_up(max(hhi - Fraction(hc), Fraction(hc) - hlo, Fraction(0)))
    return _sigma_min_exceeds(data, wc, hc, variation_bound(data, wc, dw, hc, dh))


def partition_ok(boxes, w_hi: Fraction, h_hi: Fraction) -> str | None:
    """Why ``boxes`` (rows ``(w_lo, w_hi, h_lo, h_hi)``, Fractions) are not a halving
    partition of ``[0, w_hi] x [0, h_hi]``, or None."""
    stack = [((Fraction(0), w_hi, Fraction(0), h_hi), list(range(len(boxes))))]
    while stack:
        node, idx = stack.pop()
        if not idx:
            return f"no box covers [{float(node[0]):.6g}, {float(node[1]):.6g}] x " \
                   f"[{float(node[2]):.6g}, {float(node[3]):.6g}]"
        if len(idx) == 1 and tuple(boxes[idx[0]]) == node:
            continue
        if any(tuple(boxes[i]) == node for i in idx):
            return "a box overlaps another one"
        done = False
        for ax in (0, 1):
            lo, hi = node[2 * ax], node[2 * ax + 1]
            mid = (lo + hi) / 2
            left = [i for i in idx if boxes[i][2 * ax + 1] <= mid]
            right = [i for i in idx if boxes[i][2 * ax] >= mid]
            if len(left) + len(right) != len(idx):
                continue
            lnode = (node[0], mid, node[2], node[3]) if ax == 0 else (node[0], node[1],
                                                                       node[2], mid)
            rnode = (mid, node[1], node[2], node[3]) if ax == 0 else (node[0], node[1],
                                                                       mid, node[3])
            stack += [(lnode, left), (rnode, right)]
            done = True
            break
        if not done:
            return "the boxes are not a halving partition of the rectangle (a box crosses " \
                   "both mid-lines of its node, or lies outside it)"
    return None


def decide_sweep(mats, ratios, h_max: Fraction, wmax: Fraction, boxes) -> Decision:
    """Decide "``M(omega, h)`` nonsingular on ``[0, wmax] x [0, h_max]``" (see module).

    Parameters
    ----------
    mats : sequence of ndarray
        ``A_0, ..., A_K`` (exact doubles).
    ratios : sequence of Fraction
        ``r_1, ..., r_K``.
    h_max, wmax : Fraction
    boxes : sequence of 4-tuples of Fraction
        ``(w_lo, w_hi, h_lo, h_hi)``.

    Returns
    -------
    Decision
        ``proved`` (certified margin 0) or ``refuted`` with the reason.
    """
    def dec(status, detail):
        return Decision(status, Fraction(0) if status == "proved" else None,
                        "0" if status == "proved" else None, "frequency-sweep", "", detail,
                        "no-crossing", Fraction(0))

    try:
        data = sweep_data(mats, ratios)
    except VerificationError as exc:
        return dec("refuted", str(exc))
    if not (h_max > 0 and wmax > 0):
        return dec("refuted", "h_max and wmax must be positive")
    bound = data.wmax_bound
    if wmax < bound:
        return dec("refuted", f"wmax = {float(wmax):.6g} is below the bound "
                              f"||A0|| + sum ||Ak|| <= {float(bound):.6g} of imaginary roots")
    if len(boxes) > MAX_SWEEP_BOXES:
        return dec("refuted", f"{len(boxes)} boxes (more than {MAX_SWEEP_BOXES})")
    why = partition_ok(boxes, wmax, h_max)
    if why is not None:
        return dec("refuted", why)
    for j, (wlo, whi, hlo, hhi) in enumerate(boxes):
        if not box_test(data, float(wlo), float(whi), float(hlo), float(hhi)):
            return dec("refuted", f"box {j} ([{float(wlo):.6g}, {float(whi):.6g}] x "
                                  f"[{float(hlo):.6g}, {float(hhi):.6g}]) is not excluded: "
                                  "the small-gain test fails there")
    return dec("proved", f"{len(boxes)} boxes of [0, {float(wmax):.6g}] x "
                         f"[0, {float(h_max):.6g}] excluded")


def decide_sweep_constraint(con, env) -> Decision:
    """Decide a ``"no-crossing"`` constraint (op ``delay_sweep``) over the certificate's
    matrices."""
    from . import expr_float as EF

    node = con.expr
    ctx = f"constraint '{con.name}'"

    def exact_float(tree, part):
        V, Er = EF.eval_float(tree, env, context=ctx)
        if np.any(np.asarray(Er) != 0):
            raise VerificationError(f"{ctx}: {part} must be stored numbers (no rounding)")
        return np.asarray(V, dtype=float)

    try:
        mats = [exact_float(a, f"A[{i}]") for i, a in enumerate(node["A"])]
        r = exact_float(node["ratios"], "ratios").ravel()
        h = exact_float(node["h"], "h").ravel()
        wm = exact_float(node["wmax"], "wmax").ravel()
        B = np.vstack([exact_float(b, f"boxes[{j}]") for j, b in enumerate(node["boxes"])])
    except (CertificateFormatError, VerificationError) as exc:
        return Decision("unknown", None, None, "frequency-sweep", "", str(exc)[:200],
                        "no-crossing", Fraction(0))
    if not (np.all(np.isfinite(B)) and np.all(np.isfinite(r)) and math.isfinite(h[0])
            and math.isfinite(wm[0])):
        return Decision("refuted", None, None, "frequency-sweep", "", "non-finite data",
                        "no-crossing", Fraction(0))
    boxes = [tuple(Fraction(float(x)) for x in row) for row in B]
    return decide_sweep(mats, [Fraction(float(x)) for x in r], Fraction(float(h[0])),
                        Fraction(float(wm[0])), boxes)
