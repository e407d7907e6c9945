"""The layout: one room per problem class over a small kernel; old import paths warn."""

import importlib
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from lmicoop._imports import MOVED, REMOVED_PACKAGES

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "lmicoop"
ROOMS = ("corp", "robust", "switching", "delay", "microgrid", "scale")


def test_at_most_twelve_modules_at_the_package_root():
    mods = sorted(p.name for p in PKG.glob("*.py"))
    assert len(mods) <= 12, mods


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_path_warns_and_is_the_new_module(old):
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=re.escape(MOVED[old])):
        mod = importlib.import_module(old)
    assert mod is importlib.import_module(MOVED[old])
    assert mod.__spec__.name == MOVED[old]  # the alias did not rename the real module


def test_nothing_in_the_project_uses_an_old_path():
    old = sorted(set(MOVED) | set(REMOVED_PACKAGES), key=len, reverse=True)
    rx = re.compile(r"(?<![\w.])(" + "|".join(map(re.escape, old)) + r")(?![\w])")
    rel = re.compile(r"^\s*from \.+(synthesis|simulation|analysis|reports\w*|delay_cli|sweep|"
                     r"generators|design|checks)\b", re.M)
    bad = []
    for folder in ("lmicoop", "tests", "bench", "examples"):
        for f in (ROOT / folder).rglob("*.py"):
            if f.name in ("_imports.py", "test_layout.py"):
                continue
            text = "\n".join(ln.split("#")[0] for ln in f.read_text().splitlines())
            for m in rx.finditer(text):
                if m.group(1) != "lmicoop.delay":
                    bad.append(f"{f.relative_to(ROOT)}: {m.group(1)}")
            if f.is_relative_to(PKG) and f.parent == PKG:
                bad += [f"{f.relative_to(ROOT)}: .{m.group(1)}" for m in rel.finditer(text)]
    assert not bad, bad


def test_importing_the_rooms_and_verifying_imports_no_solver():
    code = ("import sys, lmicoop as lc, lmicoop.certificate, lmicoop.verify;"
            "[getattr(lc, r) for r in ('corp', 'robust', 'switching', 'scale')];"
            "lc.robust.Uncertainty; lc.switching.PeriodicSignal; lc.corp.check;"
            "bad = [m for m in ('cvxpy', 'clarabel', 'scs') if m in sys.modules];"
            "print(bad); sys.exit(1 if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.parametrize("room", ROOMS)
def test_every_name_of_a_room_resolves(room):
    import lmicoop as lc

    ns = getattr(lc, room)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        for name in ns.__all__:
            assert getattr(ns, name) is not None, name
    assert (ns.__doc__ or "").count("Modules:") == 1, f"{room}/__init__ docstring is not a map"


def test_one_result_protocol():
    """Designs and bounds answer .certificate, .verify(mode), .summary(), .to_dict()."""
    import json

    import lmicoop as lc
    from lmicoop.results import ResultProtocol

    for cls in (lc.robust.RobustDesign, lc.switching.SwitchingDesign, lc.delay.DelayBound):
        assert issubclass(cls, ResultProtocol)
    b = lc.delay.certify_delay(lc.delay.DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]]),
                               1.0, method="jensen")
    assert b.verify("exact").ok
    text = b.summary()
    assert "certified value" in text and "delay-at-h" in text
    json.dumps(b.to_dict())


def test_corp_and_large_designs_follow_the_protocol():
    """The ch. 2 design and the structured design answer the same names as every result."""
    import json

    import lmicoop as lc
    from lmicoop.examples import ch2_problem
    from lmicoop.results import ResultProtocol

    assert issubclass(lc.Design, ResultProtocol) and issubclass(lc.scale.LargeDesign,
                                                                ResultProtocol)
    d = lc.design_corp(ch2_problem(), feedback="state")
    assert d.verify("fast").ok
    text = d.summary()
    assert "certified decay rate" in text and d.certificate.kind in text
    row = next(ln for ln in text.splitlines() if ln.startswith("certified decay rate"))
    assert float(row.split()[3]) == pytest.approx(d.decay_rate, rel=1e-5)
    out = json.loads(json.dumps(d.to_dict()))
    assert len(out["gains"]) == d.problem.N and out["decay_rate"] == d.decay_rate
    big = lc.scale.design_corp_large(ch2_problem(), verify_mode="fast")
    assert big.verify("fast").ok and len(big.gains) == big.problem.N
    assert big.gains[0] is big.agent_gains(1)
    bd = json.loads(json.dumps(big.to_dict()))
    assert len(bd["type_of"]) == big.problem.N and "gains" not in bd


def test_options_share_one_parser_and_one_vocabulary():
    """Every design parses its options from one declarative table; names agree across rooms."""
    import lmicoop as lc
    from lmicoop.corp.design import OPTIONS as CORP_OPTS
    from lmicoop.robust.design import OPTIONS as ROBUST_OPTS
    from lmicoop.scale.design import TYPE_OPTIONS
    from lmicoop.switching.design import OPTIONS as SW_OPTS
    from lmicoop.validation import Option, parse_options

    for table in (CORP_OPTS, ROBUST_OPTS, TYPE_OPTIONS, SW_OPTS):
        assert {"mu", "verify_mode", "decay_fraction", "check_assumptions"} <= set(table)
        assert all(isinstance(o, Option) for o in table.values())
    spec = {"mu": Option(1.0, low=0.0, strict_low=True), "mode": Option("a", choices=("a", "b"))}
    assert parse_options({}, spec, where="f") == {"mu": 1.0, "mode": "a"}
    assert parse_options({"mu": 2}, spec, where="f")["mu"] == 2.0
    with pytest.raises(lc.InputValueError, match="mu must be > 0"):
        parse_options({"mu": 0.0}, spec, where="f")
    with pytest.raises(lc.InputValueError, match="mode must be one of 'a', 'b'"):
        parse_options({"mode": "c"}, spec, where="f")
    with pytest.raises(lc.InputValueError, match="f: unknown option"):
        parse_options({"nu": 1}, spec, where="f")
    with pytest.warns(DeprecationWarning, match="now called 'mu'"):
        assert parse_options({"gain": 3}, spec, where="f", renamed={"gain": "mu"})["mu"] == 3.0
