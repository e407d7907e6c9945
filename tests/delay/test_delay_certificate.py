"""Certificates of delay bounds: built, verified, saved, re-checked, and tampering caught."""

import json

import numpy as np
import pytest

import lmicoop.delay as dl
from lmicoop.certificate import Certificate, canonical_hash
from lmicoop.cli import main as cli_main
from lmicoop.delay import bound
from lmicoop.delay import lk as D
from lmicoop.errors import CertificateError
from lmicoop.verification.numbers import parse_number


@pytest.fixture(scope="module")
def jensen(ex1):
    return dl.certify_max_delay(ex1, method="jensen", rtol=1e-3)


@pytest.fixture(scope="module")
def gain_bound(ex1):
    def family(mu):
        return dl.DelaySystem(ex1.A0, [mu * ex1.Ad[0]], name="Ex1 scaled")

    return dl.certify_max_gain(family, 3.0, mu_min=0.1, mu_max=2.0, method="wirtinger",
                               rtol=1e-2)


def test_public_aliases(jensen, gain_bound):
    assert jensen.h == jensen.value and jensen.certificate is not None
    assert isinstance(jensen.certificate, Certificate)
    assert jensen.certificate.kind == "delay-max-h"
    assert gain_bound.mu == gain_bound.gain and gain_bound.mu is not None
    assert gain_bound.certificate.kind == "delay-max-gain"
    assert gain_bound.h == 3.0


def test_certificate_content(jensen):
    cert = jensen.certificate
    assert parse_number(cert.claims[0].values["h"]) == jensen.h
    assert float(cert.matrix("h")[0, 0]) == jensen.h
    assert {"A0", "A1", "h", "P", "S1", "R1"} <= set(cert.matrices)
    prob = cert.problem
    assert prob["method"] == "jensen" and prob["variation"] == "constant"
    assert prob["system"]["n"] == 2 and len(prob["steps"]) == len(jensen.steps)
    assert "solver_attempts_at_certified_point" in cert.provenance
    assert cert.provenance["solver_attempts_at_certified_point"][0]["status"] == "optimal"


def test_round_trip_and_both_modes(jensen, gain_bound, tmp_path):
    for b in (jensen, gain_bound):
        path = b.certificate.save(tmp_path / f"{b.parameter}.json")
        back = Certificate.load(path)
        assert back.hash_ok and back.to_dict() == b.certificate.to_dict()
        for mode in ("exact", "fast"):
            rep = back.verify(mode=mode)
            assert rep.ok, rep.summary()
        assert cli_main(["verify", str(path)]) == 0


def _rewrite(path, edit):
    data = json.loads(path.read_text())
    edit(data)
    data["sha256"] = canonical_hash(data)
    path.write_text(json.dumps(data))


@pytest.mark.parametrize("factor", [1.05, 2.0])
def test_raised_bound_fails(jensen, tmp_path, factor):
    """Raise h by hand (the matrix h the trees use, and the claim's value): exit 1."""
    path = jensen.certificate.save(tmp_path / "cert.json")
    raised = factor * jensen.h

    def edit(d):
        d["matrices"]["h"]["data"] = [raised.hex()]
        d["claims"][0]["values"]["h"] = raised.hex()

    _rewrite(path, edit)
    assert cli_main(["verify", str(path)]) == 1
    rep = Certificate.load(path).verify(mode="exact")
    assert not rep.ok and rep.failed == ["delay_stability"]


def test_raised_delay_in_rebuilt_trees_fails(ex1, jensen, tmp_path):
    """Replace the trees by those of the LMI at a larger h, keeping the decision matrices."""
    prog = D.delay_lmi_program(ex1, 1.02 * jensen.h, method="jensen")
    path = jensen.certificate.save(tmp_path / "cert.json")
    trees = {lmi.name: lmi.tree() for lmi in prog.lmis}

    def edit(d):
        d["matrices"]["h"]["data"] = [float(prog.data["h"][0, 0]).hex()]
        for con in d["claims"][0]["constraints"]:
            con["expr"] = trees[con["name"]]

    _rewrite(path, edit)
    assert cli_main(["verify", str(path)]) == 1


def test_edited_decision_matrix_fails(jensen, tmp_path):
    path = jensen.certificate.save(tmp_path / "cert.json")

    def edit(d):
        vals = d["matrices"]["R1"]["data"]
        d["matrices"]["R1"]["data"] = [(0.01 * float.fromhex(v)).hex() for v in vals]

    _rewrite(path, edit)
    assert cli_main(["verify", str(path)]) == 1


def test_unedited_but_rehashed_file_still_fails_hash(jensen, tmp_path):
    path = jensen.certificate.save(tmp_path / "cert.json")
    data = json.loads(path.read_text())
    data["claims"][0]["values"]["h"] = (2 * jensen.h).hex()  # no new hash
    path.write_text(json.dumps(data))
    assert cli_main(["verify", str(path)]) == 3


def test_uncertified_bound_has_no_certificate(ex1):
    b = dl.certify_delay(ex1, 6.5, method="jensen")
    assert not b.certified and b.certificate is None


def test_certificate_that_does_not_verify_raises(ex1, monkeypatch):
    """A point that passes the point check but whose certificate does not verify is an error."""
    real = bound._build_certificate

    def spoil(bound, system, point, kind, search):
        bad = dict(bound.decision)
        bad["R1"] = -np.eye(2)
        from dataclasses import replace

        return real(replace(bound, decision=bad), system, point, kind, search)

    monkeypatch.setattr(bound, "_build_certificate", spoil)
    with pytest.raises(CertificateError):
        dl.certify_delay(ex1, 2.0, method="jensen")


def test_multi_delay_and_decoupled_certificates_verify_fast(thesis):
    s = thesis.observer_error(0.06)
    b = dl.certify_delay(s, 0.3, variation="fast", method="jensen")
    assert b.certified and b.certificate.kind == "delay-at-h"
    assert b.certificate.verify(mode="fast").ok
