"""Internal model (3.5), (3.28): exact minimal polynomial, companion pair, Remark 3.4.1."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import block_diag

from lmicoop.errors import AssumptionError, InputValueError
from lmicoop.robust.internal_model import (
    augmented_pair,
    exosystem_spectrum_on_axis,
    internal_model,
    minimal_polynomial,
    rank_condition_defects,
    require_marginal_spectrum,
)

S_CH3 = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]], dtype=float)


def rot(w):
    return np.array([[0.0, -w], [w, 0.0]])


def test_example_internal_model_is_companion_of_s4_5s2_4():
    im = internal_model(S_CH3)
    assert im.coefficients == (Fraction(4), Fraction(0), Fraction(5), Fraction(0))
    assert im.polynomial == "s**4 + 5*s**2 + 4"
    # (3.28): G1 = [[0, I3], [-4, Q]], Q = [0, -5, 0]; G2 = [0; 0; 0; 1]
    G1 = np.block([[np.zeros((3, 1)), np.eye(3)], [np.array([[-4.0]]), np.array([[0, -5, 0]])]])
    np.testing.assert_array_equal(im.gamma, G1)
    np.testing.assert_array_equal(im.beta, [[0], [0], [0], [1]])
    np.testing.assert_array_equal(im.T1, G1)  # p = 1 copy
    assert im.nz == 4 and im.annihilation_residual(S_CH3) == 0.0
    # controllable pair, characteristic polynomial = minimal polynomial
    ctrb = np.hstack([np.linalg.matrix_power(im.gamma, k) @ im.beta for k in range(4)])
    assert np.linalg.matrix_rank(ctrb) == 4
    np.testing.assert_allclose(np.poly(im.gamma), [1, 0, 5, 0, 4], atol=1e-12)


def test_minimal_polynomial_drops_repeated_modes_and_keeps_jordan_blocks():
    assert minimal_polynomial(block_diag(rot(1), rot(1)))[0] == (Fraction(1), Fraction(0))
    assert minimal_polynomial([[0, 1], [0, 0]])[0] == (Fraction(0), Fraction(0))  # s^2
    assert minimal_polynomial(np.zeros((3, 3)))[0] == (Fraction(0),)  # s
    # a Jordan block of i: (s^2 + 1)^2
    J = np.block([[rot(1), np.eye(2)], [np.zeros((2, 2)), rot(1)]])
    assert minimal_polynomial(J)[0] == (Fraction(1), Fraction(0), Fraction(2), Fraction(0))
    # decimal entries are read exactly: 0.1 -> 1/10
    assert minimal_polynomial(rot(0.1))[0] == (Fraction(1, 100), Fraction(0))


def test_p_copies():
    im = internal_model(S_CH3, p=2)
    assert im.T1.shape == (8, 8) and im.T2.shape == (8, 2) and im.nz == 8
    with pytest.raises(InputValueError, match="positive integer"):
        internal_model(S_CH3, p=0)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(1, 5), min_size=1, max_size=4))
def test_minimal_polynomial_of_oscillators(ws):
    S = block_diag(*[rot(w) for w in ws])
    im = internal_model(S)
    assert im.degree == 2 * len(set(ws))
    assert im.annihilation_residual(S) == 0.0
    ok, off = exosystem_spectrum_on_axis(S)
    assert ok and not off


def test_assumption_2_3_1_exact():
    assert exosystem_spectrum_on_axis(S_CH3)[0]
    ok, off = exosystem_spectrum_on_axis(np.diag([0.0, 1.0]))
    assert not ok and off == [1 + 0j]
    with pytest.raises(AssumptionError, match="Assumption 2.3.1"):
        require_marginal_spectrum(np.array([[0.5, -1], [1, 0.5]]))
    # s^2 (a ramp) is on the axis
    assert exosystem_spectrum_on_axis([[0, 1], [0, 0]])[0]


def test_rank_condition_and_augmented_pair(prob3):
    im = internal_model(prob3.S)
    ag = prob3.agent(1)
    assert rank_condition_defects(ag, im) == []
    Aa, Ba = augmented_pair(ag, im)
    assert Aa.shape == (6, 6) and Ba.shape == (6, 1)
    np.testing.assert_array_equal(Aa[2:, :2], im.T2 @ ag.C)
