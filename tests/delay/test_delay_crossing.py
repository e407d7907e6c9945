"""Verified crossings (omega, h) behind the exact delay margin (issue 15, item 2): Krawczyk in
R^{2n} where the crossing is simple, the floating-point value labelled as such otherwise."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from lmicoop import microgrid as mg
from lmicoop.delay import DelaySystem, bracket_max_delay, exact_delay_margin, margin_crossing
from lmicoop.verification.crossing import enclose_crossing

EX1 = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])


def _exact(system):
    return ([[[Fraction(float(x)) for x in row] for row in M] for M in (system.A0, *system.Ad)],
            [Fraction(float(r)) for r in system.ratios])


def test_ex1_crossing_is_verified():
    hs = exact_delay_margin(EX1)
    c = margin_crossing(EX1)
    assert c.verified and c.label == "verified"
    a, b = c.h_interval
    assert a <= hs * (1 + 1e-14) and hs * (1 - 1e-14) <= b and b - a < 1e-12
    wa, wb = c.omega_interval
    w = 0.5 * (wa + wb)
    # independent check: Delta(i omega; h) is singular at the enclosed point
    sv = np.linalg.svd(EX1.characteristic_matrix(1j * w, 0.5 * (a + b)), compute_uv=False)
    assert sv[-1] < 1e-12 * sv[0]
    assert c.direction > 0 and "verified" in c.describe()


def test_bracket_shows_the_verified_margin_between_its_sides():
    br = bracket_max_delay(EX1, method="bessel-legendre", max_order=2)
    cr = br.info["crossing"]
    assert cr.verified
    assert br.certified <= cr.h_interval[0] and cr.h_interval[1] <= br.refuted
    assert "exact margin" in br.summary() and br.to_dict()["crossing"]["verified"]


def test_multiple_root_verified_on_an_autonomous_block():
    """The chain (8.60): every root of the whole system is 4-fold (H has the single
    eigenvalue 1) and the Krawczyk test fails on it; DG 1's scalar loop (an autonomous
    block) holds the same crossing as a simple root and is verified."""
    sys = mg.error_system(mg.chain_graph(), 1.0, protocol="known")
    mats, ratios = _exact(sys)
    c = margin_crossing(sys)
    assert enclose_crossing(mats, ratios, c.omega, c.h) is None
    assert c.verified and c.part == (0,)
    a, b = c.h_interval
    assert a <= math.pi / 2 <= b


def test_multiple_root_falls_back_to_floating_point():
    """Ch. 7 observer error (mu = 0.06, common delay): identical agents make the crossing
    multiple in each decoupled part; the floating-point margin is reported, labelled so."""
    from lmicoop.delay.closed_forms import thesis_example_ch6

    sys = thesis_example_ch6().observer_error(0.06, delays="common")
    c = margin_crossing(sys)
    assert not c.verified and c.label == "floating point" and c.h_interval is None
    assert c.h == pytest.approx(exact_delay_margin(sys)) and "multiple" in c.reason
    assert "floating point" in c.describe()


def test_no_crossing_and_a_poor_guess():
    stable = DelaySystem([[-3.0]], [[[1.0]]])  # |a1| < -a0: stable for every delay
    assert margin_crossing(stable) is None
    mats, ratios = _exact(EX1)
    assert enclose_crossing(mats, ratios, -1.0, 1.0) is None  # omega must be positive
    # a guess far from the crossing converges elsewhere or fails, never to a non-crossing
    enc = enclose_crossing(mats, ratios, 3.0, 0.2)
    if enc is not None:
        (wa, wb), (ha, hb) = enc
        D = EX1.characteristic_matrix(1j * float(wa), float(ha))
        sv = np.linalg.svd(D, compute_uv=False)
        assert sv[-1] < 1e-10 * sv[0]
