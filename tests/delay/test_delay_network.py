"""Network delay builder (issue 13 item 1): DelayNetwork -> observer error (7.4), closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop.corp.gain_design import design_distributed_observer, lqr_gain
from lmicoop.corp.random_problems import random_corp
from lmicoop.delay import exact_delay_margin, simulate_delay
from lmicoop.delay.network import DelayNetwork, network_links
from lmicoop.delay.thesis import closed_loop_ch7, followers_ch6
from lmicoop.errors import InputValueError


def _thesis_network(ex, variation="fast"):
    D = ex.printed["ch7"]["D"]
    return DelayNetwork(ex.corp, ex.gains, ex.printed["ch7"]["mu"], D, variation=variation,
                        groups=dict(ex.delay_groups))


def test_thesis_observer_error_matrices_equal(thesis):
    """The builder reproduces the ch. 7 observer error (7.4) of thesis.py term by term."""
    net = _thesis_network(thesis)
    ours = net.observer_system()
    theirs = thesis.observer_error(0.06)
    assert ours.K == theirs.K == 4
    assert np.array_equal(ours.A0, theirs.A0)
    for a, b in zip(ours.Ad, theirs.Ad):
        assert np.array_equal(a, b)
    assert ours.ratios == theirs.ratios == (1.0,) * 4
    # constant delays: equal delays share one term, whose sum is the common-delay form (7.8)
    const = DelayNetwork(thesis.corp, thesis.gains, 0.06, 0.01)
    common = thesis.observer_error(0.06, delays="common")
    s = const.observer_system()
    assert s.K == 1 and np.array_equal(s.Ad[0], common.Ad[0])


def test_thesis_closed_loop_matrices_equal(thesis):
    net = _thesis_network(thesis)
    _A, _B, K1, K2 = followers_ch6(thesis)
    ours = net.closed_loop_system(K1)          # K2 from the regulator equations (7.26)
    theirs, keys = closed_loop_ch7(thesis, 0.06, K1=K1, K2=K2)
    assert ours.n == theirs.n == 4 + 12 + 6
    assert np.array_equal(ours.A0, theirs.A0)
    assert len(ours.Ad) == len(theirs.Ad) == len(keys)
    for a, b in zip(ours.Ad, theirs.Ad):
        assert np.array_equal(a, b)


def test_heterogeneous_delays_terms_and_ratios(thesis):
    corp = thesis.corp
    links = network_links(corp)
    delays = dict(zip(links, [0.2, 0.1, 0.2, 0.05, 0.0]))
    const = DelayNetwork(corp, thesis.gains, 0.06, delays)
    s = const.observer_system()
    # distinct constant delays 0.2, 0.1, 0.05 and a non-delayed link (ratio 0)
    assert sorted(s.ratios) == [0.0, 0.25, 0.5, 1.0]
    assert s.meta["h_ref"] == 0.2
    # the terms add up to the delay-free observer matrix M of (7.8)
    M = thesis.M(0.06)
    assert np.allclose(s.delay_free_matrix(), M, atol=1e-15)
    fast = DelayNetwork(corp, thesis.gains, 0.06, delays, variation="fast")
    assert fast.observer_system().K == 5          # every time-varying link its own function
    assert np.allclose(fast.observer_system().delay_free_matrix(), M, atol=1e-15)
    with pytest.raises(InputValueError, match="different delays"):
        DelayNetwork(corp, thesis.gains, 0.06, delays, groups={(1, 2): "a", (2, 3): "a"})
    with pytest.raises(InputValueError, match="no delay given"):
        DelayNetwork(corp, thesis.gains, 0.06, {(1, 2): 0.1})
    with pytest.raises(InputValueError, match="not a link"):
        DelayNetwork(corp, thesis.gains, 0.06, {**delays, (3, 0): 0.1})
    with pytest.raises(InputValueError, match="variation"):
        DelayNetwork(corp, thesis.gains, 0.06, 0.1, variation="wobbly")


def test_random_network_closed_loop_matches_error_system_in_simulation():
    """On a random network with a different delay per link, the closed loop's eta_i - w
    (simulated) equals the simulated error system (7.4), and the followers regulate."""
    rng = np.random.default_rng(7)
    corp = random_corp(3, N=4, q=2, passive_fraction=0.0)
    obs = design_distributed_observer(corp, mu=1.0)
    links = network_links(corp)
    # commensurate delays (multiples of 0.01): the exact margin is quick to compute
    delays = {lk: 0.01 * int(d) for lk, d in zip(links, rng.integers(1, 5, len(links)))}
    net = DelayNetwork(corp, obs.G, obs.mu, delays)
    K1 = [lqr_gain(ag.A, ag.B, decay=0.5) for ag in corp.agents]
    loop = net.closed_loop_system(K1)
    err = net.observer_system()
    lay = net.layout()
    q = corp.q
    w0 = rng.standard_normal(q)
    eta0 = [rng.standard_normal(q) for _ in range(corp.N)]

    def hist_loop(theta):
        from scipy.linalg import expm

        z = np.zeros(loop.n)
        z[lay["w"]] = expm(theta * corp.S) @ w0
        for i in range(corp.N):
            z[lay["eta"][i]] = eta0[i]
        return z

    def hist_err(theta):
        from scipy.linalg import expm

        w = expm(theta * corp.S) @ w0
        return np.concatenate([eta0[i] - w for i in range(corp.N)])

    hstar = exact_delay_margin(err)           # delays scaled to half the exact margin
    assert 0 < hstar < np.inf
    T, dt, h = 4.0, 0.005, 0.5 * hstar
    t, z = simulate_delay(loop, h=h, t_final=T, dt=dt, history=hist_loop)
    t2, e = simulate_delay(err, h=h, t_final=T, dt=dt, history=hist_err)
    w = z[:, lay["w"]]
    from_loop = np.hstack([z[:, lay["eta"][i]] - w for i in range(corp.N)])
    scale = np.max(np.abs(e))
    assert np.max(np.abs(from_loop - e)) <= 1e-6 * scale
    # inside the exact margin the observer error decays
    assert np.linalg.norm(e[-1]) < 0.5 * np.linalg.norm(e[0])


@pytest.mark.parametrize("tau1, tau2", [(1.2, 1.2), (0.8, 1.2)])
def test_predictor_observer_reproduces_chapter_6(thesis, tau1, tau2):
    """observer="predictor": the ch. 6 error (6.17)/(6.34) and closed loop of thesis.py."""
    from lmicoop.delay.thesis import closed_loop_ch6

    corp = thesis.corp
    delays = {lk: (tau2 if lk[1] == 0 else tau1) for lk in network_links(corp)}
    net = DelayNetwork(corp, thesis.gains, 0.014, delays, observer="predictor")
    ours, ref = net.observer_system(), thesis.predictor_error(0.014, tau1=tau1, tau2=tau2)
    assert ours.meta["h_nominal"] == ref.meta["h_nominal"] == max(tau1, tau2)
    assert np.array_equal(ours.A0, ref.A0) and ours.K == ref.K and ours.ratios == ref.ratios
    for a, b in zip(ours.Ad, ref.Ad):
        assert np.allclose(a, b, rtol=0, atol=1e-15)
    _A, _B, K1, K2 = followers_ch6(thesis)
    loop = net.closed_loop_system(K1)
    ref_loop = closed_loop_ch6(thesis, 0.014, tau1=tau1, tau2=tau2, K1=K1, K2=K2)
    assert np.array_equal(loop.A0, ref_loop.A0)
    # thesis.py keeps tau1 and tau2 terms apart even when equal; the sums agree
    by_ratio = {}
    for a, r in zip(ref_loop.Ad, ref_loop.ratios):
        by_ratio[r] = by_ratio.get(r, 0) + a
    assert sorted(by_ratio) == sorted(loop.ratios)
    for a, r in zip(loop.Ad, loop.ratios):
        assert np.allclose(a, by_ratio[r], rtol=0, atol=1e-15)
    with pytest.raises(InputValueError, match="constant"):
        DelayNetwork(corp, thesis.gains, 0.014, delays, observer="predictor", variation="fast")


def test_delay_range_h_min(thesis):
    """h_min: time-varying delays in [h_ij h_min / h_ref, h_ij], certified on the range."""
    from lmicoop.delay import certify_delay

    corp = thesis.corp
    one = {lk: "c" for lk in network_links(corp)}          # one common delay function
    net = DelayNetwork(corp, thesis.gains, 0.06, 0.44, variation="fast", groups=one, h_min=0.3)
    s = net.observer_system()
    assert s.h_min == 0.3 and s.K == 1 and s.meta["h_min"] == 0.3
    assert net.closed_loop_system([[-8.0, -4.0]]).h_min == 0.3
    b = certify_delay(s, 0.44, variation="fast", method="jensen")   # (Jensen limit ~0.4516)
    assert b.certified and "[0.3, 0.44]" in b.statement
    with pytest.raises(InputValueError, match="time-varying"):
        DelayNetwork(corp, thesis.gains, 0.06, 0.5, h_min=0.3)
    with pytest.raises(InputValueError, match="below the largest"):
        DelayNetwork(corp, thesis.gains, 0.06, 0.5, variation="fast", h_min=0.5)


def test_from_observer_data_alone(thesis):
    """S, Cw_i, G_i, mu and the digraph suffice for the observer error (7.4)."""
    corp = thesis.corp
    net = DelayNetwork.from_observer(corp.S, [ag.Cw for ag in corp.agents], thesis.gains, 0.06,
                                     corp.graph, 0.01, variation="fast",
                                     groups=dict(thesis.delay_groups))
    ours, ref = net.observer_system(), thesis.observer_error(0.06)
    assert np.array_equal(ours.A0, ref.A0)
    assert all(np.array_equal(a, b) for a, b in zip(ours.Ad, ref.Ad))
    assert net.problem.meta["observer_only"] is True
    with pytest.raises(InputValueError, match="Digraph"):
        DelayNetwork.from_observer(corp.S, [ag.Cw for ag in corp.agents], thesis.gains, 0.06,
                                   corp.graph.adjacency, 0.01)
