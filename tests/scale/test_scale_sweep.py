"""Sweeps: local pool, Dask LocalCluster, 200 random instances, bad input, resume."""

import csv
import json

import pytest

from lmicoop.errors import InputValueError
from lmicoop.scale import check_large
from lmicoop.scale.generators import (
    combined_detectable,
    random_digraph,
    random_large_problem,
    random_measurement_split,
    thesis_exosystem,
)
from lmicoop.scale.sweep import cli_main, run_sweep


def _rows(out):
    with open(out / "results.csv") as fh:
        return list(csv.DictReader(fh))


def _spec(tmp_path, text, name="spec.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


SMALL = """
name: small
mode: random
samples: {n}
seed: 7
problem: {{N: 6, passive_fraction: 0.3, observer_rtol: 0.3, t_final: 4.0, dt: 0.05,
           verify_mode: auto}}
parameters:
  mu: {{uniform: [0.5, 3.0]}}
  seed: {{range: [0, 100000]}}
  N: {{values: [4, 6, 8]}}
  kind: {{choice: [local, uniform]}}
tasks: [design, simulation]
"""


def test_dask_sweep(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = _spec(tmp_path, SMALL.format(n=6))
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        code = cli_main([str(spec), "--out", str(tmp_path / "o"), "--scheduler",
                         cluster.scheduler_address, "--no-progress"])
    assert code == 0
    rows = _rows(tmp_path / "o")
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    assert (tmp_path / "o" / "plots").exists()


def test_200_random_instances_certified_and_simulated(tmp_path):
    spec = _spec(tmp_path, SMALL.format(n=200))
    s = run_sweep(str(spec), out=tmp_path / "o200", workers=2, progress=False)
    rows = _rows(tmp_path / "o200")
    assert len(rows) == 200
    bad = [r for r in rows if r["status"] != "ok"]
    assert not bad, bad[:3]
    assert all(r["verified"] == "True" for r in rows)
    assert all(r["sim_agrees"] == "True" for r in rows)
    assert s["failed"] == 0


def test_failed_points_recorded_and_resume(tmp_path):
    spec = _spec(tmp_path, """
mode: grid
problem: {N: 5, passive_fraction: 0.0, observer_rtol: 0.3}
parameters:
  mu: [1.0, -1.0]
""")
    out = tmp_path / "o"
    assert cli_main([str(spec), "--out", str(out), "--no-progress", "--workers", "1"]) == 1
    rows = _rows(out)
    assert {r["status"] for r in rows} == {"ok", "failed"}
    fail = [r for r in rows if r["status"] == "failed"][0]
    assert "mu must be > 0" in fail["error"]
    # rerun without --resume: refused; with --resume: nothing to do, same table
    assert cli_main([str(spec), "--out", str(out), "--no-progress"]) == 2
    assert cli_main([str(spec), "--out", str(out), "--no-progress", "--resume"]) == 1
    assert len(_rows(out)) == 2
    assert json.loads((out / "spec.json").read_text())["n_points"] == 2


@pytest.mark.parametrize("text, msg", [
    ("parameters: {bogus: [1, 2]}", "unknown parameter"),
    ("parameters: {mu: []}", "empty list"),
    ("parameters: {N: {range: [5, 5]}}", "is empty"),
    ("mode: random\nsamples: 3\nparameters: {mu: {uniform: [2, 1]}}", "empty or invalid"),
    ("foo: 1", "unknown key"),
    ("tasks: [dance]", "tasks"),
    ("mode: grid\nparameters: {mu: {uniform: [1, 2]}}", "needs mode 'random'"),
    ("[1, 2", "not valid YAML"),
])
def test_bad_specs(tmp_path, capsys, text, msg):
    spec = _spec(tmp_path, text)
    out = tmp_path / "never"
    assert cli_main([str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_unreachable_scheduler(tmp_path, capsys):
    pytest.importorskip("distributed")
    spec = _spec(tmp_path, "parameters: {mu: [1.0]}")
    out = tmp_path / "never"
    assert cli_main([str(spec), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "cannot reach the Dask scheduler" in err and not out.exists()


def test_missing_spec_file(tmp_path, capsys):
    assert cli_main([str(tmp_path / "nope.yaml")]) == 2
    assert "cannot read sweep spec" in capsys.readouterr().err


def test_generators():
    top = random_digraph(200, mean_degree=3, passive_fraction=0.2, seed=1)
    assert top.n_active == 160
    S = thesis_exosystem().S
    Cws = random_measurement_split(S, 2, seed=3)
    assert combined_detectable(S, Cws) and not any(combined_detectable(S, [C]) for C in Cws)
    for kind in ("local", "uniform"):
        p = random_large_problem(150, kind=kind, seed=5)
        assert check_large(p).ok, check_large(p).first_failure()
        assert len(p.passive) == 30
    with pytest.raises(InputValueError):
        random_digraph(0)
