"""Delay-independent LP certificate of the unknown-delay protocol (positive delay system)."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop import microgrid as mg
from lmicoop.certificate import Certificate, canonical_hash
from lmicoop.delay import DelaySystem
from lmicoop.errors import AssumptionError
from lmicoop.model import Digraph
from lmicoop.verification.exact_matrix import encode_matrix


@pytest.fixture(scope="module")
def cert_file():
    pc = mg.positive_certificate(mg.chain_graph(), 0.1153)
    return mg.positive_certificate_file(pc, title="positive")


@pytest.mark.parametrize("mu", [0.1153, 1.0, 100.0])
def test_any_mu_is_certified(mu):
    pc = mg.positive_certificate(mg.chain_graph(), mu)
    assert np.all(pc.v > 0) and np.all(pc.w > 0)
    assert np.all(pc.v @ pc.M < 0) and np.all(pc.M @ pc.w < 0)
    assert pc.decay_rate(0.5) > 0
    cert = mg.positive_certificate_file(pc, title="t")
    assert cert.verify(mode="exact").ok and cert.verify(mode="fast").ok


def test_saved_certificate_verifies(cert_file, tmp_path):
    loaded = Certificate.load(cert_file.save(tmp_path / "pos.json"))
    names = [c.name for c in loaded.claims]
    assert names == ["error_system_of_graph", "positive_structure", "copositive_lk",
                     "max_separable"]
    assert loaded.verify(mode="exact").ok and loaded.verify(mode="fast").ok


def test_rejected_without_spanning_tree():
    bad = Digraph.from_edges(4, [(0, 1), (1, 2), (3, 4), (4, 3)])  # -H Metzler, not Hurwitz
    assert np.max(np.linalg.eigvals(-bad.H).real) >= -1e-12
    with pytest.raises(AssumptionError, match="not Hurwitz"):
        mg.positive_certificate(bad, 0.1153, check=False)
    with pytest.raises(AssumptionError, match="Assumption 8.2.1"):
        mg.positive_certificate(bad, 0.1153)


def test_rejected_when_not_metzler():
    # signed (antagonistic) coupling: -H has a negative off-diagonal entry
    A0 = -np.eye(2)
    A1 = np.array([[0.0, -0.5], [0.5, 0.0]])
    with pytest.raises(AssumptionError, match="not a positive delay system"):
        mg.certify_positive(DelaySystem(A0, [A1]))
    # the known-delay protocol delays the self term: not positive either
    with pytest.raises(AssumptionError, match="A1\\[0,0\\]"):
        mg.certify_positive(mg.error_system(mg.chain_graph(), 0.1, protocol="known"))


def _forge(cert, **mats):
    d = cert.to_dict()
    for k, v in mats.items():
        d["matrices"][k] = encode_matrix(np.atleast_2d(v))
    d["sha256"] = canonical_hash(d)
    return Certificate.from_dict(d)


@pytest.mark.parametrize("mode", ["exact", "fast"])
def test_tampered_certificates_rejected(cert_file, mode):
    g = mg.chain_graph()
    bad = Digraph.from_edges(4, [(0, 1), (1, 2), (3, 4), (4, 3)])
    # graph without a spanning tree stored instead of the chain
    rep = _forge(cert_file, Adj=bad.adjacency).verify(mode=mode)
    assert not rep.ok and not rep.claims[0].holds
    # the matching (non-Hurwitz) error system stored consistently: the decrease claims fail
    s = mg.error_system(bad, 0.1153, protocol="unknown", check=False)
    mats = {"Adj": bad.adjacency, "A0": s.A0, **{f"A{k}": a for k, a in enumerate(s.Ad, 1)}}
    rep = _forge(cert_file, **mats).verify(mode=mode)
    failed = {c.name for c in rep.claims if not c.holds}
    assert not rep.ok and {"copositive_lk", "max_separable"} <= failed
    # a negative delayed entry: positivity fails
    A1 = mg.error_system(g, 0.1153, protocol="unknown").Ad[0].copy()
    A1[0, 1] = -1e-3
    rep = _forge(cert_file, A1=A1).verify(mode=mode)
    assert "positive_structure" in {c.name for c in rep.claims if not c.holds}
    # a vector entry made non-positive
    v = cert_file.matrix("v").copy()
    v[0, 0] = 0.0
    rep = _forge(cert_file, v=v).verify(mode=mode)
    assert "copositive_lk" in {c.name for c in rep.claims if not c.holds}


def test_large_gain_simulation_agrees():
    # any mu works for (8.46): mu = 20 with Table 8.1 delays still converges
    tr = mg.simulate_linear(mg.chain_graph(), 20.0, mg.table_8_1(), protocol="unknown",
                            y0=[370.0, 372.0, 374.0, 376.0], ref=380.0, t_final=20.0, dt=0.005)
    assert tr.final_error() < 1e-6
    # the known-delay protocol has a true limit: mu = 4 with constant delays 0.48 gives
    # mu tau = 1.92 > pi/2, unstable
    sys = mg.error_system(mg.chain_graph(), 4.0, protocol="known", groups="common")
    from lmicoop.delay import spectral_abscissa

    assert spectral_abscissa(sys, 0.48) > 0
