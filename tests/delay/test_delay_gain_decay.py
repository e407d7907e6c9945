"""The scalar gain with the fastest certified decay (lc.delay.fastest_certified_gain)."""

import numpy as np
import pytest

from lmicoop import delay as dl
from lmicoop.errors import InputValueError


def family(mu):  # x' = -x/4 - mu x(t - h): the rate grows with mu, then falls
    return dl.DelaySystem([[-0.25]], [[[-mu]]])


def test_screened_design_certifies_few_gains_and_picks_the_best():
    mus = np.geomspace(0.05, 1.2, 6)
    d = dl.fastest_certified_gain(family, 1.0, mus=mus, thesis_mu=0.05, screen=2, refine=1)
    certified = [c for c in d.candidates if c["certified"] is not None]
    assert len(d.candidates) == len(mus) + 1           # the grid and one refined gain
    assert len(certified) == 3                         # 2 screened + 1 refined
    best = max(certified, key=lambda c: c["certified"])
    assert d.mu == best["mu"] and d.certified_decay == best["certified"]
    # the screened gains are the grid's fastest by the exact rate
    grid = [c for c in d.candidates if c["mu"] in set(mus.tolist())]
    top2 = sorted(grid, key=lambda c: -c["exact"])[:2]
    assert all(c["certified"] is not None for c in top2)
    assert d.certified_decay <= d.exact_decay
    assert d.certified_decay > d.thesis_exact_decay     # faster than the slow gain, certified
    assert d.verify("auto").ok and d.certificate.kind == "delay-decay"
    assert d.time_varying is None and d.time_varying_ok is None


def test_bad_input_is_one_clear_error():
    with pytest.raises(InputValueError, match="mus"):
        dl.fastest_certified_gain(family, 1.0, mus=[])
    with pytest.raises(InputValueError, match="DelaySystem"):
        dl.fastest_certified_gain(lambda mu: [[mu]], 1.0, mus=[1.0])
    with pytest.raises(InputValueError, match="callable"):
        dl.fastest_certified_gain("x", 1.0, mus=[1.0])
    with pytest.raises(InputValueError):
        dl.fastest_certified_gain(family, -1.0, mus=[1.0])


def test_interval_method_certifies_near_the_exact_rate_and_keeps_a_gain_margin():
    mus = np.geomspace(0.05, 1.2, 8)
    free = dl.fastest_certified_gain(family, 1.0, mus=mus, thesis_mu=0.05, method="interval",
                                     refine=3, gain_margin=0.0)
    assert free.info["method"] == "interval"
    assert free.certificate.kind == "delay-interval-stability"
    assert 0.97 * free.exact_decay <= free.certified_decay <= free.exact_decay
    assert free.certified_decay > free.thesis_exact_decay
    assert free.verify("auto").ok
    # a margin the fastest gain lacks: stable at 6 mu is asked for (the margin is pi/2)
    d = dl.fastest_certified_gain(family, 1.0, mus=mus, method="interval", refine=3,
                                  gain_margin=5.0)
    assert not dl.exact_decay(family(6 * free.mu), 1.0) > 0
    assert dl.exact_decay(family(6 * d.mu), 1.0) > 0
    skipped = d.info["skipped_for_gain_margin"]
    assert free.mu in skipped and d.mu not in skipped
    assert all(not dl.exact_decay(family(6 * m), 1.0) > 0 for m in skipped)
    faster = [c["mu"] for c in d.candidates if c["exact"] > d.exact_decay]
    assert set(faster) <= set(skipped)
    assert d.exact_decay < free.exact_decay
