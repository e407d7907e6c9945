"""Closed-loop matrices of the CORP (eq. (2.16); output feedback Section 2.5)."""

from __future__ import annotations

import numpy as np
from scipy.linalg import block_diag

from ..model.problems import CORP
from .observer import observer_error_matrix

__all__ = ["closed_loop_matrix", "regulated_output_matrix", "error_state_dim"]


def closed_loop_matrix(problem: CORP, gains, mu: float, feedback: str) -> np.ndarray:
    """Error-coordinate closed loop ``x_e' = A_c x_e`` (eq. (2.16) and Section 2.5).

    State feedback: ``x_e = col(x~_1..N, eta~_1..N)`` with ``x~_i = x_i - X_i w``,
    ``eta~_i = eta_i - w``::

        A_c = [[blkdiag(A_i + B_i K1_i), blkdiag(B_i K2_i)],
               [0,                        M]]

    Output feedback (2.23)-(2.26): ``x_e = col(x~, xhat~, eta~)`` with
    ``xhat~_i = xhat_i - x_i``::

        A_c = [[blkdiag(A+BK1), blkdiag(B K1),  blkdiag(B K2)],
               [0,              blkdiag(A+HCx), blkdiag(E)   ],
               [0,              0,              M            ]]

    where ``M`` is :func:`~lmicoop.corp.observer.observer_error_matrix`.
    """
    ags = problem.agents
    M = observer_error_matrix(problem, [g["G"] for g in gains], mu)
    ABK = block_diag(*[a.A + a.B @ g["K1"] for a, g in zip(ags, gains)])
    BK2 = block_diag(*[a.B @ g["K2"] for a, g in zip(ags, gains)])
    nx, ne = ABK.shape[0], M.shape[0]
    if feedback == "state":
        return np.block([[ABK, BK2], [np.zeros((ne, nx)), M]])
    BK1 = block_diag(*[a.B @ g["K1"] for a, g in zip(ags, gains)])
    AHC = block_diag(*[a.A + g["H"] @ a.Cx for a, g in zip(ags, gains)])
    Eb = block_diag(*[a.E for a in ags])
    Z = np.zeros
    return np.block([
        [ABK, BK1, BK2],
        [Z((nx, nx)), AHC, Eb],
        [Z((ne, nx)), Z((ne, nx)), M],
    ])


def regulated_output_matrix(problem: CORP, gains, feedback: str) -> np.ndarray:
    """``e = C_c x_e`` in error coordinates (eqs. (2.20)-(2.21), Section 2.5)."""
    ags = problem.agents
    CDK = block_diag(*[a.C + a.D @ g["K1"] for a, g in zip(ags, gains)])
    DK2 = block_diag(*[a.D @ g["K2"] for a, g in zip(ags, gains)])
    if feedback == "state":
        return np.hstack([CDK, DK2])
    DK1 = block_diag(*[a.D @ g["K1"] for a, g in zip(ags, gains)])
    return np.hstack([CDK, DK1, DK2])


def error_state_dim(problem: CORP, feedback: str) -> int:
    nx = sum(a.n for a in problem.agents)
    return (nx if feedback == "state" else 2 * nx) + problem.N * problem.q


def closed_loop_blocks(problem: CORP, feedback: str, Acl: np.ndarray | None = None) -> list:
    """Diagonal blocks of the closed loop (2.16) as a cascade, driven blocks first.

    Natural groups are one agent's tracking error (with its local-observer error for
    output feedback) and one agent's distributed-observer error.  Groups that drive each
    other are merged (strongly connected components of the coupling pattern of ``Acl``);
    the merged blocks are ordered so that a block is only driven by blocks after it, the
    form :func:`lmicoop.corp.envelope.cascade_lyapunov` needs.
    """
    import networkx as nx

    ags = problem.agents
    nx_ = sum(a.n for a in ags)
    offs = np.cumsum([0] + [a.n for a in ags])
    groups = []
    for i in range(len(ags)):
        idx = list(range(offs[i], offs[i + 1]))
        if feedback == "output":
            idx += [nx_ + k for k in range(offs[i], offs[i + 1])]
        groups.append(np.array(idx, dtype=int))
    base = nx_ if feedback == "state" else 2 * nx_
    q = problem.q
    for i in range(problem.N):
        groups.append(base + np.arange(i * q, (i + 1) * q))
    if Acl is None:
        Acl = closed_loop_matrix(problem, None, 1.0, feedback)  # pragma: no cover
    G = nx.DiGraph()
    G.add_nodes_from(range(len(groups)))
    for g, rg in enumerate(groups):
        for h, ch in enumerate(groups):
            if g != h and np.any(Acl[np.ix_(rg, ch)] != 0):
                G.add_edge(g, h)  # g is driven by h
    C = nx.condensation(G)
    order = list(nx.topological_sort(C))
    return [np.sort(np.concatenate([groups[g] for g in C.nodes[c]["members"]]))
            for c in order]
