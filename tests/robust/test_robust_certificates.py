"""Certificates of the robust designs: both verifier modes, round trip, tampering rejected."""

import numpy as np
import pytest

from lmicoop.certificate import Certificate


def _rebuild(cert, **changes):
    mats = {k: cert.matrix(k) for k in cert.matrices}
    for k, fn in changes.items():
        mats[k] = fn(mats[k].copy())
    return Certificate.build(kind=cert.kind, title=cert.title, matrices=mats, claims=cert.claims,
                             problem=cert.problem, provenance=cert.provenance)


@pytest.mark.parametrize("name", ["thesis_state_sym", "thesis_output", "thesis_output_cdf",
                                  "designed_output"])
def test_verifies_in_both_modes(name, request, tmp_path):
    d = request.getfixturevalue(name)
    assert d.verification.ok and d.verification.mode == "exact"
    assert d.certificate.verify(mode="fast").ok
    path = d.certificate.save(tmp_path / "c.json")
    loaded = Certificate.load(path)
    assert loaded.hash_ok and loaded.verify(mode="fast").ok
    assert loaded.kind == f"robust-corp-{d.feedback}"


def test_inflated_eps_rejected(thesis_output):
    cert = thesis_output.certificate
    r = thesis_output.robustness[3]
    bad = _rebuild(cert, eps_4=lambda M: M * 0 + r.eps_exact * 1.01)
    for mode in ("exact", "fast"):
        rep = bad.verify(mode=mode)
        assert not rep.ok and rep.failed == ["robust_margin_4"]
    # a mild inflation that stays below the exact limit may still be provable, never above
    assert r.eps_certified < r.eps_exact


def test_perturbed_lyapunov_entry_rejected(thesis_output):
    cert = thesis_output.certificate

    def flip(M):
        M[0, 0] = -M[0, 0]
        return M

    for name, claim in (("Y_2", "robust_margin_2"), ("XG_1", "perturbed_1_hurwitz"),
                        ("XN_3", "Anc_3_hurwitz"), ("XO", "observer_error_hurwitz")):
        rep = _rebuild(cert, **{name: flip}).verify(mode="fast")
        assert claim in rep.failed, name


def test_tampered_data_rejected(thesis_output):
    cert = thesis_output.certificate

    def gain(M):
        M[0, 0] = 40.0
        return M

    def direction(M):
        M[1, 1] = 5.0
        return M

    rep = _rebuild(cert, K1_1=gain).verify(mode="fast")
    assert {"Anc_1_hurwitz", "perturbed_1_hurwitz", "robust_margin_1"} <= set(rep.failed)
    # the stored direction enters every vertex of the margin claim
    rep = _rebuild(cert, dA_2_0=direction).verify(mode="fast")
    assert "robust_margin_2" in rep.failed
    rep = _rebuild(cert, gamma=lambda M: M + np.eye(4) * 0.5).verify(mode="fast")
    assert "internal_model" in rep.failed


def test_edited_json_detected(thesis_output, tmp_path):
    import json

    path = thesis_output.certificate.save(tmp_path / "c.json")
    data = json.loads(path.read_text())
    data["matrices"]["eps_3"]["data"][0] = "100"
    path.write_text(json.dumps(data))
    loaded = Certificate.load(path)
    assert not loaded.hash_ok
    rep = loaded.verify(mode="fast")
    assert not rep.ok and "robust_margin_3" in rep.failed
