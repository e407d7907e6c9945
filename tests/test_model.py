"""Model objects: validation, graph conventions, graph facts (Section 2.2-2.4)."""

import networkx as nx
import numpy as np
import pytest
from corp_data import CW1, L_CH2, S_CH2, ch2_agents, make_agent

import lmicoop as lc


def test_builtin_example_matches_thesis_data(ch2):
    assert ch2.N == 4 and ch2.q == 4
    np.testing.assert_array_equal(ch2.graph.laplacian, L_CH2)
    assert ch2.active == [1, 2, 3] and ch2.passive == [4]
    np.testing.assert_allclose(ch2.zeta, [1 / 3] * 3, atol=1e-12)
    np.testing.assert_array_equal(ch2.graph.follower_laplacian(ch2.active),
                                  [[1, -1, 0], [0, 1, -1], [-1, 0, 1]])


def test_edge_direction_convention_is_target_listens_to_source():
    g = lc.Digraph.from_edges(2, [(0, 1, 2.0), (1, 2, 3.0)])
    assert g.adjacency[1, 0] == 2.0 and g.adjacency[2, 1] == 3.0
    assert g.adjacency[1, 2] == 0.0
    np.testing.assert_array_equal(g.laplacian, [[0, 0, 0], [-2, 2, 0], [0, -3, 3]])
    # networkx edge u -> v: information flows u -> v, i.e. v listens to u (same as ours)
    G = nx.DiGraph()
    G.add_weighted_edges_from([(0, 1, 2.0), (1, 2, 3.0)])
    np.testing.assert_array_equal(lc.Digraph.from_networkx(G).adjacency, g.adjacency)
    np.testing.assert_array_equal(lc.Digraph.from_adjacency(g.adjacency).adjacency, g.adjacency)
    back = lc.Digraph.from_networkx(g.to_networkx())
    np.testing.assert_array_equal(back.adjacency, g.adjacency)


def test_ch2_laplacian_from_edges_equals_printed_one():
    g = lc.Digraph.from_edges(4, [(0, 1), (2, 1), (0, 2), (3, 2), (1, 3), (3, 4)])
    np.testing.assert_array_equal(g.laplacian, L_CH2)


def test_graph_facts():
    g = lc.Digraph.from_laplacian(L_CH2)
    assert g.has_spanning_tree and g.unreachable() == []
    assert g.strongly_connected_parts() == [[1, 2, 3], [4]]
    tree = g.spanning_tree()
    assert len(tree) == 4 and {c for _, c in tree} == {1, 2, 3, 4}
    np.testing.assert_array_equal(g.H, L_CH2[1:, 1:])
    g2 = lc.Digraph.from_edges(3, [(0, 1), (1, 2)])
    assert g2.unreachable() == [3] and not g2.has_spanning_tree and g2.spanning_tree() is None


@pytest.mark.parametrize("kwargs, exc, text", [
    (dict(B=[[0], [1], [2]]), lc.DimensionError, "B has the wrong number of rows"),
    (dict(E=[[0, 0, 0], [1, 0, 1]]), None, None),
    (dict(F=[[0, 1, 0]]), lc.DimensionError, "F has the wrong number of columns"),
    (dict(A=[[0, 1, 2], [0, 0, 1]]), lc.DimensionError, "must be square"),
    (dict(A=[[0, np.nan], [0, 0]]), lc.InputValueError, "NaN"),
    (dict(C=[[np.inf, 0]]), lc.InputValueError, "infinite"),
    (dict(Cw=[[1, 0, 0]]), lc.DimensionError, "Cw has the wrong number of columns"),
    (dict(A="abc"), lc.InputValueError, "not numeric"),
])
def test_agent_validation(kwargs, exc, text):
    if exc is None:  # E with 3 columns is a valid agent for q = 3, but F then mismatches
        with pytest.raises(lc.DimensionError, match="F has the wrong number of columns"):
            make_agent(CW1[:, :3], **kwargs)
        return
    with pytest.raises(exc, match=text):
        make_agent(**kwargs)


def test_exosystem_validation():
    with pytest.raises(lc.DimensionError, match="must be square"):
        lc.Exosystem(np.zeros((2, 3)))
    with pytest.raises(lc.InputValueError, match="NaN"):
        lc.Exosystem([[0, np.nan], [1, 0]])


def test_corp_validation():
    with pytest.raises(lc.DimensionError, match="graph has 3 followers but 4 agents"):
        lc.CORP(lc.Exosystem(S_CH2), ch2_agents(),
                lc.Digraph.from_edges(3, [(0, 1), (1, 2), (2, 3)]))
    with pytest.raises(lc.DimensionError, match="E has 4 columns but S is 2x2"):
        lc.CORP(lc.Exosystem(np.zeros((2, 2))), ch2_agents(), lc.Digraph.from_laplacian(L_CH2))


@pytest.mark.parametrize("edges, text", [
    ([(0, 1, -1.0)], "positive"),
    ([(0, 5, 1.0)], "not in 0..2"),
    ([(1, 1, 1.0)], "self-loops"),
    ([(1, 0, 1.0)], "listens to nobody"),
    ([(0, 1, float("nan"))], "positive and finite"),
])
def test_digraph_bad_edges(edges, text):
    with pytest.raises(lc.InputValueError, match=text):
        lc.Digraph.from_edges(2, edges)


def test_from_statespace():
    import control

    sys = control.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[0]])
    ag = lc.Agent.from_statespace(sys, E=np.zeros((2, 4)), F=np.zeros((1, 4)), Cw=CW1)
    assert ag.n == 2 and ag.m == 1 and ag.p == 1 and ag.q == 4 and ag.measures_leader
    with pytest.raises(lc.InputValueError, match="StateSpace"):
        lc.Agent.from_statespace("nope", E=np.zeros((2, 4)), F=np.zeros((1, 4)))
