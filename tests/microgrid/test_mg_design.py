"""The secondary-control gain designed for the delay bound (issue 14, ch. 8)."""

import pytest

from lmicoop import microgrid as mg
from lmicoop.certificate import Certificate
from lmicoop.errors import InputValueError


@pytest.fixture(scope="module")
def design():
    return mg.design_gain(mg.chain_graph(), 0.5, mus=(0.1153, 0.5, 1.0))


def test_design_picks_the_fastest_certified_gain(design):
    best = max((c for c in design.candidates if c["certified"] is not None),
               key=lambda c: c["certified"])
    assert design.mu == best["mu"]
    assert design.info["protocol"] == "known"
    assert design.certified_decay == best["certified"]
    # sound: below the exact rate; and faster than the thesis gain's exact rate
    assert design.certified_decay <= design.exact_decay
    assert design.certified_decay > design.thesis_exact_decay
    assert design.thesis_certified_decay <= design.thesis_exact_decay
    assert design.time_varying_ok


def test_design_certificates_verify_from_files(design, tmp_path):
    kinds = []
    for k, cert in enumerate(design.certificates):
        path = cert.save(tmp_path / f"c{k}.json")
        loaded = Certificate.load(path)
        assert loaded.verify(mode="auto").ok
        kinds.append(loaded.kind)
    assert kinds == ["delay-decay", "delay-at-h"]
    assert design.verify("auto").ok
    d = design.to_dict()
    assert d["gains"] == {"mu": design.mu}
    assert "thesis" in design.summary()


def test_design_rejects_bad_input():
    g = mg.chain_graph()
    with pytest.raises(InputValueError, match="known-delay protocol"):
        mg.design_gain(g, 0.5, protocol="unknown")
    with pytest.raises(InputValueError, match="mus"):
        mg.design_gain(g, 0.5, mus=(0.1, -1.0))
    with pytest.raises(InputValueError):
        mg.design_gain(g, float("nan"))
