"""Uncertainty sets (3.2), (3.27): construction, validation, vertices."""

import numpy as np
import pytest

from lmicoop.errors import DimensionError, InputValueError
from lmicoop.robust.thesis import CH3_FIXED, ch3_perturbation, ch3_uncertainty
from lmicoop.robust.uncertainty import Uncertainty


def test_direction_327(prob3):
    u = ch3_uncertainty(prob3)
    assert u.kind == "direction" and len(u.generators) == 1
    g = u.generators[0]
    assert (g.low, g.high) == (0.0, 1.0)
    np.testing.assert_allclose(u.given_for(3)["A"], [[0, 0], [0.3, 0.6]], atol=1e-15)
    np.testing.assert_allclose(u.realize(2, {0: 1.0}, 0.5)["B"], [[0], [0.2]])
    assert u.vertices(1, ("A", "B")) == [{0: 0.0}, {0: 1.0}]
    assert u.touched(1) == {"A", "B", "E"}
    assert u.relevant(1, ("C",)) == []
    sym = ch3_uncertainty(prob3, symmetric=True)
    assert sym.vertices(1, ("A",)) == [{0: -1.0}, {0: 1.0}]


def test_wrong_shape_rejected(prob3):
    with pytest.raises(DimensionError, match="dA of agent 2 must be 2x2"):
        Uncertainty.along(prob3, {2: {"A": np.zeros((3, 3))}})
    with pytest.raises(DimensionError, match="dE of agent 1 must be 2x4"):
        Uncertainty.along(prob3, {1: {"E": np.zeros((2, 3))}})


def test_fixed_entry_rejected(prob3):
    with pytest.raises(InputValueError, match=r"entry \(0, 1\) of A_1.*declared fixed"):
        Uncertainty.along(prob3, {1: {"A": [[0, 0.1], [0, 0]]}}, fixed=CH3_FIXED)
    mask = np.array([[False, False], [True, False]])
    with pytest.raises(InputValueError, match="declared fixed"):
        Uncertainty.along(prob3, {2: ch3_perturbation(2)}, fixed={"A_2": mask})
    # (3.27) respects the structural first rows
    Uncertainty.along(prob3, {i: ch3_perturbation(i) for i in range(1, 5)}, fixed=CH3_FIXED)
    with pytest.raises(InputValueError, match="declared fixed"):
        Uncertainty.boxes(prob3, [(1, "A", 0, 1, -0.1, 0.1)], fixed=CH3_FIXED)


def test_bad_names_and_agents(prob3):
    with pytest.raises(InputValueError, match="unknown agent matrix"):
        Uncertainty.along(prob3, {1: {"Q": np.zeros((2, 2))}})
    with pytest.raises(InputValueError, match="agent 7 does not exist"):
        Uncertainty.along(prob3, {7: {"A": np.zeros((2, 2))}})
    with pytest.raises(InputValueError, match="finite|NaN"):
        Uncertainty.along(prob3, {1: {"A": [[0, 0], [np.nan, 0]]}})


def test_negative_or_bad_ranges_rejected(prob3):
    u = ch3_uncertainty(prob3)
    with pytest.raises(InputValueError, match="must be >= 0"):
        u.realize(1, {0: 1.0}, eps=-0.5)
    with pytest.raises(InputValueError, match="must lie in"):
        u.realize(1, {0: 2.0})
    with pytest.raises(InputValueError, match="must contain 0"):
        Uncertainty.boxes(prob3, [(1, "A", 1, 0, 0.1, 0.5)])
    with pytest.raises(InputValueError, match="must contain 0"):
        Uncertainty.boxes(prob3, [(1, "A", 1, 0, -0.5, -0.1)])
    with pytest.raises(InputValueError, match="reversed"):
        Uncertainty.boxes(prob3, [(1, "A", 1, 0, 0.5, -0.5)])
    with pytest.raises(DimensionError, match="outside"):
        Uncertainty.boxes(prob3, [(1, "A", 2, 0, -0.1, 0.1)])


def test_boxes_vertices(prob3):
    u = Uncertainty.boxes(prob3, [(1, "A", 1, 0, -0.1, 0.2), (1, "B", 1, 0, -0.3, 0.3),
                                  {"agent": 2, "matrix": "C", "row": 0, "col": 0, "low": -1,
                                   "high": 1}])
    assert len(u.vertices(1, ("A", "B"))) == 4
    assert len(u.vertices(2, ("A", "B"))) == 1  # C does not enter the state-feedback loop
    assert len(u.vertices(2, ("A", "B", "C"))) == 2
    d = u.realize(1, {0: 0.2, 1: -0.3}, 2.0)
    np.testing.assert_allclose(d["A"], [[0, 0], [0.4, 0]])
    np.testing.assert_allclose(d["B"], [[0], [-0.6]])


def test_check_problem_mismatch(prob3):
    from lmicoop.model import CORP, Agent, Exosystem

    u = ch3_uncertainty(prob3)
    a = prob3.agents
    big = Agent(A=np.zeros((3, 3)), B=np.ones((3, 1)), C=np.ones((1, 3)), D=0,
                E=np.zeros((3, 4)), F=np.zeros((1, 4)))
    other = CORP(Exosystem(prob3.S), (big,) + tuple(a[1:]), prob3.graph)
    with pytest.raises(DimensionError):
        u.check_problem(other)
