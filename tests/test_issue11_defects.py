"""Regression tests of the defects listed in issue 11 ("Defects met on the way")."""

import json

import numpy as np
import pytest
import yaml

import lmicoop as lc
from lmicoop.cli import main

CH2 = "examples/ch2.yaml"


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def _problem_file(tmp_path, gains=None, **top):
    data = yaml.safe_load(open(CH2).read())
    if gains is not None:
        data["gains"] = gains
    data.update(top)
    p = tmp_path / "p.yaml"
    p.write_text(yaml.safe_dump(data))
    return str(p)


# ------------------------------------------------ ch. 4 averaged-R certificates load
@pytest.fixture(scope="module")
def averaged_R(tmp_path_factory):
    from lmicoop.switching.floquet import averaged_R_certificate
    from lmicoop.switching.thesis import averaging_counterexamples, ch4_topology

    c = averaging_counterexamples()["R_hurwitz_unstable"]
    cert, ver, hurwitz = averaged_R_certificate(ch4_topology(), c["signal"], c["G"], c["mu"])
    return cert, ver, hurwitz, cert.save(tmp_path_factory.mktemp("R") / "R.json")


def test_averaged_R_certificate_loads_and_verifies_from_file(averaged_R, capsys):
    cert, ver, hurwitz, path = averaged_R
    assert cert.kind == "switching-averaged-R" and ver.ok and hurwitz
    for flag in ([], ["--exact"], ["--fast"]):
        code, out, err = run(capsys, "verify", str(path), *flag)
        assert code == 0 and "VERIFIED" in out, (flag, out, err)


def test_build_validates_against_the_schema():
    """A kind or a name the schema does not allow can no longer be built (issue 11, item 6)."""
    from lmicoop.claims import Claim, Constraint
    from lmicoop.verification import expr as E

    claim = Claim(name="pos", reference="r", statement="s", kind="lmi",
                  constraints=(Constraint("c", E.mat("X"), ">", "1/2"),))
    ok = lc.Certificate.build(kind="Mixed-Case.kind_1", title="t", matrices={"X": np.eye(2)},
                              claims=[claim])
    assert lc.Certificate.from_json(ok.to_json()).verify().ok
    for kind in ("has space", "-leading-dash", "x" * 65, "ünïcode"):
        with pytest.raises(lc.CertificateFormatError, match="schema violation at kind"):
            lc.Certificate.build(kind=kind, title="t", matrices={"X": np.eye(2)},
                                 claims=[claim])
    with pytest.raises(lc.CertificateFormatError, match="schema violation at title"):
        lc.Certificate.build(kind="k", title="t" * 501, matrices={"X": np.eye(2)},
                             claims=[claim])


def test_structured_build_checks_kind_like_the_loader():
    from lmicoop.claims import Claim, Constraint
    from lmicoop.scale.certificate import StructuredCertificate
    from lmicoop.verification import expr as E

    claim = Claim(name="pos", reference="r", statement="s", kind="lmi",
                  constraints=(Constraint("c", E.mat("X"), ">", "1/2"),))
    with pytest.raises(lc.CertificateFormatError, match="kind"):
        StructuredCertificate.build(kind="bad kind", title="t", matrices={"X": np.eye(2)},
                                    sparse_matrices={}, claims=[claim])


# ------------------------------------------------ undecided is not FAILED
@pytest.fixture(scope="module")
def nonconvergence(tmp_path_factory):
    from lmicoop.switching import nonconvergence_certificate
    from lmicoop.switching.thesis import ch4_signal, ch4_thesis_gains, ch4_topology

    cert, ver = nonconvergence_certificate(ch4_topology(), ch4_signal((1, 2, 4, 6)),
                                           ch4_thesis_gains()["G"], 1.5, agent=2)
    return cert.save(tmp_path_factory.mktemp("nc") / "nc.json")


def test_undecided_claim_prints_undecided_and_exits_5(nonconvergence, capsys):
    code, out, _ = run(capsys, "verify", str(nonconvergence), "--fast")
    assert code == 5
    assert "UNDECIDED: agent_2_does_not_converge" in out and "FAILED" not in out
    rep = lc.Certificate.load(nonconvergence).verify(mode="fast")
    assert rep.verdict == "undecided" and rep.undecided == ["agent_2_does_not_converge"]
    assert not rep.ok and rep.to_dict()["verdict"] == "undecided"
    code, out, _ = run(capsys, "verify", str(nonconvergence), "--exact")
    assert code == 0 and "VERIFIED" in out


def test_a_refuted_claim_is_still_failed(nonconvergence, tmp_path, capsys):
    d = json.loads(open(nonconvergence).read())
    # claim far more than the full-rank (strict) constraint's evidence gives: refuted
    for c in d["claims"]:
        for k in c["constraints"]:
            if k["name"] == "full_rank":
                k["margin"] = "1000000"
    from lmicoop.certificate import canonical_hash

    d["sha256"] = canonical_hash(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    code, out, _ = run(capsys, "verify", str(p), "--exact")
    assert code == 1 and "FAILED: agent_2_does_not_converge" in out


# ------------------------------------------------ simulate --plot into a missing folder
def test_simulate_plot_creates_missing_folder(tmp_path, capsys):
    cert = tmp_path / "c.json"
    assert run(capsys, "design", CH2, "--out", str(cert))[0] == 0
    plot = tmp_path / "missing_dir" / "deeper" / "x.png"
    code, out, err = run(capsys, "simulate", str(cert), "--t-final", "40", "--plot",
                         str(plot))
    assert code == 0 and "Traceback" not in err, err
    assert plot.exists() and plot.with_name("x_errors.png").exists()


def test_simulate_plot_into_unwritable_place_is_one_line(tmp_path, capsys):
    cert = tmp_path / "c.json"
    assert run(capsys, "design", CH2, "--out", str(cert))[0] == 0
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, _, err = run(capsys, "simulate", str(cert), "--plot", str(blocker / "x.png"))
    assert code == 2 and "--plot" in err and err.count("\n") == 1


# ------------------------------------------------ given gains that destabilise: exit 1
@pytest.mark.parametrize("gains, feedback, text", [
    ({"K1": [[1, 1]]}, "state", "K1 does not stabilise A_i + B_i K1_i for agent(s) 1, 2, 3, 4"),
    ({"K1": [[-8, -4]], "H": [[8], [4]]}, "output", "H does not stabilise A_i + H_i Cx_i"),
    ({"K1": [[-8, -4]], "G": [[[-1, 0], [0, -1], [0, 0], [0, 0]],
                              [[0, 0], [0, 0], [-1, 0], [0, -1]], None, None]},
     "state", "averaged matrix R of (2.15) not Hurwitz"),
])
def test_destabilising_given_gains_exit_1_naming_the_property(tmp_path, capsys, gains,
                                                              feedback, text):
    out = tmp_path / "c.json"
    code, _, err = run(capsys, "design", _problem_file(tmp_path, gains), "--feedback",
                       feedback, "--out", str(out))
    assert code == 1, err
    assert text in err and "claim" in err and err.count("\n") == 1
    assert not out.exists()


def test_destabilising_given_gains_api_raise_claim_error():
    prob = lc.examples.ch2_problem()
    with pytest.raises(lc.ClaimError, match="K1_i_stabilizes") as info:
        lc.design_corp(prob, gains={"K1": [[1, 1]]})
    assert isinstance(info.value, lc.CertificateError)  # still a CertificateError


# ------------------------------------------------ CORP with one Agent
def test_corp_accepts_a_single_agent():
    leader = lc.Exosystem([[0.0, 1.0], [-1.0, 0.0]])
    agent = lc.Agent(A=[[0.0, 1.0], [0.0, 0.0]], B=[[0.0], [1.0]], C=[[1.0, 0.0]], D=[[0.0]],
                     E=[[0.0, 0.0], [1.0, 0.0]], F=[[-1.0, 0.0]], Cw=[[1.0, 0.0]])
    g = lc.Digraph.from_edges(1, [(0, 1)])
    p = lc.CORP(leader, agent, g)
    assert p.N == 1 and p.agents == (agent,)
    assert lc.check(p).ok
    with pytest.raises(lc.InputValueError, match="sequence"):
        lc.CORP(leader, 5, g)


# ------------------------------------------------ check() with a path
def test_check_accepts_a_problem_file_path():
    from pathlib import Path

    assert lc.check(CH2).ok and lc.check(Path(CH2), feedback="output").ok
    with pytest.raises(lc.InputValueError, match="cannot read problem file"):
        lc.check("no/such/file.yaml")
    with pytest.raises(lc.InputValueError, match="check needs an lmicoop.CORP"):
        lc.check(42)
    with pytest.raises(lc.InputValueError, match="feedback"):
        lc.check(CH2, feedback="sideways")


# ------------------------------------------------ duplicate edges
def test_duplicate_edges_are_an_error_naming_the_edge():
    with pytest.raises(lc.InputValueError, match=r"edge #2 \(0, 1, 2.0\): duplicate of edge "
                                                 r"#0 \(0 -> 1\)"):
        lc.Digraph.from_edges(2, [(0, 1, 1.0), (1, 2), (0, 1, 2.0)])
    g = lc.Digraph.from_edges(2, [(0, 1, 1.0), (1, 2), (2, 1, 3.0)])  # both directions: fine
    assert g.adjacency[1, 2] == 3.0 and g.adjacency[2, 1] == 1.0


def test_duplicate_edges_in_a_problem_file(tmp_path, capsys):
    p = _problem_file(tmp_path, graph={"edges": [[0, 1], [0, 2], [1, 3], [0, 1], [3, 4]]})
    code, _, err = run(capsys, "check", p)
    assert code == 2 and "duplicate" in err and err.count("\n") == 1


# ------------------------------------------------ informative claims printed as such
def test_informative_claims_printed_as_informative(tmp_path, capsys):
    code, out, _ = run(capsys, "design", CH2, "--use-thesis-gains", "--out",
                       str(tmp_path / "t.json"))
    assert code == 0
    assert "[FAIL] lemma_2_4_3_agent_1" not in out
    head, sep, tail = out.partition("informative claims (reported only; they do not affect "
                                    "validity):")
    assert sep and "[info: does not hold] lemma_2_4_3_agent_1" in tail
    assert "lemma_2_4_3" not in head.split("designed")[-1]  # not among the required claims
    assert "VERIFIED (mode exact)" in tail
    code, out, _ = run(capsys, "verify", str(tmp_path / "t.json"))
    assert code == 0 and "[info: does not hold] lemma_2_4_3_agent_1" in out
    assert "[FAIL]" not in out


def test_demo_prints_informative_claims_as_informative(tmp_path, capsys):
    from lmicoop.corp.thesis import run_ch2_example

    run_ch2_example(tmp_path, t_final=5.0)  # (too short for the final-ratio check)
    out = capsys.readouterr().out
    assert "[FAIL]" not in out
    assert "[info: does not hold] lemma_2_4_3_agent_1" in out
