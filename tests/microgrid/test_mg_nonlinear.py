"""Large-signal microgrid (8.2)-(8.19) with the delayed secondary control (Table 8.1).

One 70 s simulation per frequency law, run once at module scope (about 1-2 s each:
BDF, steps bounded by the smallest delay 0.1 s, rtol 1e-4).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lmicoop import microgrid as mg

T_FINAL = 70.0


@pytest.fixture(scope="module")
def params():
    return mg.thesis_microgrid()


@pytest.fixture(scope="module")
def x0(params):
    return mg.MicrogridModel(params).droop_steady_state()


@pytest.fixture(scope="module")
def run(params, x0):
    ctl = mg.SecondaryControl(mg.chain_graph(), mg.table_8_1(), mu=0.1153, protocol="unknown")
    return mg.simulate_microgrid(params, ctl, t_final=T_FINAL, x0=x0, rtol=1e-4, record_dt=0.5)


@pytest.fixture(scope="module")
def run_thesis_law(params, x0):
    ctl = mg.SecondaryControl(mg.chain_graph(), mg.table_8_1(), mu=0.1153, protocol="unknown",
                              frequency_law="thesis")
    return mg.simulate_microgrid(params, ctl, t_final=T_FINAL, x0=x0, rtol=1e-4, record_dt=0.5)


def test_droop_operation(params, x0):
    m = mg.MicrogridModel(params)
    X = m.dg(x0)
    f = m.omega(X) / (2 * math.pi)
    assert np.all(np.abs(m.rhs(x0, None, None)) < 1e-6 * np.maximum(1, np.abs(x0)))
    assert np.all(X[:, 9] < 380.0 - 3) and np.all(f < 60.0 - 0.02)  # droop deviations
    np.testing.assert_allclose(m.mP * X[:, 1], m.mP[0] * X[0, 1], rtol=1e-8)  # (8.4)
    assert np.allclose(f, f[0]) and m.kcl_residual(x0) < 1e-8
    # locally stable: every eigenvalue of the primary-control Jacobian in the open LHP,
    # except the 9 zeros of delta_1 and the frozen set points V_n, omega_n
    ev = np.linalg.eigvals(m.jacobian(x0))
    nz = ev[np.abs(ev) > 1e-6]
    assert nz.size == ev.size - 9 and np.max(nz.real) < -0.1


def test_voltage_frequency_restored_every_dg(run):
    assert np.all(np.abs(run.V_od[-1] - 380.0) < 1.0)
    assert np.all(np.abs(run.f[-1] - 60.0) < 0.01)
    assert np.all(np.abs(run.V_oq[-1]) < 1.0)
    assert run.voltage_error(0) > 5.0  # it did start from droop operation


def test_power_sharing_within_5_percent(run):
    y = run.mP * run.P[-1]
    assert np.all(np.abs(y / np.mean(y) - 1) < 0.05)
    assert run.sharing_error("P") < 0.05


def test_load_is_supplied(run, params):
    # the DGs supply the loads plus the losses (bus voltages ~ 235 V with Lc = 35.35 mH)
    P_load = sum(ld.power_at(v)[0] for ld, v in zip(params.loads, run.V_bus[-1][[0, 2]]))
    assert 0.9 * np.sum(run.P[-1]) < P_load < np.sum(run.P[-1])


def test_thesis_frequency_law_loses_sharing(run_thesis_law):
    # (8.22) literally restores V and f but the DG angles drift apart: sharing is lost
    assert run_thesis_law.voltage_error() < 1.0
    assert run_thesis_law.sharing_error("P") > 0.5
    assert np.ptp(run_thesis_law.delta[-1]) > 1.0
