"""``method="auto"`` finds an exact decoupling by itself and takes it when cheaper (issue 13).

Identical agents on a common delay: the default ``certify_max_delay`` certifies the
network through :func:`lmicoop.delay.decouple.certify_max_delay_decoupled` and returns the
same bound as that call with the chosen method; heterogeneous agents are not decoupled; an
automatic choice that cannot afford one solve on time-varying delays refuses in one line.
"""

import numpy as np
import pytest

import lmicoop.delay as dl
from lmicoop.delay.cost import choose_spec, estimate_decoupled_cost
from lmicoop.delay.decouple import KIND, certify_max_delay_decoupled, detect_decoupling
from lmicoop.delay.lk import _spec
from lmicoop.errors import SolverError

S = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]], dtype=float)
GC = np.outer([1.0, 0.5, 1.0, 0.5], [1.0, 0.0, 1.0, 0.0])


def ring(N, mu=0.5, gcs=None, name="ring"):
    """Observer error (7.4) on a directed ring, one common delay (no ``meta`` hint)."""
    from scipy.linalg import block_diag

    A = np.zeros((N, N))
    for i in range(N):
        A[i, (i - 1) % N] = 1.0
    L = np.diag(A.sum(1)) - A
    gcs = [GC] * N if gcs is None else gcs
    A1 = -mu * (np.kron(L, np.eye(4)) + block_diag(*gcs))
    return dl.DelaySystem(np.kron(np.eye(N), S), [A1], name=f"{name} N={N}")


def hetero(N=3):
    """Different observer gains per agent (``G_i = c_i G``): no exact decoupling.  (The
    thesis's split "agent i measures w_1 / w_2" on a common delay *does* decouple, into
    scalar agents per oscillator, and auto takes that too.)"""
    return ring(N, gcs=[(1.0, 0.6, 1.4)[i % 3] * GC for i in range(N)], name="hetero ring")


def test_detects_the_agent_structure_from_the_matrices():
    dec = detect_decoupling(ring(5))
    assert dec is not None and (dec.N, dec.q) == (5, 4) and dec.residual < 1e-9
    assert len(dec.groups) == 3                       # 1 real + 2 complex pairs (ring, N=5)
    assert detect_decoupling(hetero(3)) is None
    rng = np.random.default_rng(0)
    dense = dl.DelaySystem(rng.standard_normal((6, 6)) - 3 * np.eye(6),
                           [0.2 * rng.standard_normal((6, 6))])
    assert detect_decoupling(dense) is None


def test_network_builder_records_the_hint():
    ex = dl.thesis_example_ch6()
    assert ex.observer_error(0.06).meta["states_per_agent"] == 4
    assert detect_decoupling(ex.observer_error(0.06)) is None   # 4 delay functions


def test_auto_takes_the_decoupled_certificate_and_says_so():
    net = ring(3)
    b = dl.certify_max_delay(net, rtol=1e-2)
    choice = b.info["method_choice"]
    assert choice["path"] == "decoupled" and b.info["method"].startswith("decoupled ")
    assert b.certificate is not None and b.certificate.kind == KIND
    assert b.certificate.problem["info"]["method_choice"]["path"] == "decoupled"
    assert b.certificate.verify(mode="fast").ok
    # the same bound as the decoupled call with the chosen method
    ref = certify_max_delay_decoupled(net, 4, method=b.method, order=b.order, rtol=1e-2)
    assert ref.value == b.value
    est = {(c["path"], c["method"]): c["search_s"] for c in choice["candidates"]}
    m = b.info["method"].removeprefix("decoupled ")
    assert est[("decoupled", m)] < est[("monolithic", m)]
    assert b.value <= dl.decoupled_delay_margin(net, 4)[0]


def test_auto_decoupled_fast_varying():
    net = ring(3)
    dec = detect_decoupling(net)
    jensen = {"variation": "fast", "rate": None, "method": "jensen", "order": None}
    budget = 1.01 * estimate_decoupled_cost(net, dec, _spec("fast", None, "jensen",
                                                             None))["search_s"]
    b = dl.certify_max_delay(net, variation="fast", rtol=1e-2, time_budget=budget)
    assert b.info["method"] == "decoupled jensen + RCC"
    ref = certify_max_delay_decoupled(net, 4, rtol=1e-2, **jensen)
    assert ref.value is not None and ref.value == b.value
    assert b.certificate.kind == KIND and b.certificate.verify(mode="fast").ok


def test_heterogeneous_agents_are_not_decoupled():
    het = hetero(3)
    spec, info = choose_spec(het, "constant", None, decoupling=detect_decoupling(het))
    assert info["path"] == "monolithic"
    assert {c["path"] for c in info["candidates"]} == {"monolithic"}
    # only Jensen / Wirtinger fit 3 s on the one 12-state LMI: constant delays take the sweep
    b = dl.certify_max_delay(het, rtol=1e-2, time_budget=3.0)
    assert b.info["method_choice"]["path"] == "monolithic"
    assert b.info["method"] == "frequency-sweep"
    assert "Bessel-Legendre N=2 does not" in b.info["method_choice"]["reason"]
    assert b.certificate is not None and b.certificate.kind == "delay-sweep-max-h"
    assert b.value <= dl.exact_delay_margin(het)


def test_unaffordable_time_varying_default_refuses_in_one_line():
    with pytest.raises(SolverError, match="no LK method for time-varying delays fits"):
        dl.certify_max_delay(hetero(3), variation="fast", time_budget=1e-4)


# ------------------------------------------------- certify_windows: defaults within budget
def test_default_horizon_from_the_system_scale():
    from lmicoop.delay import benchmarks as B
    from lmicoop.delay.windows import HORIZON_FACTOR, default_horizon

    s = B.example_B()                         # unstable without delay, window (0.100, 1.718)
    H = default_horizon(s)
    (a, b), = dl.stability_windows(s, 2.0)    # the first window, found independently
    assert H == pytest.approx(HORIZON_FACTOR * b, rel=1e-9)


@pytest.mark.slow
def test_windows_go_to_the_interval_when_no_lk_fits():
    from lmicoop.delay import benchmarks as B

    res = dl.certify_windows(B.spring_network(5))
    assert res.info["method_choice"]["chosen"] == "interval"
    (w,) = res.windows
    assert w.upper is None and w.interval is not None
    assert w.interval.h_hi / w.end >= 0.99
    assert w.interval.certificate.verify(mode="fast").ok


def test_unaffordable_constant_default_refuses_in_one_line():
    # 400 states, no structure: no LK method fits, the sweep is estimated over SWEEP_MIN_S
    rng = np.random.default_rng(3)
    n = 400
    big = dl.DelaySystem(-3 * np.eye(n) + 0.05 * rng.standard_normal((n, n)),
                         [0.05 * rng.standard_normal((n, n))], name="random 400")
    with pytest.raises(SolverError, match="frequency sweep on 400 states is estimated"):
        dl.certify_max_delay(big)
