"""Dwell-time certificates (Geromel-Colaneri with rigorous expm; clock form for ranged classes)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from lmicoop.errors import AssumptionError, CertificateError
from lmicoop.switching.dwell import dwell_time_certificate, maximum_dwell_time, minimum_dwell_time
from lmicoop.switching.systems import SwitchedSystem, observer_error_system
from lmicoop.switching.topology import DwellTimeClass

A1 = np.array([[0.0, 1.0], [-10.0, -1.0]])
A2 = np.array([[0.0, 1.0], [-0.1, -0.5]])


@pytest.fixture(scope="module")
def gc():
    return SwitchedSystem.from_matrices({1: A1, 2: A2}, description="GC example")


def _destabilizing_bound():
    """Largest equal dwell tau <= 3 with rho(e^{A2 tau} e^{A1 tau}) > 1 (a lower bound)."""
    lb = 0.0
    for tau in np.linspace(0.01, 3.0, 300):
        if max(abs(np.linalg.eigvals(expm(A2 * tau) @ expm(A1 * tau)))) > 1:
            lb = tau
    return lb


def test_minimum_dwell_time_is_sound_and_tight(gc):
    b = minimum_dwell_time(gc, [1, 2], lo=0.05, hi=6.0)
    lb = _destabilizing_bound()
    assert lb > 2.5
    assert lb < b.value < 1.1 * lb  # sound (above a destabilizing dwell) and near it
    assert b.certificate.verification.ok and b.certificate.certificate.verify(mode="fast").ok


def test_dwell_time_with_rate(gc):
    c = dwell_time_certificate(gc, DwellTimeClass((1, 2), 4.0), alpha=0.05)
    assert c.verification.ok and c.certificate.verify(mode="fast").ok
    assert c.rate == 0.05 and np.isfinite(c.kappa)


def test_class_that_cannot_be_certified(gc, top4, thesis_G):
    with pytest.raises(CertificateError, match="cannot be certified"):
        dwell_time_certificate(gc, DwellTimeClass((1, 2), 0.5))
    obs = observer_error_system(top4, thesis_G, 1.5)
    with pytest.raises(AssumptionError, match="not Hurwitz.*staying in mode"):
        dwell_time_certificate(obs, DwellTimeClass(tuple(range(1, 7)), 1.0))
    with pytest.raises(AssumptionError, match="not Hurwitz"):
        minimum_dwell_time(obs, list(range(1, 7)))


B1 = np.array([[0.1, 1.0], [-1.0, 0.1]])  # an unstable spiral: not Hurwitz
B2 = np.array([[-1.0, 0.5], [0.0, -1.0]])


def test_ranged_class_with_a_non_hurwitz_mode():
    s = SwitchedSystem.from_matrices({1: B1, 2: B2})
    with pytest.raises(AssumptionError):
        dwell_time_certificate(s, DwellTimeClass((1, 2), 0.5))
    c = dwell_time_certificate(s, DwellTimeClass((1, 2), 0.5, 1.0), steps=(4,))
    assert c.verification.ok and c.certificate.verify(mode="fast").ok
    b = maximum_dwell_time(s, [1, 2], 0.5, hi=5.0, steps=(4,), rtol=5e-2)
    # sound: the periodic signal (mode 1 for tau, mode 2 for 0.5) is in the class for
    # tau <= max_dwell, so it must be stable there
    for tau in np.linspace(0.5, b.value, 12):
        assert max(abs(np.linalg.eigvals(expm(B2 * 0.5) @ expm(B1 * tau)))) < 1
    assert b.value > 1.0 and b.certificate.verification.ok
