"""Rigorous expm enclosures and the expm op of certificate expressions."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from scipy.linalg import expm

from lmicoop.certificate import Certificate
from lmicoop.claims import Claim, Constraint
from lmicoop.errors import CertificateFormatError
from lmicoop.verification import expr as E
from lmicoop.verification import expr_float as EF
from lmicoop.verification.exact_matrix import ExactMatrix
from lmicoop.verification.rigorous_expm import (
    expm_enclosure,
    monodromy_enclosure,
    spectral_radius_bounds,
)


def test_rotation_is_enclosed():
    w, t = 2.0, Fraction(1, 3)
    C, R = expm_enclosure([[0, -w], [w, 0]], t)
    c, s = math.cos(2 / 3), math.sin(2 / 3)
    assert np.all(np.abs(C - np.array([[c, -s], [s, c]])) <= R + 1e-16)
    assert R.max() < 1e-16  # the rounding of the center to doubles dominates


def test_enclosure_contains_scipy_and_ball_inputs():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 5))
    C, R = expm_enclosure(A, "0.7")
    assert np.all(np.abs(C - expm(0.7 * A)) <= R + 1e-13 * np.abs(C).max())
    Cb, Rb = expm_enclosure(A, 1, radius=np.full((5, 5), 1e-6))
    assert np.all(Rb >= 1e-7)  # a ball input widens the enclosure
    Ap = A + 1e-6 * np.sign(rng.normal(size=(5, 5)))
    assert np.all(np.abs(expm(Ap) - Cb) <= Rb)


def test_spectral_radius_bounds():
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    B = monodromy_enclosure([A, A.T], [0.5, "1/3"])
    lo, hi = spectral_radius_bounds(B)
    rho = max(abs(np.linalg.eigvals(expm(A.T / 3) @ expm(A * 0.5))))
    assert lo <= rho <= hi and hi - lo < 1e-12


def test_expm_op_shape_and_errors():
    env = {"A": ExactMatrix.from_floats(np.array([[0.0, 1.0], [0.0, 0.0]])),
           "B": ExactMatrix.from_floats(np.ones((2, 3)))}
    shapes = {k: v.shape for k, v in env.items()}
    assert E.infer_shape(E.expm(E.mat("A"), "1/2"), shapes) == (2, 2)
    with pytest.raises(CertificateFormatError, match="square"):
        E.infer_shape(E.expm(E.mat("B")), shapes)
    with pytest.raises(CertificateFormatError, match="'t'"):
        E.infer_shape({"op": "expm", "arg": E.mat("A"), "t": 1}, shapes)
    with pytest.raises(CertificateFormatError, match="no exact rational value"):
        E.eval_exact(E.expm(E.mat("A")), env)
    C, R = EF.eval_ball(E.matmul(E.T(E.expm(E.mat("A"))), E.expm(E.mat("A"))), env)
    V, Ev = EF.eval_float(E.matmul(E.T(E.expm(E.mat("A"))), E.expm(E.mat("A"))), env)
    exact = np.array([[1.0, 1.0], [1.0, 2.0]])  # e^{A^T} e^{A} for the nilpotent A
    assert np.all(np.abs(C.to_float() - exact) <= R + 1e-15)
    assert np.all(np.abs(V - exact) <= Ev)
    assert E.contains_expm(E.add(E.eye(2), E.expm(E.mat("A")))) and not E.contains_expm(E.eye(2))


def _cert(margin: str, sense: str = ">"):
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    # expm(A)^T expm(A) - 0.1 I has eigenvalues (3 +- sqrt 5)/2 - 0.1 = 0.2820, 2.5180
    tree = E.sub(E.matmul(E.T(E.expm(E.mat("A"))), E.expm(E.mat("A"))),
                 E.scale("1/10", E.eye(2)))
    claim = Claim("c", "test", "expm claim", (Constraint("k", tree, sense, margin),))
    return Certificate.build(kind="test-expm", title="t", matrices={"A": A}, claims=[claim])


@pytest.mark.parametrize("mode", ["exact", "fast"])
def test_verifier_proves_and_rejects_expm_claims(mode):
    assert _cert("0.28").verify(mode=mode).ok
    assert not _cert("0.29").verify(mode=mode).ok  # the true margin is 0.2820
    assert not _cert("0.1", "<").verify(mode=mode).ok
