"""Linearized secondary control (8.20) under heterogeneous communication delays.

After feedback linearization (8.20), ``V_odi' = u_Vi`` (and ``omega_i' = u_wi``).
With the error ``x_i = V_odi - V_ref`` (``V_ref`` constant) the two protocols give
linear delay systems ``x' = A0 x + sum_k A_k x(t - tau_k(t))``
(:class:`lmicoop.delay.DelaySystem`, delay groups ``k``):

``protocol="known"`` (8.23)/(8.25) -- the self term is delayed with the link::

    x_i' = mu sum_j a_ij (x_j(t - tau_ij) - x_i(t - tau_ij)) - mu a_i0 x_i(t - tau_i0)

    A0 = 0;  group of link (i, j):  A_k[i, j] += mu a_ij,  A_k[i, i] -= mu a_ij;
    group of (i, 0):  A_k[i, i] -= mu a_i0.

``protocol="unknown"`` (8.46)/(8.48) -- the self term is not delayed; the
reference is constant, so ``V_ref(t - tau_i0) = V_ref`` and (8.50) holds for all t::

    x_i' = mu sum_j a_ij (x_j(t - tau_ij) - x_i(t)) - mu a_i0 x_i(t)

    A0 = -mu diag(d_i),  d_i = sum_{j=0..N} a_ij;  group of (i, j), j >= 1:  A_k[i, j] = mu a_ij.

In both cases ``A0 + sum_k A_k = -mu H`` (``H = calL + G``, (8.27)).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..delay import DelaySystem, simulate_delay
from ..errors import InputValueError
from ..model import Digraph
from ..validation import check_scalar
from .comm import DelayTable, check_communication, group_links

__all__ = ["PROTOCOLS", "error_system", "simulate_linear", "LinearTrajectory"]

PROTOCOLS = ("known", "unknown")


def _check_protocol(protocol) -> str:
    if protocol not in PROTOCOLS:
        raise InputValueError(f'protocol must be "known" (8.23) or "unknown" (8.46), '
                              f"got {protocol!r}")
    return protocol


def error_system(
    graph: Digraph,
    mu: float,
    *,
    protocol: str = "unknown",
    groups: str | Mapping = "per-link",
    check: bool = True,
    name: str | None = None,
) -> DelaySystem:
    """Synchronization error system (8.25) (``"known"``) or (8.48) (``"unknown"``).

    Parameters
    ----------
    graph : Digraph
        Communication digraph, node 0 = reference (``a_i0`` pinning gains).
    mu : float
        Low gain ``mu > 0``.
    protocol : {"known", "unknown"}
    groups : {"per-link", "common"} or mapping
        Which links share one delay function (``"per-link"``: heterogeneous delays,
        one function per link as in the thesis).  Every group has ratio 1:
        ``tau_k(t) in [0, h]``.
    check : bool
        Check Assumption 8.2.1 (spanning tree); ``False`` only to study graphs that
        violate it (e.g. to see a certificate rejected).

    Returns
    -------
    DelaySystem
        ``meta``: ``equation``, ``protocol``, ``mu``, ``groups`` (key -> links),
        ``graph`` (the adjacency).
    """
    protocol = _check_protocol(protocol)
    mu = check_scalar(mu, name="mu", low=0.0, strict_low=True)
    if check:
        check_communication(graph)
    elif not isinstance(graph, Digraph):
        raise InputValueError(f"expected an lmicoop Digraph, got {type(graph).__name__}")
    key_of = group_links(graph, groups)
    adj = graph.adjacency
    N = graph.N
    A0 = np.zeros((N, N))
    order: list = []
    for lk in key_of:
        if key_of[lk] not in order:
            order.append(key_of[lk])
    mats = {k: np.zeros((N, N)) for k in order}
    for (i, j), key in key_of.items():
        a = adj[i, j]
        if protocol == "known":
            mats[key][i - 1, i - 1] -= mu * a
            if j:
                mats[key][i - 1, j - 1] += mu * a
        else:
            A0[i - 1, i - 1] -= mu * a
            if j:
                mats[key][i - 1, j - 1] += mu * a
    keys = [k for k in order if protocol == "known" or np.any(mats[k] != 0)]
    if not keys:  # only reference links and the unknown protocol: no delayed term at all
        keys = [order[0]]
    groups_out = {k: [lk for lk, kk in key_of.items() if kk == k] for k in keys}
    eq = "(8.25)" if protocol == "known" else "(8.48)/(8.50)"
    return DelaySystem(
        A0, [mats[k] for k in keys], ratios=[1.0] * len(keys),
        name=name or f"microgrid secondary control, {protocol}-delay protocol {eq}",
        meta={"equation": eq, "protocol": protocol, "mu": mu, "groups": groups_out,
              "graph": adj.copy()},
    )


class LinearTrajectory:
    """Linearized simulation: ``t`` (T,), ``y`` (T, N) absolute values (``y_ref + x``)."""

    def __init__(self, t, y, ref, protocol, mu):
        self.t, self.y, self.ref, self.protocol, self.mu = t, y, ref, protocol, mu

    def final_error(self) -> float:
        return float(np.max(np.abs(self.y[-1] - self.ref)))


def simulate_linear(
    graph: Digraph,
    mu: float,
    table: DelayTable,
    *,
    protocol: str = "unknown",
    y0,
    ref: float,
    t_final: float,
    dt: float = 0.01,
) -> LinearTrajectory:
    """Simulate (8.20) with protocol (8.23) or (8.46) and the delays of ``table``.

    ``y0`` (N,) is the constant initial history of the regulated variable (e.g. the
    droop values of ``V_odi`` or ``f_i``), ``ref`` the reference (``V_ref``, ``f_ref``).
    Each link uses its own delay function ``table.tau(link, t)``.
    """
    check_communication(graph, table)
    sys = error_system(graph, mu, protocol=protocol, groups="per-link")
    y0 = np.asarray(y0, dtype=float).reshape(-1)
    if y0.shape != (graph.N,):
        raise InputValueError(f"y0 must have {graph.N} entries, got {y0.size}")
    ref = check_scalar(ref, name="ref")
    delays = [table.function(links[0]) for links in sys.meta["groups"].values()]
    traj = simulate_delay(sys, t_final=t_final, dt=dt, delays=delays, x0=y0 - ref)
    return LinearTrajectory(traj.t, traj.x + ref, ref, protocol, mu)
