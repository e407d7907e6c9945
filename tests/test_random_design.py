"""design_corp on random valid problems nobody tuned (issue 11): it designs, the certificate
verifies from file, and the certified envelope is tight.

Independent quantities: the true decay rate is ``-max Re eig(A_c)`` (numpy) and the peak of
``|e^{A_c t}| e^{alpha t}`` is sampled with scipy's expm; neither uses the design's Lyapunov
matrices.
"""

import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.corp.random_problems import random_corp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from _design_eval import sampled_peak, true_decay  # noqa: E402

SEEDS = range(100, 112)


@pytest.fixture(scope="module")
def designs():
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for seed in SEEDS:
            for fb in ("state", "output"):
                p = random_corp(seed, feedback=fb)
                try:
                    out[(seed, fb)] = lc.design_corp(p, feedback=fb)
                except lc.LmicoopError as exc:  # recorded, judged below
                    out[(seed, fb)] = exc
    return out


def test_every_random_problem_designs_and_verifies(designs):
    failed = {k: f"{type(v).__name__}: {v}" for k, v in designs.items()
              if not isinstance(v, lc.Design)}
    assert not failed, failed
    for d in designs.values():
        assert d.verification.ok


def test_certified_decay_is_close_to_the_true_decay(designs):
    ratios = [d.decay_rate / true_decay(d.closed_loop) for d in designs.values()
              if isinstance(d, lc.Design)]
    assert min(ratios) >= 0.8 and np.median(ratios) >= 0.9, ratios
    assert max(ratios) < 1.0


def test_kappa_is_close_to_the_sampled_peak(designs):
    rel = []
    for d in designs.values():
        if isinstance(d, lc.Design):
            peak = sampled_peak(d.closed_loop, d.decay_rate)
            assert d.kappa >= peak * (1 - 1e-6)  # the envelope is true where sampled
            rel.append(d.kappa / peak)
    assert np.median(rel) <= 10, sorted(rel)


def test_random_certificate_round_trip_from_file(designs, tmp_path):
    d = designs[(SEEDS[0], "output")]
    path = d.certificate.save(tmp_path / "r.json")
    back = lc.Certificate.load(path)
    assert back.verify(mode="exact").ok and back.verify(mode="fast").ok
    data = json.loads(path.read_text())
    assert data["kind"] == "corp-static-output"


def test_jordan_leader_designs_by_searching_mu():
    """A ramp leader (Jordan block) has no P with P S + S^T P <= 0, so Lemma 2.4.3 cannot
    hold; the high-gain family with mu searched designs anyway and the certificate proves
    the closed loop."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = random_corp(7, jordan=True, q=4)
        d = lc.design_corp(p)
    assert d.verification.ok and d.info["observer"]["family"] == "high-gain"
    assert d.decay_rate / true_decay(d.closed_loop) > 0.9


@pytest.mark.parametrize("big", [1e8, 1e10])
def test_badly_scaled_double_integrators_get_the_right_verdict(big):
    p = random_corp(1, N=3)
    A = np.array([[0, big], [0, 0.0]])
    agents = [lc.Agent(A=A, B=[[0], [1.0]], C=[[1.0, 0]], D=0, E=np.ones((2, p.q)),
                       F=np.ones((1, p.q)), Cw=a.Cw) for a in p.agents]
    prob = lc.CORP(p.leader, agents, p.graph)
    rep = lc.check(prob)
    assert rep.ok and all(it.decided for it in rep.items), str(rep)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = lc.design_corp(prob)
    assert d.verification.ok


def test_uncontrollable_unstable_mode_is_still_refused():
    p = random_corp(1, N=3)
    A = np.array([[1.0, 0], [0, -1.0]])
    agents = [lc.Agent(A=A, B=[[0], [1.0]], C=[[0, 1.0]], D=0, E=np.ones((2, p.q)),
                       F=np.ones((1, p.q)), Cw=a.Cw) for a in p.agents]
    rep = lc.check(lc.CORP(p.leader, agents, p.graph))
    assert not rep["(A_i, B_i) stabilizable"].ok


def test_huge_leader_frequency_gives_no_warning_and_a_verdict():
    S = np.array([[0.0, -1e308], [1e308, 0.0]])
    ag = lc.Agent(A=[[0.0, 1.0], [-1.0, -1.0]], B=[[0], [1.0]], C=[[1.0, 0]], D=0,
                  E=np.zeros((2, 2)), F=[[1.0, 0.0]], Cw=[[1.0, 0.0]])
    prob = lc.CORP(lc.Exosystem(S), [ag], lc.Digraph.from_edges(1, [(0, 1, 1.0)]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rep = lc.check(prob)
    assert rep["exosystem spectrum on the imaginary axis"].ok
    # a strictly proper agent has no transmission zero at +-1e308 j
    assert rep["regulator equations solvable"].ok or not rep["regulator equations solvable"].decided


def test_tampered_P_R_fails_R_hurwitz(designs, tmp_path):
    """``P_R`` (R's own Lyapunov matrix when Lemma 2.4.3's P only gives a semidefinite
    decrease) is checked like any evidence: a sign flip makes ``R_hurwitz`` fail."""
    with_pr = [d for d in designs.values()
               if isinstance(d, lc.Design) and "P_R" in d.certificate.matrices]
    assert with_pr, "no random design used P_R"
    path = with_pr[0].certificate.save(tmp_path / "pr.json")
    data = json.loads(path.read_text())
    x = float.fromhex(data["matrices"]["P_R"]["data"][0])
    data["matrices"]["P_R"]["data"][0] = (-abs(x) - 1.0).hex()
    path.write_text(json.dumps(data))
    rep = lc.Certificate.load(path).verify()
    assert not rep.ok and "R_hurwitz" in rep.failed
