"""End-to-end ch. 2: designs verify, the thesis's own certificate is reported honestly."""

import json

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.corp.stabilize import spectral_abscissa


@pytest.mark.parametrize("fixture", ["ch2_state_design", "ch2_output_design"])
def test_designed_closed_loop_is_hurwitz_and_certified(fixture, request):
    d = request.getfixturevalue(fixture)
    assert spectral_abscissa(d.closed_loop) < 0
    assert d.verification.ok, d.verification.summary()
    assert d.decay_rate > 0 and d.kappa >= 1
    assert d.certificate.verify(mode="fast").ok
    for g, ag in zip(d.gains, d.problem.agents):
        assert spectral_abscissa(ag.A + ag.B @ g["K1"]) < 0
        if d.feedback == "output":
            assert spectral_abscissa(ag.A + g["H"] @ ag.Cx) < 0
    names = {c.name for c in d.certificate.claims}
    assert {"closed_loop_hurwitz", "R_hurwitz", "regulator_1", "K1_1_stabilizes"} <= names
    if d.feedback == "output":
        assert "H_4_stabilizes" in names


def test_thesis_gains_certificate_reports_what_holds(ch2):
    tg = lc.examples.ch2_thesis_gains()
    d = lc.design_corp(ch2, feedback="state", gains={k: tg[k] for k in ("K1", "G", "P")})
    v = d.verification
    # what the thesis's gains really achieve: the closed loop is Hurwitz, R (corrected) too
    assert v["closed_loop_hurwitz"].holds and v["R_hurwitz"].holds
    for i in range(1, 5):
        np.testing.assert_allclose(d.gains[i - 1]["K2"], [[-5, -7, -9, -4]], atol=1e-10)
        assert v[f"regulator_{i}"].holds
    # ...but with P = 1.5 I the non-strict inequality of Lemma 2.4.3 fails for agent 1
    assert v["lemma_2_4_3_agent_1"].status == "fails"
    assert v["lemma_2_4_3_agent_2"].status == "holds"   # -3 diag(0,0,1,1) <= 0, exactly
    assert v["lemma_2_4_3_agent_3"].status == "holds"   # P S + S^T P = 0, exactly
    assert v.ok  # the failing claims are informative: the proof of convergence is closed_loop


def test_thesis_output_feedback_gains(ch2):
    tg = lc.examples.ch2_thesis_gains()
    d = lc.design_corp(ch2, feedback="output", gains={k: tg[k] for k in ("K1", "G", "P", "H")})
    assert d.verification.ok
    assert spectral_abscissa(d.closed_loop) < 0


def test_certificate_round_trip(tmp_path, ch2_state_design):
    p = ch2_state_design.certificate.save(tmp_path / "c.json")
    c = lc.Certificate.load(p)
    assert c.hash_ok and c.to_dict() == ch2_state_design.certificate.to_dict()
    assert c.verify(mode="exact").ok


def _edit(path, fn):
    d = json.loads(path.read_text())
    fn(d)
    path.write_text(json.dumps(d))


@pytest.mark.parametrize("matrix, claim", [
    ("K1_2", "regulator_2"),
    ("K2_3", "regulator_3"),
    ("Xc", "closed_loop_hurwitz"),
])
def test_changed_entry_fails_named_claim(tmp_path, ch2_state_design, matrix, claim):
    p = ch2_state_design.certificate.save(tmp_path / "c.json")

    def bump(d):
        # a Lyapunov matrix is one proof among many, so a small change may still prove the
        # claim; a sign flip of its first entry never does (Xc > gamma I fails)
        x = float.fromhex(d["matrices"][matrix]["data"][0])
        d["matrices"][matrix]["data"][0] = repr(-abs(x) - 1.0 if matrix == "Xc" else x + 0.5)
    _edit(p, bump)
    rep = lc.Certificate.load(p).verify()
    assert not rep.ok and claim in rep.failed and rep.exit_code == 1


def test_user_supplied_bad_G_shape_mentions_transpose(ch2):
    G = [np.array([[1, 0, 1, 0], [0, 1, 0, 0]]), np.array([[0, 0, 1, 0], [0, 0, 0, 1]]), None,
         None]
    with pytest.raises(lc.DimensionError, match="transposed"):
        lc.design_corp(ch2, gains={"G": G})


def test_bad_options_rejected(ch2):
    with pytest.raises(lc.InputValueError, match="unknown option"):
        lc.design_corp(ch2, muu=2.0)
    with pytest.raises(lc.InputValueError, match="feedback"):
        lc.design_corp(ch2, feedback="magic")
    with pytest.raises(lc.InputValueError, match="mu must be > 0"):
        lc.design_corp(ch2, mu=-1.0)


def test_assumption_failure_raises_with_reason():
    from corp_data import S_CH2, ch2_agents

    g = lc.Digraph.from_edges(4, [(0, 1), (2, 1), (0, 2), (3, 2), (1, 3)])
    with pytest.raises(lc.AssumptionError, match=r"cannot reach agent\(s\) \[4\]"):
        lc.design_corp(lc.CORP(lc.Exosystem(S_CH2), ch2_agents(), g))


def test_infeasible_observer_sdp_is_reported():
    from corp_data import CW1, S_CH2, make_agent

    agents = [make_agent(CW1), make_agent(None), make_agent(None), make_agent(None)]
    g = lc.Digraph.from_edges(4, [(0, 1), (2, 1), (3, 2), (1, 3), (3, 4)])
    prob = lc.CORP(lc.Exosystem(S_CH2), agents, g)
    with pytest.raises(lc.InfeasibleError, match="infeasible"):
        lc.design_corp(prob, check_assumptions=False)


def test_simulation_stays_under_certified_envelope(ch2_state_design, ch2_output_design):
    for d in (ch2_state_design, ch2_output_design):
        traj = lc.simulate(d, t_final=40.0)
        assert traj.check.envelope_ok, str(traj.check)
        assert traj.check.final_ok, str(traj.check)
        assert np.max(np.abs(traj.eta_error[-1])) < 1e-5
        assert traj.e.shape == (len(traj.t), 4, 1)


def test_simulation_from_certificate_matches_design(tmp_path, ch2_state_design):
    p = ch2_state_design.certificate.save(tmp_path / "c.json")
    a = lc.simulate(ch2_state_design, t_final=5.0)
    b = lc.simulate(lc.Certificate.load(p), t_final=5.0)
    np.testing.assert_allclose(a.e, b.e, atol=1e-12)


@pytest.mark.parametrize("fixture", ["ch2_state_design", "ch2_output_design"])
def test_simulator_matrix_is_the_certified_closed_loop(fixture, request):
    """The simulated (original-coordinate) system, minus the leader, is A_c of (2.16)."""
    from lmicoop.corp.simulate import _from_design, closed_loop_system

    d = request.getfixturevalue(fixture)
    Z, _, _ = closed_loop_system(_from_design(d))
    q = d.problem.q
    sub = Z[q:, q:]
    nx = sum(a.n for a in d.problem.agents)
    if d.feedback == "output":
        # simulator order (x, eta, xhat) -> error order (x~, xhat - x, eta~)
        n_eta = d.problem.N * q
        T = np.zeros_like(sub)
        T[:nx, :nx] = np.eye(nx)
        T[nx:2 * nx, :nx] = -np.eye(nx)
        T[nx:2 * nx, nx + n_eta:] = np.eye(nx)
        T[2 * nx:, nx:nx + n_eta] = np.eye(n_eta)
        sub = T @ sub @ np.linalg.inv(T)
    np.testing.assert_allclose(sub, d.closed_loop, atol=1e-9)


def test_rounded_design_satisfies_lemma_2_4_3_exactly(ch2_state_design):
    """Dyadic rounding removes solver noise: the non-strict inequalities hold exactly."""
    v = ch2_state_design.verification
    for i in (1, 2, 3):
        assert v[f"lemma_2_4_3_agent_{i}"].status == "holds"
    assert v["observer_lyapunov"].holds
