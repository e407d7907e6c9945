"""Two-sided delay and gain margins: a proved "stable" beside a proved "unstable" (issue 15).

:func:`bracket_max_delay` (constant delays) and :func:`bracket_max_gain` return a
:class:`DelayBracket`:

* ``certified`` — the largest value at which a Lyapunov–Krasovskii certificate proves
  stability (:func:`~lmicoop.delay.search.certify_max_delay` /
  :func:`~lmicoop.delay.search.certify_max_gain`, certificate kind ``delay-max-h`` /
  ``delay-max-gain``);
* ``refuted`` — a value just above it at which a characteristic root with ``Re s > 0`` is
  enclosed rigorously (:func:`~lmicoop.delay.refute.delay_instability_certificate`, kind
  ``delay-instability``), searched from the spectral method's crossing upwards
  (``x* (1 + d)``, ``d = 1e-6, 1e-5, ...``);
* ``gap = (refuted - certified) / certified``.

So ``certified <= true <= refuted``, where *true* is the end of the stability interval that
contains the certified value (stability is proved at ``certified`` and instability at
``refuted``, so stability is lost somewhere in between).  Where the spectral method finds no
loss of stability in the searched range (delay-independent stability, or no gain limit below
``mu_max``), ``refuted`` is None and the note says so; the certified side is still proved.
For Bessel–Legendre certificates the order is raised (``N = 2, 3, ...`` up to
``max_order``) until the gap meets ``target_gap``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from ..errors import InputValueError
from ..results import BracketReport, ResultProtocol, TwoSided, two_sided_lines
from ..validation import check_scalar
from .bound import DelayBound
from .refute import REFUTE_STEPS, DelayInstability, instability_above
from .systems import DelaySystem

__all__ = ["DelayBracket", "BracketReport", "bracket_max_delay", "bracket_max_gain"]


@dataclass(frozen=True, eq=False)
class DelayBracket(TwoSided, ResultProtocol):
    """``certified <= true <= refuted``: both sides of a delay (or gain) margin, each proved.

    Attributes
    ----------
    parameter : {"h", "gain"}
    certified : float or None
        Proved stable (the LK bound; None when nothing was certified).
    refuted : float or None
        Proved unstable (None: no instability found in the searched range).
    lower : DelayBound
        The certified side with its certificate (kind ``delay-max-h`` / ``delay-max-gain``).
    upper : DelayInstability or None
        The refuted side with its certificate (kind ``delay-instability``).
    estimate : float or None
        The floating-point margin of the spectral method (not a proof; inf when no loss of
        stability was found).
    info : dict
        ``"crossing"``: the :class:`~lmicoop.delay.crossing.CrossingEnclosure` of the exact
        margin (delay brackets), verified where the crossing is simple.
    attempts : tuple of dict
        Every LK search run (method, order, rtol, value, gap) and the refutation points tried.
    note : str
    time_s : float
    system_name : str
    """

    parameter: str
    certified: float | None
    refuted: float | None
    lower: DelayBound
    upper: DelayInstability | None
    estimate: float | None
    attempts: tuple = ()
    note: str = ""
    time_s: float = 0.0
    system_name: str = ""
    h: float | None = None
    info: dict = field(default_factory=dict)

    _SUMMARY = (("certified (stable)", "certified"), ("refuted (unstable)", "refuted"),
                ("gap", "gap"), ("spectral estimate", "estimate"))

    def summary(self) -> str:
        """``certified <= true <= refuted`` with the gap and both certificates."""
        p = "h" if self.parameter == "h" else "mu"
        order = f" N={self.lower.order}" if self.lower.method == "bessel-legendre" else ""
        where = "" if self.parameter == "h" else f" at h = {self.h:.6g}"
        up = None if self.upper is None else (
            f"delay-instability: root {self.upper.root.real:.4g}{self.upper.root.imag:+.6g}j, "
            f"Re s >= {self.upper.growth:.3g}")
        lines = two_sided_lines(
            f"DelayBracket ({self.system_name}{where})", p, self.certified,
            None if self.upper is None else self.refuted,
            f"{self.lower.method}{order}; "
            f"{'-' if self.certificate is None else self.certificate.kind}", up, self.note)
        cr = self.info.get("crossing")
        if cr is not None:
            lines.append(f"  exact margin          {cr.describe()}")
        elif self.estimate is not None:
            lines.append(f"  spectral estimate     {p} = {self.estimate:.8g} (floating point, "
                         "not a proof)")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        d = super().to_dict()
        cr = self.info.get("crossing")
        d.update({"parameter": self.parameter, "note": self.note, "h": self.h,
                  "crossing": None if cr is None else cr.to_dict(),
                  "refutation": None if self.refutation is None else {
                      "kind": self.refutation.kind,
                      "sha256": self.refutation.to_dict()["sha256"]},
                  "attempts": [dict(a) for a in self.attempts]})
        return d


def _check_gap(target_gap) -> float:
    return check_scalar(target_gap, name="target_gap", low=0.0, strict_low=True, high=1.0)


def _rtol(rtol, tg: float) -> float:
    if rtol is None:
        return min(tg / 3, 1e-3)
    return check_scalar(rtol, name="rtol", low=0.0, strict_low=True, high=0.5)


def _orders(method: str, order: int | None, max_order: int):
    if method != "bessel-legendre":
        return [order]
    first = 2 if order is None else int(order)
    return list(range(first, max(first, int(max_order)) + 1))


def _gap(lo: DelayBound, refuted):
    if lo.value is None or refuted is None or lo.value <= 0:
        return None
    return (refuted - lo.value) / lo.value


def _best(runs):
    good = [r for r in runs if r.value is not None]
    return max(good, key=lambda r: r.value) if good else runs[-1]


def _climb_orders(certify, upper, refuted, method, order, max_order, rt, tg, attempts):
    """Certify at increasing Bessel-Legendre orders (``certify(N)``) until the gap to the
    refuted value is within ``tg`` (or at once when nothing is refuted); each run is logged
    in ``attempts``; returns the best run."""
    runs = []
    for N in _orders(method, order, max_order):
        lo = certify(N)
        runs.append(lo)
        g = _gap(lo, refuted)
        attempts.append({"method": method, "order": N, "rtol": rt, "certified": lo.value,
                         "gap": g, "time_s": round(lo.time_s, 3)})
        if upper is None or (g is not None and g <= tg):
            break
    return _best(runs)


def bracket_max_delay(system: DelaySystem, *, method: str = "bessel-legendre",
                      order: int | None = None, max_order: int = 4, rtol: float | None = None,
                      target_gap: float = 1e-3, h_max: float | None = None,
                      margin: float | None = None, steps=REFUTE_STEPS) -> DelayBracket:
    """Both sides of the constant-delay margin of ``system``, each with its certificate.

    Parameters
    ----------
    system : DelaySystem
    method : {"bessel-legendre", "wirtinger", "jensen", "auto", "frequency-sweep"}
        LK method of the certified side; Bessel–Legendre orders are raised from ``order``
        (default 2) to ``max_order`` until ``gap <= target_gap``.  ``"frequency-sweep"``:
        the rigorous sweep of :mod:`lmicoop.delay.sweep` (any size; back-off
        ``target_gap / 2``); its own floating-point crossing estimate (up to ``h_max``,
        default 100) replaces the spectral margin as ``estimate``.
    rtol : float, optional
        Bracket of the LK search (default ``min(target_gap / 3, 1e-3)``).
    target_gap : float
        Relative gap aimed at (default 0.1 %).
    h_max : float, optional
        Search range when the spectral method finds no crossing (default 100).
    margin : float, optional
        Check margin of the LK points (see :func:`~lmicoop.delay.search.certify_max_delay`).
    steps : sequence of float
        Relative steps above the spectral crossing tried for the refutation.

    Returns
    -------
    DelayBracket
    """
    from .search import certify_max_delay
    from .spectrum import exact_delay_margin

    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    tg = _check_gap(target_gap)
    rt = _rtol(rtol, tg)
    t0 = time.perf_counter()
    from .crossing import margin_crossing

    swept = None
    if method == "frequency-sweep":  # it locates the first crossing itself (no spectral run)
        from .sweep import certify_max_delay_sweep

        swept = certify_max_delay_sweep(system, backoff=tg / 2, progress=False,
                                        h_max=100.0 if h_max is None else h_max)
        hstar = swept.info["crossing_estimate"]
    else:
        hstar = exact_delay_margin(system, h_max=h_max)
    crossing = margin_crossing(system, hstar)
    upper, tried, note = None, [], ""
    if math.isfinite(hstar) and hstar > 0:
        upper, tried = instability_above(lambda h: (system, h, None), hstar, steps=steps)
        if upper is None:
            note = (f"the spectral crossing at h = {hstar:.8g} could not be certified unstable "
                    f"at h* (1 + d), d in {list(steps)}")
    else:
        horizon = ("for any h" if h_max is None and swept is None else
                   f"up to h = {100.0 if h_max is None else h_max:g}")
        note = (f"no destabilizing crossing found by the "
                f"{'sweep' if swept is not None else 'spectral method'} (floating point) "
                f"{horizon}: stability may be delay-independent; nothing refuted")
    attempts = [{"refutation": t} for t in tried]

    def certify(N):
        if swept is not None:  # constant delays at any size, gap ~ the back-off
            return swept
        return certify_max_delay(system, variation="constant", method=method, order=N,
                                 rtol=rt, margin=margin,
                                 h_max=None if math.isfinite(hstar) else h_max)

    lo = _climb_orders(certify, upper, None if upper is None else upper.h, method, order,
                       max_order, rt, tg, attempts)
    return DelayBracket(parameter="h", certified=lo.value,
                        refuted=None if upper is None else upper.h, lower=lo, upper=upper,
                        estimate=float(hstar), attempts=tuple(attempts), note=note,
                        time_s=time.perf_counter() - t0, system_name=system.name,
                        info={} if crossing is None else {"crossing": crossing})


def bracket_max_gain(builder, h: float, *, mu_max: float, mu_min: float | None = None,
                     method: str = "bessel-legendre", order: int | None = None,
                     max_order: int = 3, rtol: float | None = None, target_gap: float = 2e-2,
                     margin: float | None = None, steps=REFUTE_STEPS,
                     refute=None) -> DelayBracket:
    """Both sides of the gain margin of a family ``mu -> DelaySystem`` at delay scale ``h``.

    The refuted side is searched above the spectral method's gain limit
    (:func:`~lmicoop.delay.spectrum.exact_gain_margin`); the certified side is
    :func:`~lmicoop.delay.search.certify_max_gain` with that limit as ``mu_max``
    (``mu_max_is_limit=True``).  See :func:`bracket_max_delay` for the other options
    (default ``target_gap`` 2 %).  ``refute(mu_star) -> (DelayInstability or None, tried)``
    replaces the default refutation search (e.g. one that tries autonomous blocks,
    :func:`lmicoop.microgrid.refute_gain`).

    Returns
    -------
    DelayBracket
        ``parameter="gain"``.
    """
    from .search import certify_max_gain
    from .spectrum import exact_gain_margin

    if not callable(builder):
        raise InputValueError("builder must be a callable mu -> DelaySystem")
    tg = _check_gap(target_gap)
    rt = _rtol(rtol, tg)
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    mu_max = check_scalar(mu_max, name="mu_max", low=0.0, strict_low=True)
    t0 = time.perf_counter()
    mstar = exact_gain_margin(builder, h, mu_max=mu_max, mu_min=mu_min)
    upper, tried, note = None, [], ""
    limit = mstar < mu_max
    if limit and mstar > 0:
        upper, tried = (instability_above(lambda mu: (builder(mu), h, mu), mstar, steps=steps)
                        if refute is None else refute(mstar))
        if upper is None:
            note = (f"the spectral gain limit {mstar:.8g} could not be certified unstable at "
                    f"mu* (1 + d), d in {list(steps)}")
    else:
        note = (f"no loss of stability found by the spectral method up to mu_max = {mu_max:g}; "
                "nothing refuted")
    top = mstar if limit and mstar > 0 else mu_max
    attempts = [{"refutation": t} for t in tried]
    lo = _climb_orders(
        lambda N: certify_max_gain(builder, h, mu_max=top, mu_min=mu_min, method=method,
                                   order=N, rtol=rt, margin=margin, mu_max_is_limit=limit),
        upper, None if upper is None else upper.gain, method, order, max_order, rt, tg,
        attempts)
    name = lo.system_name or (upper.system_name if upper is not None else "")
    return DelayBracket(parameter="gain", certified=lo.value,
                        refuted=None if upper is None else upper.gain, lower=lo, upper=upper,
                        estimate=float(mstar), attempts=tuple(attempts), note=note,
                        time_s=time.perf_counter() - t0, system_name=name, h=h)
