"""Stability for every constant delay of an interval (kind delay-interval-stability, issue 14)."""

import copy
import math
from fractions import Fraction

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.certificate import canonical_hash
from lmicoop.delay import DelaySystem, benchmarks, certify_interval
from lmicoop.delay.interval import _cover
from lmicoop.delay.spectrum import spectral_abscissa, stability_windows
from lmicoop.verification import delay_interval as V

SCALAR = DelaySystem([[0.0]], [[[-1.0]]], name="x' = -x(t - h)")  # stable iff h < pi/2


def _reverify(d):
    d["sha256"] = canonical_hash(d)
    return lc.Certificate.from_dict(d).verify(mode="exact")["interval_stable"]


def d_shape(d):
    return d["matrices"]["tree"]["shape"]


def _tree(d):
    return d["matrices"]["tree"]["data"]


@pytest.fixture(scope="module")
def scalar_cert():
    return certify_interval(SCALAR, 0.0, 1.5)


def test_scalar_window_up_to_pi_over_2(scalar_cert):
    r = scalar_cert
    assert r.h_lo == 0.0 and r.h_hi == 1.5 < math.pi / 2
    assert r.verify("exact").ok and r.verify("fast").ok
    assert r.boxes >= 1 and r.exact_worst_decay > 0
    assert r.omega >= 1.0  # ||A0|| + ||A1|| = 1 bounds |w| of any root on the axis
    assert "boxes" in r.summary() and r.to_dict()["certificate"]["kind"] == \
        "delay-interval-stability"
    with pytest.raises(lc.CertificateError, match="not stable"):
        certify_interval(SCALAR, 0.0, 1.6)  # pi/2 = 1.5708 lies inside
    tight = certify_interval(SCALAR, 0.0, 1.5707)  # within 1e-4 of the exact end pi/2
    assert tight.verify("exact").ok and math.pi / 2 - tight.h_hi < 1e-4


def test_stretching_the_interval_over_the_crossing_is_rejected(scalar_cert):
    d = scalar_cert.certificate.to_dict()
    d["matrices"]["h_hi"]["data"] = ["8/5"]  # [0, 1.6] holds h = pi/2: a root on the axis
    assert not _reverify(copy.deepcopy(d)).holds
    # the producer cannot cover it either: the box at the crossing is never proved
    with pytest.raises(lc.CertificateError, match="cross"):
        data = V.IntervalData([[[Fraction(0)]], [[Fraction(-1)]]], [Fraction(1)], Fraction(0))
        _cover(data, Fraction(1), Fraction(1), Fraction(2), 5000)


def test_edited_matrix_with_a_crossing_inside_is_rejected(scalar_cert):
    d = scalar_cert.certificate.to_dict()
    d["matrices"]["A1"]["data"] = ["-6/5"]  # x' = -1.2 x(t - h): crossing at 1.309 < 1.5
    res = _reverify(d)
    assert not res.holds and res.constraints[0].status in ("unknown", "refuted")


def test_a_removed_box_or_a_gap_in_the_cover_is_rejected():
    r = certify_interval(benchmarks.example_B(), 0.12, 1.70)
    base = r.certificate.to_dict()
    assert r.boxes > 10
    codes = [int(x) for x in _tree(base)]
    last = max(i for i, c in enumerate(codes) if c == V.LEAF)
    assert d_shape(base) == [1, len(codes)]  # one row: a small tree
    d = copy.deepcopy(base)
    del _tree(d)[last]  # the last box removed
    d["matrices"]["tree"]["shape"] = [1, len(codes) - 1]
    res = _reverify(d)
    assert res.constraints[0].status == "refuted" and "uncovered" in res.constraints[0].detail
    d = copy.deepcopy(base)
    _tree(d)[last] = str(V.PAD)  # the same box blanked out
    assert _reverify(d).constraints[0].status == "refuted"
    d = copy.deepcopy(base)
    first_split = codes.index(V.SPLIT_OMEGA) if V.SPLIT_OMEGA in codes else codes.index(
        V.SPLIT_H)
    _tree(d)[first_split] = str(V.LEAF)  # a split turned into one big box: entries left over
    assert not _reverify(d).holds
    d = copy.deepcopy(base)
    _tree(d)[0] = "7"
    assert _reverify(d).constraints[0].status == "refuted"
    d = copy.deepcopy(base)  # the cover stops below the root bound
    d["matrices"]["omega"]["data"] = ["1/2"]
    res = _reverify(d)
    assert res.constraints[0].status == "refuted" and "root bound" in res.constraints[0].detail
    d = copy.deepcopy(base)  # h0 outside the interval
    d["matrices"]["h0"]["data"] = ["2"]
    assert _reverify(d).constraints[0].status == "refuted"


def test_window_away_from_zero_and_the_count_at_an_unstable_point():
    """PIETOOLS B: stable exactly on (0.100168, 1.717858); unstable below."""
    sys = benchmarks.example_B()
    (a, b), = stability_windows(sys, 3.0)
    r = certify_interval(sys, a + 0.01, b - 0.01)
    assert r.verify("exact").ok
    # the argument principle counts the unstable pair at h = 0.05 (one pair: 2 roots)
    exact = [[[Fraction(x) for x in row] for row in M] for M in (sys.A0, *sys.Ad)]
    h = Fraction(1, 20)
    data = V.IntervalData(exact, [Fraction(1)], Fraction(0))
    R = V.root_bound(data, h)
    tree, _ = _cover(data, R, h, h, 5000)
    dec = V.decide_interval_stability(exact, [Fraction(1)], h, h, h, R,
                                      [int(x) for x in tree.ravel()], Fraction(0))
    assert dec.status == "refuted" and "2 root(s)" in dec.detail
    assert spectral_abscissa(sys, 0.05) > 0


def test_decay_rate_certificate_and_an_inflated_rate_fails():
    r = certify_interval(SCALAR, 0.2, 1.2, decay=0.1)
    assert r.decay == 0.1 and r.exact_worst_decay > 0.1 and r.verify("exact").ok
    worst = min(-spectral_abscissa(SCALAR, h) for h in np.linspace(0.2, 1.2, 41))
    assert worst > 0.1
    d = r.certificate.to_dict()
    d["claims"][0]["constraints"][0]["margin"] = "1"  # decay 1 > the true worst decay
    assert not _reverify(d).holds
    with pytest.raises(lc.CertificateError, match="decay rate"):
        certify_interval(SCALAR, 0.2, 1.2, decay=1.0)


def test_bad_input_is_refused():
    with pytest.raises(lc.InputValueError, match="h_lo <= h_hi"):
        certify_interval(SCALAR, 1.0, 0.5)
    with pytest.raises(lc.InputValueError):
        certify_interval(SCALAR, 0.0, 1.0, decay=-1)
    with pytest.raises(lc.InputValueError, match="DelaySystem"):
        certify_interval([[0.0]], 0.0, 1.0)


def test_blocks_of_the_joint_sparsity_pattern():
    """Delta splits where no A_k couples two index sets (weak components, either direction)."""
    from fractions import Fraction as F

    from lmicoop.verification.delay_interval import _components

    A0 = [[F(1), F(0), F(0)], [F(0), F(2), F(0)], [F(5), F(0), F(3)]]   # 2 -> 0 coupled
    A1 = [[F(0), F(0), F(0)], [F(0), F(1), F(0)], [F(0), F(0), F(0)]]
    assert _components([A0, A1]) == [[0, 2], [1]]
    A1[1][0] = F(1)                                                       # 1 -> 0: one block
    assert _components([A0, A1]) == [[0, 1, 2]]
