"""The claims of a robust CORP certificate (ch. 3): closed loops Hurwitz, observer, residual.

Each claim is an expression tree over the named matrices of the certificate (agent data,
internal model, gains, perturbation directions), so the kernel verifier rebuilds every
closed loop of (3.9) / (3.20) at the stored perturbation and decides it exactly.
"""

from __future__ import annotations

import math

import numpy as np

from ..claims import Claim, Constraint, number_str
from ..corp.claims import decay_claim, hurwitz_claim
from ..corp.evidence import lyapunov_evidence, margin_gt, margin_lt, sel
from ..model.problems import CORP
from ..verification import expr as E
from .residual import robust_closed_loop, stability_keys
from .uncertainty import Uncertainty

__all__ = []


# --------------------------------------------------------------------------------------
# certificate claims
# --------------------------------------------------------------------------------------
def _matpow(name: str, k: int, q: int) -> dict:
    if k == 0:
        return E.eye(q)
    if k == 1:
        return E.mat(name)
    return E.matmul(*[E.mat(name)] * k)


def _loop_tree(i: int, feedback: str, p: int, pert: dict) -> dict:
    """Tree of ``A_c_i`` (3.9)/(3.20) with perturbation trees ``pert[key]`` (or absent)."""
    def star(key):
        base = E.mat(f"{key}_{i}")
        return E.add(base, pert[key]) if pert.get(key) is not None else base

    A, B, C, D = (E.mat(f"{k}_{i}") for k in "ABCD")
    K1, K2 = E.mat(f"K1_{i}"), E.mat(f"K2_{i}")
    T1 = E.kron(E.eye(p), E.mat("gamma"))
    T2 = E.kron(E.eye(p), E.mat("beta"))
    As, Bs = star("A"), star("B")
    if feedback == "state":
        return E.block([
            [E.add(As, E.matmul(Bs, K1)), E.matmul(Bs, K2)],
            [E.matmul(T2, E.add(C, E.matmul(D, K1))), E.add(T1, E.matmul(T2, D, K2))],
        ])
    J = E.mat(f"J_{i}")
    Cs = star("C")
    return E.block([
        [As, E.matmul(Bs, K1), E.matmul(Bs, K2)],
        [E.neg(E.matmul(J, Cs)), E.add(A, E.matmul(B, K1), E.matmul(J, C)), E.matmul(B, K2)],
        [E.matmul(T2, Cs), E.matmul(T2, D, K1), E.add(T1, E.matmul(T2, D, K2))],
    ])


def _observer_tree(problem: CORP) -> dict:
    """``I kron S - mu blkdiag(a_i0 G_i Cw_i) - mu (L_f kron I_q)`` (eqs. (2.10), (2.14))."""
    N, q = problem.N, problem.q
    blocks = []
    for i, ag in enumerate(problem.agents, start=1):
        if ag.measures_leader:
            blocks.append(E.kron(E.mat("mu"), E.kron(sel("Adj", [i], [0]),
                                                     E.matmul(E.mat(f"G_{i}"),
                                                              E.mat(f"Cw_{i}")))))
        else:
            blocks.append(E.zeros(q, q))
    Lf = {"op": "laplacian", "arg": sel("Adj", list(range(1, N + 1)), list(range(1, N + 1)))}
    return E.sub(E.sub(E.kron(E.eye(N), E.mat("S")), E.blkdiag(*blocks)),
                 E.kron(E.mat("mu"), E.kron(Lf, E.eye(q))))


def _tol(*norms: float) -> float:
    return 1e-9 * max(1.0, *norms)


def robust_claims(problem: CORP, feedback: str, ims, gains, mu: float, P, observer_M,
                  uncertainty: Uncertainty | None, robustness, residuals, *,
                  decay_fraction: float = 0.5) -> tuple[dict, list, dict]:
    """``(matrices, claims, values)`` of a robust CORP certificate (see module docstring).

    Every claim is an inequality or residual over the stored nominal data, gains,
    internal model and perturbation generators, so tampering with any of them (or with
    ``eps_i``, or with a Lyapunov matrix) changes what the verifier checks.
    """
    S = problem.S
    q = problem.q
    im0 = ims[0]
    d = im0.degree
    mats: dict = {"S": S, "gamma": im0.gamma, "beta": im0.beta,
                  "mcoef": np.array([[float(c) for c in im0.coefficients]]),
                  "Adj": problem.graph.adjacency, "mu": np.array([[mu]])}
    if P is not None:
        mats["P"] = P
    claims: list = []
    values: dict = {}
    # internal model: companion of the minimal polynomial, m(S) = 0
    if d > 1:
        comp = E.block([[E.zeros(d - 1, 1), E.eye(d - 1)],
                        [E.neg(sel("mcoef", [0], [0])),
                         E.neg(sel("mcoef", [0], list(range(1, d))))]])
        unit = E.block([[E.zeros(d - 1, 1)], [E.eye(1)]])
    else:
        comp, unit = E.neg(E.mat("mcoef")), E.eye(1)
    mS = E.add(_matpow("S", d, q), *[E.kron(sel("mcoef", [0], [k]), _matpow("S", k, q))
                                     for k in range(d)])
    sn = float(np.linalg.norm(S, 2)) if S.size else 0.0
    tol_m = _tol(sn**d, *(abs(float(c)) * sn**k for k, c in enumerate(im0.coefficients)))
    claims.append(Claim(
        name="internal_model", reference="eq. (3.5), Remark 3.4.1", kind="residual",
        statement=(f"gamma is the companion matrix of m(s) = {im0.polynomial} (coefficients "
                   "mcoef), beta the last unit vector, and m(S) = 0; T1 = I_p kron gamma and "
                   "T2 = I_p kron beta enter every closed-loop claim"),
        constraints=(Constraint("companion", E.sub(E.mat("gamma"), comp), "norm<=", "1e-12"),
                     Constraint("input_vector", E.sub(E.mat("beta"), unit), "norm<=", "1e-12"),
                     Constraint("annihilates_S", mS, "norm<=", number_str(tol_m)))))
    # observer error dynamics (2.10), (2.14)
    for i, ag in enumerate(problem.agents, start=1):
        if ag.measures_leader:
            mats[f"Cw_{i}"] = ag.Cw
            mats[f"G_{i}"] = gains[i - 1]["G"]
    XO = lyapunov_evidence(observer_M)
    mats["XO"] = XO
    claims.append(hurwitz_claim(
        "observer_error_hurwitz", "Lemma 2.4.3, eqs. (2.10), (2.14); A_c4 of Section 3.4",
        "the distributed observer error matrix A_c4 (all agents) is Hurwitz, so eta_i -> w",
        "XO", _observer_tree(problem), observer_M, XO))
    keys = stability_keys(feedback)
    eps_cert_all = []
    for i, (ag, g, im) in enumerate(zip(problem.agents, gains, ims), start=1):
        p = im.p
        mats.update({f"A_{i}": ag.A, f"B_{i}": ag.B, f"C_{i}": ag.C, f"D_{i}": ag.D,
                     f"E_{i}": ag.E, f"F_{i}": ag.F, f"K1_{i}": g["K1"], f"K2_{i}": g["K2"]})
        if feedback == "output":
            mats[f"J_{i}"] = g["J"]
        # (3.8) A_nc Hurwitz with decay
        claims.append(decay_claim(
            f"Anc_{i}_hurwitz", "Remark 3.4.1, eq. (3.8)",
            f"A_nc_{i} = [[A+BK1, BK2], [T2(C+DK1), T1+T2DK2]] is Hurwitz with decay rate "
            f"alphaN_{i}", f"XN_{i}", f"alphaN_{i}", _loop_tree(i, "state", p, {}),
            robust_closed_loop(ag, g, im, "state"), decay_fraction, mats)[0])
        if feedback == "output":
            claims.append(decay_claim(
                f"nominal_loop_{i}_hurwitz", "eqs. (3.20), (3.22) with d_w = 0",
                f"the nominal output-feedback loop (3.20) of agent {i} is Hurwitz with decay "
                f"rate alpha0_{i}", f"X0_{i}", f"alpha0_{i}", _loop_tree(i, "output", p, {}),
                robust_closed_loop(ag, g, im, "output"), decay_fraction, mats)[0])
        if uncertainty is None:
            continue
        rob = robustness[i - 1]
        giv = uncertainty.given_for(i)
        for key, M in giv.items():
            mats[f"g{key}_{i}"] = M
        # (a) the given perturbation
        if rob.given_hurwitz:
            Ag = robust_closed_loop(ag, g, im, feedback, giv)
            Xg = lyapunov_evidence(Ag)
            mats[f"XG_{i}"] = Xg
            pert = {k: E.mat(f"g{k}_{i}") for k in giv if k in keys}
            claims.append(hurwitz_claim(
                f"perturbed_{i}_hurwitz",
                "Lemma 3.4.1 / 3.5.1 (eqs. (3.9) / (3.20)) for the given perturbation",
                f"with the given perturbation (g*_{i}) the closed loop of agent {i} is Hurwitz",
                f"XG_{i}", _loop_tree(i, feedback, p, pert), Ag, Xg,
                values={"abscissa_upper": rob.given_abscissa}))
            res = residuals[i - 1]
            if res is not None:
                reg = res.regulator
                mats[f"Xc_{i}"] = reg.Xc
                mats[f"Rres_{i}"] = res.R
                Bc_rows = [E.add(E.mat(f"E_{i}"), E.mat(f"gE_{i}")) if "E" in giv
                           else E.mat(f"E_{i}")]
                T2 = E.kron(E.eye(p), E.mat("beta"))
                if feedback == "output":
                    Bc_rows.append(E.sub(E.mat(f"E_{i}"),
                                         E.matmul(E.mat(f"J_{i}"), E.mat(f"F_{i}"))))
                Bc_rows.append(E.matmul(T2, E.mat(f"F_{i}")))
                Bc = E.block([[r] for r in Bc_rows])
                Xc = E.mat(f"Xc_{i}")
                r_state = E.sub(E.matmul(Xc, E.mat("S")),
                                E.add(E.matmul(_loop_tree(i, feedback, p, pert), Xc), Bc))

                def star(key, _i=i, _giv=giv):
                    base = E.mat(f"{key}_{_i}")
                    return E.add(base, E.mat(f"g{key}_{_i}")) if key in _giv else base

                K1, K2, D = E.mat(f"K1_{i}"), E.mat(f"K2_{i}"), E.mat(f"D_{i}")
                if feedback == "state":
                    Cint = E.block([[E.add(E.mat(f"C_{i}"), E.matmul(D, K1)), E.matmul(D, K2)]])
                    Cact = E.block([[E.add(star("C"), E.matmul(star("D"), K1)),
                                     E.matmul(star("D"), K2)]])
                else:
                    Cint = E.block([[star("C"), E.matmul(D, K1), E.matmul(D, K2)]])
                    Cact = E.block([[star("C"), E.matmul(star("D"), K1),
                                     E.matmul(star("D"), K2)]])
                r_int = E.add(E.matmul(Cint, Xc), E.mat(f"F_{i}"))
                r_res = E.sub(E.mat(f"Rres_{i}"), E.add(E.matmul(Cact, Xc), star("F")))
                Ac_f = robust_closed_loop(ag, g, im, feedback, giv)
                nrm = float(np.linalg.norm(Ac_f, 2) * np.linalg.norm(reg.Xc, 2))
                tol = number_str(_tol(nrm, float(np.linalg.norm(reg.Xc, 2))))
                ref = "eq. (3.12)" if feedback == "state" else "eq. (3.23)"
                claims.append(Claim(
                    name=f"regulator_{i}", reference=f"{ref}, eq. (3.26)", kind="residual",
                    statement=(f"Xc_{i} S = A_c Xc_{i} + B_c and C_c Xc_{i} + F_{i} = 0 for the "
                               f"given perturbation, and Rres_{i} = C_act Xc_{i} + F*_{i}; with "
                               f"perturbed_{i}_hurwitz, e_{i}(t) - Rres_{i} w(t) -> 0 "
                               "(residual error (3.26); zero when C, D, F are exact)"),
                    values={"residual_coef_fro": float(np.linalg.norm(res.R))},
                    constraints=(Constraint("sylvester", r_state, "norm<=", tol),
                                 Constraint("internal_model_identity", r_int, "norm<=", tol),
                                 Constraint("residual_map", r_res, "norm<=", tol))))
        # (b) common Lyapunov matrix over the vertices of eps U
        if rob.eps_certified is not None and math.isfinite(rob.eps_certified) \
                and rob.Y is not None:
            eps = rob.eps_certified
            mats[f"eps_{i}"] = np.array([[eps]])
            mats[f"Y_{i}"] = rob.Y
            rel = uncertainty.relevant(i, keys)
            for k in rel:
                for key, G in uncertainty.generators[k].for_agent(i).items():
                    if key in keys:
                        mats[f"d{key}_{i}_{k}"] = G
            A0 = robust_closed_loop(ag, g, im, feedback)
            cons = [Constraint("Y_pos", E.mat(f"Y_{i}"), ">", number_str(margin_gt(rob.Y)))]
            for vi, (v, A1) in enumerate(zip(rob.vertices, rob.rays)):
                pert = {}
                for key in keys:
                    terms = [E.scale(number_str(float(th)), E.mat(f"d{key}_{i}_{k}"))
                             for k, th in v.items()
                             if th != 0 and key in uncertainty.generators[k].for_agent(i)]
                    if terms:
                        pert[key] = E.kron(E.mat(f"eps_{i}"), E.add(*terms))
                Av = A0 + eps * A1
                F = rob.Y @ Av + Av.T @ rob.Y
                cons.append(Constraint(f"vertex_{vi}",
                                       E.sym(E.matmul(E.mat(f"Y_{i}"),
                                                      _loop_tree(i, feedback, p, pert))),
                                       "<", number_str(margin_lt(F))))
            vtxt = "; ".join("(" + ", ".join(f"{uncertainty.generators[k].name}={th:g}"
                                             for k, th in v.items()) + ")"
                             for v in rob.vertices)
            claims.append(Claim(
                name=f"robust_margin_{i}",
                reference="Lemma 3.4.1 / 3.5.1 (the neighbourhood W, quantified)",
                kind="lmi",
                statement=(f"every perturbation eps_{i} * theta with theta in U keeps the loop "
                           f"of agent {i} Hurwitz: Y_{i} > 0 and sym(Y_{i} A_c(v)) < 0 at every "
                           f"vertex v of eps_{i} U (common Lyapunov matrix; A_c is affine in the"
                           f" perturbation, so this covers the polytope). Vertices: {vtxt}")[:2000],
                values={"eps": eps},
                constraints=tuple(cons)))
            eps_cert_all.append(eps)
        # (b') one parameter: both sides of the exact margin along the segment (issue 15)
        seg = rob.segment
        if seg is not None:
            from .segment import segment_claims

            k = uncertainty.relevant(i, keys)[0]
            pert1 = {}
            for key, G in uncertainty.generators[k].for_agent(i).items():
                if key in keys:
                    mats[f"d{key}_{i}_{k}"] = G
                    pert1[key] = E.mat(f"d{key}_{i}_{k}")
            A_tree = _loop_tree(i, feedback, p, {})
            D_tree = E.sub(_loop_tree(i, feedback, p, pert1), A_tree)
            claims += segment_claims(
                f"seg_{i}_", A_tree, D_tree, seg, mats,
                f"agent {i}: A_c(eps theta) = A_c + eps theta D, theta in "
                f"[{seg.low:g}, {seg.high:g}]",
                "Lemma 3.4.1 / 3.5.1, one uncertainty direction; guardian map (Saydy, Tits & "
                "Abed 1990)")
    values["eps_certified"] = min(eps_cert_all) if eps_cert_all else None
    return mats, claims, values
