"""Switching communication topologies and switching signals (thesis ch. 4, Section 4.1-4.2).

A :class:`SwitchingTopology` is a set of modes; mode ``k`` is a :class:`~lmicoop.model.Digraph`
(node 0 = leader, edge ``(source, target, w)``: *target listens to source*) together with the
leader measurement matrices ``C_wi(k)`` of every agent.  As in Section 4.3 the leader weight
``a_i0(k)`` is folded into ``C_wi(k)``: ``C_wi(k) = 0`` when agent ``i`` is not a child of the
leader in mode ``k`` (a non-zero ``C_wi(k)`` without a leader link is rejected).

Switching signals
-----------------
:class:`PeriodicSignal`
    A sequence of modes with positive durations repeated forever (eq. (4.29):
    :meth:`PeriodicSignal.uniform`).
:class:`DwellTimeClass`
    Every signal switching among the given modes with dwell time ``>= min_dwell`` (and,
    optionally, ``<= max_dwell`` and only along the allowed transitions).
:class:`SwitchingTimes`
    Explicit switching instants ``0 = t_0 < t_1 < ...`` and the mode held from each.

:func:`check_switching` checks the standing assumptions of ch. 4 (2.3.1-2.3.3, 4.2.1 and
2.5.1 for output feedback) and says what fails.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from numbers import Real

import numpy as np

from ..errors import DimensionError, InputValueError
from ..model.graphs import Digraph
from ..model.problems import LeaderFacts, check_leader_agents
from ..model.systems import Agent, Exosystem
from ..validation import check_matrix

__all__ = [
    "SwitchingTopology",
    "PeriodicSignal",
    "DwellTimeClass",
    "SwitchingTimes",
    "check_switching",
    "joint_connectivity_item",
    "combined_detectability_item",
    "individual_detectability",
]


def _label_str(k) -> str:
    return repr(k) if isinstance(k, str) else str(k)


def _positive_duration(x, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, Real | Fraction | np.floating | np.integer):
        raise InputValueError(f"{what} must be a positive number, got {x!r}")
    v = float(x)
    if not np.isfinite(v):
        raise InputValueError(f"{what} must be finite, got {v}")
    if v <= 0:
        raise InputValueError(f"{what} is {v:g}; durations must be positive")
    return v


@dataclass(frozen=True, eq=False)
class SwitchingTopology(LeaderFacts):
    """Leader, agents and a set of communication modes (graph + ``C_wi(k)``).

    Parameters
    ----------
    leader : Exosystem
    agents : sequence of Agent
        Agent ``i`` is ``agents[i - 1]``.  The agents' own ``Cw`` fields are ignored: the
        leader measurement switches with the mode and is given in ``Cw``.
    graphs : mapping label -> Digraph
        One digraph per mode, all on the same follower set ``1..N``.
    Cw : mapping label -> (mapping agent -> matrix), optional
        ``Cw[k][i]`` is ``C_wi(k)`` (``p_i x q``), the leader weight ``a_i0(k)`` included (see
        ``leader_weight_folded``).  Missing entries are zero.  Every agent keeps the same
        number of rows ``p_i`` in every mode.
    leader_weight_folded : bool, default True
        True: ``Cw`` already contains ``a_i0(k)`` (thesis convention).  False: the given
        matrices are multiplied by ``a_i0(k)``.
    name : str

    Raises
    ------
    DimensionError
        Modes with different numbers of agents; wrong ``C_wi`` shapes.
    InputValueError
        No modes; unknown agent index; a non-zero ``C_wi(k)`` without a leader link.
    """

    leader: Exosystem
    agents: tuple
    graphs: Mapping
    Cw: Mapping = field(default_factory=dict)
    leader_weight_folded: bool = True
    name: str = "switching"

    def __post_init__(self):
        agents = check_leader_agents(self.leader, self.agents, what="a switching topology")
        q = self.leader.q
        N = len(agents)
        if not isinstance(self.graphs, Mapping) or not self.graphs:
            raise InputValueError("graphs must be a non-empty mapping mode label -> Digraph")
        graphs = {}
        names = [str(k) for k in self.graphs]
        if len(set(names)) != len(names):
            raise InputValueError(f"mode labels must differ as text, got {names}")
        for k, g in self.graphs.items():
            if not isinstance(g, Digraph):
                raise InputValueError(f"mode {_label_str(k)}: the graph is not an lmicoop.Digraph")
            if g.N != N:
                raise DimensionError(
                    f"mode {_label_str(k)}: the graph has {g.N} followers but there are {N} "
                    "agents (every mode must have the same agents)"
                )
            graphs[k] = g
        Cw_in = self.Cw or {}
        if not isinstance(Cw_in, Mapping):
            raise InputValueError("Cw must be a mapping mode label -> {agent: matrix}")
        for k in Cw_in:
            if k not in graphs:
                raise InputValueError(
                    f"Cw is given for mode {_label_str(k)}, which is not one of the modes "
                    f"{[_label_str(x) for x in graphs]}"
                )
        # rows per agent
        rows: dict[int, int] = {}
        given: dict = {}
        for k, per in Cw_in.items():
            if not isinstance(per, Mapping):
                raise InputValueError(f"Cw[{_label_str(k)}] must be a mapping agent -> matrix")
            for i, M in per.items():
                if isinstance(i, bool) or not isinstance(i, int | np.integer) or not 1 <= i <= N:
                    raise InputValueError(
                        f"Cw[{_label_str(k)}]: agent {i!r} is not one of the agents 1..{N}"
                    )
                if M is None:
                    continue
                A = check_matrix(M, name=f"mode {_label_str(k)}: Cw_{i}", shape=(None, q))
                if i in rows and rows[i] != A.shape[0]:
                    raise DimensionError(
                        f"agent {i}: C_w{i} has {A.shape[0]} rows in mode {_label_str(k)} but "
                        f"{rows[i]} in another mode (p_{i} must not change with the mode)"
                    )
                rows[int(i)] = A.shape[0]
                given[(k, int(i))] = A
        Cw: dict = {}
        for k, g in graphs.items():
            a0 = g.leader_weights
            per = {}
            for i in range(1, N + 1):
                p = rows.get(i, 0)
                A = given.get((k, i), np.zeros((p, q)))
                if not self.leader_weight_folded:
                    A = a0[i - 1] * A
                if np.any(A != 0) and a0[i - 1] == 0:
                    raise InputValueError(
                        f"mode {_label_str(k)}: agent {i} measures the leader (C_w{i} != 0) but "
                        f"the graph has no leader link 0 -> {i} (C_wi(sigma) = 0 when agent i "
                        "is not a child of the leader)"
                    )
                A = np.array(A, dtype=float)
                A.setflags(write=False)
                per[i] = A
            Cw[k] = per
        object.__setattr__(self, "agents", agents)
        object.__setattr__(self, "graphs", graphs)
        object.__setattr__(self, "Cw", Cw)

    # basic facts -----------------------------------------------------------
    @property
    def N(self) -> int:
        """Number of agents."""
        return len(self.agents)

    @property
    def labels(self) -> list:
        """Mode labels in the order given."""
        return list(self.graphs)

    def p(self, i: int) -> int:
        """Rows ``p_i`` of ``C_wi``."""
        return self.Cw[self.labels[0]][i].shape[0]

    def agent(self, i: int) -> Agent:
        return self.agents[i - 1]

    def graph(self, k) -> Digraph:
        self.require_modes([k])
        return self.graphs[k]

    def Cw_of(self, k, i: int) -> np.ndarray:  # noqa: N802 - thesis notation
        """``C_wi(k)`` (leader weight folded in)."""
        self.require_modes([k])
        return self.Cw[k][i]

    def Cbar(self, k) -> np.ndarray:  # noqa: N802 - thesis notation
        """``C_w(k) = col(C_w1(k), ..., C_wN(k))``."""
        return np.vstack([self.Cw_of(k, i) for i in range(1, self.N + 1)])

    def follower_laplacian(self, k) -> np.ndarray:
        """``calL_k``: follower Laplacian of mode ``k``, leader links removed (eq. (4.5))."""
        return self.graph(k).follower_laplacian()

    def measures_leader(self, k, i: int) -> bool:
        return bool(np.any(self.Cw_of(k, i) != 0))

    def require_modes(self, labels: Iterable) -> None:
        """Raise :class:`InputValueError` if a label is not a mode."""
        for k in labels:
            if k not in self.graphs:
                raise InputValueError(
                    f"unknown mode {_label_str(k)}; the modes are "
                    f"{[_label_str(x) for x in self.graphs]}"
                )

    def union_graph(self, labels: Iterable | None = None) -> Digraph:
        """Union ``G_k1 u G_k2 u ...`` (weights added) of the given modes (all by default)."""
        labels = self.labels if labels is None else list(labels)
        self.require_modes(labels)
        A = sum(self.graphs[k].adjacency for k in labels)
        return Digraph(np.array(A, dtype=float))

    def integrated_Cw(self, signal) -> np.ndarray:  # noqa: N802
        """``C_w* = int over one window of C_w(sigma(t)) dt`` (eq. (4.15)), ``sum p_i x q``."""
        segs = _window_segments(signal)
        self.require_modes(k for k, _ in segs)
        return sum(d * self.Cbar(k) for k, d in segs)

    def __repr__(self) -> str:
        return (f"SwitchingTopology(name={self.name!r}, N={self.N}, q={self.q}, "
                f"modes={self.labels})")


@dataclass(frozen=True)
class PeriodicSignal:
    """``sigma`` runs through ``sequence``, mode ``sequence[j]`` for ``durations[j]``, repeated.

    Parameters
    ----------
    sequence : sequence of mode labels
    durations : sequence of positive numbers (same length)

    Raises
    ------
    InputValueError
        Empty sequence, length mismatch, zero/negative/non-finite durations.
    """

    sequence: tuple
    durations: tuple

    def __post_init__(self):
        seq = tuple(self.sequence)
        if not seq:
            raise InputValueError("a periodic signal needs at least one mode in its sequence")
        durs = tuple(self.durations)
        if len(durs) != len(seq):
            raise InputValueError(
                f"the sequence has {len(seq)} modes but {len(durs)} durations were given"
            )
        durs = tuple(_positive_duration(d, f"duration #{j + 1} (mode {_label_str(k)})")
                     for j, (k, d) in enumerate(zip(seq, durs)))
        object.__setattr__(self, "sequence", seq)
        object.__setattr__(self, "durations", durs)

    @classmethod
    def uniform(cls, sequence: Sequence, period: float) -> PeriodicSignal:
        """Eq. (4.29): each mode of ``sequence`` for ``period / len(sequence)``."""
        seq = tuple(sequence)
        if not seq:
            raise InputValueError("a periodic signal needs at least one mode in its sequence")
        T = _positive_duration(period, "the period")
        return cls(seq, tuple([T / len(seq)] * len(seq)))

    @property
    def period(self) -> float:
        return float(sum(self.durations))

    @property
    def modes(self) -> list:
        """Distinct modes used, in order of first appearance."""
        out = []
        for k in self.sequence:
            if k not in out:
                out.append(k)
        return out

    def mode_at(self, t: float):
        """Mode active at time ``t >= 0`` (right-continuous)."""
        tau = float(t) % self.period
        acc = 0.0
        for k, d in zip(self.sequence, self.durations):
            acc += d
            if tau < acc:
                return k
        return self.sequence[-1]

    def segments(self, t_final: float) -> list:
        """``[(t_start, t_end, mode), ...]`` covering ``[0, t_final]``."""
        out, t = [], 0.0
        while t < t_final:
            for k, d in zip(self.sequence, self.durations):
                if t >= t_final:
                    break
                te = min(t + d, t_final)
                if te > t:
                    out.append((t, te, k))
                t = t + d
        return out

    def __str__(self) -> str:
        return (f"periodic {list(self.sequence)} with durations "
                f"{[round(d, 6) for d in self.durations]} (period {self.period:g})")


@dataclass(frozen=True)
class DwellTimeClass:
    """All signals among ``modes`` whose dwell times lie in ``[min_dwell, max_dwell]``.

    Parameters
    ----------
    modes : sequence of mode labels
    min_dwell : float > 0
    max_dwell : float or None
        None: any dwell ``>= min_dwell`` (staying in a mode forever is allowed, so every mode
        must be stable on its own).  A number: a *ranged* dwell-time class.
    transitions : sequence of (from, to) or None
        Allowed switches; None means every switch ``i -> j``, ``i != j``.
    """

    modes: tuple
    min_dwell: float
    max_dwell: float | None = None
    transitions: tuple | None = None

    def __post_init__(self):
        modes = tuple(self.modes)
        if not modes:
            raise InputValueError("a dwell-time class needs at least one mode")
        if len(set(modes)) != len(modes):
            raise InputValueError(f"repeated mode in the dwell-time class {list(modes)}")
        tmin = _positive_duration(self.min_dwell, "min_dwell")
        tmax = self.max_dwell
        if tmax is not None:
            tmax = _positive_duration(tmax, "max_dwell")
            if tmax < tmin:
                raise InputValueError(f"max_dwell {tmax:g} is smaller than min_dwell {tmin:g}")
        tr = self.transitions
        if tr is None:
            tr = tuple((a, b) for a in modes for b in modes if a != b)
        else:
            tr = tuple(tuple(x) for x in tr)
            for x in tr:
                if len(x) != 2 or x[0] not in modes or x[1] not in modes:
                    raise InputValueError(f"transition {x!r} is not a pair of modes of the class")
                if x[0] == x[1]:
                    raise InputValueError(f"transition {x!r}: a switch must change the mode")
        object.__setattr__(self, "modes", modes)
        object.__setattr__(self, "min_dwell", tmin)
        object.__setattr__(self, "max_dwell", tmax)
        object.__setattr__(self, "transitions", tr)

    def successors(self, k) -> list:
        return [b for a, b in self.transitions if a == k]

    def __str__(self) -> str:
        rng = f">= {self.min_dwell:g}" if self.max_dwell is None else \
            f"in [{self.min_dwell:g}, {self.max_dwell:g}]"
        return f"dwell-time class over modes {list(self.modes)}, dwell {rng}"


@dataclass(frozen=True)
class SwitchingTimes:
    """Explicit switching: mode ``modes[j]`` on ``[times[j], times[j+1])``; the last one holds on.

    ``times[0]`` must be 0 and the times strictly increasing.
    """

    times: tuple
    modes: tuple

    def __post_init__(self):
        ts = tuple(float(t) for t in self.times)
        ms = tuple(self.modes)
        if not ts or len(ts) != len(ms):
            raise InputValueError("switching times and modes must be non-empty and of equal length")
        if ts[0] != 0.0:
            raise InputValueError(f"the first switching time must be 0, got {ts[0]:g}")
        for j in range(1, len(ts)):
            if not np.isfinite(ts[j]) or ts[j] <= ts[j - 1]:
                raise InputValueError(
                    f"switching times must increase strictly: t_{j} = {ts[j]:g} after "
                    f"t_{j - 1} = {ts[j - 1]:g} (zero or negative dwell)"
                )
        object.__setattr__(self, "times", ts)
        object.__setattr__(self, "modes", ms)

    @property
    def dwell_time(self) -> float:
        """Smallest dwell ``t_{j+1} - t_j`` (inf with a single mode)."""
        d = np.diff(self.times)
        return float(d.min()) if d.size else float("inf")

    def mode_at(self, t: float):
        j = int(np.searchsorted(self.times, float(t), side="right")) - 1
        return self.modes[max(j, 0)]

    def segments(self, t_final: float) -> list:
        out = []
        for j, (t0, k) in enumerate(zip(self.times, self.modes)):
            if t0 >= t_final:
                break
            t1 = self.times[j + 1] if j + 1 < len(self.times) else t_final
            out.append((t0, min(t1, t_final), k))
        return out


def _window_segments(signal) -> list:
    """``[(mode, duration), ...]`` of the window over which Assumption 4.2.1 is checked."""
    if isinstance(signal, PeriodicSignal):
        return list(zip(signal.sequence, signal.durations))
    if isinstance(signal, SwitchingTimes):
        if len(signal.times) == 1:
            raise InputValueError("an explicit signal with a single mode has no finite window")
        return [(k, t1 - t0) for t0, t1, k in signal.segments(signal.times[-1])]
    if isinstance(signal, DwellTimeClass):
        # the shortest admissible visit of every mode once (a necessary condition only)
        return [(k, signal.min_dwell) for k in signal.modes]
    raise InputValueError(
        f"unknown switching signal {type(signal).__name__}; use PeriodicSignal, DwellTimeClass "
        "or SwitchingTimes"
    )


def signal_modes(signal) -> list:
    if isinstance(signal, PeriodicSignal):
        return signal.modes
    if isinstance(signal, SwitchingTimes):
        return list(dict.fromkeys(signal.modes))
    if isinstance(signal, DwellTimeClass):
        return list(signal.modes)
    raise InputValueError(f"unknown switching signal {type(signal).__name__}")


# ---------------------------------------------------------------------------
# checks (Assumption 4.2.1 and the ch. 2 assumptions reused)
# ---------------------------------------------------------------------------

def joint_connectivity_item(topology: SwitchingTopology, labels: Sequence):
    """Assumption 4.2.1, first bullet: followers strongly connected in the union of ``labels``."""
    from ..corp.checks import CheckItem

    name, ref = "joint strong connectivity of the followers", "Assumption 4.2.1 (i)"
    U = topology.union_graph(labels)
    parts = U.strongly_connected_parts()
    if len(parts) == 1:
        return CheckItem(name, ref, True)
    A = U.adjacency
    deaf = [c for c in parts
            if not any(A[i, j] > 0 for i in c for j in range(1, U.N + 1) if j not in c)]
    lst = ", ".join(str(c) for c in parts)
    extra = "".join(f"; agent(s) {c} receive from no other follower" for c in deaf)
    return CheckItem(
        name, ref, False,
        f"in the union of modes [{', '.join(_label_str(k) for k in labels)}] the followers split "
        "into the "
        f"strongly connected parts {lst}{extra}",
    )


def combined_detectability_item(topology: SwitchingTopology, signal):
    """Assumption 4.2.1, second bullet: ``(S, int C_w dt)`` detectable over the window."""
    from ..corp.checks import AXIS_TOL, CheckItem, _distinct, _fmt, _rank_deficient

    name, ref = "integrated combined detectability of (S, int C_w dt)", "Assumption 4.2.1 (ii)"
    Cst = topology.integrated_Cw(signal)
    S, q = topology.S, topology.q
    bad = []
    for lam in _distinct(np.linalg.eigvals(S)):
        if lam.real < -AXIS_TOL:
            continue
        M = np.vstack([S - lam * np.eye(q), Cst])
        if _rank_deficient(M, q):
            _, _, vh = np.linalg.svd(M)
            v = vh[-1].conj()
            v = v / v[np.argmax(np.abs(v))]
            comps = [int(k) + 1 for k in np.flatnonzero(np.abs(v) > 1e-6)]
            bad.append(f"leader mode {_fmt(lam)} (w components {comps})")
    if bad:
        return CheckItem(name, ref, False,
                         "no agent measures " + "; ".join(bad) + " during the window")
    return CheckItem(name, ref, True)


def individual_detectability(topology: SwitchingTopology, labels: Sequence | None = None) -> list:
    """``(mode, agent)`` pairs with ``(S, C_wi(k))`` detectable: what the prior methods need."""
    from ..corp.checks import pbh_defects

    labels = topology.labels if labels is None else list(labels)
    out = []
    for k in labels:
        for i in range(1, topology.N + 1):
            C = topology.Cw_of(k, i)
            if np.any(C != 0) and not pbh_defects(topology.S, C, side="output",
                                                  unstable_only=True):
                out.append((k, i))
    return out


def check_switching(topology: SwitchingTopology, signal, *, feedback: str = "state"):
    """Check the standing assumptions of ch. 4 for ``topology`` under ``signal``.

    Items: Assumptions 2.3.1 (spectrum of S), 2.3.2 (stabilizable), 2.3.3 (regulator
    equations), 4.2.1 (joint strong connectivity over the window and integrated combined
    detectability), a leader link in the window, and 2.5.1 for output feedback.  The window is
    one period of a :class:`PeriodicSignal`, the whole list of a :class:`SwitchingTimes`, and
    every mode of a :class:`DwellTimeClass` once (necessary only: a dwell-time class may stay
    in one mode).

    Returns
    -------
    lmicoop.corp.checks.CheckReport
    """
    from ..corp.checks import CheckItem, CheckReport, check
    from ..model.problems import CORP

    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    labels = signal_modes(signal)
    topology.require_modes(labels)
    U = topology.union_graph(labels)
    base = check(CORP(topology.leader, topology.agents, U, name=topology.name), feedback=feedback)
    keep = ["exosystem spectrum on the imaginary axis", "(A_i, B_i) stabilizable",
            "regulator equations solvable"]
    if feedback == "output":
        keep.append("(A_i, Cx_i) detectable")
    items = [base[n] for n in keep[:3]]
    items.append(joint_connectivity_item(topology, labels))
    items.append(combined_detectability_item(topology, signal))
    leaders = [i for i in range(1, topology.N + 1)
               if any(topology.graphs[k].leader_weights[i - 1] > 0 for k in labels)]
    items.append(CheckItem("a leader link in the window", "Section 4.2", bool(leaders),
                           "" if leaders else "no agent is a child of the leader in any mode"))
    if feedback == "output":
        items.append(base[keep[3]])
    return CheckReport(tuple(items))
