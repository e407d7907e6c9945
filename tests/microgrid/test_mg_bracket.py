"""Both sides of the ch. 8 gain limit (issue 15): LK certified, a root with Re s > 0 refuted.

The chain (8.60) has H with the single eigenvalue 1 (a Jordan chain), so every characteristic
root of the known-delay error system is 4-fold and the Krawczyk test on the whole system
fails; the refutation encloses the simple root of DG 1's autonomous scalar loop
``x_1' = -mu x_1(t - tau)`` instead, with the exact equalities ``A_k[I, not I] = 0``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import lmicoop as lc
from lmicoop import microgrid as mg
from lmicoop.certificate import canonical_hash
from lmicoop.delay.refute import autonomous_blocks, delay_instability_certificate
from lmicoop.errors import InputValueError

TAU = 0.5


@pytest.fixture(scope="module")
def chain():
    return mg.chain_graph()


@pytest.fixture(scope="module")
def known_constant(chain):
    lo = mg.certify_mu(chain, TAU, protocol="known", variation="constant",
                       method="bessel-legendre")
    return mg.bracket_mu(chain, TAU, protocol="known", variation="constant", lower=lo)


def _rehash(d):
    d["sha256"] = canonical_hash(d)
    return lc.Certificate.from_json(json.dumps(d))


def _set(d, name, values):
    d["matrices"][name]["data"] = [float(v).hex() for v in np.ravel(values)]


def test_chain_blocks(chain):
    sys = mg.error_system(chain, 1.0, protocol="known")
    blocks = autonomous_blocks(sys)
    assert blocks[0] == (0,) and blocks[-1] == (0, 1, 2, 3)


def test_constant_delay_bracket(known_constant):
    b = known_constant
    lim = math.pi  # mu tau < pi / 2 with tau = 0.5: the exact constant-delay limit
    assert b.certified < lim < b.refuted <= lim * (1 + 1e-5)
    assert b.upper.root.real > 0 and abs(b.upper.root.imag - lim) < 1e-4
    assert b.gap == pytest.approx((b.refuted - b.certified) / b.certified)
    rep = b.verify("exact")
    assert rep.ok
    # the block form consists of exact equalities: fast mode cannot decide them
    assert b.refutation.verify(mode="fast").verdict == "undecided"
    assert "<= true mu <=" in b.summary()
    prob = b.refutation.to_dict()["problem"]
    assert prob["block"] == [0]


def test_block_refutation_tampered_is_rejected(known_constant):
    cert = known_constant.refutation
    base = cert.to_dict()
    # an edited matrix: DG 1 listens to DG 2 (A_k[0, 1] != 0): the block is not autonomous
    d = json.loads(json.dumps(base))
    A1 = cert.matrix("A1").copy()
    A1[0, 1] = 0.1
    _set(d, "A1", A1)
    assert not _rehash(d).verify(mode="exact").ok
    # the gain of the scalar loop edited below the limit: no root with Re s > 0 remains
    d = json.loads(json.dumps(base))
    A1 = cert.matrix("A1").copy()
    A1[0, 0] *= 0.9
    _set(d, "A1", A1)
    assert not _rehash(d).verify(mode="exact").ok
    # a moved box
    d = json.loads(json.dumps(base))
    (rl, rh), (il, ih) = cert.matrix("box")
    _set(d, "box", [[rl, rh], [il + 1e-3, ih + 1e-3]])
    assert not _rehash(d).verify(mode="exact").ok


def test_time_varying_and_unknown_protocol(chain):
    lo = mg.certify_mu(chain, TAU, protocol="known", variation="fast", method="jensen")
    b = mg.bracket_mu(chain, TAU, protocol="known", variation="fast", lower=lo)
    assert b.certified < mg.yorke_mu_limit(chain, TAU) < b.refuted
    assert "3/2 rule" in b.note and b.verify("exact").ok
    lo_u = mg.certify_mu(chain, TAU, protocol="unknown", variation="fast", method="jensen",
                         rtol=0.2)
    bu = mg.bracket_mu(chain, TAU, protocol="unknown", variation="fast", lower=lo_u)
    assert bu.refuted is None and "positive delay system" in bu.note


def test_bad_block(chain):
    sys = mg.error_system(chain, 3.2, protocol="known")
    with pytest.raises(InputValueError, match="not an autonomous block"):
        delay_instability_certificate(sys, TAU, block=(1,))
    with pytest.raises(InputValueError):
        mg.bracket_mu(chain, TAU, variation="slow")
