"""Assumptions 2.3.1-2.3.5, 2.5.1 and the spanning tree, each failing with a reason."""

import numpy as np
from corp_data import CW1, CW2, L_CH2, S_CH2, ch2_agents, make_agent

import lmicoop as lc


def test_ch2_example_passes_every_check(ch2):
    rep = lc.check(ch2, feedback="output")
    assert rep.ok, str(rep)
    assert len(rep.items) == 7


def test_no_agent_detects_leader_individually(ch2):
    # the point of chapter 2: no (S, Cw_i) is detectable, only the combination is
    from lmicoop.corp.checks import pbh_defects

    for i in (1, 2):
        assert pbh_defects(ch2.S, ch2.agent(i).Cw, side="output", unstable_only=True)


def test_unreachable_agent_is_named():
    g = lc.Digraph.from_edges(4, [(0, 1), (2, 1), (0, 2), (3, 2), (1, 3)])  # agent 4 cut off
    rep = lc.check(lc.CORP(lc.Exosystem(S_CH2), ch2_agents(), g))
    item = rep["spanning tree rooted at the leader"]
    assert not item.ok and "agent(s) [4]" in item.reason


def test_active_agents_not_strongly_connected():
    # 1 <- 0, 2 <- 0, 3 listens to 1 and 2, but neither 1 nor 2 listens to anyone
    g = lc.Digraph.from_edges(4, [(0, 1), (0, 2), (1, 3), (2, 3), (3, 4)])
    rep = lc.check(lc.CORP(lc.Exosystem(S_CH2), ch2_agents(), g))
    item = rep["active agents strongly connected with a leader child"]
    assert not item.ok and "different strongly connected parts" in item.reason


def test_leader_mode_no_agent_detects():
    agents = [make_agent(CW1), make_agent(None), make_agent(None), make_agent(None)]
    g = lc.Digraph.from_edges(4, [(0, 1), (2, 1), (3, 2), (1, 3), (3, 4)])
    rep = lc.check(lc.CORP(lc.Exosystem(S_CH2), agents, g))
    item = rep["combined detectability of (S, col(Cw_active))"]
    assert not item.ok
    assert "2j" in item.reason and "[3, 4]" in item.reason  # the 2 rad/s mode, components 3, 4


def test_regulator_equations_without_solution():
    # C x with a transmission zero at s = j: plant (s^2 + 1)/(s^3+...) built by C = [1, 0, 1]
    A = np.array([[0, 1, 0], [0, 0, 1], [0, 0, 0]], dtype=float)
    B = np.array([[0], [0], [1]], dtype=float)
    C = np.array([[1, 0, 1]], dtype=float)  # zeros of s^2 + 1 -> +-j, an eigenvalue of S
    ag = [lc.Agent(A=A, B=B, C=C, D=0, E=np.zeros((3, 4)), F=[[1, 0, 0, 0]], Cw=cw)
          for cw in (CW1, CW2, None, None)]
    rep = lc.check(lc.CORP(lc.Exosystem(S_CH2), ag, lc.Digraph.from_laplacian(L_CH2)))
    item = rep["regulator equations solvable"]
    assert not item.ok and "transmission zero" in item.reason and "1j" in item.reason


def test_exosystem_off_axis_and_unstabilizable():
    S = S_CH2 + 0.5 * np.eye(4)
    A = np.array([[1.0, 0], [0, 0]])
    agents = [make_agent(CW1, A=A), make_agent(CW2), make_agent(None), make_agent(None)]
    rep = lc.check(lc.CORP(lc.Exosystem(S), agents, lc.Digraph.from_laplacian(L_CH2)))
    assert not rep["exosystem spectrum on the imaginary axis"].ok
    item = rep["(A_i, B_i) stabilizable"]
    assert not item.ok and "agent 1 at eigenvalue 1" in item.reason


def test_output_detectability():
    agents = [make_agent(CW1, Cx=[[0, 1]]), make_agent(CW2), make_agent(None), make_agent(None)]
    rep = lc.check(lc.CORP(lc.Exosystem(S_CH2), agents, lc.Digraph.from_laplacian(L_CH2)),
                   feedback="output")
    item = rep["(A_i, Cx_i) detectable"]
    assert not item.ok and "agent 1" in item.reason


def test_leader_link_consistency():
    # agent 3 gets a leader link without measuring anything
    L = L_CH2.copy()
    L[3, 0], L[3, 3] = -1, 2
    rep = lc.check(lc.CORP(lc.Exosystem(S_CH2), ch2_agents(), lc.Digraph.from_laplacian(L)))
    item = rep["active agents strongly connected with a leader child"]
    assert not item.ok and "agent 3 has a leader link" in item.reason
