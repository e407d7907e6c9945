"""Structured certificates: verify, reject falsified ones, agree with the dense ch. 2 one."""

import json

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.errors import CertificateFormatError, InputValueError
from lmicoop.scale import StructuredCertificate, design_corp_large, load_certificate
from lmicoop.scale.generators import random_large_problem
from lmicoop.verification.exact_matrix import encode_matrix


@pytest.fixture(scope="module")
def ch2_struct():
    return design_corp_large(lc.examples.ch2_problem())


@pytest.fixture(scope="module")
def big():
    p = random_large_problem(300, seed=3, passive_fraction=0.25)
    return design_corp_large(p, verify_mode="fast")


def _edit(cert, fn):
    d = cert.to_dict()
    fn(d)
    return StructuredCertificate.from_dict(json.loads(json.dumps(d)))


def test_ch2_structured_verifies_and_agrees_with_dense(ch2_struct, ch2_state_design):
    s, dense = ch2_struct, ch2_state_design
    assert s.verification.ok and dense.verification.ok
    true_decay = -np.max(np.linalg.eigvals(dense.closed_loop).real)
    # both certify Hurwitz with decay rates below the true one
    assert 0 < s.decay_rate <= true_decay
    assert 0 < dense.decay_rate <= true_decay
    # decay rates consistent: the structured rate is within a factor 2 of the dense one
    assert 0.5 * dense.decay_rate <= s.decay_rate <= 2 * dense.decay_rate
    # exact mode on the structured certificate as well
    assert s.certificate.verify(mode="exact").ok
    assert {c.name for c in s.verification.claims} >= {
        "observer_active_lyapunov", "observer_passive_lyapunov", "observer_triangular",
        "closed_loop_cascade"}


def test_ch2_output_feedback():
    d = design_corp_large(lc.examples.ch2_problem(), feedback="output")
    assert d.verification.ok
    assert "H_0_stabilizes" in [c.name for c in d.verification.claims]


def test_large_certificate_fast_and_auto(big):
    assert big.verification.ok
    rep = big.certificate.verify(mode="auto")
    assert rep.ok
    big_rows = [k for c in rep.claims for k in c.constraints if k.size[0] > 400]
    assert big_rows and all("sparse" in k.method for k in big_rows)


@pytest.mark.parametrize("mode", ["fast", "auto"])
def test_inflated_decay_is_rejected(big, mode):
    a = big.certificate.matrix("alpha_a")[0, 0]

    def f(d):
        d["matrices"]["alpha_a"] = encode_matrix(np.array([[4 * a / 0.9]]))
    bad = _edit(big.certificate, f)
    rep = bad.verify(mode=mode)
    assert not rep.ok and not bad.hash_ok
    assert "observer_active_lyapunov" in rep.failed


def test_edited_graph_is_rejected(big):
    p = big.problem
    act, pas = p.active, p.passive

    def f(d):  # an active agent now listens to a passive one: M is no longer triangular
        A = d["sparse_matrices"]["Adj"]
        A["rows"].append(act[0])
        A["cols"].append(pas[0])
        A["data"].append("1")
    bad = _edit(big.certificate, f)
    rep = bad.verify(mode="fast")
    assert "observer_triangular" in rep.failed


def test_perturbed_lyapunov_matrix_is_rejected(ch2_struct):
    def f(d):
        d["matrices"]["P"] = encode_matrix(-np.eye(4))
    bad = _edit(ch2_struct.certificate, f)
    for mode in ("exact", "fast"):
        rep = bad.verify(mode=mode)
        assert "observer_active_lyapunov" in rep.failed


def test_json_roundtrip_and_loaders(ch2_struct, tmp_path):
    path = ch2_struct.certificate.save(tmp_path / "c.json")
    c2 = load_certificate(path)
    assert isinstance(c2, StructuredCertificate) and c2.hash_ok
    assert c2.verify().ok
    with pytest.raises(CertificateFormatError, match="certificate_version"):
        lc.Certificate.load(path)
    (tmp_path / "bad.json").write_text('{"certificate_version": "structured-1.0"}')
    with pytest.raises(CertificateFormatError):
        load_certificate(tmp_path / "bad.json")


def test_unknown_option_and_types(ch2):
    with pytest.raises(InputValueError, match="unknown option"):
        design_corp_large(ch2, bogus=1)
    from lmicoop.scale import LargeCORP

    L = LargeCORP.from_corp(ch2)
    assert len(L.types) == 3 and L.N == 4
    assert L.active == ch2.active and L.passive == ch2.passive
    assert np.allclose(L.zeta, ch2.zeta)
