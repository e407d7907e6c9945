"""Exact analysis: rightmost roots, delay margins, crossings and stability windows."""

import numpy as np
import pytest

from lmicoop.delay.spectrum import (
    delay_crossings,
    exact_delay_margin,
    exact_gain_margin,
    rightmost_roots,
    spectral_abscissa,
    stability_windows,
)
from lmicoop.delay.systems import DelaySystem
from lmicoop.errors import InputValueError


def test_ex1_margin(ex1, h_star):
    assert exact_delay_margin(ex1) == pytest.approx(h_star, abs=1e-9)
    assert h_star == pytest.approx(6.172581, abs=1e-6)
    cr = delay_crossings(ex1, 30.0)
    assert cr[0].h == pytest.approx(h_star, abs=1e-9)
    assert cr[0].omega == pytest.approx(np.sqrt(0.19), abs=1e-12)
    assert all(c.direction > 0 for c in cr)  # always destabilising
    assert stability_windows(ex1, 30.0) == [(0.0, pytest.approx(h_star, abs=1e-9))]


def test_rightmost_roots_solve_the_characteristic_equation(ex1, h_star):
    for h in (0.5, 3.0, 6.0, 6.4):
        roots = rightmost_roots(ex1, h, count=4)
        for s in roots:
            sv = np.linalg.svd(ex1.characteristic_matrix(s, h), compute_uv=False)
            assert sv[-1] < 1e-10
    assert spectral_abscissa(ex1, 6.0) < 0 < spectral_abscissa(ex1, 6.4)
    assert abs(spectral_abscissa(ex1, h_star)) < 1e-9
    # h = 0: eigenvalues of A0 + A1
    np.testing.assert_allclose(sorted(rightmost_roots(ex1, 0.0, count=2).real), [-3.0, -1.9])


def test_ex3_stable_for_all_constant_delays(ex3):
    assert exact_delay_margin(ex3) == float("inf")
    assert delay_crossings(ex3, 200.0) == []
    assert stability_windows(ex3, 50.0) == [(0.0, 50.0)]
    assert spectral_abscissa(ex3, 37.0) < 0


def test_stability_is_lost_and_regained():
    """x'' + 0.05 x' + x + 0.2 x(t - h) = 0 has several stability switches."""
    s = DelaySystem([[0.0, 1.0], [-1.0, -0.05]], [[[0.0, 0.0], [-0.2, 0.0]]])
    win = stability_windows(s, 20.0)
    assert len(win) == 4 and win[0][0] == 0.0
    assert exact_delay_margin(s) == pytest.approx(win[0][1], abs=1e-12)
    for (a, b), (c, _d) in zip(win[:-1], win[1:]):
        assert b < c
        assert spectral_abscissa(s, 0.5 * (a + b)) < 0 < spectral_abscissa(s, 0.5 * (b + c))
    # crossing directions alternate between the two frequencies
    dirs = {round(c.omega, 6): np.sign(c.direction) for c in delay_crossings(s, 20.0)}
    assert sorted(dirs.values()) == [-1.0, 1.0]


def test_multiple_and_incommensurate_delays(ex1, h_star):
    """Two delays: commensurate (pencil) and incommensurate (sweep) paths agree."""
    Ad = ex1.Ad[0]
    comm = DelaySystem(ex1.A0, [Ad, 0.3 * Ad], ratios=[1.0, 0.5])
    near = DelaySystem(ex1.A0, [Ad, 0.3 * Ad], ratios=[1.0, 0.5 + 1e-7])
    h1 = exact_delay_margin(comm)
    h2 = exact_delay_margin(near, h_max=30.0)
    assert h1 == pytest.approx(4.593338, rel=1e-6)
    assert h2 == pytest.approx(h1, rel=1e-5)
    # splitting a delay into halves with ratios (1, 0.5) makes Ex1 delay-independent stable
    half = DelaySystem(ex1.A0, [0.5 * Ad, 0.5 * Ad], ratios=[1.0, 0.5])
    assert exact_delay_margin(half) == float("inf")
    assert max(spectral_abscissa(half, h) for h in (5.0, 13.0, 29.0)) < 0
    assert spectral_abscissa(comm, h1 * 0.999) < 0 < spectral_abscissa(comm, h1 * 1.001)
    # a zero second term does not change the margin
    z = DelaySystem(ex1.A0, [ex1.Ad[0], np.zeros((2, 2))], ratios=[1.0, np.sqrt(2.0)])
    assert exact_delay_margin(z, h_max=10.0) == pytest.approx(h_star, rel=1e-9)


def test_unstable_without_delay_and_singular():
    s = DelaySystem([[0.5]], [[[-0.2]]])
    assert exact_delay_margin(s) == 0.0
    assert stability_windows(s, 5.0) == []
    s0 = DelaySystem([[-1.0]], [[[1.0]]])  # s = 0 is a root for every h
    assert exact_delay_margin(s0) == 0.0 and stability_windows(s0, 5.0) == []
    # x'' - 0.1 x' + x + 0.3 x(t - h) = 0: unstable without delay, stabilised by the delay
    s2 = DelaySystem([[0.0, 1.0], [-1.0, 0.1]], [[[0.0, 0.0], [-0.3, 0.0]]])
    assert exact_delay_margin(s2) == 0.0
    win = stability_windows(s2, 20.0)
    assert len(win) == 1
    a, b = win[0]
    assert a == pytest.approx(4.0607421, rel=1e-6) and b == pytest.approx(5.2164207, rel=1e-6)
    assert spectral_abscissa(s2, 0.5 * (a + b)) < 0 < spectral_abscissa(s2, 0.5 * a)


def test_thesis_ch7_observer_tolerates_50x_the_thesis_bound(thesis):
    """Observer error (7.4), thesis gains, mu = 0.06, one constant delay for all links."""
    s = thesis.observer_error(0.06, delays="common")
    h = exact_delay_margin(s)
    assert h == pytest.approx(0.562468, rel=1e-5)
    assert h / 0.0105566 > 50
    assert stability_windows(s, 3.0) == [(0.0, pytest.approx(h, rel=1e-9))]
    # the heterogeneous form has the same constant-delay margin (all ratios 1)
    assert exact_delay_margin(thesis.observer_error(0.06)) == pytest.approx(h, rel=1e-9)


def test_thesis_ch6_predictor_gain_margin(thesis):
    """Predictor observer (6.17), tau = 1.2: stable up to mu ~ 0.4923 (thesis bound 0.0147)."""
    mu = exact_gain_margin(lambda m: thesis.predictor_error(m, tau1=1.2, tau2=1.2), 1.2,
                           mu_min=0.3, mu_max=0.6, grid=4, rtol=1e-4)
    assert mu == pytest.approx(0.49225, rel=1e-3)


def test_bad_input(ex1):
    with pytest.raises(InputValueError):
        rightmost_roots("sys", 1.0)
    with pytest.raises(InputValueError):
        rightmost_roots(ex1, -1.0)
    with pytest.raises(InputValueError):
        rightmost_roots(ex1, 1.0, count=0)
    with pytest.raises(InputValueError):
        stability_windows(ex1, 0.0)
    with pytest.raises(InputValueError):
        exact_gain_margin(lambda m: ex1, 1.0, mu_max=1.0, mu_min=2.0)
