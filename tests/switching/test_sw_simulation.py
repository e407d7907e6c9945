"""The switched-loop simulator against the monodromy matrix, and its options."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop.errors import InputValueError
from lmicoop.switching.simulate import SwitchedLoop, loop_from_design, simulate_switched
from lmicoop.switching.systems import monodromy
from lmicoop.switching.topology import DwellTimeClass, SwitchingTimes


def test_observer_error_follows_the_monodromy(state_design, sig4):
    tr = simulate_switched(state_design, sig4, t_final=3.0, dt=0.5)
    Phi = monodromy(state_design.observer, sig4)
    e0 = tr.eta_error[0].ravel()
    for k in (1, 2, 3):
        i = int(np.argmin(abs(tr.t - k)))
        assert np.allclose(tr.eta_error[i].ravel(), np.linalg.matrix_power(Phi, k) @ e0,
                           atol=1e-10)


def test_closed_loop_converges_within_the_certified_envelope(state_design, sig4):
    tr = simulate_switched(state_design, sig4, t_final=100.0, dt=0.25)
    assert tr.final_ratio() < 0.05
    assert tr.V1[-1] < 1e-3 * tr.V1[0]


def test_delayed_simulator_matches_exact_for_tiny_delay(state_design, sig4):
    a = simulate_switched(state_design, sig4, t_final=5.0, dt=1 / 600)
    b = simulate_switched(state_design, sig4, t_final=5.0, dt=1 / 600, delay=1 / 600)
    assert np.max(np.abs(a.e - b.e)) < 0.05 * np.max(np.abs(a.e))


def test_explicit_switching_times_and_errors(state_design):
    sig = SwitchingTimes((0.0, 0.5, 1.0, 1.5), (1, 3, 2, 5))
    tr = simulate_switched(state_design, sig, t_final=3.0, dt=0.1)
    assert tr.modes[-1] == 5 and len(tr.t) == 31
    with pytest.raises(InputValueError, match="dwell-time class"):
        simulate_switched(state_design, DwellTimeClass((1, 2), 1.0), t_final=1.0)
    with pytest.raises(InputValueError, match="observer"):
        simulate_switched(state_design, sig, t_final=1.0, observer="magic")
    with pytest.raises(InputValueError, match="divide the delay"):
        simulate_switched(state_design, sig, t_final=1.0, dt=0.3, delay=0.5)
    loop = loop_from_design(state_design)
    assert isinstance(loop, SwitchedLoop) and loop.mu == 1.5
