"""Structure-exploiting CORP design for many agents (Chapter 2 at scale).

:func:`design_corp_large` solves one small SDP per *agent type* (state feedback,
Remark 2.4.3), one ``q x q`` observer SDP with one LMI per measuring type and one for
the averaged matrix ``R`` (Lemma 2.4.3, corrected ``R``), never an ``Nq x Nq`` LMI,
and writes a :class:`~lmicoop.scale.certificate.StructuredCertificate` whose claims
prove the closed loop (2.16) Hurwitz without a dense ``N(n+q)`` Lyapunov matrix:

``K1_t_stabilizes`` (per type)
    ``XK_t > gammaK_t I``, ``XK_t < betaK_t I``,
    ``sym(XK_t (A_t + B_t K1_t)) + 2 alphaK_t XK_t < 0``.
``observer_active_lyapunov``
    ``W_a = Sigma ⊗ P`` (``Sigma = diag(zeta)``): bounds and
    ``sym(W_a M_a) + 2 alpha_a W_a < 0`` for the active block ``M_a`` of
    ``M = I ⊗ S - mu diag(a_i0) blkdiag(G_i Cw_i) - mu (L_f ⊗ I_q)`` (eq. (2.10)),
    a sparse ``lq x lq`` inequality checked by banded Cholesky.
``observer_passive_lyapunov``
    ``W_p = D ⊗ P_p`` with a positive diagonal ``D`` (``D alpha_33 + alpha_33^T D > 0``
    holds because ``alpha_33`` is a nonsingular M-matrix, Lemma 2.4.1).
``observer_triangular``
    ``||M[active, passive]||_F <= 0``: active agents do not listen to passive ones, so
    ``M`` is block lower triangular (eq. (2.16), ``A_c4``).
``closed_loop_cascade``
    ``A_c = [[A + B K1, B K2], [0, M]]`` is block triangular with Hurwitz diagonal
    blocks, hence Hurwitz with decay rate ``alpha = min(block rates)``; with the coupling
    bounds (``c^2 I - C^T C > 0``) and ``kappa_k^2 gamma_k >= beta_k`` it gives
    ``|x_e(t)| <= kappa exp(-alpha_env t) |x_e(0)|`` (cascade lemma, docs/scale.md).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..claims import Claim, Constraint, number_str
from ..corp.claims import agent_matrices, regulator_claim
from ..corp.numerics import round_dyadic
from ..errors import AssumptionError, CertificateError, InputValueError
from ..results import ResultProtocol, plain
from ..validation import Option, check_scalar, parse_options
from ..verification import expr as E
from ..verification import sparse as SX
from .certificate import StructuredCertificate
from .claims import (
    hurwitz_block_claim,
    lyapunov_evidence,
    margin_lt,
    mat,
    norm_claim_parts,
    one,
    rename,
    sparse_norm2_upper,
    weighted_lyapunov_claim,
)
from .observer import (
    design_observer_monolithic,
    design_observer_types,
    diag_block_bounds,
    generalized_rate,
    observer_data,
    observer_matrix,
    qidx,
)
from .problem import LargeCORP, as_large, check_large

__all__ = ["LargeDesign", "design_corp_large", "observer_matrix", "TYPE_OPTIONS"]

#: options of :func:`design_corp_large` (name -> default and accepted values)
TYPE_OPTIONS = {
    "mu": Option(1.0, low=0.0, strict_low=True),
    "decay_K": Option(1.0, low=0.0),
    "decay_H": Option(2.0, low=0.0),
    "observer_decay": Option(1.0, low=0.0, strict_low=True),
    "gain_bound": Option(20.0, low=0.0, strict_low=True),
    "decay_fraction": Option(0.9, low=0.0, high=0.999, strict_low=True),
    "envelope_fraction": Option(0.8, low=0.0, high=0.999, strict_low=True),
    "verify_mode": Option("auto", choices=("auto", "exact", "fast", "none")),
    "check_assumptions": Option(True),
    "round_gains": Option(True),
    "p_max": Option(1e3, low=1.0),
    "observer": Option("types", choices=("types", "monolithic")),
    "observer_rtol": Option(None),
}

_K1_CACHE: dict = {}


def _cached_gain(fn, A, B, decay, who):
    """Per-process memo of the per-type gain SDPs (identical (A, B, decay) -> same gain)."""
    key = (fn.__name__, A.shape, A.tobytes(), B.shape, B.tobytes(), float(decay))
    if key not in _K1_CACHE:
        if len(_K1_CACHE) > 512:
            _K1_CACHE.clear()
        _K1_CACHE[key] = fn(A, B, decay=decay, who=who)
    return _K1_CACHE[key].copy()


@dataclass(frozen=True)
class LargeDesign(ResultProtocol):
    """A structured CORP design with its verified structured certificate.

    Attributes
    ----------
    problem : LargeCORP
    feedback : {"state", "output"}
    mu : float
    type_gains : tuple of dict
        Per agent *type*: ``K1``, ``K2``, ``G`` (and ``H``).
    P, P_passive : ndarray
        Observer Lyapunov matrices (active block, passive block).
    regulator : tuple of RegulatorSolution (per type)
    decay_rate : float
        Certified: every eigenvalue of ``A_c`` (2.16) has real part ``<= -decay_rate``.
    envelope_rate, kappa : float
        Certified ``|x_e(t)| <= kappa exp(-envelope_rate t) |x_e(0)|``.
    certificate : StructuredCertificate
    verification : VerificationReport or None (``verify_mode="none"``)
    report : CheckReport
    timings : dict
        Seconds per stage: checks, synthesis, network, certificate, verify.
    info : dict
    """

    problem: LargeCORP
    feedback: str
    mu: float
    type_gains: tuple
    P: np.ndarray
    P_passive: np.ndarray | None
    regulator: tuple
    decay_rate: float
    envelope_rate: float
    kappa: float
    certificate: StructuredCertificate
    verification: object
    report: object
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    _SUMMARY = (("feedback", "feedback"), ("mu", "mu"), ("certified decay rate", "decay_rate"),
                ("envelope rate", "envelope_rate"), ("kappa", "kappa"))

    @property
    def gains(self) -> tuple:
        """Per agent (0-based index = agent ``i - 1``): that agent's type's gain dict (shared)."""
        return tuple(self.type_gains[int(t)] for t in self.problem.type_of)

    def agent_gains(self, i: int) -> dict:
        """Gains of agent ``i`` (1-based)."""
        return self.type_gains[int(self.problem.type_of[i - 1])]

    def to_dict(self) -> dict:
        """Headline numbers, the gains per *type* with each agent's type, and the hash."""
        d = super().to_dict()
        d.pop("gains", None)
        d["type_gains"] = plain(self.type_gains)
        d["type_of"] = [int(t) for t in self.problem.type_of]
        return d

    def __repr__(self) -> str:
        v = None if self.verification is None else self.verification.ok
        return (f"LargeDesign(feedback={self.feedback!r}, N={self.problem.N}, "
                f"types={len(self.problem.types)}, mu={self.mu:g}, "
                f"decay_rate={self.decay_rate:.4g}, kappa={self.kappa:.4g}, verified={v})")


def design_corp_large(problem, feedback: str = "state", **options) -> LargeDesign:
    """Design a CORP for many agents by agent type and certify it structurally.

    Parameters
    ----------
    problem : LargeCORP or CORP
        A CORP is grouped into types first (:meth:`LargeCORP.from_corp`).
    feedback : {"state", "output"}
        State feedback (2.8) or measurement output feedback (2.23).
    mu : float, default 1.0
        Observer coupling gain of (2.4)-(2.5).
    decay_K, decay_H : float, default 1.0, 2.0
        Decay rates imposed by the per-type LMIs for ``K1`` and ``H``.
    observer_decay : float, default 1.0
        Largest decay of ``R`` tried (per-type observer) or of the network LMI
        (``observer="monolithic"``).
    gain_bound : float, default 20.0
        Bound on ``||P G_t||``.
    decay_fraction : float in (0, 1), default 0.9
        Each block's certified rate is this fraction of the best rate of its Lyapunov
        function (closer to 1: larger rate, thinner margins).
    envelope_fraction : float in (0, 1), default 0.8
        Envelope rate as a fraction of the certified decay rate.
    verify_mode : {"auto", "exact", "fast", "none"}, default "auto"
    check_assumptions : bool, default True
    round_gains : bool, default True
        Dyadic rounding of gains and ``P`` before certification.
    p_max : float, default 1e3
    observer_rtol : float, default 2e-2 (types) / 5e-3 (monolithic)
        Relative tolerance of the bisection on the observer decay rate.
    observer : {"types", "monolithic"}, default "types"
        ``"monolithic"`` designs ``P, G`` with one SDP holding the full ``lq x lq`` network
        LMI (the reference formulation of the benchmark; small N only).

    Returns
    -------
    LargeDesign

    Raises
    ------
    AssumptionError, InfeasibleError, SolverError, InputValueError, CertificateError
    """
    o = parse_options(options, TYPE_OPTIONS, where="design_corp_large")
    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    p = as_large(problem)
    mu, decay_K, decay_H = o["mu"], o["decay_K"], o["decay_H"]
    obs_decay, gain_bound, p_max = o["observer_decay"], o["gain_bound"], o["p_max"]
    frac, efrac = o["decay_fraction"], o["envelope_fraction"]
    vmode, observer, rounding = o["verify_mode"], o["observer"], bool(o["round_gains"])
    timings = {}

    t0 = time.perf_counter()
    report = check_large(p, feedback=feedback)
    if o["check_assumptions"] and not report.ok:
        raise AssumptionError(report.first_failure(), report)
    timings["checks"] = time.perf_counter() - t0

    # ---- per-type synthesis ------------------------------------------------------
    t0 = time.perf_counter()
    from ..corp.regulator import feedforward_gain, solve_regulator
    from ..corp.stabilize import observer_gain, spectral_abscissa, state_feedback_gain

    used = sorted(set(p.type_of.tolist()))
    reg, gains = {}, {}
    for t in used:
        ag = p.types[t]
        reg[t] = solve_regulator(ag, p.S, who=f"agent type {t}")
        K1 = _cached_gain(state_feedback_gain, ag.A, ag.B, decay_K, f"agent type {t}")
        if rounding:
            K1 = round_dyadic(K1)
        g = {"K1": K1, "K2": feedforward_gain(reg[t], K1)}
        if feedback == "output":
            H = _cached_gain(observer_gain, ag.A, ag.Cx, decay_H, f"agent type {t}")
            g["H"] = round_dyadic(H) if rounding else H
        gains[t] = g
    des = design_observer_types if observer == "types" else design_observer_monolithic
    rtol = check_scalar(o["observer_rtol"] or (2e-2 if observer == "types" else 5e-3),
                        name="observer_rtol", low=0.0, high=1.0, strict_low=True)
    Gm, P, obs_rate, attempts = des(p, mu, gain_bound, obs_decay, p_max, rtol)
    if rounding:
        Gm = {t: round_dyadic(G) for t, G in Gm.items()}
        P = round_dyadic(P)
    q = p.q
    for t in used:
        ag = p.types[t]
        gains[t]["G"] = Gm.get(t, np.zeros((q, ag.Cw.shape[0])))
    timings["synthesis"] = time.perf_counter() - t0

    # ---- network Lyapunov functions -----------------------------------------------
    t0 = time.perf_counter()
    G_types = [gains[t]["G"] if t in gains else np.zeros((q, p.types[t].Cw.shape[0]))
               for t in range(len(p.types))]
    M = observer_matrix(p, G_types, mu)
    act0 = np.array(p.active, dtype=np.int64) - 1
    pas0 = np.array(p.passive, dtype=np.int64) - 1
    la, lp = act0.size, pas0.size
    Ia, Ip = qidx(act0, q), qidx(pas0, q)
    zeta = p.zeta
    Ma = M[Ia][:, Ia]
    Wa = sp.kron(sp.diags(zeta), P, format="csr")
    Fa = (Wa @ Ma)
    Fa = (Fa + Fa.T).tocsr()
    alpha_a_star = generalized_rate(Fa, Wa)
    if not alpha_a_star > 0:
        raise CertificateError(
            f"the active observer error (2.10) is not certified by V = eta^T (Sigma ⊗ P) eta "
            f"(best rate {alpha_a_star:.3g} <= 0); try a larger mu or observer_decay")
    alpha_a = frac * alpha_a_star
    wlo, whi = diag_block_bounds(zeta, P)
    marg_a = 0.5 * 2 * alpha_a_star * (1 - frac) * wlo
    Pp = D = None
    if lp:
        Hpp = p.follower_laplacian[pas0][:, pas0].tocsc()
        from scipy.sparse.linalg import spsolve

        x = spsolve(Hpp, np.ones(lp))
        y = spsolve(Hpp.T.tocsc(), np.ones(lp))
        if not (np.all(x > 0) and np.all(y > 0)):
            raise CertificateError("alpha_33 is not a nonsingular M-matrix: some passive agent "
                                   "is not reachable from the active ones (Lemma 2.4.1)")
        D = y / x
        D = D / np.max(D)
        PS = P @ p.S
        if np.max(np.linalg.eigvalsh(PS + PS.T)) <= 1e-12 * np.max(np.abs(P)):
            Pp = P.copy()
        else:
            Pp = lyapunov_evidence(p.S, 1e-3)  # sym(Pp S) <= 2e-3 Pp
            Pp = round_dyadic(Pp)
        Mpp = M[Ip][:, Ip]
        Wp = sp.kron(sp.diags(D), Pp, format="csr")
        Fp = Wp @ Mpp
        Fp = (Fp + Fp.T).tocsr()
        alpha_p_star = generalized_rate(Fp, Wp)
        if not alpha_p_star > 0:
            raise CertificateError(f"the passive observer block is not certified by D ⊗ P_p "
                                   f"(best rate {alpha_p_star:.3g})")
        alpha_p = frac * alpha_p_star
        plo, phi = diag_block_bounds(D, Pp)
        marg_p = 0.5 * 2 * alpha_p_star * (1 - frac) * plo
        Cpa = M[Ip][:, Ia]
    timings["network"] = time.perf_counter() - t0

    # ---- certificate ------------------------------------------------------------------
    t0 = time.perf_counter()
    N = p.N
    mats = {"S": p.S, "mu": one(mu), "P": P}
    smats = {"Adj": p.adjacency, "type_of": sp.csr_matrix(p.type_of.reshape(-1, 1).astype(float)),
             "Sigma": sp.diags(zeta).tocsr(), "ones_a": sp.csr_matrix(np.ones((la, 1)))}
    claims = []
    block_rates = []   # (scalar-name of rate, ...)
    # per gain K (A + B K1) and H (A + H Cx): sqrt(beta/gamma), rate names, (gamma, beta) names
    sq, alpha_names, kappa_cons = {"K": [], "H": []}, {"K": [], "H": []}, {"K": [], "H": []}
    cK_cons = []
    cE_cons = []
    cK_vals, cE_vals = [], []

    def hurwitz_gain(L: str, gain: str, sfx: str, Acl, tree, ref: str, statement: str) -> None:
        """Claim ``{gain}{sfx}_stabilizes``: ``Acl`` is Hurwitz with rate ``alpha{L}{sfx}``
        (``frac`` times its decay), Lyapunov matrix ``X{L}{sfx}``; its data for kappa."""
        a = frac * -spectral_abscissa(Acl)
        X = lyapunov_evidence(Acl, a)
        mats[f"X{L}{sfx}"], mats[f"alpha{L}{sfx}"] = X, one(a)
        cl, gam, bet = hurwitz_block_claim(
            f"{gain}{sfx}_stabilizes", ref, statement, f"X{L}{sfx}", tree, X, Acl, a,
            f"gamma{L}{sfx}", f"beta{L}{sfx}", f"alpha{L}{sfx}")
        mats[f"gamma{L}{sfx}"], mats[f"beta{L}{sfx}"] = one(gam), one(bet)
        claims.append(cl)
        sq[L].append(math.sqrt(bet / gam))
        alpha_names[L].append(f"alpha{L}{sfx}")
        block_rates.append((f"alpha{L}{sfx}", a))
        kappa_cons[L].append((f"gamma{L}{sfx}", f"beta{L}{sfx}"))

    for t in used:
        ag = p.types[t]
        g = gains[t]
        sfx = f"_{t}"
        mats.update(agent_matrices(sfx, ag, g, reg[t]))
        if ag.measures_leader:
            mats[f"Cw{sfx}"] = ag.Cw
            mats[f"G{sfx}"] = g["G"]
        hurwitz_gain("K", "K1", sfx, ag.A + ag.B @ g["K1"],
                     E.add(mat(f"A{sfx}"), E.matmul(mat(f"B{sfx}"), mat(f"K1{sfx}"))),
                     "Remark 2.4.3 / eq. (2.8)",
                     f"A_t + B_t K1_t of agent type {t} is Hurwitz with decay rate alphaK{sfx} "
                     f"(Lyapunov matrix XK{sfx})")
        if feedback == "state":
            Ct = E.matmul(mat(f"B{sfx}"), mat(f"K2{sfx}"))
            con, c = norm_claim_parts("cK", Ct, ag.B @ g["K2"])
        else:
            Ct = E.block([[E.matmul(mat(f"B{sfx}"), mat(f"K1{sfx}")),
                           E.matmul(mat(f"B{sfx}"), mat(f"K2{sfx}"))]])
            con, c = norm_claim_parts("cK", Ct, np.hstack([ag.B @ g["K1"], ag.B @ g["K2"]]))
        cK_cons.append((t, con))
        cK_vals.append(c)
        if feedback == "output":
            mats[f"Cx{sfx}"], mats[f"H{sfx}"] = ag.Cx, g["H"]
            hurwitz_gain("H", "H", sfx, ag.A + g["H"] @ ag.Cx,
                         E.add(mat(f"A{sfx}"), E.matmul(mat(f"H{sfx}"), mat(f"Cx{sfx}"))),
                         "Section 2.5, eq. (2.24)",
                         f"A_t + H_t Cx_t of agent type {t} is Hurwitz with decay rate "
                         f"alphaH{sfx}")
            con, c = norm_claim_parts("cE", mat(f"E{sfx}"), ag.E)
            cE_cons.append((t, con))
            cE_vals.append(c)
        # regulator (2.3), (2.9)
        claims.append(regulator_claim(sfx, ag, g, reg[t], p.S, "eqs. (2.3), (2.9)",
                                      who=f"agent type {t}"))

    # network trees -------------------------------------------------------------------
    F_idx = list(range(1, N + 1))
    lead_blocks = [E.matmul(mat(f"G_{t}"), mat(f"Cw_{t}")) if (t in gains and
                                                            p.types[t].measures_leader)
                   else E.zeros(q, q) for t in range(len(p.types))]
    LEAD = E.matmul(E.kron(SX.diag({"op": "select", "arg": mat("Adj"), "rows": F_idx,
                                    "cols": [0]}), E.eye(q)),
                    SX.blkdiag_index("type_of", *lead_blocks))
    Lf = {"op": "laplacian", "arg": {"op": "select", "arg": mat("Adj"), "rows": F_idx,
                                     "cols": F_idx}}
    M_tree = E.sub(E.sub(E.kron(E.eye(N), mat("S")), E.kron(mat("mu"), LEAD)),
                   E.kron(mat("mu"), E.kron(Lf, E.eye(q))))
    perm = np.concatenate([Ia, Ip]).tolist()
    Mp = SX.permute(M_tree, perm)
    nq, laq = N * q, la * q
    Ma_tree = SX.range_(Mp, (0, laq), (0, laq))
    mats.update({"alpha_a": one(alpha_a), "gamma_a": one(0.5 * wlo), "beta_a": one(1.5 * whi)})
    claims.append(weighted_lyapunov_claim(
        "observer_active_lyapunov", "Lemma 2.4.3, eqs. (2.10), (2.12)-(2.13)",
        "V_a = eta_a~^T (Sigma ⊗ P) eta_a~ decays at rate 2 alpha_a along the active "
        "observer error (2.10): gamma_a I < Sigma ⊗ P < beta_a I and "
        "sym((Sigma ⊗ P) M_a) + 2 alpha_a (Sigma ⊗ P) < 0, M_a the active block of "
        "M = I ⊗ S - mu diag(a_i0) blkdiag(G_i Cw_i) - mu L_f ⊗ I",
        E.kron(mat("Sigma"), mat("P")), Ma_tree, laq, wlo, whi, marg_a, alpha_a, "_a"))
    block_rates.append(("alpha_a", alpha_a))
    if lp:
        smats["Dp"] = sp.diags(D).tocsr()
        mats.update({"Pp": Pp, "alpha_p": one(alpha_p), "gamma_p": one(0.5 * plo),
                     "beta_p": one(1.5 * phi)})
        Mpp_tree = SX.range_(Mp, (laq, nq), (laq, nq))
        claims.append(weighted_lyapunov_claim(
            "observer_passive_lyapunov", "Lemma 2.4.3 (passive part), eq. (2.14)",
            "V_p = eta_p~^T (D ⊗ P_p) eta_p~: gamma_p I < D ⊗ P_p < beta_p I and "
            "sym((D ⊗ P_p) M_pp) + 2 alpha_p (D ⊗ P_p) < 0 for the passive block "
            "M_pp = I ⊗ S - mu (alpha_33 ⊗ I)",
            E.kron(mat("Dp"), mat("Pp")), Mpp_tree, lp * q, plo, phi, marg_p, alpha_p, "_p"))
        block_rates.append(("alpha_p", alpha_p))
        claims.append(Claim(
            name="observer_triangular", reference="eq. (2.16) (A_c4), Assumption 2.3.5",
            kind="structure",
            statement=("M[active, passive] = 0 exactly: no active agent listens to a passive "
                       "one, so M is block lower triangular in the order (active, passive)"),
            constraints=(Constraint("zero_block", SX.range_(Mp, (0, laq), (laq, nq)), "norm<=",
                                    "0"),)))
        Cpa_tree = SX.range_(Mp, (laq, nq), (0, laq))
        s_pa = sparse_norm2_upper(Cpa)
        c_pa = 1.05 * s_pa + 1e-12
        lam_pa = c_pa ** 2 - s_pa ** 2
        mats["c_pa"] = one(c_pa)
        con_pa = Constraint("norm_c_pa", E.sub(E.kron(E.matmul(mat("c_pa"), mat("c_pa")),
                                                      E.eye(laq)),
                                               E.matmul(E.T(Cpa_tree), Cpa_tree)), ">",
                            number_str(0.5 * lam_pa))
    # R (informative, corrected R of Lemma 2.4.3)
    LEADa = SX.range_(SX.permute(LEAD, perm), (0, laq), (0, laq))
    R_tree = E.sub(mat("S"), E.kron(mat("mu"), E.matmul(
        E.kron(E.T(mat("ones_a")), E.eye(q)), E.kron(mat("Sigma"), E.eye(q)), LEADa,
        E.kron(mat("ones_a"), E.eye(q)))))
    _, _, meas, _ = observer_data(p)
    Rf = p.S - mu * sum(d["c"] * gains[t]["G"] @ p.types[t].Cw for t, d in meas.items())
    FR = P @ Rf + Rf.T @ P
    claims.append(Claim(
        name="R_hurwitz", reference="Lemma 2.4.3, eqs. (2.11), (2.15) (R corrected: S, not l S)",
        kind="hurwitz", informative=True,
        statement="R = S - mu sum_i zeta_i a_i0 G_i Cw_i is Hurwitz: P > 0 and P R + R^T P < 0",
        constraints=(
            Constraint("P_pos", mat("P"), ">", number_str(0.5 * np.min(np.linalg.eigvalsh(P)))),
            Constraint("lyapunov_decrease", E.sym(E.matmul(mat("P"), R_tree)), "<",
                       number_str(margin_lt(float(np.max(np.linalg.eigvalsh(FR)))))),
        )))
    # cascade -----------------------------------------------------------------------
    alpha = min(r for _, r in block_rates) * (1 - 1e-9)
    kappa_K = max(sq["K"]) * (1 + 1e-7)
    c_K = max(cK_vals)
    kappa_a = math.sqrt(1.5 * whi / (0.5 * wlo)) * (1 + 1e-7)
    levels = (1 if feedback == "state" else 2) + (1 if lp else 0)
    delta = (1 - efrac) * alpha / levels
    rates = [alpha]
    for _ in range(levels):
        rates.append(rates[-1] - delta)
    # tighten delta a bit so every difference is strictly positive
    dstore = delta * (1 - 1e-6)
    mats.update({"alpha": one(alpha), "kappa_K": one(kappa_K), "c_K": one(c_K),
                 "kappa_a": one(kappa_a), "delta": one(dstore)})
    cons = []

    def ge(name, tree):
        cons.append(Constraint(name, tree, ">=", "0"))

    def kappa_ge(name, k, g, b):  # k^2 gamma >= beta
        ge(name, E.sub(E.matmul(mat(k), mat(k), mat(g)), mat(b)))

    for nm, _ in block_rates:
        ge(f"rate_{nm}", E.sub(mat(nm), mat("alpha")))
    cons.append(Constraint("delta_pos", mat("delta"), ">", number_str(0.5 * dstore)))
    for gname, bname in kappa_cons["K"]:
        kappa_ge(f"kappa_K_{gname}", "kappa_K", gname, bname)
    kappa_ge("kappa_a", "kappa_a", "gamma_a", "beta_a")
    for t, con in cK_cons:
        cons.append(Constraint(f"{con.name}_{t}", rename(con.expr, "cK", "c_K"), ">",
                               con.margin))

    def combine(level, k1, k2, c, out, rin_names):
        """2 delta (kappa_out - k1 - k2) >= k1 k2 c and rin - r_out - delta >= 0."""
        r_out = f"rate_{level}"
        mats[r_out] = one(rates[level])
        for rn in rin_names:
            ge(f"{r_out}_from_{rn}", E.sub(E.sub(mat(rn), mat(r_out)), mat("delta")))
        ge(f"kappa_{out}_combine",
           E.sub(E.matmul(E.scale(2, mat("delta")), E.sub(E.sub(mat(out), mat(k1)), mat(k2))),
                 E.matmul(mat(k1), mat(k2), mat(c))))
        return r_out

    # values for the kappas
    def kcomb(k1, k2, c):
        return (k1 + k2 + k1 * k2 * c / (2 * dstore)) * (1 + 1e-6)

    level = 0
    mats["rate_0"] = one(alpha)
    if lp:
        kappa_p = math.sqrt(1.5 * phi / (0.5 * plo)) * (1 + 1e-7)
        mats["kappa_p"] = one(kappa_p)
        kappa_ge("kappa_p", "kappa_p", "gamma_p", "beta_p")
        cons.append(con_pa)
        level += 1
        kappa_M = kcomb(kappa_a, kappa_p, c_pa)
        mats["kappa_M"] = one(kappa_M)
        rM = combine(level, "kappa_a", "kappa_p", "c_pa", "kappa_M", ["alpha_a", "alpha_p"])
        k_bottom, r_bottom = "kappa_M", [rM]
    else:
        kappa_M = kappa_a
        k_bottom, r_bottom = "kappa_a", ["alpha_a"]
    if feedback == "output":
        kappa_H = max(sq["H"]) * (1 + 1e-7)
        c_E = max(cE_vals)
        mats.update({"kappa_H": one(kappa_H), "c_E": one(c_E)})
        for gname, bname in kappa_cons["H"]:
            kappa_ge(f"kappa_H_{gname}", "kappa_H", gname, bname)
        for t, con in cE_cons:
            cons.append(Constraint(f"{con.name}_{t}", rename(con.expr, "cE", "c_E"), ">",
                                   con.margin))
        level += 1
        kappa_O = kcomb(kappa_H, kappa_M if lp else kappa_a, c_E)
        mats["kappa_O"] = one(kappa_O)
        rO = combine(level, "kappa_H", k_bottom, "c_E", "kappa_O", alpha_names["H"] + r_bottom)
        k_bottom, r_bottom, kb_val = "kappa_O", [rO], kappa_O
    else:
        kb_val = kappa_M
    level += 1
    kappa = kcomb(kappa_K, kb_val, c_K)
    mats["kappa"] = one(kappa)
    r_env = combine(level, "kappa_K", k_bottom, "c_K", "kappa", alpha_names["K"] + r_bottom)
    alpha_env = rates[level]
    claims.append(Claim(
        name="closed_loop_cascade",
        reference="Theorem 2.4.4 / Theorem 2.5.1, eq. (2.16), Remark 2.4.3",
        kind="hurwitz",
        values={"decay_rate": alpha, "envelope_rate": alpha_env, "kappa": kappa},
        statement=("A_c of (2.16) is block upper triangular (x~ | [x^~ |] eta~_a, eta~_p) with "
                   "diagonal blocks certified Hurwitz by the claims K1_t_stabilizes"
                   f"{', H_t_stabilizes' if feedback == 'output' else ''}, "
                   "observer_active_lyapunov"
                   f"{', observer_passive_lyapunov and observer_triangular' if lp else ''}; "
                   "hence every eigenvalue of A_c has real part <= -alpha (decay_rate) and, by "
                   "the cascade lemma with the coupling bounds c_K"
                   f"{', c_E' if feedback == 'output' else ''}{', c_pa' if lp else ''}, "
                   f"|x_e(t)| <= kappa exp(-{r_env} t) |x_e(0)|, so e_i(t) -> 0"),
        constraints=tuple(cons)))
    problem_info = {"name": p.name, "N": N, "q": q, "n_types": len(p.types),
                    "types_used": used, "n_active": la, "n_passive": lp, "feedback": feedback,
                    "type_dims": [{"n": a.n, "m": a.m, "p": a.p} for a in p.types]}
    from ..sdp import solver_versions

    cert = StructuredCertificate.build(
        kind=f"corp-structured-{feedback}",
        title=f"{p.name}: structured {feedback} feedback CORP design ({N} agents, "
              f"{len(used)} types)",
        matrices=mats, sparse_matrices=smats, claims=claims, problem=problem_info,
        provenance={"solvers": solver_versions(), "design_options": {
            "mu": mu, "decay_K": decay_K, "decay_H": decay_H, "observer_decay": obs_decay,
            "gain_bound": gain_bound, "decay_fraction": frac, "envelope_fraction": efrac,
            "observer": observer}, "solver_attempts": list(attempts)[-3:]})
    timings["certificate"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ver = None
    if vmode != "none":
        ver = cert.verify(mode=vmode)
        if not ver.ok:
            raise CertificateError("the design's own structured certificate does not verify; "
                                   "failing claim(s): " + ", ".join(ver.failed))
    timings["verify"] = time.perf_counter() - t0
    tg = tuple(gains.get(t) for t in range(len(p.types)))
    return LargeDesign(
        problem=p, feedback=feedback, mu=mu, type_gains=tg, P=P, P_passive=Pp,
        regulator=tuple(reg.get(t) for t in range(len(p.types))), decay_rate=alpha,
        envelope_rate=alpha_env, kappa=kappa, certificate=cert, verification=ver,
        report=report, timings=timings,
        info={"observer": observer, "observer_rate": obs_rate, "alpha_a_star": alpha_a_star,
              "block_rates": dict(block_rates)})
