"""The generalized-eigenvalue lift and the Newton search (:mod:`lmicoop.delay.gevp`)."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop.delay import gevp, solve
from lmicoop.delay.lk import _program_for, _spec
from lmicoop.delay.search import certify_max_delay
from lmicoop.delay.systems import DelaySystem


@pytest.fixture(scope="module")
def ex1():
    return DelaySystem([[-2.0, 0.0], [0.0, -0.9]], [[[-1.0, 0.0], [-1.0, -1.0]]], name="Ex1")


@pytest.fixture(scope="module")
def two_delays():
    return DelaySystem([[-2.0, 0.5], [0.0, -1.0]], [[[-0.5, 0.0], [0.2, -0.3]],
                                                     [[-0.4, 0.1], [0.0, -0.2]]],
                       ratios=[1.0, 0.5], name="two delays")


@pytest.mark.parametrize("variation, method, power", [
    ("constant", "jensen", 2), ("constant", "wirtinger", None),
    ("constant", "bessel-legendre", None), ("fast", "jensen", 2), ("fast", "wirtinger", None)])
def test_affine_power(ex1, variation, method, power):
    prog = _program_for(ex1, 1.0, _spec(variation, None, method, None))
    assert gevp.affine_power(prog) == power


@pytest.mark.parametrize("variation", ["constant", "fast"])
def test_lift_is_the_largest_h_the_matrices_satisfy(two_delays, variation):
    """The lifted h passes the rigorous check with the same matrices; a bit above it fails."""
    spec = _spec(variation, None, "jensen", None)
    h = 0.5
    log: list = []
    verdict, point = solve._test_point(lambda: _program_for(two_delays, h, spec),
                                       1e-9, log, h, "h")
    assert verdict is True and point.power == 2
    hx = gevp.lift_limit(point.program, point.values, 2)
    assert hx > h
    below = _program_for(two_delays, hx * (1 - 1e-6), spec)
    above = _program_for(two_delays, hx * (1 + 1e-3), spec)
    assert solve._check_point(below, point.values, 1e-9)[0]
    ok, slack = solve._check_point(above, point.values, 1e-9)
    assert not ok and slack["lk_derivative"] < 0


def test_margin_slope_matches_finite_differences(two_delays):
    """dt/d(h^2) from the duals agrees with the margin t solved at two nearby h."""
    spec = _spec("constant", None, "jensen", None)
    cache = solve._SolverCache(parametrized=True)
    out = {}
    for h in (0.8, 0.8 * 1.01):
        _v, point = solve._test_point(lambda h=h: _program_for(two_delays, h, spec), 1e-9, [],
                                      h, "h", cache)
        out[h] = point
    (h1, p1), (h2, p2) = sorted(out.items())
    fd = (p2.t - p1.t) / (h2**2 - h1**2)
    assert p1.slope < 0 and fd < 0
    assert p1.slope == pytest.approx(fd, rel=0.25)


class _P:
    def __init__(self, t, slope=None, power=None):
        self.t, self.slope, self.power = t, slope, power


@pytest.mark.parametrize("edge", [0.3, 0.72, 0.97, 1.5])
@pytest.mark.parametrize("p", [1, 2])
@pytest.mark.parametrize("test_hi", [True, False])
def test_lift_search_on_a_model_margin(edge, p, test_hi):
    """t = (edge^2 - x^2)^p with its true slope: the search closes the bracket in few probes."""
    calls = []

    def test(x):
        calls.append(x)
        if x > edge:
            return False, _P(-1e-12)
        t = (edge**2 - x**2) ** p
        return True, _P(t, -p * (edge**2 - x**2) ** (p - 1), 2)

    res = gevp.lift_search(test, lambda x, pt: (None, None), 1e-3, 1.0, rtol=1e-3,
                           max_steps=40, test_hi=test_hi)
    a, b = res.bracket
    assert res.best == a <= edge and b - a <= 1e-3 * b
    assert len(calls) == len(set(calls)) <= (8 if p == 1 else 14)
    if edge >= 1.0:  # hi certifiable: found exactly when it may be tried
        assert (res.best == 1.0) == test_hi and (1.0 in calls) == test_hi
    elif p == 1:  # the (exact) Newton prediction never sends the search to hi
        assert 1.0 not in calls


def test_lift_search_never_reports_an_unverified_point():
    """Verdicts other than True, and lifts that are not given, never become the result."""
    def test(x):
        return (True if x < 0.4 else None), _P(0.5 - x if x < 0.5 else 1e-12, -1.0, 1)

    res = gevp.lift_search(test, lambda x, pt: (None, None), 0.01, 1.0, rtol=1e-3,
                           max_steps=40)
    assert res.best is not None and res.best < 0.4
    assert res.bracket[1] - res.bracket[0] <= 1e-3 * res.bracket[1]


def test_certify_max_delay_lift_vs_bracket():
    """Same certified bound (to rtol) with fewer solves; every verified step re-checked."""
    system = DelaySystem([[-2.0, 0.0], [0.0, -0.9]], [[[-1.0, 0.0], [-1.0, -1.0]],
                                                       [[-0.3, 0.0], [0.2, -0.3]]],
                         ratios=[1.0, 0.5], name="Ex1 + a second delay")
    out = {}
    for lift in (False, True):
        b = certify_max_delay(system, method="jensen", h_max=6.0, rtol=1e-3, lift=lift,
                              progress=False)
        assert b.certificate is not None and b.certificate.verify(mode="fast").ok
        out[lift] = b
    old, new = out[False], out[True]
    assert new.value >= old.value * (1 - 2e-3)
    solves = [s for s in new.steps if s["status"] != "lifted"]
    assert len(solves) <= len([s for s in old.steps])
    assert any(s["status"] == "lifted" and s["verdict"] for s in new.steps)
    assert new.certificate.problem["search"]["search"] == "lift"
    assert np.isclose(new.value, max(s["h"] for s in new.steps if s["verdict"]))
