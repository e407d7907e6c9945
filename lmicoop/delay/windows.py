"""Certificates for every stability window of a constant-delay system (issue 13 item 4).

A system with constant delays can be stable on several windows of the delay scale ``h``
(:func:`lmicoop.delay.spectrum.stability_windows`), and a system unstable without delay can
be stable on a window away from ``h = 0``.  :func:`certify_windows` certifies each window the
exact analysis finds, without the user passing ``h_lo`` / ``h_max``:

* a point inside the window is certified first (its midpoint; ``h_lo = 1e-3 b`` for a window
  starting at 0), raising the Bessel–Legendre order until it is (the hierarchy is nested:
  a point certified at order ``N`` stays certifiable at ``N + 1``, Seuret & Gouaisbaut 2015);
* from there the bracketing search of :func:`lmicoop.delay.search._search` climbs to the
  window's upper end, raising the order again while the certified end is below ``target`` x
  the exact end and the time budget allows;
* for a window away from 0 the same search, mirrored, descends to its lower end.

Each end is a :class:`~lmicoop.delay.bound.DelayBound` with its own verified certificate: a
constant-delay certificate speaks of its own ``h`` only.  With ``intervals=True`` each window
(by default, ``"auto"``: each window whose LK end point falls short of the target or whose LK
program is refused) is also certified as an interval, every constant ``h`` in
``[a + d, b - d]`` (``d = interval_backoff x (b - a)``; ``[0, b - d]`` for a window from 0), by
:func:`lmicoop.delay.interval.certify_interval` (kind ``delay-interval-stability``).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .. import sdp
from ..errors import InputValueError, SolverError
from ..results import ResultProtocol
from ..validation import check_scalar
from .bound import DelayBound, _make_bound
from .cost import choose_spec, estimate_cost
from .lk import _program_for, _spec
from .progress import Progress
from .solve import _margin_for, _SolverCache, _test_point
from .systems import DelaySystem

__all__ = ["DelayWindows", "WindowBound", "certify_windows"]

#: highest Bessel–Legendre order tried when a window needs more
MAX_ORDER = 12
#: default horizon of the window search, in multiples of the first window's upper end
HORIZON_FACTOR = 3.0


@dataclass(frozen=True, eq=False)
class WindowBound(ResultProtocol):
    """The certified ends of one stability window ``(a, b)`` (exact ends, floating point).

    ``upper`` is the largest certified ``h`` (``None`` if no point certified), ``lower`` the
    smallest (windows away from 0; ``None`` for a window starting at 0 or when skipped).
    ``interval``: every constant ``h`` of a backed-off window certified at once
    (:class:`~lmicoop.delay.interval.IntervalStability`; ``intervals=True``, or ``"auto"``
    where the LK end point falls short).
    """

    _SUMMARY = (("window start", "start"), ("window end", "end"),
                ("certified lower", "h_lower"), ("certified upper", "h_upper"),
                ("upper / end", "ratio"), ("order", "order"), ("time [s]", "time_s"))

    start: float
    end: float
    upper: DelayBound | None
    lower: DelayBound | None
    order: int | None
    time_s: float
    notes: tuple = ()
    interval: object = None

    @property
    def h_upper(self) -> float | None:
        """Largest certified delay scale in the window."""
        return None if self.upper is None else self.upper.value

    @property
    def h_lower(self) -> float | None:
        """Smallest certified delay scale in the window (windows away from 0)."""
        return None if self.lower is None else self.lower.value

    @property
    def ratio(self) -> float | None:
        """Certified upper end / exact upper end."""
        return None if self.h_upper is None else self.h_upper / self.end

    @property
    def certificate(self):
        """The certificate of the upper end."""
        return None if self.upper is None else self.upper.certificate


@dataclass(frozen=True, eq=False)
class DelayWindows(ResultProtocol):
    """Every stability window of a system up to ``horizon``, each with certified ends."""

    _SUMMARY = (("windows", "count"), ("horizon", "horizon"), ("time [s]", "time_s"))

    system_name: str
    horizon: float
    windows: tuple
    time_s: float
    info: dict = field(default_factory=dict)

    @property
    def count(self) -> int:
        """Number of windows found."""
        return len(self.windows)

    @property
    def certificate(self):
        """The first window's upper-end certificate (all of them: :attr:`certificates`)."""
        return self.windows[0].certificate if self.windows else None

    @property
    def certificates(self) -> list:
        """Every certificate (upper and lower ends of every window)."""
        return [b.certificate for w in self.windows for b in (w.lower, w.upper, w.interval)
                if b is not None and b.certificate is not None]

    def summary(self) -> str:
        lines = [f"DelayWindows of {self.system_name} (h <= {self.horizon:.6g})"]
        for w in self.windows:
            lo = "-" if w.h_lower is None else f"{w.h_lower:.6g}"
            up = "-" if w.h_upper is None else f"{w.h_upper:.6g}"
            r = "-" if w.ratio is None else f"{w.ratio:.4f}"
            lines.append(f"  window ({w.start:.6g}, {w.end:.6g}): certified [{lo}, {up}], "
                         f"upper/end {r}, order {w.order}, {w.time_s:.1f} s")
            if w.interval is not None:
                iv = w.interval
                lines.append(f"    every constant h in [{iv.h_lo:.6g}, {iv.h_hi:.6g}] "
                             f"({iv.boxes} boxes, {iv.time_s:.1f} s)")
        return "\n".join(lines)


def _bl(order: int, variation="constant") -> dict:
    if order == 0:
        return _spec(variation, None, "jensen", None)
    if order == 1:
        return _spec(variation, None, "wirtinger", None)
    return _spec(variation, None, "bessel-legendre", order)


def _order_of(spec: dict) -> int:
    return {"jensen": 0, "wirtinger": 1}.get(spec["method"], spec["order"])


class _Runner:
    """Searches at one order: a fresh compiled-problem cache and step log per search."""

    def __init__(self, system, margin, progress, t0, info):
        self.system, self.margin, self.progress, self.t0 = system, margin, progress, t0
        self.info = info

    def test_fn(self, spec, log, cache, sign=1.0):
        def test(x):
            h = sign * x
            verdict, point = _test_point(lambda: _program_for(self.system, h, spec), self.margin,
                                         log, h, "h", cache)
            e = log[-1]
            self.progress(f"{spec['method']} N={_order_of(spec)} h = {h:.6g}: "
                          f"{'verified' if verdict else 'not verified'} (t = "
                          f"{e.get('t') if e.get('t') is None else round(e['t'], 6)}, "
                          f"{e['time_s']:.1f} s)")
            return verdict, point
        return test

    def point(self, spec, h):
        log: list = []
        ok, point = self.test_fn(spec, log, _SolverCache())(h)
        return ok is True, point, log

    def search(self, spec, lo, hi, *, rtol, max_steps, test_hi=False, down=False,
               window=None):
        log: list = []
        cache = _SolverCache(parametrized=True)
        if down:  # smallest verified h in [hi, lo]: the search of -h
            test = self.test_fn(spec, log, cache, sign=-1.0)
            bis = _search_fn()(test, -lo, -hi, rtol=rtol, max_steps=max_steps, test_hi=test_hi)
            best = None if bis.best is None else -bis.best
            bis = sdp.BisectionResult(best, bis.best_payload,
                                      tuple(-b for b in bis.bracket), bis.steps)
        else:
            test = self.test_fn(spec, log, cache)
            bis = _search_fn()(test, lo, hi, rtol=rtol, max_steps=max_steps, test_hi=test_hi)
        search = {"h_lo": lo, "h_max": hi, "rtol": rtol, "max_steps": max_steps,
                  "direction": "down" if down else "up", "window": window}
        info = {**self.info, "window": window, "search": "lower end" if down else "upper end"}
        return _make_bound("h", bis.best, bis, log, spec, self.margin, self.t0, self.system,
                           search=search, info=info)


def _search_fn():
    from .search import _search

    return _search


def certify_window(system: DelaySystem, a: float, b: float, *, spec: dict, rtol: float = 1e-3,
                   target: float = 0.99, time_budget: float = 60.0, lower: bool = True,
                   max_order: int = MAX_ORDER, margin: float | None = None,
                   progress: Progress | None = None, info: dict | None = None,
                   max_steps: int = 40) -> WindowBound:
    """Certify the ends of one constant-delay stability window ``(a, b)`` (see module doc)."""
    t0 = time.perf_counter()
    m = _margin_for(system, margin)
    progress = progress or Progress(f"window ({a:.4g}, {b:.4g}) of {system.name}")
    run = _Runner(system, m, progress, t0, dict(info or {}))
    window = [a, b]
    notes: list = []

    def left() -> float:
        return time_budget - (time.perf_counter() - t0)

    def affordable(order) -> bool:
        est = estimate_cost(system, _bl(order))["solve_s"]
        return order <= max_order and 3 * est <= left()

    order = _order_of(spec)
    cur = spec
    # 1. an interior point
    seed = 1e-3 * b if a == 0 else 0.5 * (a + b)
    while True:
        ok, _pt, _log = run.point(cur, seed) if a > 0 else (True, None, None)
        if ok:
            break
        if not affordable(order + 1):
            notes.append(f"no interior point certified up to order {order}")
            return WindowBound(a, b, None, None, order, time.perf_counter() - t0, tuple(notes))
        order += 1
        cur = _bl(order)
    # 2. the upper end, raising the order while below target
    lo = seed
    upper = run.search(cur, lo, b, rtol=rtol, max_steps=max_steps, window=window)
    while (upper.value is None or upper.value < target * b) and affordable(order + 1):
        order += 1
        cur = _bl(order)
        lo = upper.value if upper.value is not None else lo
        nxt = run.search(cur, lo, b, rtol=rtol, max_steps=max_steps, window=window)
        if nxt.value is not None and (upper.value is None or nxt.value > upper.value):
            upper = nxt
        else:
            break
    if upper.value is not None and upper.value < target * b:
        notes.append(f"upper end {upper.value / b:.4f} x exact end (target {target}) within "
                     "the budget")
    # 3. the lower end (windows away from 0)
    low = None
    if lower and a > 0 and upper.value is not None:
        low_spec = _spec("constant", None, upper.method, upper.order)
        start = min(seed, upper.value)
        low = run.search(low_spec, start, a, rtol=rtol, max_steps=max_steps, down=True,
                         window=window)
    return WindowBound(a, b, upper, low, upper.order, time.perf_counter() - t0, tuple(notes))


def default_horizon(system: DelaySystem) -> float:
    """``HORIZON_FACTOR`` x the end of the first stability window (searched up to 100).

    The horizon of the window search doubles until the first window is closed by a crossing
    (so the windows are classified only where needed), from ``min(1, 2 / (w_max r_max))``,
    ``w_max = ||A0|| + sum_k ||A_k||`` (every imaginary root lies below it), ``r_max`` the
    largest delay ratio: below that scale no delayed term turns by two radians, and the exact
    analysis of a long horizon on a fast system is what costs (measured on the PIETOOLS
    spring network n = 10: 141 s from 1, load ~11).
    """
    from .spectrum import stability_windows

    wmax = float(np.linalg.norm(system.A0, 2) + sum(np.linalg.norm(A, 2) for A in system.Ad))
    rmax = max(system.ratios) if len(system.ratios) else 1.0
    H = 1.0 if wmax * rmax <= 0 else min(1.0, max(1e-3, 2.0 / (wmax * rmax)))
    while True:
        wins = stability_windows(system, H)
        if wins and wins[0][1] < H:
            return min(100.0, HORIZON_FACTOR * wins[0][1])
        if H >= 100.0:
            return 100.0
        H = min(100.0, 2.0 * H)


def certify_windows(system: DelaySystem, *, h_max: float | None = None, method: str = "auto",
                    order: int | None = None, rtol: float = 1e-3, target: float = 0.99,
                    time_budget: float = 60.0, lower: bool = True, margin: float | None = None,
                    progress: bool | None = None, intervals: bool | str = "auto",
                    interval_backoff: float = 1e-4) -> DelayWindows:
    """Certify every constant-delay stability window of ``system`` with ``h <= h_max``.

    Parameters
    ----------
    system : DelaySystem
        Constant delays ``tau_k = r_k h``.
    h_max : float, optional
        Horizon; default ``3 x`` the end of the first stability window.
    method, order
        Starting LK method (``"auto"``: by estimated cost, :func:`~lmicoop.delay.cost.
        choose_spec`); the Bessel–Legendre order is raised where a window needs it.
    target : float
        Raise the order while the certified upper end is below ``target`` x the exact end.
    time_budget : float
        Seconds per window for raising the order (a window in progress is finished).
    lower : bool
        Also certify the lower end of windows away from 0.
    intervals : bool or "auto"
        Also certify each window as an interval (every constant ``h`` of ``[a + d, b - d]``,
        ``d = interval_backoff x (b - a)``); a window whose cover exceeds the box budget is
        noted, not certified.  ``"auto"`` (default): only the windows whose LK end point falls
        short of ``target`` x the exact end (or certifies nothing).  With ``method="auto"``,
        when no LK search fits the time budget (:func:`~lmicoop.delay.cost.choose_spec`), the
        LK end points are not attempted and every window is certified as an interval
        (``info["method_choice"]["chosen"] == "interval"``).

    Returns
    -------
    DelayWindows
    """
    from .spectrum import stability_windows

    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    if not (isinstance(intervals, bool) or intervals == "auto"):
        raise InputValueError(f"intervals must be True, False or 'auto', got {intervals!r}")
    t0 = time.perf_counter()
    prog = Progress(f"certify_windows({system.name})", progress)
    horizon = default_horizon(system) if h_max is None else check_scalar(
        h_max, name="h_max", low=0.0, strict_low=True)
    info: dict = {}
    skip_lk = False
    if method == "auto" and order is None:
        spec, info["method_choice"] = choose_spec(system, "constant", None)
        prog(f"method auto -> {info['method_choice']['chosen']} "
             f"({info['method_choice']['reason']})")
        # no LK search fits the budget: the interval certificate (one n x n factorisation per
        # box) is the cheaper answer, so the LK end points are not attempted
        skip_lk = intervals is not False and info["method_choice"]["reason"].startswith(
            "no method fits")
        if skip_lk:
            info["method_choice"] = {**info["method_choice"], "chosen": "interval", "reason": (
                "no LK method fits the budget; every window certified as an interval "
                "(lmicoop.delay.interval, small-gain box test)")}
            prog("method auto -> interval (no LK method fits the budget)")
    else:
        spec = _spec("constant", None, method, order)
    wins = stability_windows(system, horizon)
    prog(f"{len(wins)} stability window(s) up to h = {horizon:.6g}: "
         + ", ".join(f"({a:.6g}, {b:.6g})" for a, b in wins))
    out = []
    for a, b in wins:
        if b >= horizon and b < 100.0:  # cut by the horizon: its end is not a crossing
            prog(f"window ({a:.6g}, {b:.6g}) is cut by the horizon; its end is not exact")
        tw = time.perf_counter()
        if skip_lk:
            w = WindowBound(a, b, None, None, None, 0.0, ("LK end points not attempted: no LK "
                                                          "method fits the time budget",))
            w = _with_interval(system, w, interval_backoff, prog)
            w = dataclasses.replace(w, time_s=time.perf_counter() - tw)
            prog(f"window ({a:.6g}, {b:.6g}): interval "
                 f"{None if w.interval is None else [w.interval.h_lo, w.interval.h_hi]}")
            out.append(w)
            continue
        try:
            w = certify_window(system, a, b, spec=spec, rtol=rtol, target=target,
                               time_budget=time_budget, lower=lower, margin=margin,
                               progress=prog, info=info)
        except SolverError as exc:  # e.g. the memory guard: the LK program does not fit
            if intervals is False:
                raise
            prog(f"window ({a:.6g}, {b:.6g}): no LK point ({exc})"[:300])
            w = WindowBound(a, b, None, None, None, time.perf_counter() - tw,
                            (f"LK: {exc}"[:300],))
        if intervals is True or (intervals == "auto" and (w.ratio is None
                                                          or w.ratio < target)):
            w = _with_interval(system, w, interval_backoff, prog)
        prog(f"window ({a:.6g}, {b:.6g}): certified upper {w.h_upper} "
             f"(ratio {w.ratio if w.ratio is None else round(w.ratio, 5)}), lower {w.h_lower}")
        out.append(w)
    return DelayWindows(system.name, horizon, tuple(out), time.perf_counter() - t0, info)


def _with_interval(system, w: WindowBound, backoff: float, prog) -> WindowBound:
    """``w`` with every constant ``h`` of its backed-off window certified (or a note)."""
    from ..errors import CertificateError
    from .interval import certify_interval

    d = backoff * (w.end - w.start)
    lo = w.start + d if w.start > 0 else 0.0
    try:
        iv = certify_interval(system, lo, w.end - d, max_leaves=50_000)
    except CertificateError as exc:
        prog(f"window ({w.start:.6g}, {w.end:.6g}): no interval certificate ({exc})")
        return dataclasses.replace(w, notes=(*w.notes, f"interval not certified: {exc}"[:300]))
    prog(f"window ({w.start:.6g}, {w.end:.6g}): every constant h in [{iv.h_lo:.6g}, "
         f"{iv.h_hi:.6g}] certified ({iv.boxes} boxes, {iv.time_s:.1f} s)")
    return dataclasses.replace(w, interval=iv)
