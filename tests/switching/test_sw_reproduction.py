"""Thesis numbers of ch. 4 and 5 recomputed (see docs/switching.md, "Thesis numbers")."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop.corp.regulator import feedforward_gain, solve_regulator
from lmicoop.switching.thesis import (
    ch4_reproduction,
    ch5_motor_parameters,
    ch5_thesis_gains,
    ch5_topology,
)


@pytest.fixture(scope="module")
def rep():
    return ch4_reproduction()


def test_K2_reproduces_thesis(rep):
    want = [[-8, 4, -4, 8], [-7, 4, -5, 8], [-7, 4, -4, 8]]
    for K2, w in zip(rep["K2"], want):
        assert np.allclose(K2, [w], atol=1e-10)


def test_R_as_printed_and_corrected(rep):
    corr = sorted(rep["eig_R_corrected"], key=lambda z: (z.real, z.imag))
    prt = sorted(rep["eig_R_printed"], key=lambda z: (z.real, z.imag))
    assert np.allclose(corr, [-0.125 - 2j, -0.125 + 2j, -0.0625 - 1j, -0.0625 + 1j])
    assert np.allclose(prt, [-0.125 - 6j, -0.125 + 6j, -0.0625 - 3j, -0.0625 + 3j])


def test_thesis_gains_converge_and_1246_does_not(rep):
    assert rep["rho"] == pytest.approx(0.953897, abs=1e-6)
    assert rep["floquet_rate"] == pytest.approx(0.0472, abs=1e-4)
    assert rep["rho_1246"] == pytest.approx(1.0, abs=1e-12)


def test_ch5_K2_disagrees_with_the_print_in_sign():
    top = ch5_topology()
    K1 = ch5_thesis_gains()["K1"]
    K2 = feedforward_gain(solve_regulator(top.agents[0], top.S), K1)
    assert np.allclose(K2, [[7.9943, -4.0435, -1.0, 0.0]], atol=5e-5)
    printed = ch5_thesis_gains()["K2_printed"]
    assert np.allclose(np.abs(K2), np.abs(printed), atol=5e-4)
    assert np.all(np.sign(K2[0, :2]) == -np.sign(printed[0, :2]))
    # the printed gain is the one for F = [+1, 0, 0, 0] (e = theta + w1)
    from lmicoop.model import Agent

    a = top.agents[0]
    flipped = Agent(A=a.A, B=a.B, C=a.C, D=0, E=a.E, F=[[1.0, 0, 0, 0]])
    assert np.allclose(feedforward_gain(solve_regulator(flipped, top.S), K1), printed, atol=5e-4)


def test_motor_model_numbers():
    p = ch5_motor_parameters()
    assert p["A22_from_tau"] == pytest.approx(-7.6923, abs=1e-4)  # printed -7.6932
    assert p["B_from_tf"] == pytest.approx(176.9231, abs=1e-4)
    assert p["Jeq"] == pytest.approx(2.0899e-5, rel=1e-3)
    assert p["physical_tau"] == pytest.approx(0.0995, abs=1e-3)  # identified 0.13 s
    assert p["Jh_from_mass"] == pytest.approx(0.6e-6, rel=0.1)
