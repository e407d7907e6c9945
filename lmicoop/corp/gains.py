"""Parsing of user-supplied gains (shared by the ch. 2 and ch. 3 designs)."""

from __future__ import annotations

import numpy as np

from ..errors import DimensionError, InputValueError
from ..model.problems import CORP
from ..validation import check_matrix

__all__ = ["per_agent", "observer_gains"]


def per_agent(value, N: int, name: str) -> list:
    """One matrix per agent from a single matrix or a list of ``N`` 2-D matrices.

    A list/tuple of length ``N`` whose entries are 2-D (or ``None``: design that one)
    gives one entry per agent; anything else is one matrix used for every agent.
    """
    if value is None:
        return [None] * N
    if isinstance(value, list | tuple) and len(value) == N and all(
            v is None or np.ndim(v) == 2 for v in value):
        return [None if v is None else check_matrix(v, name=f"{name} of agent {k + 1}")
                for k, v in enumerate(value)]
    M = check_matrix(value, name=name)
    return [M] * N


def observer_gains(problem: CORP, G, *, rows=None) -> list:
    """Distributed-observer gains ``G_i`` (``q x p_i``, eq. (2.4)), one per agent.

    ``None``, an empty matrix or 0 stand for an agent without leader measurement.
    A ``p_i x q`` matrix is rejected with a hint: the thesis prints ``G_i`` transposed.
    ``rows``: the ``p_i`` (default: the rows of each agent's ``Cw``; a switching topology
    gives its own, its measurements change with the mode).
    """
    N, q = problem.N, problem.q
    if not isinstance(G, list | tuple) or len(G) != N:
        raise InputValueError(f"gains['G'] must be a list with one entry per agent ({N})")
    if rows is None:
        rows = [ag.Cw.shape[0] for ag in problem.agents]
    out = []
    for i, (pi, Gi) in enumerate(zip(rows, G), start=1):
        if Gi is None or np.size(Gi) == 0 or (np.isscalar(Gi) and Gi == 0):
            out.append(np.zeros((q, pi)))
            continue
        Gi = check_matrix(Gi, name=f"G of agent {i}")
        if Gi.shape != (q, pi):
            hint = (" (the thesis prints G transposed: pass G.T)"
                    if Gi.shape == (pi, q) else "")
            raise DimensionError(f"G of agent {i} must be {q}x{pi}, got "
                                 f"{Gi.shape[0]}x{Gi.shape[1]}{hint}")
        out.append(Gi)
    return out
