"""Design for switching topologies (thesis ch. 4, Lemma 4.3.2, Remark 4.3.1).

Observer (4.2) with error dynamics (4.5)::

    eta~' = M_sigma eta~,  M_k = I_N kron S - mu blkdiag(G_i C_wi(k)) - mu (calL_k kron I_q)

:func:`design_switching` runs checks -> regulator equations -> stabilizing gains -> the
averaged observer design (:mod:`~lmicoop.switching.averaged`) -> an exact certificate of
what it designed (:mod:`~lmicoop.switching.periodic`): the averaged condition is an
approximation, not a proof for a given ``mu`` and period. :func:`cascade_lyapunov` joins the
observer and closed-loop certificates; :func:`nonconvergence_certificate` proves that the
observer error does *not* converge when an agent hears nobody and misses a leader mode.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import block_diag

from .. import sdp
from ..claims import Claim, Constraint, number_str
from ..errors import AssumptionError, CertificateError, InputValueError
from ..results import ResultProtocol
from ..validation import Option, parse_options
from ..verification import expr as E
from .averaged import (
    _averaged_claims,
    _round_sig,
    averaged_matrix,
    design_averaged_observer,
    thesis_averaged_matrix,
)
from .periodic import _monodromy_claim, _periodic_claims, _store_durations, periodic_certificate
from .systems import (
    SwitchedSystem,
    _certify,
    _lam_max,
    _segments,
    _spectral_radius,
    _tok,
    closed_loop_system,
    monodromy,
    observer_error_system,
)
from .topology import (
    DwellTimeClass,
    PeriodicSignal,
    SwitchingTimes,
    SwitchingTopology,
    check_switching,
)

__all__ = ["nonconvergence_certificate", "SwitchingDesign", "design_switching", "cascade_lyapunov"]


# ---------------------------------------------------------------------------
# non-convergence (Assumption 4.2.1 violated)
# ---------------------------------------------------------------------------

def nonconvergence_certificate(topology: SwitchingTopology, signal, G, mu: float, agent: int,
                              *, verify_mode: str = "exact"):
    """Exact certificate that the observer error (4.5) does not converge under ``signal``.

    Applies when ``agent`` receives from no other follower in the modes of ``signal`` and
    an eigenvalue pair ``+-j omega`` of ``S`` is measured by it in none of them.  Then agent
    ``i``'s error obeys ``eta~_i' = (S - mu G_i C_wi(sigma)) eta~_i`` and
    ``eta~_i(t) = V e^{S_V t} c`` (``S V = V S_V``, ``C_wi(k) V = 0``, ``S_V + S_V^T = 0``) is a
    solution of constant norm: ``eta~`` does not tend to 0.  All claims are exact equalities
    (decided in exact mode; fast mode cannot decide them).

    Returns
    -------
    (Certificate, VerificationReport)

    Raises
    ------
    AssumptionError
        When the agent does receive from a follower or every leader mode is measured.
    """
    from .topology import signal_modes

    labels = signal_modes(signal)
    topology.require_modes(labels)
    N, q, S = topology.N, topology.q, topology.S
    if not 1 <= agent <= N:
        raise InputValueError(f"agent must be in 1..{N}")
    for k in labels:
        row = topology.follower_laplacian(k)[agent - 1]
        if np.any(row != 0):
            raise AssumptionError(f"agent {agent} receives from a follower in mode {k!r}")
    Cs = np.vstack([topology.Cw_of(k, agent) for k in labels] + [np.zeros((0, q))])
    # invariant subspace of S inside ker Cs: real basis of an eigenvalue pair
    ev, W = np.linalg.eig(S)
    V = None
    for idx in np.argsort(-np.abs(ev.imag)):
        lam, w = ev[idx], W[:, idx]
        if abs(lam.real) > 1e-12:
            continue
        if Cs.size and np.linalg.norm(Cs @ w) > 1e-9:
            continue
        if abs(lam.imag) > 1e-12:
            B = np.column_stack([w.real, w.imag])
        else:
            B = w.real.reshape(-1, 1)
        # snap to the coordinate axes when S is block diagonal (exact claims need exact V)
        B = np.where(np.abs(B) < 1e-12, 0.0, B)
        Q, _ = np.linalg.qr(B)
        Q = np.where(np.abs(Q) < 1e-12, 0.0, Q)
        Q = np.where(np.abs(np.abs(Q) - 1) < 1e-12, np.sign(Q), Q)
        V = Q
        break
    if V is None:
        raise AssumptionError(f"agent {agent} measures every leader mode; no invariant "
                              "unmeasured subspace")
    SV = V.T @ S @ V
    mats = {"S": S, "V": V, "SV": SV, "sel": np.eye(N)[agent - 1:agent]}
    cons = [Constraint("invariant", E.sub(E.matmul(E.mat("S"), E.mat("V")),
                                          E.matmul(E.mat("V"), E.mat("SV"))), "norm<=", "0"),
            Constraint("skew", E.sym(E.mat("SV")), "norm<=", "0"),
            Constraint("full_rank", E.matmul(E.T(E.mat("V")), E.mat("V")), ">", "1/2")]
    for k in labels:
        t = _tok(k)
        mats[f"Lf_{t}"] = topology.follower_laplacian(k)
        cons.append(Constraint(f"deaf_{t}", E.matmul(E.mat("sel"), E.mat(f"Lf_{t}")), "norm<=",
                               "0"))
        C = topology.Cw_of(k, agent)
        if C.size and np.any(C != 0):
            mats[f"Cw_{t}_{agent}"] = C
            cons.append(Constraint(f"unmeasured_{t}", E.matmul(E.mat(f"Cw_{t}_{agent}"),
                                                              E.mat("V")), "norm<=", "0"))
    claim = Claim(
        name=f"agent_{agent}_does_not_converge", reference="Assumption 4.2.1 violated; Fig. 4.6",
        kind="non-convergence",
        statement=(f"agent {agent} receives from no follower in modes {[str(k) for k in labels]} "
                   "(row of calL_k zero) and measures nothing of the leader modes spanned by V "
                   "(C_wi(k) V = 0, S V = V S_V, S_V skew, V^T V > 0): eta~_i(t) = V exp(S_V t) c "
                   "is a solution of (4.5) of constant norm, so eta~ does not converge to 0 "
                   f"(for every G_{agent} and mu)"),
        constraints=tuple(cons))
    cert, ver = _certify("switching-nonconvergence", f"{topology.name}: observer does not "
                         f"converge under {signal}", mats, [claim],
                         {"agent": agent, "modes": [str(k) for k in labels]}, verify_mode)
    return cert, ver


def cascade_lyapunov(cl: SwitchedSystem, obs: SwitchedSystem, signal: PeriodicSignal,
                     Xo: list, alpha_obs: float, K: int):
    """Clock-dependent Lyapunov grid of the closed loop (4.16) from the observer's (Lemma 4.3.3).

    ``A_c(k) = [[A1, A2], [0, M_k]]`` with ``A1`` constant and Hurwitz.  With ``P1`` solving
    ``A1^T P1 + P1 A1 + 2 alpha P1 = -I`` and the observer grid ``X_o``, the grid
    ``X_g = blkdiag(P1, c X_o,g)`` satisfies the step LMIs of the closed loop for
    ``alpha < min(alpha_obs, -abscissa(A1))`` once ``c`` dominates the coupling
    ``h |P1 A2|^2 / m`` (Schur complement); ``c`` is chosen with a factor 4.

    Returns ``(X list, alpha)`` or None when the float margins fail.
    """
    from scipy.linalg import solve_continuous_lyapunov

    segs = _segments(signal)
    no = obs.n
    n = cl.n
    n1 = n - no
    k0 = segs[0][0]
    A1 = cl.floats[k0][:n1, :n1]
    A2 = cl.floats[k0][:n1, n1:]
    a1 = float(np.max(np.linalg.eigvals(A1).real))
    if not a1 < 0:
        return None
    alpha = min(0.9 * alpha_obs, 0.5 * -a1)
    P1 = solve_continuous_lyapunov((A1 + alpha * np.eye(n1)).T, -np.eye(n1))
    P1 = (P1 + P1.T) / 2
    G = len(segs) * K
    worst = 0.0
    for j, (k, d) in enumerate(segs):
        M = obs.floats[k]
        h = d / K
        for s in range(K):
            a, b = j * K + s, (j * K + s + 1) % G
            for at in (a, b):
                F = h * (M.T @ Xo[at] + Xo[at] @ M + 2 * alpha * Xo[at]) + Xo[b] - Xo[a]
                m = -_lam_max(F)
                if m <= 0:
                    return None
                worst = max(worst, h * np.linalg.norm(P1 @ A2, 2) ** 2 / m)
    c = 4.0 * worst + 1e-12
    X = [block_diag(P1, c * Xg) for Xg in Xo]
    return X, alpha


# ---------------------------------------------------------------------------
# the design entry point
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SwitchingDesign(ResultProtocol):
    """A switching-topology CORP design (ch. 4) with its verified certificate.

    Attributes
    ----------
    topology, signal, feedback, mu
    gains : tuple of dict per agent (``K1``, ``K2``, ``G``, and ``H`` for output feedback)
    P : averaged Lyapunov matrix of Lemma 4.3.2
    regulator : tuple of RegulatorSolution
    observer : SwitchedSystem (4.5); closed_loop : SwitchedSystem (4.16)
    R : corrected averaged matrix; R_printed : the printed ``N T S - ...``
    observer_rate, observer_kappa : certified envelope of ``eta~``
    decay_rate, kappa : certified envelope of the closed loop (4.16)
    spectral_radius : float monodromy of (4.5)
    certificate, verification, report, info
    """

    _SUMMARY = (("mu", "mu"), ("observer decay rate", "observer_rate"),
                ("closed-loop decay rate", "decay_rate"), ("kappa", "kappa"),
                ("spectral radius of Phi", "spectral_radius"))

    topology: SwitchingTopology
    signal: PeriodicSignal
    feedback: str
    mu: float
    gains: tuple
    P: np.ndarray
    regulator: tuple
    observer: SwitchedSystem
    closed_loop: SwitchedSystem
    R: np.ndarray
    R_printed: np.ndarray
    observer_rate: float
    observer_kappa: float
    decay_rate: float
    kappa: float
    spectral_radius: float
    certificate: object
    verification: object
    report: object
    info: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        return (f"SwitchingDesign(feedback={self.feedback!r}, N={self.topology.N}, "
                f"mu={self.mu:g}, rho(Phi)={self.spectral_radius:.4g}, "
                f"decay_rate={self.decay_rate:.4g}, verified={self.verification.ok})")


#: options of :func:`design_switching` (name -> default and accepted values)
OPTIONS = {
    "mu": Option(1.5, low=0.0, strict_low=True),
    "gains": Option(None),
    "decay_K": Option(1.0, low=0.0),
    "decay_H": Option(2.0, low=0.0),
    "gain_bound": Option(20.0, low=0.0, strict_low=True),
    "observer_decay": Option(2.0, low=0.0, strict_low=True),
    "decay_fraction": Option(0.5, low=0.0, high=0.99, strict_low=True),
    "steps": Option((2, 4, 8, 16)),
    "verify_mode": Option("exact", choices=("exact", "fast", "auto")),
    "check_assumptions": Option(True),
    "lemma_conditions": Option(True),
}


def design_switching(topology: SwitchingTopology, signal: PeriodicSignal, feedback: str = "state",
                     **options) -> SwitchingDesign:
    """Design (or check given gains) and certify a CORP under periodic switching (ch. 4).

    Flow: checks (Assumptions 2.3.1-2.3.3, 4.2.1, 2.5.1) -> regulator equations and
    ``K2 = U - K1 X`` (4.4) -> ``K1`` (and ``H``) by LMIs -> ``G_i``, ``P`` from the averaged
    LMIs of Lemma 4.3.2 -> exact periodic certificates of the observer error (4.5) and the
    closed loop (4.16) -> verification without a solver.

    Parameters
    ----------
    topology : SwitchingTopology
    signal : PeriodicSignal
    feedback : {"state", "output"}
        Control law (4.3) or (4.25)-(4.26).
    mu : float, default 1.5
    gains : dict, optional
        ``K1``, ``H`` (one matrix or a list per agent), ``G`` (list per agent, ``q x p_i``),
        ``P``; missing ones are designed.
    decay_K, decay_H : float, default 1.0, 2.0
    gain_bound : float, default 20.0
    observer_decay : float, default 2.0
        Largest decay of ``R / T`` tried in the averaged design.
    decay_fraction : float, default 0.5
        Certified decay rates as a fraction of the Floquet rates.
    steps : sequence of int, default (2, 4, 8, 16)
        Grid steps per mode interval of the clock-dependent Lyapunov functions.
    verify_mode : {"exact", "fast", "auto"}, default "exact"
    check_assumptions : bool, default True
    lemma_conditions : bool, default True
        Include the per-agent non-strict conditions of Lemma 4.3.2 in the averaged design.

    Raises
    ------
    AssumptionError, InfeasibleError, SolverError, InputValueError, DimensionError,
    CertificateError (the switched loop is not stable for the given mu / period, or the own
    certificate fails)
    """
    from ..corp.design import _given_gains, _local_gains
    from ..corp.gains import observer_gains
    from ..corp.regulator import solve_regulator
    from ..corp.stabilize import observer_gain, state_feedback_gain
    from ..model.problems import CORP

    o = parse_options(options, OPTIONS, where="design_switching",
                      renamed={"alpha_fraction": "decay_fraction"})
    if not isinstance(topology, SwitchingTopology):
        raise InputValueError("design_switching needs a SwitchingTopology")
    if isinstance(signal, DwellTimeClass | SwitchingTimes):
        raise InputValueError("design_switching needs a PeriodicSignal; certify dwell-time classes"
                              " with dwell_time_certificate")
    segs = _segments(signal)
    topology.require_modes(k for k, _ in segs)
    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    mu, decay_K, decay_H = o["mu"], o["decay_K"], o["decay_H"]
    gain_bound, obs_decay, frac = o["gain_bound"], o["observer_decay"], o["decay_fraction"]
    steps, vmode = tuple(o["steps"]), o["verify_mode"]

    report = check_switching(topology, signal, feedback=feedback)
    if o["check_assumptions"] and not report.ok:
        raise AssumptionError(report.first_failure(), report)

    # gains: reuse the ch. 2 parser on an equivalent static problem (same agents)
    U = topology.union_graph([k for k, _ in segs])
    static = CORP(topology.leader, topology.agents, U, name=topology.name)
    raw = dict(o["gains"] or {})
    Gin = raw.pop("G", None)
    given = _given_gains(static, raw, feedback)
    reg = tuple(solve_regulator(ag, topology.S, who=f"agent {i}")
                for i, ag in enumerate(topology.agents, start=1))
    gains = _local_gains(topology.agents, reg, given, feedback,
                         lambda ag, who: state_feedback_gain(ag.A, ag.B, decay=decay_K, who=who),
                         lambda ag, who: observer_gain(ag.A, ag.Cx, decay=decay_H, who=who))
    info = {}
    if Gin is not None:
        G = observer_gains(static, Gin, rows=[topology.p(i) for i in range(1, topology.N + 1)])
        P = given.get("P")
        if P is None:
            P = _fit_P(topology, signal, G, mu)
        info["observer"] = "given gains"
    else:
        od = design_averaged_observer(topology, signal, mu=mu, gain_bound=gain_bound,
                                      max_decay=obs_decay,
                                      lemma_conditions=o["lemma_conditions"])
        G, P = list(od.G), (given["P"] if "P" in given else od.P)
        info["observer"] = {"decay_R": od.decay_R, "solver_attempts": len(od.attempts)}
    for g, Gi in zip(gains, G):
        g["G"] = np.asarray(Gi, float)
    obs = observer_error_system(topology, G, mu)
    cl = closed_loop_system(topology, gains, mu, feedback, regulator=reg)
    R = averaged_matrix(topology, signal, G, mu)
    R_pr = thesis_averaged_matrix(topology, signal, G, mu)
    rho = _spectral_radius(monodromy(obs, signal))
    if not rho < 1:
        raise CertificateError(
            f"the switched observer (4.5) is not stable under {signal} with mu = {mu:g}: "
            f"spectral radius of the monodromy matrix {rho:.6g} >= 1 (averaged R "
            f"{'is' if np.max(np.linalg.eigvals(R).real) < 0 else 'is not'} Hurwitz: averaging "
            "misleads here)"
        )
    # 1) clock-dependent certificates: observer by SDP, closed loop by the cascade (Lemma 4.3.3)
    mats = dict(cl.matrices)
    tau_names = _store_durations(segs, mats)
    claims = []
    clock = None
    try:
        po = periodic_certificate(obs, signal, decay_fraction=frac, steps=steps,
                                  verify_mode="fast", label="the observer error (4.5)",
                                  method="clock")
        Xo = [po.matrices[f"X{g}"] for g in range(len(segs) * po.steps)]
        casc = cascade_lyapunov(cl, obs, signal, Xo, po.rate, po.steps)
        if casc is not None:
            clock = (po, Xo, casc)
    except CertificateError as exc:
        info["clock_certificate"] = f"not found ({exc}); the monodromy claims carry the proof"
    if clock is not None:
        po, Xo, (Xc, cl_rate) = clock
        for pref, X, alpha, sysm in (("obs_", Xo, po.rate, obs), ("cl_", Xc, cl_rate, cl)):
            lab = "the observer error (4.5)" if pref == "obs_" else \
                f"the closed loop (4.16), {feedback} feedback"
            c = _periodic_claims(pref, sysm, segs, po.steps, X, alpha, 0.0, mats, tau_names,
                                 grow=False, label=lab,
                                 reference=("Lemmas 4.3.1-4.3.2 (exact replacement of the "
                                            "averaging step)" if pref == "obs_" else
                                            "Lemma 4.3.3, Theorems 4.3.4 / 4.4.1, eq. (4.16)"))
            if c is None:  # pragma: no cover - same data as the verified observer certificate
                raise CertificateError("periodic claim could not be rebuilt")
            claims.append(c)
    # 2) monodromy certificates (rigorous expm) of the observer and the closed loop
    mono = {}
    for pref, sysm, lab in (("obs_", obs, "the observer error (4.5)"),
                            ("cl_", cl, f"the closed loop (4.16), {feedback} feedback")):
        c, st, rate, kap, _ = _monodromy_claim(pref, sysm, segs, tau_names, mats, frac, lab)
        if not st:  # pragma: no cover - rho < 1 checked above for the observer
            raise CertificateError(f"{lab} is not stable under {signal}")
        claims.append(c)
        mono[pref] = (rate, kap)
    if clock is not None:
        obs_rate, obs_kappa = po.rate, po.kappa
        cl_rate = clock[2][1]
    else:
        (obs_rate, obs_kappa), (cl_rate, _) = mono["obs_"], mono["cl_"]
    claims.extend(cl.extra_claims)
    claims.extend(_averaged_claims(topology, signal, G, mu, P, mats, tau_names))
    from ..certificate import Certificate

    cert = Certificate.build(
        kind=f"corp-switching-periodic-{feedback}",
        title=f"{topology.name}: {feedback} feedback CORP under periodic switching (thesis ch. 4)",
        matrices=mats, claims=claims,
        problem={"name": topology.name, "N": topology.N, "q": topology.q, "feedback": feedback,
                 "sequence": [str(k) for k, _ in segs],
                 "durations": [number_str(d) for _, d in segs],
                 "modes": [str(k) for k in topology.labels],
                 "agent_dims": [{"n": a.n, "m": a.m, "p": a.p} for a in topology.agents]},
        provenance={"solvers": sdp.solver_versions(), "design_options": {
            "mu": mu, "decay_K": decay_K, "decay_H": decay_H, "gain_bound": gain_bound,
            "observer_decay": obs_decay, "decay_fraction": frac, "steps": list(steps),
            "given_gains": sorted(list(given) + (["G"] if Gin is not None else []))}},
    )
    ver = cert.verify(mode=vmode)
    if not ver.ok:
        raise CertificateError("the design's own certificate does not verify; failing claim(s): "
                               + ", ".join(ver.failed))
    from ..verification.numbers import parse_number

    kappa = (float(parse_number(claims[1].values["kappa"])) if clock is not None
             else float("nan"))
    return SwitchingDesign(
        topology=topology, signal=signal, feedback=feedback, mu=mu, gains=tuple(gains), P=P,
        regulator=reg, observer=obs, closed_loop=cl, R=R, R_printed=R_pr,
        observer_rate=obs_rate, observer_kappa=obs_kappa, decay_rate=cl_rate, kappa=kappa,
        spectral_radius=rho, certificate=cert, verification=ver, report=report,
        info=info | {"clock_steps": po.steps if clock is not None else None,
                     "monodromy_rates": {k.rstrip("_"): v[0] for k, v in mono.items()}})


def _fit_P(topology, signal, G, mu) -> np.ndarray:
    """A ``P`` for the informative averaged claims with given gains (Lyapunov equation)."""
    from scipy.linalg import solve_continuous_lyapunov

    R = averaged_matrix(topology, signal, G, mu) / signal.period
    if _lam_max(R + R.T) < 0:  # P = I proves it (and keeps Lemma 4.3.2's checks exact)
        return np.eye(topology.q)
    if np.max(np.linalg.eigvals(R).real) < 0:
        P = solve_continuous_lyapunov(R.T, -np.eye(topology.q))
        return _round_sig((P + P.T) / 2)
    return np.eye(topology.q)
