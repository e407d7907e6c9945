"""Problem files of every kind (issue 12, items 4-5): the thesis examples in ``examples/``
are the runners' data, ``lmicoop design`` + ``verify`` (+ ``simulate``) work on each through
``lmicoop.cli.main``, and bad files give exit code 2 with a one-line message."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import lmicoop as lc
from lmicoop.cli import main
from lmicoop.model.kinds import KINDS, kind_for_certificate

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "examples"
sys.path.insert(0, str(EX))
from make_problem_files import problem_files, text_of  # noqa: E402

sys.path.remove(str(EX))

#: (file, extra design args, expected certificate kind prefix); the slow ones need > ~20 s
FAST = [("ch2.yaml", [], "corp-static-state"),
        ("ch3.yaml", [], "robust-corp-state"),
        ("ch4.yaml", ["--use-thesis-gains"], "corp-switching-periodic-state"),
        ("ch8.yaml", [], "microgrid-positive-delay")]
SLOW = [("ch3_cdf.yaml", ["--use-thesis-gains"], "robust-corp-output"),
        ("ch4.yaml", [], "corp-switching-periodic-state"),
        ("ch5.yaml", ["--use-thesis-gains"], "corp-switching-periodic-state"),
        ("ch5.yaml", [], "corp-switching-periodic-state"),
        ("ch8_known.yaml", [], "microgrid-lk-delay")]


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


# ---------------------------------------------------------------- the files are the data
@pytest.mark.parametrize("name", sorted(problem_files()))
def test_example_file_is_what_the_generator_writes(name):
    mapping, source = problem_files()[name]
    text = (EX / name).read_text(encoding="utf-8")
    assert text == text_of(name, mapping, source), f"regenerate: python examples/{name}"
    assert yaml.safe_load(text) == mapping


def _close(a, b):
    return np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-13, atol=1e-15)


def test_ch3_file_equals_the_runner_data():
    from lmicoop.robust.thesis import ch3_cdf_uncertainty, ch3_problem, ch3_uncertainty

    for name, unc in (("ch3.yaml", ch3_uncertainty()), ("ch3_cdf.yaml", ch3_cdf_uncertainty())):
        pf = lc.load_problem(EX / name)
        assert pf.kind == "robust"
        ref = ch3_problem()
        for a, b in zip(pf.problem.agents, ref.agents, strict=True):
            for k in "ABCDEF":
                assert np.array_equal(getattr(a, k), getattr(b, k))
        assert np.array_equal(pf.problem.graph.adjacency, ref.graph.adjacency)
        for g1, g2 in zip(pf.uncertainty.given, unc.given, strict=True):
            assert set(g1) == set(g2) and all(_close(g1[k], g2[k]) for k in g1)
        assert [(g.low, g.high) for g in pf.uncertainty.generators] == \
            [(g.low, g.high) for g in unc.generators]
        for m1, m2 in zip(pf.uncertainty.fixed, unc.fixed, strict=True):
            assert set(m1) == set(m2) and all(np.array_equal(m1[k], m2[k]) for k in m1)


@pytest.mark.parametrize("ch", [4, 5])
def test_switching_files_equal_the_runner_data(ch):
    from lmicoop.switching import thesis as th

    pf = lc.load_problem(EX / f"ch{ch}.yaml")
    top, sig = (th.ch4_topology(), th.ch4_signal()) if ch == 4 else \
        (th.ch5_topology(), th.ch5_signal())
    assert pf.kind == "switching" and pf.topology.labels == top.labels
    assert np.array_equal(pf.topology.S, top.S)
    for a, b in zip(pf.topology.agents, top.agents, strict=True):
        for k in ("A", "B", "C", "D", "E", "F"):
            assert _close(getattr(a, k), getattr(b, k))
        assert (a.Cx is None) == (b.Cx is None) and (a.Cx is None or _close(a.Cx, b.Cx))
    for k in top.labels:
        assert np.array_equal(pf.topology.graph(k).adjacency, top.graph(k).adjacency)
        for i in range(1, top.N + 1):
            assert np.array_equal(pf.topology.Cw_of(k, i), top.Cw_of(k, i))
    assert pf.signal.sequence == sig.sequence and _close(pf.signal.durations, sig.durations)


def test_ch8_file_equals_the_runner_data():
    import dataclasses

    from lmicoop.microgrid import chain_graph, table_8_1, thesis_microgrid
    from lmicoop.microgrid.thesis import MU_THESIS, TAU_BAR

    pf = lc.load_problem(EX / "ch8.yaml")
    assert pf.kind == "microgrid" and (pf.mu, pf.tau_bar) == (MU_THESIS, TAU_BAR)
    assert np.array_equal(pf.graph.adjacency, chain_graph().adjacency)
    t = table_8_1()
    assert pf.delays.breaks == t.breaks and pf.delays.values == t.values
    net = thesis_microgrid()
    for a, b in zip(pf.network.dgs, net.dgs, strict=True):
        for f in dataclasses.fields(a):
            if f.name != "name":
                assert _close(getattr(a, f.name), getattr(b, f.name)), f.name
    assert [(ln.a, ln.b) for ln in pf.network.lines] == [(ln.a, ln.b) for ln in net.lines]
    assert _close([[ld.R, ld.L] for ld in pf.network.loads], [[ld.R, ld.L] for ld in net.loads])


def test_load_problem_api():
    pf = lc.load_problem(EX / "ch2.yaml")
    assert pf.kind == "corp" and isinstance(pf, lc.model.io.ProblemFile)
    assert isinstance(lc.load_problem_file(EX / "ch2.yaml"), lc.model.io.ProblemFile)
    assert lc.load_problem_file(EX / "ch4.yaml").kind == "switching"
    with pytest.raises(lc.InputValueError, match="not a CORP"):
        lc.model.io.as_problem(str(EX / "ch4.yaml"))


# ---------------------------------------------------------------- design + verify (+ simulate)
_CERTS: dict = {}  # (file, args) -> certificate path, so a design runs once per session


def _design_verify(capsys, tmp_path, name, extra, kind):
    key = (name, tuple(extra))
    if key in _CERTS:
        return _CERTS[key]
    cert = tmp_path / "c.json"
    code, out, err = run(capsys, "design", str(EX / name), *extra, "--out", str(cert))
    assert code == 0, (out[-3000:], err)
    assert f"certificate written to {cert}" in out
    assert json.loads(cert.read_text())["kind"].startswith(kind)
    code, out, err = run(capsys, "verify", str(cert))
    assert code == 0 and "VERIFIED" in out.splitlines()[-1], (out[-2000:], err)
    _CERTS[key] = cert
    return cert


@pytest.mark.parametrize("name,extra,kind", FAST)
def test_design_and_verify_every_kind(name, extra, kind, tmp_path, capsys):
    _design_verify(capsys, tmp_path, name, extra, kind)


@pytest.mark.slow
@pytest.mark.parametrize("name,extra,kind", SLOW)
def test_design_and_verify_slow_examples(name, extra, kind, tmp_path, capsys):
    cert = _design_verify(capsys, tmp_path, name, extra, kind)
    code, out, err = run(capsys, "simulate", str(cert))
    assert code == 0, (out, err)


@pytest.mark.slow
@pytest.mark.parametrize("name,extra,kind", FAST)
def test_simulate_every_kind(name, extra, kind, tmp_path, capsys):
    cert = _design_verify(capsys, tmp_path, name, extra, kind)
    code, out, err = run(capsys, "simulate", str(cert), "--plot", str(tmp_path / "s.png"))
    assert code == 0 and "plot" in out, (out, err)
    assert (tmp_path / "s.png").stat().st_size > 1000


def test_simulate_detects_a_perturbed_loop_that_is_not_the_certified_one(tmp_path, capsys):
    """The robust simulator compares e_i with the certificate's Rres_i: a wrong Rres fails
    (the certificate is rebuilt with Rres_1 changed, its other claims kept)."""
    from lmicoop.robust import problem_file as rpf

    pf = lc.load_problem(EX / "ch3_cdf.yaml")
    d = rpf.design(pf, use_thesis_gains=True, eps_rtol=0.2, limit_grid=100)
    ok, msg = rpf.simulate(d.certificate, t_final=None)
    assert ok, msg
    loop, pert, res = rpf.loop_from_certificate(d.certificate)
    assert any(np.any(R != 0) for R in res if R is not None)  # uncertain C, D, F: e -> R w
    bad = d.certificate.to_dict()
    from lmicoop.verification.exact_matrix import encode_matrix

    bad["matrices"]["Rres_1"] = encode_matrix(2 * d.certificate.matrix("Rres_1"))
    forged = lc.Certificate.from_dict({**bad, "sha256": lc.certificate.canonical_hash(bad)})
    ok2, msg2 = rpf.simulate(forged)
    assert not ok2 and "ABOVE" in msg2


def test_switching_simulation_checks_the_certified_envelope(tmp_path, capsys):
    from lmicoop.switching import problem_file as spf

    pf = lc.load_problem(EX / "ch4.yaml")
    path = _design_verify(capsys, tmp_path, "ch4.yaml", ["--use-thesis-gains"],
                          "corp-switching-periodic-state")
    cert = lc.Certificate.load(path)
    loop, sig, X = spf.loop_from_certificate(cert)
    assert sig.sequence == tuple(str(k) for k in pf.signal.sequence)
    for k, k2 in zip(pf.topology.labels, loop.topology.labels, strict=True):
        assert np.array_equal(pf.topology.follower_laplacian(k),
                              loop.topology.follower_laplacian(k2))
    ok, msg = spf.simulate(cert, t_final=5.0)
    assert ok and "inside the certified envelope" in msg, msg
    # the check is against the certificate's own envelope: a kappa edited down is violated
    d = cert.to_dict()
    for c in d["claims"]:
        if c["name"] == "cl_periodic_stable":
            c["values"]["kappa"] = "0x1p-4"
    forged = lc.Certificate.from_dict({**d, "sha256": lc.certificate.canonical_hash(d)})
    ok2, msg2 = spf.simulate(forged, t_final=5.0)
    assert not ok2 and "OUTSIDE" in msg2, msg2


# ---------------------------------------------------------------- errors: exit 2, one line
def _write(tmp_path, data, name="p.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data), encoding="utf-8")
    return str(p)


def _load(name):
    return yaml.safe_load((EX / name).read_text())


def _bad(kind_file, edit):
    data = _load(kind_file)
    edit(data)
    return data


BAD = {
    "unknown kind": (lambda: {**_load("ch2.yaml"), "kind": "quantum"}, "unknown kind 'quantum'"),
    "corp unknown key": (lambda: {**_load("ch2.yaml"), "gainz": {}}, "unknown top-level key"),
    "corp agent key": (lambda: _bad("ch2.yaml", lambda d: d["agents"][1].update(Z=1)),
                       "agent 2: unknown key(s) ['Z']"),
    "corp wrong shape": (lambda: _bad("ch2.yaml", lambda d: d["agents"][0].update(
        A=[[0, 1, 0], [0, 0, 1], [0, 0, 0]])), "agent 1"),
    "robust unknown key": (lambda: {**_load("ch3.yaml"), "uncertainity": {}},
                           "unknown key(s) ['uncertainity']"),
    "robust uncertainty key": (lambda: _bad("ch3.yaml", lambda d: d["uncertainty"].update(
        polytope=[])), "'uncertainty': unknown key(s) ['polytope']"),
    "robust wrong shape": (lambda: _bad("ch3.yaml", lambda d: d["uncertainty"]["direction"][1]
                                        .update(A=[[0, 0, 0], [0, 0, 0]])),
                           "dA of agent 2 must be 2x2"),
    "robust wrong count": (lambda: _bad("ch3.yaml", lambda d: d["uncertainty"]["direction"]
                                        .pop()), "one entry per agent (4)"),
    "switching unknown key": (lambda: {**_load("ch4.yaml"), "graph": {}},
                              "unknown key(s) ['graph']"),
    "switching mode key": (lambda: _bad("ch4.yaml", lambda d: d["modes"][3].update(Cx=1)),
                           "mode 3: unknown key(s) ['Cx']"),
    "switching wrong shape": (lambda: _bad("ch4.yaml", lambda d: d["modes"][1]["Cw"].update(
        {1: [[1, 0, 0]]})), "Cw of agent 1 must have q = 4 columns"),
    "switching unknown mode": (lambda: _bad("ch4.yaml", lambda d: d["signal"].update(
        sequence=[1, 7])), "7 is not one of the modes"),
    "switching signal and dwell": (lambda: {**_load("ch4.yaml"), "dwell": {"min": 1}},
                                   "exactly one of 'signal'"),
    "microgrid unknown key": (lambda: {**_load("ch8.yaml"), "gain": 1},
                              "unknown key(s) ['gain']"),
    "microgrid DG key": (lambda: _bad("ch8.yaml", lambda d: d["network"]["dgs"][2].update(
        mq=1)), "network DG 3: unknown key(s) ['mq']"),
    "microgrid wrong shape": (lambda: _bad("ch8.yaml", lambda d: d["delays"]["links"][0]
                                           ["tau"].pop()), "has 6 rows, expected 7"),
    "microgrid line shape": (lambda: _bad("ch8.yaml", lambda d: d["network"]["lines"][0]
                                          .pop()), "expected [bus a, bus b, R, L]"),
}


@pytest.mark.parametrize("case", sorted(BAD))
@pytest.mark.parametrize("command", ["check", "design"])
def test_bad_files_give_one_line_and_exit_2(case, command, tmp_path, capsys):
    make, text = BAD[case]
    path = _write(tmp_path, make())
    code, out, err = run(capsys, command, path, "--out", str(tmp_path / "c.json")) \
        if command == "design" else run(capsys, command, path)
    assert code == 2, (case, out, err)
    assert text in err and err.count("\n") == 1 and "Traceback" not in err, err
    assert path in err  # the message names the file
    assert not (tmp_path / "c.json").exists()


@pytest.mark.skipif(importlib.util.find_spec("lmicoop.delay.network_file") is not None,
                    reason="the delay-network kind is implemented")
def test_delay_network_kind_not_implemented_yet(tmp_path, capsys):
    path = _write(tmp_path, {"kind": "delay-network"})
    code, _out, err = run(capsys, "check", path)
    assert code == 2 and "not implemented yet" in err and err.count("\n") == 1


def test_feedback_option_rejected_where_it_does_not_apply(tmp_path, capsys):
    code, _out, err = run(capsys, "design", str(EX / "ch8.yaml"), "--feedback", "output",
                          "--out", str(tmp_path / "c.json"))
    assert code == 2 and "does not apply to a problem of kind 'microgrid'" in err


def test_simulate_dispatches_on_the_certificate_kind(tmp_path, capsys):
    assert kind_for_certificate("corp-static-output") == "corp"
    assert kind_for_certificate("robust-corp-state") == "robust"
    assert kind_for_certificate("corp-switching-periodic-output") == "switching"
    assert kind_for_certificate("microgrid-lk-delay") == "microgrid"
    with pytest.raises(lc.InputValueError, match="no simulator for certificates of kind"):
        kind_for_certificate("switching-dwell-time")
    # a certificate whose kind has no simulator: exit 2, one line
    from lmicoop.switching import SwitchedSystem, minimum_dwell_time

    gc = SwitchedSystem.from_matrices({1: [[0, 1], [-10, -1]], 2: [[0, 1], [-0.1, -0.5]]})
    b = minimum_dwell_time(gc, [1, 2], lo=0.5, hi=6.0, rtol=0.2)
    path = b.certificate.certificate.save(tmp_path / "dwell.json")
    code, _out, err = run(capsys, "simulate", str(path))
    assert code == 2 and "no simulator" in err and err.count("\n") == 1


# ---------------------------------------------------------------- a CLI that explains itself
def test_help_names_the_kinds_and_every_default(capsys):
    from lmicoop.cli import build_parser

    p = build_parser()
    text = p.format_help()
    for kind in KINDS:
        assert kind in text
    sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    for cmd in ("check", "design", "verify", "simulate", "example", "delay-margin",
                "certify-delay"):
        for a in sub.choices[cmd]._actions:
            if a.option_strings and a.dest != "help":
                assert "default" in (a.help or ""), (cmd, a.option_strings)


def test_progress_lines_go_to_stderr_unless_quiet(monkeypatch, capsys):
    from lmicoop import progress

    monkeypatch.setenv("LMICOOP_QUIET", "0")
    pr = progress.Progress("t")
    pr.step("first")
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("lmicoop t [") and "s] first" in err
    monkeypatch.setenv("LMICOOP_QUIET", "1")
    pr.step("hidden")
    assert capsys.readouterr().err == ""
    monkeypatch.setenv("LMICOOP_QUIET", "0")
    progress.set_quiet(True)
    try:
        pr.step("hidden too")
        assert capsys.readouterr().err == ""
    finally:
        progress.set_quiet(None)


def test_design_progress_and_default_output_path(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("LMICOOP_QUIET", "0")
    code, out, err = run(capsys, "design", str(EX / "ch8.yaml"))
    assert code == 0, err
    assert f"certificate written to {tmp_path / 'certificate.json'} (no --out given" in out
    assert "lmicoop design ch8.yaml [" in err  # a progress line
    code, _out, err = run(capsys, "--quiet", "design", str(EX / "ch8.yaml"), "--out", "c.json")
    assert code == 0 and err == ""


def _doc_blocks():
    text = (ROOT / "docs" / "problem-files.md").read_text(encoding="utf-8")
    blocks = text.split("```yaml\n")[1:]
    return [yaml.safe_load(b.split("```")[0]) for b in blocks
            if b.startswith("kind:")]


def test_docs_minimal_examples_parse_and_check(tmp_path, capsys):
    blocks = _doc_blocks()
    assert sorted(b["kind"] for b in blocks) == ["delay-network", "microgrid", "robust",
                                                 "switching"]
    for b in blocks:
        code, out, err = run(capsys, "check", _write(tmp_path, b, f"{b['kind']}.yaml"))
        assert code == 0, (b["kind"], out, err)


DWELL = {
    "kind": "switching", "name": "dwell example",
    "leader": {"S": [[0, 1], [-1, 0]]},
    "defaults": {"A": [[0, 1], [0, 0]], "B": [[0], [1]], "C": [[1, 0]], "D": 0,
                 "E": [[0, 0], [1, 0]], "F": [[-1, 0]]},
    "agents": [{}, {}],
    "modes": {"a": {"edges": [[0, 1], [0, 2], [1, 2]], "Cw": {1: [[1, 0], [0, 1]],
                                                              2: [[1, 0], [0, 1]]}},
              "b": {"edges": [[0, 1], [0, 2], [2, 1]], "Cw": {1: [[1, 0], [0, 1]],
                                                              2: [[1, 0], [0, 1]]}}},
    "dwell": {"min": 0.5},
    "gains": {"G": [[[1, 0], [0, 1]], [[1, 0], [0, 1]]]},
    "design": {"mu": 1.0},
}


def test_switching_dwell_time_class_from_a_file(tmp_path, capsys):
    path = _write(tmp_path, DWELL)
    pf = lc.load_problem(path)
    assert pf.signal.min_dwell == 0.5 and pf.signal.modes == ("a", "b")
    code, out, err = run(capsys, "check", path)
    assert code == 0, (out, err)
    cert = tmp_path / "d.json"
    code, out, err = run(capsys, "design", path, "--out", str(cert))
    assert code == 0 and "for every signal of the dwell-time class" in out, (out, err)
    assert json.loads(cert.read_text())["kind"] == "switching-dwell-time"
    assert run(capsys, "verify", str(cert))[0] == 0
    # without observer gains there is nothing to certify for a dwell-time class
    path2 = _write(tmp_path, {k: v for k, v in DWELL.items() if k != "gains"}, "p2.yaml")
    code, _out, err = run(capsys, "design", path2, "--out", str(tmp_path / "e.json"))
    assert code == 2 and "needs gains: {G: [...]}" in err and err.count("\n") == 1
