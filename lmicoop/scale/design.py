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
from scipy.linalg import solve_continuous_lyapunov

from ..claims import Claim, Constraint, number_str
from ..errors import AssumptionError, CertificateError, InfeasibleError, InputValueError
from ..validation import check_options, check_scalar
from ..verification import expr as E
from ..verification import sparse as SX
from .certificate import StructuredCertificate
from .problem import LargeCORP, as_large, check_large

__all__ = ["LargeDesign", "design_corp_large", "observer_matrix", "TYPE_OPTIONS"]

TYPE_OPTIONS = {
    "mu", "decay_K", "decay_H", "observer_decay", "gain_bound", "decay_fraction",
    "envelope_fraction", "verify_mode", "check_assumptions", "round_gains", "p_max",
    "observer", "observer_rtol",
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


def _round_dyadic(M, rel: float = 1e-7) -> np.ndarray:
    """Round to a dyadic grid ~``rel`` times the largest entry (removes solver noise)."""
    M = np.asarray(M, dtype=float)
    amax = float(np.max(np.abs(M))) if M.size else 0.0
    if amax == 0.0:
        return M.copy()
    step = 2.0 ** int(np.floor(np.log2(amax * rel)))
    return np.round(M / step) * step


@dataclass(frozen=True)
class LargeDesign:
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

    def gains(self, i: int) -> dict:
        """Gains of agent ``i`` (1-based)."""
        return self.type_gains[int(self.problem.type_of[i - 1])]

    def __repr__(self) -> str:
        v = None if self.verification is None else self.verification.ok
        return (f"LargeDesign(feedback={self.feedback!r}, N={self.problem.N}, "
                f"types={len(self.problem.types)}, mu={self.mu:g}, "
                f"decay_rate={self.decay_rate:.4g}, kappa={self.kappa:.4g}, verified={v})")


# --------------------------------------------------------------------------
# network matrices
# --------------------------------------------------------------------------


def observer_matrix(p: LargeCORP, G_types, mu: float) -> sp.csr_matrix:
    """Sparse observer error matrix ``M = I ⊗ S - mu diag(a_i0) blkdiag(G_i Cw_i) - mu L_f ⊗ I``
    (eq. (2.10); all agents, 0-based agent order)."""
    q = p.q
    blocks = []
    for t, ag in enumerate(p.types):
        blocks.append(np.asarray(G_types[t]) @ ag.Cw if ag.measures_leader else np.zeros((q, q)))
    lead = SX._blkdiag_index([sp.csr_matrix(b) for b in blocks], p.type_of)
    a0 = sp.kron(sp.diags(p.leader_weights), sp.identity(q), format="csr")
    M = sp.kron(sp.identity(p.N), p.S, format="csr") - mu * (a0 @ lead) \
        - mu * sp.kron(p.follower_laplacian, sp.identity(q), format="csr")
    return M.tocsr()


def _qidx(agents0, q):
    a = np.asarray(agents0, dtype=np.int64)
    return (a[:, None] * q + np.arange(q)[None, :]).ravel()


def _gen_rate(F: sp.csr_matrix, W: sp.csr_matrix) -> float:
    """Largest ``alpha`` with ``F + 2 alpha W < 0`` (``F`` symmetric negative definite,
    ``W`` positive definite block diagonal): ``-lambda_max(F, W) / 2``."""
    from scipy.sparse.linalg import eigsh

    n = F.shape[0]
    if n <= 600:
        from scipy.linalg import eigh

        lam = eigh(F.toarray(), W.toarray(), eigvals_only=True)
        return -float(np.max(lam)) / 2
    vals = eigsh(F.tocsc(), k=1, M=W.tocsc(), sigma=0.0, which="LM",
                 return_eigenvectors=False, tol=1e-10)
    lam = float(np.max(vals))
    return -lam / 2


def _lam_min_diag_blocks(D: np.ndarray, P: np.ndarray):
    ev = np.linalg.eigvalsh(P)
    return float(np.min(D)) * float(ev[0]), float(np.max(D)) * float(ev[-1])


# --------------------------------------------------------------------------
# observer SDPs
# --------------------------------------------------------------------------


def _observer_data(p: LargeCORP):
    act0 = np.array(p.active, dtype=np.int64) - 1
    zeta = p.zeta
    a0 = p.leader_weights
    meas = {}
    relay = False
    for k, i0 in enumerate(act0.tolist()):
        t = int(p.type_of[i0])
        if p.types[t].measures_leader:
            d = meas.setdefault(t, {"lo": math.inf, "hi": -math.inf, "c": 0.0})
            d["lo"] = min(d["lo"], a0[i0])
            d["hi"] = max(d["hi"], a0[i0])
            d["c"] += zeta[k] * a0[i0]
        else:
            relay = True
    return act0, zeta, meas, relay


def _design_observer_types(p: LargeCORP, mu, gain_bound, max_decay, p_max, rtol=2e-2):
    """Lemma 2.4.3 LMIs per measuring *type* (endpoints of its leader weights) + R."""
    import cvxpy as cp

    from .. import sdp

    q = p.q
    S = p.S
    _, _, meas, relay = _observer_data(p)
    eps = 1e-7
    attempts = []

    def attempt(beta):
        P = cp.Variable((q, q), symmetric=True)
        Y = {t: cp.Variable((q, p.types[t].Cw.shape[0])) for t in meas}
        cons = [P >> np.eye(q), P << p_max * np.eye(q)]
        avg = P @ S
        for t, d in meas.items():
            Cw = p.types[t].Cw
            for a in sorted({d["lo"], d["hi"]}):
                cons.append(sdp.sym(P @ S - mu * a * (Y[t] @ Cw)) << 0)
            avg = avg - mu * d["c"] * (Y[t] @ Cw)
            pi = Cw.shape[0]
            cons.append(cp.bmat([[gain_bound * np.eye(q), Y[t]],
                                 [Y[t].T, gain_bound * np.eye(pi)]]) >> 0)
        if relay:
            cons.append(sdp.sym(P @ S) << 0)
        cons.append(sdp.lmi_lt(2 * avg + 2 * beta * P, eps))
        res = sdp.solve(cp.Minimize(cp.trace(P)), cons,
                        variables={"P": P, **{f"Y{t}": Y[t] for t in meas}})
        attempts.extend(res.attempts)
        if not res.ok:
            return None
        Pv = (res.values["P"] + res.values["P"].T) / 2
        G = {t: np.linalg.solve(Pv, res.values[f"Y{t}"]) for t in meas}
        R = S - mu * sum(d["c"] * G[t] @ p.types[t].Cw for t, d in meas.items())
        if np.max(np.linalg.eigvalsh(Pv @ R + R.T @ Pv + 2 * beta * Pv)) >= 0:
            return None
        return G, Pv

    def test(beta):
        out = attempt(beta)
        return out is not None, out

    b = sdp.bisect(test, 0.0, max_decay, rtol=rtol, max_steps=12)
    if b.best is None:
        raise InfeasibleError(f"observer LMIs of Lemma 2.4.3 (per type) are infeasible at "
                              f"decay 0 (mu = {mu}); check combined detectability (Assumption "
                              "2.3.4); with relay agents (Cw_i = 0) and S diagonalizable the "
                              "lemma also needs "
                              "col(Cw_active) of full column rank (docs/scale.md)")
    G, P = b.best_payload
    return G, P, b.best, attempts


def _design_observer_monolithic(p: LargeCORP, mu, gain_bound, max_decay, p_max, rtol=5e-3):
    """Reference formulation: ONE SDP with the full ``lq x lq`` network LMI
    ``sym((Sigma ⊗ P) M_a) + 2 alpha (Sigma ⊗ P) < 0`` maximizing ``alpha`` (bisection)."""
    import cvxpy as cp

    from .. import sdp

    q, S = p.q, p.S
    act0, zeta, meas, relay = _observer_data(p)
    la = act0.size
    a0 = p.leader_weights[act0]
    Af = p.follower_adjacency[act0][:, act0]
    La = (sp.diags(np.asarray(Af.sum(axis=1)).ravel()) - Af).toarray()
    Sig = np.diag(zeta)
    types_a = p.type_of[act0]
    eps = 1e-7
    attempts = []

    def attempt(alpha):
        P = cp.Variable((q, q), symmetric=True)
        Y = {t: cp.Variable((q, p.types[t].Cw.shape[0])) for t in meas}
        cons = [P >> np.eye(q), P << p_max * np.eye(q)]
        WM = cp.kron(Sig, P @ S) - mu * cp.kron(Sig @ La, P)
        for t in meas:
            Cw = p.types[t].Cw
            dvec = np.where(types_a == t, zeta * a0, 0.0)
            WM = WM - mu * cp.kron(np.diag(dvec), Y[t] @ Cw)
            d = meas[t]
            for a in sorted({d["lo"], d["hi"]}):
                cons.append(sdp.sym(P @ S - mu * a * (Y[t] @ Cw)) << 0)
            pi = Cw.shape[0]
            cons.append(cp.bmat([[gain_bound * np.eye(q), Y[t]],
                                 [Y[t].T, gain_bound * np.eye(pi)]]) >> 0)
        if relay:
            cons.append(sdp.sym(P @ S) << 0)
        F = WM + WM.T + 2 * alpha * cp.kron(Sig, P)
        cons.append((F + F.T) / 2 << -eps * np.eye(la * q))
        res = sdp.solve(cp.Minimize(cp.trace(P)), cons,
                        variables={"P": P, **{f"Y{t}": Y[t] for t in meas}})
        attempts.extend(res.attempts)
        if not res.ok:
            return None
        Pv = (res.values["P"] + res.values["P"].T) / 2
        return {t: np.linalg.solve(Pv, res.values[f"Y{t}"]) for t in meas}, Pv

    def test(alpha):
        out = attempt(alpha)
        return out is not None, out

    b = sdp.bisect(test, 0.0, max_decay, rtol=rtol, max_steps=14)
    if b.best is None:
        raise InfeasibleError(f"monolithic observer LMI infeasible at decay 0 (mu = {mu})")
    G, P = b.best_payload
    return G, P, b.best, attempts


# --------------------------------------------------------------------------
# certificate construction
# --------------------------------------------------------------------------


def _one(x: float) -> np.ndarray:
    return np.array([[float(x)]])


def _m(name):
    return E.mat(name)


def _margin_lt(lam_max: float) -> float:
    return 0.5 * -lam_max if lam_max < 0 else 0.0


def _hurwitz_block_claim(name, ref, stmt, X, Atree, Xf, Af, alpha, gname, bname, aname):
    """Claim: X > gamma I, X < beta I, sym(X A) + 2 alpha X < 0 (small, dense)."""
    n = Xf.shape[0]
    ev = np.linalg.eigvalsh(Xf)
    gamma, beta = 0.5 * float(ev[0]), 1.5 * float(ev[-1])
    F = Xf @ Af + Af.T @ Xf + 2 * alpha * Xf
    lam = float(np.max(np.linalg.eigvalsh((F + F.T) / 2)))
    claim = Claim(
        name=name, reference=ref, kind="hurwitz", statement=stmt,
        values={"decay_rate": alpha},
        constraints=(
            Constraint("lower", E.sub(_m(X), E.kron(_m(gname), E.eye(n))), ">",
                       number_str(0.25 * ev[0])),
            Constraint("upper", E.sub(E.kron(_m(bname), E.eye(n)), _m(X)), ">",
                       number_str(0.25 * ev[-1])),
            Constraint("decrease", E.add(E.sym(E.matmul(_m(X), Atree)),
                                         E.kron(E.scale(2, _m(aname)), _m(X))), "<",
                       number_str(_margin_lt(lam))),
        ))
    return claim, gamma, beta


def _lyap_evidence(A, alpha):
    n = A.shape[0]
    As = A + alpha * np.eye(n)
    X = solve_continuous_lyapunov(As.T, -np.eye(n))
    X = (X + X.T) / 2
    return X / float(np.max(np.linalg.eigvalsh(X)))


def _norm_claim_parts(cname, Ctree, Cf):
    """Constraint c^2 I - C^T C > 0 and the value of c (small, dense)."""
    s = float(np.linalg.norm(Cf, 2)) if Cf.size else 0.0
    c = 1.05 * s + 1e-12
    n = Cf.shape[1]
    lam = c * c - s * s
    con = Constraint(f"norm_{cname}", E.sub(E.kron(E.matmul(_m(cname), _m(cname)), E.eye(n)),
                                            E.matmul(E.T(Ctree), Ctree)), ">",
                     number_str(0.5 * lam))
    return con, c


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
    check_options(options, TYPE_OPTIONS, where="design_corp_large")
    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    p = as_large(problem)
    mu = check_scalar(options.get("mu", 1.0), name="mu", low=0.0, strict_low=True)
    decay_K = check_scalar(options.get("decay_K", 1.0), name="decay_K", low=0.0)
    decay_H = check_scalar(options.get("decay_H", 2.0), name="decay_H", low=0.0)
    obs_decay = check_scalar(options.get("observer_decay", 1.0), name="observer_decay", low=0.0,
                             strict_low=True)
    gain_bound = check_scalar(options.get("gain_bound", 20.0), name="gain_bound", low=0.0,
                              strict_low=True)
    frac = check_scalar(options.get("decay_fraction", 0.9), name="decay_fraction", low=0.0,
                        high=0.999, strict_low=True)
    efrac = check_scalar(options.get("envelope_fraction", 0.8), name="envelope_fraction",
                         low=0.0, high=0.999, strict_low=True)
    p_max = check_scalar(options.get("p_max", 1e3), name="p_max", low=1.0)
    vmode = options.get("verify_mode", "auto")
    if vmode not in ("auto", "exact", "fast", "none"):
        raise InputValueError(f"verify_mode must be 'auto', 'exact', 'fast' or 'none', got "
                              f"{vmode!r}")
    observer = options.get("observer", "types")
    if observer not in ("types", "monolithic"):
        raise InputValueError(f"observer must be 'types' or 'monolithic', got {observer!r}")
    rounding = bool(options.get("round_gains", True))
    timings = {}

    t0 = time.perf_counter()
    report = check_large(p, feedback=feedback)
    if options.get("check_assumptions", True) and not report.ok:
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
            K1 = _round_dyadic(K1)
        g = {"K1": K1, "K2": feedforward_gain(reg[t], K1)}
        if feedback == "output":
            H = _cached_gain(observer_gain, ag.A, ag.Cx, decay_H, f"agent type {t}")
            g["H"] = _round_dyadic(H) if rounding else H
        gains[t] = g
    des = _design_observer_types if observer == "types" else _design_observer_monolithic
    rtol = check_scalar(options.get("observer_rtol", 2e-2 if observer == "types" else 5e-3),
                        name="observer_rtol", low=0.0, high=1.0, strict_low=True)
    Gm, P, obs_rate, attempts = des(p, mu, gain_bound, obs_decay, p_max, rtol)
    if rounding:
        Gm = {t: _round_dyadic(G) for t, G in Gm.items()}
        P = _round_dyadic(P)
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
    Ia, Ip = _qidx(act0, q), _qidx(pas0, q)
    zeta = p.zeta
    Ma = M[Ia][:, Ia]
    Wa = sp.kron(sp.diags(zeta), P, format="csr")
    Fa = (Wa @ Ma)
    Fa = (Fa + Fa.T).tocsr()
    alpha_a_star = _gen_rate(Fa, Wa)
    if not alpha_a_star > 0:
        raise CertificateError(
            f"the active observer error (2.10) is not certified by V = eta^T (Sigma ⊗ P) eta "
            f"(best rate {alpha_a_star:.3g} <= 0); try a larger mu or observer_decay")
    alpha_a = frac * alpha_a_star
    wlo, whi = _lam_min_diag_blocks(zeta, P)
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
            Pp = _lyap_evidence(p.S, 1e-3)  # sym(Pp S) <= 2e-3 Pp
            Pp = _round_dyadic(Pp)
        Mpp = M[Ip][:, Ip]
        Wp = sp.kron(sp.diags(D), Pp, format="csr")
        Fp = Wp @ Mpp
        Fp = (Fp + Fp.T).tocsr()
        alpha_p_star = _gen_rate(Fp, Wp)
        if not alpha_p_star > 0:
            raise CertificateError(f"the passive observer block is not certified by D ⊗ P_p "
                                   f"(best rate {alpha_p_star:.3g})")
        alpha_p = frac * alpha_p_star
        plo, phi = _lam_min_diag_blocks(D, Pp)
        marg_p = 0.5 * 2 * alpha_p_star * (1 - frac) * plo
        Cpa = M[Ip][:, Ia]
    timings["network"] = time.perf_counter() - t0

    # ---- certificate ------------------------------------------------------------------
    t0 = time.perf_counter()
    N = p.N
    mats = {"S": p.S, "mu": _one(mu), "P": P}
    smats = {"Adj": p.adjacency, "type_of": sp.csr_matrix(p.type_of.reshape(-1, 1).astype(float)),
             "Sigma": sp.diags(zeta).tocsr(), "ones_a": sp.csr_matrix(np.ones((la, 1)))}
    claims = []
    block_rates = []   # (scalar-name of rate, ...)
    kappa_K_cons, alphaK_names = [], []
    sK = []
    cK_cons = []
    cE_cons = []
    cK_vals, cE_vals = [], []
    kH_cons, alphaH_names, sH = [], [], []
    for t in used:
        ag = p.types[t]
        g = gains[t]
        sfx = f"_{t}"
        mats.update({f"A{sfx}": ag.A, f"B{sfx}": ag.B, f"C{sfx}": ag.C, f"D{sfx}": ag.D,
                     f"E{sfx}": ag.E, f"F{sfx}": ag.F, f"K1{sfx}": g["K1"], f"K2{sfx}": g["K2"],
                     f"X{sfx}": reg[t].X, f"U{sfx}": reg[t].U})
        if ag.measures_leader:
            mats[f"Cw{sfx}"] = ag.Cw
            mats[f"G{sfx}"] = g["G"]
        Acl = ag.A + ag.B @ g["K1"]
        ab = -spectral_abscissa(Acl)
        aK = frac * ab
        Xk = _lyap_evidence(Acl, aK)
        mats[f"XK{sfx}"] = Xk
        mats[f"alphaK{sfx}"] = _one(aK)
        tree = E.add(_m(f"A{sfx}"), E.matmul(_m(f"B{sfx}"), _m(f"K1{sfx}")))
        cl, gam, bet = _hurwitz_block_claim(
            f"K1{sfx}_stabilizes", "Remark 2.4.3 / eq. (2.8)",
            f"A_t + B_t K1_t of agent type {t} is Hurwitz with decay rate alphaK{sfx} "
            f"(Lyapunov matrix XK{sfx})", f"XK{sfx}", tree, Xk, Acl, aK, f"gammaK{sfx}",
            f"betaK{sfx}", f"alphaK{sfx}")
        mats[f"gammaK{sfx}"], mats[f"betaK{sfx}"] = _one(gam), _one(bet)
        claims.append(cl)
        sK.append(math.sqrt(bet / gam))
        alphaK_names.append(f"alphaK{sfx}")
        block_rates.append((f"alphaK{sfx}", aK))
        kappa_K_cons.append((f"gammaK{sfx}", f"betaK{sfx}"))
        if feedback == "state":
            Ct = E.matmul(_m(f"B{sfx}"), _m(f"K2{sfx}"))
            con, c = _norm_claim_parts("cK", Ct, ag.B @ g["K2"])
        else:
            Ct = E.block([[E.matmul(_m(f"B{sfx}"), _m(f"K1{sfx}")),
                           E.matmul(_m(f"B{sfx}"), _m(f"K2{sfx}"))]])
            con, c = _norm_claim_parts("cK", Ct, np.hstack([ag.B @ g["K1"], ag.B @ g["K2"]]))
        cK_cons.append((t, con))
        cK_vals.append(c)
        if feedback == "output":
            mats[f"Cx{sfx}"], mats[f"H{sfx}"] = ag.Cx, g["H"]
            Ao = ag.A + g["H"] @ ag.Cx
            aH = frac * -spectral_abscissa(Ao)
            Xh = _lyap_evidence(Ao, aH)
            mats[f"XH{sfx}"], mats[f"alphaH{sfx}"] = Xh, _one(aH)
            tree = E.add(_m(f"A{sfx}"), E.matmul(_m(f"H{sfx}"), _m(f"Cx{sfx}")))
            cl, gam, bet = _hurwitz_block_claim(
                f"H{sfx}_stabilizes", "Section 2.5, eq. (2.24)",
                f"A_t + H_t Cx_t of agent type {t} is Hurwitz with decay rate alphaH{sfx}",
                f"XH{sfx}", tree, Xh, Ao, aH, f"gammaH{sfx}", f"betaH{sfx}", f"alphaH{sfx}")
            mats[f"gammaH{sfx}"], mats[f"betaH{sfx}"] = _one(gam), _one(bet)
            claims.append(cl)
            sH.append(math.sqrt(bet / gam))
            alphaH_names.append(f"alphaH{sfx}")
            block_rates.append((f"alphaH{sfx}", aH))
            kH_cons.append((f"gammaH{sfx}", f"betaH{sfx}"))
            con, c = _norm_claim_parts("cE", _m(f"E{sfx}"), ag.E)
            cE_cons.append((t, con))
            cE_vals.append(c)
        # regulator (2.3), (2.9)
        r_state = E.sub(E.matmul(_m(f"X{sfx}"), _m("S")), E.add(
            E.matmul(_m(f"A{sfx}"), _m(f"X{sfx}")), E.matmul(_m(f"B{sfx}"), _m(f"U{sfx}")),
            _m(f"E{sfx}")))
        r_out = E.add(E.matmul(_m(f"C{sfx}"), _m(f"X{sfx}")),
                      E.matmul(_m(f"D{sfx}"), _m(f"U{sfx}")), _m(f"F{sfx}"))
        r_k2 = E.sub(_m(f"K2{sfx}"), E.sub(_m(f"U{sfx}"),
                                           E.matmul(_m(f"K1{sfx}"), _m(f"X{sfx}"))))
        tol = number_str(1e-9)
        claims.append(Claim(
            name=f"regulator{sfx}", reference="eqs. (2.3), (2.9)", kind="residual",
            statement=(f"regulator equations of agent type {t} and K2 = U - K1 X hold to "
                       "Frobenius norm <= 1e-9"),
            constraints=(Constraint("state_equation", r_state, "norm<=", tol),
                         Constraint("output_equation", r_out, "norm<=", tol),
                         Constraint("feedforward_gain", r_k2, "norm<=", tol))))

    # network trees -------------------------------------------------------------------
    F_idx = list(range(1, N + 1))
    lead_blocks = [E.matmul(_m(f"G_{t}"), _m(f"Cw_{t}")) if (t in gains and
                                                            p.types[t].measures_leader)
                   else E.zeros(q, q) for t in range(len(p.types))]
    LEAD = E.matmul(E.kron(SX.diag({"op": "select", "arg": _m("Adj"), "rows": F_idx,
                                    "cols": [0]}), E.eye(q)),
                    SX.blkdiag_index("type_of", *lead_blocks))
    Lf = {"op": "laplacian", "arg": {"op": "select", "arg": _m("Adj"), "rows": F_idx,
                                     "cols": F_idx}}
    M_tree = E.sub(E.sub(E.kron(E.eye(N), _m("S")), E.kron(_m("mu"), LEAD)),
                   E.kron(_m("mu"), E.kron(Lf, E.eye(q))))
    perm = np.concatenate([Ia, Ip]).tolist()
    Mp = SX.permute(M_tree, perm)
    nq, laq = N * q, la * q
    Ma_tree = SX.range_(Mp, (0, laq), (0, laq))
    Wa_tree = E.kron(_m("Sigma"), _m("P"))
    mats.update({"alpha_a": _one(alpha_a), "gamma_a": _one(0.5 * wlo), "beta_a": _one(1.5 * whi)})
    claims.append(Claim(
        name="observer_active_lyapunov",
        reference="Lemma 2.4.3, eqs. (2.10), (2.12)-(2.13)", kind="hurwitz",
        statement=("V_a = eta_a~^T (Sigma ⊗ P) eta_a~ decays at rate 2 alpha_a along the active "
                   "observer error (2.10): gamma_a I < Sigma ⊗ P < beta_a I and "
                   "sym((Sigma ⊗ P) M_a) + 2 alpha_a (Sigma ⊗ P) < 0, M_a the active block of "
                   "M = I ⊗ S - mu diag(a_i0) blkdiag(G_i Cw_i) - mu L_f ⊗ I"),
        values={"decay_rate": alpha_a},
        constraints=(
            Constraint("lower", E.sub(Wa_tree, E.kron(_m("gamma_a"), E.eye(laq))), ">",
                       number_str(0.25 * wlo)),
            Constraint("upper", E.sub(E.kron(_m("beta_a"), E.eye(laq)), Wa_tree), ">",
                       number_str(0.25 * whi)),
            Constraint("decrease", E.add(E.sym(E.matmul(Wa_tree, Ma_tree)),
                                         E.kron(E.scale(2, _m("alpha_a")), Wa_tree)), "<",
                       number_str(marg_a)),
        )))
    block_rates.append(("alpha_a", alpha_a))
    if lp:
        smats["Dp"] = sp.diags(D).tocsr()
        mats.update({"Pp": Pp, "alpha_p": _one(alpha_p), "gamma_p": _one(0.5 * plo),
                     "beta_p": _one(1.5 * phi)})
        Mpp_tree = SX.range_(Mp, (laq, nq), (laq, nq))
        Wp_tree = E.kron(_m("Dp"), _m("Pp"))
        lpq = lp * q
        claims.append(Claim(
            name="observer_passive_lyapunov", reference="Lemma 2.4.3 (passive part), eq. (2.14)",
            kind="hurwitz",
            statement=("V_p = eta_p~^T (D ⊗ P_p) eta_p~: gamma_p I < D ⊗ P_p < beta_p I and "
                       "sym((D ⊗ P_p) M_pp) + 2 alpha_p (D ⊗ P_p) < 0 for the passive block "
                       "M_pp = I ⊗ S - mu (alpha_33 ⊗ I)"),
            values={"decay_rate": alpha_p},
            constraints=(
                Constraint("lower", E.sub(Wp_tree, E.kron(_m("gamma_p"), E.eye(lpq))), ">",
                           number_str(0.25 * plo)),
                Constraint("upper", E.sub(E.kron(_m("beta_p"), E.eye(lpq)), Wp_tree), ">",
                           number_str(0.25 * phi)),
                Constraint("decrease", E.add(E.sym(E.matmul(Wp_tree, Mpp_tree)),
                                             E.kron(E.scale(2, _m("alpha_p")), Wp_tree)), "<",
                           number_str(marg_p)),
            )))
        block_rates.append(("alpha_p", alpha_p))
        claims.append(Claim(
            name="observer_triangular", reference="eq. (2.16) (A_c4), Assumption 2.3.5",
            kind="structure",
            statement=("M[active, passive] = 0 exactly: no active agent listens to a passive "
                       "one, so M is block lower triangular in the order (active, passive)"),
            constraints=(Constraint("zero_block", SX.range_(Mp, (0, laq), (laq, nq)), "norm<=",
                                    "0"),)))
        Cpa_tree = SX.range_(Mp, (laq, nq), (0, laq))
        s_pa = _sparse_norm2_upper(Cpa)
        c_pa = 1.05 * s_pa + 1e-12
        lam_pa = c_pa ** 2 - s_pa ** 2
        mats["c_pa"] = _one(c_pa)
        con_pa = Constraint("norm_c_pa", E.sub(E.kron(E.matmul(_m("c_pa"), _m("c_pa")),
                                                      E.eye(laq)),
                                               E.matmul(E.T(Cpa_tree), Cpa_tree)), ">",
                            number_str(0.5 * lam_pa))
    # R (informative, corrected R of Lemma 2.4.3)
    LEADa = SX.range_(SX.permute(LEAD, perm), (0, laq), (0, laq))
    R_tree = E.sub(_m("S"), E.kron(_m("mu"), E.matmul(
        E.kron(E.T(_m("ones_a")), E.eye(q)), E.kron(_m("Sigma"), E.eye(q)), LEADa,
        E.kron(_m("ones_a"), E.eye(q)))))
    _, _, meas, _ = _observer_data(p)
    Rf = p.S - mu * sum(d["c"] * gains[t]["G"] @ p.types[t].Cw for t, d in meas.items())
    FR = P @ Rf + Rf.T @ P
    claims.append(Claim(
        name="R_hurwitz", reference="Lemma 2.4.3, eqs. (2.11), (2.15) (R corrected: S, not l S)",
        kind="hurwitz", informative=True,
        statement="R = S - mu sum_i zeta_i a_i0 G_i Cw_i is Hurwitz: P > 0 and P R + R^T P < 0",
        constraints=(
            Constraint("P_pos", _m("P"), ">", number_str(0.5 * np.min(np.linalg.eigvalsh(P)))),
            Constraint("lyapunov_decrease", E.sym(E.matmul(_m("P"), R_tree)), "<",
                       number_str(_margin_lt(float(np.max(np.linalg.eigvalsh(FR)))))),
        )))
    # cascade -----------------------------------------------------------------------
    alpha = min(r for _, r in block_rates) * (1 - 1e-9)
    kappa_K = max(sK) * (1 + 1e-7)
    c_K = max(cK_vals)
    kappa_a = math.sqrt(1.5 * whi / (0.5 * wlo)) * (1 + 1e-7)
    levels = (1 if feedback == "state" else 2) + (1 if lp else 0)
    delta = (1 - efrac) * alpha / levels
    rates = [alpha]
    for _ in range(levels):
        rates.append(rates[-1] - delta)
    # tighten delta a bit so every difference is strictly positive
    dstore = delta * (1 - 1e-6)
    mats.update({"alpha": _one(alpha), "kappa_K": _one(kappa_K), "c_K": _one(c_K),
                 "kappa_a": _one(kappa_a), "delta": _one(dstore)})
    cons = []

    def ge(name, tree):
        cons.append(Constraint(name, tree, ">=", "0"))

    for nm, _ in block_rates:
        ge(f"rate_{nm}", E.sub(_m(nm), _m("alpha")))
    cons.append(Constraint("delta_pos", _m("delta"), ">", number_str(0.5 * dstore)))
    for gname, bname in kappa_K_cons:
        ge(f"kappa_K_{gname}", E.sub(E.matmul(_m("kappa_K"), _m("kappa_K"), _m(gname)), _m(bname)))
    ge("kappa_a", E.sub(E.matmul(_m("kappa_a"), _m("kappa_a"), _m("gamma_a")), _m("beta_a")))
    for t, con in cK_cons:
        cons.append(Constraint(f"{con.name}_{t}", _rename(con.expr, "cK", "c_K"), ">",
                               con.margin))

    def combine(level, k1, k2, c, out, rin_names):
        """2 delta (kappa_out - k1 - k2) >= k1 k2 c and rin - r_out - delta >= 0."""
        r_out = f"rate_{level}"
        mats[r_out] = _one(rates[level])
        for rn in rin_names:
            ge(f"{r_out}_from_{rn}", E.sub(E.sub(_m(rn), _m(r_out)), _m("delta")))
        ge(f"kappa_{out}_combine",
           E.sub(E.matmul(E.scale(2, _m("delta")), E.sub(E.sub(_m(out), _m(k1)), _m(k2))),
                 E.matmul(_m(k1), _m(k2), _m(c))))
        return r_out

    # values for the kappas
    def kcomb(k1, k2, c):
        return (k1 + k2 + k1 * k2 * c / (2 * dstore)) * (1 + 1e-6)

    level = 0
    mats["rate_0"] = _one(alpha)
    if lp:
        kappa_p = math.sqrt(1.5 * phi / (0.5 * plo)) * (1 + 1e-7)
        mats["kappa_p"] = _one(kappa_p)
        ge("kappa_p", E.sub(E.matmul(_m("kappa_p"), _m("kappa_p"), _m("gamma_p")), _m("beta_p")))
        cons.append(con_pa)
        level += 1
        kappa_M = kcomb(kappa_a, kappa_p, c_pa)
        mats["kappa_M"] = _one(kappa_M)
        rM = combine(level, "kappa_a", "kappa_p", "c_pa", "kappa_M", ["alpha_a", "alpha_p"])
        k_bottom, r_bottom = "kappa_M", [rM]
    else:
        kappa_M = kappa_a
        k_bottom, r_bottom = "kappa_a", ["alpha_a"]
    if feedback == "output":
        kappa_H = max(sH) * (1 + 1e-7)
        c_E = max(cE_vals)
        mats.update({"kappa_H": _one(kappa_H), "c_E": _one(c_E)})
        for gname, bname in kH_cons:
            ge(f"kappa_H_{gname}", E.sub(E.matmul(_m("kappa_H"), _m("kappa_H"), _m(gname)),
                                         _m(bname)))
        for t, con in cE_cons:
            cons.append(Constraint(f"{con.name}_{t}", _rename(con.expr, "cE", "c_E"), ">",
                                   con.margin))
        level += 1
        kappa_O = kcomb(kappa_H, kappa_M if lp else kappa_a, c_E)
        mats["kappa_O"] = _one(kappa_O)
        rO = combine(level, "kappa_H", k_bottom, "c_E", "kappa_O", alphaH_names + r_bottom)
        k_bottom, r_bottom, kb_val = "kappa_O", [rO], kappa_O
    else:
        kb_val = kappa_M
    level += 1
    kappa = kcomb(kappa_K, kb_val, c_K)
    mats["kappa"] = _one(kappa)
    r_env = combine(level, "kappa_K", k_bottom, "c_K", "kappa", alphaK_names + r_bottom)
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


def _rename(tree, old, new):
    if isinstance(tree, dict):
        if tree.get("op") == "mat" and tree.get("name") == old:
            return {"op": "mat", "name": new}
        return {k: _rename(v, old, new) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_rename(v, old, new) for v in tree]
    return tree


def _sparse_norm2_upper(C: sp.csr_matrix) -> float:
    """An upper estimate of ||C||_2 (the certificate checks c^2 I - C^T C > 0 rigorously)."""
    if C.nnz == 0:
        return 0.0
    a = abs(C)
    r = float(np.max(np.asarray(a.sum(axis=1)).ravel()))
    c = float(np.max(np.asarray(a.sum(axis=0)).ravel()))
    return math.sqrt(r * c)
