"""Gains, closed loops (3.8)/(3.9)/(3.20), margins and exact limits (thesis ch. 3)."""

import math

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.corp.stabilize import spectral_abscissa
from lmicoop.errors import AssumptionError, DimensionError, InputValueError
from lmicoop.robust.design import design_robust_corp
from lmicoop.robust.internal_model import internal_model
from lmicoop.robust.radius import stability_limit_along
from lmicoop.robust.residual import robust_closed_loop
from lmicoop.robust.thesis import ch3_thesis_gains, ch3_uncertainty
from lmicoop.robust.uncertainty import Uncertainty


def test_thesis_gains_make_Anc_hurwitz(prob3):
    im = internal_model(prob3.S)
    g = ch3_thesis_gains("state")
    Anc = robust_closed_loop(prob3.agent(1), g, im, "state")
    ev = np.linalg.eigvals(Anc)
    assert np.max(ev.real) < 0
    # slow: the dominant pair is -0.0267 +- 0.9675j
    assert spectral_abscissa(Anc) == pytest.approx(-0.026699335871718653, rel=1e-9)


def test_thesis_state_design_certified(thesis_state):
    d = thesis_state
    assert d.verification.ok
    names = [c.name for c in d.certificate.claims]
    for i in range(1, 5):
        assert f"Anc_{i}_hurwitz" in names and f"perturbed_{i}_hurwitz" in names
        assert d.verification[f"perturbed_{i}_hurwitz"].holds
    assert all(r.given_hurwitz for r in d.robustness)
    assert "internal_model" in names and d.verification["internal_model"].holds


def test_designed_gains_make_Anc_hurwitz(designed_state, designed_output):
    for d in (designed_state, designed_output):
        im = d.internal_model
        for ag, g in zip(d.problem.agents, d.gains):
            # the LMI imposes decay 0.5 on A_nc (3.8)
            assert spectral_abscissa(robust_closed_loop(ag, g, im, "state")) <= -0.5 + 1e-6
        assert d.verification.ok
    for ag, g in zip(designed_output.problem.agents, designed_output.gains):
        assert spectral_abscissa(ag.A + g["J"] @ ag.C) <= -2.0 + 1e-6


def test_perturbed_327_loops(thesis_output, designed_output):
    # thesis gains: every (3.27) loop is Hurwitz, and certified so
    assert all(r.given_hurwitz for r in thesis_output.robustness)
    assert all(thesis_output.verification[f"perturbed_{i}_hurwitz"].holds for i in range(1, 5))
    # designed output-feedback gains: (3.27) destabilizes agents 3 and 4 -- reported, no claim
    bad = [r.agent for r in designed_output.robustness if r.given_hurwitz is False]
    assert bad == [3, 4]
    names = [c.name for c in designed_output.certificate.claims]
    assert "perturbed_3_hurwitz" not in names and "perturbed_1_hurwitz" in names
    meta = designed_output.certificate.problem["robustness"]
    assert [m["given_destabilizes"] for m in meta] == [False, False, True, True]
    # consistent with the exact limit along (3.27): below 1 for agents 3, 4
    assert [r.eps_exact < 1 for r in designed_output.robustness] == [False, False, True, True]


def _check_limit(d):
    for r in d.robustness:
        assert r.eps_certified is not None
        assert r.eps_certified <= r.eps_exact
        for lim in r.vertex_limits:
            if lim.found:
                A0 = robust_closed_loop(d.problem.agent(r.agent), d.gains[r.agent - 1],
                                        d.internal_model, d.feedback)
                A1 = [ray for ray in r.rays if np.any(ray)][0]
                assert spectral_abscissa(A0 + lim.t_star * (1 - 1e-7) * A1) < 0
                assert spectral_abscissa(A0 + lim.t_star * (1 + 1e-7) * A1) > 0


def test_margin_certified_and_exact_limit_larger(thesis_output, thesis_state_sym,
                                                  thesis_state):
    for d in (thesis_output, thesis_state_sym, thesis_state):
        _check_limit(d)
        assert d.eps_certified <= d.eps_exact
    # pinned numbers (docs/robust.md): output feedback, (3.27), theta in [0, 1]
    ex = [r.eps_exact for r in thesis_output.robustness]
    assert math.isinf(ex[0])  # no crossing up to the search bound 10 (exact 13.985)
    np.testing.assert_allclose(ex[1:], [13.98540981723 / k for k in (2, 3, 4)], rtol=1e-8)
    ce = [r.eps_certified for r in thesis_output.robustness]
    assert ce[0] == 10.0
    np.testing.assert_allclose(ce[1:], [0.7304 * e for e in ex[1:]], rtol=3e-3)
    # the crossing is a complex pair at omega = 7.741
    assert thesis_output.robustness[3].vertex_limits[0].omega == pytest.approx(7.741, abs=1e-3)
    # state feedback: no loss of stability along +(3.27) up to 10; along -(3.27) at 3.9027/i
    assert all(math.isinf(r.eps_exact) for r in thesis_state.robustness)
    ex = [r.eps_exact for r in thesis_state_sym.robustness]
    np.testing.assert_allclose(ex, [3.90269804710 / k for k in range(1, 5)], rtol=1e-8)
    ce = [r.eps_certified for r in thesis_state_sym.robustness]
    assert all(0.99 * e <= c <= e for c, e in zip(ce, ex))


def test_box_uncertainty_certified_region_is_stable(prob3):
    u = Uncertainty.boxes(prob3, [(k, m, 1, c, -0.5, 0.5) for k in (1, 2)
                                  for m, c in (("A", 0), ("A", 1), ("B", 0))])
    d = design_robust_corp(prob3, "output", u, gains=ch3_thesis_gains("output"),
                           eps_range=(0.0, 4.0))
    assert d.verification.ok
    r = d.robustness[0]
    assert len(r.vertices) == 8 and not r.exact
    assert 0 < r.eps_certified <= r.eps_exact
    assert math.isinf(d.robustness[2].eps_certified)  # agents 3, 4 unperturbed
    rng = np.random.default_rng(1)
    ag, g = prob3.agent(1), d.gains[0]
    for _ in range(200):
        th = dict(enumerate(rng.uniform(-0.5, 0.5, size=6)))
        th = {k: v for k, v in th.items() if k in u.relevant(1, ("A", "B", "C"))}
        dl = u.realize(1, th, r.eps_certified)
        assert spectral_abscissa(robust_closed_loop(ag, g, d.internal_model, "output", dl)) < 0


def test_stability_limit_along_known_crossings():
    A0 = np.array([[-1.0, -2.0], [2.0, -1.0]])
    lim = stability_limit_along(A0, np.eye(2), t_max=3.0)
    assert lim.t_star == pytest.approx(1.0, abs=1e-12)
    assert lim.omega == pytest.approx(2.0, abs=1e-9) and lim.speed == pytest.approx(1.0)
    lim = stability_limit_along(np.diag([-1.0, -3.0]), np.diag([0.5, 0.0]), t_max=10.0)
    assert lim.t_star == pytest.approx(2.0, abs=1e-12) and lim.omega == pytest.approx(0.0)
    assert not stability_limit_along(-np.eye(2), -np.eye(2), t_max=5.0).found


def test_unstable_exosystem_rejected(prob3):
    S = prob3.S + 0.1 * np.eye(4)
    bad = lc.CORP(lc.Exosystem(S), prob3.agents, prob3.graph)
    with pytest.raises(AssumptionError, match="Assumption 2.3.1"):
        design_robust_corp(bad, "state", gains=ch3_thesis_gains("state"))


def test_unstabilizable_augmented_pair_rejected(prob3):
    # D = 1 puts transmission zeros of 1/s^2 + 1 = (s^2 + 1)/s^2 at +-j, a mode of T1
    agents = [lc.Agent(A=a.A, B=a.B, C=a.C, D=[[1.0]], E=a.E, F=a.F, Cw=a.Cw)
              for a in prob3.agents]
    bad = lc.CORP(prob3.leader, agents, prob3.graph)
    with pytest.raises(AssumptionError, match=r"\(3.7\).*augmented pair") as exc:
        design_robust_corp(bad, "state")
    assert "0+1j" in str(exc.value) or "1j" in str(exc.value)
    rep = exc.value.report
    assert not rep["augmented pair stabilizable"].ok


def test_output_feedback_needs_detectable_C(prob3):
    agents = [lc.Agent(A=a.A, B=a.B, C=[[0.0, 1.0]], D=0, E=a.E, F=a.F, Cw=a.Cw)
              for a in prob3.agents]
    bad = lc.CORP(prob3.leader, agents, prob3.graph)
    with pytest.raises(AssumptionError, match="3.5.1|3.7"):
        design_robust_corp(bad, "output")


def test_options_and_gain_shapes_rejected(prob3):
    with pytest.raises(InputValueError, match="unknown option"):
        design_robust_corp(prob3, "state", decay_rate=1.0)
    with pytest.raises(InputValueError, match="negative"):
        design_robust_corp(prob3, "state", ch3_uncertainty(prob3), eps_range=(-1.0, 2.0))
    with pytest.raises(InputValueError, match="lo < hi"):
        design_robust_corp(prob3, "state", ch3_uncertainty(prob3), eps_range=(2.0, 1.0))
    with pytest.raises(InputValueError, match="together"):
        design_robust_corp(prob3, "state", gains={"K1": [[-40, -13]]})
    with pytest.raises(DimensionError, match="K2 of agent 1 must be 1x4"):
        design_robust_corp(prob3, "state", gains={"K1": [[-40, -13]], "K2": [[1, 2, 3]]})
    with pytest.raises(InputValueError, match="feedback"):
        design_robust_corp(prob3, "dynamic")
    with pytest.raises(InputValueError, match="Uncertainty"):
        design_robust_corp(prob3, "state", uncertainty={"A": 1})


def test_result_protocol(thesis_state):
    import json

    assert thesis_state.verify("fast").ok
    text = thesis_state.summary()
    assert "certified eps" in text and "thesis" in text
    d = thesis_state.to_dict()
    json.dumps(d)
    assert d["certificate"]["kind"] == thesis_state.certificate.kind
    assert len(d["gains"]) == thesis_state.problem.N
