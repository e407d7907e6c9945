"""Switching topologies (thesis ch. 4): averaged design and exact certificates.

Design (Lemma 4.3.2, Remark 4.3.1)
----------------------------------
Observer (4.2) with error dynamics (4.5)::

    eta~' = M_sigma eta~,  M_k = I_N kron S - mu blkdiag(G_i C_wi(k)) - mu (calL_k kron I_q)

The thesis designs ``G_i``, ``P``, ``mu`` from the averaged matrix ``R`` of (4.8)/(4.15).
Averaging over a window of length ``T`` and restricting to the consensus subspace with the
left null vector ``zeta`` of ``int calL dt`` (``sum zeta_i = 1``) gives

    R = T S - mu sum_i zeta_i G_i C*_i,   C*_i = int C_wi(sigma(t)) dt

(:func:`averaged_matrix`).  The thesis prints ``N v S`` instead of ``v S`` (``v = T``): that is
the same matrix only if ``zeta`` is normalised to ``sum zeta_i = N``; with the normalisation
used in ch. 2 (``sum zeta_i = 1``) the factor ``N`` is a misprint, as the factor ``l`` of
(2.15) (:func:`thesis_averaged_matrix` keeps the printed form).  ``R`` Hurwitz rests on a
Baker-Campbell-Hausdorff step "for small enough mu": it is *not* a proof for a given ``mu``
and period, so the design is certified separately.

Certificates (solver-free, exactly verifiable)
----------------------------------------------
*Periodic switching* (:func:`periodic_certificate`): a clock-dependent Lyapunov function
``V = x^T X(t) x`` with ``X`` periodic and piecewise linear in ``t`` on a grid refining every
mode interval (Allerhand & Shaked 2011, Briat 2013).  On a grid step ``[t_a, t_b]`` of length
``h`` in mode ``k``::

    F(t) = A_k^T X(t) + X(t) A_k + X' + 2 alpha X(t)

is affine in ``t``, so ``F < 0`` on the step iff it holds at both ends; multiplied by ``h > 0``
the two LMIs are ``h (sym(X_a A_k) + 2 alpha X_a) + X_b - X_a < 0`` and the same with ``X_b``.
The grid closes the period with ``X(T) = X(0)`` (the same stored matrix).  With
``gamma I < X_g < beta I`` this proves ``|x(t)| <= kappa e^{-alpha t} |x(0)|``,
``kappa = sqrt(beta / gamma)``, for the stored durations.  Instability
(:func:`periodic_instability_certificate`) uses the same grid with the inequality reversed,
``F - 2 alpha X > 0``, and a vector ``z`` with ``z^T X(0) z > 0``: then
``V`` grows like ``e^{2 alpha t}`` along the solution from ``z``, so the monodromy matrix has
an eigenvalue of modulus ``>= e^{alpha T} > 1``.

*Dwell-time classes* (:func:`dwell_time_certificate`): mode-dependent clock-dependent
Lyapunov functions ``X_i(theta)`` of the time ``theta`` since the last switch
(Geromel & Colaneri 2006 in the clock form of Allerhand & Shaked 2011 / Briat 2014):
piecewise linear on ``[0, tau_d]`` then constant, decreasing in every mode, and
``X_j(0) <= X_i(tau_d)`` at every allowed switch ``i -> j``.  With a maximum dwell
(ranged class) the clock runs on ``[0, tau_max]`` and modes need not be Hurwitz.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
from scipy.linalg import block_diag, expm, null_space

from .. import sdp
from ..claims import Claim, Constraint, number_str
from ..errors import (
    AssumptionError,
    CertificateError,
    DimensionError,
    InfeasibleError,
    InputValueError,
)
from ..validation import check_matrix, check_options, check_scalar
from .topology import (
    DwellTimeClass,
    PeriodicSignal,
    SwitchingTimes,
    SwitchingTopology,
    check_switching,
    individual_detectability,
)

__all__ = [
    "SwitchedSystem",
    "observer_error_system",
    "closed_loop_system",
    "prior_observer_matrices",
    "integrated_laplacian",
    "averaged_zeta",
    "averaged_matrix",
    "thesis_averaged_matrix",
    "AveragedObserver",
    "design_averaged_observer",
    "PeriodicCertificate",
    "periodic_certificate",
    "periodic_instability_certificate",
    "monodromy_certificate",
    "DwellTimeCertificate",
    "DwellBisection",
    "dwell_time_certificate",
    "minimum_dwell_time",
    "maximum_dwell_time",
    "nonconvergence_certificate",
    "SwitchingDesign",
    "design_switching",
    "cascade_lyapunov",
    "prior_method_applicable",
    "monodromy",
]


class _LazyExpr:
    def __getattr__(self, name):
        from ..verification import expr

        return getattr(expr, name)


E = _LazyExpr()


def _tok(label) -> str:
    """Matrix-name token of a mode label."""
    s = str(label)
    if re.fullmatch(r"[A-Za-z0-9]{1,20}", s):
        return s
    import zlib

    return "x" + re.sub(r"[^A-Za-z0-9]", "", s)[:16] + f"{zlib.crc32(s.encode()) % 10000:04d}"


def _one(x) -> np.ndarray:
    return np.array([[float(x)]])


def _lam_max(F: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvalsh((F + F.T) / 2)))


def _lam_min(F: np.ndarray) -> float:
    return float(np.min(np.linalg.eigvalsh((F + F.T) / 2)))


# ---------------------------------------------------------------------------
# switched linear systems: floats + expression trees over stored data
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SwitchedSystem:
    """``x' = A_k x`` in mode ``k``, with the data that defines every ``A_k``.

    Attributes
    ----------
    labels : tuple of mode labels
    floats : dict label -> ndarray
        ``A_k`` in floating point (for solvers, simulation and margins).
    trees : dict label -> expression tree
        ``A_k`` as an expression over ``matrices`` (what a certificate re-computes).
    matrices : dict name -> ndarray
        Stored data (problem data and gains).
    kind : str
        ``"observer"``, ``"closed_loop_state"``, ``"closed_loop_output"`` or ``"generic"``.
    description : str
    extra_claims : tuple of Claim
        Claims about the data (regulator equations, ...) added to certificates.
    """

    labels: tuple
    floats: dict
    trees: dict
    matrices: dict
    kind: str = "generic"
    description: str = ""
    extra_claims: tuple = ()

    @classmethod
    def from_matrices(cls, modes: Mapping, *, description: str = "switched linear system"
                      ) -> SwitchedSystem:
        """A generic switched system from ``{label: A_k}`` (stored as ``A_<label>``)."""
        if not isinstance(modes, Mapping) or not modes:
            raise InputValueError("modes must be a non-empty mapping label -> square matrix")
        floats, trees, mats = {}, {}, {}
        n = None
        for k, A in modes.items():
            A = check_matrix(A, name=f"A of mode {k}", square=True, allow_empty=False)
            if n is None:
                n = A.shape[0]
            elif A.shape[0] != n:
                raise DimensionError(f"mode {k}: A is {A.shape[0]}x{A.shape[0]}, mode "
                                     f"{next(iter(modes))} has {n}x{n}")
            name = f"A_{_tok(k)}"
            mats[name] = np.array(A)
            floats[k] = np.array(A)
            trees[k] = E.mat(name)
        return cls(tuple(modes), floats, trees, mats, "generic", description)

    @property
    def n(self) -> int:
        return next(iter(self.floats.values())).shape[0]

    def require(self, labels) -> None:
        for k in labels:
            if k not in self.floats:
                raise InputValueError(f"unknown mode {k!r}; the system's modes are "
                                      f"{list(self.labels)}")


def _segments(signal) -> list:
    if not isinstance(signal, PeriodicSignal):
        raise InputValueError(
            f"a periodic certificate needs a PeriodicSignal, got {type(signal).__name__}"
        )
    return list(zip(signal.sequence, signal.durations))


def monodromy(system: SwitchedSystem, signal: PeriodicSignal) -> np.ndarray:
    """``Phi = expm(A_{k_m} d_m) ... expm(A_{k_1} d_1)`` (floating point, scipy)."""
    segs = _segments(signal)
    system.require(k for k, _ in segs)
    Phi = np.eye(system.n)
    for k, d in segs:
        Phi = expm(system.floats[k] * d) @ Phi
    return Phi


def _spectral_radius(Phi) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(Phi))))


def _observer_terms(topology: SwitchingTopology, G, mats: dict, mu_name: str = "mu"):
    """Store S, mu, G_i, Cw and Laplacians; return (float per mode, tree per mode)."""
    N, q = topology.N, topology.q
    S = topology.S
    mats.setdefault("S", S)
    Gs = []
    for i in range(1, N + 1):
        p = topology.p(i)
        Gi = np.zeros((q, p)) if G is None or G[i - 1] is None else np.asarray(G[i - 1], float)
        if Gi.size == 0:
            Gi = np.zeros((q, p))
        if Gi.shape != (q, p):
            raise DimensionError(f"G_{i} must be {q}x{p} (q x p_{i}), got {Gi.shape[0]}x"
                                 f"{Gi.shape[1]}")
        Gs.append(Gi)
        if p and np.any(Gi != 0):
            mats[f"G_{i}"] = Gi
    floats, trees = {}, {}
    mu = float(mats[mu_name][0, 0])
    for k in topology.labels:
        t = _tok(k)
        Lf = topology.follower_laplacian(k)
        mats[f"Lf_{t}"] = Lf
        blocks_f, blocks_t, any_term = [], [], False
        for i in range(1, N + 1):
            C = topology.Cw_of(k, i)
            if C.size and np.any(C != 0) and np.any(Gs[i - 1] != 0):
                mats[f"Cw_{t}_{i}"] = C
                blocks_f.append(Gs[i - 1] @ C)
                blocks_t.append(E.kron(E.mat(mu_name), E.matmul(E.mat(f"G_{i}"),
                                                                 E.mat(f"Cw_{t}_{i}"))))
                any_term = True
            else:
                blocks_f.append(np.zeros((q, q)))
                blocks_t.append(E.zeros(q, q))
        Mf = np.kron(np.eye(N), S) - mu * block_diag(*blocks_f) - mu * np.kron(Lf, np.eye(q))
        tree = E.kron(E.eye(N), E.mat("S"))
        if any_term:
            tree = E.sub(tree, E.blkdiag(*blocks_t))
        tree = E.sub(tree, E.kron(E.mat(mu_name), E.kron(E.mat(f"Lf_{t}"), E.eye(q))))
        floats[k] = Mf
        trees[k] = tree
    return floats, trees, Gs


def observer_error_system(topology: SwitchingTopology, G, mu: float) -> SwitchedSystem:
    """Observer error (4.5): ``M_k = I kron S - mu blkdiag(G_i C_wi(k)) - mu calL_k kron I``.

    Parameters
    ----------
    topology : SwitchingTopology
    G : sequence of (q x p_i) matrices or None per agent
    mu : float > 0
    """
    mu = check_scalar(mu, name="mu", low=0.0, strict_low=True)
    if G is not None and len(G) != topology.N:
        raise InputValueError(f"G must have one entry per agent ({topology.N})")
    mats = {"mu": _one(mu)}
    floats, trees, _ = _observer_terms(topology, G, mats)
    return SwitchedSystem(tuple(topology.labels), floats, trees, mats, "observer",
                          f"{topology.name}: observer error (4.5), mu = {mu:g}")


def _regulator_claims(topology, gains, reg, mats) -> list:
    from ..corp.claims import REG_TOL

    claims = []
    tol = number_str(REG_TOL)
    for i, (ag, g, rs) in enumerate(zip(topology.agents, gains, reg), start=1):
        mats.update({f"A_{i}": ag.A, f"B_{i}": ag.B, f"C_{i}": ag.C, f"D_{i}": ag.D,
                     f"E_{i}": ag.E, f"F_{i}": ag.F, f"K1_{i}": g["K1"], f"K2_{i}": g["K2"],
                     f"X_{i}": rs.X, f"U_{i}": rs.U})
        r_state = E.sub(E.matmul(E.mat(f"X_{i}"), E.mat("S")), E.add(
            E.matmul(E.mat(f"A_{i}"), E.mat(f"X_{i}")), E.matmul(E.mat(f"B_{i}"), E.mat(f"U_{i}")),
            E.mat(f"E_{i}")))
        r_out = E.add(E.matmul(E.mat(f"C_{i}"), E.mat(f"X_{i}")),
                      E.matmul(E.mat(f"D_{i}"), E.mat(f"U_{i}")), E.mat(f"F_{i}"))
        r_k2 = E.sub(E.mat(f"K2_{i}"), E.sub(E.mat(f"U_{i}"),
                                              E.matmul(E.mat(f"K1_{i}"), E.mat(f"X_{i}"))))
        claims.append(Claim(
            name=f"regulator_{i}", reference="eqs. (2.3), (4.4)", kind="residual",
            statement=(f"X_{i} S = A_{i} X_{i} + B_{i} U_{i} + E_{i}, 0 = C_{i} X_{i} + D_{i} U_{i}"
                       f" + F_{i} and K2_{i} = U_{i} - K1_{i} X_{i}, each to Frobenius norm "
                       f"<= {REG_TOL:g}"),
            constraints=(Constraint("state_equation", r_state, "norm<=", tol),
                         Constraint("output_equation", r_out, "norm<=", tol),
                         Constraint("feedforward_gain", r_k2, "norm<=", tol)),
        ))
    return claims


def closed_loop_system(topology: SwitchingTopology, gains, mu: float, feedback: str = "state",
                       regulator=None) -> SwitchedSystem:
    """Closed loop (4.16) in error coordinates, per mode.

    State feedback (4.3): state ``(x~, eta~)``, ``A_c(k) = [[A + B K1, B K2], [0, M_k]]``.
    Output feedback (4.25)-(4.26): state ``(x~, x^~, eta~)``,
    ``A_c(k) = [[A + B K1, B K1, B K2], [0, A + H C_x, E], [0, 0, M_k]]``.

    Parameters
    ----------
    gains : sequence of dict per agent with ``K1``, ``K2``, ``G`` (and ``H``)
    regulator : sequence of RegulatorSolution, optional
        When given, the regulator equations become claims of the certificates.
    """
    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    mu = check_scalar(mu, name="mu", low=0.0, strict_low=True)
    N, q = topology.N, topology.q
    if len(gains) != N:
        raise InputValueError(f"gains must have one entry per agent ({N})")
    mats = {"mu": _one(mu)}
    Mf, Mt, _ = _observer_terms(topology, [g.get("G") for g in gains], mats)
    extra = []
    if regulator is not None:
        extra = _regulator_claims(topology, gains, regulator, mats)
    for i, (ag, g) in enumerate(zip(topology.agents, gains), start=1):
        mats.update({f"A_{i}": ag.A, f"B_{i}": ag.B, f"K1_{i}": np.asarray(g["K1"], float),
                     f"K2_{i}": np.asarray(g["K2"], float)})
        if feedback == "output":
            if ag.Cx is None or g.get("H") is None:
                raise InputValueError(f"output feedback needs Cx and H for agent {i}")
            mats.update({f"H_{i}": np.asarray(g["H"], float), f"Cx_{i}": ag.Cx,
                         f"E_{i}": ag.E})
    rng = range(1, N + 1)
    ABK_f = block_diag(*[a.A + a.B @ g["K1"] for a, g in zip(topology.agents, gains)])
    BK2_f = block_diag(*[a.B @ g["K2"] for a, g in zip(topology.agents, gains)])
    ABK = E.blkdiag(*[E.add(E.mat(f"A_{i}"), E.matmul(E.mat(f"B_{i}"), E.mat(f"K1_{i}")))
                      for i in rng])
    BK2 = E.blkdiag(*[E.matmul(E.mat(f"B_{i}"), E.mat(f"K2_{i}")) for i in rng])
    nx = ABK_f.shape[0]
    ne = N * q
    floats, trees = {}, {}
    for k in topology.labels:
        if feedback == "state":
            floats[k] = np.block([[ABK_f, BK2_f], [np.zeros((ne, nx)), Mf[k]]])
            trees[k] = E.block([[ABK, BK2], [E.zeros(ne, nx), Mt[k]]])
        else:
            BK1_f = block_diag(*[a.B @ g["K1"] for a, g in zip(topology.agents, gains)])
            AHC_f = block_diag(*[a.A + g["H"] @ a.Cx for a, g in zip(topology.agents, gains)])
            Eb_f = block_diag(*[a.E for a in topology.agents])
            Z = np.zeros
            floats[k] = np.block([[ABK_f, BK1_f, BK2_f], [Z((nx, nx)), AHC_f, Eb_f],
                                  [Z((ne, nx)), Z((ne, nx)), Mf[k]]])
            BK1 = E.blkdiag(*[E.matmul(E.mat(f"B_{i}"), E.mat(f"K1_{i}")) for i in rng])
            AHC = E.blkdiag(*[E.add(E.mat(f"A_{i}"), E.matmul(E.mat(f"H_{i}"), E.mat(f"Cx_{i}")))
                              for i in rng])
            Eb = E.blkdiag(*[E.mat(f"E_{i}") for i in rng])
            trees[k] = E.block([[ABK, BK1, BK2], [E.zeros(nx, nx), AHC, Eb],
                                [E.zeros(ne, nx), E.zeros(ne, nx), Mt[k]]])
    return SwitchedSystem(tuple(topology.labels), floats, trees, mats, f"closed_loop_{feedback}",
                          f"{topology.name}: closed loop (4.16), {feedback} feedback, mu = {mu:g}",
                          tuple(extra))


def prior_observer_matrices(topology: SwitchingTopology, mu: float) -> dict:
    """The prior method's observer ([41], [49]) applied with partial leader measurements.

    Su & Huang's distributed observer ``eta_i' = S eta_i + mu sum_{j=0..N} a_ij (eta_j - eta_i)``
    with ``eta_0 = w`` needs the whole leader state at every leader child.  With only
    ``y_mi = C_wi w`` available, the child can feed at best the least-squares reconstruction
    ``w^_i = C_wi^+ y_mi`` (unmeasured components taken as zero)::

        eta' = (I kron S - mu (calL_k + D_k) kron I) eta + mu col(a_i0(k) C_wi^+ C_wi(k)) w

    Returns ``{label: (F_k, Gw_k)}`` with ``eta' = F_k eta + Gw_k w``.
    """
    mu = check_scalar(mu, name="mu", low=0.0, strict_low=True)
    N, q, S = topology.N, topology.q, topology.S
    out = {}
    for k in topology.labels:
        g = topology.graph(k)
        Lf = topology.follower_laplacian(k)
        a0 = g.leader_weights
        F = np.kron(np.eye(N), S) - mu * np.kron(Lf + np.diag(a0), np.eye(q))
        rows = []
        for i in range(1, N + 1):
            C = topology.Cw_of(k, i)
            Pi = np.linalg.pinv(C) @ C if C.size and np.any(C != 0) else np.zeros((q, q))
            rows.append(mu * a0[i - 1] * Pi)
        out[k] = (F, np.vstack(rows))
    return out


def prior_method_applicable(topology: SwitchingTopology, signal):
    """The requirements of the prior methods [41], [49] as a CheckItem.

    (a) the leader reaches every follower in the union over the window, and (b) some leader
    child detects ``w`` from its own measurement, ``(S, C_wi(k))`` detectable.
    """
    from ..corp.checks import CheckItem
    from .topology import signal_modes

    labels = signal_modes(signal)
    U = topology.union_graph(labels)
    reasons = []
    if U.unreachable():
        reasons.append(f"the leader cannot reach agent(s) {U.unreachable()} in the union")
    det = individual_detectability(topology, labels)
    if not det:
        reasons.append("no agent detects w from its own measurement in any mode "
                       "((S, C_wi(k)) is never detectable)")
    return CheckItem("prior method applicable (leader connectivity and a fully informed child)",
                     "[41], [49]; Section 5.5", not reasons, "; ".join(reasons))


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


# ---------------------------------------------------------------------------
# periodic certificates (clock-dependent Lyapunov functions)
# ---------------------------------------------------------------------------

def _step_tree(Xa: str, Xb: str, Atree, h_tree, alpha_name: str | None, sign: int, at: str):
    """``h (sym(X_at A) + 2 sign alpha X_at) + X_b - X_a`` (``at`` in {Xa, Xb})."""
    inner = E.sym(E.matmul(E.mat(at), Atree))
    if alpha_name is not None:
        a = E.scale(2 * sign, E.mat(alpha_name))
        inner = E.add(inner, E.kron(a, E.mat(at)))
    return E.add(E.kron(h_tree, inner), E.sub(E.mat(Xb), E.mat(Xa)))


def _solve_clock_lyapunov(As: list, hs: list, closing: list, n: int, alpha: float, *,
                          grow: bool = False, eps: float = 1e-4, extra=None):
    """Solve the step LMIs over a grid.

    ``As[s]``, ``hs[s]``: matrix and length of step ``s`` from grid point ``closing[s][0]`` to
    ``closing[s][1]``.  Returns (list of X values, beta or c, SolveResult).
    """
    ng = 1 + max(max(a, b) for a, b in closing)
    X = [cp.Variable((n, n), symmetric=True) for _ in range(ng)]
    bnd = cp.Variable()
    cons = []
    I = np.eye(n)
    for A, h, (a, b) in zip(As, hs, closing):
        for at in (a, b):
            sgn = -1.0 if grow else 1.0
            F = h * (A.T @ X[at] + X[at] @ A + 2 * sgn * alpha * X[at]) + X[b] - X[a]
            F = sdp.sym(F)
            if grow:
                cons.append(F >> eps * h * I)
            else:
                cons.append(F << -eps * h * I)
    for Xg in X:
        if grow:
            cons += [Xg << bnd * I, Xg >> -bnd * I]
        else:
            cons += [Xg >> I, Xg << bnd * I]
    if extra is not None:
        cons += extra(X)
    res = sdp.solve(cp.Minimize(bnd), cons, variables={f"X{g}": X[g] for g in range(ng)}
                    | {"bnd": bnd})
    if not res.ok:
        return None, None, res
    Xv = [(res.values[f"X{g}"] + res.values[f"X{g}"].T) / 2 for g in range(ng)]
    return Xv, float(res.values["bnd"]), res


@dataclass(frozen=True)
class PeriodicCertificate:
    """Result of :func:`periodic_certificate` / :func:`periodic_instability_certificate`.

    Attributes
    ----------
    certificate : Certificate
    verification : VerificationReport
    stable : bool
        True for a stability certificate, False for an instability certificate.
    rate : float
        Certified decay rate ``alpha`` (stable) or growth rate (unstable).
    kappa : float
        ``|x(t)| <= kappa e^{-alpha t} |x(0)|`` (stable only; nan otherwise).
    spectral_radius : float
        ``max |eig(Phi)|`` of the float monodromy matrix (for information only).
    steps : int
        Grid steps per mode interval.
    """

    certificate: object
    verification: object
    stable: bool
    rate: float
    kappa: float
    spectral_radius: float
    steps: int
    claims: tuple = ()
    matrices: dict = field(default_factory=dict)
    method: str = "clock"


def _periodic_claims(prefix: str, system: SwitchedSystem, segs: list, K: int, X: list,
                     alpha: float, bnd: float, mats: dict, tau_names: list, *, grow: bool,
                     label: str, reference: str):
    """Claims of a stability (grow=False) or instability (grow=True) periodic certificate."""
    n = system.n
    m = len(segs)
    G = m * K
    names = [f"{prefix}X{g}" for g in range(G)]
    for nm, Xg in zip(names, X):
        mats[nm] = Xg
    an = f"{prefix}alpha"
    mats[an] = _one(alpha)
    cons = []
    for j, (tn, (_k, d)) in enumerate(zip(tau_names, segs)):
        cons.append(Constraint(f"duration_{j + 1}_pos", E.mat(tn), ">", number_str(d / 2)))
    if alpha > 0:
        cons.append(Constraint("alpha_pos", E.mat(an), ">", number_str(alpha / 2)))
    sign = -1 if grow else 1
    for j, (tn, (k, d)) in enumerate(zip(tau_names, segs)):
        A = system.floats[k]
        h = d / K
        h_tree = E.scale(f"1/{K}", E.mat(tn))
        for s in range(K):
            a, b = j * K + s, (j * K + s + 1) % G
            for end, at in (("a", a), ("b", b)):
                Xat = X[at]
                F = h * (A.T @ Xat + Xat @ A + 2 * sign * alpha * Xat) + X[b] - X[a]
                tree = _step_tree(names[a], names[b], system.trees[k], h_tree, an, sign,
                                  names[at])
                if grow:
                    lm = _lam_min(F)
                    if lm <= 0:
                        return None
                    cons.append(Constraint(f"grow_{j + 1}_{s}_{end}", tree, ">",
                                           number_str(0.5 * lm)))
                else:
                    lm = _lam_max(F)
                    if lm >= 0:
                        return None
                    cons.append(Constraint(f"decrease_{j + 1}_{s}_{end}", tree, "<",
                                           number_str(-0.5 * lm)))
    values = {}
    if grow:
        cn = f"{prefix}c"
        mats[cn] = _one(bnd * (1 + 1e-4) + 1e-12)
        for g, nm in enumerate(names):
            lm = _lam_max(X[g] - mats[cn][0, 0] * np.eye(n))
            if lm >= 0:
                return None
            cons.append(Constraint(f"upper_{g}", E.sub(E.mat(nm), E.kron(E.mat(cn), E.eye(n))),
                                   "<", number_str(-0.5 * lm)))
        w, V = np.linalg.eigh(X[0])
        zv = V[:, -1:]
        if w[-1] <= 0:
            return None
        zn = f"{prefix}z"
        mats[zn] = zv
        val = float((zv.T @ X[0] @ zv)[0, 0])
        cons.append(Constraint("witness", E.matmul(E.T(E.mat(zn)), E.mat(names[0]), E.mat(zn)),
                               ">", number_str(0.5 * val)))
        values = {"growth_rate": alpha}
        statement = (
            f"{label} is unstable under the periodic signal: with the periodic piecewise-linear "
            f"X(t) (grid {names[0]}..{names[-1]}, {K} steps per mode interval, X(T) = X(0)) "
            "x^T X(t) x grows at least like exp(2 alpha t) along every solution with "
            "x^T X x > 0 (affine-in-t step LMIs at both ends); z^T X(0) z > 0 and "
            "X(t) < c I give |x(t)| >= exp(alpha t) sqrt(z^T X(0) z / c) for x(0) = z "
            "(|z| = 1): the monodromy matrix has an eigenvalue of modulus >= exp(alpha T) > 1"
        )
        kind = "instability"
    else:
        lam = [np.linalg.eigvalsh(Xg) for Xg in X]
        lo = min(float(v[0]) for v in lam)
        hi = max(float(v[-1]) for v in lam)
        gamma, beta = lo * (1 - 1e-4), hi * (1 + 1e-4)
        kappa = math.sqrt(beta / gamma) * (1 + 1e-9)
        gn, bn, kn = f"{prefix}gamma", f"{prefix}beta", f"{prefix}kappa"
        mats.update({gn: _one(gamma), bn: _one(beta), kn: _one(kappa)})
        for g, nm in enumerate(names):
            cons.append(Constraint(f"lower_{g}", E.sub(E.mat(nm), E.kron(E.mat(gn), E.eye(n))),
                                   ">", number_str(0.5 * (float(lam[g][0]) - gamma))))
            cons.append(Constraint(f"upper_{g}", E.sub(E.mat(nm), E.kron(E.mat(bn), E.eye(n))),
                                   "<", number_str(0.5 * (beta - float(lam[g][-1])))))
        cons.append(Constraint("kappa", E.sub(E.matmul(E.mat(kn), E.mat(kn), E.mat(gn)),
                                              E.mat(bn)), ">=", "0"))
        values = {"decay_rate": alpha, "kappa": kappa}
        statement = (
            f"{label} is exponentially stable under the periodic signal with decay rate alpha: "
            f"V = x^T X(t) x with X periodic, piecewise linear on a grid of {K} steps per mode "
            f"interval ({names[0]}..{names[-1]}, X(T) = X(0)); on every step "
            "h (sym(X A_k) + 2 alpha X) + X_b - X_a < 0 at both ends (affine in t), "
            "gamma I < X < beta I and kappa^2 gamma >= beta, so "
            "|x(t)| <= kappa exp(-alpha t) |x(0)| for the stored durations"
        )
        kind = "periodic"
    claim = Claim(name=f"{prefix}periodic_{'unstable' if grow else 'stable'}",
                  reference=reference, statement=statement, kind=kind, values=values,
                  constraints=tuple(cons))
    return claim


def _store_durations(segs, mats, prefix="tau"):
    names = []
    for j, (_k, d) in enumerate(segs, start=1):
        nm = f"{prefix}_{j}"
        mats[nm] = _one(d)
        names.append(nm)
    return names


def _certify(kind, title, mats, claims, problem, verify_mode):
    from ..certificate import Certificate

    cert = Certificate.build(kind=kind, title=title, matrices=mats, claims=claims,
                             problem=problem, provenance={"solvers": sdp.solver_versions()})
    ver = cert.verify(mode=verify_mode)
    return cert, ver


def periodic_certificate(
    system: SwitchedSystem,
    signal: PeriodicSignal,
    *,
    alpha: float | None = None,
    alpha_fraction: float = 0.5,
    steps: Sequence[int] = (2, 4),
    verify_mode: str = "exact",
    label: str | None = None,
    reference: str = "Lemma 4.3.1 with a clock-dependent Lyapunov function (exact replacement "
                     "of Lemma 4.3.2)",
    method: str = "auto",
) -> PeriodicCertificate:
    """Certify exponential stability of ``system`` under the periodic ``signal``.

    Parameters
    ----------
    alpha : float, optional
        Decay rate to certify; default ``alpha_fraction`` times the Floquet rate
        ``-ln(rho(Phi)) / T``.
    steps : sequence of int
        Grid steps per mode interval tried in turn (clock method).
    verify_mode : {"exact", "fast", "auto"}
    method : {"auto", "clock", "monodromy"}
        ``"clock"``: clock-dependent Lyapunov function (only the basic expression ops; gives
        the envelope ``kappa e^{-alpha t}``); ``"monodromy"``: :func:`monodromy_certificate`
        (needs the ``expm`` op; rate ``-ln(r)/T``); ``"auto"``: clock, then monodromy.

    Raises
    ------
    CertificateError
        When the system is not stable (spectral radius of the monodromy ``>= 1``) or no
        certificate verifies.
    """
    if method not in ("auto", "clock", "monodromy"):
        raise InputValueError(f"method must be 'auto', 'clock' or 'monodromy', got {method!r}")
    segs = _segments(signal)
    system.require(k for k, _ in segs)
    Phi = monodromy(system, signal)
    rho = _spectral_radius(Phi)
    T = signal.period
    if method == "monodromy" and rho < 1:
        return monodromy_certificate(system, signal, alpha_fraction=alpha_fraction,
                                     verify_mode=verify_mode, label=label)
    if not rho < 1:
        raise CertificateError(
            f"{system.description}: not stable under {signal}: the monodromy matrix has "
            f"spectral radius {rho:.6g} >= 1 (use periodic_instability_certificate)"
        )
    floquet = -math.log(rho) / T
    if alpha is None:
        alpha = alpha_fraction * floquet
    alpha = check_scalar(alpha, name="alpha", low=0.0)
    if alpha >= floquet:
        raise CertificateError(f"alpha = {alpha:g} is not below the Floquet rate {floquet:g}")
    try:
        cert, ver, K, claim, mats = _periodic_attempts(
            system, segs, alpha, steps, verify_mode, grow=False, label=label,
            reference=reference, title=f"{system.description}: periodic stability")
    except CertificateError:
        if method == "clock":
            raise
        return monodromy_certificate(system, signal, alpha_fraction=alpha_fraction,
                                     verify_mode=verify_mode, label=label)
    vals = claim.values
    from ..verification.numbers import parse_number

    return PeriodicCertificate(cert, ver, True, alpha, float(parse_number(vals["kappa"])), rho,
                               K, (claim,), mats)


def _periodic_attempts(system, segs, alpha, steps, verify_mode, *, grow, label, reference,
                       title, prefix=""):
    n = system.n
    label = label or system.description
    last = "no attempt"
    for K in steps:
        As, hs, closing = [], [], []
        G = len(segs) * K
        for j, (k, d) in enumerate(segs):
            for s in range(K):
                As.append(system.floats[k])
                hs.append(d / K)
                closing.append((j * K + s, (j * K + s + 1) % G))
        X, bnd, res = _solve_clock_lyapunov(As, hs, closing, n, alpha, grow=grow)
        if X is None:
            last = f"{K} steps: solver status {res.status}"
            continue
        mats = dict(system.matrices)
        tau_names = _store_durations(segs, mats)
        claim = _periodic_claims(prefix, system, segs, K, X, alpha, bnd, mats, tau_names,
                                 grow=grow, label=label, reference=reference)
        if claim is None:
            last = f"{K} steps: the solver's X misses an LMI in floating point"
            continue
        claims = [claim, *system.extra_claims]
        problem = {"system": system.kind, "description": system.description,
                   "sequence": [str(k) for k, _ in segs],
                   "durations": [number_str(d) for _, d in segs], "steps_per_interval": K,
                   "n": n}
        cert, ver = _certify("switching-periodic-" + ("unstable" if grow else "stable"),
                             title, mats, claims, problem, verify_mode)
        if ver.ok:
            return cert, ver, K, claim, mats
        last = f"{K} steps: verification failed ({', '.join(ver.failed)})"
    raise CertificateError(f"{title}: no certificate verified ({last})")


def periodic_instability_certificate(
    system: SwitchedSystem,
    signal: PeriodicSignal,
    *,
    alpha_fraction: float = 0.5,
    steps: Sequence[int] = (2, 4, 8, 16),
    verify_mode: str = "exact",
    label: str | None = None,
    method: str = "monodromy",
) -> PeriodicCertificate:
    """Certify that ``system`` is *unstable* under the periodic ``signal`` (exactly verifiable).

    ``method="monodromy"`` (default): :func:`monodromy_certificate` (rigorous ``expm``);
    ``method="clock"``: a clock-dependent indefinite Lyapunov function (no ``expm``; may need
    a fine grid and a large SDP).

    Raises
    ------
    CertificateError
        When the float monodromy matrix has spectral radius ``<= 1`` or nothing verifies.
    """
    if method not in ("monodromy", "clock"):
        raise InputValueError(f"method must be 'monodromy' or 'clock', got {method!r}")
    if method == "monodromy":
        rho = _spectral_radius(monodromy(system, signal))
        if not rho > 1:
            raise CertificateError(f"{system.description}: spectral radius {rho:.6g} <= 1 "
                                   f"under {signal}; nothing to certify as unstable")
        return monodromy_certificate(system, signal, alpha_fraction=alpha_fraction,
                                     verify_mode=verify_mode, label=label)
    segs = _segments(signal)
    system.require(k for k, _ in segs)
    rho = _spectral_radius(monodromy(system, signal))
    if not rho > 1:
        raise CertificateError(f"{system.description}: spectral radius {rho:.6g} <= 1 under "
                               f"{signal}; nothing to certify as unstable")
    growth = math.log(rho) / signal.period
    alpha = alpha_fraction * growth
    cert, ver, K, claim, mats = _periodic_attempts(
        system, segs, alpha, steps, verify_mode, grow=True, label=label,
        reference="Lyapunov instability (clock-dependent, periodic)",
        title=f"{system.description}: periodic instability")
    return PeriodicCertificate(cert, ver, False, alpha, float("nan"), rho, K, (claim,), mats)


def _phi_tree(system: SwitchedSystem, segs, tau_names):
    """``expm(tau_m A_m) ... expm(tau_1 A_1)`` as an expression (first factor acts first)."""
    facs = [E.expm(E.kron(E.mat(tn), system.trees[k]), 1)
            for tn, (k, _) in zip(tau_names, segs)]
    facs = facs[::-1]
    return facs[0] if len(facs) == 1 else E.matmul(*facs)


def _monodromy_claim(prefix: str, system: SwitchedSystem, segs, tau_names, mats: dict,
                     alpha_fraction: float, label: str):
    """Build the monodromy claim into ``mats``; returns (claim, stable, rate, kappa, rho)."""
    from scipy.linalg import solve_discrete_lyapunov

    Phi = np.eye(system.n)
    for k, d in segs:
        Phi = expm(system.floats[k] * d) @ Phi
    rho = _spectral_radius(Phi)
    T = float(sum(d for _, d in segs))
    if abs(rho - 1) < 1e-9:
        raise CertificateError(f"{label}: spectral radius {rho:.12g} is 1 to working "
                               "precision; neither stability nor instability can be certified "
                               "with a margin")
    stable = rho < 1
    r = rho ** check_scalar(alpha_fraction, name="alpha_fraction", low=0.0, high=0.99,
                            strict_low=True)
    n = system.n
    X = solve_discrete_lyapunov((Phi / r).T, np.eye(n) if stable else -np.eye(n))
    X = (X + X.T) / 2
    xn, rn, zn = f"{prefix}Xd", f"{prefix}r", f"{prefix}z"
    mats.update({xn: X, rn: _one(r)})
    Pt = _phi_tree(system, segs, tau_names)
    stein = E.sub(E.matmul(E.T(Pt), E.mat(xn), Pt),
                  E.kron(E.matmul(E.mat(rn), E.mat(rn)), E.mat(xn)))
    F = Phi.T @ X @ Phi - r * r * X
    if stable:
        lm = _lam_max(F)
        if not lm < 0 or not _lam_min(X) > 0:
            raise CertificateError(f"{label}: the Stein solution misses its inequality")
        cons = (Constraint("X_pos", E.mat(xn), ">", number_str(0.5 * _lam_min(X))),
                Constraint("stein", stein, "<", number_str(-0.5 * lm)),
                Constraint("r_below_1", E.sub(E.eye(1), E.mat(rn)), ">",
                           number_str(0.5 * (1 - r))))
        rate = -math.log(r) / T
        kappa = math.sqrt(_lam_max(X) / _lam_min(X)) * (1 + 1e-9)
        claim = Claim(
            name=f"{prefix}monodromy_stable",
            reference="eqs. (4.9)-(4.11): the monodromy matrix, enclosed rigorously",
            kind="monodromy", values={"r": r, "decay_rate": rate, "kappa_periods": kappa},
            statement=(f"{label}: Phi = expm(tau_m A_m) ... expm(tau_1 A_1) (rigorous ball) "
                       "satisfies X > 0 and Phi^T X Phi - r^2 X < 0 with r < 1, so "
                       "rho(Phi) <= r and |x(kT)| <= kappa_periods r^k |x(0)|: exponential "
                       "stability under the periodic signal with rate -ln(r)/T"),
            constraints=cons)
    else:
        lm = _lam_min(F)
        w, V = np.linalg.eigh(X)
        z = V[:, -1:]
        if not lm > 0 or not w[-1] > 0:
            raise CertificateError(f"{label}: the Stein solution misses its inequality")
        mats[zn] = z
        val = float((z.T @ X @ z)[0, 0])
        cons = (Constraint("stein", stein, ">", number_str(0.5 * lm)),
                Constraint("witness", E.matmul(E.T(E.mat(zn)), E.mat(xn), E.mat(zn)), ">",
                           number_str(0.5 * val)),
                Constraint("r_above_1", E.sub(E.mat(rn), E.eye(1)), ">",
                           number_str(0.5 * (r - 1))))
        rate = math.log(r) / T
        kappa = float("nan")
        claim = Claim(
            name=f"{prefix}monodromy_unstable",
            reference="eqs. (4.9)-(4.11): the monodromy matrix, enclosed rigorously",
            kind="instability", values={"r": r, "growth_rate": rate},
            statement=(f"{label}: Phi = expm(tau_m A_m) ... expm(tau_1 A_1) (rigorous ball) "
                       "satisfies Phi^T X Phi - r^2 X > 0, z^T X z > 0 and r > 1, so "
                       "|Phi^k z| >= r^k sqrt(z^T X z / |X|): rho(Phi) >= r > 1, the "
                       "switched system is unstable"),
            constraints=cons)
    return claim, stable, rate, kappa, rho


def monodromy_certificate(
    system: SwitchedSystem,
    signal: PeriodicSignal,
    *,
    alpha_fraction: float = 0.5,
    verify_mode: str = "exact",
    label: str | None = None,
) -> PeriodicCertificate:
    """Certificate on the monodromy matrix ``Phi = prod_k expm(A_k tau_k)`` (discrete Lyapunov).

    Stable (``rho(Phi) < 1``): ``X > 0`` and ``Phi^T X Phi - r^2 X < 0`` with ``r < 1`` prove
    ``rho(Phi) <= r``, i.e. exponential stability with rate ``-ln(r) / T``
    (``|x(kT)| <= sqrt(cond X) r^k |x(0)|``).
    Unstable (``rho(Phi) > 1``): ``Phi^T X Phi - r^2 X > 0``, ``z^T X z > 0`` and ``r > 1``
    prove ``|Phi^k z| >= r^k sqrt(z^T X z / |X|)``, i.e. ``rho(Phi) >= r > 1``.
    ``r = rho^alpha_fraction`` (float estimate of ``rho``); ``X`` solves the Stein equation.

    The expression uses the ``expm`` op: the verifier encloses ``Phi`` rigorously (ball
    arithmetic) and proves the inequality at the center with the radius folded into the
    margin (exact mode) or into the rounding-error bound (fast mode).

    Raises
    ------
    CertificateError
        ``rho(Phi)`` equal to 1 to working precision, or the certificate does not verify.
    """
    segs = _segments(signal)
    system.require(k for k, _ in segs)
    label = label or system.description
    mats = dict(system.matrices)
    tau_names = _store_durations(segs, mats)
    claim, stable, rate, kappa, rho = _monodromy_claim("", system, segs, tau_names, mats,
                                                       alpha_fraction, label)
    problem = {"system": system.kind, "description": system.description,
               "sequence": [str(k) for k, _ in segs],
               "durations": [number_str(d) for _, d in segs], "n": system.n}
    title = f"{label}: monodromy {'stability' if stable else 'instability'}"
    cert, ver = _certify("switching-monodromy-" + ("stable" if stable else "unstable"), title,
                         mats, [claim, *system.extra_claims], problem, verify_mode)
    if not ver.ok:
        raise CertificateError(f"{title}: the certificate does not verify "
                               f"({', '.join(ver.failed)})")
    return PeriodicCertificate(cert, ver, stable, rate, kappa, rho, 0, (claim,), mats,
                               "monodromy")


# ---------------------------------------------------------------------------
# dwell-time certificates
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class DwellTimeCertificate:
    """Certificate that every signal of ``dwell_class`` is exponentially stable.

    ``rate``, ``kappa``: ``|x(t)| <= kappa e^{-rate t} |x(0)|`` for every signal in the class.
    """

    certificate: object
    verification: object
    dwell_class: DwellTimeClass
    rate: float
    kappa: float
    steps: int


def _require_hurwitz(system, modes):
    for k in modes:
        ev = np.linalg.eigvals(system.floats[k])
        a = float(np.max(ev.real))
        if not a < 0:
            lam = ev[np.argmax(ev.real)]
            raise AssumptionError(
                f"mode {k!r} of {system.description} is not Hurwitz (eigenvalue "
                f"{lam.real:+.4g}{lam.imag:+.4g}j): a dwell-time class without a maximum dwell "
                f"allows staying in mode {k!r} forever, so no dwell time can be certified; use "
                "a periodic signal or a ranged class (max_dwell) with restricted transitions"
            )


def _dwell_grid(dc: DwellTimeClass, K: int):
    """Clock grid: list of (theta_g, part) and the step list [(g, g+1, part)]."""
    if dc.max_dwell is None:
        return K + 1, [(s, s + 1, 0) for s in range(K)], [K]
    if dc.max_dwell == dc.min_dwell:
        return K + 1, [(s, s + 1, 0) for s in range(K)], [K]
    ng = 2 * K + 1
    steps = [(s, s + 1, 0) for s in range(K)] + [(K + s, K + s + 1, 1) for s in range(K)]
    return ng, steps, list(range(K, 2 * K + 1))


def _dwell_attempt(system, dc, alpha, K, eps=1e-4):
    modes = list(dc.modes)
    n = system.n
    ng, steps, jump_pts = _dwell_grid(dc, K)
    tmin = dc.min_dwell
    tmax = dc.max_dwell
    hs = [tmin / K, 0.0 if tmax is None or tmax == tmin else (tmax - tmin) / K]
    X = {k: [cp.Variable((n, n), symmetric=True) for _ in range(ng)] for k in modes}
    bnd = cp.Variable()
    I = np.eye(n)
    cons = []
    for k in modes:
        A = system.floats[k]
        for a, b, part in steps:
            h = hs[part]
            for at in (a, b):
                F = h * (A.T @ X[k][at] + X[k][at] @ A + 2 * alpha * X[k][at]) + X[k][b] - X[k][a]
                cons.append(sdp.sym(F) << -eps * h * I)
        if tmax is None:
            Xe = X[k][ng - 1]
            cons.append(sdp.sym(A.T @ Xe + Xe @ A + 2 * alpha * Xe) << -eps * I)
        for Xg in X[k]:
            cons += [Xg >> I, Xg << bnd * I]
        for j in dc.successors(k):
            for g in jump_pts:
                cons.append(sdp.sym(X[k][g] - X[j][0]) >> eps * I)
    variables = {f"X_{_tok(k)}_{g}": X[k][g] for k in modes for g in range(ng)}
    res = sdp.solve(cp.Minimize(bnd), cons, variables=variables)
    if not res.ok:
        return None, res
    Xv = {k: [(res.values[f"X_{_tok(k)}_{g}"] + res.values[f"X_{_tok(k)}_{g}"].T) / 2
              for g in range(ng)] for k in modes}
    return Xv, res


def _dwell_claim(system, dc, alpha, K, Xv, mats):
    modes = list(dc.modes)
    n = system.n
    ng, steps, jump_pts = _dwell_grid(dc, K)
    mats["tau_min"] = _one(dc.min_dwell)
    ranged = dc.max_dwell is not None and dc.max_dwell > dc.min_dwell
    if ranged:
        mats["tau_max"] = _one(dc.max_dwell)
    mats["alpha"] = _one(alpha)
    h_trees = [E.scale(f"1/{K}", E.mat("tau_min")),
               E.scale(f"1/{K}", E.sub(E.mat("tau_max"), E.mat("tau_min"))) if ranged else None]
    hs = [dc.min_dwell / K, (dc.max_dwell - dc.min_dwell) / K if ranged else 0.0]
    cons = [Constraint("tau_min_pos", E.mat("tau_min"), ">", number_str(dc.min_dwell / 2))]
    if ranged:
        cons.append(Constraint("range_pos", E.sub(E.mat("tau_max"), E.mat("tau_min")), ">",
                               number_str((dc.max_dwell - dc.min_dwell) / 2)))
    if alpha > 0:
        cons.append(Constraint("alpha_pos", E.mat("alpha"), ">", number_str(alpha / 2)))
    names = {k: [f"X_{_tok(k)}_{g}" for g in range(ng)] for k in modes}
    lo, hi = np.inf, -np.inf
    for k in modes:
        A = system.floats[k]
        for g, nm in enumerate(names[k]):
            mats[nm] = Xv[k][g]
            ev = np.linalg.eigvalsh(Xv[k][g])
            lo, hi = min(lo, ev[0]), max(hi, ev[-1])
        for a, b, part in steps:
            h = hs[part]
            for end, at in (("a", a), ("b", b)):
                F = h * (A.T @ Xv[k][at] + Xv[k][at] @ A + 2 * alpha * Xv[k][at]) \
                    + Xv[k][b] - Xv[k][a]
                lm = _lam_max(F)
                if lm >= 0:
                    return None
                cons.append(Constraint(
                    f"decrease_{_tok(k)}_{a}_{end}",
                    _step_tree(names[k][a], names[k][b], system.trees[k], h_trees[part],
                               "alpha", 1, names[k][at]), "<", number_str(-0.5 * lm)))
        if dc.max_dwell is None:
            Xe = Xv[k][ng - 1]
            lm = _lam_max(A.T @ Xe + Xe @ A + 2 * alpha * Xe)
            if lm >= 0:
                return None
            tree = E.add(E.sym(E.matmul(E.mat(names[k][-1]), system.trees[k])),
                         E.kron(E.scale(2, E.mat("alpha")), E.mat(names[k][-1])))
            cons.append(Constraint(f"tail_{_tok(k)}", tree, "<", number_str(-0.5 * lm)))
        for j in dc.successors(k):
            for g in jump_pts:
                lm = _lam_min(Xv[k][g] - Xv[j][0])
                if lm <= 0:
                    return None
                cons.append(Constraint(f"jump_{_tok(k)}_{g}_to_{_tok(j)}",
                                       E.sub(E.mat(names[k][g]), E.mat(names[j][0])), ">",
                                       number_str(0.5 * lm)))
    gamma, beta = lo * (1 - 1e-4), hi * (1 + 1e-4)
    kappa = math.sqrt(beta / gamma) * (1 + 1e-9)
    mats.update({"gamma": _one(gamma), "beta": _one(beta), "kappa": _one(kappa)})
    for k in modes:
        for g, nm in enumerate(names[k]):
            ev = np.linalg.eigvalsh(Xv[k][g])
            cons.append(Constraint(f"lower_{_tok(k)}_{g}",
                                   E.sub(E.mat(nm), E.kron(E.mat("gamma"), E.eye(n))), ">",
                                   number_str(0.5 * (ev[0] - gamma))))
            cons.append(Constraint(f"upper_{_tok(k)}_{g}",
                                   E.sub(E.mat(nm), E.kron(E.mat("beta"), E.eye(n))), "<",
                                   number_str(0.5 * (beta - ev[-1]))))
    cons.append(Constraint("kappa", E.sub(E.matmul(E.mat("kappa"), E.mat("kappa"),
                                                   E.mat("gamma")), E.mat("beta")), ">=", "0"))
    rng = ("dwell >= tau_min" if dc.max_dwell is None else
           "dwell in [tau_min, tau_max]")
    statement = (
        f"every switching signal among modes {[str(k) for k in modes]} with {rng} and "
        f"switches only along {[(str(a), str(b)) for a, b in dc.transitions]} is exponentially "
        "stable with decay rate alpha: V = x^T X_sigma(theta) x, theta the time since the last "
        f"switch, X_i piecewise linear in theta ({K} steps per clock interval"
        + ("" if ranged else ", constant after tau_min") + "), decreasing at rate 2 alpha in "
        "every mode (affine-in-theta step LMIs at both ends"
        + ("" if ranged else ", and the tail LMI sym(X A) + 2 alpha X < 0")
        + "), X_j(0) < X_i(theta) at every allowed switch after an admissible dwell, "
        "gamma I < X < beta I, kappa^2 gamma >= beta: |x(t)| <= kappa exp(-alpha t) |x(0)|"
    )
    return Claim(name="dwell_time_stable",
                 reference="Geromel & Colaneri (2006) / Allerhand & Shaked (2011), clock form",
                 statement=statement, kind="dwell-time",
                 values={"decay_rate": alpha, "kappa": kappa}, constraints=tuple(cons)), kappa


def dwell_time_certificate(
    system: SwitchedSystem,
    dwell_class: DwellTimeClass,
    *,
    alpha: float = 0.0,
    steps: Sequence[int] = (2, 4, 8),
    verify_mode: str = "exact",
    method: str = "auto",
) -> DwellTimeCertificate:
    """Certify every signal of ``dwell_class`` (exactly verifiable certificate).

    ``method="expm"`` (minimum-dwell classes; the default there): Geromel & Colaneri (2006),
    ``X_i > 0``, ``sym(X_i A_i) + 2 alpha X_i < 0`` and
    ``expm(tau A_i)^T X_j expm(tau A_i) - c X_i < 0`` for every allowed switch ``i -> j``
    with ``c <= exp(-2 alpha tau)`` (the verifier encloses ``expm`` rigorously).
    ``method="clock"`` (the default for ranged classes): clock-dependent piecewise-linear
    ``X_i(theta)`` (only the basic expression ops; may need fine grids).

    Raises
    ------
    AssumptionError
        A minimum-dwell class (no ``max_dwell``) with a mode that is not Hurwitz.
    CertificateError
        The LMIs are infeasible for this class or the certificate does not verify.
    """
    if not isinstance(dwell_class, DwellTimeClass):
        raise InputValueError("dwell_time_certificate needs a DwellTimeClass")
    if method not in ("auto", "expm", "clock"):
        raise InputValueError(f"method must be 'auto', 'expm' or 'clock', got {method!r}")
    system.require(dwell_class.modes)
    alpha = check_scalar(alpha, name="alpha", low=0.0)
    if dwell_class.max_dwell is None:
        _require_hurwitz(system, dwell_class.modes)
    if method == "auto":
        method = "expm" if dwell_class.max_dwell is None else "clock"
    if method == "expm":
        if dwell_class.max_dwell is not None:
            raise InputValueError("method 'expm' certifies minimum-dwell classes (max_dwell None)")
        return _gc_certificate(system, dwell_class, alpha, verify_mode)
    last = "no attempt"
    for K in steps:
        Xv, res = _dwell_attempt(system, dwell_class, alpha, K)
        if Xv is None:
            last = f"{K} steps: solver status {res.status}"
            continue
        mats = dict(system.matrices)
        out = _dwell_claim(system, dwell_class, alpha, K, Xv, mats)
        if out is None:
            last = f"{K} steps: the solver's X misses an LMI in floating point"
            continue
        claim, kappa = out
        problem = {"system": system.kind, "description": system.description,
                   "modes": [str(k) for k in dwell_class.modes],
                   "min_dwell": number_str(dwell_class.min_dwell),
                   "max_dwell": None if dwell_class.max_dwell is None
                   else number_str(dwell_class.max_dwell),
                   "transitions": [[str(a), str(b)] for a, b in dwell_class.transitions],
                   "steps": K}
        cert, ver = _certify("switching-dwell-time", f"{system.description}: {dwell_class}",
                             mats, [claim, *system.extra_claims], problem, verify_mode)
        if ver.ok:
            return DwellTimeCertificate(cert, ver, dwell_class, alpha, kappa, K)
        last = f"{K} steps: verification failed ({', '.join(ver.failed)})"
    raise CertificateError(f"{system.description}: the {dwell_class} cannot be certified "
                           f"({last})")


def _gc_certificate(system, dc: DwellTimeClass, alpha: float, verify_mode: str,
                    eps: float = 1e-6) -> DwellTimeCertificate:
    """Geromel-Colaneri minimum dwell-time certificate with the ``expm`` op."""
    modes = list(dc.modes)
    n = system.n
    tau = dc.min_dwell
    c = math.exp(-2 * alpha * tau) * (1 - 1e-9) if alpha > 0 else 1.0
    Ex = {k: expm(system.floats[k] * tau) for k in modes}
    X = {k: cp.Variable((n, n), symmetric=True) for k in modes}
    bnd = cp.Variable()
    I = np.eye(n)
    cons = []
    for k in modes:
        A = system.floats[k]
        cons += [X[k] >> I, X[k] << bnd * I,
                 sdp.sym(A.T @ X[k] + X[k] @ A + 2 * alpha * X[k]) << -eps * I]
        for j in dc.successors(k):
            cons.append(sdp.sym(Ex[k].T @ X[j] @ Ex[k] - c * X[k]) << -eps * I)
    res = sdp.solve(cp.Minimize(bnd), cons, variables={f"X_{_tok(k)}": X[k] for k in modes})
    if not res.ok:
        raise CertificateError(f"{system.description}: the {dc} cannot be certified (Geromel-"
                               f"Colaneri LMIs: solver status {res.status})")
    Xv = {k: (res.values[f"X_{_tok(k)}"] + res.values[f"X_{_tok(k)}"].T) / 2 for k in modes}
    mats = dict(system.matrices)
    mats.update({"tau_d": _one(tau), "alpha": _one(alpha), "c_jump": _one(c)})
    cons_c = [Constraint("tau_d_pos", E.mat("tau_d"), ">", number_str(tau / 2))]
    if alpha > 0:
        cons_c.append(Constraint("alpha_pos", E.mat("alpha"), ">", number_str(alpha / 2)))
        # c <= exp(-2 alpha tau_d): a 1x1 expm enclosure
        ex = E.expm(E.kron(E.scale(-2, E.mat("alpha")), E.mat("tau_d")), 1)
        gap = math.exp(-2 * alpha * tau) - c
        cons_c.append(Constraint("c_jump_rate", E.sub(ex, E.mat("c_jump")), ">",
                                 number_str(gap / 2)))
    lo, hi = np.inf, -np.inf
    for k in modes:
        nm = f"X_{_tok(k)}"
        mats[nm] = Xv[k]
        ev = np.linalg.eigvalsh(Xv[k])
        lo, hi = min(lo, ev[0]), max(hi, ev[-1])
        A = system.floats[k]
        F = A.T @ Xv[k] + Xv[k] @ A + 2 * alpha * Xv[k]
        lm = _lam_max(F)
        if lm >= 0:
            raise CertificateError(f"{system.description}: the solver's X misses an LMI")
        cons_c.append(Constraint(f"flow_{_tok(k)}", E.add(
            E.sym(E.matmul(E.mat(nm), system.trees[k])),
            E.kron(E.scale(2, E.mat("alpha")), E.mat(nm))), "<", number_str(-0.5 * lm)))
        et = E.expm(E.kron(E.mat("tau_d"), system.trees[k]), 1)
        for j in dc.successors(k):
            F = Ex[k].T @ Xv[j] @ Ex[k] - c * Xv[k]
            lm = _lam_max(F)
            if lm >= 0:
                raise CertificateError(f"{system.description}: the solver's X misses an LMI")
            cons_c.append(Constraint(
                f"jump_{_tok(k)}_to_{_tok(j)}",
                E.sub(E.matmul(E.T(et), E.mat(f"X_{_tok(j)}"), et),
                      E.kron(E.mat("c_jump"), E.mat(nm))), "<", number_str(-0.5 * lm)))
    gamma, beta = lo * (1 - 1e-4), hi * (1 + 1e-4)
    kappa = math.sqrt(beta / gamma) * (1 + 1e-9)
    mats.update({"gamma": _one(gamma), "beta": _one(beta), "kappa": _one(kappa)})
    for k in modes:
        nm = f"X_{_tok(k)}"
        ev = np.linalg.eigvalsh(Xv[k])
        cons_c.append(Constraint(f"lower_{_tok(k)}", E.sub(E.mat(nm), E.kron(E.mat("gamma"),
                                                                           E.eye(n))), ">",
                                 number_str(0.5 * (ev[0] - gamma))))
        cons_c.append(Constraint(f"upper_{_tok(k)}", E.sub(E.mat(nm), E.kron(E.mat("beta"),
                                                                           E.eye(n))), "<",
                                 number_str(0.5 * (beta - ev[-1]))))
    cons_c.append(Constraint("kappa", E.sub(E.matmul(E.mat("kappa"), E.mat("kappa"),
                                                     E.mat("gamma")), E.mat("beta")), ">=", "0"))
    claim = Claim(
        name="dwell_time_stable", reference="Geromel & Colaneri (2006), Theorem 1",
        kind="dwell-time", values={"decay_rate": alpha, "kappa": kappa, "dwell_time": tau},
        statement=(f"every switching signal among modes {[str(k) for k in modes]} with dwell "
                   f">= tau_d and switches along {[(str(a), str(b)) for a, b in dc.transitions]} "
                   "is exponentially stable: V = x^T X_sigma x with sym(X_i A_i) + 2 alpha X_i "
                   "< 0 in every mode and expm(tau_d A_i)^T X_j expm(tau_d A_i) < c X_i, "
                   "c <= exp(-2 alpha tau_d), at every allowed switch i -> j (expm enclosed "
                   "rigorously); gamma I < X_i < beta I, kappa^2 gamma >= beta: "
                   "|x(t)| <= kappa exp(-alpha t) |x(0)|"),
        constraints=tuple(cons_c))
    problem = {"system": system.kind, "description": system.description,
               "modes": [str(k) for k in modes], "min_dwell": number_str(tau),
               "max_dwell": None,
               "transitions": [[str(a), str(b)] for a, b in dc.transitions], "method": "expm"}
    cert, ver = _certify("switching-dwell-time", f"{system.description}: {dc}", mats,
                         [claim, *system.extra_claims], problem, verify_mode)
    if not ver.ok:
        raise CertificateError(f"{system.description}: the {dc} certificate does not verify "
                               f"({', '.join(ver.failed)})")
    return DwellTimeCertificate(cert, ver, dc, alpha, kappa, 0)


@dataclass(frozen=True)
class DwellBisection:
    """Result of :func:`minimum_dwell_time` / :func:`maximum_dwell_time`."""

    value: float
    certificate: DwellTimeCertificate
    bracket: tuple
    steps: list


def minimum_dwell_time(system: SwitchedSystem, modes: Sequence, *, transitions=None,
                       lo: float = 1e-3, hi: float = 10.0, alpha: float = 0.0,
                       steps: Sequence[int] = (4,), rtol: float = 2e-2,
                       verify_mode: str = "fast", method: str = "expm") -> DwellBisection:
    """Smallest certified dwell time ``tau_d`` in ``[lo, hi]`` (bisection, solver-free checks).

    Each trial is a certificate verified in ``verify_mode`` (unknown counts as not verified);
    the returned certificate is re-verified in exact mode.

    Raises
    ------
    AssumptionError
        A mode is not Hurwitz (no dwell time can work).
    CertificateError
        Not certified even with dwell ``hi``.
    """
    from ..sdp import bisect

    system.require(modes)
    _require_hurwitz(system, modes)

    def test(x):
        dc = DwellTimeClass(tuple(modes), -x, None, transitions)
        try:
            c = dwell_time_certificate(system, dc, alpha=alpha, steps=steps,
                                       verify_mode=verify_mode, method=method)
        except CertificateError:
            return False, None
        return True, c

    b = bisect(test, -hi, -lo, rtol=rtol, max_steps=30)
    if b.best is None:
        raise CertificateError(f"{system.description}: switching among {list(modes)} cannot be "
                               f"certified even with dwell time {hi:g}")
    cert = b.best_payload
    final = cert.certificate.verify(mode="exact")
    if not final.ok:  # pragma: no cover - fast and exact agree on these margins
        raise CertificateError("the bisection's best dwell-time certificate fails in exact mode")
    return DwellBisection(-b.best, DwellTimeCertificate(cert.certificate, final, cert.dwell_class,
                                                        cert.rate, cert.kappa, cert.steps),
                          (-b.bracket[1], -b.bracket[0]), b.steps)


def maximum_dwell_time(system: SwitchedSystem, modes: Sequence, min_dwell: float, *,
                       transitions=None, hi: float = 10.0, alpha: float = 0.0,
                       steps: Sequence[int] = (4,), rtol: float = 2e-2,
                       verify_mode: str = "fast") -> DwellBisection:
    """Largest ``max_dwell`` certified for a ranged class ``[min_dwell, max_dwell]`` (bisection)."""
    from ..sdp import bisect

    system.require(modes)
    min_dwell = check_scalar(min_dwell, name="min_dwell", low=0.0, strict_low=True)

    def test(x):
        dc = DwellTimeClass(tuple(modes), min_dwell, x, transitions)
        try:
            c = dwell_time_certificate(system, dc, alpha=alpha, steps=steps,
                                       verify_mode=verify_mode)
        except CertificateError:
            return False, None
        return True, c

    b = bisect(test, min_dwell, hi, rtol=rtol, max_steps=30)
    if b.best is None:
        raise CertificateError(f"{system.description}: the ranged class over {list(modes)} cannot "
                               f"be certified even with max_dwell = min_dwell = {min_dwell:g}")
    cert = b.best_payload
    final = cert.certificate.verify(mode="exact")
    if not final.ok:  # pragma: no cover
        raise CertificateError("the bisection's best dwell-time certificate fails in exact mode")
    return DwellBisection(b.best, DwellTimeCertificate(cert.certificate, final, cert.dwell_class,
                                                       cert.rate, cert.kappa, cert.steps),
                          b.bracket, b.steps)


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
class SwitchingDesign:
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


_OPTIONS = {"mu", "gains", "decay_K", "decay_H", "gain_bound", "observer_decay",
            "alpha_fraction", "steps", "verify_mode", "check_assumptions", "lemma_conditions"}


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
    alpha_fraction : float, default 0.5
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
    from ..corp.design import _given_gains
    from ..corp.regulator import feedforward_gain, solve_regulator
    from ..corp.stabilize import observer_gain, state_feedback_gain
    from ..model.problems import CORP

    check_options(options, _OPTIONS, where="design_switching")
    if not isinstance(topology, SwitchingTopology):
        raise InputValueError("design_switching needs a SwitchingTopology")
    if isinstance(signal, DwellTimeClass | SwitchingTimes):
        raise InputValueError("design_switching needs a PeriodicSignal; certify dwell-time classes"
                              " with dwell_time_certificate")
    segs = _segments(signal)
    topology.require_modes(k for k, _ in segs)
    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    mu = check_scalar(options.get("mu", 1.5), name="mu", low=0.0, strict_low=True)
    decay_K = check_scalar(options.get("decay_K", 1.0), name="decay_K", low=0.0)
    decay_H = check_scalar(options.get("decay_H", 2.0), name="decay_H", low=0.0)
    gain_bound = check_scalar(options.get("gain_bound", 20.0), name="gain_bound", low=0.0,
                              strict_low=True)
    obs_decay = check_scalar(options.get("observer_decay", 2.0), name="observer_decay", low=0.0,
                             strict_low=True)
    frac = check_scalar(options.get("alpha_fraction", 0.5), name="alpha_fraction", low=0.0,
                        high=0.99, strict_low=True)
    steps = tuple(options.get("steps", (2, 4, 8, 16)))
    vmode = options.get("verify_mode", "exact")
    if vmode not in ("exact", "fast", "auto"):
        raise InputValueError(f"verify_mode must be 'exact', 'fast' or 'auto', got {vmode!r}")

    report = check_switching(topology, signal, feedback=feedback)
    if options.get("check_assumptions", True) and not report.ok:
        raise AssumptionError(report.first_failure(), report)

    # gains: reuse the ch. 2 parser on an equivalent static problem (same agents)
    U = topology.union_graph([k for k, _ in segs])
    static = CORP(topology.leader, topology.agents, U, name=topology.name)
    raw = dict(options.get("gains") or {})
    Gin = raw.pop("G", None)
    given = _given_gains(static, raw, feedback)
    reg = tuple(solve_regulator(ag, topology.S, who=f"agent {i}")
                for i, ag in enumerate(topology.agents, start=1))
    K1s = given.get("K1", [None] * topology.N)
    Hs = given.get("H", [None] * topology.N)
    gains = []
    for i, ag in enumerate(topology.agents, start=1):
        K1 = K1s[i - 1]
        if K1 is None:
            K1 = state_feedback_gain(ag.A, ag.B, decay=decay_K, who=f"agent {i}")
        g = {"K1": np.asarray(K1, float), "K2": feedforward_gain(reg[i - 1], K1)}
        if feedback == "output":
            H = Hs[i - 1]
            if H is None:
                H = observer_gain(ag.A, ag.Cx, decay=decay_H, who=f"agent {i}")
            g["H"] = np.asarray(H, float)
        gains.append(g)
    info = {}
    q = topology.q
    if Gin is not None:
        if not isinstance(Gin, list | tuple) or len(Gin) != topology.N:
            raise InputValueError(f"gains['G'] must be a list with one entry per agent "
                                  f"({topology.N})")
        G = []
        for i, Gi in enumerate(Gin, start=1):
            p = topology.p(i)
            if Gi is None or np.size(Gi) == 0 or (np.isscalar(Gi) and Gi == 0):
                G.append(np.zeros((q, p)))
                continue
            Gi = check_matrix(Gi, name=f"G of agent {i}")
            if Gi.shape != (q, p):
                hint = " (the thesis prints G transposed: pass G.T)" if Gi.shape == (p, q) else ""
                raise DimensionError(f"G of agent {i} must be {q}x{p}, got "
                                     f"{Gi.shape[0]}x{Gi.shape[1]}{hint}")
            G.append(np.asarray(Gi))
        P = given.get("P")
        if P is None:
            P = _fit_P(topology, signal, G, mu)
        info["observer"] = "given gains"
    else:
        od = design_averaged_observer(topology, signal, mu=mu, gain_bound=gain_bound,
                                      max_decay=obs_decay,
                                      lemma_conditions=options.get("lemma_conditions", True))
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
        po = periodic_certificate(obs, signal, alpha_fraction=frac, steps=steps,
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
        problem={"name": topology.name, "N": topology.N, "q": q, "feedback": feedback,
                 "sequence": [str(k) for k, _ in segs],
                 "durations": [number_str(d) for _, d in segs],
                 "modes": [str(k) for k in topology.labels],
                 "agent_dims": [{"n": a.n, "m": a.m, "p": a.p} for a in topology.agents]},
        provenance={"solvers": sdp.solver_versions(), "design_options": {
            "mu": mu, "decay_K": decay_K, "decay_H": decay_H, "gain_bound": gain_bound,
            "observer_decay": obs_decay, "alpha_fraction": frac, "steps": list(steps),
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
