"""DelaySystem validation and the observer error builders of Chapters 6 and 7."""

import numpy as np
import pytest
from scipy.linalg import expm

from lmicoop.delay.systems import (
    DelaySystem,
    check_variation,
    observer_error_system,
    predictor_error_system,
)
from lmicoop.errors import DimensionError, InputValueError, LmicoopError


def test_delay_system_basics(ex1):
    assert ex1.n == 2 and ex1.K == 1 and ex1.ratios == (1.0,) and ex1.h_min == 0.0
    assert ex1.delays(2.0) == (2.0,)
    np.testing.assert_array_equal(ex1.delay_free_matrix(), [[-3, 0], [-1, -1.9]])
    # a single matrix given as nested rows is one delayed term
    s = DelaySystem([[-2, 0], [0, -0.9]], [[-1, 0], [-1, -1]])
    assert s.K == 1
    s = DelaySystem(np.eye(2), np.stack([np.eye(2), 2 * np.eye(2)]), ratios=[1, 0.5])
    assert s.K == 2 and s.ratios == (1.0, 0.5)


def test_merged_canonical_form():
    s = DelaySystem(-np.eye(2), [np.eye(2), 2 * np.eye(2), 3 * np.eye(2)], ratios=[1, 0, 1])
    B0, Bs, rhos = s.merged()
    np.testing.assert_array_equal(B0, np.eye(2))  # -I + 2I (zero ratio joins A0)
    assert rhos == (1.0,)
    np.testing.assert_array_equal(Bs[0], 4 * np.eye(2))


def test_components_and_subsystem():
    A0 = np.diag([-1.0, -2.0, -3.0])
    A1 = np.zeros((3, 3))
    A1[0, 2] = 1.0
    s = DelaySystem(A0, [A1])
    assert s.components() == [[0, 2], [1]]
    sub = s.subsystem([0, 2])
    np.testing.assert_array_equal(sub.Ad[0], [[0, 1], [0, 0]])


@pytest.mark.parametrize(
    "args, kwargs, err",
    [
        (([[1, 2]], [np.eye(1)]), {}, DimensionError),  # A0 not square
        ((np.eye(2), [np.eye(3)]), {}, DimensionError),  # A1 wrong size
        ((np.eye(2), []), {}, InputValueError),  # no delayed term
        ((np.eye(2), None), {}, InputValueError),
        ((np.eye(2), "A1"), {}, InputValueError),
        ((np.eye(2), [np.eye(2)]), {"ratios": [1, 2]}, DimensionError),
        ((np.eye(2), [np.eye(2)]), {"ratios": [-1]}, InputValueError),
        ((np.eye(2), [np.eye(2)]), {"ratios": [0]}, InputValueError),
        ((np.eye(2), [np.eye(2)]), {"ratios": [np.nan]}, InputValueError),
        ((np.eye(2), [np.eye(2)]), {"h_min": -1}, InputValueError),
        (([[np.nan, 0], [0, 1]], [np.eye(2)]), {}, InputValueError),
        ((np.eye(2), [[[1j, 0], [0, 1]]]), {}, InputValueError),
    ],
)
def test_delay_system_rejects_bad_input(args, kwargs, err):
    with pytest.raises(err) as info:
        DelaySystem(*args, **kwargs)
    assert isinstance(info.value, LmicoopError)
    assert "\n" not in str(info.value)


def test_check_variation():
    assert check_variation("constant", None) == ("constant", None)
    assert check_variation("rate", 0.5) == ("rate", 0.5)
    assert check_variation("fast", None) == ("fast", None)
    for bad in [("rate", None), ("fast", 0.5), ("constant", 0.1), ("slow", None), (1, None)]:
        with pytest.raises(InputValueError):
            check_variation(*bad)


def test_observer_error_common_is_thesis_M(thesis):
    """(7.4) with one common delay: A0 + A1 is M of (7.8)."""
    mu = 0.06
    s = thesis.observer_error(mu, delays="common")
    assert s.K == 1 and s.n == 12
    np.testing.assert_allclose(s.A0, np.kron(np.eye(3), thesis.S))
    np.testing.assert_allclose(s.A0 + s.Ad[0], thesis.M(mu), atol=1e-15)
    assert s.meta["equation"] == "(7.4)"


def test_observer_error_heterogeneous_groups(thesis):
    """Thesis delay functions after (7.29): four groups, summing to the common term."""
    mu = 0.06
    s = thesis.observer_error(mu)
    assert s.K == 4
    assert list(s.meta["groups"]) == ["tau12", "tau23", "tau31", "tau10"]
    assert s.meta["groups"]["tau10"] == [(1, 0), (2, 0)]
    common = thesis.observer_error(mu, delays="common")
    np.testing.assert_allclose(sum(s.Ad), common.Ad[0], atol=1e-15)
    per = thesis.observer_error(mu, delays="per-link")
    assert per.K == 5
    two = thesis.observer_error(mu, delays="two")
    assert two.K == 2
    # leader term: -mu G_1 C_1 in block (1, 1)
    np.testing.assert_allclose(two.Ad[1][:4, :4], -mu * thesis.gains[0] @ thesis.corp.agent(1).Cw)
    funcs = thesis.delay_functions_for(s)
    assert len(funcs) == 4 and all(0 <= f(0.123) <= 0.01 for f in funcs)


def test_observer_error_ratios_and_bad_maps(thesis):
    corp, G = thesis.corp, thesis.gains
    s = observer_error_system(corp, G, 0.1, delays="two", ratios={"meas": 0.5})
    assert s.ratios == (1.0, 0.5)
    with pytest.raises(InputValueError):
        observer_error_system(corp, G, 0.1, delays="sometimes")
    with pytest.raises(InputValueError):
        observer_error_system(corp, G, 0.1, delays={(1, 2): "a"})  # links missing
    with pytest.raises(InputValueError):
        observer_error_system(corp, G, 0.1, delays={(2, 1): "a"})  # not a link
    with pytest.raises(InputValueError):
        observer_error_system(corp, G, 0.1, ratios={"nope": 1.0})
    with pytest.raises(InputValueError):
        observer_error_system(corp, G, -0.1)
    with pytest.raises(DimensionError):
        observer_error_system(corp, G[:2], 0.1)
    with pytest.raises(DimensionError):
        observer_error_system(corp, [np.eye(4), G[1], G[2]], 0.1)
    with pytest.raises(InputValueError):
        observer_error_system("corp", G, 0.1)


def test_predictor_error_forms(thesis):
    """(6.17) for tau1 = tau2 and (6.34) for tau1 != tau2, with factors e^{tau S}."""
    mu = 0.014
    s = thesis.predictor_error(mu, tau1=1.2, tau2=1.2)
    assert s.K == 1 and s.meta["equation"] == "(6.17)" and s.meta["h_nominal"] == 1.2
    E = expm(1.2 * thesis.S)
    expected = -mu * np.kron(np.eye(3), E) @ (np.kron(thesis.L, np.eye(4)) + thesis.GC)
    np.testing.assert_allclose(s.Ad[0], expected, atol=1e-14)
    s2 = thesis.predictor_error(0.022, tau1=0.8, tau2=1.2)
    assert s2.K == 2 and s2.meta["equation"] == "(6.34)"
    assert s2.ratios == pytest.approx((0.8 / 1.2, 1.0))
    np.testing.assert_allclose(s2.Ad[0], -0.022 * np.kron(thesis.L, expm(0.8 * thesis.S)))
    with pytest.raises(InputValueError):
        predictor_error_system(thesis.corp, thesis.gains, mu, tau1=0.0, tau2=0.0)
    with pytest.raises(InputValueError):
        predictor_error_system(thesis.corp, thesis.gains, mu, tau1=-1.0, tau2=1.0)


def test_thesis_example_data(thesis):
    np.testing.assert_array_equal(thesis.L, [[1, -1, 0], [0, 1, -1], [-1, 0, 1]])
    np.testing.assert_allclose(thesis.corp.zeta, np.full(3, 1 / 3))
    assert thesis.corp.measuring == [1, 2]
    np.testing.assert_array_equal(thesis.P, 1.5 * np.eye(4))
