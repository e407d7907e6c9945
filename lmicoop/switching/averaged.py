"""The averaged observer design of ch. 4 (Lemma 4.3.2, Remark 4.3.1; (4.8), (4.15)).

Averaging the observer error (4.5) over a window of length ``T`` and restricting to the
consensus subspace with the left null vector ``zeta`` of ``int calL dt`` (``sum zeta_i = 1``)
gives ``R = T S - mu sum_i zeta_i G_i C*_i``, ``C*_i = int C_wi(sigma(t)) dt``
(:func:`averaged_matrix`; :func:`thesis_averaged_matrix` keeps the printed form with the
factor ``N``, a misprint for ``sum zeta_i = 1``). :func:`design_averaged_observer` designs
``G_i``, ``P`` and ``mu`` from ``R`` by LMI. ``R`` Hurwitz rests on a Baker-Campbell-Hausdorff
step "for small enough mu": it is *not* a proof for a given ``mu`` and period, so
:mod:`~lmicoop.switching.periodic` certifies the design separately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from scipy.linalg import null_space

from .. import sdp
from ..claims import Claim, Constraint, number_str
from ..errors import AssumptionError, InfeasibleError
from ..validation import check_scalar
from ..verification import expr as E
from .systems import _lam_max, _lam_min, _one, _segments, _tok
from .topology import PeriodicSignal, SwitchingTopology

__all__ = [
    "integrated_laplacian", "averaged_zeta", "averaged_matrix", "thesis_averaged_matrix",
    "AveragedObserver", "design_averaged_observer",
]


# ---------------------------------------------------------------------------
# averaging (Lemma 4.3.2, Remark 4.3.1)
# ---------------------------------------------------------------------------

def integrated_laplacian(topology: SwitchingTopology, signal: PeriodicSignal) -> np.ndarray:
    """``int_0^T calL_sigma(t) dt`` over one period."""
    segs = _segments(signal)
    topology.require_modes(k for k, _ in segs)
    return sum(d * topology.follower_laplacian(k) for k, d in segs)


def averaged_zeta(topology: SwitchingTopology, signal: PeriodicSignal) -> np.ndarray:
    """Left null vector ``zeta > 0`` of ``int calL dt``, ``sum zeta_i = 1`` (Lemma 4.3.2)."""
    Lint = integrated_laplacian(topology, signal)
    from ..model.graphs import Digraph

    N = topology.N
    A = np.zeros((N + 1, N + 1))
    A[1:, 1:] = np.diag(np.diag(Lint)) - Lint
    if not Digraph(A).is_strongly_connected(range(1, N + 1)):
        raise AssumptionError(
            "the followers are not strongly connected in the union over the period "
            "(Assumption 4.2.1): zeta of int calL dt is not positive"
        )
    ns = null_space(Lint.T)
    z = ns[:, 0]
    z = z / z.sum()
    return z


def averaged_matrix(topology: SwitchingTopology, signal: PeriodicSignal, G, mu: float
                    ) -> np.ndarray:
    """Corrected ``R = T S - mu sum_i zeta_i G_i C*_i`` (cf. (4.8), (4.15); ``sum zeta = 1``)."""
    segs = _segments(signal)
    T = signal.period
    z = averaged_zeta(topology, signal)
    acc = np.zeros((topology.q, topology.q))
    for i in range(1, topology.N + 1):
        if G[i - 1] is None or np.size(G[i - 1]) == 0:
            continue
        Cst = sum(d * topology.Cw_of(k, i) for k, d in segs)
        acc = acc + z[i - 1] * np.asarray(G[i - 1]) @ Cst
    return T * topology.S - mu * acc


def thesis_averaged_matrix(topology: SwitchingTopology, signal: PeriodicSignal, G, mu: float
                           ) -> np.ndarray:
    """``R = N v S - mu G C_w*`` exactly as printed in (4.8)/(4.15), ``v = T``, ``sum zeta = 1``."""
    R = averaged_matrix(topology, signal, G, mu)
    return R + (topology.N - 1) * signal.period * topology.S


@dataclass(frozen=True)
class AveragedObserver:
    """Observer gains from the averaged LMIs: ``G`` (per agent, ``q x p_i``), ``P``, ``mu``.

    ``decay_R`` is the decay rate of ``R / T`` certified by the design LMI.
    """

    G: tuple
    P: np.ndarray
    mu: float
    decay_R: float
    R: np.ndarray
    attempts: tuple = ()


def design_averaged_observer(
    topology: SwitchingTopology,
    signal: PeriodicSignal,
    *,
    mu: float = 1.5,
    gain_bound: float = 20.0,
    max_decay: float = 2.0,
    lemma_conditions: bool = True,
    p_max: float = 1e3,
) -> AveragedObserver:
    """``G_i`` and ``P`` of Lemma 4.3.2 / Remark 4.3.1 by SDP, maximising the decay of ``R``.

    With ``Y_i = P G_i`` the LMIs are ``P >= I``, ``P <= p_max I``, ``||Y_i||_2 <= gain_bound``,
    ``sym(P (T S) - mu Y_i C*_i) <= 0`` for every agent (Lemma 4.3.2, non-strict; dropped with
    ``lemma_conditions=False``) and ``sym(P R / T) + 2 beta P <= -eps I``; ``beta`` is bisected.

    Raises
    ------
    AssumptionError
        Followers not strongly connected over the period.
    InfeasibleError
        Even ``beta = 0`` is infeasible (e.g. combined detectability fails).
    """
    segs = _segments(signal)
    topology.require_modes(k for k, _ in segs)
    mu = check_scalar(mu, name="mu", low=0.0, strict_low=True)
    q, N, T, S = topology.q, topology.N, signal.period, topology.S
    z = averaged_zeta(topology, signal)
    Cst = {i: sum(d * topology.Cw_of(k, i) for k, d in segs) for i in range(1, N + 1)}
    meas = [i for i in range(1, N + 1) if Cst[i].size and np.any(Cst[i] != 0)]
    eps = 1e-7
    attempts = []

    def attempt(beta):
        P = cp.Variable((q, q), symmetric=True)
        Y = {i: cp.Variable((q, Cst[i].shape[0])) for i in meas}
        cons = [P >> np.eye(q), P << p_max * np.eye(q)]
        avg = P @ S
        for i in range(1, N + 1):
            term = T * (P @ S)
            if i in Y:
                term = term - mu * (Y[i] @ Cst[i])
                avg = avg - (mu / T) * z[i - 1] * (Y[i] @ Cst[i])
            if lemma_conditions:
                cons.append(sdp.sym(term) << 0)
        cons.append(sdp.lmi_lt(2 * sdp.sym(avg) + 2 * beta * P, eps))
        for i in meas:
            p = Cst[i].shape[0]
            cons.append(cp.bmat([[gain_bound * np.eye(q), Y[i]],
                                 [Y[i].T, gain_bound * np.eye(p)]]) >> 0)
        res = sdp.solve(cp.Minimize(cp.trace(P)), cons,
                        variables={"P": P, **{f"Y{i}": Y[i] for i in meas}})
        attempts.extend(res.attempts)
        if not res.ok:
            return None
        Pv = (res.values["P"] + res.values["P"].T) / 2
        G = [np.linalg.solve(Pv, res.values[f"Y{i}"]) if i in meas
             else np.zeros((q, Cst[i].shape[0])) for i in range(1, N + 1)]
        R = averaged_matrix(topology, signal, G, mu) / T
        if _lam_max(Pv @ R + R.T @ Pv + 2 * beta * Pv) >= 0:
            return None
        return tuple(G), Pv

    def test(beta):
        out = attempt(beta)
        return out is not None, out

    b = sdp.bisect(test, 0.0, max_decay, rtol=2e-2, max_steps=12)
    if b.best is None:
        raise InfeasibleError(
            f"the averaged observer LMIs of Lemma 4.3.2 are infeasible at decay 0 (mu = {mu}); "
            "check the integrated combined detectability (Assumption 4.2.1)"
        )
    G, P = b.best_payload
    G, P = _tidy_observer(topology, signal, G, P, mu, b.best)
    return AveragedObserver(G=G, P=P, mu=mu, decay_R=b.best,
                            R=averaged_matrix(topology, signal, G, mu), attempts=tuple(attempts))


def _round_sig(M: np.ndarray, digits: int = 8) -> np.ndarray:
    """Entries rounded to ``digits`` significant digits of ``max |M|``; tiny entries zeroed."""
    M = np.asarray(M, dtype=float)
    top = float(np.max(np.abs(M))) if M.size else 0.0
    if top == 0:
        return np.zeros_like(M)
    q = 10.0 ** (math.floor(math.log10(top)) - digits + 1)
    return np.round(M / q) * q


def _commutant_part(P: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Orthogonal projection of ``P`` onto ``{Y : Y S = S Y}`` (symmetrised)."""
    q = S.shape[0]
    K = np.kron(np.eye(q), S) - np.kron(S.T, np.eye(q))
    Nb = null_space(K)
    v = Nb @ (Nb.T @ P.flatten(order="F"))
    Y = v.reshape((q, q), order="F")
    return (Y + Y.T) / 2


def _tidy_observer(topology, signal, G, P, mu, beta):
    """Round the solver's ``G_i``, ``P`` to short decimals (exact claims read them exactly).

    When ``P`` commutes with ``S`` up to solver accuracy it is projected onto the commutant,
    so that the non-strict conditions of Lemma 4.3.2 hold exactly and not only to 1e-9.
    The rounded gains are kept only if the strict averaged condition still holds.
    """
    S = topology.S
    P2 = P
    if np.linalg.norm(P @ S - S @ P) <= 1e-6 * max(1.0, np.linalg.norm(P)):
        P2 = _commutant_part(P, S)
    P2 = _round_sig(P2)
    P2 = (P2 + P2.T) / 2
    G2 = tuple(_round_sig(g) for g in G)
    R = averaged_matrix(topology, signal, G2, mu) / signal.period
    if _lam_min(P2) > 0 and _lam_max(P2 @ R + R.T @ P2 + 2 * beta * P2) < 0:
        return G2, P2
    return tuple(G), P  # pragma: no cover - rounding at 8 digits keeps the strict margin


def _averaged_claims(topology, signal, G, mu, P, mats, tau_names) -> list:
    """Informative claims: R Hurwitz (corrected) and the per-agent conditions of Lemma 4.3.2."""
    segs = _segments(signal)
    N = topology.N
    z = averaged_zeta(topology, signal)
    mats["P"] = P
    Ttree = E.add(*[E.mat(t) for t in tau_names])

    def cstar(i):
        terms = [E.kron(E.mat(tn), E.mat(f"Cw_{_tok(k)}_{i}"))
                 for tn, (k, _) in zip(tau_names, segs) if f"Cw_{_tok(k)}_{i}" in mats]
        return E.add(*terms) if terms else None

    claims = []
    lead = []
    for i in range(1, N + 1):
        ci = cstar(i)
        rho = E.kron(Ttree, E.mat("S"))
        if ci is not None and f"G_{i}" in mats:
            gc = E.matmul(E.mat(f"G_{i}"), ci)
            rho = E.sub(rho, E.kron(E.mat("mu"), gc))
            mats[f"zeta_{i}"] = _one(z[i - 1])
            lead.append(E.kron(E.mat(f"zeta_{i}"), gc))
        claims.append(Claim(
            name=f"lemma_4_3_2_agent_{i}", reference="Lemma 4.3.2", kind="lmi", informative=True,
            statement=(f"P (T S - mu G_{i} C*_{i}) + (.)^T P <= 0 with C*_{i} = int C_w{i} dt "
                       "(non-strict; the thesis prints S for T S)"),
            constraints=(Constraint("nsd", E.sym(E.matmul(E.mat("P"), rho)), "<=", "0"),),
        ))
    R_tree = E.kron(Ttree, E.mat("S"))
    if lead:
        R_tree = E.sub(R_tree, E.kron(E.mat("mu"), E.add(*lead)))
    R = averaged_matrix(topology, signal, G, mu)
    F = P @ R + R.T @ P
    lm = _lam_max(F)
    claims.append(Claim(
        name="R_hurwitz", reference="Lemma 4.3.2, eqs. (4.8), (4.13), (4.15) (R corrected: T S, "
        "not N T S)", kind="hurwitz", informative=True,
        statement=("averaged R = T S - mu sum_i zeta_i G_i C*_i is Hurwitz: P > 0 and "
                   "P R + R^T P < 0.  An approximation (Baker-Campbell-Hausdorff), not a proof "
                   "of convergence: the periodic claims are the proof"),
        constraints=(
            Constraint("P_pos", E.mat("P"), ">", number_str(max(0.5 * _lam_min(P), 0.0))),
            Constraint("lyapunov_decrease", E.sym(E.matmul(E.mat("P"), R_tree)), "<",
                       number_str(0.5 * -lm if lm < 0 else 0.0)),
        ),
    ))
    return claims
