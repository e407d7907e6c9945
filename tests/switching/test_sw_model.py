"""Switching model: topologies, signals, Assumption 4.2.1 checks and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.errors import DimensionError, InputValueError
from lmicoop.switching.thesis import CH4_EDGES, ch4_signal, ch5_signal, ch5_topology
from lmicoop.switching.topology import (
    DwellTimeClass,
    PeriodicSignal,
    SwitchingTimes,
    SwitchingTopology,
    check_switching,
    individual_detectability,
)


def _agents(top4):
    return list(top4.agents)


def test_graphs_match_the_text(top4):
    # leader -> agent 1 only in mode 1, leader -> agent 2 only in mode 2
    for k in top4.labels:
        a0 = top4.graph(k).leader_weights
        assert (a0[0] > 0) == (k == 1)
        assert (a0[1] > 0) == (k == 2)
        assert a0[2] == 0
    assert top4.union_graph().is_strongly_connected([1, 2, 3])
    assert not top4.union_graph([1, 2, 4, 6]).is_strongly_connected([1, 2, 3])
    assert set(CH4_EDGES) == set(range(1, 7))


def test_assumption_4_2_1_passes_and_fails_with_reasons(top4, sig4):
    rep = check_switching(top4, sig4, feedback="output")
    assert rep.ok, str(rep)
    bad = check_switching(top4, ch4_signal((1, 2, 4, 6)))
    assert not bad.ok
    msg = bad.first_failure()
    assert "Assumption 4.2.1 (i)" in msg and "agent(s) [2] receive from no other follower" in msg
    # only modes 3..6: no leader link, nothing measured
    rep36 = check_switching(top4, ch4_signal((3, 4, 5, 6)))
    names = [it.name for it in rep36.failures]
    assert "integrated combined detectability of (S, int C_w dt)" in names
    assert "a leader link in the window" in names
    det = rep36["integrated combined detectability of (S, int C_w dt)"].reason
    assert "leader mode" in det and "w components" in det


def test_only_mode_1_misses_the_second_oscillator(top4):
    rep = check_switching(top4, ch4_signal((1, 3, 4, 5, 6)))
    item = rep["integrated combined detectability of (S, int C_w dt)"]
    assert not item.ok and "[3, 4]" in item.reason


def test_integrated_cw_and_individual_detectability(top4, sig4):
    Cst = top4.integrated_Cw(sig4)
    assert Cst.shape == (6, 4)
    assert np.allclose(Cst[:2], np.hstack([np.eye(2), np.zeros((2, 2))]) / 6)
    assert individual_detectability(top4) == []  # no agent ever detects w alone (ch. 4 premise)
    assert individual_detectability(ch5_topology()) == []


def test_modes_with_different_agent_counts(top4):
    g3 = lc.Digraph.from_edges(3, [(0, 1)])
    g4 = lc.Digraph.from_edges(4, [(0, 1)])
    with pytest.raises(DimensionError, match="mode 2: the graph has 4 followers but there are 3"):
        SwitchingTopology(top4.leader, _agents(top4), {1: g3, 2: g4})


def test_sequence_naming_an_unknown_mode(top4):
    with pytest.raises(InputValueError, match="unknown mode 7"):
        check_switching(top4, PeriodicSignal.uniform((1, 2, 7), 1.0))
    from lmicoop.switching.design import design_switching

    with pytest.raises(InputValueError, match="unknown mode 7"):
        design_switching(top4, PeriodicSignal.uniform((1, 7), 1.0))


@pytest.mark.parametrize("durations", [(0.5, 0.0), (0.5, -0.1), (0.5, float("nan")),
                                       (0.5, float("inf"))])
def test_zero_or_negative_durations(durations):
    with pytest.raises(InputValueError, match="duration #2"):
        PeriodicSignal((1, 2), durations)


def test_other_signal_errors():
    with pytest.raises(InputValueError, match="period"):
        PeriodicSignal.uniform((1, 2), 0)
    with pytest.raises(InputValueError, match="at least one mode"):
        PeriodicSignal((), ())
    with pytest.raises(InputValueError, match="2 modes but 1 durations"):
        PeriodicSignal((1, 2), (1.0,))
    with pytest.raises(InputValueError, match="min_dwell"):
        DwellTimeClass((1, 2), 0.0)
    with pytest.raises(InputValueError, match="smaller than min_dwell"):
        DwellTimeClass((1, 2), 1.0, 0.5)
    with pytest.raises(InputValueError, match="not a pair of modes"):
        DwellTimeClass((1, 2), 1.0, None, [(1, 3)])
    with pytest.raises(InputValueError, match="increase strictly"):
        SwitchingTimes((0.0, 1.0, 1.0), (1, 2, 1))
    with pytest.raises(InputValueError, match="must be 0"):
        SwitchingTimes((0.5,), (1,))


def test_cw_consistency(top4):
    g = {1: lc.Digraph.from_edges(3, [(0, 1)]), 2: lc.Digraph.from_edges(3, [(1, 2)])}
    C = np.hstack([np.eye(2), np.zeros((2, 2))])
    with pytest.raises(InputValueError, match="no leader link 0 -> 2"):
        SwitchingTopology(top4.leader, _agents(top4), g, {2: {2: C}})
    with pytest.raises(DimensionError, match="p_1 must not change"):
        SwitchingTopology(top4.leader, _agents(top4), g, {1: {1: C}, 2: {1: np.zeros((1, 4))}})
    with pytest.raises(InputValueError, match="not one of the agents"):
        SwitchingTopology(top4.leader, _agents(top4), g, {1: {4: C}})
    with pytest.raises(InputValueError, match="not one of the modes"):
        SwitchingTopology(top4.leader, _agents(top4), g, {3: {1: C}})
    # leader weight folding
    g2 = {1: lc.Digraph.from_edges(3, [(0, 1, 2.0)])}
    t = SwitchingTopology(top4.leader, _agents(top4), g2, {1: {1: C}}, leader_weight_folded=False)
    assert np.allclose(t.Cw_of(1, 1), 2 * C)


def test_signal_segments_and_modes():
    s = PeriodicSignal((1, 2, 1), (0.5, 0.25, 0.25))
    assert s.period == 1.0 and s.modes == [1, 2]
    assert [k for _, _, k in s.segments(1.5)] == [1, 2, 1, 1]
    assert s.mode_at(0.6) == 2 and s.mode_at(1.1) == 1
    e = SwitchingTimes((0.0, 1.0, 3.0), (2, 1, 2))
    assert e.dwell_time == 1.0 and e.mode_at(2.0) == 1 and e.mode_at(10) == 2
    assert ch5_signal().period == pytest.approx(0.005)
