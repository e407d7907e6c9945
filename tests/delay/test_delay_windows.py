"""Every stability window certified, and method="auto" by estimated cost (issue 13 items 4, 3).

Examples from PIETOOLS's DDE library (``PIETOOLS_examples/examples_DDE_library_PIETOOLS.m``,
CyberneticSCL/PIETOOLS; Peet et al.), with the answers published there:

* Example B (Gu, Kharitonov & Chen 2003, p. 193): ``x' = [[0,1],[-2,.1]] x + [[0,0],[1,0]]
  x(t - tau)``, stable for ``tau in (0.100174, 1.71785)``;
* Example D: ``x' = [[0,1],[-1,.1]] x + [[0,0],[-1,0]] x(t - tau/2) + [[0,0],[1,0]] x(t - tau)``,
  ``tauN_max = 1.3722`` (window (0.2025, 1.3723), issue 13);
* Example E: ``A0 = A - B K C``, ``A1 = B K C`` (4 states), windows ``[0, 1.4247)`` and
  ``(2.6722, 3.9405)`` (PIETOOLS: "tauNmax in [3.9, 3.95]");
* the spring-mass network, n = 3 (6 states, delays h, 2h, 3h).

The exact windows are recomputed here by :func:`stability_windows` and must agree with the
published ends; the certified ends are compared with those exact ends.
"""

from __future__ import annotations

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.delay import DelaySystem, certify_max_delay, stability_windows
from lmicoop.delay.benchmarks import (
    PUBLISHED,
    example_A,
    example_B,
    example_D,
    example_E,
    page_192,
    spring_network,
)
from lmicoop.delay.cost import choose_spec, estimate_cost
from lmicoop.delay.windows import certify_windows
from lmicoop.errors import AssumptionError

ex_A, ex_B, ex_D, ex_E, spring = example_A, example_B, example_D, example_E, spring_network


@pytest.mark.parametrize("system", [ex_A(), ex_B(), ex_D(), ex_E(), page_192()],
                         ids=lambda s: s.name)
def test_exact_windows_agree_with_the_published_ones(system):
    published = PUBLISHED[system.name]
    wins = stability_windows(system, max(5.0, 1.01 * published[-1][1]))
    assert len(wins) >= len(published)
    for (a, b), (pa, pb) in zip(wins, published):
        assert a == pytest.approx(pa, abs=2e-4) and b == pytest.approx(pb, abs=2e-4)


@pytest.mark.parametrize("system", [ex_B(), ex_D()], ids=["B", "D"])
def test_window_away_from_zero_certified_without_h_lo(system):
    (a, b), = stability_windows(system, 5.0)
    res = certify_windows(system)
    assert res.count == 1
    w = res.windows[0]
    assert w.ratio >= 0.99                        # target: >= 0.99 x the exact end
    assert a < w.h_lower < a + 0.01 * (b - a)     # the lower end too
    for bound in (w.upper, w.lower):
        assert bound.verify("fast").ok
        assert bound.info["window"] == [a, b]
    assert "window" in res.summary()


def test_each_window_certified_as_an_interval():
    """Every constant h of the backed-off window, not only its two ends (issue 14)."""
    (a, b), = stability_windows(ex_B(), 5.0)
    res = certify_windows(ex_B(), intervals=True, lower=False)
    iv = res.windows[0].interval
    d = 1e-4 * (b - a)
    assert iv.h_lo == pytest.approx(a + d) and iv.h_hi == pytest.approx(b - d)
    assert iv.certificate.kind == "delay-interval-stability" and iv.verify("exact").ok
    assert iv.certificate in res.certificates
    assert "every constant h in" in res.summary()


def test_interval_only_where_the_lk_end_falls_short(monkeypatch):
    """intervals="auto" (default): an interval certificate where the LK end point misses the
    target, none when switched off; an LK program refused (memory guard) is not fatal."""
    from lmicoop.delay import solve as SV

    short = certify_windows(ex_B(), lower=False, target=0.999999, time_budget=1e-6)
    w = short.windows[0]
    assert w.ratio is None or w.ratio < 0.999999
    assert w.interval is not None and w.interval.verify("fast").ok
    off = certify_windows(ex_B(), lower=False, target=0.999999, time_budget=1e-6,
                          intervals=False)
    assert off.windows[0].interval is None
    monkeypatch.setattr(SV, "MEMORY_LIMIT", 1.0)  # every LK solve refused
    refused = certify_windows(ex_B(), lower=False)
    w = refused.windows[0]
    assert w.upper is None and any("refused" in n for n in w.notes)
    assert w.interval is not None and w.interval.verify("fast").ok
    with pytest.raises(lc.SolverError, match="refused"):
        certify_windows(ex_B(), lower=False, intervals=False)
    with pytest.raises(lc.InputValueError, match="intervals must be True, False or 'auto'"):
        certify_windows(ex_B(), intervals="yes")


def test_delay_free_unstable_system_is_no_longer_refused():
    s = ex_D()
    assert np.max(np.linalg.eigvals(s.delay_free_matrix()).real) > 0
    b = certify_max_delay(s)
    assert b.certified and 0.99 * 1.37229 <= b.value < 1.37230
    assert b.info["windows"][0][0] == pytest.approx(0.202452, abs=1e-5)
    assert b.certificate.verify(mode="fast").ok
    with pytest.raises(AssumptionError, match="include tau = 0"):
        certify_max_delay(s, variation="fast")


@pytest.mark.slow
def test_example_E_both_windows():
    res = certify_windows(ex_E())
    assert res.count == 2
    assert all(w.ratio >= 0.99 for w in res.windows), res.summary()
    assert res.windows[1].h_upper >= 3.9            # PIETOOLS certifies up to 3.9


@pytest.mark.slow
def test_spring_network_window():
    res = certify_windows(spring(3))
    assert res.count == 1 and res.windows[0].ratio >= 0.99, res.summary()


# ---------------------------------------------------------------- method="auto" by cost
def test_auto_on_the_thesis_heterogeneous_fast_observer_avoids_wirtinger(thesis):
    s = thesis.observer_error(0.06)            # 4 delay functions, two parts of 6 states
    spec, info = choose_spec(s, "fast", None)
    assert spec["method"] == "jensen" and info["chosen"] == "jensen + RCC"
    est = {c["method"]: c for c in info["candidates"]}
    assert est["wirtinger + RCC"]["search_s"] > 100 * est["jensen + RCC"]["search_s"]
    assert est["wirtinger + RCC"]["lmis"] > 16      # 2^4 vertex LMIs and the others
    spec, info = choose_spec(s, "constant", None)
    assert spec["method"] == "bessel-legendre" and spec["order"] == 2


def test_auto_respects_the_memory_budget():
    rng = np.random.default_rng(0)
    dense = DelaySystem(rng.standard_normal((12, 12)) - 4 * np.eye(12),
                        [0.3 * rng.standard_normal((12, 12)) for _ in range(5)],
                        ratios=[0.2, 0.4, 0.6, 0.8, 1.0])
    bl2 = estimate_cost(dense, {"variation": "constant", "rate": None,
                                "method": "bessel-legendre", "order": 2})
    assert bl2["largest_lmi"] == 12 * (1 + 5 + 10) and bl2["memory_bytes"] > 2e9
    spec, info = choose_spec(dense, "constant", None, time_budget=1e9)
    assert spec["method"] != "bessel-legendre"      # would not fit in 2 GB
    assert "fits the budget" in info["reason"]


def test_auto_choice_reported_in_info_certificate_and_progress(ex1, capsys):
    from lmicoop import progress

    progress.set_quiet(False)          # the suite runs with LMICOOP_QUIET=1
    try:
        b = certify_max_delay(ex1, progress=True)
    finally:
        progress.set_quiet(None)
    assert b.info["method_choice"]["chosen"] == "bessel-legendre N=2"
    assert b.certificate.problem["info"]["method_choice"]["chosen"] == "bessel-legendre N=2"
    err = capsys.readouterr().err
    assert "method auto -> bessel-legendre N=2" in err
    assert err.count("step h = ") == len(b.steps) and " s]" in err
    quiet = certify_max_delay(ex1, method="jensen", h_max=5.0)   # LMICOOP_QUIET=1
    assert quiet.info == {} and capsys.readouterr().err == ""
