"""The whole CORP designed for a delay range (issue 14): observer, K1 by LMI, K2, envelope."""

from __future__ import annotations

import json

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.corp.regulator import solve_regulator
from lmicoop.delay import spectral_abscissa
from lmicoop.delay.corp_design import agent_decay_gain, design_corp_for_delay
from lmicoop.delay.corp_envelope import decay_envelope
from lmicoop.delay.network import DelayNetwork
from lmicoop.model import CORP, Agent, Digraph, Exosystem

S_TOY = np.array([[0.0, 1.0], [-1.0, 0.0]])


def toy_network(variation="constant", rate=None):
    """Two double integrators tracking w_1 of a harmonic leader; leader -> 1 -> 2."""
    kw = dict(A=[[0.0, 1.0], [0.0, 0.0]], B=[[0.0], [1.0]], C=[[1.0, 0.0]], D=0,
              E=np.zeros((2, 2)), F=[[-1.0, 0.0]])
    agents = [Agent(Cw=[[1.0, 0.0]], name="a1", **kw), Agent(Cw=[[1.0, 0.0]], name="a2", **kw)]
    corp = CORP(Exosystem(S_TOY), agents, Digraph.from_edges(2, [(0, 1), (1, 2)]), name="toy")
    G = [np.array([[1.0], [0.0]]), np.zeros((2, 1))]
    return DelayNetwork(corp, G, 0.5, 1.0, variation=variation, rate=rate, name="toy")


@pytest.fixture(scope="module")
def toy_design():
    return design_corp_for_delay(toy_network(), (0.0, 0.5), mu=1.0, thetas=(0.0, 0.25))


def test_agent_gain_reaches_the_rate_and_refuses_an_uncontrollable_slow_mode():
    A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    K1, info = agent_decay_gain(A, B, 0.7)
    assert np.max(np.linalg.eigvals(A + B @ K1).real) < -0.7
    assert np.linalg.norm(K1, 2) <= info["norm_bound"] * (1 + 1e-6)
    # a larger rate needs a larger gain (the norm is minimised)
    K1b, _ = agent_decay_gain(A, B, 2.0)
    assert np.linalg.norm(K1b, 2) > np.linalg.norm(K1, 2)
    with pytest.raises(lc.InfeasibleError, match="decay rate"):
        agent_decay_gain([[-0.5, 0.0], [0.0, 0.0]], [[0.0], [1.0]], 1.0)  # mode -0.5 fixed


def test_agent_gain_of_a_badly_scaled_pair_falls_back_to_the_shifted_lqr():
    """A controllable triple integrator with states in units 1e4 apart: the LMI (Q >= I) is
    reported infeasible at a reachable rate; the balanced LQR design reaches it and says so."""
    s = 1e4
    A = np.array([[0.0, s, 0.0], [0.0, 0.0, s], [0.0, 0.0, 0.0]])
    B = np.array([[0.0], [0.0], [1.0 / s]])
    K1, info = agent_decay_gain(A, B, 1.0)
    assert info["method"].startswith("lqr") and info["norm_bound"] is None
    assert np.max(np.linalg.eigvals(A + B @ K1).real) < -1.0
    K1, info = agent_decay_gain(A / s, B * s, 1.0)  # the same pair, well scaled: the LMI
    assert info["method"] == "lmi"


def test_toy_design_rates_gains_and_certificate(toy_design):
    d = toy_design
    net = d.network
    # observer: the certified rate is below the exact one (spectral method, independent)
    sysd = d.observer.system
    exact = min(-spectral_abscissa(sysd, h) for h in np.linspace(0.0, 0.5, 11)[1:])
    assert d.observer_rate is not None and 0 < d.observer_rate <= exact
    assert d.interval is not None and d.interval.decay == d.observer_rate
    for h, a in d.point_rates:
        assert a is not None and a <= -spectral_abscissa(sysd, h)
    # agents: A + B K1 has the rate max(agent_factor x observer rate, |lambda(S)| = 1),
    # checked by eigenvalues
    assert d.agent_rate == pytest.approx(max(2.0 * d.observer_rate, 1.0))
    assert d.rate == d.observer_rate
    for ag, K1, K2 in zip(net.problem.agents, d.gains["K1"], d.gains["K2"]):
        assert np.max(np.linalg.eigvals(ag.A + ag.B @ K1).real) < -d.agent_rate
        rs = solve_regulator(ag, net.problem.S)
        assert np.allclose(K2, rs.U - K1 @ rs.X)
    cert = d.certificate
    assert cert.kind == "corp-delay-design"
    names = [c.name for c in cert.claims]
    assert "obs_interval_stable" in names and "K1_1_decay" in names and "regulator_2" in names
    assert sum(n.endswith("_envelope") for n in names) == len(d.envelopes) == 3
    assert d.verify("fast").ok
    assert "K1 (agent 1)" in d.summary()


def test_envelope_constant_holds_in_simulation(toy_design):
    d = toy_design
    for env in d.envelopes:
        assert env.kappa >= 1.0  # |x(0)| <= kappa |phi| forces kappa >= 1
        assert env.kappa == pytest.approx(np.sqrt((env.a + env.b * env.alpha**2) / env.c))
    chk = d.check_envelope(dt=0.02)
    assert chk.n_runs == 3 and chk.inside
    assert 0 < chk.worst_ratio <= 1.0
    for r in chk.runs:  # converged: error and regulated outputs small at the end
        assert r["final_error"] < 0.05 * r["initial_error"]
        assert r["final_tracking"] < 0.05
    # the envelope is decided by the verifier: the lower bound c raised too far fails
    cert = d.certificate.to_dict()
    env = next(c for c in cert["claims"] if c["name"] == "pt1_envelope")
    con = env["constraints"][0]
    assert con["name"] == "positivity_lower"
    con["expr"]["args"][1]["factor"] = str(1e6)
    bad = lc.Certificate.from_dict(json.loads(json.dumps(_rehash(cert))))
    assert not bad.verify(mode="fast").ok


def _rehash(d):
    d["sha256"] = canonical_hash(d)
    return d


def test_tampered_agent_rate_or_gain_fails(toy_design):
    from lmicoop.verification.exact_matrix import encode_matrix

    d = toy_design.certificate.to_dict()
    d["matrices"]["alpha_agents"] = encode_matrix(np.array([[50.0]]))
    assert not lc.Certificate.from_dict(_rehash(d)).verify(mode="fast").ok
    d = toy_design.certificate.to_dict()
    d["matrices"]["K1_1"] = encode_matrix(np.array([[0.5, 0.0]]))  # A + B K1 unstable
    rep = lc.Certificate.from_dict(_rehash(d)).verify(mode="fast")
    assert not rep.ok and "K1_1_decay" in rep.failed


def test_decay_envelope_rejects_other_kinds(toy_design):
    with pytest.raises(lc.InputValueError, match="delay-decay"):
        decay_envelope(toy_design.certificate)


@pytest.mark.parametrize("variation,rate", [("fast", None), ("rate", 0.3)])
def test_time_varying_toy_has_a_certified_rate_and_stays_in_its_envelope(variation, rate):
    """Time-varying delays: stability up to ``certified_h`` and a decay rate with an envelope
    for every delay function of the range (weighted Jensen), simulated with switching /
    sinusoidal delays and with constant delays inside it."""
    d = design_corp_for_delay(toy_network(variation, rate), (0.0, 0.3), mu=1.0, thetas=(0.0,),
                              method="jensen", rtol=2e-2)
    assert d.certified_h is not None and d.certified_h > 0.3 and d.covers_range
    assert d.observer_rate is not None and d.rate == min(d.observer_rate, d.agent_rate)
    (env,) = d.envelopes
    assert env.variation == variation and env.h == pytest.approx(0.3)
    # never above the exact rate at a constant delay of the range
    sysc = d.observer.system
    assert d.observer_rate < -spectral_abscissa(sysc, 0.3)
    names = {c.name for c in d.certificate.claims}
    assert "pt1_envelope" in names and any(n.startswith("obs_") for n in names)
    assert d.verify("fast").ok and d.verify("exact").ok
    chk = d.check_envelope(dt=0.02, t_final=40.0)
    kinds = [r["delays"].split()[0] for r in chk.runs]
    assert kinds == ["constant", "switching" if variation == "fast" else "sinusoidal"]
    assert chk.inside and all(r["worst_ratio"] is not None for r in chk.runs)
    for r in chk.runs:
        assert r["final_error"] < 0.1 * r["initial_error"]
    # the design without the decay step: stability only, no envelope
    d0 = design_corp_for_delay(toy_network(variation, rate), (0.0, 0.3), mu=1.0,
                               thetas=(0.0,), method="jensen", rtol=2e-2, varying_decay=False)
    assert d0.observer_rate is None and not d0.envelopes


def test_bad_input_is_one_line():
    with pytest.raises(lc.InputValueError, match="DelayNetwork"):
        design_corp_for_delay("net", (0.0, 1.0))
    with pytest.raises(lc.InputValueError, match="unknown option"):
        design_corp_for_delay(toy_network(), (0.0, 0.5), speed=3)
    with pytest.raises(lc.InputValueError, match="network's"):
        design_corp_for_delay(toy_network(), (0.0, 0.5), variation="fast")
    with pytest.raises(lc.InputValueError, match="agent_factor"):
        design_corp_for_delay(toy_network(), (0.0, 0.5), agent_factor=0.5)


def _ch7(lo, hi):
    ex = lc.delay.thesis_example_ch7()
    net = DelayNetwork(ex.corp, ex.gains, 0.06, 1.0, name="ch7")
    return design_corp_for_delay(net, (lo, hi), mu=0.06,
                                 thesis={"mu": 0.06, "K1_first": [[-8, -4]]})


@pytest.mark.slow
@pytest.mark.parametrize("lo, hi", [(0.0, 0.85), (0.6, 1.6)])
def test_ch7_design_certified_on_the_range_and_inside_the_envelope(lo, hi):
    d = _ch7(lo, hi)
    assert d.interval is not None and d.interval.h_lo == lo and d.interval.h_hi == hi
    assert 0 < d.observer_rate <= d.info["exact_worst_decay"]
    assert d.verify("auto").ok
    chk = d.check_envelope(dt=0.05)
    assert chk.inside and chk.worst_ratio <= 1.0


def test_synthesized_observer_gains_are_compared_and_the_better_design_kept():
    """synthesize_gains=True: G_i by the descriptor LMI, re-certified; the design keeps the
    gains that score better by the objective and says which (toy, constant delays)."""
    d = design_corp_for_delay(toy_network(), (0.0, 0.5), mu=1.0, thetas=(0.0,),
                              synthesize_gains=True)
    rep = d.info["gain_synthesis"]
    assert rep["kept"] in ("given", "synthesized") and rep["synthesis_h"] > 0
    assert rep["certified_h"] is not None and rep["reference_certified_h"] is not None
    if rep["improves"]:
        kept = rep["score_synthesized"] if rep["kept"] == "synthesized" else rep["score_given"]
        assert kept == max(rep["score_given"], rep["score_synthesized"])
    G_used = np.asarray(d.gains["G"][0])
    G_syn = np.asarray(rep["G"][0])
    assert np.allclose(G_used, G_syn) == (rep["kept"] == "synthesized")
    assert d.verify("fast").ok
    net = toy_network()
    from dataclasses import replace

    uneven = replace(net, delays={**net.delays, (2, 1): 0.5 * net.delays[(2, 1)]})
    with pytest.raises(lc.InputValueError, match="equal delays"):
        design_corp_for_delay(uneven, (0.0, 0.5), mu=1.0, thetas=(0.0,),
                              synthesize_gains=True)


def test_constant_range_falls_back_to_a_fast_varying_decay_certificate():
    """Constant delays: when the interval cover fails (here: max_leaves=1), the fast-varying
    decay certificate on [h_min, h_max] gives the rate for every constant delay of the range,
    with an envelope that the simulated constant delays (range ends) stay inside."""
    d = design_corp_for_delay(toy_network(), (0.0, 0.5), mu=1.0, thetas=(0.0,),
                              max_leaves=1)
    assert d.interval is None and all(not t["ok"] for t in d.info["interval_tries"])
    assert d.info["range_decay"]["alpha"] == d.observer_rate and d.covers_range
    env = d.envelopes[-1]
    assert env.variation == "fast" and env.h == pytest.approx(0.5)
    assert d.observer_rate < -spectral_abscissa(d.observer.system, 0.5)
    assert any(c.name.endswith("_envelope") for c in d.certificate.claims)
    assert d.verify("fast").ok
    chk = d.check_envelope(dt=0.02, t_final=30.0)
    assert all(r["worst_ratio"] is not None for r in chk.runs) and chk.inside
    off = design_corp_for_delay(toy_network(), (0.0, 0.5), mu=1.0, thetas=(0.0,),
                                max_leaves=1, varying_decay=False)
    assert off.interval is None and not off.covers_range and off.info["range_decay"] is None
