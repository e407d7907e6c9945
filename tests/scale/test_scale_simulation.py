"""Vectorised simulation: agrees with the dense simulator; delay; envelope."""

import types

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.corp.simulate import simulate
from lmicoop.scale import design_corp_large
from lmicoop.scale.simulate import simulate_large, simulate_network


@pytest.fixture(scope="module")
def d2():
    return design_corp_large(lc.examples.ch2_problem())


def test_vectorized_matches_dense_simulator(d2):
    L = d2.problem
    p = lc.examples.ch2_problem()
    fake = types.SimpleNamespace(
        problem=p, gains=[d2.agent_gains(i) for i in range(1, 5)],
        regulator=[d2.regulator[L.type_of[i]] for i in range(4)], mu=d2.mu, feedback="state",
        decay_rate=d2.decay_rate, kappa=d2.kappa)
    rng = np.random.default_rng(3)
    x0, eta0, w0 = rng.standard_normal((4, 2)), rng.standard_normal((4, 4)), [1.0, 0, 1, 0]
    tr = simulate(fake, t_final=8, dt=0.1, w0=w0, x0=x0.ravel(), eta0=eta0.ravel())
    vt = simulate_network(L, d2.type_gains, d2.mu, "state", regulator=d2.regulator,
                          t_final=8, dt=0.01, w0=w0, x0=x0, eta0=eta0, record_dt=0.1)
    assert np.max(np.abs(tr.e[:81] - vt.e[:81])) < 1e-6


def test_envelope_and_delay(d2):
    v = simulate_large(d2, t_final=20, dt=0.02)
    assert v.envelope_ok and v.e_norm[-1] < 1e-3 * v.e_norm.max()
    v0 = simulate_large(d2, t_final=10, dt=0.02, delay=0.0)
    v1 = simulate_large(d2, t_final=10, dt=0.02, delay=0.02)
    assert v1.envelope is None
    assert abs(v1.e_norm[-1] - v0.e_norm[-1]) < 0.3 * v0.e_norm[-1]  # continuity in tau
    assert v1.e_norm[-1] < 0.05 * v1.e_norm.max()
    assert v1.dt == pytest.approx(0.02)


def test_output_feedback_simulation():
    d = design_corp_large(lc.examples.ch2_problem(), feedback="output")
    v = simulate_large(d, t_final=20, dt=0.01)
    assert v.envelope_ok
