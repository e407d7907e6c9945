"""Exact robustness margin along one uncertainty direction (ch. 3, issue 15 item 3).

For a one-parameter family ``A(t) = A0 + t D`` (one uncertainty generator ``theta`` in
``[low, high]`` scaled by ``eps``: ``t in [low eps, high eps]``) "Hurwitz on the whole
segment" is decided exactly by the guardian map (Saydy, Tits & Abed 1990,
:mod:`lmicoop.verification.segment`): ``nu(t) = det A(t) det(A(t) (+) A(t))`` is a polynomial,
its real roots are isolated rigorously (exact integer polynomial, Arb's root isolation), and
the first root on each side of 0 is bracketed between neighbouring doubles (``rtol`` caps the
width).  Result:

* ``certified``: a rational ``eps`` (a double) with ``A(t)`` Hurwitz for every
  ``t in [low eps, high eps]`` — claim ``segment-hurwitz``;
* ``refuted``: an ``eps`` just beyond, at whose end point ``A(t_r)`` is not Hurwitz (exact
  Routh–Hurwitz), or, when the crossing is tangential, the segment ``[a, b]`` between the
  two brackets holds a non-Hurwitz point — claim ``segment-unstable``.

So ``certified <= exact limit <= refuted`` with ``refuted / certified - 1 ~ rtol`` (default
1e-9, a slack for the rounding between these doubles and the certificate's trees):
certified = exact up to the rational ``eps`` chosen.  :func:`segment_certificate` writes the
stand-alone certificate kind ``hurwitz-segment``; :func:`segment_claims` gives the same
claims as trees over a robust design's data (added to its ``robust-corp-*`` certificate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..claims import Claim, Constraint, number_str
from ..errors import AssumptionError, CertificateError, InputValueError
from ..results import ResultProtocol
from ..validation import check_matrix, check_scalar
from ..verification import expr as E
from ..verification.segment import first_root_bracket, guardian_polynomial, hurwitz_exact

__all__ = ["SegmentMargin", "segment_margin", "segment_certificate", "segment_claims"]


@dataclass(frozen=True, eq=False)
class SegmentMargin(ResultProtocol):
    """Both sides of the robustness margin along one direction, decided exactly.

    Attributes
    ----------
    certified : float
        ``eps`` with ``A0 + t D`` Hurwitz for all ``t in [low eps, high eps]`` (exact
        decision; ``eps_max`` when no root of the guardian lies in the searched range).
    refuted : float or None
        ``eps`` just beyond, with a non-Hurwitz point in ``[low eps, high eps]`` (None: none
        up to ``eps_max``).
    t_refuted : tuple of float or None
        ``(a, b)`` in ``t``: ``A0 + t D`` is not Hurwitz at ``b`` (``pointwise``) or at some
        point of ``[a, b]``.
    pointwise : bool
    low, high : float
        The parameter range of ``theta``.
    degree : int
        Degree of the guardian polynomial.
    certificate : Certificate or None
        Kind ``hurwitz-segment`` (from :func:`segment_certificate`).
    """

    _SUMMARY = (("certified eps", "certified"), ("refuted eps", "refuted"), ("gap", "gap"))

    certified: float
    refuted: float | None
    t_refuted: tuple | None
    pointwise: bool
    low: float
    high: float
    eps_max: float
    degree: int
    certificate: object = None

    @property
    def gap(self) -> float | None:
        if self.refuted is None or not self.certified > 0:
            return None
        return (self.refuted - self.certified) / self.certified

    def summary(self) -> str:
        hi = "none" if self.refuted is None else f"{self.refuted:.10g}"
        g = "" if self.gap is None else f"   gap {100 * self.gap:.2g} %"
        return (f"SegmentMargin: {self.certified:.10g} <= exact eps <= {hi}{g} (guardian "
                f"degree {self.degree}, theta in [{self.low:g}, {self.high:g}])")


def _exact(M) -> list:
    return [[Fraction(float(x)) for x in row] for row in np.asarray(M, dtype=float)]


def _first_root(nu_pos, t_hi: Fraction, rtol: float):
    """Bracket ``(a, b)`` of the first root of ``nu`` in ``(0, t_hi]`` or None."""
    return first_root_bracket(nu_pos, Fraction(0), t_hi, rtol=rtol)


def _reflect(p):
    """``p(-t)``."""
    import flint

    return flint.fmpq_poly([c * (-1) ** k for k, c in enumerate(p.coeffs())])


def _down(x: Fraction) -> float:
    f = float(x)
    return f if Fraction(f) <= x else float(np.nextafter(f, -np.inf))


def _up(x: Fraction) -> float:
    f = float(x)
    return f if Fraction(f) >= x else float(np.nextafter(f, np.inf))


def segment_margin(A0, D, *, low: float = 0.0, high: float = 1.0, eps_max: float = 10.0,
                   rtol: float = 1e-9) -> SegmentMargin:
    """Exact margin ``eps`` of ``A0 + t D``, ``t in [low eps, high eps]`` (see module).

    Parameters
    ----------
    A0, D : array_like (n, n)
        Nominal (Hurwitz) matrix and direction; their doubles are the exact data.
    low, high : float
        ``theta`` range, ``low <= 0 <= high``, ``low < high``.
    eps_max : float
        Search range of ``eps``.
    rtol : float
        Relative slack kept on each side of the first guardian root (the gap is ~``rtol``):
        a verifier that rebuilds ``A0`` and ``D`` from expression trees may see them
        differ from these doubles by rounding.

    Raises
    ------
    AssumptionError
        ``A0`` is not Hurwitz (exactly).
    """
    A0 = check_matrix(A0, name="A0", square=True, allow_empty=False)
    D = check_matrix(D, name="D", shape=A0.shape)
    low, high = check_scalar(low, name="low"), check_scalar(high, name="high")
    if not (low <= 0 <= high and low < high):
        raise InputValueError(f"need low <= 0 <= high and low < high, got [{low}, {high}]")
    eps_max = check_scalar(eps_max, name="eps_max", low=0.0, strict_low=True)
    rtol = check_scalar(rtol, name="rtol", low=0.0, strict_low=True, high=0.1)
    A, Dq = _exact(A0), _exact(D)
    if not hurwitz_exact(A):
        raise AssumptionError("A0 is not Hurwitz (Routh-Hurwitz, exact): no margin")
    nu = guardian_polynomial(A, Dq)
    E_max = Fraction(eps_max)
    cands = []  # (eps bracket (a, b), t bracket, side)
    for side, scale, p in ((1, Fraction(high), nu), (-1, Fraction(-low), _reflect(nu))):
        if scale == 0:
            continue
        br = _first_root(p, scale * E_max, rtol)
        if br is not None:
            cands.append(((br[0] / scale, br[1] / scale), br, side))
    if not cands:
        return SegmentMargin(float(eps_max), None, None, False, low, high, float(eps_max),
                             nu.degree())
    (ea, eb), (ta, tb), side = min(cands, key=lambda c: c[0][0])
    # a relative slack rtol/2 on each side: the data the verifier rebuilds from trees may
    # differ from these doubles by rounding (the certificate is verified before it is used)
    sl = Fraction(rtol) / 2
    ea, eb, ta, tb = ea * (1 - sl), eb * (1 + sl), ta * (1 - sl), tb * (1 + sl)
    eps_c = _down(ea)
    t_r = side * tb
    pointwise = not hurwitz_exact([[a + t_r * d for a, d in zip(ra, rd)]
                                   for ra, rd in zip(A, Dq)])
    return SegmentMargin(eps_c, _up(eb), (float(side * ta), float(t_r)), pointwise, low, high,
                         float(eps_max), nu.degree())


def segment_claims(prefix: str, A_tree: dict, D_tree: dict, m: SegmentMargin, mats: dict,
                   label: str, reference: str) -> list:
    """The two claims of a :class:`SegmentMargin` over the trees ``A_tree``, ``D_tree``;
    the 1x1 matrices ``{prefix}eps`` (and ``{prefix}ta``, ``{prefix}tb``) go into ``mats``."""
    en = f"{prefix}eps"
    mats[en] = np.array([[m.certified]])
    lo = E.scale(number_str(m.low), E.mat(en))
    hi = E.scale(number_str(m.high), E.mat(en))
    claims = [Claim(
        name=f"{prefix}hurwitz_on_segment", reference=reference, kind="hurwitz",
        values={"eps": m.certified, "low": m.low, "high": m.high},
        statement=(f"{label}: A + t D is Hurwitz for every t in [low eps, high eps] (guardian "
                   "map det M det(M (+) M), exact polynomial, rigorous real-root isolation; "
                   "Saydy, Tits & Abed 1990)")[:2000],
        constraints=(Constraint("guardian", E.segment(A_tree, D_tree, lo, hi),
                                "segment-hurwitz", "0"),))]
    if m.t_refuted is not None:
        a, b = m.t_refuted
        tb = f"{prefix}tb"
        mats[tb] = np.array([[b]])
        if m.pointwise:
            lo_r, what = E.mat(tb), f"at t = {b:.12g}"
        else:
            ta = f"{prefix}ta"
            mats[ta] = np.array([[min(a, b)]])
            mats[tb] = np.array([[max(a, b)]])
            lo_r, what = E.mat(ta), f"somewhere in [{min(a, b):.12g}, {max(a, b):.12g}]"
        claims.append(Claim(
            name=f"{prefix}unstable_beyond", reference=reference, kind="instability",
            values={"eps_refuted": m.refuted},
            statement=(f"{label}: A + t D is not Hurwitz {what} (an eigenvalue with Re >= 0): "
                       f"the margin is below eps = {m.refuted:.12g}")[:2000],
            constraints=(Constraint("not_hurwitz", E.segment(A_tree, D_tree, lo_r,
                                                              E.mat(tb)),
                                    "segment-unstable", "0"),)))
    return claims


def segment_certificate(A0, D, m: SegmentMargin | None = None, *, title: str = "segment",
                        verify_mode: str = "exact", **kw) -> SegmentMargin:
    """Stand-alone certificate (kind ``hurwitz-segment``) of both sides of
    :func:`segment_margin` (computed here unless ``m`` is given); verified before return."""
    from dataclasses import replace

    from ..certificate import Certificate

    A0 = check_matrix(A0, name="A0", square=True, allow_empty=False)
    D = check_matrix(D, name="D", shape=A0.shape)
    m = m or segment_margin(A0, D, **kw)
    mats = {"A0": A0, "D": D}
    claims = segment_claims("", E.mat("A0"), E.mat("D"), m, mats, title,
                            "guardian map (Saydy, Tits & Abed 1990); thesis ch. 3, one "
                            "uncertainty direction")
    problem = {"low": float(m.low).hex(), "high": float(m.high).hex(),
               "eps_max": float(m.eps_max).hex(), "degree": m.degree,
               "certified": float(m.certified).hex(),
               "refuted": None if m.refuted is None else float(m.refuted).hex()}
    cert = Certificate.build(kind="hurwitz-segment", title=f"{title}: exact margin along one "
                             "direction"[:500], matrices=mats, claims=claims, problem=problem,
                             provenance={"generator": "lmicoop.robust.segment"})
    rep = cert.verify(mode=verify_mode)
    if not rep.ok:
        raise CertificateError(f"the hurwitz-segment certificate does not verify "
                               f"({', '.join(rep.failed)})")
    return replace(m, certificate=cert)


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)
