"""Two-sided delay and gain margins (issue 15): certified <= true <= refuted, each side with
a certificate that verifies from its file and fails when tampered with."""

import json

import pytest

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.delay import DelaySystem, bracket_max_delay, bracket_max_gain, exact_delay_margin
from lmicoop.verify import verify_file

EX1 = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])


@pytest.fixture(scope="module")
def ex1_bracket():
    return bracket_max_delay(EX1)


def test_ex1_both_sides_within_a_tenth_of_a_percent(ex1_bracket, tmp_path):
    b = ex1_bracket
    hstar = exact_delay_margin(EX1)
    assert b.certified < hstar < b.refuted
    assert b.gap <= 1e-3
    assert b.certificate.kind == "delay-max-h" and b.refutation.kind == "delay-instability"
    assert b.verify("exact").ok and b.verify("fast").ok
    for cert in b.certificates:  # what is printed as verified is what the file verifies
        assert verify_file(cert.save(tmp_path / f"{cert.kind}.json")).ok
    text = b.summary()
    assert "<= true h <=" in text and "gap" in text and "delay-instability" in text
    d = b.to_dict()
    assert d["certified"] == b.certified and d["refuted"] == b.refuted


def test_ex1_refutation_tampered_fails(ex1_bracket):
    d = ex1_bracket.refutation.to_dict()
    d["matrices"]["h"]["data"] = [float(ex1_bracket.certified).hex()]  # the stable side's h
    d["sha256"] = canonical_hash(d)
    rep = lc.Certificate.from_json(json.dumps(d)).verify()
    assert not rep.ok and rep.exit_code == 1


def test_delay_independent_system_says_so():
    """x' = -2 x - x(t - h) is stable for every h: nothing to refute, said so."""
    sys = DelaySystem([[-2.0]], [[[-1.0]]])
    b = bracket_max_delay(sys, method="jensen", h_max=5.0)
    assert b.refuted is None and b.upper is None and b.gap is None
    assert "no destabilizing crossing" in b.note and b.certified is not None
    assert "none" in b.summary()


def test_gain_bracket_small_family():
    Ad = [[-1.0, 0.0], [-1.0, -1.0]]

    def family(mu):
        return DelaySystem([[-2, 0], [0, -0.9]], [[[mu * x for x in r] for r in Ad]])

    b = bracket_max_gain(family, 3.0, mu_max=3.0, method="wirtinger", target_gap=0.05)
    assert b.parameter == "gain" and b.certified < b.refuted
    assert b.upper.gain == b.refuted and b.verify().ok
    assert b.gap is not None and b.gap <= 0.2


@pytest.mark.slow
def test_ch7_observer_gap():
    ex = lc.delay.thesis_example_ch6()
    b = bracket_max_delay(ex.observer_error(0.06, delays="common"))
    assert b.gap <= 1e-3 and b.verify().ok


@pytest.mark.slow
def test_ch6_gain_gap():
    ex = lc.delay.thesis_example_ch6()
    b = bracket_max_gain(lambda m: ex.predictor_error(m, tau1=1.2, tau2=1.2), 1.2,
                         mu_max=1.0, mu_min=0.01)
    assert b.gap <= 2e-2 and b.verify().ok
