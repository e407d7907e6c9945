"""Instability certificates of delay systems (issue 15): a verified root with Re s > 0, and
every falsification rejected (moved root, edited matrix or delay, a box without a root, a
root on the wrong side)."""

import copy
import json
from fractions import Fraction

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.delay import DelaySystem, exact_delay_margin, rightmost_roots
from lmicoop.delay.refute import delay_instability_certificate, instability_above
from lmicoop.verification.roots import decide_delay_root

EX1 = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])


@pytest.fixture(scope="module")
def ex1_unstable():
    return delay_instability_certificate(EX1, 6.18)


def _rehash(d):
    d["sha256"] = canonical_hash(d)
    return lc.Certificate.from_json(json.dumps(d))


def _set(d, name, values):
    d["matrices"][name]["data"] = [float(v).hex() for v in np.ravel(values)]


def _claim(rep):
    return rep["delay_unstable"]


def test_certificate_proves_a_root_right_of_the_axis(ex1_unstable):
    r = ex1_unstable
    assert r.certificate.kind == "delay-instability"
    assert r.root.real > 0 and r.growth > 0 and r.growth <= r.root.real
    # the root is a root: the float characteristic matrix is singular there
    sv = np.linalg.svd(EX1.characteristic_matrix(r.root, 6.18), compute_uv=False)
    assert sv[-1] < 1e-10 * sv[0]
    for mode in ("exact", "fast", "auto"):
        rep = r.certificate.verify(mode=mode)
        assert rep.ok and _claim(rep).constraints[0].status == "proved"


def test_unstable_only_above_the_margin():
    hstar = exact_delay_margin(EX1)
    with pytest.raises(lc.CertificateError, match="no characteristic root with Re s > 0"):
        delay_instability_certificate(EX1, 0.999 * hstar)
    res, tried = instability_above(lambda h: (EX1, h, None), hstar)
    assert res is not None and hstar < res.h <= hstar * (1 + 1e-5)
    assert tried[-1]["certified"]


def test_moved_root_is_rejected(ex1_unstable):
    d = ex1_unstable.certificate.to_dict()
    (rl, rh), (il, ih) = ex1_unstable.certificate.matrix("box")
    _set(d, "box", [[rl, rh], [il + 1e-3, ih + 1e-3]])
    rep = _rehash(d).verify()
    assert not rep.ok and _claim(rep).status == "fails"
    assert "nonsingular" in _claim(rep).constraints[0].detail


@pytest.mark.parametrize("what", ["A0", "A1", "h"])
def test_edited_data_is_rejected(ex1_unstable, what):
    """(entry (1, 1): the unstable root belongs to the factor s + 0.9 + e^{-s h} of the
    triangular Ex1; an edit of the other factor leaves the claim true, and it still verifies)"""
    d = ex1_unstable.certificate.to_dict()
    M = ex1_unstable.certificate.matrix(what).copy()
    M.flat[-1] *= 1.001
    _set(d, what, M)
    rep = _rehash(d).verify()
    assert not rep.ok and _claim(rep).status == "fails", rep.summary()


def test_box_without_a_root_is_rejected(ex1_unstable):
    d = ex1_unstable.certificate.to_dict()
    _set(d, "box", [[0.5, 0.6], [2.0, 2.1]])  # a box of size 0.1 far from every root
    rep = _rehash(d).verify()
    assert _claim(rep).status == "fails" and rep.exit_code == 1


def test_root_on_the_wrong_side_is_rejected(ex1_unstable):
    """A genuine root, but with Re s < 0 (h below the margin): the claim Re s >= margin > 0
    is refuted (edited h and box, margin kept), also directly by the decider."""
    h = 6.0
    s = rightmost_roots(EX1, h, count=2)
    s = complex(s[0].real, abs(s[0].imag))
    assert s.real < 0
    w = 1e-9
    d = ex1_unstable.certificate.to_dict()
    _set(d, "h", [[h]])
    _set(d, "box", [[s.real - w, s.real + w], [s.imag - w, s.imag + w]])
    rep = _rehash(d).verify()
    assert _claim(rep).status == "fails"
    mats = [[[Fraction(float(x)) for x in row] for row in M] for M in (EX1.A0, EX1.Ad[0])]
    box = tuple(Fraction(x) for x in (s.real - w, s.real + w, s.imag - w, s.imag + w))
    assert decide_delay_root(mats, [Fraction(h)], box, Fraction(1, 10**12)).status == "refuted"
    # the same box with a margin below Re s: the root is proved (the decider is not biased)
    assert decide_delay_root(mats, [Fraction(h)], box,
                             Fraction(s.real - 1e-6)).status == "proved"


def test_inflated_growth_rate_is_rejected(ex1_unstable):
    d = ex1_unstable.certificate.to_dict()
    d["claims"][0]["constraints"][0]["margin"] = float(2 * ex1_unstable.root.real).hex()
    rep = _rehash(d).verify()
    assert _claim(rep).status == "fails"


def test_special_op_and_sense_must_go_together(ex1_unstable):
    base = ex1_unstable.certificate.to_dict()
    d = copy.deepcopy(base)
    d["claims"][0]["constraints"][0]["sense"] = ">"
    with pytest.raises(lc.CertificateFormatError, match="delay_char"):
        _rehash(d)
    d = copy.deepcopy(base)
    d["claims"][0]["constraints"][0]["expr"] = {"op": "mat", "name": "A0"}
    with pytest.raises(lc.CertificateFormatError, match="needs an expression with op"):
        _rehash(d)
    d = copy.deepcopy(base)
    con = d["claims"][0]["constraints"][0]
    con["expr"], con["sense"] = {"op": "neg", "arg": con["expr"]}, ">"
    with pytest.raises(lc.CertificateFormatError, match="only allowed at the root"):
        _rehash(d)
    d = copy.deepcopy(base)
    d["claims"][0]["constraints"][0]["expr"]["tau"] = []
    with pytest.raises(lc.CertificateFormatError, match="delay_char"):
        _rehash(d)


def test_cli_verify_exit_codes(ex1_unstable, tmp_path):
    from lmicoop.cli import main

    p = ex1_unstable.certificate.save(tmp_path / "u.json")
    assert main(["verify", str(p)]) == 0
    d = ex1_unstable.certificate.to_dict()
    _set(d, "A1", -ex1_unstable.certificate.matrix("A1"))
    bad = _rehash(d).save(tmp_path / "bad.json")
    assert main(["verify", str(bad)]) == 1
