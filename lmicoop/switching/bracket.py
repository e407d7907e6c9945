"""Two-sided switching results (issue 15): a proved "unstable" beside every proved "stable".

*Dwell time* (:func:`refute_min_dwell`, :func:`refute_max_dwell`, used by
:func:`~lmicoop.switching.dwell.minimum_dwell_time` and
:func:`~lmicoop.switching.dwell.maximum_dwell_time`).  The certified side proves every signal
of a dwell-time class stable; the refuted side is one **admissible periodic signal** of a
slightly larger class whose monodromy matrix ``Phi = prod_j expm(d_j A_{k_j})`` (eqs.
(4.9)-(4.11)) has a Floquet multiplier outside the unit disk, proved by
:func:`~lmicoop.switching.periodic.monodromy_certificate` (kind
``switching-monodromy-unstable``: a Stein inequality ``Phi^T X Phi - r^2 X > 0``,
``z^T X z > 0``, ``r > 1`` on the rigorous ``expm`` enclosure, so ``rho(Phi) >= r > 1``).

* minimum dwell (class "dwell >= tau"): the classes shrink as ``tau`` grows, so a stable
  class at ``certified`` and an unstable signal with every dwell ``>= refuted`` give
  ``refuted <= true <= certified`` for the true minimum dwell time;
* maximum dwell (ranged class "dwell in [min_dwell, T]"): the classes grow with ``T``, so
  ``certified <= true <= refuted``.  Where no signal destabilizes up to the searched ``T``
  and every mode is Hurwitz, the minimum-dwell class "dwell >= min_dwell" (which contains
  every ranged class) is certified if it can be: then *no* ``T`` is destabilizing, proved.

The unstable signal is searched in floating point (it only *chooses*; the certificate
decides): simple cycles of the allowed transitions up to ``max_cycle`` modes, durations on a
grid of the admissible box polished by L-BFGS-B on ``log rho``, the dwell bound moved by
geometric steps from the certified value and refined by bisection.

*Period and gain* (:func:`bracket_period`: a periodic signal with its durations scaled
together; :func:`bracket_switching_gain`: the coupling gain ``mu`` of a family
``mu -> SwitchedSystem`` under a fixed signal).  ``rho(Phi)`` is sampled on a geometric grid
from the nominal value upwards; at the first loss of stability (refined by bisection,
floating point) a monodromy certificate proves stability at ``x_c`` just below and
instability at ``x_r`` just above, so stability is lost in ``[x_c, x_r]``.  Stability is
*proved* at ``x_c`` only: between the nominal value and ``x_c`` the spectral radius is
sampled (an instability window narrower than a sample step could be missed); the summary
says so.  Where ``rho`` is 1 to working precision (marginal modes dominate) neither side
is certified and the scan stops there, saying so.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from ..errors import CertificateError, InputValueError
from ..results import ResultProtocol, TwoSided, two_sided_lines
from ..validation import check_scalar
from .systems import SwitchedSystem, _segments, _spectral_radius
from .topology import PeriodicSignal

__all__ = ["SwitchingBracket", "bracket_period", "bracket_switching_gain", "refute_min_dwell",
           "refute_max_dwell", "REFUTE_STEPS"]

#: relative steps from a certified value (or a float crossing) tried for a refutation
REFUTE_STEPS = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2)
#: relative moves of the dwell bound away from the certified value (then bisection)
_DWELL_MOVES = (1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0)
#: required float excess ``rho - 1`` of a candidate unstable signal, tried in turn
_EXCESS = (1e-6, 1e-5, 1e-4, 1e-3)
#: ``|rho - 1|`` below which a float spectral radius counts as 1 (no certificate either way)
_MARGINAL = 1e-8


# ---------------------------------------------------------------------------
# floating-point search for an unstable admissible periodic signal
# ---------------------------------------------------------------------------

def _rho(system: SwitchedSystem, seq, durs) -> float:
    Phi = np.eye(system.n)
    for k, d in zip(seq, durs):
        Phi = expm(system.floats[k] * float(d)) @ Phi
    return _spectral_radius(Phi)


def _cycles(modes, transitions, max_cycle: int) -> list:
    """Simple cycles of the transition digraph with at most ``max_cycle`` modes (shortest
    first, each starting at its smallest position in ``modes``)."""
    import networkx as nx

    G = nx.DiGraph()
    G.add_nodes_from(range(len(modes)))
    pos = {k: i for i, k in enumerate(modes)}
    G.add_edges_from((pos[a], pos[b]) for a, b in transitions)
    out = []
    for c in nx.simple_cycles(G, length_bound=max_cycle):
        j = c.index(min(c))
        out.append(tuple(modes[i] for i in c[j:] + c[:j]))
    return sorted(set(out), key=lambda c: (len(c), [pos[k] for k in c]))[:24]


def _max_rho(system, seq, lo: float, hi: float, grid: int = 5):
    """Largest ``rho`` over durations in ``[lo, hi]^m`` (grid + L-BFGS-B; floating point)."""
    from scipy.optimize import minimize

    m = len(seq)
    pts = np.linspace(lo, hi, grid)
    if grid ** m <= 729:
        cands = [np.array(p) for p in itertools.product(pts, repeat=m)]
    else:
        rng = np.random.default_rng(0)
        cands = [rng.uniform(lo, hi, m) for _ in range(729)]
    vals = [_rho(system, seq, d) for d in cands]
    order = np.argsort(vals)[::-1][:3]
    best_r, best_d = vals[order[0]], cands[order[0]]
    for i in order:
        res = minimize(lambda d: -math.log(max(_rho(system, seq, d), 1e-300)), cands[i],
                       method="L-BFGS-B", bounds=[(lo, hi)] * m, options={"maxiter": 60})
        d = np.clip(res.x, lo, hi)
        r = _rho(system, seq, d)
        if r > best_r:
            best_r, best_d = r, d
    return best_r, best_d


def _unstable_in(system, cycles, lo, hi, need):
    """First cycle with a signal of durations in ``[lo, hi]`` and ``rho >= need``."""
    for seq in cycles:
        r, d = _max_rho(system, seq, lo, hi)
        if r >= need:
            return seq, tuple(float(x) for x in d), r
    return None


def _certify_unstable(system, seq, durs, verify_mode):
    from .periodic import monodromy_certificate

    pc = monodromy_certificate(system, PeriodicSignal(seq, durs), verify_mode=verify_mode)
    if pc.stable:  # pragma: no cover - the float search asked for rho > 1
        raise CertificateError("the candidate signal is stable")
    return pc


def _refute_dwell(system, modes, transitions, certified, *, box, toward, bound_of,
                  max_cycle, limit, verify_mode):
    """Shared search of :func:`refute_min_dwell` (``toward=-1``) and :func:`refute_max_dwell`
    (``toward=+1``).  ``box(x)``: admissible durations at dwell bound ``x``; ``bound_of(d)``:
    the dwell bound of a signal.  Returns ``(PeriodicCertificate, signal, tried)`` or
    ``(None, None, tried)``."""
    from .topology import DwellTimeClass

    tr = DwellTimeClass(tuple(modes), 1.0, None, transitions).transitions
    cycles = _cycles(tuple(modes), tr, max_cycle)
    tried = []
    if not cycles:
        return None, None, [{"note": "no cycle among the allowed transitions"}]
    for need_ex in _EXCESS:
        need = 1.0 + need_ex
        prev, hit, x = certified, None, certified
        for s in _DWELL_MOVES:
            x = certified * (1 + s) if toward > 0 else certified / (1 + s)
            if toward > 0 and limit is not None and x > limit:
                x = limit
            hit = _unstable_in(system, cycles, *box(x), need)
            tried.append({"bound": x, "excess": need_ex, "unstable_found": hit is not None})
            if hit is not None or (toward > 0 and limit is not None and x >= limit):
                break
            prev = x
        if hit is None:
            return None, None, tried
        for _ in range(14):  # bisection between the last miss `prev` and the hit `x`
            mid = math.sqrt(prev * x)
            h2 = _unstable_in(system, cycles, *box(mid), need)
            if h2 is not None:
                x, hit = mid, h2
            else:
                prev = mid
        seq, durs, r = hit
        try:
            pc = _certify_unstable(system, seq, durs, verify_mode)
        except CertificateError as exc:
            tried.append({"bound": bound_of(durs), "certified": False, "reason": str(exc)[:200]})
            continue
        tried.append({"bound": bound_of(durs), "certified": True, "rho": r})
        return pc, PeriodicSignal(seq, durs), tried
    return None, None, tried


def refute_min_dwell(system: SwitchedSystem, modes, certified: float, *, transitions=None,
                     max_cycle: int = 2, spread: float = 2.0, verify_mode: str = "exact"):
    """An unstable periodic signal whose every dwell is as close to ``certified`` as found.

    Parameters
    ----------
    system : SwitchedSystem
    modes : sequence
    certified : float
        The certified minimum dwell time (every signal with dwell ``>= certified`` is stable).
    transitions : sequence of (from, to), optional
        Allowed switches (default: all).
    max_cycle : int
        Longest cycle of modes searched.
    spread : float
        Durations are searched in ``[tau, spread tau]`` at dwell bound ``tau``.
    verify_mode : {"exact", "fast", "auto"}

    Returns
    -------
    tuple
        ``(PeriodicCertificate or None, PeriodicSignal or None, tried)``; the refuted value is
        ``min(signal.durations)`` (``<= certified``).
    """
    certified = check_scalar(certified, name="certified", low=0.0, strict_low=True)
    spread = check_scalar(spread, name="spread", low=1.0, strict_low=True)
    return _refute_dwell(system, modes, transitions, certified,
                         box=lambda x: (x, spread * x), toward=-1, bound_of=min,
                         max_cycle=max_cycle, limit=None,
                         verify_mode=verify_mode)


def refute_max_dwell(system: SwitchedSystem, modes, min_dwell: float, certified: float, *,
                     transitions=None, hi: float | None = None, max_cycle: int = 2,
                     verify_mode: str = "exact"):
    """An unstable periodic signal with dwells in ``[min_dwell, T]``, ``T`` as small as found
    above ``certified`` (the certified maximum dwell), searched up to ``hi`` (default
    ``3 certified``).  Returns ``(PeriodicCertificate or None, PeriodicSignal or None,
    tried)``; the refuted value is ``max(signal.durations)``."""
    min_dwell = check_scalar(min_dwell, name="min_dwell", low=0.0, strict_low=True)
    certified = check_scalar(certified, name="certified", low=min_dwell)
    hi = 3.0 * certified if hi is None else check_scalar(hi, name="hi", low=certified)
    return _refute_dwell(system, modes, transitions, certified,
                         box=lambda x: (min_dwell, x), toward=+1, bound_of=max,
                         max_cycle=max_cycle, limit=hi,
                         verify_mode=verify_mode)


# ---------------------------------------------------------------------------
# two-sided summaries
# ---------------------------------------------------------------------------

def _r_of(pc) -> float | None:
    """The proved bound ``r`` of a monodromy certificate (``rho(Phi) >= r`` or ``<= r``)."""
    from ..verification.numbers import parse_number

    r = pc.claims[0].values.get("r") if pc.claims else None
    return None if r is None else float(parse_number(r))


def signal_text(signal: PeriodicSignal, pc) -> str:
    """``kind: periodic signal (mode for d, ...), rho(Phi) >= r`` of an instability proof."""
    segs = ", ".join(f"{k} for {d:.6g}" for k, d in zip(signal.sequence, signal.durations))
    r = _r_of(pc)
    rr = "" if r is None else f", rho(Phi) >= r = {r:.8g}"
    return f"{pc.certificate.kind}: periodic signal ({segs}){rr}"


# ---------------------------------------------------------------------------
# period bracket
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SwitchingBracket(TwoSided, ResultProtocol):
    """``certified <= true <= refuted`` for the period or the gain of periodic switching.

    Attributes
    ----------
    parameter : {"period", "gain"}
    certified : float
        Value ``x_c`` at which stability is proved (kind ``switching-monodromy-stable``).
    refuted : float or None
        Value ``x_r`` at which instability is proved (kind ``switching-monodromy-unstable``),
        None when ``rho < 1`` at every sampled value up to the searched maximum.
    nominal : float
        The starting value (the given signal's period, or the given gain).
    lower, upper : PeriodicCertificate
    estimate : float or None
        Floating-point crossing ``rho = 1`` (not a proof).
    samples : int
        Values sampled between the nominal one and the crossing (floating point).
    """

    parameter: str
    certified: float
    refuted: float | None
    nominal: float
    lower: object
    upper: object | None
    estimate: float | None
    samples: int = 0
    note: str = ""
    time_s: float = 0.0
    system_name: str = ""
    signal: PeriodicSignal | None = None
    attempts: tuple = ()
    info: dict = field(default_factory=dict)

    _SUMMARY = (("certified (stable)", "certified"), ("refuted (unstable)", "refuted"),
                ("gap", "gap"), ("float crossing", "estimate"))

    def summary(self) -> str:
        up = None
        if self.upper is not None:
            r = _r_of(self.upper)
            up = (f"{self.refutation.kind}: rho(Phi) >= {r:.8g}" if r is not None
                  else self.refutation.kind)
        p = "T" if self.parameter == "period" else "mu"
        lines = two_sided_lines(
            f"SwitchingBracket ({self.system_name}; nominal {p} = {self.nominal:.6g})",
            p, self.certified, self.refuted, self.certificate.kind, up, self.note)
        if self.estimate is not None:
            lines.append(f"  float crossing        {p} = {self.estimate:.10g} (floating "
                         "point, not a proof)")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        d = super().to_dict()
        d.update({"parameter": self.parameter, "nominal": self.nominal, "note": self.note,
                  "samples": self.samples,
                  "refutation": None if self.refutation is None else {
                      "kind": self.refutation.kind,
                      "sha256": self.refutation.to_dict()["sha256"]}})
        return d


def _scan(family, x0: float, x_max: float, samples: int, steps, verify_mode: str, *,
          parameter: str, name: str, signal) -> SwitchingBracket:
    """Scan ``rho`` of ``family(x) -> (system, signal)`` from ``x0`` to ``x_max`` and certify
    both sides of the first crossing (see the module docstring)."""
    from .periodic import monodromy_certificate

    t0 = time.perf_counter()
    p = "T" if parameter == "period" else "mu"

    def rho(x):
        sy, sg = family(x)
        return _rho(sy, sg.sequence, sg.durations)

    r0 = rho(x0)
    if not r0 < 1 - _MARGINAL:
        raise CertificateError(f"{name}: not stable at the nominal {p} = {x0:g} (rho = "
                               f"{r0:.10g}); nothing to bracket")
    prev, cross, marginal, n_s = x0, None, None, 0
    for x in np.geomspace(x0, x_max, samples)[1:]:
        n_s += 1
        r = rho(x)
        if r > 1 + _MARGINAL:
            cross = x
            break
        if r > 1 - _MARGINAL:
            marginal = x
            break
        prev = x

    def cert(x):
        return monodromy_certificate(*family(x), verify_mode=verify_mode)

    common = {"parameter": parameter, "nominal": x0, "samples": n_s, "system_name": name,
              "signal": signal}
    if cross is None:
        note = (f"rho(Phi) < 1 at all {n_s} sampled values up to {p} = {x_max:g} (floating "
                "point; not a proof between samples): nothing refuted")
        if marginal is not None:
            note = (f"from {p} = {marginal:.6g} on rho(Phi) is 1 to working precision "
                    f"(|rho - 1| < {_MARGINAL:g}: marginal modes, e.g. the leader's, dominate), "
                    f"so neither side can be certified there; rho(Phi) < 1 at the {n_s - 1} "
                    "samples below (floating point): nothing refuted")
        return SwitchingBracket(certified=prev, refuted=None, lower=cert(prev), upper=None,
                                estimate=None, note=note, time_s=time.perf_counter() - t0,
                                **common)
    a, b = prev, cross
    for _ in range(80):
        m = 0.5 * (a + b)
        if rho(m) < 1:
            a = m
        else:
            b = m
        if b - a <= 1e-15 * b:
            break
    xstar = 0.5 * (a + b)
    tried = []
    for d in steps:
        try:
            lower, upper = cert(xstar * (1 - d)), cert(xstar * (1 + d))
        except CertificateError as exc:
            tried.append({"d": d, "certified": False, "reason": str(exc)[:200]})
            continue
        if not lower.stable or upper.stable:  # pragma: no cover - float sides agree
            tried.append({"d": d, "certified": False, "reason": "sides disagree"})
            continue
        tried.append({"d": d, "certified": True})
        return SwitchingBracket(
            certified=xstar * (1 - d), refuted=xstar * (1 + d), lower=lower, upper=upper,
            estimate=xstar, attempts=tuple(tried), time_s=time.perf_counter() - t0,
            note=(f"stability proved at {p}_c; between the nominal {p} and {p}_c rho(Phi) < 1 "
                  f"at {n_s} geometric samples (floating point)"), **common)
    raise CertificateError(f"{name}: the crossing at {p} = {xstar:.10g} could not be "
                           f"certified on both sides (d in {list(steps)})")


def _samples(samples) -> int:
    return int(check_scalar(samples, name="samples", low=2))


def bracket_period(system: SwitchedSystem, signal: PeriodicSignal, *,
                   period_max: float | None = None, samples: int = 400,
                   steps=REFUTE_STEPS, verify_mode: str = "exact") -> SwitchingBracket:
    """Both sides of the largest period (durations scaled together) keeping ``signal`` stable.

    Parameters
    ----------
    system : SwitchedSystem
    signal : PeriodicSignal
        Stable nominal signal (``rho(Phi) < 1``, eqs. (4.9)-(4.11)); its durations are scaled
        by ``T / T_0``.
    period_max : float, optional
        Largest period searched (default ``10 T_0``).
    samples : int
        Geometric samples of ``rho`` between ``T_0`` and ``period_max`` (floating point).
    steps : sequence of float
        Relative distances ``d`` of ``T_c = T* (1 - d)`` and ``T_r = T* (1 + d)`` from the
        float crossing ``T*``, tried in turn until both certificates verify.
    verify_mode : {"exact", "fast", "auto"}

    Returns
    -------
    SwitchingBracket
        ``parameter="period"``.

    Raises
    ------
    CertificateError
        The nominal signal is not stable, or no pair of certificates verifies.
    """
    if not isinstance(system, SwitchedSystem):
        raise InputValueError(f"expected a SwitchedSystem, got {type(system).__name__}")
    segs = _segments(signal)
    system.require(k for k, _ in segs)
    T0 = signal.period
    period_max = 10.0 * T0 if period_max is None else check_scalar(
        period_max, name="period_max", low=T0, strict_low=True)

    def family(T):
        return system, PeriodicSignal(signal.sequence,
                                      tuple(d * T / T0 for d in signal.durations))

    return _scan(family, T0, period_max, _samples(samples), steps, verify_mode,
                 parameter="period", name=system.description, signal=signal)


def bracket_switching_gain(builder, signal: PeriodicSignal, mu: float, *, mu_max: float,
                           samples: int = 400, steps=REFUTE_STEPS,
                           verify_mode: str = "exact") -> SwitchingBracket:
    """Both sides of the largest coupling gain keeping periodic switching stable.

    ``builder(mu)`` gives the :class:`SwitchedSystem` at gain ``mu`` (e.g.
    ``lambda m: observer_error_system(top, G, m)``, the observer error (4.5)); ``mu`` is the
    nominal (stable) gain, ``mu_max`` the largest one searched.  Otherwise as
    :func:`bracket_period`; returns a :class:`SwitchingBracket` with ``parameter="gain"``.
    """
    if not callable(builder):
        raise InputValueError("builder must be a callable mu -> SwitchedSystem")
    _segments(signal)
    mu = check_scalar(mu, name="mu", low=0.0, strict_low=True)
    mu_max = check_scalar(mu_max, name="mu_max", low=mu, strict_low=True)
    first = builder(mu)
    if not isinstance(first, SwitchedSystem):
        raise InputValueError(f"builder(mu) must give a SwitchedSystem, got "
                              f"{type(first).__name__}")
    return _scan(lambda m: (builder(m), signal), mu, mu_max, _samples(samples), steps,
                 verify_mode, parameter="gain", name=f"{first.description} (gain family)",
                 signal=signal)
