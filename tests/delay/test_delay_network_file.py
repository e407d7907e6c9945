"""The delay-network problem kind (issue 12 item 4): parse / check / design / simulate, CLI."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from lmicoop.delay import network_file as nf
from lmicoop.errors import InputValueError, LmicoopError
from lmicoop.model.kinds import kind_module, kind_of

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def ch7_data():
    return yaml.safe_load((EXAMPLES / "ch7.yaml").read_text())


def _small(ch7_data):
    """ch7.yaml with one constant common delay (fast to certify)."""
    d = copy.deepcopy(ch7_data)
    d["delays"] = {"h": 0.2, "variation": "constant"}
    d["design"] = {"method": "wirtinger", "rtol": 1e-2}
    return d


def test_kind_dispatch_finds_this_module(ch7_data):
    assert kind_of(ch7_data) == "delay-network"
    assert kind_module("delay-network") is nf


def test_ch7_file_builds_the_thesis_observer_error(ch7_data, thesis):
    pf = nf.parse(ch7_data, source="ch7.yaml")
    sys = nf.network_from_file(pf).observer_system()
    ref = thesis.observer_error(0.06)
    assert np.array_equal(sys.A0, ref.A0)
    assert sys.K == ref.K and all(np.array_equal(a, b) for a, b in zip(sys.Ad, ref.Ad))
    assert pf.variation == "fast"
    rep = nf.check(pf)
    assert rep.ok, str(rep)
    assert "delay-free observer error" in str(rep)


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(colour=1), "unknown top-level"),
    (lambda d: d.pop("delays"), "needs a 'delays'"),
    (lambda d: d["delays"].update(speed=1), "delays: unknown key"),
    (lambda d: d["delays"].pop("h"), None),
    (lambda d: d["delays"]["edges"].append([1, 2, 0.1]), "not an edge"),
    (lambda d: d["delays"]["edges"].append([2, 1, 0.1]), "listed twice"),
    (lambda d: d["delays"].update(variation="wobbly"), "variation"),
    (lambda d: d["delays"].update(variation="slow"), "needs a rate"),
    (lambda d: d["delays"].update(variation="slow", rate=1.5), "use variation: fast"),
    (lambda d: d["delays"].update(h=-1), ">= 0"),
    (lambda d: d["delays"]["edges"].__setitem__(0, [2, 1, 0.02, "tau12"]), None),
    (lambda d: d["gains"].update(P=1), "'gains' may only hold"),
    (lambda d: d["design"].update(certify="all"), "certify must be"),
    (lambda d: d["agents"].pop(), "node 3"),
    (lambda d: d["delays"].update(variation="constant", h_min=0.005), "h_min"),
])
def test_bad_files_are_one_line_errors(ch7_data, edit, match):
    d = copy.deepcopy(ch7_data)
    edit(d)
    if match is None:  # still valid, or an error of the delays themselves
        try:
            nf.parse(d, source="f.yaml")
        except InputValueError as exc:
            assert "\n" not in str(exc) and str(exc).startswith("f.yaml")
        return
    with pytest.raises(LmicoopError, match=match) as info:
        nf.parse(d, source="f.yaml")
    assert "\n" not in str(info.value)


def test_design_certifies_and_verifies_and_simulates(ch7_data, tmp_path):
    pf = nf.parse(_small(ch7_data), source="small.yaml")
    bound = nf.design(pf)
    assert bound.certified and bound.method == "wirtinger"
    assert bound.info["network"]["gains"] == "given"
    # the common constant delay: exact margin 0.562468 (docs/delay.md); Wirtinger ~0.995 of it
    assert 0.5 < bound.value < 0.5625
    assert bound.verify("fast").ok
    # the file's own delays (h = 0.2) certified as given, then simulated: the error decays
    given = nf.design(pf, certify="given")
    assert given.value == pytest.approx(0.2) and given.certificate.kind == "delay-at-h"
    path = given.certificate.save(tmp_path / "c.json")
    ok, msg = nf.simulate(path, t_final=150.0, dt=0.05)
    assert ok, msg
    assert "h = 0.2" in msg and "decays" in msg


def test_design_with_designed_gains_when_the_file_has_none(ch7_data):
    d = _small(ch7_data)
    d.pop("gains")
    d["delays"]["h"] = 0.01
    pf = nf.parse(d, source="nogains.yaml")
    bound = nf.design(pf, rtol=0.05)
    assert bound.certified
    assert bound.info["network"]["gains"].startswith("designed")


def test_the_kind_flow_of_the_cli_on_ch6(tmp_path):
    """What `lmicoop design FILE` will do through lmicoop.model.kinds, then the real
    `lmicoop verify` on the written certificate (exit 0) and on a tampered copy (exit != 0)."""
    import json

    from lmicoop.cli import main

    data = yaml.safe_load((EXAMPLES / "ch6.yaml").read_text())
    mod = kind_module(kind_of(data, source="ch6.yaml"))
    pf = mod.parse(data, source="ch6.yaml")
    assert mod.check(pf).ok
    result = mod.design(pf, rtol=1e-2)
    out = result.certificate.save(tmp_path / "ch6.json")
    assert main(["verify", str(out)]) == 0
    from lmicoop.certificate import canonical_hash

    raw = json.loads(out.read_text())
    a1 = raw["matrices"]["A1"]["data"]                   # the coupling of mu = 0.484 ...
    raw["matrices"]["A1"]["data"] = [(1.5 * float.fromhex(x)).hex() if "0x" in x else x
                                     for x in a1]       # ... raised to 1.5 mu > exact 0.492
    raw["sha256"] = canonical_hash(raw)
    bad = tmp_path / "tampered.json"
    bad.write_text(json.dumps(raw))
    assert main(["verify", str(bad)]) == 1                 # a claim fails (named)
    ok, msg = mod.simulate(out, t_final=60.0, dt=0.05, plot=str(tmp_path / "sim.png"))
    assert (tmp_path / "sim.png").exists() and "h = 1.2" in msg


def _cli_has_kind_dispatch() -> bool:
    """True once `lmicoop design FILE` dispatches on the file's kind (lmicoop.model.kinds)."""
    import inspect

    import lmicoop.cli as cli

    src = inspect.getsource(cli)
    return "kind_module" in src or "kinds" in src


def test_ch6_predictor_file_certifies_the_gain(thesis):
    """examples/ch6.yaml: the predictor observer (6.3); design = the largest certified mu."""
    pf = nf.parse(yaml.safe_load((EXAMPLES / "ch6.yaml").read_text()), source="ch6.yaml")
    net = nf.network_from_file(pf)
    ref = thesis.predictor_error(0.014, tau1=1.2, tau2=1.2)
    assert np.allclose(net.observer_system().Ad[0], ref.Ad[0], rtol=0, atol=1e-15)
    assert nf.check(pf).ok
    bound = nf.design(pf, rtol=1e-2)
    exact = bound.info["exact_gain_margin"]
    assert exact == pytest.approx(0.49225, abs=1e-4)        # docs/delay.md: exact 0.49225
    assert 0.95 * exact < bound.mu < exact and bound.parameter == "gain"
    assert bound.certificate.kind == "delay-max-gain" and bound.verify("fast").ok
    with pytest.raises(InputValueError, match="predictor"):
        nf.design(pf, certify="max")
    bad = yaml.safe_load((EXAMPLES / "ch6.yaml").read_text())
    bad["delays"]["variation"] = "fast"
    with pytest.raises(InputValueError, match="constant"):
        nf.parse(bad, source="bad.yaml")


@pytest.mark.skipif(not _cli_has_kind_dispatch(), reason="lmicoop.cli has no kind dispatch yet "
                    "(the CLI helper's branch adds it); un-skip at merge")
@pytest.mark.parametrize("name", ["ch6.yaml", pytest.param("ch7.yaml", marks=pytest.mark.slow)])
def test_cli_design_verify_simulate_examples(tmp_path, name, capsys):
    """`lmicoop design | verify | simulate | check` on the examples (ch7: ~30 s, slow)."""
    from lmicoop.cli import main

    out = tmp_path / "cert.json"
    assert main(["check", str(EXAMPLES / name)]) == 0
    assert main(["design", str(EXAMPLES / name), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "DelayBound" in text and "certificate written to" in text
    assert main(["verify", str(out)]) == 0
    assert main(["simulate", str(out), "--dt", "0.05"]) == 0
