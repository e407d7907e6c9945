"""Claims and evidence of a CORP design (Chapter 2) for its certificate.

Every claim is an inequality over matrices stored in the certificate, written
as an expression tree over the *problem data and gains* (never over derived
numbers), so editing a gain or a data entry changes what is checked.

Claims (names as in the certificate):

``K1_<i>_stabilizes``
    ``A_i + B_i K1_i`` Hurwitz (Remark 2.4.3): ``X > 0``, ``sym(X (A + B K1)) < 0``.
``H_<i>_stabilizes``
    ``A_i + H_i Cx_i`` Hurwitz (eq. (2.24)), output feedback only.
``regulator_<i>``
    Regulator equations (2.3) and ``K2_i = U_i - K1_i X_i`` (2.9) hold to ``tol``.
``lemma_2_4_3_agent_<i>`` (informative)
    ``P rho_i + rho_i^T P <= 0`` — non-strict; decided exactly, reported honestly.
``R_hurwitz``
    Corrected ``R = S - mu sum zeta_i a_i0 G_i Cw_i`` Hurwitz, ``P R + R^T P < 0``.
``observer_lyapunov`` (informative)
    ``(Sigma kron P) M_a + M_a^T (Sigma kron P) < 0``: the Lyapunov function of the
    proof of Lemma 2.4.3 decreases strictly for the active observer error (2.10).
``closed_loop_hurwitz``
    The full closed loop (2.16) is Hurwitz with decay rate ``alpha``:
    ``gamma I < X_c < beta I``, ``X_c A_c + A_c^T X_c + 2 alpha X_c < 0``,
    ``kappa^2 gamma >= beta``; hence ``|x_e(t)| <= kappa e^{-alpha t} |x_e(0)|``.
    This is the claim that proves ``e_i(t) -> 0``.
"""

from __future__ import annotations

import math

import numpy as np

from ..claims import Claim, Constraint, number_str
from ..verification import expr as E
from .evidence import lyapunov_evidence, margin_gt, margin_lt, sel

__all__ = ["corp_claims", "lyapunov_evidence"]



REG_TOL = 1e-9


def _lap(tree: dict) -> dict:
    return {"op": "laplacian", "arg": tree}


def _a0(i: int) -> dict:
    """1x1 tree holding the leader weight ``a_i0`` read from the adjacency matrix."""
    return sel("Adj", [i], [0])


def hurwitz_claim(name: str, ref: str, statement: str, Xname: str, tree, A: np.ndarray,
                  X: np.ndarray, alpha: tuple | None = None, values: dict | None = None) -> Claim:
    """Claim ``X > 0`` and ``sym(X A) (+ 2 alpha X) < 0`` (Lyapunov: ``A`` Hurwitz, with decay
    rate ``alpha`` when ``alpha = (name, value)`` is given), margins from the float data.

    ``tree`` is ``A`` as an expression over the certificate's named matrices; ``Xname`` names
    the stored Lyapunov matrix ``X``.
    """
    F = X @ A + A.T @ X
    dec = E.sym(E.matmul(E.mat(Xname), tree))
    if alpha is not None:
        aname, aval = alpha
        F = F + 2 * aval * X
        dec = E.add(dec, E.kron(E.scale(2, E.mat(aname)), E.mat(Xname)))
    return Claim(name=name, reference=ref, statement=statement, kind="hurwitz",
                 values=values or {},
                 constraints=(Constraint("lyapunov_pos", E.mat(Xname), ">",
                                         number_str(margin_gt(X))),
                              Constraint("lyapunov_decrease", dec, "<",
                                         number_str(margin_lt(F)))))


def decay_claim(name: str, ref: str, statement: str, Xname: str, aname: str, tree,
                A: np.ndarray, fraction: float, mats: dict) -> tuple[Claim, float]:
    """:func:`hurwitz_claim` at ``fraction`` of ``A``'s true decay rate; stores the Lyapunov
    matrix ``Xname`` and the rate ``aname`` in ``mats``; returns the claim and the rate."""
    from .stabilize import spectral_abscissa

    alpha = fraction * -spectral_abscissa(A)
    X = lyapunov_evidence(A, alpha)
    mats[Xname], mats[aname] = X, np.array([[alpha]])
    return hurwitz_claim(name, ref, statement, Xname, tree, A, X, alpha=(aname, alpha),
                         values={"decay_rate": alpha}), alpha


def _safe_bounds(X: np.ndarray) -> tuple[float, float]:
    """``gamma < lambda_min(X)``, ``beta > lambda_max(X)``, tight but robust to rounding.

    ``eigvalsh`` resolves small eigenvalues of an ill-conditioned ``X`` only to about
    ``n eps lambda_max``; ``gamma`` is lowered until a floating-point Cholesky of
    ``X - gamma (1 + 1e-4) I`` succeeds, so the exact check of ``X > gamma I`` has room.
    """
    ev = np.linalg.eigvalsh(X)
    n = X.shape[0]
    gamma = float(ev[0]) * (1 - 1e-5) - 4 * n * np.finfo(float).eps * float(ev[-1])
    for _ in range(200):
        if gamma <= 0:
            break
        try:
            np.linalg.cholesky(X - gamma * (1 + 1e-4) * np.eye(n))
            break
        except np.linalg.LinAlgError:
            gamma *= 0.9
    from .evidence import _jacobi_extreme

    gj = 0.99 * _jacobi_extreme(X, largest=False)
    if gj > gamma:
        gamma = gj
    beta = float(ev[-1]) * (1 + 1e-5)
    return gamma, beta


def _informative_margin(F: np.ndarray) -> str:
    """Claimed margin of an *informative* strict claim: its float margin, or a token
    ``2^-60`` when it does not hold in floating point (the verifier then reports it
    as not holding; an informative claim never blocks a design)."""
    m = margin_lt(F)
    return number_str(m if m > 0 else 2.0**-60)


def corp_claims(problem, gains, P, reg, mu, feedback, Acl, decay_fraction=0.5, *,
                P_R=None, Xc=None, alpha=None):
    """Build ``(matrices, claims, values)`` for a CORP design.

    Parameters
    ----------
    problem : CORP
    gains : list of dict with K1, K2, G (and H)
    P : ndarray, Lyapunov matrix of Lemma 2.4.3
    reg : list of RegulatorSolution
    mu : float
    feedback : {"state", "output"}
    Acl : ndarray, closed loop (2.16) as computed by the design (used for margins only;
        the claim's tree rebuilds it from the stored data)
    decay_fraction : float in (0, 1): certified decay = fraction x true decay of ``Acl``
    P_R : ndarray, optional
        Lyapunov matrix proving ``R`` Hurwitz (stored as ``P_R``); default ``P``.  Lemma
        2.4.3 uses one ``P`` for both, which forces a strict ``P R + R^T P < 0`` only when
        the stacked ``Cw`` has full column rank; a separate ``P_R`` proves ``R`` Hurwitz
        under joint detectability alone.
    Xc, alpha : ndarray, float, optional
        Closed-loop Lyapunov matrix and certified rate (e.g. from
        :func:`lmicoop.corp.envelope.cascade_lyapunov`); default: Lyapunov equation
        at ``alpha = decay_fraction x`` true decay.
    """
    N, q = problem.N, problem.q
    S = problem.S
    mats: dict = {"S": S, "Adj": problem.graph.adjacency, "mu": np.array([[mu]]), "P": P}
    claims = []
    for i, (ag, g, rs) in enumerate(zip(problem.agents, gains, reg), start=1):
        mats.update(agent_matrices(f"_{i}", ag, g, rs))
        if ag.measures_leader:
            mats[f"Cw_{i}"] = ag.Cw
            mats[f"G_{i}"] = g["G"]
        # K1 stabilizes A + B K1 (2.8); H (output feedback) stabilizes A + H Cx (2.24):
        # (gain, factors of the product, its value, matrices stored first, reference)
        gain_blocks = [("K1", ("B", "K1"), ag.A + ag.B @ g["K1"], {}, "Remark 2.4.3 / eq. (2.8)")]
        if feedback == "output":
            gain_blocks.append(("H", ("H", "Cx"), ag.A + g["H"] @ ag.Cx,
                                {"Cx": ag.Cx, "H": g["H"]}, "Section 2.5, eq. (2.24)"))
        for gain, (left, right), Ab, stored, ref in gain_blocks:
            mats.update({f"{k}_{i}": v for k, v in stored.items()})
            xn = f"X{gain[0]}_{i}"
            mats[xn] = Xb = lyapunov_evidence(Ab)
            tree = E.add(E.mat(f"A_{i}"), E.matmul(E.mat(f"{left}_{i}"), E.mat(f"{right}_{i}")))
            claims.append(hurwitz_claim(
                f"{gain}_{i}_stabilizes", ref,
                f"A_{i} + {left}_{i} {right}_{i} is Hurwitz (Lyapunov matrix {xn})", xn, tree,
                Ab, Xb))
        # regulator equations and K2
        claims.append(regulator_claim(f"_{i}", ag, g, rs, S, "eqs. (2.3), (2.9)"))
    # Lemma 2.4.3 per-agent (non-strict, informative)
    active = problem.active
    a0 = problem.graph.leader_weights

    def rho_tree(i):
        if problem.agent(i).measures_leader:
            lead = E.kron(E.mat("mu"), E.kron(_a0(i), E.matmul(E.mat(f"G_{i}"), E.mat(f"Cw_{i}"))))
            return E.sub(E.mat("S"), lead)
        return E.mat("S")

    def rho_float(i):
        ag = problem.agent(i)
        if ag.measures_leader:
            return S - mu * a0[i - 1] * gains[i - 1]["G"] @ ag.Cw
        return S

    for i in active:
        claims.append(Claim(
            name=f"lemma_2_4_3_agent_{i}", reference="Lemma 2.4.3", kind="lmi", informative=True,
            statement=(f"P rho_{i} + rho_{i}^T P <= 0 with rho_{i} = S - mu a_{i}0 G_{i} Cw_{i} "
                       "(non-strict; decided exactly)"),
            constraints=(Constraint("nsd", E.sym(E.matmul(E.mat("P"), rho_tree(i))), "<=", "0"),),
        ))
    # R Hurwitz (corrected R)
    zeta = problem.zeta
    mats["Sigma"] = np.diag(zeta)
    k_of = {i: k for k, i in enumerate(active)}
    meas_act = [i for i in active if problem.agent(i).measures_leader]
    if meas_act:
        lead_sum = E.add(*[
            E.kron(sel("Sigma", [k_of[i]], [k_of[i]]),
                   E.kron(_a0(i), E.matmul(E.mat(f"G_{i}"), E.mat(f"Cw_{i}"))))
            for i in meas_act])
        R_tree = E.sub(E.mat("S"), E.kron(E.mat("mu"), lead_sum))
    else:
        R_tree = E.mat("S")
    R = sum(zeta[k_of[i]] * rho_float(i) for i in active)
    PRn = "P"
    if P_R is None:
        P_R = P
    else:
        PRn = "P_R"
        mats["P_R"] = P_R
    claims.append(Claim(
        name="R_hurwitz", reference="Lemma 2.4.3, eqs. (2.11), (2.15) (R corrected: S, not l S)",
        kind="hurwitz",
        statement=(f"R = S - mu sum_i zeta_i a_i0 G_i Cw_i is Hurwitz: {PRn} > 0 and "
                   f"{PRn} R + R^T {PRn} < 0"),
        constraints=(
            Constraint("P_pos", E.mat(PRn), ">", number_str(margin_gt(P_R))),
            Constraint("lyapunov_decrease", E.sym(E.matmul(E.mat(PRn), R_tree)), "<",
                       number_str(margin_lt(P_R @ R + R.T @ P_R) or 2.0**-60)),
        ),
    ))
    # observer Lyapunov function of the proof of Lemma 2.4.3 (informative)
    nodes = [0] + list(range(1, N + 1))
    Lf_tree = _lap(sel("Adj", nodes[1:], nodes[1:]))
    La_tree = _lap(sel("Adj", active, active))
    l = len(active)
    blocks = [E.kron(E.mat("mu"), E.kron(_a0(i), E.matmul(E.mat(f"G_{i}"), E.mat(f"Cw_{i}"))))
              if problem.agent(i).measures_leader else E.zeros(q, q) for i in active]
    Ma_tree = E.sub(E.sub(E.kron(E.eye(l), E.mat("S")), E.blkdiag(*blocks)),
                    E.kron(E.mat("mu"), E.kron(La_tree, E.eye(q))))
    from scipy.linalg import block_diag

    La = problem.graph.follower_laplacian(active)
    Ma = np.kron(np.eye(l), S) - block_diag(*[S - rho_float(i) for i in active]) \
        - mu * np.kron(La, np.eye(q))
    SP = np.kron(np.diag(zeta), P)
    Fa = SP @ Ma + Ma.T @ SP
    claims.append(Claim(
        name="observer_lyapunov", reference="Lemma 2.4.3, eqs. (2.10), (2.12)-(2.13)",
        kind="lmi", informative=True,
        statement=("V = eta_a~^T (Sigma kron P) eta_a~ decreases strictly along the active "
                   "observer error (2.10): (Sigma kron P) M_a + M_a^T (Sigma kron P) < 0"),
        constraints=(
            Constraint("weight_pos", E.kron(E.mat("Sigma"), E.mat("P")), ">",
                       number_str(margin_gt(SP) or 2.0**-60)),
            Constraint("decrease", E.sym(E.matmul(E.kron(E.mat("Sigma"), E.mat("P")), Ma_tree)),
                       "<", _informative_margin(Fa)),
        ),
    ))
    # full closed loop (2.16)
    ABK = E.blkdiag(*[E.add(E.mat(f"A_{i}"), E.matmul(E.mat(f"B_{i}"), E.mat(f"K1_{i}")))
                      for i in range(1, N + 1)])
    BK2 = E.blkdiag(*[E.matmul(E.mat(f"B_{i}"), E.mat(f"K2_{i}")) for i in range(1, N + 1)])
    all_blocks = [E.kron(E.mat("mu"), E.kron(_a0(i), E.matmul(E.mat(f"G_{i}"),
                                                              E.mat(f"Cw_{i}"))))
                  if problem.agent(i).measures_leader else E.zeros(q, q)
                  for i in range(1, N + 1)]
    M_tree = E.sub(E.sub(E.kron(E.eye(N), E.mat("S")), E.blkdiag(*all_blocks)),
                   E.kron(E.mat("mu"), E.kron(Lf_tree, E.eye(q))))
    nx = sum(a.n for a in problem.agents)
    ne = N * q
    if feedback == "state":
        Acl_tree = E.block([[ABK, BK2], [E.zeros(ne, nx), M_tree]])
    else:
        BK1 = E.blkdiag(*[E.matmul(E.mat(f"B_{i}"), E.mat(f"K1_{i}")) for i in range(1, N + 1)])
        AHC = E.blkdiag(*[E.add(E.mat(f"A_{i}"), E.matmul(E.mat(f"H_{i}"), E.mat(f"Cx_{i}")))
                          for i in range(1, N + 1)])
        Eb = E.blkdiag(*[E.mat(f"E_{i}") for i in range(1, N + 1)])
        Acl_tree = E.block([[ABK, BK1, BK2], [E.zeros(nx, nx), AHC, Eb],
                            [E.zeros(ne, nx), E.zeros(ne, nx), M_tree]])
    abscissa = float(np.max(np.linalg.eigvals(Acl).real))
    if Xc is None:
        alpha = decay_fraction * -abscissa if abscissa < 0 else 0.0
        Xc = lyapunov_evidence(Acl, alpha)
    elif alpha is None:
        raise ValueError("corp_claims: Xc given without its rate alpha")
    ev = np.linalg.eigvalsh(Xc)
    # tight bounds: gamma, beta a relative 1e-5 outside the extreme eigenvalues (the
    # verifier re-proves gamma I < Xc < beta I with the margins below)
    gamma, beta = _safe_bounds(Xc)
    if not gamma > 0:  # the 'lower' constraint fails; the design falls back
        gamma = 2.0**-1000
    kappa = math.sqrt(beta / gamma) * (1 + 1e-9)
    if not math.isfinite(kappa * kappa * gamma):
        kappa = 1e150  # unusable envelope: 'kappa' fails and the design falls back
    n_cl = Acl.shape[0]
    mats.update({"Xc": Xc, "alpha": np.array([[alpha]]), "beta": np.array([[beta]]),
                 "gamma": np.array([[gamma]]), "kappa": np.array([[kappa]])})
    Fdec = Xc @ Acl + Acl.T @ Xc + 2 * alpha * Xc
    claims.append(Claim(
        name="closed_loop_hurwitz", reference="Theorem 2.4.4 / Theorem 2.5.1, eq. (2.16)",
        kind="hurwitz",
        statement=("the closed loop (2.16) in error coordinates is Hurwitz with decay rate alpha: "
                   "gamma I < Xc < beta I, Xc A_c + A_c^T Xc + 2 alpha Xc < 0 and kappa^2 gamma "
                   ">= beta, so |x_e(t)| <= kappa exp(-alpha t) |x_e(0)| and e_i(t) -> 0"),
        values={"decay_rate": alpha, "kappa": kappa},
        constraints=(
            Constraint("lower", E.sub(E.mat("Xc"), E.kron(E.mat("gamma"), E.eye(n_cl))), ">",
                       number_str(0.5e-4 * gamma if gamma > 0 else 2.0**-60)),
            Constraint("upper", E.sub(E.mat("Xc"), E.kron(E.mat("beta"), E.eye(n_cl))), "<",
                       number_str(0.5 * (beta - ev[-1]))),
            Constraint("decrease", E.add(E.sym(E.matmul(E.mat("Xc"), Acl_tree)),
                                         E.kron(E.scale(2, E.mat("alpha")), E.mat("Xc"))), "<",
                       number_str(margin_lt(Fdec) or 2.0**-60)),
            Constraint("kappa", E.sub(E.matmul(E.mat("kappa"), E.mat("kappa"), E.mat("gamma")),
                                      E.mat("beta")), ">=", "0"),
        ),
    ))
    return mats, claims, {"decay_rate": alpha, "kappa": kappa, "abscissa": abscissa}


def regulator_tolerance(ag, g: dict, rs, S: np.ndarray) -> float:
    """Residual tolerance of the regulator claims: at least :data:`REG_TOL`, and 1e-12
    relative to the equations' size (a residual of 1e-9 is rounding noise when entries are
    1e8)."""
    size = max(np.linalg.norm(ag.A) * np.linalg.norm(rs.X), np.linalg.norm(ag.B) *
               np.linalg.norm(rs.U), np.linalg.norm(ag.E), np.linalg.norm(ag.F),
               np.linalg.norm(rs.X) * np.linalg.norm(S),
               np.linalg.norm(g["K1"]) * np.linalg.norm(rs.X), np.linalg.norm(g["K2"]))
    return max(REG_TOL, 1e-12 * float(size))


def regulator_claim(sfx: str, ag, g: dict, rs, S: np.ndarray, reference: str,
                    who: str | None = None) -> Claim:
    """Claim ``regulator{sfx}``: the regulator equations (2.3) and ``K2 = U - K1 X`` (2.9).

    The certificate's matrices ``A{sfx}, B{sfx}, ..., X{sfx}, U{sfx}, K1{sfx}, K2{sfx}`` and
    ``S`` are referenced by name (see :func:`agent_matrices`); ``sfx`` is ``"_3"`` for agent 3
    or ``"_t"`` for an agent type.
    """
    def m(name):
        return E.mat(f"{name}{sfx}")

    r_state = E.sub(E.matmul(m("X"), E.mat("S")), E.add(E.matmul(m("A"), m("X")),
                                                         E.matmul(m("B"), m("U")), m("E")))
    r_out = E.add(E.matmul(m("C"), m("X")), E.matmul(m("D"), m("U")), m("F"))
    r_k2 = E.sub(m("K2"), E.sub(m("U"), E.matmul(m("K1"), m("X"))))
    reg_tol = regulator_tolerance(ag, g, rs, S)
    tol = number_str(reg_tol)
    s = sfx
    return Claim(
        name=f"regulator{sfx}", reference=reference, kind="residual",
        statement=(f"{who + ': ' if who else ''}X{s} S = A{s} X{s} + B{s} U{s} + E{s}, "
                   f"0 = C{s} X{s} + D{s} U{s} + F{s} and K2{s} = U{s} - K1{s} X{s}, each to "
                   f"Frobenius norm <= {reg_tol:.3g}"),
        constraints=(Constraint("state_equation", r_state, "norm<=", tol),
                     Constraint("output_equation", r_out, "norm<=", tol),
                     Constraint("feedforward_gain", r_k2, "norm<=", tol)),
    )


def agent_matrices(sfx: str, ag, g: dict, rs) -> dict:
    """The named matrices an agent's (or type's) regulator claim refers to."""
    return {f"A{sfx}": ag.A, f"B{sfx}": ag.B, f"C{sfx}": ag.C, f"D{sfx}": ag.D,
            f"E{sfx}": ag.E, f"F{sfx}": ag.F, f"K1{sfx}": g["K1"], f"K2{sfx}": g["K2"],
            f"X{sfx}": rs.X, f"U{sfx}": rs.U}
