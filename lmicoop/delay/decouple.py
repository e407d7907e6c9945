"""Exact decoupling of delay networks of identical agents, certified on the network's LMI.

For a network of ``N`` agents with ``q`` states each, ``x = col(x_1, ..., x_N)``, whose data
are Kronecker combinations ``A_k = sum_m C_km (x) B_km`` with *commuting, diagonalisable*
agent-level matrices ``C_km`` (identical agents, one delay function shared by every link of a
group, e.g. the observer error (7.4) of identical agents that all measure the leader alike:
``A0 = I (x) S``, ``A1 = -mu (calL (x) I + I (x) G C)``), a real basis ``T`` of the joint
invariant subspaces (the Laplacian's eigenbasis; complex eigenvalues give real 2x2 blocks)
turns the system into a direct sum of small systems: with ``x = (T (x) I_q) z``,

.. math::

    \\hat A_k = (W \\otimes I_q) A_k (T \\otimes I_q), \\qquad W = T^{-1},

is block-diagonal with blocks of ``q`` or ``2q`` states.  :func:`agent_decoupling` finds
``T`` (a generic combination of the ``C_km``, its eigenvectors, orthonormalised per block)
and refuses when the transformed data are not block-diagonal (different agents, different
delay functions on different links, a non-diagonalisable coupling).

:func:`certify_max_delay_decoupled` certifies each small block with the ordinary
Lyapunov-Krasovskii programs of :mod:`lmicoop.delay.lk` (the blocks with the smallest exact
margin first) and then **proves the network's own LMI**: the network's decision matrices are
``X = (I (x) W (x) I_q)^T X_z (I (x) W (x) I_q)``, ``X_z`` the block-diagonal matrices of the
blocks, and the certificate (kind ``delay-decoupled-max-h``, a structured certificate) stores
the network data ``A0, A1, ...`` (sparse), ``W`` (``N x N``), ``h`` and the ``X_z`` (sparse),
with every LMI written over them.  The verifier evaluates the network LMI at the original
matrices; nothing about ``T`` has to be trusted: an edited ``A0``, ``W`` or block fails the
check.  (The congruence ``Phi(A, X) = (I (x) V)^T Phi(A_hat, X_z) (I (x) V)``, ``V = W (x)
I_q``, is what makes the network LMI hold; the verifier checks its left-hand side directly.)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from fractions import Fraction

import numpy as np
import scipy.sparse as sp

from .. import sdp
from ..claims import Claim, Constraint
from ..errors import AssumptionError, DimensionError, InputValueError
from ..validation import check_scalar
from ..verification import expr as E
from .bound import DelayBound, _jsonable, _system_dict
from .lk import _program_for, _spec
from .search import (
    _check_rtol,
    _require_delay_free_stable,
    _search,
    _search_options,
    search_ends,
)
from .solve import (
    CHECK_MODE,
    SAFETY,
    SOLVER_SETTINGS,
    _margin_for,
    _Point,
    _SolverCache,
    _test_point,
)
from .systems import DelaySystem

__all__ = ["AgentDecoupling", "agent_decoupling", "certify_max_delay_decoupled",
           "decoupled_delay_margin", "detect_decoupling"]

#: Largest off-block entry of the transformed data (relative to the data norm) accepted as
#: rounding; above it the system is refused as not exactly decoupled.
DECOUPLING_TOL = 1e-9

#: Blocks added to the searched set, one per round, before the search takes every block.
ACTIVE_SET_ROUNDS = 4

#: Kind of the certificate written by :func:`certify_max_delay_decoupled`.
KIND = "delay-decoupled-max-h"


@dataclass(frozen=True, eq=False)
class AgentDecoupling:
    """A real agent-level basis that block-diagonalises a network delay system.

    Attributes
    ----------
    N, q : int
        Agents and states per agent (``n = N q``).
    T : ndarray, shape (N, N)
        ``x = (T (x) I_q) z``; the columns of each group are orthonormal.
    W : ndarray, shape (N, N)
        ``T^{-1}`` in floating point (``z = (W (x) I_q) x``); the certificate stores ``W``.
    groups : tuple of tuple of int
        Agent-level columns of ``T`` per invariant block: ``(c,)`` for a real eigenvalue,
        ``(c, c + 1)`` for a complex pair (a real 2x2 block).
    eigenvalues : tuple of complex
        The generic combination's eigenvalue of each group (for reports).
    residual : float
        Largest off-block entry of the transformed data relative to the data norm.
    """

    N: int
    q: int
    T: np.ndarray
    W: np.ndarray
    groups: tuple
    eigenvalues: tuple
    residual: float

    @property
    def n(self) -> int:
        return self.N * self.q

    def z_blocks(self) -> list[list[int]]:
        """The ``z`` coordinates of each group (``z`` index ``c q + r``)."""
        q = self.q
        return [sorted(c * q + r for c in g for r in range(q)) for g in self.groups]

    def mask(self) -> np.ndarray:
        """Boolean ``n x n`` pattern of the block-diagonal part in ``z`` coordinates."""
        m = np.zeros((self.n, self.n), dtype=bool)
        for b in self.z_blocks():
            m[np.ix_(b, b)] = True
        return m

    def transformed(self, system: DelaySystem) -> DelaySystem:
        """The system in ``z = (W (x) I_q) x`` with the off-block rounding set to zero.

        Its :meth:`~DelaySystem.components` are the small blocks; the certificate never
        relies on this matrix (it checks the network's own LMI).
        """
        Wk = np.kron(self.W, np.eye(self.q))
        Tk = np.kron(self.T, np.eye(self.q))
        mask = self.mask()
        mats = [np.where(mask, Wk @ M @ Tk, 0.0) for M in (system.A0, *system.Ad)]
        return DelaySystem(mats[0], mats[1:], ratios=system.ratios, h_min=system.h_min,
                           name=f"{system.name} [decoupled]", meta=dict(system.meta))


def _agent_slices(M: np.ndarray, q: int) -> list[np.ndarray]:
    return [M[r::q, c::q] for r in range(q) for c in range(q)]


def agent_decoupling(system: DelaySystem, q: int, *, tol: float = DECOUPLING_TOL,
                     seed: int = 0) -> AgentDecoupling:
    """Find the agent-level basis that block-diagonalises ``system`` exactly.

    The ``N x N`` slices ``M[r::q, c::q]`` of every matrix span the agent-level algebra; a
    random combination ``G`` of them is diagonalised (``numpy.linalg.eig``), its
    eigenvectors give real blocks (``[Re v, Im v]`` for a complex pair, orthonormalised), and
    the transformed data must be block-diagonal up to ``tol`` (relative).

    Raises
    ------
    DimensionError
        ``n`` is not a multiple of ``q``.
    AssumptionError
        The system does not decouple (agents or delay groups differ, or the coupling is
        defective).
    """
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    if isinstance(q, bool) or not isinstance(q, int | np.integer) or q < 1:
        raise InputValueError(f"q (states per agent) must be a positive integer, got {q!r}")
    q = int(q)
    if system.n % q:
        raise DimensionError(f"{system.n} states are not N agents of q = {q} states")
    N = system.n // q
    tol = check_scalar(tol, name="tol", low=0.0, strict_low=True)
    mats = [system.A0, *system.Ad]
    slices = [C for M in mats for C in _agent_slices(M, q) if np.any(C)]
    rng = np.random.default_rng(seed)
    G = sum(rng.standard_normal() * C for C in slices) if slices else np.zeros((N, N))
    lam, V = np.linalg.eig(G)
    scale = max(1.0, float(np.abs(lam).max()))
    cols, groups, eigs = [], [], []
    for li, v in zip(lam, V.T):
        if abs(li.imag) <= 1e-10 * scale:
            u = v.real if np.linalg.norm(v.real) >= np.linalg.norm(v.imag) else v.imag
            groups.append((len(cols),))
            cols.append(u / np.linalg.norm(u))
            eigs.append(complex(li.real))
        elif li.imag > 0:
            Q, _ = np.linalg.qr(np.column_stack([v.real, v.imag]))
            groups.append((len(cols), len(cols) + 1))
            cols.extend([Q[:, 0], Q[:, 1]])
            eigs.append(complex(li))
    if len(cols) != N:
        raise AssumptionError(f"{system.name}: the agent-level coupling has unpaired complex "
                              "eigenvalues; no real block decoupling found")
    T = np.column_stack(cols)
    cond = np.linalg.cond(T)
    if not np.isfinite(cond) or cond > 1e8:
        raise AssumptionError(
            f"{system.name}: the agent-level coupling is not diagonalisable (eigenvector "
            f"condition number {cond:.3g}); no exact decoupling")
    W = np.linalg.inv(T)
    dec = AgentDecoupling(N, q, T, W, tuple(groups), tuple(eigs), 0.0)
    Wk, Tk, mask = np.kron(W, np.eye(q)), np.kron(T, np.eye(q)), dec.mask()
    worst = 0.0
    for M in mats:
        B = Wk @ M @ Tk
        off = np.abs(np.where(mask, 0.0, B)).max() if N > 1 else 0.0
        worst = max(worst, float(off) / max(1.0, float(np.linalg.norm(M, 2))))
    if worst > tol:
        raise AssumptionError(
            f"{system.name}: the network does not decouple exactly (off-block residual "
            f"{worst:.3g} > {tol:g}): the agents, or the delay functions of different links, "
            "differ; use certify_max_delay")
    return replace(dec, residual=worst)


#: largest ``n`` for which :func:`detect_decoupling` tries every divisor ``q`` (above it only
#: the ``meta["states_per_agent"]`` hint); smallest ``N`` it reports
DETECT_MAX_STATES = 2000
DETECT_MIN_AGENTS = 2


def _slices_commute(mats: list, q: int, rng) -> bool:
    """Cheap pre-test: two random combinations of the ``N x N`` agent slices commute (true
    for the Kronecker data ``sum C (x) B`` of identical agents on a common delay, whose slices
    are polynomials in the Laplacian; a non-commutative algebra that still splits into real
    2x2 blocks is not looked for)."""
    N = mats[0].shape[0] // q
    # M[r::q, c::q] for every (r, c) at once: M.reshape(N, q, N, q)[:, r, :, c]
    stack = np.stack([M.reshape(N, q, N, q) for M in mats])  # (K, N, q, N, q)
    if not np.any(stack):
        return False
    G1, G2 = (np.einsum("kirjc,krc->ij", stack, rng.standard_normal((len(mats), q, q)))
              for _ in range(2))
    c = G1 @ G2 - G2 @ G1
    return float(np.abs(c).max()) <= 1e-9 * max(1.0, float(np.abs(G1).max() *
                                                           np.abs(G2).max()))


def detect_decoupling(system: DelaySystem) -> AgentDecoupling | None:
    """The exact agent decoupling of ``system``, found from its matrices alone, or ``None``.

    Used by ``method="auto"`` (:func:`lmicoop.delay.certify_max_delay`).  Tries ``q =
    system.meta["states_per_agent"]`` (set by :func:`~lmicoop.delay.observer_error_system`
    and :class:`~lmicoop.delay.DelayNetwork`) first, then every divisor ``q`` of ``n`` with at
    least :data:`DETECT_MIN_AGENTS` agents, smallest ``q`` first (the finest split): a
    divisor whose agent slices do not commute (:func:`_slices_commute`, two ``N x N``
    products) is skipped, the others go through :func:`agent_decoupling` (which decides).
    A floating-point search for the structure ``A_k = sum C_km (x) B_km``; nothing found
    here is trusted by a certificate (the decoupled certificate proves the network's LMI).
    """
    n = system.n
    hint = system.meta.get("states_per_agent")
    qs = []
    if isinstance(hint, int | np.integer) and hint >= 1 and n % int(hint) == 0:
        qs.append(int(hint))
    if n <= DETECT_MAX_STATES:
        qs += [q for q in range(1, n // DETECT_MIN_AGENTS + 1) if n % q == 0 and q not in qs]
    mats = [system.A0, *system.Ad]
    rng = np.random.default_rng(1)
    for q in qs:
        if n // q < DETECT_MIN_AGENTS or not _slices_commute(mats, q, rng):
            continue
        try:
            return agent_decoupling(system, q)
        except (AssumptionError, np.linalg.LinAlgError):
            continue
    return None


def decoupled_delay_margin(system: DelaySystem, q: int, *,
                           decoupling: AgentDecoupling | None = None) -> tuple[float, list]:
    """Exact constant-delay margin of a decoupled network: the smallest margin of its blocks.

    Returns ``(h_star, [(z coordinates, margin) per block])``.  A floating-point
    measurement (:func:`lmicoop.delay.spectrum.exact_delay_margin` on each block), used to
    rate certificates; the blocks have ``q`` or ``2 q`` states, so this scales to any ``N``.
    """
    from .spectrum import exact_delay_margin

    dec = decoupling or agent_decoupling(system, q)
    sz = dec.transformed(system)
    per = [(c, float(exact_delay_margin(sz.subsystem(c)))) for c in sz.components()]
    return min(m for _c, m in per), per


# ---------------------------------------------------------------------------
# the network certificate: trees over the original data, decision matrices through W
# ---------------------------------------------------------------------------


def _substitute(tree, repl: dict):
    """Copy of ``tree`` with every ``mat(name)`` in ``repl`` replaced by ``repl[name]``."""
    return E.map_matrices(tree, lambda node: repl.get(node.get("name")))


def _network_variable(name: str, rows: int, cols: int, n: int, q: int) -> dict:
    """``V_r^T X_z V_c`` with ``V_b = I_b (x) W (x) I_q`` (the network's matrix ``name``)."""
    Wq = E.kron(E.mat("W"), E.eye(q))

    def V(b):
        return Wq if b == 1 else E.kron(E.eye(b), Wq)

    return E.matmul(E.T(V(rows // n)), E.mat(f"{name}_z"), V(cols // n))


def _assemble_z(n: int, variables: dict, part_values: list) -> dict:
    """Full ``z``-coordinate decision matrices (sparse) from the blocks' matrices."""
    out = {}
    for name, (r, c, _s) in variables.items():
        rows_i, cols_i, vals = [], [], []
        for idx, nb, values in part_values:
            V = np.asarray(values[name])
            br, bc = V.shape[0] // nb, V.shape[1] // nb
            ri = np.array([b * n + i for b in range(br) for i in idx])
            ci = np.array([b * n + i for b in range(bc) for i in idx])
            R, C = np.meshgrid(ri, ci, indexing="ij")
            keep = V != 0
            rows_i.append(R[keep])
            cols_i.append(C[keep])
            vals.append(V[keep])
        out[name] = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows_i),
                                                            np.concatenate(cols_i))),
                                  shape=(r, c))
    return out


def _network_program(system: DelaySystem, h: float, spec: dict):
    """The network's LK program at ``h`` (its trees and variable shapes; not solved)."""
    return _program_for(DelaySystem(system.A0, system.Ad, ratios=system.ratios,
                                    h_min=system.h_min, name=system.name), h, spec)


def certify_max_delay_decoupled(
    system: DelaySystem,
    q: int,
    *,
    decoupling: AgentDecoupling | None = None,
    critical: int = 2,
    verify_mode: str = "auto",
    block_margins: list | None = None,
    info: dict | None = None,
    **search,
) -> DelayBound:
    """Largest verified delay scale ``h`` of a network that decouples exactly.

    The blocks of :func:`agent_decoupling` are certified with the programs of
    :func:`lmicoop.delay.certify_max_delay` (same methods, same solver-free check of every
    block at every point); the search runs first on the ``critical`` blocks of smallest
    exact margin, then every block is solved at the bound found; a block that fails there
    joins the searched set and the search goes on below (up to :data:`ACTIVE_SET_ROUNDS`
    rounds, then over all blocks).  The result is then proved on the **network's**
    LMI (rigorous fast mode, :mod:`lmicoop.verification.sparse_decide`) with the network
    decision matrices ``(I (x) W (x) I_q)^T X_z (I (x) W (x) I_q)``, and the structured
    certificate (kind ``delay-decoupled-max-h``) is verified with ``verify_mode`` before it
    is returned.

    Parameters
    ----------
    system : DelaySystem
        A network of identical agents (``n = N q``), e.g. the observer error (7.4) with a
        common delay.
    q : int
        States per agent.
    **search
        The search keywords of :func:`lmicoop.delay.certify_max_delay` (``variation``,
        ``rate``, ``method``, ``order``, ``h_max``, ``h_lo``, ``rtol``, ``max_steps``,
        ``margin``), as there; the default ``h_max`` is the exact margin
        :func:`decoupled_delay_margin`.
    decoupling : AgentDecoupling, optional
        A precomputed :func:`agent_decoupling`.
    critical : int
        Blocks searched first (smallest exact margin).
    verify_mode : {"auto", "fast", "exact"}
        Mode of the final certificate check (``"auto"``: exact up to 300 rows).
    block_margins : list, optional
        The second value of :func:`decoupled_delay_margin` for this ``decoupling`` (saves
        recomputing the blocks' exact margins; they only order the blocks and set the
        default ``h_max``, they never enter the certificate).
    info : dict, optional
        Recorded in the result's ``info`` and the certificate's ``problem["info"]`` (the
        ``method="auto"`` choice of :func:`lmicoop.delay.certify_max_delay`).

    Returns
    -------
    DelayBound
        ``certificate`` is a :class:`lmicoop.scale.StructuredCertificate`.

    Raises
    ------
    AssumptionError
        The system does not decouple, or is not stable without delay.
    """
    from ..scale.certificate import StructuredCertificate

    variation, rate, method, order, h_max, h_lo, rtol, max_steps, margin = _search_options(
        search, where="certify_max_delay_decoupled")
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    spec = _spec(variation, rate, method, order)
    rtol = _check_rtol(rtol)
    if verify_mode not in ("auto", "fast", "exact"):
        raise InputValueError(f"verify_mode must be auto, fast or exact, got {verify_mode!r}")
    t0 = time.perf_counter()
    dec = decoupling or agent_decoupling(system, q)
    m = _margin_for(system, margin)
    floor = system.h_min if spec["variation"] != "constant" else 0.0
    if h_lo is None and floor == 0.0:
        _require_delay_free_stable(system)
    if block_margins is None:
        hstar, per = decoupled_delay_margin(system, dec.q, decoupling=dec)
    else:
        per = [(list(c), float(hm)) for c, hm in block_margins]
        hstar = min(hm for _c, hm in per)
    exact_top = h_max is None and np.isfinite(hstar) and hstar > 0
    if h_max is None:
        h_max = float(hstar) if exact_top else 100.0
    h_max, h_lo, explicit_lo = search_ends(h_max, h_lo, floor)
    sz = dec.transformed(system)
    order_ = sorted(range(len(per)), key=lambda i: per[i][1])
    parts = [(per[i][0], sz.subsystem(per[i][0]), per[i][1]) for i in order_]
    caches = [_SolverCache(parametrized=True) for _ in parts]
    log: list = []

    def test_parts(h, which):
        points = {}
        for i in which:
            idx, psys, _hm = parts[i]
            verdict, point = _test_point(lambda psys=psys: _program_for(psys, h, spec), m,
                                         log, h, "h", caches[i])
            log[-1]["block"] = i
            if verdict is not True:
                return verdict, None
            points[i] = point
        return True, points

    chain = _neighbour_chain(parts, dec)

    def all_blocks(h, known=None):
        """Every block at ``h``: first the neighbour's LK matrices (fast proof), else a solve."""
        points = dict(known or {})
        last: dict = {}
        for i in chain:
            size = len(parts[i][0])
            if i in points:
                last[size] = points[i].values
                continue
            prog = _program_for(parts[i][1], h, spec)
            if size in last:
                tc = time.perf_counter()
                if _fast_proof(prog, last[size], m):
                    points[i] = _Point(prog, last[size], None, {}, "reused")
                    log.append({"h": h, "block": i, "verdict": True, "reused": True,
                                "check_s": round(time.perf_counter() - tc, 4)})
                    continue
            verdict, point = _test_point(lambda prog=prog: prog, m, log, h, "h")
            log[-1]["block"] = i
            if verdict is not True:
                failed.append(i)
                return verdict, None
            points[i] = point
            last[size] = point.values
        return True, points

    everything = list(range(len(parts)))
    first = everything[:max(1, int(critical))]
    failed: list = []
    bis = _search(lambda h: test_parts(h, first), h_lo, h_max, rtol=rtol,
                  max_steps=max_steps, test_hi=not exact_top)
    best, points = bis.best, None
    # a block that fails at the bound joins the searched set and the search goes on below
    # it (an active set; measured at N = 100, fast-varying Jensen + RCC: the search over
    # every block took 126 solves); after ACTIVE_SET_ROUNDS rounds, every block
    for _round in range(ACTIVE_SET_ROUNDS + 1):
        if best is None:
            break
        ok, points = all_blocks(best, bis.best_payload)
        if ok is True:
            break
        if _round == ACTIVE_SET_ROUNDS or not failed or failed[-1] in first:
            bis = _search(all_blocks, h_lo, best, rtol=rtol, max_steps=max_steps,
                          test_hi=False)
            best, points = bis.best, bis.best_payload
            break
        first = first + [failed[-1]]
        bis = _search(lambda h, which=tuple(first): test_parts(h, which), h_lo, best,
                      rtol=rtol, max_steps=max_steps, test_hi=False)
        best = bis.best
    net = None if best is None else _network_constraints(system, dec, best, spec, m, parts,
                                                           points)
    if net is None:
        return _uncertified(system, spec, bis, log, m, t0, info)
    prog, cons, data, zdata = net
    statement = (
        prog.statement.split(". (The system decouples")[0]
        + f". The network's decision matrices are X = (I (x) W (x) I_{dec.q})^T X_z "
        f"(I (x) W (x) I_{dec.q}) with the stored agent-level matrix W ({dec.N} x {dec.N}, "
        f"W ~ T^-1, T a real eigenbasis of the agent coupling) and block-diagonal X_z "
        f"({len(parts)} blocks of the decoupled system)")
    claim = Claim(name="delay_stability", reference=prog.reference + "; exact decoupling by "
                  "the agent-level eigenbasis (congruence), lmicoop.delay.decouple",
                  statement=statement, constraints=tuple(cons), kind="lmi",
                  values={**dict(prog.delays), "h": best, "margin": m})
    bound = DelayBound(
        parameter="h", value=float(best), h=float(best), gain=None,
        variation=spec["variation"], rate=spec["rate"], method=spec["method"],
        order=spec["order"], delays={k: float(v) for k, v in prog.delays.items()},
        exact_delays=dict(prog.delays), bracket=tuple(float(b) for b in bis.bracket),
        steps=tuple(log), margin=m, constraints=tuple(cons),
        decision={f"{k}_z": v.toarray() for k, v in zdata.items()},
        data={**{k: np.array(v) for k, v in data.items()}},
        statement=statement, reference=claim.reference, time_s=time.perf_counter() - t0,
        system_name=system.name)
    search = {"h_lo": h_lo, "h_max": h_max, "h_lo_given": explicit_lo, "rtol": rtol,
              "max_steps": max_steps, "h_max_is_exact_margin": bool(exact_top)}
    problem = {
        "system": {k: v for k, v in _system_dict(system).items() if k not in ("A0", "Ad")},
        "agents": dec.N, "states_per_agent": dec.q, "variation": bound.variation,
        "rate": None if bound.rate is None else float(bound.rate).hex(),
        "method": bound.method, "order": bound.order, "parameter": "h",
        "search": _jsonable(search), "bracket": [float(b).hex() for b in bound.bracket],
        "blocks": [{"z": list(map(int, idx)), "exact_margin": _jsonable(hm)}
                   for idx, _s, hm in parts],
        "steps": _jsonable(list(log)),
        "info": _jsonable(dict(info or {})),
        "note": ("the LMIs are the network's own (data A0, A1, ...); the decision matrices "
                 "enter as (I (x) W (x) I_q)^T X_z (I (x) W (x) I_q); W is not trusted: any "
                 "W, X_z for which the network LMIs hold certify the claim"),
    }
    provenance = {
        "generator": "lmicoop.delay.decouple",
        "solver_versions": sdp.solver_versions(),
        "solver_settings": _jsonable(SOLVER_SETTINGS),
        "decoupling_residual": float(dec.residual),
        "check": {"mode": CHECK_MODE, "margin": float(m).hex(), "safety": SAFETY,
                  "network_check": f"the certificate itself, mode {verify_mode!r}"},
        "time_s": round(time.perf_counter() - t0, 3),
    }
    order_s = f" N={bound.order}" if bound.method == "bessel-legendre" else ""
    cert = StructuredCertificate.build(
        kind=KIND,
        title=(f"{system.name}: largest certified delay scale {best:.10g} ({bound.method}"
               f"{order_s}, {bound.variation} delays; {dec.N} agents decoupled)"),
        matrices={"h": np.array([[best]]), "W": dec.W},
        sparse_matrices={**{k: sp.csr_matrix(v) for k, v in data.items()
                            if k not in ("h", "W")},
                         **{f"{k}_z": v for k, v in zdata.items()}},
        claims=[claim], problem=problem, provenance=provenance)
    tc = time.perf_counter()
    rep = cert.verify(mode=verify_mode)
    log.append({"h": best, "network_check": "proved" if rep.ok else "failed",
                "check_s": round(time.perf_counter() - tc, 3), "mode": verify_mode})
    if not rep.ok:  # the blocks held but the network LMI (through W) is not proved
        return _uncertified(system, spec, bis, log, m, t0, info)
    return replace(bound, certificate=cert, steps=tuple(log), time_s=time.perf_counter() - t0,
                   info=dict(info or {}))


def _neighbour_chain(parts, dec) -> list[int]:
    """Block order for the final pass: the critical blocks, then nearest eigenvalue first
    (neighbouring blocks often accept each other's LK matrices)."""
    q = dec.q
    group_of = {c: g for g, cols in enumerate(dec.groups) for c in cols}
    lam = [dec.eigenvalues[group_of[idx[0] // q]] for idx, _s, _h in parts]
    order, rest = [0], set(range(1, len(parts)))
    while rest:
        j = min(rest, key=lambda k: (abs(lam[k] - lam[order[-1]]), k))
        order.append(j)
        rest.remove(j)
    return order


def _fast_proof(prog, values, m) -> bool:
    """Rigorous fast-mode proof of every LMI of ``prog`` at ``values`` (no exact fallback)."""
    from ..verification.definiteness import decide_constraint
    from .solve import _exact_env

    env = _exact_env(prog, values)
    if env is None or any(k not in values for k in prog.variables):
        return False
    for lmi in prog.lmis:
        scale = prog.g**lmi.shift
        d = decide_constraint(lmi.tree(), env, lmi.sense, Fraction(m) * scale, mode="fast",
                              context=f"LMI '{lmi.name}'")
        if d.status != "proved":
            return False
    return True


def _uncertified(system, spec, bis, log, m, t0, info=None) -> DelayBound:
    return DelayBound(parameter="h", value=None, h=None, gain=None,
                      variation=spec["variation"], rate=spec["rate"], method=spec["method"],
                      order=spec["order"], delays={}, bracket=tuple(bis.bracket),
                      steps=tuple(log), margin=m, time_s=time.perf_counter() - t0,
                      system_name=system.name, info=dict(info or {}))


def _network_constraints(system, dec, h, spec, m, parts, points):
    """The network's constraints at ``h`` over the stored matrices (proved by the caller)."""
    prog = _network_program(system, h, spec)
    n, q = system.n, dec.q
    part_values = [(parts[i][0], len(parts[i][0]), points[i].values) for i in points]
    zdata = _assemble_z(n, prog.variables, part_values)
    repl = {name: _network_variable(name, r, c, n, q)
            for name, (r, c, _s) in prog.variables.items()}
    cons = [Constraint(lmi.name, _substitute(lmi.tree(), repl), lmi.sense,
                       Fraction(m) * prog.g**lmi.shift) for lmi in prog.lmis]
    data = {**{k: v for k, v in prog.data.items()}, "W": dec.W}
    return prog, cons, data, zdata
