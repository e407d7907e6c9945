"""Ch. 5 networked motors: the prior method fails on {1, 2, 4}; ours converges and is certified."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop.switching.design import design_switching
from lmicoop.switching.systems import prior_method_applicable
from lmicoop.switching.thesis import ch5_signal, ch5_thesis_gains, ch5_topology, ch5_tracking
from lmicoop.switching.topology import check_switching


@pytest.fixture(scope="module")
def tracking():
    return ch5_tracking(t_final=12.0)


def test_prior_method_not_applicable_on_124():
    top = ch5_topology()
    sig = ch5_signal((1, 2, 4))
    U = top.union_graph([1, 2, 4])
    assert not U.unreachable()  # the connectivity the prior methods ask for holds ...
    item = prior_method_applicable(top, sig)
    assert not item.ok and "never detectable" in item.reason  # ... their detectability does not
    assert check_switching(top, sig).ok  # Assumption 4.2.1 holds on {1, 2, 4}


def test_ours_certified_on_124_and_12345():
    top = ch5_topology()
    g = ch5_thesis_gains()
    for seq in ((1, 2, 4), (1, 2, 3, 4, 5)):
        d = design_switching(top, ch5_signal(seq), "state", mu=50.0,
                             gains={"K1": g["K1"], "G": g["G"]})
        assert d.verification.ok and d.certificate.verify(mode="fast").ok
        assert d.spectral_radius < 1


def test_prior_method_fails_ours_converges(tracking):
    pc = tracking["percent"]
    assert np.max(pc["ours_nominal"]) < 1e-3
    assert np.max(pc["ours_124"]) < 1e-3
    # prior method on {1, 2, 4}: agent 2 never gets w1 right; all keep a large error
    assert pc["prior_124"][1] > 30 and np.min(pc["prior_124"]) > 10
    assert pc["prior_124"][1] == np.max(pc["prior_124"])


def test_tracking_error_with_delay_and_parameter_error(tracking):
    v = tracking["percent"]["ours_delay_param"]
    assert 0.1 < np.max(v) < 4.7  # below the thesis's 4.7 % hardware figure
