"""Every ``lmicoop example chN`` and every CLI command that writes a certificate, then
``lmicoop verify`` of each written file in every mode (issue 11, item 5).

What an example prints as VERIFIED must be what ``lmicoop verify`` accepts from the file.
Expected exit codes: 0 in every mode, except the exact-only kind
``switching-nonconvergence`` (exact equalities): ``--fast`` cannot decide it and exits 5
("could not be carried out", printed UNDECIDED).

The examples of ch. 6-8 take minutes each on a 2-core machine; they are marked ``slow`` and
run with ``--run-slow`` (or ``LMICOOP_RUN_SLOW=1``; ``make test-all``).
"""

import json
from pathlib import Path

import pytest

from lmicoop.cli import EXAMPLES, main

#: kinds whose claims only exact arithmetic decides: expected exit code per verify flag
EXPECTED = {"switching-nonconvergence": {"--exact": 0, "--fast": 5, "": 0},
            "delay-instability-block": {"--exact": 0, "--fast": 5, "": 0}}
DEFAULT = {"--exact": 0, "--fast": 0, "": 0}
#: measured wall time of each example here (2 cores shared): ch2 7 s, ch3 18 s, ch4 26 s,
#: ch5 27 s, ch6 87 s, ch7 219 s, ch8 119 s
SLOW = {"ch6", "ch7", "ch8"}


def _verify_all(folder: Path, capsys) -> dict:
    files = sorted(folder.glob("*.json"))
    assert files, f"no certificate written in {folder}"
    kinds = {}
    for f in files:
        kind = json.loads(f.read_text())["kind"]
        kinds[f.name] = kind
        for flag, code in EXPECTED.get(kind, DEFAULT).items():
            got = main(["verify", str(f)] + ([flag] if flag else []))
            out, err = capsys.readouterr()
            assert got == code, (f.name, kind, flag, out[-2000:], err)
            if code == 0:
                assert "VERIFIED" in out.splitlines()[-1]
            elif code == 5:
                assert "UNDECIDED" in out and "FAILED" not in out
    return kinds


def test_every_example_is_tested():
    assert sorted(EXAMPLES) == ["ch2", "ch3", "ch4", "ch5", "ch6", "ch7", "ch8"]


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW
                                  else n for n in sorted(EXAMPLES)])
def test_example_writes_certificates_that_verify_from_file(name, tmp_path, capsys):
    code = main(["example", name, "--out", str(tmp_path)])
    out, _err = capsys.readouterr()
    assert code == 0, out[-3000:]
    printed = [ln for ln in out.splitlines() if "VERIFIED" in ln or "FAILED" in ln]
    kinds = _verify_all(tmp_path, capsys)
    # the example printed no verdict that `verify` from the file contradicts
    for ln in printed:
        assert "FAILED" not in ln or "UNDECIDED" in ln, ln
    if name == "ch4":
        assert {"switching-averaged-R", "switching-nonconvergence",
                "switching-dwell-time"} <= set(kinds.values())


@pytest.mark.parametrize("args", [
    ["--feedback", "state"],
    ["--feedback", "output"],
    ["--use-thesis-gains"],
    ["--use-thesis-gains", "--feedback", "output"],
])
def test_design_command_certificates_verify(args, tmp_path, capsys):
    out = tmp_path / "design" / "c.json"  # a folder that does not exist yet
    code = main(["design", "examples/ch2.yaml", *args, "--out", str(out)])
    text, err = capsys.readouterr()
    assert code == 0, (text, err)
    assert "VERIFIED" in text
    _verify_all(out.parent, capsys)


@pytest.mark.parametrize("example", sorted(p.name for p in Path("examples").glob("delay_*.yaml")))
def test_certify_delay_command_certificates_verify(example, tmp_path, capsys):
    out = tmp_path / "delay" / "c.json"
    code = main(["certify-delay", f"examples/{example}", "--rtol", "0.05", "--out", str(out)])
    text, err = capsys.readouterr()
    assert code == 0, (text, err)
    assert "certificate written" in text
    kinds = _verify_all(out.parent, capsys)
    assert set(kinds.values()) <= {"delay-max-h"}


def test_certify_delay_frequency_sweep_verifies_and_simulates(tmp_path, capsys):
    """`certify-delay --method frequency-sweep`: kind delay-sweep-max-h, verified from the
    file, and `simulate` runs it inside the certified interval."""
    src = sorted(Path("examples").glob("delay_*.yaml"))[0]
    out = tmp_path / "sweep" / "c.json"
    code = main(["certify-delay", str(src), "--method", "frequency-sweep", "--out", str(out)])
    text, err = capsys.readouterr()
    assert code == 0, (text, err)
    assert "frequency-sweep" in text and "ratio 0.99" in text
    kinds = _verify_all(out.parent, capsys)
    assert set(kinds.values()) == {"delay-sweep-max-h"}
    assert main(["simulate", str(out)]) == 0
    assert "0.9 x the certified end" in capsys.readouterr()[0]
