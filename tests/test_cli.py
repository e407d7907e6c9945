"""The `lmicoop` command: exit codes and one-line errors (a thin layer over the API)."""

import json

import numpy as np
import pytest
import yaml

from lmicoop.cli import main

CH2 = "examples/ch2.yaml"


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def _problem(tmp_path, mutate):
    data = yaml.safe_load(open(CH2).read())
    mutate(data)
    p = tmp_path / "p.yaml"
    p.write_text(yaml.safe_dump(data))
    return str(p)


def test_design_verify_simulate_round_trip(tmp_path, capsys):
    cert = str(tmp_path / "c.json")
    code, out, _ = run(capsys, "design", CH2, "--out", cert)
    assert code == 0 and "VERIFIED" in out
    for flag in ([], ["--exact"], ["--fast"]):
        code, out, _ = run(capsys, "verify", cert, *flag)
        assert code == 0 and "VERIFIED" in out
    code, out, _ = run(capsys, "simulate", cert, "--t-final", "40",
                       "--plot", str(tmp_path / "e.png"))
    assert code == 0 and "envelope OK" in out
    assert (tmp_path / "e.png").stat().st_size > 1000


def test_changed_gain_entry_fails_with_exit_1_naming_the_claim(tmp_path, capsys):
    cert = tmp_path / "c.json"
    assert run(capsys, "design", CH2, "--out", str(cert))[0] == 0
    d = json.loads(cert.read_text())
    k = d["matrices"]["K1_1"]["data"]
    k[0] = repr(float.fromhex(k[0]) * 1.01)
    cert.write_text(json.dumps(d))
    code, out, _ = run(capsys, "verify", str(cert))
    assert code == 1 and "FAILED" in out and "regulator_1" in out


def test_edited_but_true_certificate_is_flagged_as_tampered(tmp_path, capsys):
    cert = tmp_path / "c.json"
    assert run(capsys, "design", CH2, "--out", str(cert))[0] == 0
    d = json.loads(cert.read_text())
    d["title"] = "edited"
    cert.write_text(json.dumps(d))
    code, out, _ = run(capsys, "verify", str(cert))
    assert code == 3 and "sha256" in out


@pytest.mark.parametrize("content, text", [
    ("{not json", "not valid JSON"),
    ('{"certificate_version": "9.9"}', "unknown certificate_version"),
    ('{"certificate_version": "1.0", "x": NaN}', "NaN"),
    ("[1, 2]", "top level"),
])
def test_unreadable_certificate_exit_2(tmp_path, capsys, content, text):
    p = tmp_path / "bad.json"
    p.write_text(content)
    code, _, err = run(capsys, "verify", str(p))
    assert code == 2 and text in err and err.count("\n") == 1


def test_missing_file_exit_2(capsys):
    code, _, err = run(capsys, "verify", "/nonexistent/cert.json")
    assert code == 2 and "cannot read" in err


def test_check_command(capsys):
    code, out, _ = run(capsys, "check", CH2, "--feedback", "output")
    assert code == 0 and out.count("[PASS]") == 7


@pytest.mark.parametrize("mutate, code, text", [
    (lambda d: d["defaults"].update(B=[[0], [1], [2]]), 2, "B has the wrong number of rows"),
    (lambda d: d["leader"].update(S=[[0, 1, 0]]), 2, "S must be square"),
    (lambda d: d["defaults"].update(A=[[0, float("nan")], [0, 0]]), 2, "NaN"),
    (lambda d: d["graph"].update(laplacian=[[0, 0, 0, 0, 0], [-1, 2, -1, 0, 0],
                                            [-1, 0, 2, -1, 0], [0, -1, 0, 1, 0],
                                            [0, 0, 0, 0, 0]]), 1, "cannot reach agent(s) [4]"),
    (lambda d: d["agents"].__setitem__(1, {}), 1, "no active agent detects leader mode"),
    (lambda d: d.update(bogus=1), 2, "unknown top-level key"),
])
def test_bad_problem_files_give_one_line_errors(tmp_path, capsys, mutate, code, text):
    p = _problem(tmp_path, mutate)
    got, out, err = run(capsys, "design", p, "--out", str(tmp_path / "c.json"))
    assert got == code, (out, err)
    assert text in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "c.json").exists()


def test_active_agents_not_strongly_connected_cli(tmp_path, capsys):
    def mutate(d):
        d["graph"] = {"edges": [[0, 1], [0, 2], [1, 3], [2, 3], [3, 4]]}
    code, _, err = run(capsys, "design", _problem(tmp_path, mutate), "--out",
                       str(tmp_path / "c.json"))
    assert code == 1 and "different strongly connected parts" in err


def test_regulator_without_solution_cli(tmp_path, capsys):
    def mutate(d):
        d["defaults"].update(A=[[0, 1, 0], [0, 0, 1], [0, 0, 0]], B=[[0], [0], [1]],
                             C=[[1, 0, 1]], E=np.zeros((3, 4)).tolist(), Cx=[[1, 0, 0]])
    code, _, err = run(capsys, "design", _problem(tmp_path, mutate), "--out",
                       str(tmp_path / "c.json"))
    assert code == 1 and "transmission zero" in err


def test_infeasible_sdp_cli(tmp_path, capsys, monkeypatch):
    import lmicoop.corp.design as design_mod

    def infeasible(*a, **k):
        from lmicoop.errors import InfeasibleError

        raise InfeasibleError("observer design: the LMI problem is infeasible (CLARABEL)")

    monkeypatch.setattr(design_mod, "design_distributed_observer", infeasible)
    code, _, err = run(capsys, "design", CH2, "--out", str(tmp_path / "c.json"))
    assert code == 4 and "infeasible" in err and err.count("\n") == 1


def test_thesis_gains_design(tmp_path, capsys):
    code, out, _ = run(capsys, "design", CH2, "--use-thesis-gains", "--out",
                       str(tmp_path / "t.json"))
    assert code == 0 and "[info: does not hold] lemma_2_4_3_agent_1" in out
    assert "K2=[[-5.0, -7.0, -9.0, -4.0]]" in out


def test_example_ch2(tmp_path, capsys):
    code, out, _ = run(capsys, "example", "ch2", "--out", str(tmp_path))
    assert code == 0
    for f in ("ch2_state.json", "ch2_output.json", "ch2_thesis_state.json",
              "ch2_state_regulated_errors.png", "ch2_state_estimates.png",
              "ch2_state_error_envelope.png", "ch2_output_error_envelope.png"):
        assert (tmp_path / f).exists(), f
    assert "state feedback: design, certificate, verify, simulate OK" in out
    # exactly one summary line, the last one (issue 12, item 5)
    last = out.rstrip("\n").splitlines()[-1]
    assert last.startswith("ch2: Example 2.6") and "3 certificate(s) written to" in last
    assert "; ok (" in last and sum(ln.startswith("ch2: ") for ln in out.splitlines()) == 1


def test_version_and_exit_codes_in_help(capsys):
    import lmicoop

    with pytest.raises(SystemExit) as ex:
        main(["--version"])
    version = capsys.readouterr().out.strip()
    assert ex.value.code == 0 and version == f"lmicoop {lmicoop.__version__}"
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for code in range(6):
        assert f"\n  {code}  " in out
