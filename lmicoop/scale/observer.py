"""Observer error network of the structured CORP design (eq. (2.10)) and its per-type SDPs.

:func:`observer_matrix` builds the sparse ``Nq x Nq`` matrix ``M``; the observer gains come
from Lemma 2.4.3's LMIs per measuring agent *type* (:func:`design_observer_types`) or, as a
reference for small networks, from one SDP holding the whole network LMI
(:func:`design_observer_monolithic`).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from ..errors import InfeasibleError
from ..verification import sparse as SX
from .problem import LargeCORP

__all__ = ["observer_matrix", "observer_data", "design_observer_types",
           "design_observer_monolithic", "generalized_rate", "qidx", "diag_block_bounds"]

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


def qidx(agents0, q):
    a = np.asarray(agents0, dtype=np.int64)
    return (a[:, None] * q + np.arange(q)[None, :]).ravel()


def generalized_rate(F: sp.csr_matrix, W: sp.csr_matrix) -> float:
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


def diag_block_bounds(D: np.ndarray, P: np.ndarray):
    ev = np.linalg.eigvalsh(P)
    return float(np.min(D)) * float(ev[0]), float(np.max(D)) * float(ev[-1])


# --------------------------------------------------------------------------
# observer SDPs
# --------------------------------------------------------------------------


def observer_data(p: LargeCORP):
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


def _lemma_variables(p: LargeCORP, meas: dict, relay: bool, mu: float, gain_bound: float,
                     p_max: float):
    """Variables ``P``, ``Y_t = P G_t`` and the per-type conditions of Lemma 2.4.3 shared by
    both observer SDPs: ``I <= P <= p_max I``, ``sym(P S - mu a Y_t Cw_t) <= 0`` at both ends
    of each type's leader weights, ``||Y_t|| <= gain_bound``, and ``sym(P S) <= 0`` when a
    relay agent (``Cw = 0``) is active."""
    import cvxpy as cp

    from .. import sdp

    q, S = p.q, p.S
    P = cp.Variable((q, q), symmetric=True)
    Y = {t: cp.Variable((q, p.types[t].Cw.shape[0])) for t in meas}
    cons = [P >> np.eye(q), P << p_max * np.eye(q)]
    for t, d in meas.items():
        Cw = p.types[t].Cw
        for a in sorted({d["lo"], d["hi"]}):
            cons.append(sdp.sym(P @ S - mu * a * (Y[t] @ Cw)) << 0)
        cons.append(cp.bmat([[gain_bound * np.eye(q), Y[t]],
                             [Y[t].T, gain_bound * np.eye(Cw.shape[0])]]) >> 0)
    if relay:
        cons.append(sdp.sym(P @ S) << 0)
    return P, Y, cons


def _solve_lemma(P, Y: dict, cons: list, attempts: list):
    """Solve ``min trace(P)`` subject to ``cons``; ``(G_t = P^-1 Y_t, P)`` or ``None``."""
    import cvxpy as cp

    from .. import sdp

    res = sdp.solve(cp.Minimize(cp.trace(P)), cons,
                    variables={"P": P, **{f"Y{t}": v for t, v in Y.items()}})
    attempts.extend(res.attempts)
    if not res.ok:
        return None
    Pv = (res.values["P"] + res.values["P"].T) / 2
    return {t: np.linalg.solve(Pv, res.values[f"Y{t}"]) for t in Y}, Pv


def design_observer_types(p: LargeCORP, mu, gain_bound, max_decay, p_max, rtol=2e-2):
    """Lemma 2.4.3 LMIs per measuring *type* (endpoints of its leader weights) + R."""

    from .. import sdp

    S = p.S
    _, _, meas, relay = observer_data(p)
    eps = 1e-7
    attempts = []

    def attempt(beta):
        P, Y, cons = _lemma_variables(p, meas, relay, mu, gain_bound, p_max)
        avg = P @ S
        for t, d in meas.items():
            avg = avg - mu * d["c"] * (Y[t] @ p.types[t].Cw)
        cons.append(sdp.lmi_lt(2 * avg + 2 * beta * P, eps))
        out = _solve_lemma(P, Y, cons, attempts)
        if out is None:
            return None
        G, Pv = out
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


def design_observer_monolithic(p: LargeCORP, mu, gain_bound, max_decay, p_max, rtol=5e-3):
    """Reference formulation: ONE SDP with the full ``lq x lq`` network LMI
    ``sym((Sigma ⊗ P) M_a) + 2 alpha (Sigma ⊗ P) < 0`` maximizing ``alpha`` (bisection)."""
    import cvxpy as cp

    from .. import sdp

    q, S = p.q, p.S
    act0, zeta, meas, relay = observer_data(p)
    la = act0.size
    a0 = p.leader_weights[act0]
    Af = p.follower_adjacency[act0][:, act0]
    La = (sp.diags(np.asarray(Af.sum(axis=1)).ravel()) - Af).toarray()
    Sig = np.diag(zeta)
    types_a = p.type_of[act0]
    eps = 1e-7
    attempts = []

    def attempt(alpha):
        P, Y, cons = _lemma_variables(p, meas, relay, mu, gain_bound, p_max)
        WM = cp.kron(Sig, P @ S) - mu * cp.kron(Sig @ La, P)
        for t in meas:
            dvec = np.where(types_a == t, zeta * a0, 0.0)
            WM = WM - mu * cp.kron(np.diag(dvec), Y[t] @ p.types[t].Cw)
        F = WM + WM.T + 2 * alpha * cp.kron(Sig, P)
        cons.append((F + F.T) / 2 << -eps * np.eye(la * q))
        return _solve_lemma(P, Y, cons, attempts)

    def test(alpha):
        out = attempt(alpha)
        return out is not None, out

    b = sdp.bisect(test, 0.0, max_decay, rtol=rtol, max_steps=14)
    if b.best is None:
        raise InfeasibleError(f"monolithic observer LMI infeasible at decay 0 (mu = {mu})")
    G, P = b.best_payload
    return G, P, b.best, attempts
