"""Design the whole CORP for a delay range: observer (7.3) and controllers (7.27) (issue 14).

:func:`design_corp_for_delay` takes a :class:`~lmicoop.delay.network.DelayNetwork` (a CORP,
observer gains ``G_i`` and a delay per link) and a delay range, and designs

1. the observer's ``mu`` and phase advance ``Gamma = exp(S theta)``
   (:func:`~lmicoop.delay.synthesis.design_delay_observer`) with a certified decay rate
   ``alpha_o`` of the observer error (7.4): Lyapunov-Krasovskii ``delay-decay`` certificates
   at the range's points (with an explicit envelope, :mod:`lmicoop.delay.corp_envelope`) and,
   for constant delays, ``delay-interval-stability`` at a rate for *every* constant delay of
   the range;
2. the feedback gains ``K1_i`` by the convex synthesis of Remark 2.4.3 with a decay rate:
   communication delays act on the observer only, so ``A_i + B_i K1_i`` is delay-free and
   ``A_i Q + Q A_i^T + B_i Y_i + Y_i^T B_i^T + 2 alpha_c Q < 0``, ``Q >= I``,
   ``[[k I, Y_i], [Y_i^T, Q]] >= 0`` (so ``||K1_i||^2 <= k``), ``k`` minimised,
   ``K1_i = Y_i Q^{-1}``, at ``alpha_c = max(agent_factor * alpha_o, agent_rate)``;
3. ``K2_i = U_i - K1_i X_i`` from the regulator equations (2.3), (2.9) (thesis (7.26)-(7.27);
   :func:`lmicoop.corp.regulator.solve_regulator`).

**Why the cascade converges at the smaller rate.** With ``xbar_i = x_i - X_i w`` and the
observer error ``etat_i = eta_i - w``, the regulator equations give exactly
``xbar_i' = (A_i + B_i K1_i) xbar_i + B_i K2_i etat_i`` and
``e_i = (C_i + D_i K1_i) xbar_i + D_i K2_i etat_i``. If ``|e^{(A_i + B_i K1_i) t}| <= k_1
e^{-alpha_c t}`` and ``|etat(t)| <= k_2 e^{-alpha_o t} ||phi||`` with ``alpha_c > alpha_o``,
the variation-of-constants formula gives ``|xbar_i(t)| <= k_1 e^{-alpha_c t} |xbar_i(0)| +
k_1 k_2 |B_i K2_i| ||phi|| (e^{-alpha_o t} - e^{-alpha_c t}) / (alpha_c - alpha_o)``, so the
cascade, and the regulated outputs ``e_i``, decay at rate ``alpha_o = min(alpha_o,
alpha_c)``. (With equal rates the integral is ``t e^{-alpha t}``: only every smaller rate; that
is why ``agent_factor > 1``.) The constant of the cascade is not computed here; ``k_2`` is the
observer envelope's ``kappa`` where one is certified.

The result's :attr:`CorpDelayDesign.certificate` (kind ``corp-delay-design``) holds the
observer's certificates' claims (unchanged but for a name prefix: ``obs_`` for the interval or
time-varying certificate, ``pt<j>_`` for the LK decay point ``j`` with its ``pt<j>_envelope``
claim, :mod:`lmicoop.delay.corp_envelope`) beside the agents' claims
``K1_<i>_decay`` (``W_i > 0``, ``sym(W_i (A_i + B_i K1_i)) + 2 alpha_c W_i < 0``) and
``regulator_<i>``; ``lmicoop verify`` re-checks it all without a solver.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import CertificateError, InfeasibleError, InputValueError
from ..results import ResultProtocol
from ..validation import Option, parse_options
from .corp_envelope import decay_envelope
from .network import DelayNetwork
from .synthesis import OPTIONS as OBSERVER_OPTIONS
from .synthesis import DelayDesign, design_delay_observer

__all__ = ["CorpDelayDesign", "agent_decay_gain", "design_corp_for_delay", "KIND"]

#: certificate kind of the whole design
KIND = "corp-delay-design"

#: options of :func:`design_corp_for_delay` beside those of the observer design
OPTIONS = {
    "agent_factor": Option(2.0, low=1.0, strict_low=True),
    "agent_rate": Option(None, low=0.0, strict_low=True),
    "interval": Option(True),
    "interval_fraction": Option(0.9, low=0.0, strict_low=True, high=1.0),
    "max_leaves": Option(60_000, low=1.0),
    "thesis": Option(None),
    "varying_decay": Option(True),
    "synthesize_gains": Option(False),
    "varying_rtol": Option(2e-2, low=0.0, strict_low=True, high=0.5),
    "varying_backoff": Option(0.9, low=0.0, strict_low=True, high=1.0),
}


def agent_decay_gain(A, B, alpha: float, *, who: str = "agent") -> tuple[np.ndarray, dict]:
    """``K1`` with ``A + B K1 + alpha I`` Hurwitz and the smallest bound ``||K1|| <= sqrt(k)``.

    The LMI of Remark 2.4.3 with a decay rate (change of variables ``Y = K1 Q``), solved at
    ``1.05 alpha`` (room for the solver-free check at ``alpha``)::

        A Q + Q A^T + B Y + Y^T B^T + 2 (1.05 alpha) Q <= -1e-9 I,  Q >= I,
        [[k I, Y], [Y^T, Q]] >= 0,  minimise k.

    Returns
    -------
    K1 : ndarray
    info : dict
        ``norm_bound`` (``sqrt(k)``), ``norm`` (``||K1||_2``), ``abscissa`` of ``A + B K1``,
        ``method`` (``"lmi"``, or the shifted LQR design of
        :func:`lmicoop.corp.gain_design.lqr_gain` when the LMI's gain misses the rate, e.g.
        a badly scaled pair; ``norm_bound`` is then None).

    Raises
    ------
    InfeasibleError
        ``(A, B)`` cannot reach the rate (an uncontrollable mode slower than ``alpha``).
    """
    import cvxpy as cp

    from .. import sdp

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    a = 1.05 * float(alpha)
    Q = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    k = cp.Variable()
    F = A @ Q + Q @ A.T + B @ Y + Y.T @ B.T + 2 * a * Q
    big = cp.bmat([[k * np.eye(m), Y], [Y.T, Q]])
    cons = [sdp.lmi_lt(F, 1e-9), sdp.lmi_gt(Q - np.eye(n)), sdp.lmi_gt(big)]
    res = sdp.solve(cp.Minimize(k), cons, variables={"Q": Q, "Y": Y, "k": k})
    why = f"LMI of Remark 2.4.3: {res.status}"
    if "Q" in res.values and res.status in ("optimal", "inaccurate"):
        Qv = (res.values["Q"] + res.values["Q"].T) / 2
        try:
            K1 = np.linalg.solve(Qv, res.values["Y"].T).T
            ab = float(np.max(np.linalg.eigvals(A + B @ K1).real))
        except np.linalg.LinAlgError:
            ab = math.inf
        if ab < -alpha:
            return K1, {"norm_bound": math.sqrt(max(float(res.values["k"]), 0.0)),
                        "norm": float(np.linalg.norm(K1, 2)), "abscissa": ab,
                        "status": res.status, "method": "lmi"}
        why = f"the LMI's gain reaches the rate {-ab:.6g} only (solver {res.status})"
    # a badly scaled pair can defeat the LMI (random agents: 'inaccurate' at a reachable
    # rate); the balanced, shifted Riccati design reaches every rate the pair allows
    from ..corp.gain_design import lqr_gain

    try:
        K1 = lqr_gain(A, B, decay=1.05 * float(alpha), who=who)
        ab = float(np.max(np.linalg.eigvals(A + B @ K1).real))
    except (InfeasibleError, np.linalg.LinAlgError, ValueError):
        ab = math.inf
    if not ab < -alpha:
        raise InfeasibleError(f"{who}: no K1 gives A + B K1 the decay rate {alpha:.6g} ({why}; "
                              "the shifted LQR design fails too); an uncontrollable mode may "
                              "be slower than that rate")
    return K1, {"norm_bound": None, "norm": float(np.linalg.norm(K1, 2)), "abscissa": ab,
                "status": res.status, "method": "lqr (the LMI failed: " + why + ")"}


@dataclass(frozen=True, eq=False)
class CorpDelayDesign(ResultProtocol):
    """A CORP designed for a delay range, with its certificates (common result protocol).

    Attributes
    ----------
    network : DelayNetwork
        The network at the designed ``mu`` (the coupling ``Gamma`` is :attr:`gains`).
    observer : DelayDesign
        The observer design (``mu``, ``theta``; its certificates).
    gains : dict
        ``mu``, ``theta``, ``Gamma``, ``G`` (per agent), ``K1``, ``K2`` (per agent).
    h_range : tuple
    variation : str
    observer_rate : float or None
        Certified decay rate of the observer error: for *every* delay of the range (an
        interval certificate, or a fast-varying decay certificate, which covers constant
        delays too; the larger) when there is one, else the smallest LK point rate; ``None``
        when no rate is certified.
    point_rates : tuple of (h, alpha)
        LK-certified rates at constant delay points (``alpha`` None: not certified).
    agent_rate : float
        Certified decay rate of every ``A_i + B_i K1_i``.
    envelopes : tuple of DecayEnvelope
        Observer-error envelopes ``kappa e^{-alpha t}`` at the LK points.
    interval : IntervalStability or None
        The observer's certificate for every constant delay of the range.
    certificate : Certificate
        Kind ``corp-delay-design``: the primary observer certificate's claims + the agents'.
    """

    _SUMMARY = (("mu", "mu"), ("theta", "theta"), ("K1 (agent 1)", "K1_first"),
                ("observer certified rate", "observer_rate"),
                ("agents certified rate", "agent_rate"), ("cascade rate", "rate"),
                ("certified h (time-varying)", "certified_h"),
                ("whole range certified", "covers_range"),
                ("envelope kappa (largest)", "kappa"), ("variation", "variation"))

    network: DelayNetwork
    observer: DelayDesign
    gains: dict
    h_range: tuple
    variation: str
    observer_rate: float | None
    point_rates: tuple
    agent_rate: float
    envelopes: tuple
    interval: object
    certificate: object
    time_s: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def mu(self) -> float:
        return self.gains["mu"]

    @property
    def theta(self) -> float:
        return self.gains["theta"]

    @property
    def K1_first(self):
        return np.round(self.gains["K1"][0], 4).tolist()

    @property
    def rate(self) -> float | None:
        """Certified rate of the cascade: ``min(observer, agents)`` (module docstring)."""
        return None if self.observer_rate is None else min(self.observer_rate, self.agent_rate)

    @property
    def certified_h(self) -> float | None:
        return self.observer.certified_h

    @property
    def covers_range(self) -> bool:
        """Whether the whole asked range is certified: every constant delay of it (an interval
        certificate) or, time-varying, every delay of ``[h_min, h_max]``."""
        if self.variation == "constant":
            return self.interval is not None or any(
                e.variation != "constant" and e.h_min <= self.h_range[0]
                and e.h >= self.h_range[1] for e in self.envelopes)
        return self.observer.meets_range

    @property
    def kappa(self) -> float | None:
        return max((e.kappa for e in self.envelopes), default=None)

    def closed_loop_system(self):
        """Leader + coupled observers + followers (simulation model; (7.2), (7.3), (7.27))."""
        from .systems import DelaySystem

        base = self.network.closed_loop_system(list(self.gains["K1"]), list(self.gains["K2"]))
        lay = self.network.layout()
        T = np.eye(base.n)
        for sl in lay["eta"]:
            T[sl, sl] = self.gains["Gamma"]
        return DelaySystem(base.A0, [T @ A for A in base.Ad], ratios=base.ratios,
                           h_min=base.h_min, name=f"{base.name}, Gamma = exp(S theta)",
                           meta=base.meta)

    def tracking_errors(self, z: np.ndarray) -> np.ndarray:
        """``|(e_1, ..., e_N)|`` along closed-loop states ``z`` (rows); ``e_i = C x + D u + F w``
        (the regulated outputs of (2.1))."""
        lay = self.network.layout()
        corp = self.network.problem
        out = np.zeros(z.shape[0])
        for i, ag in enumerate(corp.agents):
            x, eta, w = z[:, lay["x"][i]], z[:, lay["eta"][i]], z[:, lay["w"]]
            u = x @ self.gains["K1"][i].T + eta @ self.gains["K2"][i].T
            e = x @ ag.C.T + u @ ag.D.T + w @ ag.F.T
            out += np.sum(e * e, axis=1)
        return np.sqrt(out)

    def check_envelope(self, **options):
        """Simulate the closed loop and compare with the envelope
        (:func:`lmicoop.delay.corp_envelope.check_envelope`)."""
        from .corp_envelope import check_envelope

        return check_envelope(self, **options)


def _agent_part(corp, alpha_c: float):
    """``(K1s, K2s, claims, matrices, infos)`` of every agent at the rate ``alpha_c``."""
    from ..corp.claims import agent_matrices, hurwitz_claim, regulator_claim
    from ..corp.evidence import lyapunov_evidence
    from ..corp.regulator import feedforward_gain, solve_regulator
    from ..verification import expr as E

    K1s, K2s, claims, infos = [], [], [], []
    mats = {"S": corp.S, "alpha_agents": np.array([[alpha_c]])}
    for i, ag in enumerate(corp.agents, start=1):
        who = f"agent {i}"
        K1, inf = agent_decay_gain(ag.A, ag.B, alpha_c, who=who)
        rs = solve_regulator(ag, corp.S, who=who)
        K2 = feedforward_gain(rs, K1)
        sfx = f"_{i}"
        g = {"K1": K1, "K2": K2}
        mats.update(agent_matrices(sfx, ag, g, rs))
        Acl = ag.A + ag.B @ K1
        W = lyapunov_evidence(Acl, alpha_c)
        mats[f"W{sfx}"] = W
        tree = E.add(E.mat(f"A{sfx}"), E.matmul(E.mat(f"B{sfx}"), E.mat(f"K1{sfx}")))
        claims.append(hurwitz_claim(
            f"K1{sfx}_decay", "Remark 2.4.3 with a decay rate; (7.27)",
            f"{who}: A{sfx} + B{sfx} K1{sfx} + alpha_agents I is Hurwitz (decay rate "
            f"{alpha_c:.6g}): W{sfx} > 0, sym(W{sfx} (A{sfx} + B{sfx} K1{sfx})) + "
            f"2 alpha_agents W{sfx} < 0", f"W{sfx}", tree, Acl, W,
            alpha=("alpha_agents", alpha_c), values={"decay_rate": alpha_c}))
        claims.append(regulator_claim(sfx, ag, g, rs, corp.S,
                                      "eqs. (2.3), (2.9); (7.26)-(7.27)", who=who))
        K1s.append(K1)
        K2s.append(K2)
        infos.append(inf)
    return K1s, K2s, claims, mats, infos


def _combined_certificate(obs_cert, agent_claims, agent_mats, title: str, problem: dict,
                          envelopes=()):
    """One certificate: the observer certificate's claims and matrices (unchanged), every LK
    point's certificate with its envelope claim (names prefixed ``pt<j>_``) and the agents'
    claims (names must not collide)."""
    from ..certificate import CERTIFICATE_VERSION, Certificate, canonical_hash
    from ..verification.exact_matrix import encode_matrix
    from .corp_envelope import envelope_claims, prefixed

    enc, claims = {}, []
    parts = []
    if obs_cert is not None:
        cl, mt = prefixed(obs_cert, "obs_")
        parts.append(mt)
        claims += cl
    for j, env in enumerate(envelopes, start=1):
        cl, mt = envelope_claims(env, f"pt{j}_")
        parts.append(mt)
        claims += cl
    parts.append({name: encode_matrix(np.atleast_2d(np.asarray(M, dtype=float)))
                  for name, M in agent_mats.items()})
    for part in parts:
        clash = sorted(set(enc) & set(part))
        if clash:
            raise CertificateError(f"{KIND}: matrix names {clash} are in two parts; please "
                                   "report this")
        enc.update(part)
    claims += list(agent_claims)
    d = {"certificate_version": CERTIFICATE_VERSION, "kind": KIND, "title": title[:500],
         "matrices": enc,
         "claims": [c.to_dict() for c in claims],
         "problem": {**problem, "observer_certificates": [
             {"kind": c.kind, "title": c.title, "problem": c.problem}
             for c in ([] if obs_cert is None else [obs_cert]) + [e.certificate
                                                                  for e in envelopes]]},
         "provenance": {**(envelopes[0].certificate if obs_cert is None else obs_cert
                           ).provenance, "generator": "lmicoop.delay.corp_design"}}
    d["sha256"] = canonical_hash(d)
    return Certificate.from_dict(d, source=KIND)


def _split_options(options: dict):
    mine = {k: v for k, v in options.items() if k in OPTIONS}
    rest = {k: v for k, v in options.items() if k not in OPTIONS}
    o = parse_options(mine, OPTIONS, where="design_corp_for_delay")
    unknown = sorted(set(rest) - set(OBSERVER_OPTIONS))
    if unknown:
        known = ", ".join(sorted({*OPTIONS, *OBSERVER_OPTIONS}))
        raise InputValueError(f"design_corp_for_delay: unknown option(s) {unknown}; known: "
                              f"{known}")
    return o, rest


def design_corp_for_delay(network: DelayNetwork, h_range, **options) -> CorpDelayDesign:
    """Design ``mu``, ``theta`` (``Gamma``), ``K1_i``, ``K2_i`` of the CORP for a delay range.

    Parameters
    ----------
    network : DelayNetwork
        CORP, observer gains ``G_i`` (kept), a delay per link (the scale ``h`` multiplies
        them, ``h = h_ref`` is the network as given), ``variation`` and ``rate``.
    h_range : (float, float)
        Delay scales ``[h_min, h_max]`` the design must tolerate.
    objective : {"decay", "delay"}, optional
        Observer objective. Default ``"decay"`` for constant delays (LK decay certificates
        at ``points`` and, with ``interval=True``, a rate for every constant delay of the
        range); time-varying delays use ``"delay"`` (stability for every delay of
        ``[h_min, certified_h]``, no rate).
    agent_factor : float, default 2
        ``K1`` is designed at ``agent_factor`` x the observer's certified rate.
    agent_rate : float, optional
        A floor on the rate of ``K1``; default the leader's fastest frequency
        ``max |lambda(S)|`` (the followers settle on the leader's time scale: on ch. 7 the
        minimal gain at 2 x the observer's rate alone has regulated-output transients 9-50 x
        larger, docs/delay.md). Without a certified observer rate (time-varying delays) the
        rate is ``agent_factor`` x the observer's exact worst decay over constant delays of
        the range, or this floor.
    varying_decay : bool, default True
        Time-varying delays: certify a decay rate for every delay function of ``[h_min,
        h_top]`` (:func:`~lmicoop.delay.certify_max_decay` with ``variation``, by the
        observer's ``method``: Wirtinger on ``z = e^{alpha t} x`` at the coefficient vertices
        when there are few delay functions, else the weighted Jensen functional), and its
        envelope; the rate is then the observer's certified rate. ``h_top = h_max`` when
        the stability certificate covers the range, else ``varying_backoff`` x
        ``certified_h`` (the rate at the stability edge is ~0); ``info["varying_decay"]["h"]``
        says which. Constant delays: a fast-varying decay certificate on ``[h_min, h_max]``
        is tried first (it covers every constant delay of the range, with an envelope); the
        interval cover runs only when that rate is below its target, and the larger rate is
        kept (``info["range_decay"]``).
    synthesize_gains : bool, default False
        Also design the observer gains ``G_i``
        (:func:`~lmicoop.delay.gain_synthesis.synthesize_observer_gains` at the chosen ``mu``,
        ``theta``; links with equal delays only): when the designed gains certify a larger
        delay than the given ones, the observer is re-designed with them (same ``mu``,
        ``theta``) and kept if it is better by the objective (time-varying or ``"delay"``:
        the certified ``h``; ``"decay"``: the smallest certified point rate).
        ``info["gain_synthesis"]`` reports both sides and which gains were kept.
    varying_rtol : float, default 0.02
        Relative bracket of that rate's bisection.
    varying_backoff : float, default 0.9
    interval : bool, default True
        Constant delays: certify a rate for every constant delay of the range
        (``certify_interval`` at ``interval_fraction`` x the smaller of the smallest point
        rate and the exact worst decay over five delays of the range; halved up to twice when
        it fails, e.g. the cover exceeds ``max_leaves``).
    thesis : dict, optional
        The thesis's gains for the summary, e.g. ``{"mu": 0.06, "K1_first": [[-8, -4]]}``.
    **options
        Passed to :func:`~lmicoop.delay.synthesis.design_delay_observer` (``mu``, ``mus``,
        ``thetas``, ``method``, ``order``, ``rtol``, ``points``).

    Returns
    -------
    CorpDelayDesign

    Raises
    ------
    InputValueError
        Bad network, range or options.
    InfeasibleError
        No observer is stable on the range, or no ``K1`` reaches the rate.
    """
    if not isinstance(network, DelayNetwork):
        raise InputValueError("design_corp_for_delay needs a DelayNetwork (CORP, G_i, delays), "
                              f"got {type(network).__name__}")
    if network.observer != "plain" or network.problem.meta.get("observer_only"):
        raise InputValueError("design_corp_for_delay needs the plain observer (7.3) of a full "
                              "CORP (agents' A, B, C, D, E, F)")
    o, obs_opts = _split_options(options)
    t0 = time.perf_counter()
    corp = network.problem
    var = network.variation
    if "variation" in obs_opts or "rate" in obs_opts:
        raise InputValueError("the variation and rate are the network's (DelayNetwork("
                              "variation=..., rate=...))")
    objective = obs_opts.pop("objective", "decay" if var == "constant" else "delay")
    kw = dict(obs_opts, objective=objective, variation=var)
    if var == "rate":
        kw["rate"] = network.rate
    if var != "constant" and "method" not in kw:
        kw["method"] = "wirtinger"  # Bessel-Legendre is for constant delays

    def system_of_mu(mu):
        return network.with_mu(mu).observer_system()

    obs = design_delay_observer(system_of_mu, corp.S, corp.N, h_range, **kw)
    h_min, h_max = obs.h_range
    synthesis = None
    if o["synthesize_gains"]:
        network, obs, synthesis = _with_synthesized_gains(network, obs, kw, (h_min, h_max))
    point_rates = tuple((r.h, r.alpha) for r in obs.decay)
    certified_pts = [a for _, a in point_rates if a is not None]
    envelopes = []
    if objective == "decay":
        envelopes = [decay_envelope(r.certificate) for r in obs.decay
                     if r.certificate is not None]
    observer_rate = min(certified_pts) if certified_pts and len(certified_pts) == len(
        point_rates) else None
    varying_decay = None
    if var != "constant" and o["varying_decay"] and obs.certified_h:
        # a certified rate for every time-varying delay of [h_min, h_top], with its envelope:
        # the asked range when it is certified; else below the stability edge (a rate at
        # the edge is ~0: on ch. 7, fast delays, 1.4e-5 at the edge 0.3208). Jensen when the
        # observer is Jensen; otherwise the rule of lmicoop.delay.decay (Wirtinger at the
        # coefficient vertices when they are few, else weighted Jensen)
        h_top = h_max if obs.certified_h >= h_max else o["varying_backoff"] * obs.certified_h
        varying_decay = _range_decay(obs.system, h_min, h_top, o["varying_rtol"], var,
                                     network.rate,
                                     "jensen" if kw.get("method") == "jensen" else "auto")
        if varying_decay is not None and varying_decay.certificate is not None:
            envelopes = [decay_envelope(varying_decay.certificate)]
            observer_rate = varying_decay.alpha
    if objective == "delay" and var == "constant" and h_min > 0:
        observer_rate = obs.bound.decay if obs.bound.decay > 0 else None
    interval, info = None, {"interval_tries": []}
    if var == "constant" and o["interval"] and objective == "decay" and certified_pts:
        target = o["interval_fraction"] * min(*certified_pts, obs.exact_decay)
        # a fast-varying rate on [h_min, h_max] covers every constant delay of the range too,
        # with an envelope; often cheaper and tighter than the interval cover (a random 12-state
        # network: 0.0600 in ~30 s, where the cover needed > 60000 boxes at 0.054 and gave
        # 0.027 after 128 s)
        tv = _range_decay(obs.system, h_min, h_max, o["varying_rtol"]) \
            if o["varying_decay"] else None
        info["range_decay"] = None if tv is None else {
            "alpha": tv.alpha, "time_s": tv.time_s,
            "functional": None if tv.certificate is None
            else tv.certificate.problem.get("functional")}
        if tv is None or tv.alpha is None or tv.alpha < target:
            interval = _interval(obs.system, h_min, h_max, target, o["max_leaves"],
                                 info["interval_tries"])
        if interval is not None:
            observer_rate = interval.decay
        if tv is not None and tv.alpha is not None and (observer_rate is None or (
                interval is None or tv.alpha > interval.decay)):
            envelopes.append(decay_envelope(tv.certificate))
            observer_rate, interval = tv.alpha, None
            info["range_certificate"] = "fast-varying decay (every delay function, constant "\
                "ones included)"
    if observer_rate is not None:
        alpha_c = o["agent_factor"] * observer_rate
    else:
        alpha_c = o["agent_factor"] * max(obs.exact_decay, 1e-3)
    floor = o["agent_rate"]
    if floor is None:  # the leader's time scale: followers settle as fast as w moves
        floor = float(np.max(np.abs(np.linalg.eigvals(corp.S)))) if corp.S.size else 0.0
    alpha_c = max(alpha_c, floor)
    K1s, K2s, claims, mats, infos = _agent_part(corp, alpha_c)
    primary = interval.certificate if interval is not None else obs.certificate
    if primary is None:
        raise InfeasibleError("the observer design certified nothing on the range "
                              f"[{h_min:g}, {h_max:g}]; no certificate to build on")
    gains = {"mu": obs.mu, "theta": obs.theta, "Gamma": obs.gains["Gamma"],
             "G": tuple(network.gains), "K1": tuple(K1s), "K2": tuple(K2s)}
    rate_txt = ("no rate certified" if observer_rate is None
                else f"cascade rate {min(observer_rate, alpha_c):.6g}")
    title = (f"{network.name}: CORP designed for delays h in [{h_min:g}, {h_max:g}] "
             f"({var}), mu = {obs.mu:.6g}, theta = {obs.theta:.6g}; {rate_txt}")
    problem = {"kind": KIND, "h_range": [h_min, h_max], "variation": var,
               "rate": network.rate, "mu": obs.mu, "theta": obs.theta,
               "observer_rate": observer_rate, "agent_rate": alpha_c}
    problem["envelopes"] = [{"claim": f"pt{j}_envelope", "h": e.h, "alpha": e.alpha,
                             "kappa": e.kappa} for j, e in enumerate(envelopes, start=1)]
    # the LK points come in (prefixed, with their envelope claims); the observer's own
    # certificate only when it is not one of them (an interval or a delay certificate)
    own = None if interval is None and envelopes and var == "constant" else primary
    cert = _combined_certificate(own, claims, mats, title, problem, envelopes)
    rep = cert.verify(mode="auto")
    if not rep.ok:
        raise CertificateError(f"the {KIND} certificate does not verify "
                               f"({', '.join(rep.failed) or 'hash'}); please report this")
    info.update({"agents": infos, "objective": objective, "exact_worst_decay": obs.exact_decay})
    if synthesis is not None:
        info["gain_synthesis"] = synthesis
    if varying_decay is not None:
        info["varying_decay"] = {"alpha": varying_decay.alpha, "h": varying_decay.h,
                                 "exact_constant_upper": varying_decay.exact,
                                 "time_s": varying_decay.time_s}
    if o["thesis"] is not None:
        info["thesis"] = dict(o["thesis"])
    return CorpDelayDesign(
        network=network.with_mu(obs.mu), observer=obs, gains=gains, h_range=(h_min, h_max),
        variation=var, observer_rate=observer_rate, point_rates=point_rates,
        agent_rate=alpha_c, envelopes=tuple(envelopes), interval=interval, certificate=cert,
        time_s=time.perf_counter() - t0, info=info)


def _observer_score(obs) -> float:
    """The objective value of an observer design (larger is better)."""
    if obs.decay:
        rates = [r.alpha for r in obs.decay]
        return -math.inf if any(a is None for a in rates) else min(rates)
    return obs.certified_h or -math.inf


def _with_synthesized_gains(network: DelayNetwork, obs, kw: dict, h_range):
    """``(network, observer design, report)``: the given gains' design, or the one with the
    synthesised ``G_i`` when it scores better (:func:`_observer_score`)."""
    from dataclasses import replace

    from .gain_synthesis import synthesize_observer_gains

    _order, key_of, ratios = network._terms()
    if any(abs(r - 1.0) > 1e-12 for r in ratios.values()):
        raise InputValueError("synthesize_gains needs equal delays on every link (the "
                              "synthesis LMI scales one delay h); got delay ratios "
                              f"{sorted(set(ratios.values()))}")
    t0 = time.perf_counter()
    syn = synthesize_observer_gains(network.problem, obs.mu, h_range, theta=obs.theta,
                                    delays=key_of, variation=network.variation,
                                    rate=network.rate, reference_gains=network.gains)
    report = {"synthesis_h": syn.synthesis_h, "certified_h": syn.certified_h,
              "reference_certified_h": syn.reference_certified_h, "improves": syn.improves,
              "kept": "given", "G": [np.asarray(G).tolist() for G in syn.gains["G"]]}
    if syn.improves:
        net2 = replace(network, gains=tuple(np.asarray(G) for G in syn.gains["G"]))
        kw2 = {k: v for k, v in kw.items() if k not in ("mus", "thetas")}
        kw2.update(mu=obs.mu, thetas=(obs.theta,))
        obs2 = design_delay_observer(lambda mu: net2.with_mu(mu).observer_system(),
                                     network.problem.S, network.problem.N, h_range, **kw2)
        report["score_given"], report["score_synthesized"] = (_observer_score(obs),
                                                               _observer_score(obs2))
        if _observer_score(obs2) > _observer_score(obs):
            network, obs = net2, obs2
            report["kept"] = "synthesized"
    report["time_s"] = time.perf_counter() - t0
    return network, obs, report


def _range_decay(system, h_min: float, h_max: float, rtol: float, variation: str = "fast",
                 rate: float | None = None, method: str = "auto"):
    """The largest certified rate (tightened envelope) for every time-varying delay of
    ``[h_min, h_max]`` (None when the range cannot be posed, ``h_max <= h_min``: e.g. the
    backed-off top of a time-varying design below its lower end)."""
    from dataclasses import replace

    from .decay import certify_max_decay

    if not h_max > h_min:
        return None
    return certify_max_decay(replace(system, h_min=h_min), h_max, variation=variation,
                             rate=rate, method=method, rtol=rtol, progress=False, tighten=True)


def _interval(system, h_min, h_max, alpha, max_leaves, tries):
    """``certify_interval`` at ``alpha``, halving it twice on failure (None when none holds)."""
    from .interval import certify_interval

    for _ in range(3):
        t = time.perf_counter()
        try:
            res = certify_interval(system, h_min, h_max, decay=alpha,
                                   max_leaves=int(max_leaves))
            tries.append({"decay": alpha, "ok": True, "boxes": res.boxes,
                          "time_s": time.perf_counter() - t})
            return res
        except CertificateError as exc:
            tries.append({"decay": alpha, "ok": False, "why": str(exc)[:200],
                          "time_s": time.perf_counter() - t})
            alpha *= 0.5
    return None

