"""Communication digraphs with the leader as node 0 (Section 2.2.2).

Direction convention (stated once, used everywhere)
---------------------------------------------------
An edge ``(source, target, weight)`` means **target listens to source**: the
information flows from ``source`` to ``target``.  In the thesis's adjacency
matrix this is ``a[target, source] = weight`` ("``a_ij > 0`` iff agent ``i``
receives from ``j``"), and the Laplacian is ``l_ii = sum_j a_ij``,
``l_ij = -a_ij``.  A ``networkx.DiGraph`` edge ``u -> v`` is read the same way
(information flows ``u -> v``); note that networkx's own
``directed_laplacian`` uses the opposite (out-degree) convention, so we never
call it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property

import networkx as nx
import numpy as np

from ..errors import DimensionError, InputValueError
from ..validation import check_matrix

__all__ = ["Digraph"]


@dataclass(frozen=True, eq=False)
class Digraph:
    """Weighted digraph on nodes ``0..N`` with node 0 the leader.

    Parameters
    ----------
    adjacency : array_like, shape (N+1, N+1)
        ``adjacency[i, j] = a_ij > 0`` iff node ``i`` receives from node ``j``.
        Row 0 must be zero (the leader listens to nobody) and the diagonal zero.

    Use :meth:`from_edges`, :meth:`from_adjacency` or :meth:`from_networkx`.
    """

    adjacency: np.ndarray

    def __post_init__(self):
        A = check_matrix(self.adjacency, name="adjacency", square=True, allow_empty=False)
        if A.shape[0] < 2:
            raise DimensionError("a digraph needs the leader (node 0) and at least one agent")
        if np.any(A < 0):
            i, j = np.argwhere(A < 0)[0]
            raise InputValueError(f"edge weight a[{i},{j}] = {A[i, j]} is negative")
        if np.any(np.diag(A) != 0):
            i = int(np.flatnonzero(np.diag(A))[0])
            raise InputValueError(f"self-loop at node {i} is not allowed")
        if np.any(A[0] != 0):
            j = int(np.flatnonzero(A[0])[0])
            raise InputValueError(f"the leader (node 0) cannot listen to node {j}")
        object.__setattr__(self, "adjacency", A)

    # constructors -------------------------------------------------------------
    @classmethod
    def from_edges(cls, N: int, edges: Iterable[tuple[int, int, float]]) -> Digraph:
        """Build from ``(source, target, weight)`` triples: *target listens to source*.

        Parameters
        ----------
        N : int
            Number of follower agents (nodes ``1..N``).
        edges : iterable of (int, int, float)
            A weight may be omitted (``(source, target)`` means weight 1).  Each
            ``(source, target)`` pair may appear once (a repeated edge is an error, not a sum).

        Examples
        --------
        >>> g = Digraph.from_edges(2, [(0, 1, 1.0), (1, 2, 1.0)])
        >>> g.adjacency[2, 1]
        1.0
        """
        if isinstance(N, bool) or not isinstance(N, int | np.integer) or N < 1:
            raise InputValueError(f"N must be a positive integer number of agents, got {N!r}")
        A = np.zeros((N + 1, N + 1))
        seen = {}
        for k, edge in enumerate(edges):
            if len(edge) == 2:
                (src, dst), w = edge, 1.0
            elif len(edge) == 3:
                src, dst, w = edge
            else:
                raise InputValueError(f"edge #{k} {edge!r} is not (source, target[, weight])")
            for node in (src, dst):
                if isinstance(node, bool) or not isinstance(node, int | np.integer):
                    raise InputValueError(f"edge #{k} {edge!r}: nodes must be integers")
                if not 0 <= node <= N:
                    raise InputValueError(f"edge #{k} {edge!r}: node {node} is not in 0..{N}")
            w = float(w)
            if not np.isfinite(w) or w <= 0:
                raise InputValueError(f"edge #{k} {edge!r}: weight must be positive and finite")
            if src == dst:
                raise InputValueError(f"edge #{k} {edge!r}: self-loops are not allowed")
            if dst == 0:
                raise InputValueError(f"edge #{k} {edge!r}: the leader (node 0) listens to nobody")
            if (src, dst) in seen:
                raise InputValueError(
                    f"edge #{k} {edge!r}: duplicate of edge #{seen[src, dst]} ({src} -> {dst}); "
                    "give each edge once with its total weight")
            seen[src, dst] = k
            A[dst, src] = w
        return cls(A)

    @classmethod
    def from_adjacency(cls, adjacency) -> Digraph:
        """Build from the thesis's adjacency matrix (``a_ij > 0`` iff i receives from j)."""
        return cls(adjacency)

    @classmethod
    def from_laplacian(cls, L) -> Digraph:
        """Build from a thesis-style Laplacian (``l_ij = -a_ij``, zero row sums)."""
        L = check_matrix(L, name="Laplacian", square=True, allow_empty=False)
        if not np.allclose(L.sum(axis=1), 0.0, atol=1e-9):
            raise InputValueError("Laplacian rows must sum to zero")
        A = -L.copy()
        np.fill_diagonal(A, 0.0)
        return cls(A)

    @classmethod
    def from_networkx(cls, G: nx.DiGraph, weight: str = "weight") -> Digraph:
        """Build from a ``networkx.DiGraph`` on nodes ``0..N``; edge ``u -> v``: v listens to u."""
        if not isinstance(G, nx.DiGraph):
            raise InputValueError(f"from_networkx needs a networkx.DiGraph, got {type(G).__name__}")
        nodes = sorted(G.nodes)
        if nodes != list(range(len(nodes))):
            raise InputValueError("networkx graph nodes must be the integers 0..N (0 = leader)")
        edges = [(u, v, d.get(weight, 1.0)) for u, v, d in G.edges(data=True)]
        return cls.from_edges(len(nodes) - 1, edges)

    def to_networkx(self) -> nx.DiGraph:
        """Information-flow digraph: edge ``j -> i`` with weight ``a_ij``."""
        G = nx.DiGraph()
        G.add_nodes_from(range(self.N + 1))
        for i, j in zip(*np.nonzero(self.adjacency)):
            G.add_edge(int(j), int(i), weight=float(self.adjacency[i, j]))
        return G

    def edges(self) -> list[tuple[int, int, float]]:
        """``(source, target, weight)`` triples."""
        return [(int(j), int(i), float(self.adjacency[i, j])) for i, j in
                zip(*np.nonzero(self.adjacency))]

    # graph facts ----------------------------------------------------------------
    @property
    def N(self) -> int:
        """Number of follower agents."""
        return self.adjacency.shape[0] - 1

    @cached_property
    def laplacian(self) -> np.ndarray:
        """Thesis Laplacian ``L`` (N+1 x N+1), ``l_ii = sum_j a_ij``, ``l_ij = -a_ij``."""
        A = self.adjacency
        return np.diag(A.sum(axis=1)) - A

    @cached_property
    def H(self) -> np.ndarray:
        """``H = L[1:, 1:]``: follower Laplacian plus ``diag(a_i0)`` (Section 2.4)."""
        return self.laplacian[1:, 1:].copy()

    @property
    def leader_weights(self) -> np.ndarray:
        """``a_i0`` for ``i = 1..N``."""
        return self.adjacency[1:, 0].copy()

    def follower_laplacian(self, nodes: Iterable[int] | None = None) -> np.ndarray:
        """Laplacian of the subgraph induced on the given followers, leader links excluded.

        For the active set this is the thesis's ``calL = alpha_22 + diag(alpha_21)``.
        """
        idx = list(range(1, self.N + 1)) if nodes is None else list(nodes)
        A = self.adjacency[np.ix_(idx, idx)]
        return np.diag(A.sum(axis=1)) - A

    def reachable_from_leader(self) -> set[int]:
        """Followers reachable from node 0 along information flow."""
        return set(nx.descendants(self.to_networkx(), 0))

    def unreachable(self) -> list[int]:
        """Followers the leader cannot reach (empty iff a spanning tree rooted at 0 exists)."""
        return sorted(set(range(1, self.N + 1)) - self.reachable_from_leader())

    @property
    def has_spanning_tree(self) -> bool:
        """True iff a directed spanning tree rooted at the leader exists (Lemma 2.4.1)."""
        return not self.unreachable()

    def spanning_tree(self) -> list[tuple[int, int]] | None:
        """A BFS spanning tree rooted at 0 as ``(parent, child)`` edges, or None."""
        if not self.has_spanning_tree:
            return None
        return [(int(u), int(v)) for u, v in nx.bfs_edges(self.to_networkx(), 0)]

    def strongly_connected_parts(self) -> list[list[int]]:
        """Strongly connected components of the follower subgraph (sorted lists)."""
        G = self.to_networkx().subgraph(range(1, self.N + 1))
        comps = [sorted(int(v) for v in c) for c in nx.strongly_connected_components(G)]
        return sorted(comps)

    def is_strongly_connected(self, nodes: Iterable[int]) -> bool:
        """True iff the followers ``nodes`` induce a strongly connected subgraph."""
        nodes = list(nodes)
        if not nodes:
            return False
        G = self.to_networkx().subgraph(nodes)
        return nx.is_strongly_connected(G)

    def zeta(self, nodes: Iterable[int]) -> np.ndarray:
        """Positive left null vector of ``follower_laplacian(nodes)``, summing to 1 (Lemma 2.4.2).

        Raises
        ------
        InputValueError
            If the induced subgraph is not strongly connected (no positive zeta).
        """
        nodes = list(nodes)
        if not self.is_strongly_connected(nodes):
            raise InputValueError(f"agents {nodes} are not strongly connected: zeta is undefined")
        Lc = self.follower_laplacian(nodes)
        if len(nodes) == 1:
            return np.ones(1)
        # zeta^T Lc = 0, 1^T zeta = 1: least squares on the stacked system.
        M = np.vstack([Lc.T, np.ones((1, len(nodes)))])
        rhs = np.zeros(len(nodes) + 1)
        rhs[-1] = 1.0
        z, *_ = np.linalg.lstsq(M, rhs, rcond=None)
        return z

    def __repr__(self) -> str:
        return f"Digraph(N={self.N}, edges={self.edges()})"
