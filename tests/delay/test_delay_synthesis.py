"""Delay-aware observer design (issue 14, first part): the phase-advance coupling exp(S theta)."""

import json

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.delay import DelaySystem, coupled_error_system


def _toy(mu):
    """One agent, harmonic leader, full measurement: eta~' = S eta~ - mu eta~(t - h)."""
    S = np.array([[0.0, 1.0], [-1.0, 0.0]])
    return DelaySystem(S, [-mu * np.eye(2)], name="toy observer error")


S_TOY = np.array([[0.0, 1.0], [-1.0, 0.0]])


def test_coupling_keeps_the_delay_free_part_and_rotates_the_delayed_one():
    sys = coupled_error_system(_toy(0.5), S_TOY, 0.3, 1)
    assert np.array_equal(sys.A0, _toy(0.5).A0)
    G = np.array(sys.meta["Gamma"])
    assert np.allclose(G, [[np.cos(0.3), np.sin(0.3)], [-np.sin(0.3), np.cos(0.3)]])
    assert np.allclose(sys.Ad[0], -0.5 * G)
    with pytest.raises(lc.InputValueError, match="expected N q"):
        coupled_error_system(_toy(0.5), S_TOY, 0.3, 2)


def test_design_on_a_toy_certifies_below_the_exact_window_and_verifies(tmp_path):
    d = lc.delay.design(_toy, S_TOY, 1, (0.0, 1.0), mu=0.5, thetas=(0.0, 0.5, 1.0))
    lo, hi = d.exact_window
    assert lo == 0.0 and hi >= 1.0
    assert d.certified_h is not None and d.certified_h <= hi
    assert d.info["worst_decay_exact"] > 0
    assert d.verify("exact").ok
    assert d.certified_h > d.thesis_exact_margin  # the coupling buys delay tolerance
    # the certificate is the coupled system's own; an edited delayed matrix fails
    path = d.certificate.save(tmp_path / "d.json")
    assert lc.Certificate.load(path).verify(mode="exact").ok
    data = json.loads(path.read_text())
    data["matrices"]["A1"] = data["matrices"]["A0"]
    data["sha256"] = canonical_hash(data)  # a consistent edit: only the claims can catch it
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    rep = lc.Certificate.load(bad).verify(mode="exact")
    assert not rep.ok and rep.failed
    assert "theta" in d.summary() and "certified h" in d.summary()
    json.dumps(d.to_dict())


def test_constant_delays_of_a_range_away_from_zero_certified_as_an_interval():
    d = lc.delay.design(_toy, S_TOY, 1, (0.2, 0.8), mu=0.5, thetas=(0.0, 0.5, 1.0))
    assert d.certificate.kind == "delay-interval-stability" and d.meets_range
    assert d.certified_h == 0.8 and d.bound.h_lo == 0.2 and d.info["interval_boxes"] >= 1
    assert d.exact_window[0] <= 0.2 and d.exact_window[1] >= 0.8
    assert d.verify("exact").ok
    assert "delay-interval-stability" in d.summary()


def test_bad_ranges_are_refused():
    with pytest.raises(lc.InputValueError, match="h_min < h_max"):
        lc.delay.design(_toy, S_TOY, 1, (1.0, 0.5), mu=0.5)
    with pytest.raises(lc.InputValueError, match="needs a function mu -> DelaySystem"):
        lc.delay.design(_toy(0.5), S_TOY, 1, (0.0, 0.5), mu=0.5)
    with pytest.raises(lc.InputValueError, match="unknown option"):
        lc.delay.design(_toy, S_TOY, 1, (0.0, 0.5), gamma=1)


@pytest.mark.slow
def test_ch7_observer_tolerates_more_than_the_thesis_gains():
    """Issue 14 target: ch. 7 observer at mu = 0.06, constant delays from 0 to >= 0.85
    (thesis gains: exact margin 0.5625)."""
    ex = lc.delay.thesis_example_ch6()
    d = lc.delay.design(lambda mu: ex.observer_error(mu, delays="common"), ex.S, ex.corp.N,
                        (0.0, 0.85), mu=0.06, thetas=(0.0, 0.2, 0.4, 0.6))
    assert d.thesis_exact_margin == pytest.approx(0.5625, abs=1e-3)
    assert d.certified_h >= 0.85 and d.certified_h <= d.exact_window[1]
    assert d.verify("fast").ok


@pytest.mark.slow
def test_ch7_observer_certified_for_every_constant_delay_in_0p6_1p6():
    """Issue 14 target: ch. 7 observer at the thesis's mu = 0.06, every constant delay in
    [0.6, 1.6] (the thesis gains are unstable beyond 0.5625); then a certified decay rate."""
    ex = lc.delay.thesis_example_ch6()
    d = lc.delay.design(lambda mu: ex.observer_error(mu, delays="common"), ex.S, ex.corp.N,
                        (0.6, 1.6), mu=0.06)
    assert d.mu == 0.06 and d.meets_range and d.thesis_exact_margin < 0.6
    assert d.certificate.kind == "delay-interval-stability"
    lo, hi = d.exact_window
    assert lo < 0.6 and hi > 1.6
    assert d.verify("fast").ok
    r = lc.delay.certify_interval(d.system, 0.6, 1.6, decay=0.002)
    assert r.exact_worst_decay > 0.002 and r.verify("fast").ok


def test_default_mus_follow_the_problem_scale():
    """The default mu grid scales with the coupling and the range (ch. 7: around 0.06), so a
    problem in other units gets the same design up to that scale."""
    from lmicoop.delay.synthesis import MU_MULTIPLES, default_mus

    ex = lc.delay.thesis_example_ch6()
    fam = lambda mu: ex.observer_error(mu, delays="common")  # noqa: E731
    mus = default_mus(fam, 0.85)
    assert len(mus) == len(MU_MULTIPLES) and min(mus) < 0.06 < max(mus)
    assert default_mus(fam, 8.5) == pytest.approx([m / 10 for m in mus])
    # one agent, eta~' = S eta~ - mu eta~(t - h): coupling norm 1
    assert default_mus(_toy, 1.0) == pytest.approx(MU_MULTIPLES)
    d = lc.delay.design(_toy, S_TOY, 1, (0.0, 1.0), thetas=(0.0, 0.5))
    assert min(abs(d.mu - m) for m in MU_MULTIPLES) < 1e-12 and d.verify("fast").ok
    with pytest.raises(lc.InputValueError, match="does not depend on mu"):
        default_mus(lambda mu: DelaySystem(S_TOY, [-np.eye(2)]), 1.0)
