"""Linearized error systems (8.25), (8.48) and their simulation with Table 8.1 delays."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop import microgrid as mg
from lmicoop.errors import InputValueError


@pytest.mark.parametrize("protocol", ["known", "unknown"])
def test_error_system_sums_to_minus_mu_H(protocol):
    g = mg.chain_graph()
    sys = mg.error_system(g, 0.3, protocol=protocol)
    np.testing.assert_allclose(sys.delay_free_matrix(), -0.3 * g.H, atol=1e-15)
    if protocol == "known":
        assert np.all(sys.A0 == 0) and sys.K == 4
    else:
        np.testing.assert_allclose(sys.A0, -0.3 * np.diag(np.diag(g.H)))
        assert sys.K == 3 and all(np.all(a >= 0) for a in sys.Ad)


def test_common_groups_merge():
    sys = mg.error_system(mg.chain_graph(), 1.0, protocol="known", groups="common")
    assert sys.K == 1


def test_table_8_1():
    tb = mg.table_8_1()
    assert tb.max_delay == 0.48 and tb.bound == 0.5 and tb.min_delay == 0.1
    assert tb.tau((1, 0), 0.0) == 0.1 and tb.tau((1, 0), 4.5) == 0.33
    assert tb.tau((1, 0), 5.5) == 0.48
    assert tb.tau((4, 3), 7.5) == 0.48 and tb.tau((4, 3), 17.5) == 0.48  # period T = 10
    assert tb.tau((2, 1), 9.95) == tb.tau((3, 2), 9.95) == 0.4
    assert 2.0 in tb.switch_times(12.0) and 12.0 not in tb.switch_times(12.0)


@pytest.mark.parametrize("protocol", ["known", "unknown"])
def test_linear_simulation_converges(protocol):
    g, tb = mg.chain_graph(), mg.table_8_1()
    tr = mg.simulate_linear(g, 0.1153, tb, protocol=protocol, y0=[374, 374, 373.7, 373.8],
                            ref=380.0, t_final=90.0, dt=0.02)
    assert tr.final_error() < 0.1
    assert np.all(tr.y[0] < 380)


def test_bad_protocol():
    with pytest.raises(InputValueError, match="protocol"):
        mg.error_system(mg.chain_graph(), 0.1, protocol="fast")
    with pytest.raises(InputValueError, match="mu"):
        mg.error_system(mg.chain_graph(), -0.1)
