"""LK certificates of the low gain mu (delay module) are sound: below the exact limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lmicoop import microgrid as mg
from lmicoop.certificate import Certificate, canonical_hash
from lmicoop.errors import InputValueError
from lmicoop.verification.exact_matrix import encode_matrix

TAU = 0.5


@pytest.fixture(scope="module")
def g():
    return mg.chain_graph()


@pytest.fixture(scope="module")
def known_fast(g):
    return mg.certify_mu(g, TAU, protocol="known", variation="fast", method="jensen", rtol=2e-2)


def test_exact_limits(g):
    # chain: cascade of x' = -mu x(t - tau): constant delays mu tau < pi/2, varying mu tau < 3/2
    assert mg.exact_mu_limit(g, TAU, protocol="known") == pytest.approx(math.pi, rel=1e-6)
    assert mg.yorke_mu_limit(g, TAU) == pytest.approx(3.0)
    assert mg.exact_mu_limit(g, TAU, protocol="unknown") == math.inf
    assert mg.exact_tau_limit(g, 0.1153, protocol="unknown") == math.inf
    assert mg.exact_tau_limit(g, 0.1153, protocol="known") == pytest.approx(
        math.pi / (2 * 0.1153), rel=1e-6)


def test_known_protocol_certificate_is_sound(g, known_fast):
    v = known_fast.value
    assert v is not None
    thesis = mg.mu_bar_843(g, TAU)
    # upper bounds in closed form (chain = cascade of x' = -mu x(t - tau)): fast-varying
    # delays need mu tau < 3/2 (Yorke), constant ones mu tau < pi/2
    assert thesis < v < 1.5 / TAU < math.pi / (2 * TAU)
    assert mg.yorke_mu_limit(g, TAU) == pytest.approx(1.5 / TAU)
    assert v > 2.0  # ~80x the thesis's (8.43)


def test_known_protocol_constant_delay_certificate(g):
    b = mg.certify_mu(g, TAU, protocol="known", variation="constant", method="jensen",
                      rtol=5e-2)
    assert b.value is not None and b.value < math.pi / (2 * TAU)  # closed form


def test_unknown_protocol_lk_certificate(g):
    b = mg.certify_mu(g, TAU, protocol="unknown", variation="fast", method="jensen", rtol=5e-2)
    assert b.value is not None and b.value > mg.mu_bar_858(g, TAU)


def test_lk_certificate_file_verifies_and_rejects_tampering(g, known_fast, tmp_path):
    sys = mg.error_system(g, known_fast.value, protocol="known")
    cert = mg.lk_certificate_file(known_fast, sys, title="test")
    path = cert.save(tmp_path / "lk.json")
    loaded = Certificate.load(path)
    assert loaded.verify(mode="exact").ok and loaded.verify(mode="fast").ok
    # graph swapped for one whose -H differs: the tie claim fails
    d = loaded.to_dict()
    adj = g.adjacency.copy()
    adj[2, 1] = 2.0
    d["matrices"]["Adj"] = encode_matrix(adj)
    d["sha256"] = canonical_hash(d)
    forged = Certificate.from_dict(d)
    for mode in ("exact", "fast"):
        rep = forged.verify(mode=mode)
        assert not rep.ok
        assert "error_system_of_graph" in [c.name for c in rep.claims if not c.holds]


def test_lk_certificate_needs_matching_system(g, known_fast):
    other = mg.error_system(g, known_fast.value * 0.5, protocol="known")
    with pytest.raises(InputValueError, match="not the given system"):
        mg.lk_certificate_file(known_fast, other, title="x")
    assert np.isfinite(known_fast.value)
