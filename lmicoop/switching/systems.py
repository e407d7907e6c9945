"""Switched linear systems of ch. 4-5: the observer error (4.5) and the closed loop, per mode.

:class:`SwitchedSystem` holds one matrix per mode (numeric and as an expression tree over
named matrices, so a certificate can rebuild it); :func:`observer_error_system` gives
``M_k = I_N kron S - mu blkdiag(G_i C_wi(k)) - mu (calL_k kron I_q)`` (4.5),
:func:`closed_loop_system` the closed loop under state or output feedback;
:func:`monodromy` the state-transition matrix over one period of a periodic signal;
:func:`prior_observer_matrices` / :func:`prior_method_applicable` the prior method
([41], [49]) the thesis compares with. Helpers shared by the certificate modules of this
package (names of matrices, eigenvalue bounds, :func:`_certify`) live here too.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.linalg import block_diag, expm

from .. import sdp
from ..errors import DimensionError, InputValueError
from ..validation import check_matrix, check_scalar
from ..verification import expr as E
from .topology import PeriodicSignal, SwitchingTopology, individual_detectability

__all__ = [
    "SwitchedSystem", "observer_error_system", "closed_loop_system", "prior_observer_matrices",
    "prior_method_applicable", "monodromy",
]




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
    from ..corp.claims import agent_matrices, regulator_claim

    claims = []
    for i, (ag, g, rs) in enumerate(zip(topology.agents, gains, reg), start=1):
        mats.update(agent_matrices(f"_{i}", ag, g, rs))
        claims.append(regulator_claim(f"_{i}", ag, g, rs, topology.S, "eqs. (2.3), (4.4)"))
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


def _certify(kind, title, mats, claims, problem, verify_mode):
    from ..certificate import Certificate

    cert = Certificate.build(kind=kind, title=title, matrices=mats, claims=claims,
                             problem=problem, provenance={"solvers": sdp.solver_versions()})
    ver = cert.verify(mode=verify_mode)
    return cert, ver
