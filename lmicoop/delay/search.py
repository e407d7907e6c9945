"""Certified delay and gain bounds: :func:`certify_delay`, :func:`certify_max_delay`,
:func:`certify_max_gain`.

A bracketing search over the delay scale ``h`` (or the gain ``mu``) in which every accepted
point is an LK program solved *and* re-checked without the solver
(:mod:`~lmicoop.delay.solve`); "unknown" or an unverified point counts as a failure, so the
returned bound is certified, never interpolated. The exact margin of
:mod:`~lmicoop.delay.spectrum` caps the search where it is known.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from .. import sdp
from ..errors import AssumptionError, InputValueError, LmicoopError, SolverError
from ..validation import Option, check_options, check_scalar, parse_options
from .bound import DelayBound, _make_bound
from .cost import TIME_BUDGET, choose_spec
from .gevp import affine_power, lift_search, make_lift
from .lk import _program_for, _spec
from .progress import Progress
from .solve import _margin_for, _SolverCache, _test_point, check_solver, choose_solver
from .systems import DelaySystem

__all__ = ["certify_max_delay", "certify_max_gain", "certify_delay"]


def _check_rtol(rtol) -> float:
    return check_scalar(rtol, name="rtol", low=0.0, strict_low=True, high=0.5)


#: First probe of a search, as a fraction of the way from ``lo`` to ``hi`` (see :func:`_search`).
FIRST_PROBE = 0.95


#: bracket below it.
TOP_SKEW = 0.2


def _search(test, lo: float, hi: float, *, rtol: float, max_steps: int, test_hi: bool = True,
            tries: int = 6):
    """Largest verified point of ``test`` in ``[lo, hi]``: a safeguarded bisection.

    ``test(x)`` returns ``(verdict, point)``; only ``verdict is True`` counts
    (anything else moves the upper end down), and the result is the largest
    verified point with the bracket and every step, as in
    :func:`lmicoop.sdp.bisect`.  Only the choice of the points differs:

    * the first probe is ``lo + 0.95 (hi - lo)`` (the good LK methods certify
      95-99.9 % of the exact limit); when it fails, the search halves towards
      ``lo`` (up to ``tries`` times, then ``lo`` itself);
    * ``hi`` is tried first only when ``test_hi``; when it is the exact limit
      (no strict LMI holds there) it is never tried, and while no point has
      failed the probes sit ``0.2`` of the bracket below it;
    * when the two largest verified points have decreasing margins ``t`` below
      the cap (``t`` is then informative: it vanishes at the edge of
      feasibility), the next probe is the secant zero of ``t`` plus
      ``rtol / 2`` (when that zero lies beyond the upper end, ``t`` is concave
      there and the probe sits ``0.2`` of the bracket below the upper end); a
      step that does not halve the bracket within two steps forces a bisection
      step.
    """
    cache: dict = {}
    steps: list = []

    def run(x):
        x = float(x)
        if x not in cache:
            cache[x] = test(x)
            steps.append({"x": x, "verdict": cache[x][0]})
        return cache[x]

    def t_of(payload):
        t = getattr(payload, "t", None)
        return float(t) if t is not None and np.isfinite(t) else None

    verified: list = []  # (x, t) of verified points
    top_failed = False
    if test_hi:
        ok, payload = run(hi)
        if ok is True:
            return sdp.BisectionResult(hi, payload, (hi, hi), steps)
        top_failed = True
    a = best = best_payload = None
    b = hi
    x = lo + FIRST_PROBE * (hi - lo)
    ok, payload = run(x)
    if ok is True:
        a, best, best_payload = x, x, payload
        verified.append((x, t_of(payload)))
    else:
        b, top_failed = x, True
        ladder = [lo + (x - lo) * 0.5**k for k in range(1, tries + 1)] + [lo]
        for y in ladder:
            ok, payload = run(y)
            if ok is True:
                a, best, best_payload = y, y, payload
                verified.append((y, t_of(payload)))
                break
            b = y
        if a is None:
            return sdp.BisectionResult(None, None, (lo, lo), steps)
    widths = [b - a]
    force_bisect = False
    for _ in range(max_steps):
        if b - a <= rtol * max(abs(a), abs(b), 1e-12):
            break
        x = None
        if not force_bisect and len(verified) >= 2:
            (x1, t1), (x2, t2) = sorted(verified)[-2:]
            if t1 is not None and t2 is not None and 0 < t2 < t1 < 0.99 and x2 > x1:
                xs = x2 + t2 * (x2 - x1) / (t1 - t2)  # predicted edge
                if xs >= b:  # t is concave here: the edge is close to b
                    x = b - TOP_SKEW * (b - a)
                elif xs > a:
                    x = xs + 0.5 * rtol * abs(x2)  # just beyond: a failure closes the bracket
                    if x >= b:  # the edge is within rtol of b: a success there closes it
                        x = max(b - 0.9 * rtol * abs(b), 0.5 * (a + b))
        if x is None:
            x = 0.5 * (a + b) if top_failed else b - TOP_SKEW * (b - a)
        ok, payload = run(x)
        if ok is True:
            a, best, best_payload = x, x, payload
            verified.append((x, t_of(payload)))
        else:
            b, top_failed = x, True
        widths.append(b - a)
        force_bisect = len(widths) >= 3 and widths[-1] > 0.5 * widths[-3]
    return sdp.BisectionResult(best, best_payload, (a, b), steps)


def _default_h_max(system: DelaySystem) -> tuple[float, bool]:
    """Exact constant-delay margin when finite (no sound certificate exceeds it), else 100.

    Returns ``(h_max, is_exact_margin)``.
    """
    try:
        from .spectrum import exact_delay_margin

        hstar = exact_delay_margin(system)
    except LmicoopError:
        return 100.0, False
    if np.isfinite(hstar) and hstar > 0:
        return float(hstar), True
    return 100.0, False


def _delay_free_stable(system: DelaySystem) -> bool:
    ev = np.linalg.eigvals(system.delay_free_matrix())
    return bool(float(np.max(ev.real)) < 0)


def _require_delay_free_stable(system: DelaySystem) -> None:
    """A search from ``h ~ 0`` needs ``A0 + sum_k A_k`` Hurwitz (stability at ``h = 0``)."""
    ev = np.linalg.eigvals(system.delay_free_matrix())
    a = float(np.max(ev.real))
    if not a < 0:
        raise AssumptionError(
            f"{system.name}: the delay-free system A0 + sum_k A_k is not Hurwitz (spectral "
            f"abscissa {a:.6g}); time-varying delays in [0, h] include tau = 0, so no such "
            "delay range is stable (constant delays: see certify_windows)")


#: ``method=`` of the rigorous frequency sweep (constant delays, :mod:`lmicoop.delay.sweep`)
SWEEP = "frequency-sweep"


def _sweep(system, variation, h_max, h_lo, prog, info):
    """``certify_max_delay(method="frequency-sweep")``: constant delays, ``[0, h]``."""
    from .sweep import certify_max_delay_sweep

    if variation != "constant":
        raise InputValueError(f"method {SWEEP!r} certifies constant delays only (got "
                              f"variation={variation!r}); time-varying delays need an LK "
                              "method ('jensen', 'wirtinger', 'bessel-legendre' or 'auto')")
    if h_lo is not None:
        raise InputValueError(f"method {SWEEP!r} certifies [0, h] (no h_lo); windows away "
                              "from 0: lmicoop.delay.certify_windows")
    b = certify_max_delay_sweep(system, h_max=h_max, progress=prog)
    return replace(b, info={**b.info, **info})


def _budget(time_budget) -> float:
    return TIME_BUDGET if time_budget is None else check_scalar(
        time_budget, name="time_budget", low=0.0, strict_low=True)


def _method_spec(system, variation, rate, method, order, time_budget, prog, info,
                 decoupling=None):
    """The LK spec; ``method="auto"`` (no order) chooses by estimated cost and says so
    (``info["method_choice"]``, ``info["method"]``, a progress line)."""
    if method == "auto" and order is None:
        spec, choice = choose_spec(system, variation, rate, time_budget=_budget(time_budget),
                                   decoupling=decoupling)
        info["method_choice"] = choice
        info["method"] = choice["chosen"]
        prog(f"method auto -> {choice['chosen']} ({choice['reason']})")
        return spec
    return _spec(variation, rate, method, order)


def _decoupled(system, dec, spec, h_max, h_lo, rtol, max_steps, margin, prog, info):
    """``method="auto"`` chose the exact decoupling: the network's own LMI, certified blockwise
    (:func:`lmicoop.delay.decouple.certify_max_delay_decoupled`, checked in rigorous fast
    mode)."""
    from .decouple import certify_max_delay_decoupled

    out = certify_max_delay_decoupled(
        system, dec.q, decoupling=dec, verify_mode="fast", info=info,
        variation=spec["variation"], rate=spec["rate"], method=spec["method"],
        order=spec["order"], h_max=h_max, h_lo=h_lo, rtol=rtol, max_steps=max_steps,
        margin=margin)
    prog(f"certified h = {out.value} ({dec.N} agents of {dec.q} states decoupled, "
         f"{len(out.steps)} steps)")
    return out


#: the frequency sweep's cost model for ``method="auto"``: boxes of a cover (400-650
#: measured on the bench networks) x seconds per box per state^3 (heterogeneous N = 50, 200
#: states, 645 boxes: 51 s at load ~5); auto refuses the sweep above ``SWEEP_REFUSE`` x the
#: time budget and above ``SWEEP_MIN_S`` seconds (heterogeneous N = 100, 400 states:
#: estimated 384 s, killed at 150 s)
SWEEP_BOXES = 600
C_SWEEP_BOX = 1.0e-8
SWEEP_REFUSE = 3.0
SWEEP_MIN_S = 60.0

#: an automatic choice over the budget (time-varying delays) runs, stopping at the budget,
#: only when the budget affords this many estimated solves; else it refuses
MIN_SOLVES = 3


def _refuse_over_budget(system, choice: dict, budget: float) -> None:
    """``method="auto"`` on time-varying delays when even the cheapest LK solve exceeds the
    budget: a one-line refusal naming the options instead of an hour-long run."""
    est = min(choice["candidates"], key=lambda c: c["solve_s"])
    raise SolverError(
        f"{system.name}: no LK method for time-varying delays fits the time budget "
        f"({budget:g} s): the cheapest ({est['method']}, {est['parts']} part(s), LMI order "
        f"{est['largest_lmi']}) needs ~{est['solve_s']:.3g} s per solve (estimate; "
        f"{MIN_SOLVES} solves must fit); options: "
        f"method='{est['method'].split()[0]}' to run it anyway, a larger time_budget=, "
        "certify_max_delay_structured (agent-block-diagonal, conservative), or "
        "variation='constant' (the frequency sweep)")


#: the search keywords of :func:`certify_max_delay` that the network variants
#: (:func:`~lmicoop.delay.structured.certify_max_delay_structured`,
#: :func:`~lmicoop.delay.decouple.certify_max_delay_decoupled`) take as ``**search``: name ->
#: default (the values are validated where they are used, as in :func:`certify_max_delay`)
_SEARCH_OPTIONS = {
    "variation": Option("constant"), "rate": Option(None), "method": Option("auto"),
    "order": Option(None), "h_max": Option(None), "h_lo": Option(None), "rtol": Option(1e-3),
    "max_steps": Option(40), "margin": Option(None),
}


def _search_options(search: dict, *, where: str, **defaults) -> tuple:
    """The search keywords ``search`` of a network variant, in :data:`_SEARCH_OPTIONS` order
    (unknown names rejected; ``defaults`` overrides of the defaults)."""
    spec = {k: Option(defaults[k]) if k in defaults else opt
            for k, opt in _SEARCH_OPTIONS.items()}
    o = parse_options(search, spec, where=where)
    return tuple(o[k] for k in _SEARCH_OPTIONS)


def search_ends(h_max, h_lo, floor: float) -> tuple[float, float, bool]:
    """Validated ends ``(h_max, h_lo, h_lo_given)`` of a delay search above ``floor``
    (``h_min`` for time-varying delays, else 0); ``h_lo`` defaults to just above the floor."""
    h_max = check_scalar(h_max, name="h_max", low=0.0, strict_low=True)
    if h_max <= floor:
        raise InputValueError(f"h_max = {h_max} must exceed h_min = {floor}")
    explicit_lo = h_lo is not None
    if h_lo is None:
        h_lo = max(1e-3 * h_max, floor + 1e-3 * (h_max - floor))
    h_lo = check_scalar(h_lo, name="h_lo", low=0.0, strict_low=True)
    if not floor < h_lo < h_max:
        raise InputValueError(f"need h_min < h_lo < h_max, got h_lo = {h_lo}, h_max = {h_max}")
    return h_max, h_lo, explicit_lo


def certify_delay(
    system: DelaySystem,
    h: float,
    *,
    variation: str = "constant",
    rate: float | None = None,
    method: str = "auto",
    order: int | None = None,
    margin: float | None = None,
    **unknown,
) -> DelayBound:
    """Certify one delay scale ``h`` (no bisection).

    Returns a :class:`DelayBound` whose ``value`` is ``h`` when the LMI at
    ``h`` is feasible and passes the rigorous check, else ``None``; a
    certified point carries its verified certificate (kind ``"delay-at-h"``).
    """
    check_options(unknown, ("progress",), where="certify_delay")
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    info: dict = {}
    prog = Progress(f"certify_delay({system.name})", unknown.get("progress"))
    spec = _method_spec(system, variation, rate, method, order, None, prog, info)
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    m = _margin_for(system, margin)
    t0 = time.perf_counter()
    log: list = []
    verdict, point = _test_point(lambda: _program_for(system, h, spec), m, log, h, "h")
    bis = sdp.BisectionResult(h if verdict else None, point if verdict else None, (h, h), [])
    return _make_bound("h", h if verdict else None, bis, log, spec, m, t0, system,
                       kind="delay-at-h", search={"h": h}, info=info)


def certify_max_delay(
    system: DelaySystem,
    *,
    variation: str = "constant",
    rate: float | None = None,
    method: str = "auto",
    order: int | None = None,
    h_max: float | None = None,
    h_lo: float | None = None,
    rtol: float = 1e-3,
    max_steps: int = 40,
    margin: float | None = None,
    time_budget: float | None = None,
    progress: bool | None = None,
    lift: bool = True,
    solver: str = "auto",
    **unknown,
) -> DelayBound:
    """Largest verified delay scale ``h`` of a Lyapunov–Krasovskii LMI.

    A bisection that starts high (:func:`_search`) over ``h in [h_lo, h_max]``; at each
    point the LMI is solved maximising a common margin, and the point counts as
    verified only if the solver status is optimal, the margin reached is at
    least ``10 * margin`` and :func:`_check_point` (exact rationals, no solver)
    proves every LMI with ``margin``.  Any other outcome is "not verified": the bound
    moves down, never up, and the reported value is the largest verified point
    (below the bracket's top).

    Parameters
    ----------
    system : DelaySystem
    variation : {"constant", "rate", "fast"}
        Constant delays ``tau_k = r_k h`` (the certificate is for that ``h``),
        or time-varying delays ``tau_k(t) in [r_k h_min, r_k h]`` with
        ``tau_k' <= rate`` (``"rate"``) or no rate bound (``"fast"``).
    rate : float, optional
        The rate bound ``d`` (``variation="rate"`` only).
    method : {"auto", "jensen", "wirtinger", "bessel-legendre", "frequency-sweep"}
        ``"auto"`` (without ``order``): the tightest method whose estimated search fits
        ``time_budget`` (:func:`lmicoop.delay.cost.choose_spec`; constant delays:
        Bessel–Legendre N=2, Wirtinger, Jensen; time-varying: Wirtinger + RCC, Jensen +
        RCC), each also on the exact agent decoupling when the system has one
        (:func:`lmicoop.delay.decouple.detect_decoupling`; the cheaper path is taken, kind
        ``delay-decoupled-max-h``); constant delays (delay-free system Hurwitz, no
        ``h_lo``) without decoupling where Bessel–Legendre N=2 does not fit: the frequency
        sweep (when nothing fits and the sweep is estimated above :data:`SWEEP_REFUSE` x
        the budget and :data:`SWEEP_MIN_S`, a one-line :class:`~lmicoop.errors.SolverError`
        naming the options).
        Time-varying delays where nothing fits: the cheapest method, no solve started
        after ``time_budget`` (``info["stopped"]``), or a one-line
        :class:`~lmicoop.errors.SolverError` naming the options when the budget does not
        afford :data:`MIN_SOLVES` estimated solves.  The choice and its reason are in
        ``info["method_choice"]``, ``info["method"]`` and a progress line.  ``"auto"`` with
        ``order``:
        Bessel–Legendre of that order (constant delays).  ``"frequency-sweep"``: constant
        delays only, :func:`lmicoop.delay.sweep.certify_max_delay_sweep` (a
        :class:`~lmicoop.delay.sweep.SweepBound`, kind ``delay-sweep-max-h``: stable for
        every constant ``h`` in ``[0, value]``).
    order : int, optional
        Bessel–Legendre order ``N`` (default 2).
    h_max : float, optional
        Upper end of the search; default: the exact constant-delay margin
        (:func:`lmicoop.delay.spectrum.exact_delay_margin`) when
        finite, else 100.  When the delay-free system is unstable (constant delays, no
        ``h_lo``), the first stability window (of ``stability_windows`` up to ``h_max``, or
        the default horizon of :func:`lmicoop.delay.windows.certify_windows`) is certified
        instead: ``info["window"]``; every window: :func:`certify_windows`.
    h_lo : float, optional
        Lower end (tested first); default ``1e-3 h_max`` (above ``h_min`` for
        time-varying delays).
    rtol : float
        Relative width of the final bracket.
    margin : float, optional
        Check margin; default ``1e-9 * system.scale``.
    time_budget : float, optional
        Seconds the automatic method choice aims at (default
        :data:`lmicoop.delay.cost.TIME_BUDGET`).
    progress : bool, optional
        A line per step with the elapsed time on stderr (default on; ``False``,
        ``lmicoop --quiet`` or ``LMICOOP_QUIET=1`` silence it; a
        :class:`lmicoop.progress.Progress` prints through the caller's).
    lift : bool
        For programs affine in a power of ``h`` (the Jensen-based methods, constant delays
        and Jensen + RCC): lift every solver point to the largest ``h`` its decision
        matrices satisfy (a generalized eigenvalue problem), re-check it there, and place
        the next probe by a Newton step on the solver's margin
        (:mod:`lmicoop.delay.gevp`; measured 5-9 solves instead of 8-15).  ``False``: the
        plain bracketing search.  Either way only re-checked points are reported.
    solver : {"auto", "clarabel", "ipm"}
        What proposes the points: ``"clarabel"`` (cvxpy; Clarabel, then SCS), ``"ipm"``
        (:mod:`lmicoop.delay.ipm`: CVXOPT's interior-point method with a KKT solver that
        forms the normal equations from the LMIs' Kronecker structure; measured 8.5-10x
        faster than Clarabel on one solve of the 72-row Jensen LMI of a dense 12-state
        5-delay system, 6-15x on its whole search; optional extra ``lmicoop[ipm]``) or
        ``"auto"``: ``"ipm"`` from :data:`lmicoop.delay.solve.AUTO_IPM_ROWS` rows of the
        largest LMI on, or where only its memory fits
        (:func:`lmicoop.delay.solve.choose_solver`).  The choice is printed as a progress
        line and, unless it is the default's Clarabel, kept in ``info["solver_choice"]``;
        each step's ``solver`` is in ``steps``.  Either way the rigorous check decides
        every point.

    Returns
    -------
    DelayBound

    Notes
    -----
    Bisection presumes the certifiable set is an interval starting at
    ``h_lo``; a constant-delay certificate at ``h`` speaks of that ``h`` only
    (stability can be lost and regained as ``h`` grows, see
    :func:`lmicoop.delay.spectrum.stability_windows`).

    References
    ----------
    Seuret & Gouaisbaut, Automatica 49 (2013) and SCL 81 (2015); Park, Ko & Jeong,
    Automatica 47 (2011); Fridman & Shaked, IEEE TAC 47 (2002).

    Examples
    --------
    >>> from lmicoop.delay.systems import DelaySystem
    >>> sys = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    >>> b = certify_max_delay(sys, method="jensen", h_max=5.0)
    >>> round(b.value, 2)
    4.47
    """
    check_options(unknown, (), where="certify_max_delay")
    check_solver(solver)
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    t0 = time.perf_counter()
    prog = Progress(f"certify_max_delay({system.name})", progress)
    info: dict = {}
    if method == SWEEP:
        return _sweep(system, variation, h_max, h_lo, prog, info)
    auto = method == "auto" and order is None
    dec = None
    if auto:
        from .decouple import detect_decoupling

        dec = detect_decoupling(system)
    spec = _method_spec(system, variation, rate, method, order, time_budget, prog, info,
                        decoupling=dec)
    over = auto and info["method_choice"]["reason"].startswith("no method fits")
    # constant delays, one monolithic LMI: when Bessel-Legendre N=2 does not fit, the
    # frequency sweep (0.999 x exact by construction) beats the Wirtinger / Jensen bound
    weak = (auto and not over and info["method_choice"]["path"] == "monolithic"
            and spec["method"] != "bessel-legendre")
    sweep_s = SWEEP_BOXES * C_SWEEP_BOX * system.n**3
    sweep_over = sweep_s > max(SWEEP_REFUSE * _budget(time_budget), SWEEP_MIN_S)
    if weak and sweep_over:
        weak = False  # the sweep would cost more than the LK method that fits: keep that
    if ((over or weak) and spec["variation"] == "constant" and h_lo is None
            and _delay_free_stable(system)):
        if sweep_over:
            raise SolverError(
                f"{system.name}: no LK method fits the time budget ({_budget(time_budget):g} "
                f"s) and the frequency sweep on {system.n} states is estimated at "
                f"~{sweep_s:.3g} s; options: method='frequency-sweep' to run it anyway, "
                "method='jensen', a larger time_budget=, certify_max_delay_structured "
                "(agent-block-diagonal, conservative)")
        why = "no LK method fits the budget" if over else (
            f"only {info['method_choice']['chosen']} fits the budget (Bessel-Legendre N=2 "
            "does not)")
        info["method_choice"] = {**info["method_choice"], "chosen": SWEEP, "reason": (
            f"{why}; constant delays: the frequency sweep "
            "(lmicoop.delay.sweep, one n x n factorisation per box, 0.999 x exact)")}
        info["method"] = SWEEP
        prog(f"method auto -> {SWEEP} ({why})")
        return _sweep(system, variation, h_max, h_lo, prog, info)
    budget = _budget(time_budget)
    if over and spec["variation"] != "constant" and min(
            c["solve_s"] for c in info["method_choice"]["candidates"]) > budget / MIN_SOLVES:
        _refuse_over_budget(system, info["method_choice"], budget)
    if auto and info["method_choice"]["path"] == "decoupled" and (
            h_lo is not None or _delay_free_stable(system)
            or (spec["variation"] != "constant" and system.h_min > 0)):
        return _decoupled(system, dec, spec, h_max, h_lo, rtol, max_steps, margin, prog, info)
    rtol = _check_rtol(rtol)
    m = _margin_for(system, margin)
    floor = system.h_min if spec["variation"] != "constant" else 0.0
    if h_lo is None and floor == 0.0 and not _delay_free_stable(system):
        if spec["variation"] != "constant":
            _require_delay_free_stable(system)
        return _first_window(system, spec, h_max, rtol, max_steps, margin, prog, info)
    exact_top = h_max is None
    if h_max is None:
        h_max, exact_top = _default_h_max(system)
    h_max, h_lo, explicit_lo = search_ends(h_max, h_lo, floor)
    log: list = []
    cache = _SolverCache(parametrized=True, solver=solver)
    _solver_choice(_program_for(system, h_lo, spec), solver, prog, info)
    # an automatic choice over the budget (time-varying delays): no solve starts after it
    deadline = t0 + budget if over else None
    skipped: list = []

    def test(h):
        if deadline is not None and time.perf_counter() > deadline:
            skipped.append(h)
            return None, None
        out = _test_point(lambda: _program_for(system, h, spec), m, log, h, "h", cache)
        _report(prog, log[-1], h)
        return out

    lifted = bool(lift) and affine_power(_program_for(system, h_lo, spec)) is not None
    if lifted:
        lift_fn = make_lift(lambda h: _program_for(system, h, spec), m, h_max, log,
                            report=lambda e, h: _report(prog, e, h))
        bis = lift_search(test, lift_fn, h_lo, h_max, rtol=rtol, max_steps=max_steps,
                          test_hi=not exact_top)
    else:
        bis = _search(test, h_lo, h_max, rtol=rtol, max_steps=max_steps, test_hi=not exact_top)
    search = {"h_lo": h_lo, "h_max": h_max, "h_lo_given": explicit_lo, "rtol": rtol,
              "max_steps": max_steps, "h_max_is_exact_margin": exact_top,
              "search": "lift" if lifted else "bracket"}
    if skipped:
        info["stopped"] = (f"time budget {budget:g} s reached: {len(skipped)} point(s) not "
                           "tried; the value is the largest point verified before (the "
                           "bracket's top is not a failed point)")
        prog(info["stopped"])
    out = _make_bound("h", bis.best, bis, log, spec, m, t0, system, search=search, info=info)
    prog(f"certified h = {out.value} ({len(log)} points)")
    return out


def _solver_choice(program, solver: str, prog, info: dict) -> None:
    """Print which backend proposes the points; record it (``info["solver_choice"]``)
    unless it is the default's Clarabel (results and certificates as before there)."""
    parts = program.parts or [(None, program)]
    chosen = [choose_solver(part, solver) for _idx, part in parts]
    names = "+".join(sorted({c for c, _why in chosen}))
    big = max(range(len(parts)), key=lambda i: max(lmi.size for lmi in parts[i][1].lmis))
    if solver != "auto" or names != "clarabel":
        info["solver_choice"] = {"given": solver, "chosen": names, "reason": chosen[big][1]}
    prog(f"solver {solver} -> {names} ({chosen[big][1]})")


def _report(prog, entry: dict, x: float, what: str = "h") -> None:
    t = entry.get("t")
    verdict = {True: "verified", False: "infeasible", None: "not verified"}[entry["verdict"]]
    if entry.get("status") == "lifted":
        verdict += f" (lifted from {entry['lifted_from']:.6g})"
    prog(f"step {what} = {x:.6g}: {verdict} (t = {'-' if t is None else f'{t:.3g}'}, "
         f"{entry['time_s']:.1f} s)")


def _first_window(system, spec, h_max, rtol, max_steps, margin, prog, info) -> DelayBound:
    """The delay-free system is unstable: certify the first stability window's upper end."""
    from .spectrum import stability_windows
    from .windows import certify_window, default_horizon

    horizon = default_horizon(system) if h_max is None else check_scalar(
        h_max, name="h_max", low=0.0, strict_low=True)
    wins = stability_windows(system, horizon)
    if not wins:
        raise AssumptionError(
            f"{system.name}: the delay-free system A0 + sum_k A_k is not Hurwitz and no "
            f"stability window was found for h <= {horizon:.6g}; nothing to certify")
    a, b = wins[0]
    prog(f"the delay-free system is unstable; certifying the first stability window "
         f"({a:.6g}, {b:.6g}) of {len(wins)} (all: certify_windows)")
    w = certify_window(system, a, b, spec=spec, rtol=rtol, margin=margin, progress=prog,
                       info={**info, "windows": [list(x) for x in wins]}, lower=False,
                       max_steps=max_steps)
    if w.upper is not None:
        return w.upper
    m = _margin_for(system, margin)
    bis = sdp.BisectionResult(None, None, (a, a), [])
    return _make_bound("h", None, bis, [], spec, m, time.perf_counter(), system,
                       info={**info, "window": [a, b], "notes": list(w.notes)})


def certify_max_gain(
    builder: Callable[[float], DelaySystem],
    h: float,
    *,
    mu_max: float,
    mu_min: float | None = None,
    variation: str = "constant",
    rate: float | None = None,
    method: str = "auto",
    order: int | None = None,
    rtol: float = 1e-3,
    max_steps: int = 40,
    margin: float | None = None,
    mu_max_is_limit: bool = False,
    **unknown,
) -> DelayBound:
    """Largest verified gain ``mu`` of a family ``mu -> DelaySystem`` at delay scale ``h``.

    Same verification rules and search as :func:`certify_max_delay` over
    ``mu in [mu_min, mu_max]`` (default ``mu_min = 1e-3 mu_max``);
    ``mu_max_is_limit=True`` says ``mu_max`` is known not to be certifiable
    (e.g. the exact gain margin of
    :func:`lmicoop.delay.spectrum.exact_gain_margin`), so it is not
    tried.  Typical use: the low-gain parameter of the Chapter 6/7
    observers, e.g. ``builder = lambda mu: predictor_error_system(corp, G, mu,
    tau1=1.2, tau2=1.2)`` at ``h = 1.2``.  ``method="auto"`` (no ``order``) is chosen by
    estimated cost on ``builder(mu_max)`` as in :func:`certify_max_delay`; the keywords
    ``progress`` and ``time_budget`` work as there.

    Returns
    -------
    DelayBound
        ``parameter="gain"``; ``value`` is the certified ``mu``.
    """
    check_options(unknown, ("progress", "time_budget"), where="certify_max_gain")
    if not callable(builder):
        raise InputValueError("builder must be a callable mu -> DelaySystem")
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    mu_max = check_scalar(mu_max, name="mu_max", low=0.0, strict_low=True)
    prog = Progress("certify_max_gain", unknown.get("progress"))
    info: dict = {}
    if method == "auto" and order is None:  # the cost does not depend on mu: one sample
        try:
            sample = builder(mu_max)
        except LmicoopError:
            raise
        except Exception as exc:
            raise InputValueError(f"builder({mu_max:g}) failed: {type(exc).__name__}: "
                                  f"{exc}") from None
        if not isinstance(sample, DelaySystem):
            raise InputValueError(
                f"builder({mu_max:g}) returned {type(sample).__name__}, not a DelaySystem")
        spec = _method_spec(sample, variation, rate, method, order,
                            unknown.get("time_budget"), prog, info)
    else:
        spec = _spec(variation, rate, method, order)
    if mu_min is None:
        mu_min = 1e-3 * mu_max
    mu_min = check_scalar(mu_min, name="mu_min", low=0.0, strict_low=True)
    if not mu_min < mu_max:
        raise InputValueError(f"need mu_min < mu_max, got [{mu_min}, {mu_max}]")
    rtol = _check_rtol(rtol)
    t0 = time.perf_counter()
    log: list = []
    margins: dict = {}
    systems: dict = {}

    def test(mu):
        try:
            system = builder(mu)
        except LmicoopError:
            raise
        except Exception as exc:  # a user callable: report it in one line
            raise InputValueError(f"builder({mu:g}) failed: {type(exc).__name__}: {exc}") from None
        if not isinstance(system, DelaySystem):
            raise InputValueError(
                f"builder({mu:g}) returned {type(system).__name__}, not a DelaySystem"
            )
        margins[mu] = _margin_for(system, margin)
        systems[mu] = system
        program = _program_for(system, h, spec)
        out = _test_point(lambda: program, margins[mu], log, mu, "gain")
        _report(prog, log[-1], mu, "mu")
        return out

    bis = _search(test, mu_min, mu_max, rtol=rtol, max_steps=max_steps,
                  test_hi=not mu_max_is_limit)
    m = margins.get(bis.best, next(iter(margins.values()), 0.0))
    system = systems.get(bis.best, next(iter(systems.values()), None))
    search = {"h": h, "mu_min": mu_min, "mu_max": mu_max, "rtol": rtol, "max_steps": max_steps,
              "mu_max_is_limit": bool(mu_max_is_limit)}
    out = _make_bound("gain", bis.best, bis, log, spec, m, t0, system, fixed_h=h,
                      search=search, info=info)
    prog(f"certified mu = {out.value} ({len(log)} points)")
    return out
