"""Public design entry point: :func:`design_corp` -> :class:`Design` (Chapter 2).

Flow: problem -> checks (Assumptions 2.3.1-2.3.5, 2.5.1) -> synthesis (regulator
equations, ``K1``, ``H``, ``G``, ``P``) -> certificate (claims + evidence) ->
verification of that certificate without any solver.  A design whose own
certificate does not verify raises :class:`~lmicoop.errors.CertificateError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..certificate import Certificate
from ..errors import (
    AssumptionError,
    CertificateError,
    DimensionError,
    InfeasibleError,
    InputValueError,
)
from ..model.problems import CORP
from ..results import ResultProtocol
from ..sdp import solver_versions
from ..validation import Option, check_matrix, check_options, parse_options
from .checks import CheckReport, check
from .claims import _safe_bounds, corp_claims
from .closed_loop import closed_loop_blocks, closed_loop_matrix
from .envelope import SDP_BLOCK_MAX, cascade_lyapunov, conditioned_block_lyapunov
from .evidence import margin_lt
from .gain_design import (
    design_distributed_observer,
    lqr_gain,
    observer_decay,
    observer_gain_lqr,
)
from .gains import observer_gains, per_agent
from .given_gains import claim_failure, given_gains_failure
from .numerics import round_bits, round_dyadic
from .observer import averaged_matrix, design_observer, fit_lyapunov_for_observer
from .regulator import feedforward_gain, solve_regulator
from .stabilize import observer_gain, spectral_abscissa, state_feedback_gain

__all__ = ["Design", "design_corp"]

#: options of :func:`design_corp` (name -> default and accepted values)
OPTIONS = {
    "mu": Option(None, low=0.0, strict_low=True),
    "gains": Option(None),
    "decay_K": Option(None, low=0.0),
    "decay_H": Option(None, low=0.0),
    "observer_decay": Option(1.0, low=0.0, strict_low=True),
    "gain_bound": Option(20.0, low=0.0, strict_low=True),
    "decay_fraction": Option(0.92, low=0.0, high=0.99, strict_low=True),
    "verify_mode": Option("exact", choices=("exact", "fast", "auto")),
    "check_assumptions": Option(True),
    "round_gains": Option(True),
    "method": Option("auto", choices=("auto", "lmi")),
    "path": Option("auto", choices=("auto", "dense", "structured")),
}


@dataclass(frozen=True)
class Design(ResultProtocol):
    """A CORP design with its verified certificate.

    Attributes
    ----------
    problem : CORP
    feedback : {"state", "output"}
    mu : float
        Observer coupling gain of (2.4)-(2.5).
    gains : tuple of dict
        Per agent (0-based list index = agent ``i - 1``): ``K1``, ``K2``, ``G`` and ``H``
        (the local observer gain of (2.24); ``None`` for state feedback).
    P : ndarray
        Lyapunov matrix of Lemma 2.4.3.
    regulator : tuple of RegulatorSolution
    closed_loop : ndarray
        ``A_c`` of (2.16) in error coordinates.
    decay_rate, kappa : float
        Certified envelope ``|x_e(t)| <= kappa exp(-decay_rate t) |x_e(0)|``.
    certificate : Certificate
    verification : VerificationReport
    report : CheckReport
    info : dict
    """

    problem: CORP
    feedback: str
    mu: float
    gains: tuple
    P: np.ndarray
    regulator: tuple
    closed_loop: np.ndarray
    decay_rate: float
    kappa: float
    certificate: Certificate
    verification: object
    report: CheckReport
    info: dict = field(default_factory=dict)

    _SUMMARY = (("feedback", "feedback"), ("mu", "mu"), ("certified decay rate", "decay_rate"),
                ("kappa", "kappa"), ("verified", "verified"))

    @property
    def verified(self) -> bool:
        """Whether the certificate passed its solver-free re-check when it was built."""
        return bool(self.verification is not None and self.verification.ok)

    def __repr__(self) -> str:
        return (f"Design(feedback={self.feedback!r}, N={self.problem.N}, mu={self.mu:g}, "
                f"decay_rate={self.decay_rate:.4g}, kappa={self.kappa:.4g}, "
                f"verified={self.verification.ok})")


def _local_gains(agents, reg, given: dict, feedback: str, k_gain, h_gain, rnd=None) -> list:
    """Each agent's ``K1``, ``K2`` (eq. (2.9), from the regulator solution ``reg[i]``) and,
    for output feedback, ``H``: a gain in ``given`` is kept, a missing one designed with
    ``k_gain(agent, who)`` / ``h_gain(agent, who)`` (then rounded by ``rnd``, if given)."""
    K1s = given.get("K1", [None] * len(agents))
    Hs = given.get("H", [None] * len(agents))

    def designed(M):
        return M if rnd is None else rnd(M)

    gains = []
    for i, ag in enumerate(agents, start=1):
        K1 = K1s[i - 1]
        if K1 is None:
            K1 = designed(k_gain(ag, f"agent {i}"))
        g = {"K1": np.asarray(K1, float), "K2": feedforward_gain(reg[i - 1], K1)}
        if feedback == "output":
            H = Hs[i - 1]
            g["H"] = np.asarray(designed(h_gain(ag, f"agent {i}")) if H is None else H, float)
        gains.append(g)
    return gains


def _given_gains(problem: CORP, gains: dict, feedback: str) -> dict:
    check_options(gains, {"K1", "G", "H", "P"}, where="gains")
    N = problem.N
    out = {}
    if "K1" in gains:
        K1 = per_agent(gains["K1"], N, "K1")
        for i, (ag, K) in enumerate(zip(problem.agents, K1), start=1):
            if K is not None and K.shape != (ag.m, ag.n):
                raise DimensionError(f"K1 of agent {i} must be {ag.m}x{ag.n}, got "
                                     f"{K.shape[0]}x{K.shape[1]}")
        out["K1"] = K1
    if "H" in gains:
        H = gains["H"]
        Hs = per_agent(H, N, "H")
        for i, (ag, Hi) in enumerate(zip(problem.agents, Hs), start=1):
            if Hi is not None and Hi.shape == (1, ag.n) and ag.Cx is not None and \
                    ag.Cx.shape[0] == 1 and ag.n > 1:
                Hi = Hi.T
                Hs[i - 1] = Hi
            r = ag.Cx.shape[0] if ag.Cx is not None else 0
            if Hi is not None and Hi.shape != (ag.n, r):
                raise DimensionError(f"H of agent {i} must be {ag.n}x{r}, got "
                                     f"{Hi.shape[0]}x{Hi.shape[1]}")
        out["H"] = Hs
    if "G" in gains:
        out["G"] = observer_gains(problem, gains["G"])
    if "P" in gains:
        out["P"] = check_matrix(gains["P"], name="P", shape=(problem.q, problem.q),
                                symmetric=True)
    return out


def design_corp(problem: CORP, feedback: str = "state", **options) -> Design:
    """Design (or check given) gains for the CORP and return a verified :class:`Design`.

    Parameters
    ----------
    problem : CORP
    feedback : {"state", "output"}
        State feedback (2.8) or measurement output feedback (2.23).
    mu : float, optional
        Coupling gain of the observer (2.4)-(2.5).  Default 1.0 (the thesis's); when not
        given and no observer exists at 1.0 (e.g. a leader with a Jordan block), larger
        values are searched and the one used is reported in ``design.mu``.
    path : {"auto", "dense", "structured"}, default "auto"
        ``"auto"``: problems with at least :data:`STRUCTURED_MIN_AGENTS` agents (or a
        :class:`~lmicoop.scale.LargeCORP`) go the structured path of
        :func:`lmicoop.scale.design_corp_large` (per agent type SDPs, sparse structured
        certificate) and return its ``LargeDesign``; ``design.info["path"]`` says which
        path was taken and why.
    method : {"auto", "lmi"}, default "auto"
        ``"auto"``: observer gains by the skew / high-gain families of
        :mod:`lmicoop.corp.gain_design` (the better true decay wins), ``K1`` and
        ``H`` by Riccati equations in balanced coordinates, the closed-loop envelope from
        a conditioned cascade Lyapunov matrix (:mod:`lmicoop.corp.envelope`).
        ``"lmi"``: the thesis's Lemma 2.4.3 LMIs for ``G_i``, ``P`` and the decay LMIs of
        Remark 2.4.3 for ``K1`` / ``H`` (session-1 behaviour).
    gains : dict, optional
        User-supplied gains to *check* instead of design: ``K1`` and ``H`` (one matrix
        for all agents or a list per agent), ``G`` (list per agent, ``q x p_i``, None for
        agents without leader measurement), ``P`` (Lyapunov matrix of Lemma 2.4.3).
        Missing ones are designed.
    decay_K, decay_H : float, optional
        Decay rates asked of ``A_i + B_i K1_i`` and ``A_i + H_i Cx_i``.  Default (auto):
        1.5 x the observer's true decay rate (so the network, not the agents, sets the
        closed loop's rate); with ``method="lmi"`` 1.0 and 2.0.
    observer_decay : float, default 1.0
        ``method="lmi"`` only: largest decay rate of ``R`` tried (bisection).
    gain_bound : float, default 20.0
        ``method="lmi"`` only: bound on ``||P G_i||`` in the observer LMIs.
    decay_fraction : float, default 0.92
        Certified decay rate as a fraction of the closed loop's true decay rate.
    verify_mode : {"exact", "fast", "auto"}, default "exact"
    round_gains : bool, default True
        Round designed gains and ``P`` to a dyadic grid (relative 1e-7), which removes
        solver noise so structural zeros are exact (see :func:`round_dyadic`); the
        certificate is verified after rounding, so no claim rests on the unrounded values.
    check_assumptions : bool, default True
        Raise :class:`AssumptionError` when an assumption fails.

    Returns
    -------
    Design

    Raises
    ------
    AssumptionError, InfeasibleError, SolverError, DimensionError, InputValueError,
    CertificateError

    Examples
    --------
    >>> import lmicoop as lc
    >>> design = lc.design_corp(lc.examples.ch2_problem(), feedback="state")  # doctest: +SKIP
    >>> design.verification.ok  # doctest: +SKIP
    True
    """
    o = parse_options(options, OPTIONS, where="design_corp")
    structured = _wants_structured(problem, o["path"])
    if structured:
        options.pop("path", None)
        return _design_structured(problem, feedback, options, reason=structured)
    if not isinstance(problem, CORP):
        raise InputValueError("design_corp needs an lmicoop.CORP problem")
    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    method, decay_K, decay_H = o["method"], o["decay_K"], o["decay_H"]
    mu_given = o["mu"] is not None
    mu = o["mu"] if mu_given else 1.0
    obs_decay, gain_bound, frac = o["observer_decay"], o["gain_bound"], o["decay_fraction"]
    vmode, rounding = o["verify_mode"], bool(o["round_gains"])
    report = check(problem, feedback=feedback)
    if o["check_assumptions"] and not report.ok:
        raise AssumptionError(report.first_failure(), report)
    given = _given_gains(problem, o["gains"] or {}, feedback)

    reg = tuple(solve_regulator(ag, problem.S, who=f"agent {i}")
                for i, ag in enumerate(problem.agents, start=1))
    info: dict = {"method": method, "path": "dense"}
    # 1. distributed observer (the network sets the pace, so it comes first)
    P0 = None
    if "G" in given:
        G = given["G"]
        info["observer"] = "given gains"
    elif method == "lmi":
        od = design_observer(problem, mu=mu, gain_bound=gain_bound, max_decay=obs_decay)
        G, P0 = od.G, od.P
        info["observer"] = {"decay_R": od.decay_R, "solver_attempts": len(od.attempts)}
        info["solver_attempts"] = list(od.attempts)[-3:]
    else:
        oc = design_distributed_observer(problem, mu=mu, mu_given=mu_given)
        G, mu, P0 = oc.G, oc.mu, oc.P0
        info["observer"] = {"family": oc.family, "parameter": oc.parameter,
                            "decay": oc.decay, "mu": oc.mu}
    rnd = round_dyadic if method == "lmi" else round_bits
    # G and P of the LMI and skew designs carry solver / SVD noise: round it off relative
    # to the largest entry (structural zeros become exact, Lemma 2.4.3 can hold exactly)
    rnd_obs = round_dyadic if (method == "lmi" or P0 is not None) else round_bits
    if rounding and "G" not in given:
        G = tuple(rnd_obs(Gi) for Gi in G)
    a_obs = observer_decay(problem, G, mu)
    # 2. local gains K1 (and H), faster than the observer
    if method == "lmi":
        dK = 1.0 if decay_K is None else decay_K
        dH = 2.0 if decay_H is None else decay_H
    else:
        base = max(a_obs, 0.0)
        dK = 1.5 * base if decay_K is None else decay_K
        dH = 1.5 * base if decay_H is None else decay_H
    k_gain, h_gain = ((state_feedback_gain, observer_gain) if method == "lmi"
                      else (lqr_gain, observer_gain_lqr))
    gains = _local_gains(problem.agents, reg, given, feedback,
                         lambda ag, who: k_gain(ag.A, ag.B, decay=dK, who=who),
                         lambda ag, who: h_gain(ag.A, ag.Cx, decay=dH, who=who),
                         rnd if rounding else None)
    for g in gains:
        g.setdefault("H", None)
    for g, Gi in zip(gains, G):
        g["G"] = np.asarray(Gi)
    # 3. Lyapunov matrices: P of Lemma 2.4.3 (informative), P_R for R, Xc for the loop
    R = averaged_matrix(problem, G, mu)
    if not spectral_abscissa(R) < 0:
        if err := given_gains_failure(problem, gains, G, mu, feedback, given):
            raise err
        raise CertificateError(
            f"R (Lemma 2.4.3, corrected) is not Hurwitz for these observer gains (spectral "
            f"abscissa {spectral_abscissa(R):.4g}); no certificate can be written")
    if "P" in given:
        P = given["P"]
    elif P0 is not None:
        P = rnd_obs(P0) if rounding else P0
    elif "G" in given:
        try:
            P = fit_lyapunov_for_observer(problem, G, mu)
        except (InfeasibleError, AssumptionError):
            if err := given_gains_failure(problem, gains, G, mu, feedback, given):
                raise err from None
            raise
    else:
        P = _lyap_of(R)
    P_R = None
    if method == "auto" or "G" in given:
        FR = P @ R + R.T @ P
        # P of Lemma 2.4.3 proves R Hurwitz only when its decrease is resolved well above
        # rounding (a semidefinite decrease, common with the skew family, is not a proof)
        if margin_lt(FR) <= 1e-8 * float(np.linalg.norm(FR, 2)):
            P_R = _lyap_of(R)
    Acl = closed_loop_matrix(problem, gains, mu, feedback)
    a_cl = -spectral_abscissa(Acl)
    if not a_cl > 0:
        if err := given_gains_failure(problem, gains, G, mu, feedback, given):
            raise err
        raise CertificateError(
            f"the closed loop (2.16) is not Hurwitz (spectral abscissa "
            f"{-a_cl:.4g}); no certificate can be written"
        )
    # envelope candidates: the full conditioning SDP where it is cheap, the cascade
    # construction always; the better conditioned valid one is tried first
    design_options = {"method": method, "mu": mu, "decay_K": dK, "decay_H": dH,
                      "observer_decay": obs_decay, "gain_bound": gain_bound,
                      "given_gains": sorted(given)}
    last_failed = ()
    ver = None

    def settled(v):  # verified, or failing for a reason no other envelope can mend
        return v.ok or any(not f.startswith("closed_loop") for f in v.failed)

    for frac_k, how in ((frac, "best"), (0.9 * frac, "cascade"), (0.5 * frac, "lyapunov")):
        for Xc in _envelope_candidates(problem, feedback, Acl, frac_k * a_cl, how):
            cert, vals = _closed_loop_certificate(
                problem, gains, P, P_R, reg, mu, feedback, Acl, frac_k, Xc,
                {**design_options, "decay_fraction": frac_k, "envelope": how},
                info.get("solver_attempts", []))
            if cert is None:
                continue
            ver = cert.verify(mode=vmode)
            last_failed = ver.failed
            if settled(ver):
                break
        if ver is not None and settled(ver):
            break
    if ver is not None and ver.ok:
        info["envelope"] = how
    if ver is not None and not ver.ok and (err := claim_failure(ver, given)):
        raise err
    if ver is None or not ver.ok:
        raise CertificateError(
            "the design's own certificate does not verify; failing claim(s): "
            + ", ".join(last_failed or ("closed_loop_hurwitz",))
        )
    info["true_decay"] = a_cl
    return Design(problem=problem, feedback=feedback, mu=mu, gains=tuple(gains), P=P,
                  regulator=reg, closed_loop=Acl, decay_rate=vals["decay_rate"],
                  kappa=vals["kappa"], certificate=cert, verification=ver, report=report,
                  info=info)


#: From this many agents on, ``design_corp`` takes the structure-exploiting path
#: (:func:`lmicoop.scale.design_corp_large`: SDPs per agent type, sparse certificate).
STRUCTURED_MIN_AGENTS = 50


def _wants_structured(problem, path: str) -> str:
    """Why the structured path is taken (``""``: dense path)."""
    from ..scale.problem import LargeCORP

    if isinstance(problem, LargeCORP):
        if path == "dense":
            raise InputValueError("a LargeCORP can only be designed on the structured path")
        return "the problem is a LargeCORP"
    if not isinstance(problem, CORP):
        return ""
    if path == "structured":
        return "path='structured' was asked for"
    if path == "auto" and problem.N >= STRUCTURED_MIN_AGENTS:
        return (f"{problem.N} agents >= {STRUCTURED_MIN_AGENTS}: dense LMIs and a dense "
                "certificate would cost O(N^3) memory and O(N^6) solver time")
    return ""


def _design_structured(problem, feedback: str, options: dict, reason: str):
    """``design_corp`` on the structured path; the result says so in ``info['path']``."""
    import warnings

    from ..scale.design import TYPE_OPTIONS, design_corp_large

    opts = {k: v for k, v in options.items() if k in TYPE_OPTIONS}
    dropped = sorted(set(options) - set(opts))
    if dropped:
        raise InputValueError(
            f"option(s) {dropped} are not available on the structured path ({reason}); "
            "pass path='dense' to force the dense design")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cvxpy's 'too many subexpressions' and friends
        d = design_corp_large(problem, feedback=feedback, **opts)
    d.info["path"] = "structured"
    d.info["path_reason"] = reason
    return d


def _lyap_of(R: np.ndarray) -> np.ndarray:
    """A well conditioned strict Lyapunov matrix of a Hurwitz ``R`` whose decrease the
    claim builder resolves (:func:`margin_lt` > 0)."""
    from .evidence import lyapunov_evidence

    a = -spectral_abscissa(R)
    for f in (0.5, 0.25, 0.05, 0.0):
        try:
            X = conditioned_block_lyapunov(R, f * a)
        except ValueError:
            continue
        if margin_lt(X @ R + R.T @ X) > 0:
            return X
    for f in (0.5, 0.1, 0.0):
        X = lyapunov_evidence(R, f * a)
        if margin_lt(X @ R + R.T @ X) > 0:
            return X
    raise CertificateError("no Lyapunov matrix proves R Hurwitz in floating point "
                           "(R is too ill-conditioned)")


def _envelope_candidates(problem, feedback, Acl, alpha, how) -> list:
    """Closed-loop Lyapunov matrices proving rate ``alpha`` in floating point, best
    conditioned first; ``[None]`` for ``how="lyapunov"`` (the claim builder's default).

    ``"best"``: the cascade construction, the full conditioning SDP when the loop is small,
    and for badly scaled loops the cascade in balanced coordinates; ``"cascade"``: the
    cascade alone.
    """
    if how == "lyapunov":
        return [None]
    blocks = closed_loop_blocks(problem, feedback, Acl)
    cands = []
    try:
        cands.append(cascade_lyapunov(Acl, blocks, alpha))
    except (ValueError, np.linalg.LinAlgError):
        pass
    if how == "best":
        if Acl.shape[0] <= SDP_BLOCK_MAX:
            try:
                cands.append(conditioned_block_lyapunov(Acl, alpha))
            except ValueError:
                pass
        # badly scaled loops: the same construction in balanced coordinates
        from .numerics import state_scaling

        d, _, _ = state_scaling(Acl)
        if d.max() - d.min() > 10:
            Ab = np.ldexp(Acl, d[None, :] - d[:, None])
            try:
                Xb = cascade_lyapunov(Ab, closed_loop_blocks(problem, feedback, Ab), alpha)
                cands.append(np.ldexp(Xb, -d[None, :] - d[:, None]))
            except (ValueError, np.linalg.LinAlgError):
                pass
    cands = [X for X in cands if margin_lt(X @ Acl + Acl.T @ X + 2 * alpha * X) > 0]

    def kappa_sq(X):
        g, b = _safe_bounds(X)
        return b / g if g > 0 else np.inf

    return sorted(cands, key=kappa_sq)


def _closed_loop_certificate(problem, gains, P, P_R, reg, mu, feedback, Acl, frac, Xc,
                             design_options, solver_attempts):
    """Certificate of a design whose closed loop is proved by ``Xc`` at ``frac`` x the true
    decay (``Xc=None``: the Lyapunov equation); ``(None, None)`` when the bounds fail."""
    alpha = frac * -spectral_abscissa(Acl)
    mats, claims, vals = corp_claims(problem, gains, P, reg, mu, feedback, Acl, frac,
                                     P_R=P_R, Xc=Xc, alpha=alpha if Xc is not None else None)
    if not mats["gamma"][0, 0] > 0:
        return None, None
    cert = Certificate.build(
        kind=f"corp-static-{feedback}",
        title=f"{problem.name}: {feedback} feedback CORP design (thesis ch. 2)",
        matrices=mats, claims=claims,
        problem={"name": problem.name, "N": problem.N, "q": problem.q,
                 "active": problem.active, "passive": problem.passive, "feedback": feedback,
                 "agent_dims": [{"n": a.n, "m": a.m, "p": a.p} for a in problem.agents]},
        provenance={"solvers": solver_versions(), "design_options": design_options,
                    "solver_attempts": solver_attempts},
    )
    return cert, vals
