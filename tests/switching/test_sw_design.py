"""design_switching: checks -> synthesis -> exact certificate -> verify, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop.errors import AssumptionError, CertificateError, DimensionError, InputValueError
from lmicoop.switching.design import design_switching
from lmicoop.switching.thesis import ch4_signal, ch4_thesis_gains
from lmicoop.switching.topology import DwellTimeClass


def _claims(d):
    return {c.name for c in d.certificate.claims}


def test_thesis_state_feedback_certified(state_design):
    d = state_design
    assert d.verification.ok and d.certificate.verify(mode="fast").ok
    names = _claims(d)
    assert {"obs_periodic_stable", "cl_periodic_stable", "obs_monodromy_stable",
            "cl_monodromy_stable", "regulator_1", "R_hurwitz"} <= names
    assert 0 < d.decay_rate <= d.observer_rate < 0.0472
    assert np.allclose(d.gains[0]["K2"], [[-8, 4, -4, 8]])
    # Lemma 4.3.2's non-strict conditions hold exactly for the thesis gains (P = I)
    for i in (1, 2, 3):
        assert d.verification[f"lemma_4_3_2_agent_{i}"].holds


def test_thesis_output_feedback_certified(top4, sig4):
    d = design_switching(top4, sig4, "output", mu=1.5, gains=ch4_thesis_gains("output"))
    assert d.verification.ok and d.certificate.verify(mode="fast").ok
    assert d.closed_loop.n == 6 + 6 + 12


def test_designed_gains_certified(top4, sig4):
    d = design_switching(top4, sig4, "state", mu=1.5)
    assert d.verification.ok
    assert d.spectral_radius < 0.9  # faster than the thesis gains (0.954)
    assert np.max(np.linalg.eigvals(d.R).real) < 0
    for i in (1, 2, 3):
        assert d.verification[f"lemma_4_3_2_agent_{i}"].holds


def test_unstable_mu_period_is_refused(top4, counterexamples):
    c = counterexamples["R_hurwitz_unstable"]
    with pytest.raises(CertificateError, match="averaging misleads"):
        design_switching(top4, c["signal"], "state", mu=c["mu"],
                         gains={"K1": [[-8, -4]], "G": c["G"]})


def test_bad_input(top4, sig4):
    with pytest.raises(InputValueError, match="PeriodicSignal"):
        design_switching(top4, DwellTimeClass((1, 2), 1.0))
    with pytest.raises(InputValueError, match="unknown option"):
        design_switching(top4, sig4, nonsense=1)
    G = ch4_thesis_gains()["G"]
    with pytest.raises(DimensionError, match="thesis prints G transposed"):
        design_switching(top4, sig4, gains={"G": [G[0].T, G[1], G[2]]})
    with pytest.raises(AssumptionError, match="4.2.1"):
        design_switching(top4, ch4_signal((1, 2, 4, 6)))
    with pytest.raises(InputValueError, match="feedback"):
        design_switching(top4, sig4, "magic")


def test_result_protocol(state_design):
    import json

    assert state_design.verify("fast").ok
    assert "spectral radius of Phi" in state_design.summary()
    json.dumps(state_design.to_dict())
