"""The certificates shipped in certificates/ verify, and regenerating them reproduces them."""

from pathlib import Path

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.corp.thesis import write_ch2_certificates

FOLDER = Path(__file__).resolve().parents[1] / "certificates"
SHIPPED = sorted(FOLDER.glob("*.json"))


def test_there_are_shipped_certificates():
    assert {p.name for p in SHIPPED} >= {"ch2_state.json", "ch2_output.json",
                                         "ch2_thesis_state.json"}


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
@pytest.mark.parametrize("mode", ["exact", "fast"])
def test_shipped_certificate_verifies(path, mode):
    rep = lc.Certificate.load(path).verify(mode=mode)
    assert rep.ok, rep.summary()


def test_regeneration_reproduces_shipped_ch2(tmp_path):
    for new in write_ch2_certificates(tmp_path):
        old = lc.Certificate.load(FOLDER / new.name)
        fresh = lc.Certificate.load(new)
        assert fresh.verify().ok
        assert [c.name for c in fresh.claims] == [c.name for c in old.claims]
        for name in old.matrices:
            if name.startswith(("K1_", "K2_", "G_", "H_", "P")):
                np.testing.assert_allclose(fresh.matrix(name), old.matrix(name), rtol=1e-5,
                                           atol=1e-6, err_msg=name)
