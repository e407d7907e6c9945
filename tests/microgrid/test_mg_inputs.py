"""Bad input gives one-line errors: impedances, droop gains, graph, delay table."""

from __future__ import annotations

import pytest

from lmicoop import microgrid as mg
from lmicoop.errors import AssumptionError, InputValueError
from lmicoop.model import Digraph

DG = dict(mP=9.4e-5, nQ=1.3e-3, Rf=0.1, Lf=2.25e-3, Cf=50e-6, Rc=0.3, Lc=35.35e-3)


def _one_line(exc):
    msg = str(exc.value)
    assert msg and "\n" not in msg
    return msg


@pytest.mark.parametrize("key,val,word", [
    ("Rc", -0.3, "negative"), ("Lc", -1e-3, "negative"), ("Lf", 0.0, "zero"),
    ("Cf", -5e-6, "negative"), ("Rf", -0.1, "negative"),
    ("mP", -9.4e-5, "droop gain mP"), ("nQ", -1e-3, "droop gain nQ"), ("mP", 0.0, "droop"),
    ("KIV", 0.0, "KIV"), ("omega_c", -1.0, "omega_c"),
])
def test_bad_dg_parameters(key, val, word):
    with pytest.raises(InputValueError) as exc:
        mg.DGParams(**{**DG, key: val})
    assert word in _one_line(exc)


def test_bad_network():
    with pytest.raises(InputValueError, match="negative"):
        mg.Line(1, 2, -0.23, 318e-6)
    with pytest.raises(InputValueError, match="negative"):
        mg.Load(1, 6.0, -1e-3)
    with pytest.raises(InputValueError, match="itself"):
        mg.Line(2, 2, 0.1, 1e-3)
    with pytest.raises(InputValueError):
        mg.thesis_microgrid(Lc=-1.0)
    p = mg.thesis_microgrid()
    with pytest.raises(InputValueError, match="connect"):
        mg.MicrogridParams(p.dgs, p.lines[:1], p.loads)


def test_graph_without_spanning_tree():
    bad = Digraph.from_edges(4, [(0, 1), (1, 2), (3, 4)])
    with pytest.raises(AssumptionError) as exc:
        mg.error_system(bad, 0.1)
    assert "[3, 4]" in _one_line(exc)
    tb = mg.DelayTable(10.0, (0, 1), {(1, 0): [0.1], (2, 1): [0.1], (4, 3): [0.1]}, 0.5)
    with pytest.raises(AssumptionError, match="spanning tree"):
        mg.SecondaryControl(bad, tb)


def test_delays_above_the_bound():
    with pytest.raises(InputValueError) as exc:
        mg.table_8_1(bound=0.4)
    assert "exceeds the stated bound" in _one_line(exc)
    with pytest.raises(InputValueError, match="negative"):
        mg.DelayTable(10.0, (0, 0.5, 1), {(1, 0): [0.1, -0.2]}, 0.5)
    with pytest.raises(InputValueError, match="rows"):
        mg.DelayTable(10.0, (0, 0.5, 1), {(1, 0): [0.1]}, 0.5)
    with pytest.raises(InputValueError, match="increase"):
        mg.DelayTable(10.0, (0, 0.7, 0.5, 1), {(1, 0): [0.1, 0.1, 0.1]}, 0.5)


def test_table_must_match_graph():
    g = mg.chain_graph()
    short = mg.DelayTable(10.0, (0, 1), {(1, 0): [0.1], (2, 1): [0.1]}, 0.5)
    with pytest.raises(InputValueError, match="no delay for the link"):
        mg.SecondaryControl(g, short)


def test_bad_control_options():
    g, tb = mg.chain_graph(), mg.table_8_1()
    with pytest.raises(InputValueError, match="protocol"):
        mg.SecondaryControl(g, tb, protocol="both")
    with pytest.raises(InputValueError, match="frequency_law"):
        mg.SecondaryControl(g, tb, frequency_law="pi")
    with pytest.raises(InputValueError, match="mu"):
        mg.SecondaryControl(g, tb, mu=0.0)
    with pytest.raises(InputValueError, match="unknown option"):
        mg.simulate_microgrid(mg.thesis_microgrid(), None, t_final=0.1, dt=0.1)


def test_lines_that_do_not_connect_every_bus_are_refused():
    p = mg.thesis_microgrid()
    assert len(p.lines) >= 2
    with pytest.raises(InputValueError) as exc:
        mg.MicrogridParams(dgs=p.dgs, lines=p.lines[1:], loads=p.loads)
    assert "do not connect every bus" in _one_line(exc)
