"""Delay-aware design of the distributed observer: a phase-advance coupling chosen for the
delay range (issue 14, first part).

The observer (7.3) couples *delayed* estimates and measurements. Applying a coupling matrix
``Gamma = exp(S theta)`` to every delayed term,

.. math::

    \\dot\\eta_i = S\\eta_i + \\mu\\,\\Gamma\\Big(\\sum_j a_{ij}(\\eta_j - \\eta_i)(t-\\tau_{ij})
    + a_{i0} G_i (y_i - C_{w_i}\\eta_i)(t-\\tau_{i0})\\Big),

leaves the leader's trajectory a solution (``w`` cancels in every difference), so the error
system is (7.4) with each delayed matrix ``A_k`` replaced by ``(I_N (x) Gamma) A_k``. With
``theta`` near the delay, ``Gamma`` plays the ch. 6 predictor's role without knowing the delay:
the stability window of constant delays moves to about ``[theta - h_0, theta + h_0]`` (``h_0``
the uncoupled margin). :func:`design_delay_observer` picks ``theta`` (and ``mu`` from a grid)
by the *exact* stability windows (:func:`lmicoop.delay.spectrum.stability_windows`) and then
certifies the chosen point with the room's Lyapunov-Krasovskii machinery; the certificate is
the coupled error system's own (``lmicoop verify`` re-checks it without a solver).

What is certified depends on ``variation`` (as in :func:`certify_max_delay`): constant delays
(a certificate at the reported ``h``; for a range with ``h_min > 0`` every constant delay of
``[h_min, h_max]`` at once, :func:`lmicoop.delay.interval.certify_interval`), or time-varying
delays in ``[h_min, h]`` with a rate bound or none, which covers every constant delay of the
range as well.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from ..errors import InfeasibleError, InputValueError
from ..results import ResultProtocol
from ..validation import Option, check_scalar, parse_options
from .bound import DelayBound
from .systems import DelaySystem

__all__ = ["DelayDesign", "coupled_error_system", "design_delay_observer", "OPTIONS"]

#: options of :func:`design_delay_observer`
OPTIONS = {
    "mu": Option(None, low=0.0, strict_low=True),
    "mus": Option(None),
    "thetas": Option(None),
    "variation": Option("constant", choices=("constant", "rate", "fast")),
    "rate": Option(None, low=0.0),
    "method": Option("bessel-legendre",
                     choices=("jensen", "wirtinger", "bessel-legendre", "auto")),
    "order": Option(2),
    "rtol": Option(2e-3, low=0.0, strict_low=True),
    "objective": Option("delay", choices=("delay", "decay")),
    "points": Option(None),
    "interval_decay": Option(0.0, low=0.0),
}


def coupled_error_system(system: DelaySystem, S, theta: float, N: int) -> DelaySystem:
    """The error system (7.4) with the coupling ``Gamma = exp(S theta)`` on every delayed term.

    ``A_k -> (I_N (x) Gamma) A_k``; ``A0 = I_N (x) S`` is unchanged. ``meta`` records
    ``theta`` and ``Gamma``.
    """
    S = np.asarray(S, dtype=float)
    theta = check_scalar(theta, name="theta", low=0.0)
    q = S.shape[0]
    if system.n != N * q:
        raise InputValueError(f"the error system has {system.n} states, expected N q = {N * q}")
    Gam = expm(S * theta)
    T = np.kron(np.eye(N), Gam)
    meta = dict(system.meta)
    meta.update({"coupling": "phase-advance exp(S theta)", "theta": theta,
                 "Gamma": Gam.tolist()})
    return DelaySystem(system.A0, [T @ A for A in system.Ad], ratios=system.ratios,
                       h_min=system.h_min, name=f"{system.name}, Gamma = exp(S*{theta:.4g})",
                       meta=meta)


@dataclass(frozen=True)
class DelayDesign(ResultProtocol):
    """A delay-aware observer design with its certificate (common result protocol).

    Attributes
    ----------
    mu, theta : float
        Chosen coupling gain and phase advance (``Gamma = exp(S theta)``).
    gains : dict
        ``{"mu": mu, "Gamma": Gamma, "G": (G_1, ..., G_N)}``.
    h_range : tuple
        The delay range asked for, ``(h_min, h_max)``.
    exact_window : tuple
        The exact stability window of constant delays containing the range (spectral method,
        floating point; not a certificate).
    certified_h : float or None
        Largest certified delay (time-varying variations: for every delay in
        ``[h_min, certified_h]``).
    thesis_exact_margin : float
        Exact constant-delay margin of the uncoupled observer at the same ``mu`` (the
        thesis's design, ``Gamma = I``).
    bound : DelayBound or IntervalStability
        The certificate's result (an ``IntervalStability`` for constant delays in a range
        with ``h_min > 0``: every constant delay of it, ``certified_h = h_max``).
    system : DelaySystem
        The coupled error system the certificate speaks of.
    candidates : tuple of dict
        Every ``(mu, theta)`` tried with its exact window.
    """

    _SUMMARY = (("mu", "mu"), ("theta", "theta"), ("certified h", "certified_h"),
                ("exact window end", "exact_end"), ("thesis gains: exact margin",
                                                    "thesis_exact_margin"),
                ("certified decay", "certified_decay"), ("exact worst decay", "exact_decay"),
                ("variation", "variation"))

    mu: float
    theta: float
    gains: dict
    h_range: tuple
    exact_window: tuple
    certified_h: float | None
    thesis_exact_margin: float
    variation: str
    bound: DelayBound | None  # or IntervalStability (constant delays, h_min > 0)
    system: DelaySystem
    candidates: tuple = ()
    time_s: float = 0.0
    info: dict = field(default_factory=dict)
    #: ``"delay"`` (certified delay range) or ``"decay"`` (certified decay rates)
    objective: str = "delay"
    #: objective ``"decay"``: a :class:`~lmicoop.delay.decay.DecayRate` per certified delay
    decay: tuple = ()

    @property
    def certificate(self):
        """The delay certificate, or (objective ``"decay"``) the worst point's decay one."""
        if self.bound is not None:
            return self.bound.certificate
        worst = min(self.decay, key=lambda r: -1.0 if r.alpha is None else r.alpha,
                    default=None)
        return None if worst is None else worst.certificate

    @property
    def certified_decay(self) -> float | None:
        """Objective ``"decay"``: the smallest certified rate over the points (else None)."""
        if not self.decay or any(r.alpha is None for r in self.decay):
            return None
        return min(r.alpha for r in self.decay)

    @property
    def exact_decay(self) -> float:
        """The exact worst decay rate over the scored delays (floating point)."""
        return float(self.info.get("worst_decay_exact", math.nan))

    @property
    def exact_end(self) -> float:
        return float(self.exact_window[1])

    @property
    def meets_range(self) -> bool:
        """Whether the certified delay reaches the top of the asked range."""
        return self.certified_h is not None and self.certified_h >= self.h_range[1] * (1 - 1e-9)


def _window_of(windows, h_min: float, h_max: float) -> tuple:
    """The stability window holding ``[h_min, h_max]``, or ``(nan, nan)``."""
    for lo, hi in windows:
        if lo <= h_min + 1e-12 and hi >= h_max and (h_min > 0 or lo == 0.0):
            return (lo, hi)
    return (math.nan, math.nan)


def _candidates(values, name: str, positive: bool) -> tuple:
    """A non-empty sequence of finite numbers (positive, or non-negative), as floats."""
    try:
        out = tuple(float(v) for v in np.ravel(np.asarray(values, dtype=float)))
    except (TypeError, ValueError):
        out = ()
    if not out or not all(math.isfinite(v) and (v > 0 if positive else v >= 0) for v in out):
        what = "positive" if positive else "non-negative"
        raise InputValueError(f"{name} must be a sequence of {what} numbers, got {values!r}")
    return out


def _decay_points(points, h_min: float, h_max: float) -> tuple:
    """The delays a decay design certifies: given, ``h`` alone, or 3 points of the range."""
    if points is None:
        if h_min == h_max:
            return (h_max,)
        return tuple(float(h) for h in np.linspace(h_min, h_max, 4)[1:]) if h_min == 0 \
            else tuple(float(h) for h in np.linspace(h_min, h_max, 3))
    try:
        pts = tuple(float(p) for p in points)
    except (TypeError, ValueError):
        raise InputValueError(f"points must be a sequence of delays, got {points!r}") from None
    if not pts or not all(h_min <= p <= h_max and p > 0 for p in pts):
        raise InputValueError(f"points must be positive delays in [{h_min:g}, {h_max:g}], "
                              f"got {points!r}")
    return pts


#: multiples ``k`` of ``1 / (c h_max)`` tried as ``mu`` by default (:func:`default_mus`)
MU_MULTIPLES = (0.025, 0.05, 0.1, 0.2, 0.4)


def default_mus(system_of_mu, h_max: float) -> tuple:
    """Default gains of the design: ``mu = k / (c h_max)`` for ``k`` in :data:`MU_MULTIPLES`.

    ``c = ||sum_k A_k(2) + A0(2) - sum_k A_k(1) - A0(1)||_2`` is the delay-free coupling per
    unit ``mu`` (the error system is affine in ``mu``), so ``mu c h_max`` -- the phase the
    coupling accumulates over one delay, the quantity the delay margin depends on -- runs over
    ``k``: the grid follows the problem's own scale (on ch. 7, ``c = 2.46``, ``h_max = 0.85``:
    ``0.012 ... 0.19``, around the thesis's 0.06), not fixed numbers.
    """
    try:
        s1, s2 = system_of_mu(1.0), system_of_mu(2.0)
        D = (s2.A0 + sum(s2.Ad)) - (s1.A0 + sum(s1.Ad))
        c = float(np.linalg.norm(D, 2))
    except Exception as exc:  # a family that rejects these mus: say so in one line
        raise InputValueError(f"default mus: the family failed at mu = 1, 2 ({exc}); pass "
                              "mus=... explicitly") from None
    if not (math.isfinite(c) and c > 0):
        raise InputValueError("default mus: the error system does not depend on mu (zero "
                              "coupling); pass mus=... explicitly")
    return tuple(float(k / (c * h_max)) for k in MU_MULTIPLES)


def design_delay_observer(system_of_mu, S, N: int, h_range, **options) -> DelayDesign:
    """Design ``mu`` and the phase advance ``theta`` of the observer (7.3) for a delay range.

    Parameters
    ----------
    system_of_mu : callable
        ``mu -> DelaySystem``: the uncoupled observer error (7.4) at gain ``mu`` (e.g.
        ``lambda mu: observer_error_system(corp, G, mu, delays="common")``).
    S : array_like
        Leader matrix (``Gamma = exp(S theta)``).
    N : int
        Number of agents.
    h_range : (float, float)
        ``(h_min, h_max)``: the delays the design must tolerate (``h_min = 0``: from 0).
    mu : float, optional
        Fix ``mu``; otherwise ``mus`` are tried (default :func:`default_mus`: five gains
        scaled to the problem, ``k / (c h_max)`` for ``k`` in ``(0.025, ..., 0.4)``, ``c``
        the norm of the delay-free coupling per unit ``mu``).
    thetas : sequence of float, optional
        Phase advances tried (default 7 points in ``[0, 1.2 h_max]``, refined around the
        best by golden-section search).
    variation : {"constant", "rate", "fast"}, default "constant"
    rate : float, optional
        Rate bound for ``variation="rate"``.
    method : str, default "bessel-legendre"
    order : int, default 2
    rtol : float, default 2e-3
        Relative width of the final bracket (objective ``"decay"``: at least 1e-2).
    objective : {"delay", "decay"}, default "delay"
        ``"delay"``: certify the largest delay (the range's top, above). ``"decay"``:
        maximise the exact worst decay rate over the range, then certify the largest decay
        rate at each of ``points`` (constant delays; :func:`lmicoop.delay.decay.
        certify_max_decay`, kind ``delay-decay``); ``h_range`` may then be one delay ``h``.
    points : sequence of float, optional
        Objective ``"decay"``: the delays certified (default ``h`` for one delay, else 3
        points of ``(h_min, h_max]``).
    interval_decay : float, default 0
        Decay rate certified for every constant delay of ``[h_min, h_max]``
        (``variation="constant"`` with ``h_min > 0``).

    Returns
    -------
    DelayDesign

    Raises
    ------
    InputValueError
        Bad range or options.
    """
    from .search import certify_delay, certify_max_delay
    from .spectrum import exact_delay_margin, spectral_abscissa, stability_windows

    o = parse_options(options, OPTIONS, where="design_delay_observer")
    if not callable(system_of_mu):
        raise InputValueError("lc.delay.design needs a function mu -> DelaySystem (the "
                              f"uncoupled observer error), got {type(system_of_mu).__name__}")
    decay = o["objective"] == "decay"
    if decay and not isinstance(h_range, list | tuple):
        h = check_scalar(h_range, name="h", low=0.0, strict_low=True)
        h_range = (h, h)
    if not (isinstance(h_range, list | tuple) and len(h_range) == 2):
        raise InputValueError(f"h_range must be a pair (h_min, h_max), got {h_range!r}")
    h_min = check_scalar(h_range[0], name="h_min", low=0.0)
    h_max = check_scalar(h_range[1], name="h_max", low=0.0, strict_low=True)
    if not (h_min < h_max or (decay and h_min == h_max)):
        raise InputValueError(f"h_range needs h_min < h_max, got ({h_min}, {h_max})")
    if decay and o["variation"] != "constant":
        raise InputValueError("objective='decay' certifies constant delays (the transform "
                              "z = exp(alpha t) x keeps a time-varying delay's system "
                              "time-varying); use variation='constant'")
    mus = (o["mu"],) if o["mu"] is not None else (
        default_mus(system_of_mu, h_max) if o["mus"] is None
        else _candidates(o["mus"], "mus", True))
    thetas = (tuple(np.linspace(0.0, 1.2 * h_max, 7)) if o["thetas"] is None
              else _candidates(o["thetas"], "thetas", False))
    t0 = time.perf_counter()
    cands = []

    hs = np.unique(np.linspace(h_min, h_max, 5))

    def score(mu, th):
        """The exact worst decay rate over the range (rightmost root at 5 delays)."""
        sys = coupled_error_system(system_of_mu(mu), S, th, N)
        sc = min(-spectral_abscissa(sys, float(h)) for h in hs)
        cands.append({"mu": mu, "theta": float(th), "worst_decay": sc})
        return sc

    for mu in mus:
        for th in thetas:
            score(mu, th)
    best = max(cands, key=lambda c: c["worst_decay"])
    # golden-section refinement of theta around the best grid point
    step = (thetas[1] - thetas[0]) if len(thetas) > 1 else 0.1 * h_max
    a, b = max(0.0, best["theta"] - step), best["theta"] + step
    g = (math.sqrt(5) - 1) / 2
    mu = best["mu"]
    c1, c2 = b - g * (b - a), a + g * (b - a)
    f1, f2 = score(mu, c1), score(mu, c2)
    for _ in range(4):
        if f1 >= f2:
            b, c2, f2 = c2, c1, f1
            c1 = b - g * (b - a)
            f1 = score(mu, c1)
        else:
            a, c1, f1 = c1, c2, f2
            c2 = a + g * (b - a)
            f2 = score(mu, c2)
    best = max(cands, key=lambda c: c["worst_decay"])
    mu, theta = best["mu"], best["theta"]
    base = system_of_mu(mu)
    thesis_exact = exact_delay_margin(base)
    sys = coupled_error_system(base, S, theta, N)
    window = _window_of(stability_windows(sys, 3.0 * h_max), h_min, h_max)
    if not best["worst_decay"] > 0 or math.isnan(window[0]):
        raise InfeasibleError(
            f"no tried (mu, theta) makes the observer stable for every delay in "
            f"[{h_min:g}, {h_max:g}] (best worst-case decay {best['worst_decay']:.3g}); try "
            "a smaller range, other mus or thetas")
    if decay:
        from .decay import certify_max_decay, exact_decay

        pts = _decay_points(o["points"], h_min, h_max)
        rates = tuple(certify_max_decay(sys, h, method=o["method"] if o["method"] != "auto"
                                        else "bessel-legendre", order=o["order"],
                                        rtol=max(o["rtol"], 1e-2), progress=False)
                      for h in pts)
        G = tuple(np.asarray(A) for A in base.meta.get("gains", ()))
        return DelayDesign(
            mu=float(mu), theta=float(theta),
            gains={"mu": float(mu), "Gamma": expm(np.asarray(S, float) * theta), "G": G},
            h_range=(h_min, h_max), exact_window=tuple(window), certified_h=None,
            thesis_exact_margin=float(thesis_exact), variation="constant", bound=None,
            system=sys, candidates=tuple(cands), time_s=time.perf_counter() - t0,
            objective="decay", decay=rates,
            info={"worst_decay_exact": best["worst_decay"], "points": list(pts),
                  "thesis_exact_decay": [exact_decay(base, h) for h in pts]})
    kw = dict(variation=o["variation"], method=o["method"])
    if o["method"] == "bessel-legendre":
        kw["order"] = o["order"]
    if o["variation"] == "rate":
        kw["rate"] = o["rate"]
    top = min(window[1], 3.0 * h_max) * (1 - 1e-6)  # the certificate cannot pass the window
    if o["variation"] == "constant" and h_min > 0:  # every constant delay of the range
        from .interval import certify_interval

        bound = certify_interval(sys, h_min, h_max, decay=o["interval_decay"])
    elif o["variation"] == "constant":
        if window[0] == 0.0:
            bound = certify_max_delay(sys, h_max=top, rtol=o["rtol"], **kw)
        else:
            bound = certify_delay(sys, h_max, **kw)
    else:
        sys = DelaySystem(sys.A0, sys.Ad, ratios=sys.ratios, h_min=h_min, name=sys.name,
                          meta=sys.meta)
        bound = certify_max_delay(sys, h_max=top, h_lo=max(h_max * 0.5, h_min * 1.001)
                                  if h_min > 0 else None, rtol=o["rtol"], **kw)
    G = tuple(np.asarray(A) for A in base.meta.get("gains", ()))
    return DelayDesign(
        mu=float(mu), theta=float(theta),
        gains={"mu": float(mu), "Gamma": expm(np.asarray(S, float) * theta), "G": G},
        h_range=(h_min, h_max), exact_window=tuple(window), certified_h=bound.value,
        thesis_exact_margin=float(thesis_exact), variation=o["variation"], bound=bound,
        system=sys, candidates=tuple(cands), time_s=time.perf_counter() - t0,
        info={"method": bound.method, "order": bound.order,
              "interval_boxes": getattr(bound, "boxes", None),
              "worst_decay_exact": best["worst_decay"],
              "thesis_worst_decay_exact": min(-spectral_abscissa(base, float(h)) for h in hs)
              if thesis_exact > h_max else None})
