"""Kind matrix-instability (issue 15): an eigenvalue with Re s > 0 enclosed rigorously (the
delay-free case of delay_char), and every falsification rejected: a moved root, an edited
matrix, a box without the eigenvalue, an eigenvalue on the wrong side."""

from __future__ import annotations

import json

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.delay.refute import matrix_instability_certificate
from lmicoop.errors import CertificateError

SPIRAL = np.array([[0.1, 1.0], [-1.0, 0.1]])  # eigenvalues 0.1 +- 1j


@pytest.fixture(scope="module")
def spiral():
    return matrix_instability_certificate(SPIRAL, name="unstable spiral")


def _forged(cert, name, values):
    d = json.loads(cert.to_json())
    d["matrices"][name]["data"] = [float(v).hex() for v in np.ravel(values)]
    d["sha256"] = canonical_hash(d)
    return lc.Certificate.from_json(json.dumps(d))


def _status(cert, mode="exact"):
    return cert.verify(mode=mode)["matrix_unstable"].status


def test_eigenvalue_is_proved(spiral):
    assert spiral.certificate.kind == "matrix-instability"
    assert spiral.root == pytest.approx(0.1 + 1j, abs=1e-12)
    assert 0 < spiral.growth <= 0.1
    for mode in ("exact", "fast", "auto"):
        assert spiral.certificate.verify(mode=mode).ok
    back = lc.Certificate.from_json(spiral.certificate.to_json())
    assert back.verify().ok


@pytest.mark.parametrize("mode", ["exact", "fast"])
def test_falsifications_are_rejected(spiral, mode):
    cert = spiral.certificate
    (rl, rh), (il, ih) = cert.matrix("box")
    # a moved root: the box shifted off the eigenvalue
    assert _status(_forged(cert, "box", [[rl, rh], [il + 1e-3, ih + 1e-3]]), mode) == "fails"
    # a box without any eigenvalue
    assert _status(_forged(cert, "box", [[0.5, 0.6], [0.5, 0.6]]), mode) == "fails"
    # an edited matrix: the eigenvalues move to -0.1 +- 1j (the box now holds none)
    assert _status(_forged(cert, "A", SPIRAL - 0.2 * np.eye(2)), mode) == "fails"


def test_wrong_side_and_bad_input():
    with pytest.raises(CertificateError, match="no eigenvalue with Re s > 0"):
        matrix_instability_certificate(SPIRAL - 0.2 * np.eye(2))
    with pytest.raises(CertificateError, match="Krawczyk"):
        matrix_instability_certificate([[1.0, 1.0], [0.0, 1.0]])  # a Jordan block
    with pytest.raises(lc.errors.DimensionError):
        matrix_instability_certificate([[1.0, 2.0]])
    # a genuine eigenvalue with Re s < 0 inside the box: the margin Re s >= m > 0 is refuted
    from fractions import Fraction

    from lmicoop.verification.roots import decide_delay_root

    M = [[Fraction(-1, 10), Fraction(1)], [Fraction(-1), Fraction(-1, 10)]]
    box = (Fraction(-11, 100), Fraction(-9, 100), Fraction(99, 100), Fraction(101, 100))
    assert decide_delay_root([M], [], box, Fraction(1, 10**9)).status == "refuted"
