"""Where averaging misleads: both counter-examples certified exactly; {1,2,4,6} diverges."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop.errors import AssumptionError
from lmicoop.switching.averaged import averaged_matrix
from lmicoop.switching.design import nonconvergence_certificate
from lmicoop.switching.floquet import averaged_R_certificate, averaging_report, rigorous_floquet
from lmicoop.switching.periodic import periodic_certificate, periodic_instability_certificate
from lmicoop.switching.simulate import simulate_switched
from lmicoop.switching.systems import observer_error_system
from lmicoop.switching.thesis import ch4_signal


def test_R_hurwitz_but_switched_observer_unstable(top4, counterexamples):
    c = counterexamples["R_hurwitz_unstable"]
    R = averaged_matrix(top4, c["signal"], c["G"], c["mu"])
    assert np.max(np.linalg.eigvals(R).real) < 0
    cert, ver, hurwitz = averaged_R_certificate(top4, c["signal"], c["G"], c["mu"])
    assert hurwitz and ver.ok and cert.verify(mode="fast").ok
    obs = observer_error_system(top4, c["G"], c["mu"])
    pi = periodic_instability_certificate(obs, c["signal"])
    assert not pi.stable and pi.verification.ok and pi.certificate.verify(mode="fast").ok
    lo, hi = rigorous_floquet(obs, c["signal"])
    r = pi.matrices["r"][0, 0]
    assert 1 < r <= lo  # the certified growth factor is below the rigorous spectral radius
    # the same gains converge with a short period: it is the long period that breaks averaging
    assert averaging_report(top4, ch4_signal(period=0.25), c["G"], c["mu"])["converges"]


def test_R_not_hurwitz_but_switched_observer_converges(top4, counterexamples):
    c = counterexamples["R_unstable_converges"]
    rep = averaging_report(top4, c["signal"], c["G"], c["mu"])
    assert not rep["R_hurwitz"] and rep["R_abscissa"] > 0 and rep["converges"]
    cert, ver, hurwitz = averaged_R_certificate(top4, c["signal"], c["G"], c["mu"])
    assert not hurwitz and ver.ok and cert.verify(mode="fast").ok
    assert cert.claims[0].name == "R_not_hurwitz"
    obs = observer_error_system(top4, c["G"], c["mu"])
    pc = periodic_certificate(obs, c["signal"], method="monodromy")
    assert pc.stable and pc.verification.ok and pc.certificate.verify(mode="fast").ok
    lo, hi = rigorous_floquet(obs, c["signal"])
    assert hi <= pc.matrices["r"][0, 0] < 1


def test_sequence_1246_does_not_converge(top4, state_design, thesis_G):
    sig = ch4_signal((1, 2, 4, 6))
    cert, ver = nonconvergence_certificate(top4, sig, thesis_G, 1.5, agent=2)
    assert ver.ok  # exact equalities, decided in exact mode
    tr = simulate_switched(state_design, sig, t_final=60.0, dt=0.1)
    err2 = np.linalg.norm(tr.eta_error[:, 1, :2], axis=1)  # agent 2's estimate of w1, w2
    assert np.allclose(err2, err2[0], rtol=1e-8)  # constant norm: never corrected
    assert tr.final_ratio() > 0.3
    with pytest.raises(AssumptionError, match="receives from a follower"):
        nonconvergence_certificate(top4, ch4_signal(), thesis_G, 1.5, agent=2)
