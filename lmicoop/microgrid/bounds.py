"""The thesis's closed-form low-gain bounds (8.43) and (8.58), implemented literally.

Ingredients (Section 8.3), for the communication digraph ``G`` of the DGs and
``H = calL + G_0`` ((8.27); ``G_0 = diag(a_i0)``):

=============  ==================================================================
``sigma_H``    ``||H||^2`` (spectral norm), after (8.41)
``d0``         ``max_i a_i0``, after (8.34)
``d_out``      largest (weighted) out-degree of a DG in ``G`` (links among DGs), (8.37)
``d_in``       largest (weighted) in-degree of a DG in ``G``, (8.38)
``c0``         ``(N-1) d_out^2 + (N-1) d_in^2 + d0^2``, (8.39)
``c1``         ``(N-1) d_out^2``, (8.54)
``P``          solution of ``H1^T P + P H1 = -beta I``, ``H1 = -H``, (8.34) / (8.52)
=============  ==================================================================

and the bounds

(8.43)  ``mu_bar = 1/(2 tau sqrt(c0)) sqrt((beta-3)/(sigma_H lmax(P)^2 + beta-3))``, beta > 3
(8.58)  ``mu_bar = 1/(sqrt(2 c1) tau) sqrt((beta0-1)/(sigma_H lmax(P)^2 + beta0-1))``, beta0 > 1

Since ``P`` is linear in ``beta`` (``lmax(P) = beta l1``), both bounds are
maximised in closed form: (8.43) at ``beta = 6`` and (8.58) at ``beta0 = 2`` for
every graph (derivative ``prop. beta (6 - beta)`` resp. ``beta0 (2 - beta0)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from ..errors import InputValueError
from ..model import Digraph
from ..validation import check_scalar
from .comm import check_communication

__all__ = [
    "sigma_H",
    "degrees",
    "c0_839",
    "c1_854",
    "lyapunov_P",
    "mu_bar_843",
    "mu_bar_858",
    "ThesisBoundsCh8",
    "thesis_bounds_ch8",
    "PRINTED",
]

#: Numbers printed in Section 8.4.
PRINTED = {"sigma_H": 3.5321, "c1": 3.0, "beta0": 2.0, "mu_bar_858": 0.1164, "mu": 0.1153,
           "tau_bar": 0.5}


def sigma_H(graph: Digraph) -> float:
    """``sigma_H = ||H||^2`` (largest singular value squared)."""
    return float(np.linalg.norm(graph.H, 2) ** 2)


def degrees(graph: Digraph) -> tuple[float, float, float]:
    """``(d0, d_out, d_in)``: largest pinning gain, weighted out- and in-degree among DGs."""
    A = graph.adjacency[1:, 1:]
    d0 = float(np.max(graph.leader_weights))
    d_out = float(np.max(A.sum(axis=0)))
    d_in = float(np.max(A.sum(axis=1)))
    return d0, d_out, d_in


def c0_839(graph: Digraph) -> float:
    """``c0 = (N-1) d_out^2 + (N-1) d_in^2 + d0^2`` (8.39)."""
    d0, dout, din = degrees(graph)
    N = graph.N
    return (N - 1) * dout**2 + (N - 1) * din**2 + d0**2


def c1_854(graph: Digraph) -> float:
    """``c1 = (N-1) d_out^2`` (8.54)."""
    _, dout, _ = degrees(graph)
    return (graph.N - 1) * dout**2


def lyapunov_P(graph: Digraph, beta: float) -> np.ndarray:
    """``P`` of (8.34)/(8.52): ``H1^T P + P H1 = -beta I`` with ``H1 = -H`` (Hurwitz)."""
    check_communication(graph)
    beta = check_scalar(beta, name="beta", low=0.0, strict_low=True)
    H1 = -graph.H
    P = solve_continuous_lyapunov(H1.T, -beta * np.eye(graph.N))
    return (P + P.T) / 2


def _lmax(P) -> float:
    return float(np.max(np.linalg.eigvalsh(P)))


def mu_bar_843(graph: Digraph, tau_bar: float, beta: float = 6.0) -> float:
    """Theorem 8.3.1, (8.43): low-gain bound of the known-delay protocol (8.23), ``beta > 3``."""
    tau = check_scalar(tau_bar, name="tau_bar", low=0.0, strict_low=True)
    beta = check_scalar(beta, name="beta", low=3.0, strict_low=True)
    lm = _lmax(lyapunov_P(graph, beta))
    c0 = c0_839(graph)
    return 1.0 / (2.0 * tau * math.sqrt(c0)) * math.sqrt(
        (beta - 3.0) / (sigma_H(graph) * lm**2 + beta - 3.0))


def mu_bar_858(graph: Digraph, tau_bar: float, beta0: float = 2.0) -> float:
    """Theorem 8.3.2, (8.58): low-gain bound of the unknown-delay protocol (8.46), ``beta0 > 1``."""
    tau = check_scalar(tau_bar, name="tau_bar", low=0.0, strict_low=True)
    beta0 = check_scalar(beta0, name="beta0", low=1.0, strict_low=True)
    lm = _lmax(lyapunov_P(graph, beta0))
    c1 = c1_854(graph)
    if c1 <= 0:
        raise InputValueError("(8.58) needs c1 = (N-1) d_out^2 > 0 (some DG-to-DG link)")
    return 1.0 / (math.sqrt(2.0 * c1) * tau) * math.sqrt(
        (beta0 - 1.0) / (sigma_H(graph) * lm**2 + beta0 - 1.0))


@dataclass(frozen=True)
class ThesisBoundsCh8:
    """Every ingredient and both bounds, for one graph and delay bound."""

    tau_bar: float
    sigma_H: float
    d0: float
    d_out: float
    d_in: float
    c0: float
    c1: float
    beta: float
    lmax_P_beta: float
    mu_bar_843: float
    beta0: float
    lmax_P_beta0: float
    mu_bar_858: float

    def rows(self) -> list[tuple[str, float]]:
        return [
            ("sigma_H = ||H||^2", self.sigma_H), ("d0", self.d0), ("d_out", self.d_out),
            ("d_in", self.d_in), ("c0 (8.39)", self.c0), ("c1 (8.54)", self.c1),
            (f"lambda_max(P), beta = {self.beta:g} (8.34)", self.lmax_P_beta),
            (f"mu_bar (8.43), beta = {self.beta:g}", self.mu_bar_843),
            (f"lambda_max(P), beta0 = {self.beta0:g} (8.52)", self.lmax_P_beta0),
            (f"mu_bar (8.58), beta0 = {self.beta0:g}", self.mu_bar_858),
        ]


def thesis_bounds_ch8(graph: Digraph, tau_bar: float = 0.5, *, beta: float = 6.0,
                      beta0: float = 2.0) -> ThesisBoundsCh8:
    """Evaluate (8.43) (at ``beta``, default the optimal 6) and (8.58) (at ``beta0``)."""
    check_communication(graph)
    d0, dout, din = degrees(graph)
    return ThesisBoundsCh8(
        tau_bar=float(tau_bar), sigma_H=sigma_H(graph), d0=d0, d_out=dout, d_in=din,
        c0=c0_839(graph), c1=c1_854(graph), beta=float(beta),
        lmax_P_beta=_lmax(lyapunov_P(graph, beta)), mu_bar_843=mu_bar_843(graph, tau_bar, beta),
        beta0=float(beta0), lmax_P_beta0=_lmax(lyapunov_P(graph, beta0)),
        mu_bar_858=mu_bar_858(graph, tau_bar, beta0),
    )
