"""The scalar gain with the fastest *certified* decay at given delays (issue 14).

Low-gain designs (the thesis's ``mu`` of ch. 6-8) pick a gain that is *safe* for the delays.
The decay rate of such error systems first grows with the gain and then falls as the gain
times the delay nears the margin, so there is a best gain, usually far from the safe one.
:func:`fastest_certified_gain` finds it by certificate, not by the spectrum:

1. for each gain of a grid, the largest decay rate at the constant delays ``r_k h``
   certified by a ``delay-decay`` certificate (:func:`lmicoop.delay.certify_max_decay`);
   optionally 4 more gains between the best one's neighbours;
2. with ``time_varying=True``, the gains in order of certified rate until one is also
   certified stable for every time-varying delay in ``[0, r_k h]`` (any piecewise-continuous
   delay: :func:`lmicoop.delay.certify_delay`, Jensen, ``variation="fast"``).

The result (:class:`GainDecayDesign`, common protocol) carries the certificates (each verified
before it is returned) and, given ``thesis_mu``, the thesis gain's certified and exact rates
beside the designed one's.  Used by :func:`lmicoop.microgrid.design_gain` (ch. 8) and the
ch. 6 example (the predictor observer's ``mu``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import InfeasibleError, InputValueError
from ..results import ResultProtocol
from ..validation import check_scalar
from .systems import DelaySystem

__all__ = ["GainDecayDesign", "fastest_certified_gain"]


@dataclass(frozen=True)
class GainDecayDesign(ResultProtocol):
    """A scalar gain designed for the fastest certified decay (common result protocol).

    Attributes
    ----------
    mu : float
        The designed gain.
    h : float
        The delay scale designed for (delays ``r_k h``).
    certified_decay, exact_decay : float
        At the designed gain: the certified decay rate at constant delays (``delay-decay``
        certificate) and the exact one (rightmost characteristic root, floating point).
    decay : DecayRate
        That certificate's result.
    time_varying : DelayBound or None
        With ``time_varying=True``: stability for every time-varying delay in ``[0, r_k h]``
        at the designed gain (kind ``delay-at-h``, Jensen, fast-varying).
    thesis_mu, thesis_certified_decay, thesis_exact_decay : float or None
        The gain compared with and its rates, by the same computations.
    candidates : tuple of dict
        Every gain tried: ``mu``, ``certified`` and ``exact`` rates.
    """

    _SUMMARY = (("mu", "mu"), ("h", "h"),
                ("certified decay, constant delays", "certified_decay"),
                ("exact decay, constant delays", "exact_decay"),
                ("certified stable, time-varying delays", "time_varying_ok"))

    mu: float
    h: float
    certified_decay: float
    exact_decay: float
    decay: object
    time_varying: object = None
    thesis_mu: float | None = None
    thesis_certified_decay: float | None = None
    thesis_exact_decay: float | None = None
    candidates: tuple = ()
    time_s: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def gains(self) -> dict:
        return {"mu": self.mu}

    @property
    def time_varying_ok(self) -> bool | None:
        """Whether the time-varying certificate was obtained (None: not asked for)."""
        if self.time_varying is None:
            return None
        return self.time_varying.value is not None

    @property
    def certificate(self):
        """The decay-rate certificate of the designed gain."""
        return self.decay.certificate

    @property
    def certificates(self) -> tuple:
        """Every certificate: the decay rate, and the time-varying one where asked for."""
        tv = () if self.time_varying is None else (self.time_varying.certificate,)
        return (self.decay.certificate, *tv)

    def verify(self, mode: str = "auto"):
        """Re-check every certificate; the report of the first one that fails, else the
        decay certificate's."""
        reports = [c.verify(mode=mode) for c in self.certificates]
        return next((r for r in reports if not r.ok), reports[0])

    def thesis_values(self) -> dict:
        if self.thesis_mu is None:
            return {}
        return {"mu": self.thesis_mu, "h": self.h,
                "certified_decay": self.thesis_certified_decay,
                "exact_decay": self.thesis_exact_decay}

    def lines(self) -> list:
        """The comparison an engineer reads: the designed gain beside the thesis's."""
        out = [f"designed mu = {self.mu:.6g}"
               + ("" if self.thesis_mu is None else f" (thesis {self.thesis_mu:g})")
               + f", delay scale h = {self.h:g}"]
        line = (f"  certified decay at the constant delays: {self.certified_decay:.6g} (exact "
                f"{self.exact_decay:.6g})")
        if self.thesis_mu is not None:
            th = self.thesis_certified_decay
            line += (f"; thesis mu: {'-' if th is None else f'{th:.6g}'} (exact "
                     f"{self.thesis_exact_decay:.6g})")
            if self.thesis_exact_decay and self.thesis_exact_decay > 0:
                line += (f": {self.certified_decay / self.thesis_exact_decay:.3g} x the thesis "
                         "gain's exact rate")
        out.append(line)
        if self.time_varying is not None:
            out.append(f"  every time-varying delay in [0, r_k h]: "
                       f"{'certified' if self.time_varying_ok else 'NOT certified'} "
                       f"({self.time_varying.method})")
        return out


def _check_grid(mus) -> tuple:
    vals = np.asarray(mus, dtype=float).reshape(-1) if mus is not None else np.zeros(0)
    if vals.size == 0 or not np.all(np.isfinite(vals)) or np.any(vals <= 0):
        raise InputValueError("mus must be a non-empty list of positive finite gains")
    return tuple(sorted({float(v) for v in vals}))


@dataclass(frozen=True)
class _Rate:
    """A decay rate of one gain: certified ``alpha`` (None: not certified), the exact rate,
    the certificate and the room's result behind it."""

    alpha: float | None
    exact: float
    certificate: object = None
    result: object = None


#: backed-off fractions of the exact rate tried by ``method="interval"``
INTERVAL_BACKOFFS = (1e-2, 3e-2, 1e-1)


def _interval_rate(system, h: float, exact: float) -> _Rate:
    """The rate ``(1 - b) x exact`` certified by the interval certificate at the one delay
    ``h`` (kind ``delay-interval-stability``, ``h_lo = h_hi``), for the first backoff ``b``
    of :data:`INTERVAL_BACKOFFS` that verifies."""
    from ..errors import CertificateError
    from .interval import certify_interval

    if not exact > 0:
        return _Rate(None, exact)
    for b in INTERVAL_BACKOFFS:
        try:
            r = certify_interval(system, h, h, decay=(1 - b) * exact)
        except CertificateError:
            continue
        return _Rate(r.decay, exact, r.certificate, r)
    return _Rate(None, exact)


def fastest_certified_gain(family: Callable, h: float, *, mus, thesis_mu: float | None = None,
                           refine: int = 4, screen: int | None = None, order: int = 2,
                           rtol: float = 1e-2, time_varying: bool = False,
                           method: str = "auto", gain_margin: float = 0.1) -> GainDecayDesign:
    """The gain of ``mus`` (refined) with the largest certified decay rate at delays ``r_k h``.

    Parameters
    ----------
    family : callable
        ``mu -> DelaySystem`` (e.g. the predictor error (6.17)/(6.34) at ``mu``, or the
        microgrid error (8.25)).
    h : float
        Delay scale (constant delays ``r_k h``).
    mus : sequence of float
        The gains tried.
    thesis_mu : float, optional
        A gain to compare with (its rates are computed the same way).
    refine : int
        How many more gains to try between the best certified gain's neighbours (0: none).
    screen : int, optional
        Certify only the ``screen`` gains of ``mus`` with the largest *exact* decay rate
        (rightmost root, cheap) instead of all of them; the certified optimum is usually
        near the exact one, not at it, hence ``refine``.
    order : int
        Bessel-Legendre order of the decay certificates.
    rtol : float
        Relative tolerance of each decay-rate search.
    time_varying : bool
        Also require a certificate for every time-varying delay in ``[0, r_k h]``.
    method : {"auto", "lk", "interval"}
        ``"lk"``: each rate by a bisection of LK programs (``delay-decay``, Bessel-Legendre
        ``order``; its cost grows like the sixth power of the states).  ``"interval"``: the
        gains ranked by their exact rate (``refine`` more between the best one's neighbours,
        by golden section on the exact rate), then the best ones certified at 0.99 (else 0.97,
        0.9) x their exact rate by the interval certificate at the one delay ``h`` (kind
        ``delay-interval-stability``, argument principle in ball arithmetic): one certificate
        per gain instead of a bisection.  ``"auto"``: ``"interval"`` above 12 states.
    gain_margin : float, default 0.1
        Only gains that stay stable at ``(1 + gain_margin) mu`` (the spectrum at the delays,
        floating point) are chosen: the fastest gain often sits just below a gain at which a
        root crosses, and a design on that cliff fails with a 5 % gain error.  0: no margin.

    Raises
    ------
    InfeasibleError
        When no gain is certified (both ways, with ``time_varying``).
    """
    from .decay import certify_max_decay, exact_decay

    if not callable(family):
        raise InputValueError("family must be a callable mu -> DelaySystem")
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    grid = _check_grid(mus)
    if thesis_mu is not None:
        thesis_mu = check_scalar(thesis_mu, name="thesis_mu", low=0.0, strict_low=True)
    t0 = time.perf_counter()

    if method not in ("auto", "lk", "interval"):
        raise InputValueError(f'method must be "auto", "lk" or "interval", got {method!r}')
    refine = int(check_scalar(refine, name="refine", low=0.0))
    gm = check_scalar(gain_margin, name="gain_margin", low=0.0)
    first = family(grid[0])
    if not isinstance(first, DelaySystem):
        raise InputValueError(f"family(mu) must return a DelaySystem, got "
                              f"{type(first).__name__}")
    if method == "auto":
        method = "interval" if first.n > 12 else "lk"
    if method == "interval":
        return _by_interval(family, h, grid, thesis_mu, refine, time_varying, t0, gm)

    def rate(mu):
        r = certify_max_decay(family(mu), h, order=order, rtol=rtol, progress=False)
        return _Rate(r.alpha, r.exact, r.certificate, r)

    exact: dict = {}
    if screen is not None:
        screen = int(check_scalar(screen, name="screen", low=1.0))
        exact = {mu: exact_decay(family(mu), h) for mu in grid}
        tried = sorted(sorted(grid, key=lambda m: -exact[m])[:screen])
    else:
        tried = list(grid)
    rates = {mu: rate(mu) for mu in tried}
    ok = [m for m in tried if rates[m].alpha is not None]
    if refine and ok and len(grid) > 1:
        k = grid.index(max(ok, key=lambda m: rates[m].alpha))
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        for mu in np.geomspace(lo, hi, refine + 2)[1:-1]:
            if float(mu) not in rates:
                rates[float(mu)] = rate(float(mu))
    cands = _candidates(exact, rates)
    thesis = rate(thesis_mu) if thesis_mu is not None else None
    order_ = sorted((m for m, r in rates.items() if r.alpha is not None),
                    key=lambda m: -rates[m].alpha)
    return _first_design(family, h, order_, rates.get, thesis_mu, thesis, cands, time_varying,
                         t0, "lk", len(rates), gm)


def _first_design(family, h, order, rate_of, thesis_mu, thesis, cands, time_varying, t0,
                  method, tried, gain_margin) -> GainDecayDesign:
    """The first gain of ``order`` with a certified rate (and, with ``time_varying``, a
    time-varying delay certificate); ``cands``: the candidates, or a function giving them
    once the rates are known."""
    from .decay import exact_decay
    from .search import certify_delay

    def candidates():
        return cands() if callable(cands) else cands

    skipped = []
    for mu in order:
        if gain_margin > 0 and not exact_decay(family(mu * (1 + gain_margin)), h) > 0:
            skipped.append(mu)
            continue
        r = rate_of(mu)
        if r is None or r.alpha is None:
            continue
        tv = None
        if time_varying:
            tv = certify_delay(family(mu), h, variation="fast", method="jensen")
            if tv.value is None:
                continue
        return GainDecayDesign(
            mu=mu, h=h, certified_decay=r.alpha, exact_decay=r.exact, decay=r.result,
            time_varying=tv, thesis_mu=thesis_mu,
            thesis_certified_decay=None if thesis is None else thesis.alpha,
            thesis_exact_decay=None if thesis is None else thesis.exact,
            candidates=candidates(), time_s=time.perf_counter() - t0,
            info={"method": method, "gain_margin": gain_margin,
                  "skipped_for_gain_margin": skipped})
    both = " and a time-varying delay certificate" if time_varying else ""
    mus = [c["mu"] for c in candidates()]
    gm = (f" ({len(skipped)} skipped: unstable at (1 + {gain_margin:g}) mu)" if skipped else "")
    raise InfeasibleError(f"no gain of {tried} tried (mu in [{min(mus):.4g}, {max(mus):.4g}]) "
                          f"has a certified decay rate at h = {h:g}{both}{gm}")


def _by_interval(family, h, grid, thesis_mu, refine, time_varying, t0,
                 gain_margin) -> GainDecayDesign:
    """``method="interval"``: rank by the exact rate, certify the best ones (see
    :func:`fastest_certified_gain`)."""
    from scipy.optimize import minimize_scalar

    from .decay import exact_decay

    exact = {mu: exact_decay(family(mu), h) for mu in grid}
    best = max(grid, key=lambda m: exact[m])
    k = grid.index(best)
    if refine and len(grid) > 1:
        lo, hi = np.log(grid[max(k - 1, 0)]), np.log(grid[min(k + 1, len(grid) - 1)])

        def neg(x):
            mu = float(np.exp(x))
            if mu not in exact:
                exact[mu] = exact_decay(family(mu), h)
            return -exact[mu]

        minimize_scalar(neg, bounds=(lo, hi), method="bounded",
                        options={"maxiter": 2 * refine, "xatol": 1e-3})
    ranked = sorted(exact, key=lambda m: -exact[m])
    rates: dict = {}

    def rate_of(mu):  # at most 3 interval certificates are attempted
        if mu not in rates:
            if len(rates) >= 3:
                return None
            rates[mu] = _interval_rate(family(mu), h, exact[mu])
        return rates[mu]

    thesis = None
    if thesis_mu is not None:
        e = exact_decay(family(thesis_mu), h)
        thesis = _interval_rate(family(thesis_mu), h, e)
    return _first_design(family, h, ranked, rate_of, thesis_mu, thesis,
                         lambda: _candidates(exact, rates), time_varying, t0,
                         "interval", len(exact), gain_margin)


def _candidates(exact: dict, rates: dict) -> tuple:
    """Every gain tried (by the spectrum in ``exact``, by a certificate in ``rates``)."""
    return tuple({"mu": mu, "certified": rates[mu].alpha if mu in rates else None,
                  "exact": rates[mu].exact if mu in rates else exact[mu]}
                 for mu in sorted(set(rates) | set(exact)))
