"""Convex synthesis of the observer gains ``G_i`` for a delay range (issue 14).

The observer error (7.4) with the coupling ``Gamma = exp(S theta)`` of
:func:`lmicoop.delay.synthesis.coupled_error_system` is

.. math::

    \\dot x = A_0 x + \\sum_k A_k x(t - \\tau_k(t)), \\qquad
    A_k = A_k^{c} - \\mu \\sum_{(i, 0) \\in k} a_{i0}\\, E_i \\Gamma G_i C_{w_i} E_i^T,

``A_0 = I_N (x) S``, ``A_k^c`` the (Gamma-coupled) inter-agent part of delay group ``k`` and
``E_i`` the ``i``-th agent's block of coordinates. The *descriptor method* (Fridman & Shaked
2002; Fridman, *Introduction to Time-Delay Systems*, 2014, sec. 3.5 and 4.2) adds
``0 = 2 [x^T P_2^T + \\dot x^T P_3^T] (-\\dot x + A_0 x + \\sum_k A_k x(t - \\tau_k))`` to the
derivative of the Lyapunov-Krasovskii functional (the one of :mod:`lmicoop.delay.lk`, Jensen
with the reciprocally convex combination on ``[t - h_k, t - h_{m,k}]``, Park, Ko & Jeong
2011). With ``P_3 = eps P_2`` and ``P_2 = blkdiag(P_{2,1}, ..., P_{2,N})`` (``q x q`` blocks,
one per agent) the only products of unknowns are

.. math::

    P_2^T E_i \\Gamma G_i C_{w_i} E_i^T = E_i\\, (P_{2,i}^T \\Gamma G_i)\\, C_{w_i} E_i^T
    = E_i Y_i C_{w_i} E_i^T,

so with ``Y_i = P_{2,i}^T Gamma G_i`` the condition is an LMI in ``(P, U, Q, R, X, P_2, Y)``
for fixed ``eps``, ``mu``, ``theta`` and delay range, and ``G_i = Gamma^{-1} P_{2,i}^{-T} Y_i``
(``P_2`` is nonsingular: the ``\\dot x`` block of the LMI is ``-eps (P_2 + P_2^T) + ... < 0``).
``eps`` (grid) and ``h`` (bisection) are searched in an outer loop.

The synthesis LMI only *proposes* gains. :func:`synthesize_observer_gains` plugs them into the
error system and certifies that system with the room's analysis
(:func:`~lmicoop.delay.search.certify_max_delay`, or
:func:`~lmicoop.delay.interval.certify_interval` for a range of constant delays away from 0):
the reported bound is that analysis certificate, re-checked without a solver.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
from scipy.linalg import expm

from .. import sdp
from ..errors import InfeasibleError, InputValueError, LmicoopError
from ..model.problems import CORP
from ..results import ResultProtocol
from ..validation import check_scalar
from .systems import DelaySystem, _check_gains, check_variation, observer_error_system

__all__ = ["GainSynthesis", "synthesize_observer_gains"]

#: default grid of the descriptor parameter ``eps`` (``P_3 = eps P_2``)
EPS_GRID = (0.1, 0.3, 1.0, 3.0)

#: the synthesis LMI counts as feasible when its common margin ``t`` exceeds this
T_FEAS = 1e-7


@dataclass(frozen=True)
class _Structure:
    """The error system's data with the measurement gains left out."""

    base: DelaySystem  # (7.4) with G_i = 0 and Gamma applied
    gamma: np.ndarray
    q: int
    N: int
    meas: tuple  # (k, i, mu a_i0, Cw_i): agent i (0-based) measures in delay group k
    agents: tuple  # 0-based agents with a designed gain


def _structure(corp, mu: float, theta: float, delays) -> _Structure:
    from .synthesis import coupled_error_system

    N, q = corp.N, corp.q
    zero = [np.zeros((q, ag.Cw.shape[0])) for ag in corp.agents]
    sys0 = observer_error_system(corp, zero, mu, delays=delays)
    if theta:
        sys0 = coupled_error_system(sys0, corp.S, theta, N)
    adj = corp.graph.adjacency
    meas = []
    for k, links in enumerate(sys0.meta["groups"].values()):
        for (i, j) in links:
            Cw = corp.agents[i - 1].Cw
            if j == 0 and np.any(Cw):
                meas.append((k, i - 1, float(mu * adj[i, 0]), np.asarray(Cw, float)))
    if not meas:
        raise InputValueError("no follower measures the leader (a_i0 > 0 with C_wi != 0): "
                              "there is no observer gain G_i to design")
    agents = tuple(sorted({m[1] for m in meas}))
    return _Structure(sys0, expm(np.asarray(corp.S, float) * theta), q, N, tuple(meas), agents)


class _SynthesisLMI:
    """The descriptor Jensen + RCC synthesis LMI, compiled once (Parameters ``eps``, ``g^2``).

    Delay ``k`` varies in ``[r_k h_min, r_k h]``; ``g = h - h_min``. ``variation="constant"``
    uses the rate-0 functional (a constant delay has rate 0); ``"rate"`` adds
    ``int_{t - tau_k}^{t - h_{m,k}} x^T Q_{1,k} x``.
    """

    def __init__(self, st: _Structure, h_min: float, variation: str, rate: float | None,
                 gain_bound: float | None, alpha: float = 0.0):
        sys = st.base
        n, q = sys.n, st.q
        rk = [float(r) for r in sys.ratios]
        active = [k for k, r in enumerate(rk) if r > 0]
        hm = {k: rk[k] * h_min for k in active}
        slots: dict = {"x": 0, "xd": 1}

        def slot(key):
            return slots.setdefault(key, len(slots))

        pt_m = {k: ("x" if hm[k] == 0 else ("m", rk[k])) for k in active}
        for k in active:
            if hm[k] > 0:
                slot(pt_m[k])
            slot(("M", rk[k]))
        for k in active:
            slot(("tau", k))
        nb = len(slots)
        eye_n = np.eye(n)

        def E(key):
            M = np.zeros((n, nb * n))
            M[:, slots[key] * n:(slots[key] + 1) * n] = eye_n
            return M

        def quad(Ma, V, Mb=None):
            return Ma.T @ V @ (Ma if Mb is None else Mb)

        self.eps = cp.Parameter(nonneg=True, value=1.0)
        self.g2 = cp.Parameter(nonneg=True, value=1.0)
        t = cp.Variable()
        P = cp.Variable((n, n), symmetric=True)
        syms = [P]
        Ex, Exd = E("x"), E("xd")
        phi = quad(Ex, P, Exd) + quad(Exd, P, Ex)
        pos = [P]
        rcc = []
        coupled_rate = variation == "rate"
        for k in active:
            Em, EM, Et = E(pt_m[k]), E(("M", rk[k])), E(("tau", k))
            Q = cp.Variable((n, n), symmetric=True)
            R2 = cp.Variable((n, n), symmetric=True)
            X = cp.Variable((n, n))
            syms += [Q, R2]
            pos += [Q, R2]
            phi = phi + quad(Em, Q) - quad(EM, Q)
            if coupled_rate or variation == "constant":
                d = 0.0 if variation == "constant" else float(rate)
                Q1 = cp.Variable((n, n), symmetric=True)
                syms.append(Q1)
                pos.append(Q1)
                phi = phi + quad(Em, Q1) - (1.0 - d) * quad(Et, Q1)
            if hm[k] > 0:
                U = cp.Variable((n, n), symmetric=True)
                R1 = cp.Variable((n, n), symmetric=True)
                syms += [U, R1]
                pos += [U, R1]
                phi = phi + quad(Ex, U) - quad(Em, U)
                phi = phi + hm[k] ** 2 * quad(Exd, R1) - quad(Ex - Em, R1)
            phi = phi + rk[k] ** 2 * self.g2 * quad(Exd, R2)
            x1, x2 = Em - Et, Et - EM
            phi = phi - quad(x1, R2) - quad(x2, R2) - quad(x1, X, x2) - quad(x2, X.T, x1)
            rcc.append(cp.bmat([[R2, X], [X.T, R2]]))
        # descriptor term He((E_x + eps E_xd)^T P2^T (A0 E_x + sum_k A_k E_tau_k - E_xd))
        blocks = [cp.Variable((q, q)) for _ in range(st.N)]
        P2 = cp.bmat([[blocks[i] if i == j else np.zeros((q, q)) for j in range(st.N)]
                      for i in range(st.N)])
        Y = {i: cp.Variable((q, m[3].shape[0])) for i in st.agents
             for m in st.meas if m[1] == i}
        # decay rate alpha (constant delays): z = e^{alpha t} x has A0 + alpha I and the
        # delayed matrices e^{alpha r_k h} A_k (Parameters c_k, set with h)
        self.alpha = float(alpha)
        self.ck = {k: cp.Parameter(nonneg=True, value=1.0) for k in active} if alpha else {}
        Z = P2.T @ ((sys.A0 + self.alpha * eye_n) @ Ex - Exd)
        for k in active:
            Zk = P2.T @ (sys.Ad[k] @ E(("tau", k)))
            Z = Z + (self.ck[k] * Zk if alpha else Zk)
        for (k, i, w, Cw) in st.meas:
            Ei = np.zeros((n, q))
            Ei[i * q:(i + 1) * q, :] = np.eye(q)
            Zk = w * (Ei @ Y[i] @ Cw @ Ei.T @ E(("tau", k)))
            Z = Z - (self.ck[k] * Zk if alpha else Zk)
        self.rk = rk
        phi = phi + Ex.T @ Z + Z.T @ Ex + self.eps * (Exd.T @ Z + Z.T @ Exd)
        phi = (phi + phi.T) / 2
        cons = [phi + t * np.eye(nb * n) << 0]
        cons += [V - t * np.eye(V.shape[0]) >> 0 for V in pos]
        cons += [(M + M.T) / 2 - t * np.eye(2 * n) >> 0 for M in rcc]
        cons += [sum(cp.trace(V) for V in syms) <= n * len(syms), t <= 1]
        if gain_bound is not None:
            cons += [cp.norm(Y[i], "fro") <= gain_bound for i in Y]
        self.t, self.blocks, self.Y = t, blocks, Y
        self.prob = cp.Problem(cp.Maximize(t), cons)
        self.st = st
        self.h_min = h_min

    def solve(self, h: float, eps: float):
        """``(t, gains)`` at ``h``, ``eps``: ``t`` the margin (None if not solved)."""
        self.eps.value = float(eps)
        self.g2.value = float(h - self.h_min) ** 2
        for k, c in self.ck.items():
            c.value = math.exp(self.alpha * self.rk[k] * h)
        variables = {"t": self.t, **{f"P2_{i}": b for i, b in enumerate(self.blocks)},
                     **{f"Y_{i}": y for i, y in self.Y.items()}}
        res = sdp.solve_problem(self.prob, variables=variables)
        if res.status != "optimal" or "t" not in res.values:
            return None, None
        t = float(res.values["t"])
        gains = {}
        ginv = np.linalg.inv(self.st.gamma)
        for i in self.Y:
            P2i = np.asarray(res.values[f"P2_{i}"], float)
            Yi = np.asarray(res.values[f"Y_{i}"], float)
            try:
                gains[i] = ginv @ np.linalg.solve(P2i.T, Yi)
            except np.linalg.LinAlgError:
                return None, None
        return t, gains


@dataclass(frozen=True)
class GainSynthesis(ResultProtocol):
    """Observer gains ``G_i`` synthesised for a delay range, with their analysis certificate.

    Attributes
    ----------
    gains : dict
        ``{"mu": mu, "Gamma": Gamma, "G": (G_1, ..., G_N)}`` (the designed gains).
    reference_gains : tuple
        The gains compared with (the thesis's ``G_i``), or ``()``.
    mu, theta, eps : float
        Low gain, phase advance (``Gamma = exp(S theta)``) and descriptor parameter of the
        proposing LMI.
    h_range : tuple
        ``(h_min, h_max)`` asked for.
    synthesis_h : float
        Largest ``h`` at which the synthesis LMI was feasible (a proposal, not a proof).
    certified_h : float or None
        The analysis certificate of the designed error system (time-varying: every delay
        in ``[h_min, certified_h]``; constant from 0: the bound at that ``h``; constant with
        ``h_min > 0``: ``h_max`` when every constant delay of the range is certified).
    reference_certified_h : float or None
        The same analysis on the reference gains (same ``mu``, ``theta``).
    exact_margin, reference_exact_margin : float
        End of the exact constant-delay stability window holding ``h_min`` (from 0: the
        exact delay margin; spectral, floating point) of both error systems.
    bound, reference_bound
        The certificates' results (``DelayBound`` or ``IntervalStability``).
    system : DelaySystem
        The designed error system the certificate speaks of.

    Notes
    -----
    :meth:`summary` shows the reference gains' certified bound and exact margin in its
    ``thesis`` column.
    """

    _SUMMARY = (("mu", "mu"), ("theta", "theta"), ("eps (descriptor)", "eps"),
                ("variation", "variation"), ("synthesis LMI h", "synthesis_h"),
                ("certified h (designed G)", "certified_h"),
                ("certified h (reference G)", "reference_certified_h"),
                ("exact margin (designed G)", "exact_margin"),
                ("exact margin (reference G)", "reference_exact_margin"),
                ("designed G certify more", "improves"))

    gains: dict
    reference_gains: tuple
    mu: float
    theta: float
    eps: float
    variation: str
    h_range: tuple
    synthesis_h: float
    certified_h: float | None
    reference_certified_h: float | None
    exact_margin: float
    reference_exact_margin: float
    bound: object
    reference_bound: object
    system: DelaySystem
    time_s: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def certificate(self):
        """The analysis certificate of the designed error system."""
        return None if self.bound is None else self.bound.certificate

    @property
    def improves(self) -> bool | None:
        """Whether the designed gains certify a larger ``h`` than the reference gains (None
        when either side has no certified bound)."""
        if self.certified_h is None or self.reference_certified_h is None:
            return None
        return self.certified_h > self.reference_certified_h

    def thesis_values(self) -> dict:
        return {"certified_h": self.reference_certified_h,
                "exact_margin": self.reference_exact_margin}


def _largest_feasible(lmi: _SynthesisLMI, eps: float, lo: float, hi: float, rtol: float,
                      log: list):
    """Bisection on ``h`` in ``(lo, hi]`` for the synthesis LMI at ``eps``."""
    best = None

    def probe(h):
        t, g = lmi.solve(h, eps)
        ok = t is not None and t > T_FEAS
        log.append({"eps": eps, "h": h, "t": t, "feasible": ok})
        return ok, g

    ok, g = probe(hi)
    if ok:
        return hi, g
    ok, g = probe(lo)
    if not ok:
        return None, None
    best = (lo, g)
    a, b = lo, hi
    while b - a > rtol * b:
        m = 0.5 * (a + b)
        ok, g = probe(m)
        if ok:
            a, best = m, (m, g)
        else:
            b = m
    return best


def _certify(system: DelaySystem, variation, rate, method, h_min, h_max, h_lo, rtol, exact,
             alpha):
    """The analysis certificate of an error system (the proposal's ``h`` tried first)."""
    from .decay import certify_max_delay_at_rate
    from .interval import certify_interval
    from .search import certify_max_delay

    if variation == "constant" and h_min > 0:
        return certify_interval(system, h_min, h_max, decay=alpha)
    top = exact * (1 - 1e-6) if math.isfinite(exact) else 3.0 * h_max
    if alpha:
        order = 2 if method == "bessel-legendre" else None
        return certify_max_delay_at_rate(system, alpha, h_max=top, method=method, order=order,
                                         rtol=max(rtol, 1e-2), progress=False)
    kw = {"variation": variation, "method": method, "rtol": rtol, "progress": False}
    if variation == "rate":
        kw["rate"] = rate
    if variation != "constant":
        system = DelaySystem(system.A0, system.Ad, ratios=system.ratios, h_min=h_min,
                             name=system.name, meta=system.meta)
    lo = None if h_lo is None else min(h_lo, 0.999 * top)
    if lo is not None and lo <= h_min:
        lo = None
    return certify_max_delay(system, h_max=top, h_lo=lo, **kw)


def synthesize_observer_gains(corp, mu: float, h_range, *, theta: float = 0.0,
                              delays="common", variation: str = "fast",
                              rate: float | None = None, eps=EPS_GRID,
                              reference_gains=None, method: str | None = None,
                              rtol: float = 2e-3, gain_bound: float | None = None,
                              decay: float = 0.0, compare: bool = True) -> GainSynthesis:
    """Design the leader-measurement gains ``G_i`` of the observer (7.3) for a delay range.

    The descriptor synthesis LMI (module docstring) is solved on a grid of ``eps`` with a
    bisection on ``h``; the gains of the largest feasible ``h`` are plugged into the error
    system (7.4) (with ``Gamma = exp(S theta)``), which is then certified by analysis.

    Parameters
    ----------
    corp : CORP
        Leader, agents (their ``C_wi``) and digraph.
    mu : float
        Low gain of (7.3) (fixed; ``G_i`` absorbs any scaling).
    h_range : float or (float, float)
        ``h`` (from 0) or ``(h_min, h_max)``: the synthesis searches ``h`` in
        ``(h_min, h_max]``.
    theta : float, default 0
        Phase advance of the coupling (e.g. :func:`~lmicoop.delay.synthesis.
        design_delay_observer`'s choice).
    delays : str or mapping, default "common"
        Delay groups, as in :func:`~lmicoop.delay.systems.observer_error_system`.
    variation : {"constant", "rate", "fast"}, default "fast"
    rate : float, optional
        Rate bound ``d < 1`` (``variation="rate"``).
    eps : sequence of float
        Descriptor parameters tried (``P_3 = eps P_2``).
    reference_gains : sequence, optional
        Gains to compare with at the same ``mu``, ``theta`` (e.g. the thesis's ``G_i``).
    method : {"jensen", "wirtinger", "bessel-legendre"}, optional
        Analysis method of the re-certification: default ``"jensen"`` (Jensen + RCC) for
        time-varying delays, ``"bessel-legendre"`` (order 2) for constant ones.
    rtol : float, default 2e-3
        Relative width of the bisections.
    gain_bound : float, optional
        Bound on ``||Y_i||_F`` in the synthesis LMI (conditioning of the gains).
    decay : float, default 0
        Decay rate ``alpha`` (constant delays only): the synthesis LMI is written for
        ``z = e^{alpha t} x`` (``A_0 + alpha I``, ``e^{alpha r_k h} A_k``), and the
        re-certification is :func:`~lmicoop.delay.decay.certify_max_delay_at_rate` (from 0;
        kind ``delay-decay``) or :func:`~lmicoop.delay.interval.certify_interval` with
        ``decay`` (``h_min > 0``).
    compare : bool, default True
        Certify the reference gains too.

    Returns
    -------
    GainSynthesis

    Raises
    ------
    InputValueError
        Bad input.
    InfeasibleError
        The synthesis LMI is infeasible at every ``eps`` already at the bottom of the range.
    """

    if not isinstance(corp, CORP):
        raise InputValueError(f"expected an lmicoop CORP, got {type(corp).__name__}")
    mu = check_scalar(mu, name="mu", low=0.0, strict_low=True)
    theta = check_scalar(theta, name="theta", low=0.0)
    if isinstance(h_range, list | tuple):
        if len(h_range) != 2:
            raise InputValueError(f"h_range must be h or a pair (h_min, h_max), got {h_range!r}")
        h_min = check_scalar(h_range[0], name="h_min", low=0.0)
        h_max = check_scalar(h_range[1], name="h_max", low=0.0, strict_low=True)
    else:
        h_min, h_max = 0.0, check_scalar(h_range, name="h", low=0.0, strict_low=True)
    if not h_min < h_max:
        raise InputValueError(f"h_range needs h_min < h_max, got ({h_min}, {h_max})")
    variation, rate = check_variation(variation, rate)
    if variation == "rate" and not 0.0 <= rate < 1.0:
        raise InputValueError(f"rate bound d = {rate:g}: the synthesis needs 0 <= d < 1")
    try:
        eps_grid = tuple(float(e) for e in np.ravel(np.asarray(eps, dtype=float)))
    except (TypeError, ValueError):
        eps_grid = ()
    if not eps_grid or not all(math.isfinite(e) and e > 0 for e in eps_grid):
        raise InputValueError(f"eps must be a sequence of positive numbers, got {eps!r}")
    rtol = check_scalar(rtol, name="rtol", low=0.0, strict_low=True)
    decay = check_scalar(decay, name="decay", low=0.0)
    if decay and variation != "constant":
        raise InputValueError("decay > 0 needs variation='constant' (the room certifies decay "
                              "rates at constant delays only)")
    if method is None:
        method = "bessel-legendre" if variation == "constant" else "jensen"
    if method not in ("jensen", "wirtinger", "bessel-legendre"):
        raise InputValueError(f"method must be 'jensen', 'wirtinger' or 'bessel-legendre', "
                              f"got {method!r}")
    if gain_bound is not None:
        gain_bound = check_scalar(gain_bound, name="gain_bound", low=0.0, strict_low=True)
    ref = None if reference_gains is None else _check_gains(corp, reference_gains)
    t0 = time.perf_counter()
    st = _structure(corp, mu, theta, delays)
    lmi = _SynthesisLMI(st, h_min, variation, rate, gain_bound, decay)
    log: list = []
    lo = h_min + 0.05 * (h_max - h_min)
    best = None
    for e in eps_grid:
        h, g = _largest_feasible(lmi, e, lo, h_max, rtol, log)
        if h is not None and (best is None or h > best[0]):
            best = (h, g, e)
    if best is None:
        raise InfeasibleError(
            f"the descriptor synthesis LMI is infeasible at h = {lo:g} for every eps in "
            f"{eps_grid}: no gains proposed (try a smaller range, another mu or theta)")
    h_syn, gmap, e_best = best
    base = ref if ref is not None else [np.zeros((st.q, ag.Cw.shape[0])) for ag in corp.agents]
    G = tuple(gmap.get(i, np.asarray(base[i], float)) for i in range(st.N))
    t_syn = time.perf_counter() - t0

    def error_system(gains):
        from .synthesis import coupled_error_system

        s = observer_error_system(corp, gains, mu, delays=delays)
        s = coupled_error_system(s, corp.S, theta, st.N) if theta else s
        meta = dict(s.meta)
        meta["gains"] = [np.asarray(x, float).tolist() for x in gains]
        return DelaySystem(s.A0, s.Ad, ratios=s.ratios, name=s.name, meta=meta)

    def certified(system, h_lo, who):
        end = _window_end(system, h_min, h_max)
        if not end > h_min:
            log.append({who: f"not certified: unstable at h = {h_min:g} (exact)"})
            return end, None
        try:
            return end, _certify(system, variation, rate, method, h_min, h_max, h_lo, rtol,
                                 end, decay)
        except (InfeasibleError, InputValueError, LmicoopError) as exc:
            log.append({who: f"not certified: {exc}"})
            return end, None

    sys_d = error_system(G)
    ex_d, bound = certified(sys_d, h_syn, "designed")
    ref_bound, ex_r = None, math.nan
    if ref is not None:
        if compare:
            ex_r, ref_bound = certified(error_system(ref), None, "reference")
        else:
            ex_r = _window_end(error_system(ref), h_min, h_max)
    ref_h = _value(ref_bound)
    return GainSynthesis(
        gains={"mu": mu, "Gamma": st.gamma, "G": G},
        reference_gains=() if ref is None else tuple(ref), mu=mu, theta=theta, eps=e_best,
        variation=variation, h_range=(h_min, h_max), synthesis_h=float(h_syn),
        certified_h=_value(bound), reference_certified_h=ref_h,
        exact_margin=float(ex_d), reference_exact_margin=float(ex_r), bound=bound,
        reference_bound=ref_bound, system=sys_d, time_s=time.perf_counter() - t0,
        info={"synthesis_log": log, "synthesis_s": t_syn, "rate": rate, "delays":
              str(delays) if isinstance(delays, str) else "mapping",
              "method": method, "decay": decay})


def _window_end(system: DelaySystem, h_min: float, h_max: float) -> float:
    """End of the exact constant-delay stability window holding ``h_min`` (0 if none)."""
    from .spectrum import exact_delay_margin, stability_windows

    if h_min == 0.0:
        return float(exact_delay_margin(system))
    for lo, hi in stability_windows(system, 3.0 * h_max):
        if lo <= h_min < hi:
            return float(hi)
    return 0.0


def _value(bound) -> float | None:
    """The certified ``h``: a ``DelayBound``'s value, a ``DelayAtRate``'s ``h``, or the top
    of a verified ``IntervalStability``."""
    from .decay import DelayAtRate
    from .interval import IntervalStability

    if bound is None:
        return None
    if isinstance(bound, IntervalStability):
        return float(bound.h_hi) if bound.certificate is not None else None
    v = bound.h if isinstance(bound, DelayAtRate) else bound.value
    return None if v is None else float(v)
