"""Published delay-system stability examples (PIETOOLS's DDE library), with their answers.

From ``PIETOOLS_examples/examples_DDE_library_PIETOOLS.m`` of PIETOOLS (CyberneticSCL /
Peet et al.; its sources: Gu, Kharitonov & Chen, *Stability of Time-Delay Systems*, 2003,
pp. 192-193, and the PIETOOLS papers).  Used by ``tests/delay/test_delay_windows.py`` and
``bench/bench_delay_windows.py``; ``PUBLISHED`` holds the stability windows printed there
(or in issue 13, which recomputed Example E's).
"""

from __future__ import annotations

import numpy as np

from .systems import DelaySystem

__all__ = ["example_A", "example_B", "example_D", "example_E", "page_192", "spring_network",
           "PUBLISHED"]


def example_A() -> DelaySystem:
    """``x' = -x(t - tau)``: stable for ``tau < pi/2`` (PIETOOLS: 1.5707)."""
    return DelaySystem([[0.0]], [[[-1.0]]], name="PIETOOLS A")


def example_B() -> DelaySystem:
    """Gu et al. p. 193: stable for ``tau in (0.100174, 1.71785)``, unstable without delay."""
    return DelaySystem([[0, 1], [-2, 0.1]], [[[0, 0], [1, 0]]], name="PIETOOLS B")


def example_D() -> DelaySystem:
    """Delays ``tau/2`` and ``tau``: ``tauN_max = 1.3722``, window (0.2025, 1.3723)."""
    return DelaySystem([[0, 1], [-1, 0.1]], [[[0, 0], [-1, 0]], [[0, 0], [1, 0]]],
                       ratios=[0.5, 1.0], name="PIETOOLS D")


def example_E() -> DelaySystem:
    """``A0 = A - B K C``, ``A1 = B K C`` (4 states): windows [0, 1.4247), (2.6722, 3.9405)."""
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-10, 10, 0, 0], [5, -15, 0, -0.25]])
    B = np.array([[0], [0], [1], [0]])
    C = np.array([[1, 0, 0, 0]])
    return DelaySystem(A - B @ C, [B @ C], name="PIETOOLS E")


def page_192() -> DelaySystem:
    """Gu et al. p. 192 (our Ex1): stable for ``tau < 6.17258``."""
    return DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]], name="page 192")


def spring_network(n: int = 3, a: float = 1.0, b: float = 0.2) -> DelaySystem:
    """Spring-mass network of ``n`` nodes (``2 n`` states), node 1 tied to the wall, the
    coupling between nodes ``i - 1`` and ``i`` delayed by ``i h`` (delays ``h, 2h, .., nh``)."""
    A0 = np.zeros((2 * n, 2 * n))
    A0[:n, n:] = np.eye(n)
    A0[n:, :n] = -2 * a * np.eye(n)
    A0[n:, n:] = -b * np.eye(n)
    A0[2 * n - 1, n - 1], A0[2 * n - 1, 2 * n - 1] = -a, -b
    A0[n, 0], A0[n, n] = -a, -b
    A1 = np.zeros((2 * n, 2 * n))
    A1[n, 0], A1[n, n] = -a, -b
    Ad = [A1]
    for i in range(2, n + 1):
        M = np.zeros((2 * n, 2 * n))
        M[n + i - 1, i - 2] = a
        M[n + i - 2, i - 1] = a
        M[n + i - 1, n + i - 2] = b
        M[n + i - 2, n + i - 1] = b
        Ad.append(M)
    return DelaySystem(A0, Ad, ratios=[float(i) for i in range(1, n + 1)],
                       name=f"spring network n={n}")


#: published stability windows (delay scale h of the systems above)
PUBLISHED = {
    "PIETOOLS A": [(0.0, 1.5707)],
    "PIETOOLS B": [(0.100174, 1.71785)],
    "PIETOOLS D": [(0.2025, 1.3722)],
    "PIETOOLS E": [(0.0, 1.4247), (2.6722, 3.9405)],
    "page 192": [(0.0, 6.17258)],
}
