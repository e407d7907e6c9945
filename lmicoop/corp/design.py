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
from ..errors import AssumptionError, CertificateError, DimensionError, InputValueError
from ..model.problems import CORP
from ..sdp import solver_versions
from ..validation import check_matrix, check_options, check_scalar
from .checks import CheckReport, check
from .claims import corp_claims
from .closed_loop import closed_loop_matrix
from .gains import observer_gains, per_agent
from .observer import design_observer, fit_lyapunov_for_observer
from .regulator import feedforward_gain, solve_regulator
from .stabilize import observer_gain, spectral_abscissa, state_feedback_gain

__all__ = ["Design", "design_corp"]

_OPTIONS = {
    "mu", "gains", "decay_K", "decay_H", "observer_decay", "gain_bound", "decay_fraction",
    "verify_mode", "check_assumptions", "round_gains",
}


def _round_dyadic(M: np.ndarray, rel: float = 1e-7) -> np.ndarray:
    """Round to a multiple of a power of two ~``rel`` times the largest entry.

    Designed gains come out of an SDP with noise of the order of the solver tolerance
    (entries like ``1e-12`` that should be 0).  Rounding to a dyadic grid is exact in
    binary floating point, so structural zeros become exact zeros and non-strict
    conditions such as Lemma 2.4.3's can hold *exactly*; strict claims keep their margins
    (the certificate is re-verified after rounding).
    """
    M = np.asarray(M, dtype=float)
    amax = float(np.max(np.abs(M))) if M.size else 0.0
    if amax == 0.0:
        return M.copy()
    k = int(np.floor(np.log2(amax * rel)))
    step = 2.0**k
    return np.round(M / step) * step



@dataclass(frozen=True)
class Design:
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

    def __repr__(self) -> str:
        return (f"Design(feedback={self.feedback!r}, N={self.problem.N}, mu={self.mu:g}, "
                f"decay_rate={self.decay_rate:.4g}, kappa={self.kappa:.4g}, "
                f"verified={self.verification.ok})")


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
    mu : float, default 1.0
        Coupling gain of the observer (2.4)-(2.5).
    gains : dict, optional
        User-supplied gains to *check* instead of design: ``K1`` and ``H`` (one matrix
        for all agents or a list per agent), ``G`` (list per agent, ``q x p_i``, None for
        agents without leader measurement), ``P`` (Lyapunov matrix of Lemma 2.4.3).
        Missing ones are designed.
    decay_K, decay_H : float, default 1.0, 2.0
        Decay rates imposed in the LMIs for ``K1`` and ``H``.
    observer_decay : float, default 1.0
        Largest decay rate of ``R`` tried by the observer design (bisection).
    gain_bound : float, default 20.0
        Bound on ``||P G_i||`` in the observer LMIs.
    decay_fraction : float, default 0.5
        Certified decay rate as a fraction of the closed loop's true decay rate.
    verify_mode : {"exact", "fast", "auto"}, default "exact"
    round_gains : bool, default True
        Round designed gains and ``P`` to a dyadic grid (relative 1e-7), which removes
        solver noise so structural zeros are exact (see :func:`_round_dyadic`); the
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
    check_options(options, _OPTIONS, where="design_corp")
    if not isinstance(problem, CORP):
        raise InputValueError("design_corp needs an lmicoop.CORP problem")
    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    mu = check_scalar(options.get("mu", 1.0), name="mu", low=0.0, strict_low=True)
    decay_K = check_scalar(options.get("decay_K", 1.0), name="decay_K", low=0.0)
    decay_H = check_scalar(options.get("decay_H", 2.0), name="decay_H", low=0.0)
    obs_decay = check_scalar(options.get("observer_decay", 1.0), name="observer_decay",
                             low=0.0, strict_low=True)
    gain_bound = check_scalar(options.get("gain_bound", 20.0), name="gain_bound", low=0.0,
                              strict_low=True)
    frac = check_scalar(options.get("decay_fraction", 0.5), name="decay_fraction", low=0.0,
                        high=0.99, strict_low=True)
    vmode = options.get("verify_mode", "exact")
    if vmode not in ("exact", "fast", "auto"):
        raise InputValueError(f"verify_mode must be 'exact', 'fast' or 'auto', got {vmode!r}")

    rounding = bool(options.get("round_gains", True))
    report = check(problem, feedback=feedback)
    if options.get("check_assumptions", True) and not report.ok:
        raise AssumptionError(report.first_failure(), report)
    given = _given_gains(problem, options.get("gains") or {}, feedback)

    reg = tuple(solve_regulator(ag, problem.S, who=f"agent {i}")
                for i, ag in enumerate(problem.agents, start=1))
    K1s = given.get("K1", [None] * problem.N)
    Hs = given.get("H", [None] * problem.N)
    gains = []
    for i, ag in enumerate(problem.agents, start=1):
        K1 = K1s[i - 1]
        if K1 is None:
            K1 = state_feedback_gain(ag.A, ag.B, decay=decay_K, who=f"agent {i}")
            if rounding:
                K1 = _round_dyadic(K1)
        g = {"K1": np.asarray(K1), "K2": feedforward_gain(reg[i - 1], K1), "H": None}
        if feedback == "output":
            H = Hs[i - 1]
            if H is None:
                H = observer_gain(ag.A, ag.Cx, decay=decay_H, who=f"agent {i}")
                if rounding:
                    H = _round_dyadic(H)
            g["H"] = np.asarray(H)
        gains.append(g)
    info = {}
    if "G" in given:
        G = given["G"]
        P = given.get("P")
        if P is None:
            P = fit_lyapunov_for_observer(problem, G, mu)
        info["observer"] = "given gains"
    else:
        od = design_observer(problem, mu=mu, gain_bound=gain_bound, max_decay=obs_decay)
        G, P = od.G, (given.get("P") if "P" in given else od.P)
        if rounding:
            G = tuple(_round_dyadic(Gi) for Gi in G)
            if "P" not in given:
                P = _round_dyadic(P)
        info["observer"] = {"decay_R": od.decay_R, "solver_attempts": len(od.attempts)}
        info["solver_attempts"] = list(od.attempts)[-3:]
    for g, Gi in zip(gains, G):
        g["G"] = np.asarray(Gi)
    Acl = closed_loop_matrix(problem, gains, mu, feedback)
    if not spectral_abscissa(Acl) < 0:
        raise CertificateError(
            f"the closed loop (2.16) is not Hurwitz (spectral abscissa "
            f"{spectral_abscissa(Acl):.4g}); no certificate can be written"
        )
    mats, claims, vals = corp_claims(problem, gains, P, reg, mu, feedback, Acl, frac)
    cert = Certificate.build(
        kind=f"corp-static-{feedback}",
        title=f"{problem.name}: {feedback} feedback CORP design (thesis ch. 2)",
        matrices=mats, claims=claims,
        problem={"name": problem.name, "N": problem.N, "q": problem.q,
                 "active": problem.active, "passive": problem.passive, "feedback": feedback,
                 "agent_dims": [{"n": a.n, "m": a.m, "p": a.p} for a in problem.agents]},
        provenance={"solvers": solver_versions(), "design_options": {
            "mu": mu, "decay_K": decay_K, "decay_H": decay_H, "observer_decay": obs_decay,
            "gain_bound": gain_bound, "decay_fraction": frac,
            "given_gains": sorted(given)}, "solver_attempts": info.get("solver_attempts", [])},
    )
    ver = cert.verify(mode=vmode)
    if not ver.ok:
        raise CertificateError(
            "the design's own certificate does not verify; failing claim(s): "
            + ", ".join(ver.failed)
        )
    return Design(problem=problem, feedback=feedback, mu=mu, gains=tuple(gains), P=P,
                  regulator=reg, closed_loop=Acl, decay_rate=vals["decay_rate"],
                  kappa=vals["kappa"], certificate=cert, verification=ver, report=report,
                  info=info)
