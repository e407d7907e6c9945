"""Certified stability for every constant delay in an interval (kind ``delay-interval-stability``).

A constant-delay Lyapunov-Krasovskii certificate speaks of one delay ``h``; an interval
``[h_lo, h_hi]`` away from 0 is covered by the time-varying LMIs only, which are much more
conservative (infeasible on the ch. 7 window, docs/delay.md).  :func:`certify_interval`
proves instead, for ``x' = A_0 x + sum_k A_k x(t - r_k h)`` and *every* constant
``h in [h_lo, h_hi]``, that every characteristic root has ``Re s < -alpha`` (exponential
stability with decay rate ``alpha``; ``alpha = 0``: stability) — the spectral argument of
:mod:`lmicoop.verification.delay_interval`:

* the roots move continuously with ``h`` and cannot enter ``Re s >= -alpha`` from infinity
  (a rigorous bound ``|s| <= R``), so it suffices that no root crosses the line
  ``Re s = -alpha`` for ``h`` in the interval (a branch-and-bound cover of
  ``[0, R] x [h_lo, h_hi]`` by boxes on which ``Delta(-alpha + i w, h)`` is proved
  nonsingular in ball arithmetic) and that no root lies right of it at one ``h0``
  (argument principle in ball arithmetic).

The certificate stores the system data (``A0, A1, ...``, ratios ``r1, ...``), the interval
(``h_lo``, ``h_hi``), ``h0``, the covered frequency range ``omega`` and the subdivision tree
(matrix ``tree``, read row by row, preorder, ``0`` leaf / ``1`` split ``omega`` / ``2`` split
``h``, ``3`` pads the last row); ``lmicoop
verify`` walks the tree and re-proves every box and the count from these data alone (a
removed box leaves the tree incomplete; an edited matrix whose system has a crossing in the
interval cannot have every box proved).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ..claims import Claim, Constraint, number_str
from ..errors import CertificateError, InputValueError
from ..results import ResultProtocol
from ..validation import check_scalar
from ..verification import expr as E
from .systems import DelaySystem

__all__ = ["IntervalStability", "certify_interval", "MAX_LEAVES"]

#: default budget of boxes of the producer's branch and bound
MAX_LEAVES = 200_000


@dataclass(frozen=True, eq=False)
class IntervalStability(ResultProtocol):
    """Every constant delay scale in ``[h_lo, h_hi]`` certified: roots in ``Re s < -decay``.

    Attributes
    ----------
    h_lo, h_hi : float
        The interval of constant delay scales (``tau_k = r_k h``).
    decay : float
        Certified decay rate ``alpha`` (every root ``Re s < -alpha``; 0: stability).
    h0 : float
        Point of the argument-principle count.
    omega : float
        Covered frequency range ``[0, omega]`` (``>=`` the root bound).
    boxes : int
        Leaf boxes of the cover (tree entries: :attr:`tree_size`).
    tree_size : int
    exact_worst_decay : float
        Floating-point worst decay over 21 points of the interval (spectral method; not a
        certificate), for comparison.
    time_s, verify_time_s : float
        Producing (branch and bound + certificate) and verifying (``verify_mode``) times.
    certificate : Certificate
        Kind ``delay-interval-stability``; verified before it is returned.
    """

    _SUMMARY = (("h_lo", "h_lo"), ("h_hi", "h_hi"), ("certified decay", "decay"),
                ("exact worst decay (float)", "exact_worst_decay"), ("boxes", "boxes"),
                ("time [s]", "time_s"), ("verify [s]", "verify_time_s"))

    h_lo: float
    h_hi: float
    decay: float
    h0: float
    omega: float
    boxes: int
    tree_size: int
    exact_worst_decay: float
    time_s: float
    verify_time_s: float
    certificate: object
    verification: object
    system_name: str = ""
    info: dict = field(default_factory=dict)

    #: duck-typing with DelayBound for callers that report ``.method`` / ``.order`` / ``.value``
    method = "interval-exclusion"
    order = None

    @property
    def value(self) -> float:
        """The top of the certified interval."""
        return self.h_hi


def _exact(a) -> list:
    return [[Fraction(float(x)) for x in row] for row in np.atleast_2d(np.asarray(a, float))]


def _split_omega(data, wl, wh, hl, hh) -> bool:
    """Producer heuristic: split the dimension whose width widens ``Delta`` more."""
    grow = sum(float(n) * float(r) * math.exp(float(data.alpha * r * hh))
               for n, r in zip(data.norms[1:], data.ratios))
    dw = float(wh - wl) * (1.0 + grow * float(hh))
    dh = float(hh - hl) * grow * (float(data.alpha) + float(wh))
    return dw >= dh


def _cover(data, omega: Fraction, h_lo: Fraction, h_hi: Fraction, max_leaves: int):
    """Branch and bound in the verifier's traversal order: the preorder tree (int8 array)."""
    from ..verification import delay_interval as V

    LEAF, SPLIT_OMEGA, SPLIT_H, PAD = V.LEAF, V.SPLIT_OMEGA, V.SPLIT_H, V.PAD

    out: list = []
    stack = [(Fraction(0), omega, h_lo, h_hi, 0)]
    leaves = 0
    while stack:
        wl, wh, hl, hh, depth = stack.pop()
        if data.excluded(wl, wh, hl, hh):
            out.append(LEAF)
            leaves += 1
            if leaves > max_leaves:
                raise CertificateError(f"the cover needs more than {max_leaves} boxes "
                                       "(max_leaves); a root is close to the line")
            continue
        if depth >= V.MAX_DEPTH:
            raise CertificateError(
                f"a box near w = {float(wl):.6g}, h = {float(hl):.6g} cannot be proved free of "
                "roots at the finest subdivision: a root may cross the line Re s = -decay there")
        if _split_omega(data, wl, wh, hl, hh):
            m = (wl + wh) / 2
            out.append(SPLIT_OMEGA)
            stack += [(m, wh, hl, hh, depth + 1), (wl, m, hl, hh, depth + 1)]
        else:
            m = (hl + hh) / 2
            out.append(SPLIT_H)
            stack += [(wl, wh, m, hh, depth + 1), (wl, wh, hl, m, depth + 1)]
    width = min(len(out), V.TREE_WIDTH)
    out += [PAD] * (-len(out) % width)
    return np.array(out, dtype=np.int8).reshape(-1, width), leaves


def _dyadic_up(x: Fraction, bits: int = 20) -> Fraction:
    """A short dyadic number ``>= x`` (keeps the tree's midpoints short)."""
    e = math.frexp(float(x))[1] - bits
    q = Fraction(2) ** e
    return math.ceil(x / q) * q


def certify_interval(system: DelaySystem, h_lo: float, h_hi: float, *, decay: float = 0.0,
                     h0: float | None = None, max_leaves: int = MAX_LEAVES,
                     verify_mode: str = "auto") -> IntervalStability:
    """Certify stability (decay rate ``decay``) for every constant ``h in [h_lo, h_hi]``.

    Parameters
    ----------
    system : DelaySystem
        Constant delays ``tau_k = r_k h`` (every term kept as it is, equal ratios too).
    h_lo, h_hi : float
        The interval, ``0 <= h_lo <= h_hi``.
    decay : float, default 0
        Decay rate ``alpha >= 0`` to certify (every root ``Re s < -alpha``).
    h0 : float, optional
        Point of the argument-principle count (default: the most stable of 21 points of the
        interval by the spectral method).
    max_leaves : int
        Box budget of the branch and bound.
    verify_mode : {"auto", "exact", "fast"}

    Returns
    -------
    IntervalStability

    Raises
    ------
    InputValueError
        Bad interval or decay.
    CertificateError
        The system is not stable (decay ``alpha``) on the whole interval by the spectral
        method, the cover exceeds the budget, or the certificate does not verify.
    """
    from ..certificate import Certificate
    from ..verification.delay_interval import IntervalData, _flint, root_bound
    from .bound import _system_dict
    from .spectrum import spectral_abscissa

    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    lo = check_scalar(h_lo, name="h_lo", low=0.0)
    hi = check_scalar(h_hi, name="h_hi", low=0.0)
    if not lo <= hi:
        raise InputValueError(f"certify_interval needs h_lo <= h_hi, got ({lo}, {hi})")
    alpha = check_scalar(decay, name="decay", low=0.0)
    t0 = time.perf_counter()
    sys = system  # not merged: a sum of float terms would round; the decider takes any K
    hs = np.linspace(lo, hi, 21)
    decays = [-spectral_abscissa(sys, float(h)) for h in hs]
    worst = min(decays)
    if not worst > alpha:
        h_bad = float(hs[int(np.argmin(decays))])
        raise CertificateError(
            f"{system.name}: not stable with decay rate {alpha:g} at every h in [{lo:g}, "
            f"{hi:g}] (spectral method: decay {worst:.4g} at h = {h_bad:.6g}); nothing to "
            "certify")
    if h0 is None:
        h0 = float(hs[int(np.argmax(decays))])
    h0 = check_scalar(h0, name="h0", low=lo, high=hi)
    mats_f = [sys.A0, *sys.Ad]
    exact = [_exact(a) for a in mats_f]
    ratios = [Fraction(float(r)) for r in sys.ratios]
    qa = Fraction(alpha)
    ql, qh = Fraction(lo), Fraction(hi)
    fl = _flint()
    old = fl.ctx.prec
    fl.ctx.prec = 128
    try:
        data = IntervalData(exact, ratios, qa)
        R = root_bound(data, qh)
        if R is None:
            raise CertificateError(f"{system.name}: the root bound is not finite")
        omega = _dyadic_up(R)
        tree, leaves = _cover(data, omega, ql, qh, max_leaves)
    finally:
        fl.ctx.prec = old
    names = [f"A{k}" for k in range(len(mats_f))]
    mats = {nm: np.asarray(a, float) for nm, a in zip(names, mats_f)}
    rnames = [f"r{k}" for k in range(1, len(mats_f))]
    mats.update({nm: np.array([[float(r)]]) for nm, r in zip(rnames, ratios)})
    mats.update({"h_lo": [[lo]], "h_hi": [[hi]], "h0": [[h0]], "omega": [[float(omega)]],
                 "tree": tree})
    con = Constraint("no_root_right_of_line",
                     E.delay_interval([E.mat(nm) for nm in names], [E.mat(nm) for nm in rnames],
                                      E.mat("h_lo"), E.mat("h_hi"), E.mat("h0"),
                                      E.mat("omega"), E.mat("tree")),
                     "interval-stable", number_str(alpha))
    what = "stable" if alpha == 0 else f"exponentially stable with decay rate {alpha:.6g}"
    claim = Claim(
        name="interval_stable",
        reference="characteristic roots of x' = A0 x + sum_k A_k x(t - r_k h) move "
                  "continuously with h (retarded type); crossing exclusion and argument "
                  "principle in ball arithmetic (python-flint)",
        kind="interval-stability",
        values={"h_lo": lo, "h_hi": hi, "decay_rate": alpha, "h0": h0},
        statement=(f"{system.name}: for every constant delay scale h in [{lo:.12g}, "
                   f"{hi:.12g}] every characteristic root of det(s I - A0 - sum_k A_k "
                   f"exp(-s r_k h)) has Re s < -{alpha:.6g}: the system is {what} for each "
                   "such constant delay")[:2000],
        constraints=(con,))
    problem = {"system": _system_dict(system), "h_lo": float(lo).hex(),
               "h_hi": float(hi).hex(), "decay": float(alpha).hex(),
               "exact_worst_decay": float(worst).hex(), "boxes": leaves}
    provenance = {"generator": "lmicoop.delay.interval",
                  "method": "branch and bound on (omega, h) boxes, acb_mat inverse; argument "
                            "principle at h0 (lmicoop.verification.delay_interval)"}
    title = f"{system.name}: {what} for every constant h in [{lo:.6g}, {hi:.6g}]"
    cert = Certificate.build(kind="delay-interval-stability", title=title[:500], matrices=mats,
                             claims=[claim], problem=problem, provenance=provenance)
    t1 = time.perf_counter()
    ver = cert.verify(mode=verify_mode)
    tv = time.perf_counter() - t1
    if not ver.ok:
        raise CertificateError(f"the interval certificate of {system.name!r} does not verify: "
                               + ver["interval_stable"].constraints[0].detail)
    return IntervalStability(h_lo=lo, h_hi=hi, decay=alpha, h0=float(h0), omega=float(omega),
                             boxes=leaves, tree_size=int(tree.size),
                             exact_worst_decay=float(worst), time_s=t1 - t0, verify_time_s=tv,
                             certificate=cert, verification=ver, system_name=system.name,
                             info={"detail": ver["interval_stable"].constraints[0].detail})
