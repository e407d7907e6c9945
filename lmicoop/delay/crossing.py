"""The exact delay margin as a verified enclosure of its crossing ``(omega, h)`` (issue 15).

:func:`margin_crossing` takes the first destabilizing crossing of the spectral method
(:func:`~lmicoop.delay.spectrum.delay_crossings`: pencil / sweep + Newton, floating point)
and encloses it rigorously (:func:`lmicoop.verification.crossing.enclose_crossing`: Krawczyk
in ``R^{2n}`` on ``(omega, h, v)``, ball arithmetic) -- for the whole system, else for an
autonomous block of states (:func:`lmicoop.delay.refute.autonomous_blocks`, e.g. a decoupled
part, whose determinant divides the system's; repeated agents make a root multiple for the
whole system but simple for a part).  The result is labelled
``verified=True`` with the intervals, or ``verified=False`` with the floating-point value and
the reason (a multiple root, e.g. identical decoupled loops, or a tangent crossing): the
fallback it always was, now said so.

What is verified: *a* characteristic root ``i omega`` at a delay scale ``h`` in the interval.
That it is the *first* crossing (no other crossing below) is the spectral method's claim
(floating point); the two-sided brackets (:mod:`lmicoop.delay.bracket`) prove stability below
and instability above by certificates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

from ..errors import InputValueError
from .systems import DelaySystem

__all__ = ["CrossingEnclosure", "margin_crossing"]


@dataclass(frozen=True)
class CrossingEnclosure:
    """A crossing ``(omega, h)``: verified intervals or the floating-point fallback.

    Attributes
    ----------
    h, omega : float
        Floating-point values (spectral method).
    verified : bool
        True: a root ``i omega`` with ``omega in omega_interval`` exists at some
        ``h in h_interval`` (Krawczyk, ball arithmetic).
    h_interval, omega_interval : tuple of float or None
        Outward-rounded enclosures (None when not verified).
    direction : float
        ``Re ds/dh`` at the crossing (floating point; > 0: destabilizing).
    reason : str
        Why it is not verified (empty when verified).
    part : tuple of int or None
        The autonomous block of states (``A_k[I, not I] = 0``, e.g. a decoupled part) whose
        characteristic equation holds the crossing; its determinant divides the system's.
    """

    h: float
    omega: float
    verified: bool
    h_interval: tuple | None = None
    omega_interval: tuple | None = None
    direction: float = math.nan
    reason: str = ""
    part: tuple | None = None

    @property
    def label(self) -> str:
        return "verified" if self.verified else "floating point"

    def describe(self) -> str:
        """One line: the interval (verified) or the float value and why (fallback)."""
        if self.verified:
            a, b = self.h_interval
            wa, wb = self.omega_interval
            on = "" if self.part is None else f", on the block of states {list(self.part)}"
            return (f"h* in [{a:.15g}, {b:.15g}] (verified: Krawczyk enclosure of the crossing "
                    f"i omega, omega in [{wa:.12g}, {wb:.12g}]{on})")
        return f"h* = {self.h:.12g} (floating point; {self.reason})"

    def to_dict(self) -> dict:
        return {"h": self.h, "omega": self.omega, "verified": self.verified,
                "label": self.label, "h_interval": self.h_interval,
                "omega_interval": self.omega_interval, "direction": self.direction,
                "reason": self.reason, "part": None if self.part is None else list(self.part)}


def _down(q: Fraction) -> float:
    x = float(q)
    return x if Fraction(x) <= q else math.nextafter(x, -math.inf)


def _up(q: Fraction) -> float:
    x = float(q)
    return x if Fraction(x) >= q else math.nextafter(x, math.inf)


def margin_crossing(system: DelaySystem, h_star: float | None = None, *,
                    h_max: float | None = None) -> CrossingEnclosure | None:
    """The crossing behind the exact delay margin, enclosed rigorously where it is simple.

    Parameters
    ----------
    system : DelaySystem
    h_star : float, optional
        The margin (default :func:`~lmicoop.delay.spectrum.exact_delay_margin`).
    h_max : float, optional
        Search range of the spectral method (see ``exact_delay_margin``).

    Returns
    -------
    CrossingEnclosure or None
        None when there is no crossing (``h_star`` 0 or infinite).
    """
    from ..verification.crossing import enclose_crossing
    from .spectrum import delay_crossings, exact_delay_margin

    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    hs = exact_delay_margin(system, h_max=h_max) if h_star is None else float(h_star)
    if not (math.isfinite(hs) and hs > 0):
        return None
    from .refute import autonomous_blocks

    n = system.A0.shape[0]
    parts = [tuple(range(n))] + [b for b in autonomous_blocks(system) if len(b) < n]
    first = None
    for part in parts:
        sub = system if len(part) == n else system.subsystem(part)
        cands = [c for c in delay_crossings(sub, hs * (1 + 1e-8) + 1e-12)
                 if abs(c.h - hs) <= 1e-8 * hs]
        if not cands:
            continue
        c = min(cands, key=lambda c: abs(c.h - hs))
        first = first or c
        mats = [[[Fraction(float(x)) for x in row] for row in M] for M in (sub.A0, *sub.Ad)]
        enc = enclose_crossing(mats, [Fraction(float(r)) for r in sub.ratios], c.omega, c.h)
        if enc is not None:
            (wl, wh), (hl, hh) = enc
            return CrossingEnclosure(c.h, c.omega, True, (_down(hl), _up(hh)),
                                     (_down(wl), _up(wh)), c.direction,
                                     part=None if len(part) == n else part)
    if first is None:
        return CrossingEnclosure(hs, math.nan, False, reason="no crossing at the margin")
    return CrossingEnclosure(first.h, first.omega, False, direction=first.direction,
                             reason="the Krawczyk test fails on the system and on its "
                                    "autonomous blocks (multiple root or tangent crossing)")
