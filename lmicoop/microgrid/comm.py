"""Communication of the secondary control: digraph (Fig. 8.7, (8.60)) and delay table (Table 8.1).

A :class:`DelayTable` holds periodic, piecewise-constant delays ``tau_ij(t)``
per communication link ``(i, j)`` (agent ``i`` receives from ``j``; ``j = 0``
is the reference).  Table 8.1 writes its rows as ``i <= t < i + 0.2 T`` with
``i = 1, 2, ...`` and ``T = 10``: read literally the rows overlap (``[1, 3)``
and ``[2, 4)``), so we read ``i`` as the start ``k T`` of the ``k``-th period,
i.e. ``tau(t)`` depends on ``(t mod T) / T`` (recorded in docs/microgrid.md).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import AssumptionError, InputValueError
from ..model import Digraph
from ..validation import check_scalar

__all__ = [
    "DelayTable",
    "table_8_1",
    "chain_graph",
    "check_communication",
]


@dataclass(frozen=True, eq=False)
class DelayTable:
    """Periodic piecewise-constant link delays with a stated bound.

    Parameters
    ----------
    period : float
        ``T > 0``.
    breaks : sequence of float
        Row boundaries as fractions of the period, ``0 = b_0 < b_1 < ... < b_R = 1``.
    values : mapping
        ``{(i, j): [tau in row 1, ..., tau in row R]}`` (seconds, ``>= 0``).
    bound : float
        The stated bound ``tau_bar``; every value must be ``<= bound``.
    """

    period: float
    breaks: tuple
    values: Mapping
    bound: float

    def __post_init__(self):
        T = check_scalar(self.period, name="delay table period T", low=0.0, strict_low=True)
        bound = check_scalar(self.bound, name="delay bound tau_bar", low=0.0, strict_low=True)
        try:
            br = tuple(float(b) for b in self.breaks)
        except (TypeError, ValueError):
            raise InputValueError("delay table breaks must be numbers") from None
        if len(br) < 2 or br[0] != 0.0 or br[-1] != 1.0 or any(
                b1 <= b0 for b0, b1 in zip(br, br[1:])):
            raise InputValueError("delay table breaks must increase from 0 to 1 (fractions of T)")
        rows = len(br) - 1
        if not isinstance(self.values, Mapping) or not self.values:
            raise InputValueError("delay table values must be a non-empty mapping {(i, j): [...]}")
        vals = {}
        for link, col in self.values.items():
            if (not isinstance(link, tuple) or len(link) != 2
                    or not all(isinstance(v, int) and not isinstance(v, bool) for v in link)
                    or link[0] < 1 or link[1] < 0 or link[0] == link[1]):
                raise InputValueError(f"delay table key {link!r} is not a link (i, j), i >= 1")
            col = list(col)
            if len(col) != rows:
                raise InputValueError(
                    f"delay table column tau_{link[0]}{link[1]} has {len(col)} rows, "
                    f"expected {rows}")
            out = []
            for r, v in enumerate(col, start=1):
                v = check_scalar(v, name=f"delay tau_{link[0]}{link[1]} in row {r}")
                if v < 0:
                    raise InputValueError(
                        f"delay tau_{link[0]}{link[1]} = {v} in row {r} is negative")
                if v > bound:
                    raise InputValueError(
                        f"delay tau_{link[0]}{link[1]} = {v} in row {r} exceeds the stated "
                        f"bound tau_bar = {bound}")
                out.append(v)
            vals[link] = tuple(out)
        object.__setattr__(self, "period", T)
        object.__setattr__(self, "bound", bound)
        object.__setattr__(self, "breaks", br)
        object.__setattr__(self, "values", vals)

    @property
    def links(self) -> list[tuple[int, int]]:
        return list(self.values)

    @property
    def max_delay(self) -> float:
        return max(max(c) for c in self.values.values())

    @property
    def min_delay(self) -> float:
        return min(min(c) for c in self.values.values())

    def row(self, t: float) -> int:
        """Row index (0-based) active at time ``t`` (``t < 0`` uses the periodic extension)."""
        frac = (t / self.period) % 1.0
        r = int(np.searchsorted(self.breaks, frac, side="right")) - 1
        return min(max(r, 0), len(self.breaks) - 2)

    def tau(self, link, t: float) -> float:
        """``tau_link(t)``."""
        if link not in self.values:
            raise InputValueError(f"the delay table has no link {link!r}")
        return self.values[link][self.row(t)]

    def function(self, link) -> Callable[[float], float]:
        """``t -> tau_link(t)``."""
        if link not in self.values:
            raise InputValueError(f"the delay table has no link {link!r}")
        return lambda t, lk=link: self.values[lk][self.row(t)]

    def switch_times(self, t_final: float) -> list[float]:
        """Row boundaries in ``(0, t_final)``."""
        out = []
        k = 0
        while k * self.period < t_final:
            for b in self.breaks[:-1]:
                s = (k + b) * self.period
                if 0.0 < s < t_final:
                    out.append(s)
            k += 1
        return sorted(set(out))

    def check_graph(self, graph: Digraph) -> None:
        """Every link of ``graph`` must have a delay column, and every column a link."""
        adj = graph.adjacency
        links = {(i, j) for i in range(1, graph.N + 1) for j in range(graph.N + 1)
                 if adj[i, j] > 0}
        missing = sorted(links - set(self.values))
        extra = sorted(set(self.values) - links)
        if missing:
            raise InputValueError(f"the delay table has no delay for the link(s) {missing}")
        if extra:
            raise InputValueError(f"the delay table lists {extra}, not links of the graph")

    def __repr__(self) -> str:
        return (f"DelayTable(T={self.period}, rows={len(self.breaks) - 1}, "
                f"links={self.links}, bound={self.bound})")


def table_8_1(*, period: float = 10.0, bound: float = 0.5) -> DelayTable:
    """Table 8.1: ``tau_10``, ``tau_21 = tau_32``, ``tau_43`` over seven rows, ``T = 10``."""
    breaks = (0.0, 0.2, 0.3, 0.4, 0.5, 0.7, 0.9, 1.0)
    t10 = (0.1, 0.1, 0.33, 0.33, 0.48, 0.24, 0.3)
    t21 = (0.48, 0.3, 0.3, 0.1, 0.2, 0.2, 0.4)
    t43 = (0.3, 0.4, 0.2, 0.2, 0.2, 0.48, 0.1)
    return DelayTable(period, breaks, {(1, 0): t10, (2, 1): t21, (3, 2): t21, (4, 3): t43},
                      bound)


def chain_graph(N: int = 4, weight: float = 1.0) -> Digraph:
    """Fig. 8.7 / (8.60): reference -> DG 1 -> DG 2 -> ... -> DG N, unit weights."""
    return Digraph.from_edges(N, [(0, 1, weight)] + [(i, i + 1, weight) for i in range(1, N)])


def check_communication(graph, table: DelayTable | None = None) -> Digraph:
    """Assumption 8.2.1 (spanning tree rooted at the reference) and table/graph agreement."""
    if not isinstance(graph, Digraph):
        raise InputValueError(f"expected an lmicoop Digraph, got {type(graph).__name__}")
    if not graph.has_spanning_tree:
        raise AssumptionError(
            f"Assumption 8.2.1 fails: the reference (node 0) does not reach DG(s) "
            f"{graph.unreachable()} (no spanning tree rooted at the leader)")
    if table is not None:
        if not isinstance(table, DelayTable):
            raise InputValueError(f"expected a DelayTable, got {type(table).__name__}")
        table.check_graph(graph)
    return graph


def _links(graph: Digraph) -> list[tuple[int, int]]:
    adj = graph.adjacency
    return [(i, j) for i in range(1, graph.N + 1) for j in range(graph.N + 1) if adj[i, j] > 0]


def group_links(graph: Digraph, groups: str | Mapping | Sequence = "per-link"):
    """Delay groups for a certificate: ``"per-link"`` (every link its own delay function),
    ``"common"`` (one delay for all), or a mapping ``{link: key}``."""
    links = _links(graph)
    if isinstance(groups, str):
        if groups == "per-link":
            return {lk: lk for lk in links}
        if groups == "common":
            return {lk: "tau" for lk in links}
        raise InputValueError(f'groups must be "per-link", "common" or a mapping, got {groups!r}')
    if isinstance(groups, Mapping):
        out = dict(groups)
        missing = [lk for lk in links if lk not in out]
        if missing:
            raise InputValueError(f"delay groups miss the link(s) {missing}")
        extra = [lk for lk in out if lk not in links]
        if extra:
            raise InputValueError(f"delay groups list {extra}, not links of the graph")
        return out
    raise InputValueError("groups must be a string or a mapping {link: key}")

