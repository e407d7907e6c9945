"""Robust CORP with a p-copy internal model (thesis Chapter 3).

Control laws
------------
State feedback (3.4) with the estimated error (3.6)::

    u_i = K1_i x_i + K2_i z_i,   z_i' = T1 z_i + T2 e^_i,   e^_i = C_i x_i + D_i u_i + F_i eta_i

Output feedback (3.19) with ``y_i = C*_i x_i`` and ``z_i = col(x^_i, zeta_i)``::

    u_i  = K1_i x^_i + K2_i zeta_i,          e^_i = y_i + F_i eta_i
    x^_i' = (A_i + B_i K1_i + J_i C_i) x^_i + B_i K2_i zeta_i - J_i e^_i + E_i eta_i
    zeta_i' = T1 zeta_i + T2 e^_i + T2 D_i u_i

The controller only knows the nominal matrices; the plant has ``A* = A + dA``,
``B* = B + dB``, ``E* = E + dE`` (3.2) and, after Fig. 3.2, ``C* , D*, F*``.  The
per-agent closed loops are (3.9) and (3.20)::

    (3.9)  A_c = [[A* + B* K1, B* K2], [T2 (C + D K1), T1 + T2 D K2]]
    (3.20) A_c = [[A*, B* K1, B* K2], [-J C*, A + B K1 + J C, B K2], [T2 C*, T2 D K1, T1 + T2 D K2]]

(in (3.20) the measurement ``y = C* x`` carries ``C*``; the thesis prints ``C`` because
its Section 3.5 first assumes ``C`` known).  Both are *affine* in the perturbation,
which is what makes the vertex LMI below a proof for a whole polytope.

What is certified
-----------------
- ``A_nc`` (3.8) and the nominal loop Hurwitz (Remark 3.4.1, (3.22)), with a decay rate;
- (a) the loop with the given perturbation (e.g. (3.27)) Hurwitz, by a Lyapunov matrix;
- (b) the largest ``eps`` (bisected with :func:`lmicoop.sdp.bisect`) such that one
  *common* Lyapunov matrix ``Y_i`` satisfies ``sym(Y_i A_c_i(v)) < 0`` at every vertex
  ``v`` of ``eps * U``: since ``A_c_i`` is affine in the perturbation, the inequality
  then holds on the whole polytope (quadratic stability).  This is a sufficient
  condition only;
- (c) not a certificate but a measurement: the exact limit along each vertex ray
  (for a single direction, the exact robustness limit) from the eigenvalue path and a
  root-crossing refinement, to show how conservative (b) is;
- the regulator-type equations (3.12)/(3.23) for the given perturbation and the
  residual error (3.26) ``e_i(t) -> R_i w(t)`` when ``C, D, F`` are uncertain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import sdp
from ..certificate import Certificate
from ..corp.checks import CheckReport
from ..corp.gains import observer_gains, per_agent
from ..corp.observer import design_observer, fit_lyapunov_for_observer, observer_error_matrix
from ..corp.stabilize import observer_gain, spectral_abscissa
from ..errors import AssumptionError, CertificateError, DimensionError, InputValueError
from ..model.problems import CORP
from ..results import ResultProtocol
from ..validation import Option, check_matrix, check_options, check_scalar, parse_options
from .claims import robust_claims
from .internal_model import InternalModel, internal_model
from .radius import AgentRobustness, certify_common_lyapunov, check_robust, stability_limit_along
from .residual import internal_model_gain, residual_error, robust_closed_loop, stability_keys
from .segment import segment_margin
from .uncertainty import Uncertainty

__all__ = ["RobustDesign", "design_robust_corp"]


#: options of :func:`design_robust_corp` (name -> default and accepted values)
OPTIONS = {
    "mu": Option(1.0, low=0.0, strict_low=True),
    "gains": Option(None),
    "decay": Option(0.5, low=0.0),
    "decay_J": Option(2.0, low=0.0),
    "observer_decay": Option(1.0, low=0.0, strict_low=True),
    "gain_bound": Option(None, low=0.0, strict_low=True),
    "observer_gain_bound": Option(20.0, low=0.0, strict_low=True),
    "decay_fraction": Option(0.5, low=0.0, high=0.99, strict_low=True),
    "verify_mode": Option("exact", choices=("exact", "fast", "auto")),
    "check_assumptions": Option(True),
    "eps_range": Option((0.0, 10.0)),
    "eps_rtol": Option(1e-3, low=0.0, strict_low=True),
    "limit_grid": Option(1200),
    "margin_solvers": Option(("CLARABEL",)),
}


# --------------------------------------------------------------------------------------
# the design
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobustDesign(ResultProtocol):
    """A robust CORP design (Chapter 3) with its verified certificate.

    Attributes
    ----------
    problem : CORP
    feedback : {"state", "output"}
    internal_model : InternalModel
        Of agent 1 (all agents share it when their ``p`` agree).
    internal_models : tuple of InternalModel
        One per agent.
    mu : float
    gains : tuple of dict
        Per agent ``K1``, ``K2``, ``G`` and, for output feedback, ``J``.
    P : ndarray or None
        Lyapunov matrix of Lemma 2.4.3 (observer design).
    nominal_abscissa : tuple of float
        Spectral abscissa of the nominal loop per agent ((3.8) / (3.20) at ``d_w = 0``).
    observer_matrix : ndarray
        ``A_c4``, the observer error matrix of all agents.
    uncertainty : Uncertainty or None
    robustness : tuple of AgentRobustness
        Empty without uncertainty.
    residuals : tuple of (ResidualError or None)
        Residual (3.26) under the given perturbation (None when that loop is unstable).
    eps_certified : float or None
        Smallest certified ``eps`` over the agents (``inf``: no loop is perturbed).
    eps_exact : float or None
        Smallest exact (vertex-ray) limit over the agents.
    certificate : Certificate
    verification : VerificationReport
    report : CheckReport
    info : dict
    """

    _SUMMARY = (("mu", "mu"), ("certified eps (all agents)", "eps_certified"),
                ("certified eps, exact decision", "eps_lower"),
                ("refuted eps (proved unstable)", "eps_refuted"),
                ("exact eps limit", "eps_exact"))

    @property
    def eps_lower(self) -> float | None:
        """Smallest over the agents of the best certified ``eps`` (the exact segment decision
        where one parameter acts, else the common-Lyapunov value); None if an agent has none."""
        if not self.robustness:
            return None
        vals = [r.eps_lower for r in self.robustness]
        return None if any(v is None for v in vals) else min(vals)

    @property
    def eps_refuted(self) -> float | None:
        """Smallest ``eps`` proved to destabilize some agent's loop (None: none found)."""
        vals = [r.eps_refuted for r in self.robustness if r.eps_refuted is not None]
        return min(vals) if vals else None

    problem: CORP
    feedback: str
    internal_model: InternalModel
    internal_models: tuple
    mu: float
    gains: tuple
    P: np.ndarray | None
    nominal_abscissa: tuple
    observer_matrix: np.ndarray
    uncertainty: Uncertainty | None
    robustness: tuple
    residuals: tuple
    eps_certified: float | None
    eps_exact: float | None
    certificate: Certificate
    verification: object
    report: CheckReport
    info: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        eps = "n/a" if self.eps_certified is None else f"{self.eps_certified:.4g}"
        ex = "n/a" if self.eps_exact is None else f"{self.eps_exact:.4g}"
        return (f"RobustDesign(feedback={self.feedback!r}, N={self.problem.N}, "
                f"internal model {self.internal_model.polynomial}, eps certified {eps}, "
                f"exact {ex}, verified={self.verification.ok})")


def _given(problem: CORP, gains: dict, feedback: str, ims) -> dict:
    check_options(gains, {"K1", "K2", "J", "G", "P"}, where="gains")
    N, q = problem.N, problem.q
    out = {}
    if ("K1" in gains) != ("K2" in gains):
        raise InputValueError("gains: give K1 and K2 together (K2 acts on the internal model "
                              "state, it is not the ch. 2 feedforward gain)")
    if "K1" in gains:
        K1s, K2s = per_agent(gains["K1"], N, "K1"), per_agent(gains["K2"], N, "K2")
        for i, (ag, im, K1, K2) in enumerate(zip(problem.agents, ims, K1s, K2s), start=1):
            if K1.shape != (ag.m, ag.n):
                raise DimensionError(f"K1 of agent {i} must be {ag.m}x{ag.n}, got "
                                     f"{K1.shape[0]}x{K1.shape[1]}")
            if K2.shape != (ag.m, im.nz):
                raise DimensionError(f"K2 of agent {i} must be {ag.m}x{im.nz} (n_z = p x deg m "
                                     f"= {im.nz}), got {K2.shape[0]}x{K2.shape[1]}")
        out["K1"], out["K2"] = K1s, K2s
    if "J" in gains:
        Js = per_agent(gains["J"], N, "J")
        for i, (ag, Ji) in enumerate(zip(problem.agents, Js), start=1):
            if Ji.shape == (ag.p, ag.n) and ag.p != ag.n:
                Ji = Ji.T
                Js[i - 1] = Ji
            if Ji.shape != (ag.n, ag.p):
                raise DimensionError(f"J of agent {i} must be {ag.n}x{ag.p}, got "
                                     f"{Ji.shape[0]}x{Ji.shape[1]}")
        out["J"] = Js
    if "G" in gains:
        out["G"] = observer_gains(problem, gains["G"])
    if "P" in gains:
        out["P"] = check_matrix(gains["P"], name="P", shape=(q, q), symmetric=True)
    return out


def _robustness(problem, feedback, ims, gains, unc: Uncertainty, *, eps_lo, eps_hi, rtol,
                grid, solvers) -> tuple:
    keys = stability_keys(feedback)
    out = []
    for i, (ag, g, im) in enumerate(zip(problem.agents, gains, ims), start=1):
        A0 = robust_closed_loop(ag, g, im, feedback)
        giv = unc.given_for(i)
        gabs = glim = None
        if giv:
            Ag = robust_closed_loop(ag, g, im, feedback, giv)
            gabs = spectral_abscissa(Ag)
            if any(k in keys for k in giv):
                glim = stability_limit_along(A0, Ag - A0, t_max=max(eps_hi, 1.0), grid=grid)
        rel = unc.relevant(i, keys)
        if not rel:
            out.append(AgentRobustness(i, gabs, glim, (), math.inf, True, math.inf, None,
                                       (), (), []))
            continue
        verts = unc.vertices(i, keys)
        rays, vlims, vkeep = [], [], []
        for v in verts:
            dv = unc.realize(i, v, 1.0)
            A1 = robust_closed_loop(ag, g, im, feedback, dv) - A0
            rays.append(A1)
            vkeep.append(v)
            if np.any(A1 != 0):
                vlims.append(stability_limit_along(A0, A1, t_max=eps_hi, grid=grid))
        eps_exact = min((lim.t_star for lim in vlims), default=math.inf)
        hi = min(eps_hi, eps_exact)
        steps, Y, eps_c = [], None, None
        if hi > eps_lo:
            b = certify_common_lyapunov(A0, rays, lo=eps_lo, hi=hi, rtol=rtol, solvers=solvers)
            steps = b.steps
            if b.best is not None:
                eps_c, Y = float(b.best), b.best_payload
        seg = None
        if len(rel) == 1:  # one parameter: exact decision along the segment (issue 15)
            gen = unc.generators[rel[0]]
            pert = {k: G for k, G in gen.for_agent(i).items() if k in keys}
            D = robust_closed_loop(ag, g, im, feedback, pert) - A0
            if np.any(D != 0):
                seg = segment_margin(A0, D, low=gen.low, high=gen.high, eps_max=eps_hi)
        out.append(AgentRobustness(i, gabs, glim, tuple(vlims), float(eps_exact), len(rel) <= 1,
                                   eps_c, Y, tuple(vkeep), tuple(rays), steps, seg))
    return tuple(out)


def _exact_limit_entry(r) -> dict:
    """The exact limit of one agent as the certificate's problem record states it.

    A limit found on the searched range is a number (``exact`` as computed); when no vertex
    ray loses stability up to the search bound the limit is not known, only that it lies
    beyond the bound: ``"> 10 (searched up to 10)"`` with ``exact: false`` and the bound in
    ``eps_exact_searched_up_to`` (an unperturbed loop keeps ``inf``, which is exact).
    """
    if math.isfinite(r.eps_exact) or not r.vertex_limits:
        return {"eps_exact_along_vertex_rays": r.eps_exact if math.isfinite(r.eps_exact)
                else "inf", "exact": r.exact}
    bound = min(lim.t_max for lim in r.vertex_limits)
    return {"eps_exact_along_vertex_rays": f"> {bound:g} (searched up to {bound:g})",
            "eps_exact_searched_up_to": bound, "exact": False}


def design_robust_corp(problem: CORP, feedback: str = "state",
                       uncertainty: Uncertainty | None = None, **options) -> RobustDesign:
    """Design (or check given) internal-model gains for the robust CORP (Chapter 3).

    Flow: checks (Assumptions 2.3.1-2.3.5, (3.7), Remark 3.4.1, 3.5.1) -> internal model
    (3.5) -> ``K1, K2`` (LMI with decay on the augmented pair), ``J`` (output feedback),
    ``G_i, P`` (Lemma 2.4.3) -> with an uncertainty: the given perturbation, exact limits
    along the vertex rays, certified ``eps`` (common Lyapunov matrix, bisection), the
    residual error (3.26) -> certificate -> verification without solver.

    Parameters
    ----------
    problem : CORP
        Nominal data (``A_i, B_i, E_i, C_i, D_i, F_i``, ``Cw_i``, digraph).
    feedback : {"state", "output"}
        State feedback (3.4) or output feedback (3.19) with ``y_i = C*_i x_i``.
    uncertainty : Uncertainty, optional
        Perturbation set ``eps U`` and the given perturbation (e.g. (3.27)).
    mu : float, default 1.0
        Observer coupling gain of (2.4)-(2.5).
    gains : dict, optional
        Gains to *check* instead of design: ``K1`` and ``K2`` together (one matrix for
        all agents or a list), ``J``, ``G`` (list per agent, ``q x p_i``), ``P``.
    decay : float, default 0.5
        Decay rate imposed on ``A_nc`` (3.8) when designing ``K1, K2``.
    decay_J : float, default 2.0
        Decay rate of ``A_i + J_i C_i`` when designing ``J``.
    observer_decay, observer_gain_bound : float, default 1.0, 20.0
        Options of :func:`~lmicoop.corp.observer.design_observer`.
    gain_bound : float, optional
        Bound on ``||[K1, K2]||_2`` in the gain LMI (default: minimised, unbounded).
    decay_fraction : float, default 0.5
        Certified decay rate of the nominal loops as a fraction of the true one.
    eps_range : (float, float), default (0.0, 10.0)
        Search interval of the margin ``eps`` (``0 <= lo < hi``); the exact limits are
        searched up to ``hi`` too.
    eps_rtol : float, default 1e-3
        Relative bracket width at which the bisection stops.
    limit_grid : int, default 1200
        Points of the eigenvalue path per ray.
    margin_solvers : tuple of str, default ("CLARABEL",)
        Solvers for the bisection LMIs (an inaccurate answer counts as not verified).
    verify_mode : {"exact", "fast", "auto"}, default "exact"
    check_assumptions : bool, default True

    Returns
    -------
    RobustDesign

    Raises
    ------
    AssumptionError, InfeasibleError, SolverError, DimensionError, InputValueError,
    CertificateError

    Examples
    --------
    >>> import lmicoop as lc  # doctest: +SKIP
    >>> from lmicoop.robust.thesis import ch3_problem, ch3_uncertainty  # doctest: +SKIP
    >>> d = design_robust_corp(ch3_problem(), "output", ch3_uncertainty())  # doctest: +SKIP
    >>> d.verification.ok, d.eps_certified <= d.eps_exact  # doctest: +SKIP
    (True, True)
    """
    o = parse_options(options, OPTIONS, where="design_robust_corp")
    if not isinstance(problem, CORP):
        raise InputValueError("design_robust_corp needs an lmicoop.CORP problem")
    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    if uncertainty is not None:
        if not isinstance(uncertainty, Uncertainty):
            raise InputValueError("uncertainty must be an lmicoop Uncertainty (see "
                                  "Uncertainty.along / Uncertainty.boxes)")
        uncertainty.check_problem(problem)
    mu, decay, decay_J = o["mu"], o["decay"], o["decay_J"]
    obs_decay, obs_bound = o["observer_decay"], o["observer_gain_bound"]
    gain_bound, frac = o["gain_bound"], o["decay_fraction"]
    er = o["eps_range"]
    if not isinstance(er, list | tuple) or len(er) != 2:
        raise InputValueError(f"eps_range must be a pair (lo, hi), got {er!r}")
    eps_lo = check_scalar(er[0], name="eps_range lo")
    eps_hi = check_scalar(er[1], name="eps_range hi")
    if eps_lo < 0 or eps_hi < 0:
        raise InputValueError(f"eps_range ({eps_lo:g}, {eps_hi:g}) is negative: eps scales "
                              "the uncertainty set and must be >= 0")
    if not eps_lo < eps_hi:
        raise InputValueError(f"eps_range needs lo < hi, got ({eps_lo:g}, {eps_hi:g})")
    rtol, grid = o["eps_rtol"], o["limit_grid"]
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 10:
        raise InputValueError(f"limit_grid must be an integer >= 10, got {grid!r}")
    solvers, vmode = tuple(o["margin_solvers"]), o["verify_mode"]

    by_p: dict = {}
    ims = []
    for ag in problem.agents:
        if ag.p not in by_p:
            by_p[ag.p] = internal_model(problem.S, ag.p)
        ims.append(by_p[ag.p])
    report = check_robust(problem, feedback=feedback, ims=ims)
    if o["check_assumptions"] and not report.ok:
        fails = report.failures
        more = "" if len(fails) == 1 else "; also failing: " + ", ".join(f.name for f in fails[1:])
        raise AssumptionError(report.first_failure() + more, report)
    given = _given(problem, o["gains"] or {}, feedback, ims)

    gains = []
    for i, (ag, im) in enumerate(zip(problem.agents, ims), start=1):
        if "K1" in given:
            K1, K2 = given["K1"][i - 1], given["K2"][i - 1]
        else:
            K1, K2 = internal_model_gain(ag, im, decay=decay, gain_bound=gain_bound,
                                         who=f"agent {i}")
        g = {"K1": np.asarray(K1), "K2": np.asarray(K2)}
        if feedback == "output":
            g["J"] = np.asarray(given["J"][i - 1]) if "J" in given else \
                observer_gain(ag.A, ag.C, decay=decay_J, who=f"agent {i}")
        gains.append(g)
    info: dict = {}
    if "G" in given:
        G = given["G"]
        P = given.get("P")
        if P is None:
            P = fit_lyapunov_for_observer(problem, G, mu)
        info["observer"] = "given gains"
    else:
        od = design_observer(problem, mu=mu, gain_bound=obs_bound, max_decay=obs_decay)
        G, P = od.G, given.get("P", od.P)
        info["observer"] = {"decay_R": od.decay_R}
    for g, Gi in zip(gains, G):
        g["G"] = np.asarray(Gi)
    M = observer_error_matrix(problem, G, mu)
    if not spectral_abscissa(M) < 0:
        raise CertificateError(f"the observer error matrix A_c4 is not Hurwitz (abscissa "
                               f"{spectral_abscissa(M):.4g}); no certificate can be written")
    nom = []
    for i, (ag, g, im) in enumerate(zip(problem.agents, gains, ims), start=1):
        for fb in ("state", feedback):
            a = spectral_abscissa(robust_closed_loop(ag, g, im, fb))
            if not a < 0:
                what = "A_nc (3.8)" if fb == "state" else "the nominal loop (3.20)"
                raise CertificateError(f"agent {i}: {what} is not Hurwitz (abscissa {a:.4g}); "
                                       "no certificate can be written")
        nom.append(spectral_abscissa(robust_closed_loop(ag, g, im, feedback)))

    robustness, residuals = (), ()
    if uncertainty is not None:
        robustness = _robustness(problem, feedback, ims, gains, uncertainty, eps_lo=eps_lo,
                                 eps_hi=eps_hi, rtol=rtol, grid=grid, solvers=solvers)
        res = []
        for i, (ag, g, im, rob) in enumerate(zip(problem.agents, gains, ims, robustness),
                                            start=1):
            if rob.given_hurwitz is False:
                res.append(None)
            else:
                res.append(residual_error(ag, g, im, problem.S, feedback,
                                          uncertainty.given_for(i), who=i))
        residuals = tuple(res)

    mats, claims, vals = robust_claims(problem, feedback, ims, gains, mu, P, M, uncertainty,
                                       robustness, residuals, decay_fraction=frac)
    eps_c = None
    eps_x = None
    if robustness:
        cs = [r.eps_certified for r in robustness]
        eps_c = None if any(c is None for c in cs) else min(cs)
        eps_x = min(r.eps_exact for r in robustness)

    def _num(x):
        if x is None:
            return None
        return x if math.isfinite(x) else "inf"

    prob_meta = {
        "name": problem.name, "N": problem.N, "q": problem.q, "feedback": feedback,
        "active": problem.active, "passive": problem.passive,
        "agent_dims": [{"n": a.n, "m": a.m, "p": a.p} for a in problem.agents],
        "internal_model": {"polynomial": ims[0].polynomial,
                           "factors": [list(f) for f in ims[0].factors],
                           "p": [im.p for im in ims]},
    }
    if uncertainty is not None:
        prob_meta["uncertainty"] = {
            "name": uncertainty.name, "kind": uncertainty.kind,
            "parameters": [{"name": gg.name, "low": gg.low, "high": gg.high,
                            "touches": [f"{k}_{a}" for (a, k), _ in gg.matrices]}
                           for gg in uncertainty.generators],
            "note": ("eps * U, U = {sum_k theta_k G_k : theta_k in [low_k, high_k]}; "
                     "robust_margin_i certifies eps_i by a common Lyapunov matrix over "
                     "the vertices (sufficient only)"),
        }
        prob_meta["robustness"] = [
            {"agent": r.agent, "eps_certified": _num(r.eps_certified),
             **_exact_limit_entry(r), "given_abscissa": r.given_abscissa,
             "given_destabilizes": r.given_hurwitz is False,
             "eps_segment": None if r.segment is None else _num(r.segment.certified),
             "eps_refuted": _num(r.eps_refuted)}
            for r in robustness]
        prob_meta["eps_certified"] = _num(eps_c)
    cert = Certificate.build(
        kind=f"robust-corp-{feedback}",
        title=f"{problem.name}: robust {feedback} feedback CORP with internal model (thesis ch. 3)",
        matrices=mats, claims=claims, problem=prob_meta,
        provenance={"solvers": sdp.solver_versions(), "design_options": {
            "mu": mu, "decay": decay, "decay_J": decay_J, "observer_decay": obs_decay,
            "decay_fraction": frac, "eps_range": [eps_lo, eps_hi], "eps_rtol": rtol,
            "limit_grid": grid, "margin_solvers": list(solvers),
            "given_gains": sorted(given)}},
    )
    ver = cert.verify(mode=vmode)
    if not ver.ok:
        raise CertificateError("the design's own certificate does not verify; failing "
                               "claim(s): " + ", ".join(ver.failed))
    return RobustDesign(problem=problem, feedback=feedback, internal_model=ims[0],
                        internal_models=tuple(ims), mu=mu, gains=tuple(gains), P=P,
                        nominal_abscissa=tuple(nom), observer_matrix=M,
                        uncertainty=uncertainty, robustness=robustness, residuals=residuals,
                        eps_certified=eps_c, eps_exact=eps_x, certificate=cert,
                        verification=ver, report=report, info=info)
