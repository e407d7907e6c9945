"""Descriptor-method synthesis of the observer gains G_i for a delay range (issue 14)."""

import json

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.delay import observer_error_system, synthesize_observer_gains
from lmicoop.model import CORP, Agent, Digraph, Exosystem

S_TOY = np.array([[0.0, 1.0], [-1.0, 0.0]])


def _toy():
    """Two followers, harmonic leader; agent 1 measures w_1, agent 2 measures nothing."""
    A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    agents = tuple(Agent(A=A, B=B, C=[[1.0, 0.0]], D=0, E=np.zeros((2, 2)), F=[[-1.0, 0.0]],
                         Cw=cw, name=f"agent {i + 1}")
                   for i, cw in enumerate(([[1.0, 0.0]], [[0.0, 0.0]])))
    graph = Digraph.from_edges(2, [(0, 1), (1, 2), (2, 1)])
    corp = CORP(Exosystem(S_TOY), agents, graph, name="toy")
    return corp, (np.array([[1.0], [0.0]]), np.zeros((2, 1)))


@pytest.fixture(scope="module")
def fast():
    corp, G = _toy()
    return corp, G, synthesize_observer_gains(corp, 0.5, (0.0, 3.0), variation="fast",
                                              reference_gains=G, eps=(0.3, 1.0))


def test_synthesised_gains_certify_at_least_the_reference_bound_fast_varying(fast):
    corp, G, r = fast
    assert r.certified_h is not None and r.reference_certified_h is not None
    assert r.certified_h >= r.reference_certified_h
    assert r.improves == (r.certified_h > r.reference_certified_h)
    # the proposal is below the exact constant-delay margin of the designed system
    assert r.synthesis_h < r.exact_margin
    assert r.certified_h < r.exact_margin
    assert r.verify("exact").ok
    assert r.certificate.kind == "delay-max-h"
    # the certificate speaks of the designed gains' error system (7.4)
    want = observer_error_system(corp, r.gains["G"], 0.5)
    assert all(np.array_equal(a, b) for a, b in zip(want.Ad, r.system.Ad))
    assert np.array_equal(r.gains["G"][1], G[1])  # agent 2 measures nothing: kept
    assert not np.allclose(r.gains["G"][0], G[0])
    text = r.summary()
    assert "certified h (designed G)" in text and "delay-max-h" in text
    d = r.to_dict()
    assert d["certified_h"] == r.certified_h and len(d["gains"]["G"]) == 2


def test_a_tampered_gain_certificate_fails(fast, tmp_path):
    _, _, r = fast
    path = r.certificate.save(tmp_path / "g.json")
    assert lc.Certificate.load(path).verify(mode="exact").ok
    data = json.loads(path.read_text())
    data["matrices"]["A1"] = data["matrices"]["A0"]  # the measurement gain removed
    data["sha256"] = canonical_hash(data)  # a consistent edit: only the claims can catch it
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    rep = lc.Certificate.load(bad).verify(mode="exact")
    assert not rep.ok and rep.failed


@pytest.mark.parametrize("variation, rate", [("rate", 0.5), ("constant", None)])
def test_rate_bounded_and_constant_delays(variation, rate):
    corp, G = _toy()
    r = synthesize_observer_gains(corp, 0.5, 3.0, variation=variation, rate=rate,
                                  reference_gains=G, eps=(1.0,), rtol=1e-2)
    assert r.variation == variation and r.h_range == (0.0, 3.0)
    assert r.certified_h >= r.reference_certified_h
    assert r.certified_h < r.exact_margin
    assert r.verify("fast").ok


def test_a_decay_rate_at_constant_delays():
    corp, G = _toy()
    r = synthesize_observer_gains(corp, 0.5, 3.0, variation="constant", decay=0.05,
                                  reference_gains=G, eps=(1.0,), rtol=1e-2)
    assert r.certificate.kind == "delay-decay" and r.bound.alpha == 0.05
    assert r.certified_h >= r.reference_certified_h
    assert r.certified_h <= r.bound.exact_h
    assert r.verify("fast").ok


def test_bad_input_is_refused_with_one_line_errors():
    corp, G = _toy()
    cases = [
        ((G, 0.5, 1.0), {}, "expected an lmicoop CORP"),
        ((corp, 0.0, 1.0), {}, "mu"),
        ((corp, 0.5, (1.0, 0.5)), {}, "h_min < h_max"),
        ((corp, 0.5, (0.0, 1.0, 2.0)), {}, "pair"),
        ((corp, 0.5, 1.0), {"eps": (0.0,)}, "eps must be"),
        ((corp, 0.5, 1.0), {"eps": "x"}, "eps must be"),
        ((corp, 0.5, 1.0), {"variation": "rate", "rate": 1.5}, "0 <= d < 1"),
        ((corp, 0.5, 1.0), {"variation": "slow"}, "variation"),
        ((corp, 0.5, 1.0), {"reference_gains": (G[0],)}, "observer gains"),
        ((corp, 0.5, 1.0), {"gain_bound": -1.0}, "gain_bound"),
        ((corp, 0.5, 1.0), {"decay": 0.1}, "needs variation='constant'"),
        ((corp, 0.5, 1.0), {"method": "bessel"}, "method must be"),
    ]
    for args, kw, msg in cases:
        with pytest.raises((lc.InputValueError, lc.DimensionError), match=msg):
            synthesize_observer_gains(*args, **kw)
    blind = CORP(corp.leader, tuple(Agent(A=a.A, B=a.B, C=a.C, D=a.D, E=a.E, F=a.F,
                                             Cw=np.zeros((1, 2)), name=a.name)
                                       for a in corp.agents), corp.graph, name="blind")
    with pytest.raises(lc.InputValueError, match="no follower measures the leader"):
        synthesize_observer_gains(blind, 0.5, 1.0)


@pytest.mark.slow
def test_ch7_observer_designed_gains_raise_the_certified_fast_varying_bound():
    """Ch. 7 observer, mu = 0.06, four fast-varying delay functions (7.29)ff, Jensen + RCC:
    the designed G_i's certified bound against the thesis G_i's (both computed here)."""
    ex = lc.delay.thesis_example_ch7()
    r = synthesize_observer_gains(ex.corp, 0.06, (0.0, 0.8), delays=ex.delay_groups,
                                  variation="fast", reference_gains=ex.gains, eps=(1.0,),
                                  rtol=1e-2)
    assert r.reference_certified_h is not None and r.certified_h > r.reference_certified_h
    assert r.certified_h < r.exact_margin and r.reference_certified_h < r.reference_exact_margin
    assert r.verify("fast").ok
