"""Exact margins along one uncertainty direction (issue 15, item 3): the guardian map decides
"Hurwitz on the whole segment" exactly; both sides are certified and every tampering fails."""

import json
import math
from fractions import Fraction

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.robust.segment import segment_certificate, segment_margin
from lmicoop.verification.segment import (
    bialternate_sum,
    decide_segment,
    guardian_polynomial,
    hurwitz_exact,
    roots_in,
)

# A(t) = [[-1, 2], [t, t - 3]]: det = 3 - 3t, trace = t - 4 -> first loss at t = 1 exactly
A_EX = np.array([[-1.0, 2.0], [0.0, -3.0]])
D_EX = np.array([[0.0, 0.0], [1.0, 1.0]])
# A(t) = [[-1, t], [2 - t, -1]]: eigenvalues -1 +- sqrt(t (2 - t)): touches 0 at t = 1 only
A_TAN = np.array([[-1.0, 0.0], [2.0, -1.0]])
D_TAN = np.array([[0.0, 1.0], [-1.0, 0.0]])


def _q(M):
    return [[Fraction(float(x)) for x in r] for r in np.asarray(M)]


def _rehash(d):
    d["sha256"] = canonical_hash(d)
    return lc.Certificate.from_json(json.dumps(d))


def test_bialternate_sum_eigenvalues():
    rng = np.random.default_rng(3)
    M = rng.standard_normal((5, 5))
    B = np.array([[float(x) for x in r] for r in bialternate_sum(_q(M))])
    ev = np.linalg.eigvals(M)
    pairs = [ev[i] + ev[j] for i in range(5) for j in range(i)]
    assert np.allclose(np.poly(pairs).real, np.poly(B), atol=1e-9)


def test_guardian_and_sturm_exact():
    nu = guardian_polynomial(_q(A_EX), _q(D_EX))
    # det(A(t)) = 3 - 3t, det(bialternate) = trace = t - 4
    assert [Fraction(int(c.p), int(c.q)) for c in nu.coeffs()] == [-12, 15, -3]
    assert roots_in(nu, Fraction(0), Fraction(1)) == 1
    assert roots_in(nu, Fraction(0), Fraction(999, 1000)) == 0
    assert roots_in(nu, Fraction(1), Fraction(4)) == 2
    assert hurwitz_exact(_q(A_EX)) and not hurwitz_exact(_q(A_EX + D_EX))
    assert not hurwitz_exact([[Fraction(0), Fraction(1)], [Fraction(-1), Fraction(0)]])


def test_margin_brackets_the_exact_root():
    m = segment_certificate(A_EX, D_EX, eps_max=10.0)
    assert m.certified < 1.0 < m.refuted and m.gap < 1e-8 and m.pointwise
    rep = m.certificate.verify(mode="exact")
    assert rep.ok and len(rep.claims) == 2
    for mode in ("fast", "auto"):
        assert m.certificate.verify(mode=mode).ok


def test_tampered_segment_certificates_fail():
    m = segment_certificate(A_EX, D_EX, eps_max=10.0)
    base = m.certificate.to_dict()
    d = json.loads(json.dumps(base))
    d["matrices"]["eps"]["data"] = ["1"]  # the root itself: A(1) is singular
    assert not _rehash(d).verify()["hurwitz_on_segment"].holds
    d = json.loads(json.dumps(base))
    d["matrices"]["tb"]["data"] = ["999/1000"]  # the refutation moved below the root
    assert not _rehash(d).verify()["unstable_beyond"].holds
    d = json.loads(json.dumps(base))
    d["matrices"]["D"]["data"][2] = "2"  # a faster direction: the root moves to t = 1/2
    rep = _rehash(d).verify()
    assert not rep["hurwitz_on_segment"].holds and rep.exit_code == 1


def test_tangential_crossing_is_refuted_on_an_interval():
    """The eigenvalue touches 0 at t = 1 and returns: no rational point beyond is unstable,
    but the interval between the brackets holds a non-Hurwitz point (proved exactly)."""
    m = segment_certificate(A_TAN, D_TAN, eps_max=1.5)
    assert m.certified < 1.0 < m.refuted and not m.pointwise
    assert m.certificate.verify().ok
    assert decide_segment(_q(A_TAN), _q(D_TAN), Fraction(11, 10), Fraction(3, 2),
                          "segment-hurwitz").status == "proved"  # Hurwitz again beyond


def test_unstable_start_is_rejected():
    with pytest.raises(lc.AssumptionError, match="not Hurwitz"):
        segment_margin(A_EX + D_EX, D_EX)


def test_ch3_output_cdf_gap_below_one_percent(thesis_output_cdf):
    """The case where the common Lyapunov matrix reaches only 0.467 of the exact limit: the
    guardian decision certifies the exact limit (to the neighbouring double) and refutes just
    beyond (the float limit of the eigenvalue path agrees to 1e-9)."""
    d = thesis_output_cdf
    for r in d.robustness:
        seg = r.segment
        assert seg is not None and seg.refuted is not None
        assert seg.certified * (1 - 1e-9) <= r.eps_exact <= seg.refuted * (1 + 1e-9)
        assert seg.gap <= 1e-2 and r.eps_lower == seg.certified
        assert r.eps_certified / r.eps_exact < 0.5  # the LMI side, for comparison
        assert d.verification[f"seg_{r.agent}_hurwitz_on_segment"].holds
        assert d.verification[f"seg_{r.agent}_unstable_beyond"].holds
    assert d.eps_lower == min(r.segment.certified for r in d.robustness)
    assert "refuted eps" in d.summary()


def test_ch3_symmetric_state_two_sided(thesis_state_sym):
    for r in thesis_state_sym.robustness:
        seg = r.segment
        assert seg.low == -1 and seg.gap <= 1e-2
        assert seg.certified * (1 - 1e-9) <= r.eps_exact <= seg.refuted * (1 + 1e-9)


def test_ch3_no_crossing_nothing_refuted(thesis_state):
    for r in thesis_state.robustness:
        assert r.segment.refuted is None and r.segment.certified == 10.0
        assert math.isinf(r.eps_exact)
