"""Delay simulator (RK4 + history buffer) and its agreement with the exact and LK results."""

import math

import numpy as np
import pytest

from lmicoop.delay.search import certify_delay
from lmicoop.delay.simulate import simulate_delay
from lmicoop.delay.spectrum import spectral_abscissa
from lmicoop.delay.systems import DelaySystem
from lmicoop.errors import DimensionError, InputValueError


def _peak(t, x, a, b):
    m = (t >= a) & (t <= b)
    return float(np.max(np.linalg.norm(x[m], axis=1)))


def test_scalar_against_method_of_steps():
    """x' = -x(t - 1), x = 1 on [-1, 0]: x(t) = 1 - t on [0, 1], 1 - t + (t-1)^2/2 on [1, 2]."""
    s = DelaySystem([[0.0]], [[[-1.0]]])
    for interp in ("hermite", "linear"):
        t, x = simulate_delay(s, h=1.0, x0=[1.0], t_final=2.0, dt=0.01, interpolation=interp)
        exact = np.where(t <= 1, 1 - t, 1 - t + (t - 1) ** 2 / 2)
        assert np.max(np.abs(x[:, 0] - exact)) < 1e-10


def test_ex1_decays_at_6_0_and_grows_at_6_4(ex1):
    """Near the margin 6.1726 the rates are tiny (-6.9e-4 and +8.0e-4): long horizon."""
    rates = {}
    for h in (6.0, 6.4):
        t, x = simulate_delay(ex1, h=h, x0=[1.0, 1.0], t_final=1500.0, dt=0.1)
        early, late = _peak(t, x, 400, 500), _peak(t, x, 1400, 1500)
        rates[h] = math.log(late / early) / 1000.0
    assert rates[6.0] < 0 < rates[6.4]
    assert rates[6.0] == pytest.approx(spectral_abscissa(ex1, 6.0), rel=0.05)
    assert rates[6.4] == pytest.approx(spectral_abscissa(ex1, 6.4), rel=0.05)


def test_certified_delay_gives_decaying_trajectories(ex1):
    """Jensen certificate at h = 4.4 (constant) and Jensen-RCC at h = 1.8 (fast varying)."""
    b = certify_delay(ex1, 4.4, method="jensen")
    assert b.certified
    t, x = simulate_delay(ex1, h=4.4, x0=[1.0, -1.0], t_final=300.0, dt=0.05)
    assert _peak(t, x, 250, 300) < 0.2 * _peak(t, x, 0, 50)
    bf = certify_delay(ex1, 1.8, variation="fast", method="jensen")
    assert bf.certified

    def tau(t):  # fast, discontinuous-looking switching inside [0, 1.8]
        return 1.8 if math.sin(7.0 * t) > 0 else 0.05 * (1 + math.cos(13.0 * t))

    t, x = simulate_delay(ex1, delays=[tau], x0=[1.0, 1.0], t_final=60.0, dt=0.01)
    assert _peak(t, x, 50, 60) < 1e-3 * _peak(t, x, 0, 5)


def test_thesis_observer_with_time_varying_delays(thesis):
    """Observer error (7.4), mu = 0.06, the four delay functions scaled to D = 0.3."""
    s = thesis.observer_error(0.06)
    funcs = thesis.delay_functions_for(s)

    def scaled(f):
        return lambda t: 30.0 * f(t / 300.0)  # same shapes, 30x larger, 300x slower

    t, x = simulate_delay(s, delays=[scaled(f) for f in funcs], x0=np.ones(12),
                          t_final=300.0, dt=0.05)
    assert _peak(t, x, 250, 300) < 0.1 * _peak(t, x, 0, 10)


def test_history_function_and_shapes(ex1):
    t, x = simulate_delay(ex1, h=1.0, history=lambda th: np.array([np.cos(th), 0.0]),
                          t_final=1.0, dt=0.3)
    assert t[-1] == 1.0 and x.shape == (len(t), 2)
    np.testing.assert_allclose(np.diff(t), np.diff(t)[0])


@pytest.mark.parametrize(
    "kwargs, err",
    [
        ({"h": 1.0, "t_final": 1.0, "dt": 0.1}, InputValueError),  # no x0/history
        ({"h": 1.0, "x0": [1, 2, 3], "t_final": 1.0, "dt": 0.1}, DimensionError),
        ({"x0": [1, 1], "t_final": 1.0, "dt": 0.1}, InputValueError),  # no h nor delays
        ({"h": 1.0, "delays": [1.0], "x0": [1, 1], "t_final": 1.0, "dt": 0.1}, InputValueError),
        ({"delays": [1.0, 2.0], "x0": [1, 1], "t_final": 1.0, "dt": 0.1}, DimensionError),
        ({"delays": [lambda t: -1.0], "x0": [1, 1], "t_final": 1.0, "dt": 0.1},
         InputValueError),
        ({"h": 1.0, "x0": [1, 1], "t_final": 1.0, "dt": 0.0}, InputValueError),
        ({"h": 1.0, "x0": [1, 1], "t_final": 1.0, "dt": 1e-9}, InputValueError),
        ({"h": 1.0, "x0": [1, 1], "t_final": 1.0, "dt": 0.1, "interpolation": "cubic"},
         InputValueError),
        ({"h": 1.0, "x0": [1, 1], "t_final": 1.0, "dt": 0.1, "method": "rk45"},
         InputValueError),
    ],
)
def test_bad_input(ex1, kwargs, err):
    with pytest.raises(err) as info:
        simulate_delay(ex1, **kwargs)
    assert "\n" not in str(info.value)
