"""Distributed observer gains ``G_i``, ``P`` and ``mu`` (Lemma 2.4.3, Remark 2.4.1).

The observer error of the active agents is (eq. (2.10))::

    eta~_a' = [I kron S - mu blkdiag(a_i0 G_i Cw_i) - mu (calL kron I_q)] eta~_a

Lemma 2.4.3 asks for ``P > 0`` with ``P rho_i + rho_i^T P <= 0`` for every active
agent (``rho_i = S - mu a_i0 G_i Cw_i``) and for the averaged matrix ``R`` to be
Hurwitz with ``R^T P + P R < 0``.  With ``Y_i = P G_i`` both are LMIs in ``(P, Y_i)``.

Note on ``R``: the thesis prints ``R = l S - mu sum_i zeta_i G_i Cw_i`` (Lemma 2.4.3,
eq. (2.15)).  Restricting ``V = eta~^T (Sigma kron P) eta~`` to the consensus
subspace ``eta~_i = v`` gives ``v^T (R^T P + P R) v`` with
``R = sum_i zeta_i rho_i = S - mu sum_i zeta_i a_i0 G_i Cw_i`` because ``sum zeta_i = 1``;
the factor ``l`` is a misprint.  We design and certify with the corrected ``R``
(:func:`averaged_matrix`) and report the printed one (:func:`thesis_averaged_matrix`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .. import sdp
from ..errors import AssumptionError, InfeasibleError
from ..model.problems import CORP

__all__ = [
    "ObserverDesign",
    "design_observer",
    "fit_lyapunov_for_observer",
    "averaged_matrix",
    "thesis_averaged_matrix",
    "observer_error_matrix",
]


@dataclass(frozen=True)
class ObserverDesign:
    """Gains ``G`` (list over agents, ``q x p_i``; zero for non-measuring agents), ``P``, ``mu``.

    ``decay_R`` is the decay rate certified for ``R`` by the design LMI
    (``P R + R^T P + 2 decay_R P <= 0``); ``attempts`` is solver provenance.
    """

    G: tuple
    P: np.ndarray
    mu: float
    decay_R: float
    attempts: tuple = ()


def _leader_terms(problem: CORP, G) -> list:
    """``a_i0 G_i Cw_i`` (q x q) for every agent (zeros when the agent measures nothing)."""
    q = problem.q
    a0 = problem.graph.leader_weights
    out = []
    for i, ag in enumerate(problem.agents):
        if ag.Cw.shape[0] == 0:
            out.append(np.zeros((q, q)))
        else:
            out.append(a0[i] * (np.asarray(G[i]) @ ag.Cw))
    return out


def averaged_matrix(problem: CORP, G, mu: float) -> np.ndarray:
    """Corrected ``R = S - mu sum_{i active} zeta_i a_i0 G_i Cw_i`` (cf. eq. (2.15))."""
    terms = _leader_terms(problem, G)
    z = problem.zeta
    acc = sum(z[k] * terms[i - 1] for k, i in enumerate(problem.active))
    return problem.S - mu * acc


def thesis_averaged_matrix(problem: CORP, G, mu: float) -> np.ndarray:
    """``R`` exactly as printed in Lemma 2.4.3: ``l S - mu sum zeta_i G_i Cw_i``."""
    terms = _leader_terms(problem, G)
    z = problem.zeta
    acc = sum(z[k] * terms[i - 1] for k, i in enumerate(problem.active))
    return len(problem.active) * problem.S - mu * acc


def observer_error_matrix(problem: CORP, G, mu: float) -> np.ndarray:
    """Observer error matrix, ``I kron S - mu blkdiag(a_i0 G_i Cw_i) - mu L_f kron I``.

    ``L_f`` is the follower Laplacian (leader links excluded); its active block is
    ``calL`` and its passive rows are ``[alpha_32, alpha_33]`` (eqs. (2.10), (2.14)).
    """
    N, q = problem.N, problem.q
    terms = _leader_terms(problem, G)
    from scipy.linalg import block_diag

    Lf = problem.graph.follower_laplacian()
    return np.kron(np.eye(N), problem.S) - mu * block_diag(*terms) - mu * np.kron(Lf, np.eye(q))


def _observer_lmis(problem: CORP, mu: float, P, Y: dict, beta: float, eps: float) -> list:
    S = problem.S
    q = problem.q
    a0 = problem.graph.leader_weights
    z = problem.zeta
    cons = []
    avg = 0
    for k, i in enumerate(problem.active):
        ag = problem.agent(i)
        term = P @ S
        if i in Y:
            term = term - mu * a0[i - 1] * (Y[i] @ ag.Cw)
        cons.append(sdp.sym(term) << 0)  # Lemma 2.4.3: P rho_i + rho_i^T P <= 0
        avg = avg + z[k] * term
    cons.append(sdp.lmi_lt(2 * avg + 2 * beta * P, eps))  # R^T P + P R + 2 beta P < 0
    cons.append(P >> np.eye(q))
    return cons


def design_observer(
    problem: CORP,
    *,
    mu: float = 1.0,
    gain_bound: float = 20.0,
    max_decay: float = 1.0,
    p_max: float = 1e3,
) -> ObserverDesign:
    """Design ``G_i`` and ``P`` for Lemma 2.4.3 maximising the decay rate of ``R``.

    For each trial decay ``beta`` (bisected in ``[0, max_decay]``) the LMIs
    ``P >= I``, ``P <= p_max I``, ``sym(P S - mu a_i0 Y_i Cw_i) <= 0`` (each active
    agent) and ``sym(P R) + beta P <= -eps I`` (R averaged, corrected, see module
    docstring) are solved with ``||Y_i||_2 <= gain_bound``; ``G_i = P^{-1} Y_i``.

    Raises
    ------
    InfeasibleError
        When even ``beta = 0`` is infeasible (e.g. combined detectability fails).
    """
    q = problem.q
    meas = [i for i in problem.active if problem.agent(i).measures_leader]
    eps = 1e-7

    def attempt(beta: float):
        P = cp.Variable((q, q), symmetric=True)
        Y = {i: cp.Variable((q, problem.agent(i).Cw.shape[0])) for i in meas}
        cons = _observer_lmis(problem, mu, P, Y, beta, eps)
        cons.append(P << p_max * np.eye(q))
        for i in meas:
            pi = Y[i].shape[1]
            cons.append(cp.bmat([[gain_bound * np.eye(q), Y[i]],
                                 [Y[i].T, gain_bound * np.eye(pi)]]) >> 0)
        variables = {"P": P, **{f"Y{i}": Y[i] for i in meas}}
        res = sdp.solve(cp.Minimize(cp.trace(P)), cons, variables=variables)
        if not res.ok:
            return None, res
        Pv = res.values["P"]
        Pv = (Pv + Pv.T) / 2
        G = []
        for i, ag in enumerate(problem.agents, start=1):
            if i in meas:
                G.append(np.linalg.solve(Pv, res.values[f"Y{i}"]))
            else:
                G.append(np.zeros((q, ag.Cw.shape[0])))
        # solver-free check of the strict R condition at this beta
        R = averaged_matrix(problem, G, mu)
        Mchk = Pv @ R + R.T @ Pv + 2 * beta * Pv
        if np.max(np.linalg.eigvalsh(Mchk)) >= 0:
            return None, res
        return (tuple(G), Pv), res

    attempts = []

    def test(beta):
        out, res = attempt(beta)
        attempts.extend(res.attempts)
        return (out is not None), out

    b = sdp.bisect(test, 0.0, max_decay, rtol=2e-2, max_steps=12)
    if b.best is None:
        raise InfeasibleError(
            "distributed observer LMIs of Lemma 2.4.3 are infeasible at decay 0 "
            f"(mu = {mu}); check combined detectability (Assumption 2.3.4)"
        )
    G, P = b.best_payload
    return ObserverDesign(G=G, P=P, mu=mu, decay_R=b.best, attempts=tuple(attempts))


def fit_lyapunov_for_observer(problem: CORP, G, mu: float) -> np.ndarray:
    """Find ``P > 0`` for given gains ``G_i`` (user-supplied) satisfying Lemma 2.4.3 if possible.

    Raises
    ------
    InfeasibleError
        When no ``P`` satisfies the lemma's LMIs for these gains.
    """
    q = problem.q
    P = cp.Variable((q, q), symmetric=True)
    S = problem.S
    terms = _leader_terms(problem, G)
    z = problem.zeta
    cons, avg = [], 0
    for k, i in enumerate(problem.active):
        rho = S - mu * terms[i - 1]
        cons.append(sdp.sym(P @ rho) << 0)
        avg = avg + z[k] * (P @ rho)
    cons += [sdp.lmi_lt(2 * avg, 1e-7), P >> np.eye(q), P << 1e4 * np.eye(q)]
    res = sdp.solve(cp.Minimize(cp.trace(P)), cons, variables={"P": P})
    if res.status == "infeasible":
        raise InfeasibleError("no P satisfies Lemma 2.4.3 for the given gains G_i")
    sdp.require_optimal(res, "Lyapunov matrix for the given observer gains")
    Pv = res.values["P"]
    R = averaged_matrix(problem, G, mu)
    if np.max(np.linalg.eigvals(R).real) >= 0:
        raise AssumptionError("the given observer gains make R not Hurwitz (Lemma 2.4.3)")
    return (Pv + Pv.T) / 2
