"""Thesis bounds (8.43), (8.58) and their ingredients on the Section 8.4 data."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop import microgrid as mg
from lmicoop.errors import AssumptionError, InputValueError
from lmicoop.model import Digraph


@pytest.fixture(scope="module")
def g():
    return mg.chain_graph()


def test_H_is_860(g):
    H = np.array([[1, 0, 0, 0], [-1, 1, 0, 0], [0, -1, 1, 0], [0, 0, -1, 1]], dtype=float)
    np.testing.assert_array_equal(g.H, H)


def test_sigma_H_and_c1_reproduced(g):
    assert mg.sigma_H(g) == pytest.approx(3.5321, abs=5e-5)
    assert mg.sigma_H(g) == pytest.approx(4 * np.cos(np.pi / 9) ** 2, rel=1e-12)
    assert mg.c1_854(g) == 3.0
    assert mg.c0_839(g) == 7.0
    assert mg.degrees(g) == (1.0, 1.0, 1.0)


def test_lyapunov_P_solves_834(g):
    P = mg.lyapunov_P(g, 2.0)
    H1 = -g.H
    np.testing.assert_allclose(H1.T @ P + P @ H1, -2.0 * np.eye(4), atol=1e-12)
    assert np.max(np.linalg.eigvalsh(P)) == pytest.approx(3.7315011810, rel=1e-9)


def test_858_with_beta0_2_is_not_the_printed_value(g):
    # (8.58) literally, beta0 = 2, tau_bar = 0.5: 0.115261..., not the printed 0.1164;
    # the chosen mu = 0.1153 is (slightly) above it.
    mu = mg.mu_bar_858(g, 0.5, 2.0)
    assert mu == pytest.approx(0.1152614320, rel=1e-8)
    assert abs(mu - mg.PRINTED["mu_bar_858"]) > 1e-3
    assert mg.PRINTED["mu"] > mu


def test_optimal_betas(g):
    # lmax(P) is linear in beta: (8.43) peaks at beta = 6, (8.58) at beta0 = 2 (any graph)
    b843 = [mg.mu_bar_843(g, 0.5, b) for b in (5.5, 6.0, 6.5)]
    b858 = [mg.mu_bar_858(g, 0.5, b) for b in (1.8, 2.0, 2.2)]
    assert b843[1] > b843[0] and b843[1] > b843[2]
    assert b858[1] > b858[0] and b858[1] > b858[2]
    assert mg.mu_bar_843(g, 0.5, 6.0) == pytest.approx(0.0310116, rel=1e-5)
    tb = mg.thesis_bounds_ch8(g, 0.5)
    assert tb.mu_bar_858 == pytest.approx(b858[1]) and tb.mu_bar_843 == pytest.approx(b843[1])


def test_bound_domain_errors(g):
    with pytest.raises(InputValueError, match="beta"):
        mg.mu_bar_843(g, 0.5, 3.0)
    with pytest.raises(InputValueError, match="beta0"):
        mg.mu_bar_858(g, 0.5, 1.0)
    with pytest.raises(InputValueError, match="tau_bar"):
        mg.mu_bar_858(g, -0.5, 2.0)
    bad = Digraph.from_edges(4, [(0, 1), (1, 2), (3, 4)])
    with pytest.raises(AssumptionError, match="Assumption 8.2.1"):
        mg.thesis_bounds_ch8(bad)
