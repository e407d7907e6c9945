"""Parameter sweeps: ``lmicoop sweep SPEC [--scheduler ADDRESS] [--out DIR] [--resume]``.

A SPEC (YAML or JSON, format in ``docs/scale.md``) names a problem family, the swept
parameters (grid or random sample) and the tasks per point (``design`` — which
includes the structured certificate and its verification — and ``simulation``).
Points run on a local process pool by default or on a Dask distributed cluster
(``--scheduler ADDRESS``).  Every finished point is written at once to
``OUT/points/<id>.json`` (failed points with their error), so an interrupted sweep
resumes with ``--resume``; at the end the points are gathered into ``results.csv``
(and ``results.parquet`` when pyarrow is installed) plus ``plots/*.png``.

Bad input (unknown keys or parameters, empty ranges, an unreachable scheduler) raises
:class:`~lmicoop.errors.InputValueError` with a one-line message *before* any file is
written.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import itertools
import json
import math
import os
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from ..errors import InputValueError, LmicoopError

__all__ = ["PROBLEM_PARAMS", "DESIGN_PARAMS", "SIM_PARAMS", "load_spec", "validate_spec",
           "expand_points", "run_point", "run_sweep", "cli_main"]

#: Parameters of the problem family (:func:`lmicoop.scale.generators.random_large_problem`).
PROBLEM_PARAMS = {
    "N": int, "kind": str, "mean_degree": float, "passive_fraction": float, "window": int,
    "n_dyn_types": int, "n_meas_groups": int, "measuring_fraction": float,
    "leader_weight": float, "seed": int, "weight_noise": float,
}
#: Options of :func:`lmicoop.scale.design_corp_large`.
DESIGN_PARAMS = {
    "mu": float, "decay_K": float, "decay_H": float, "observer_decay": float,
    "gain_bound": float, "decay_fraction": float, "envelope_fraction": float, "feedback": str,
    "verify_mode": str, "observer_rtol": float,
}
#: Options of :func:`lmicoop.scale.simulate.simulate_large`.
SIM_PARAMS = {"t_final": float, "dt": float, "delay": float, "sim_seed": int}
ALL_PARAMS = {**PROBLEM_PARAMS, **DESIGN_PARAMS, **SIM_PARAMS}
TASKS = ("design", "simulation")
_TOP = {"name", "mode", "samples", "seed", "problem", "parameters", "tasks", "outputs",
        "timeout"}
_DEFAULT_PROBLEM = {"N": 20, "kind": "local", "mean_degree": 3.0, "passive_fraction": 0.2,
                    "window": 4, "n_dyn_types": 2, "n_meas_groups": 2,
                    "measuring_fraction": 0.1, "leader_weight": 1.0, "seed": 0,
                    "weight_noise": 0.0}


# --------------------------------------------------------------------------
# spec
# --------------------------------------------------------------------------


def load_spec(path) -> dict:
    """Read a YAML/JSON spec file (safe loader) and validate it."""
    from ..model.files import read_mapping

    spec = read_mapping(path, what="sweep spec")
    return validate_spec(spec, source=str(path))


def _axis(name, val, where):
    """Values of one grid axis, or a sampler description for random mode."""
    kind = ALL_PARAMS[name]
    if isinstance(val, list):
        if not val:
            raise InputValueError(f"{where}: parameter {name!r} has an empty list of values")
        return ("values", [_cast(name, v, where) for v in val])
    if isinstance(val, dict):
        if len(val) != 1:
            raise InputValueError(f"{where}: parameter {name!r} needs exactly one of values, "
                                  "range, linspace, uniform, loguniform, choice")
        (k, a), = val.items()
        if k in ("values", "choice"):
            if not isinstance(a, list) or not a:
                raise InputValueError(f"{where}: parameter {name!r}: {k} must be a non-empty "
                                      "list")
            return (k, [_cast(name, v, where) for v in a])
        if k == "range":
            if not (isinstance(a, list) and 1 <= len(a) <= 3):
                raise InputValueError(f"{where}: parameter {name!r}: range is [stop], "
                                      "[start, stop] or [start, stop, step]")
            r = list(range(*[int(x) for x in a]))
            if not r:
                raise InputValueError(f"{where}: parameter {name!r}: range {a} is empty")
            return ("values", [_cast(name, v, where) for v in r])
        if k == "linspace":
            if not (isinstance(a, list) and len(a) == 3 and int(a[2]) >= 1):
                raise InputValueError(f"{where}: parameter {name!r}: linspace is "
                                      "[start, stop, count >= 1]")
            return ("values", [_cast(name, float(v), where)
                               for v in np.linspace(a[0], a[1], int(a[2]))])
        if k in ("uniform", "loguniform"):
            if not (isinstance(a, list) and len(a) == 2):
                raise InputValueError(f"{where}: parameter {name!r}: {k} is [low, high]")
            lo, hi = float(a[0]), float(a[1])
            if not lo < hi or (k == "loguniform" and lo <= 0):
                raise InputValueError(f"{where}: parameter {name!r}: {k} range [{lo}, {hi}] is "
                                      "empty or invalid")
            if kind is str:
                raise InputValueError(f"{where}: parameter {name!r} is not numeric")
            return (k, [lo, hi])
        raise InputValueError(f"{where}: parameter {name!r}: unknown sampler {k!r}")
    return ("values", [_cast(name, val, where)])


def _cast(name, v, where):
    kind = ALL_PARAMS[name]
    try:
        if kind is int:
            if isinstance(v, bool) or float(v) != int(v):
                raise ValueError
            return int(v)
        if kind is float:
            if isinstance(v, bool):
                raise ValueError
            x = float(v)
            if not math.isfinite(x):
                raise ValueError
            return x
        if not isinstance(v, str):
            raise ValueError
        return v
    except (TypeError, ValueError):
        raise InputValueError(f"{where}: parameter {name!r} needs a {kind.__name__}, got "
                              f"{v!r}") from None


def validate_spec(spec, *, source="spec") -> dict:
    """Check a parsed spec; returns a normalised copy (raises InputValueError)."""
    if not isinstance(spec, dict):
        raise InputValueError(f"{source}: a sweep spec must be a mapping")
    unknown = sorted(set(spec) - _TOP)
    if unknown:
        raise InputValueError(f"{source}: unknown key(s) {', '.join(unknown)}; known: "
                              f"{', '.join(sorted(_TOP))}")
    mode = spec.get("mode", "grid")
    if mode not in ("grid", "random"):
        raise InputValueError(f"{source}: mode must be 'grid' or 'random', got {mode!r}")
    fixed = spec.get("problem", {}) or {}
    params = spec.get("parameters", {}) or {}
    for sect, d in (("problem", fixed), ("parameters", params)):
        if not isinstance(d, dict):
            raise InputValueError(f"{source}: '{sect}' must be a mapping")
        bad = sorted(set(d) - set(ALL_PARAMS))
        if bad:
            raise InputValueError(f"{source}: unknown parameter(s) {', '.join(bad)} in "
                                  f"'{sect}'; known: {', '.join(sorted(ALL_PARAMS))}")
    axes = {k: _axis(k, v, source) for k, v in params.items()}
    fixed = {k: _cast(k, v, source) for k, v in fixed.items()}
    tasks = spec.get("tasks", ["design"])
    if isinstance(tasks, str):
        tasks = [tasks]
    if not isinstance(tasks, list) or not tasks or any(t not in TASKS for t in tasks):
        raise InputValueError(f"{source}: tasks must be a non-empty list of {list(TASKS)}, got "
                              f"{tasks!r}")
    if "simulation" in tasks and "design" not in tasks:
        tasks = ["design"] + list(tasks)
    samples = spec.get("samples")
    if mode == "random":
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise InputValueError(f"{source}: random mode needs 'samples' >= 1, got {samples!r}")
    else:
        if samples is not None:
            raise InputValueError(f"{source}: 'samples' is only for mode 'random'")
        for k, (kind, _) in axes.items():
            if kind in ("uniform", "loguniform"):
                raise InputValueError(f"{source}: parameter {k!r}: {kind} needs mode 'random'")
    outputs = spec.get("outputs", {}) or {}
    if not isinstance(outputs, dict) or set(outputs) - {"format", "plots"}:
        raise InputValueError(f"{source}: outputs takes 'format' (csv|parquet) and 'plots'")
    fmt = outputs.get("format", "csv")
    if fmt not in ("csv", "parquet"):
        raise InputValueError(f"{source}: outputs.format must be 'csv' or 'parquet'")
    for k, v in {**fixed, **{a: b[1][0] for a, b in axes.items() if b[0] in
                            ("values", "choice")}}.items():
        if k == "kind" and v not in ("local", "uniform"):
            raise InputValueError(f"{source}: kind must be 'local' or 'uniform', got {v!r}")
        if k == "feedback" and v not in ("state", "output"):
            raise InputValueError(f"{source}: feedback must be 'state' or 'output', got {v!r}")
    seed = spec.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise InputValueError(f"{source}: seed must be an integer")
    timeout = spec.get("timeout")
    if timeout is not None and (not isinstance(timeout, int | float) or timeout <= 0):
        raise InputValueError(f"{source}: timeout must be a positive number of seconds")
    return {"name": str(spec.get("name", "sweep")), "mode": mode, "samples": samples,
            "seed": seed, "problem": fixed, "axes": axes, "tasks": tasks,
            "outputs": {"format": fmt, "plots": bool(outputs.get("plots", True))},
            "timeout": timeout}


def expand_points(spec: dict) -> list:
    """All points of a validated spec: list of dicts of parameter values (with ``id``)."""
    axes = spec["axes"]
    names = sorted(axes)
    pts = []
    if spec["mode"] == "grid":
        for combo in itertools.product(*[axes[n][1] for n in names]):
            pts.append(dict(zip(names, combo)))
    else:
        rng = np.random.default_rng(spec["seed"])
        for _ in range(spec["samples"]):
            d = {}
            for n in names:
                kind, a = axes[n]
                if kind in ("values", "choice"):
                    d[n] = a[int(rng.integers(0, len(a)))]
                elif kind == "uniform":
                    d[n] = _cast(n, float(rng.uniform(a[0], a[1])), "sample")
                else:
                    d[n] = _cast(n, float(np.exp(rng.uniform(np.log(a[0]), np.log(a[1])))),
                                 "sample")
                if ALL_PARAMS[n] is int and kind in ("uniform", "loguniform"):
                    d[n] = int(round(d[n]))
            pts.append(d)
    out = []
    for k, d in enumerate(pts):
        full = {**_DEFAULT_PROBLEM, **spec["problem"], **d}
        key = json.dumps({"i": k, **full}, sort_keys=True)
        full["id"] = f"{k:05d}-{hashlib.sha256(key.encode()).hexdigest()[:10]}"
        out.append(full)
    return out


# --------------------------------------------------------------------------
# one point
# --------------------------------------------------------------------------


def run_point(point: dict, tasks=("design",)) -> dict:
    """Run one sweep point; never raises (errors are recorded in the row)."""
    t0 = time.perf_counter()
    row = {k: v for k, v in point.items()}
    row.update(status="ok", error="")
    try:
        from .design import design_corp_large
        from .generators import random_large_problem

        pargs = {k: point[k] for k in PROBLEM_PARAMS if k in point and k != "weight_noise"}
        prob = random_large_problem(**pargs)
        wn = float(point.get("weight_noise", 0.0) or 0.0)
        if wn:
            prob = _perturb_weights(prob, wn, point.get("seed", 0))
        row["n_types"] = len(prob.types)
        row["n_active"] = len(prob.active)
        dargs = {k: point[k] for k in DESIGN_PARAMS if k in point and k != "feedback"}
        fb = point.get("feedback", "state")
        d = design_corp_large(prob, feedback=fb, **dargs)
        row.update(decay_rate=d.decay_rate, envelope_rate=d.envelope_rate, kappa=d.kappa,
                   verified=bool(d.verification.ok) if d.verification is not None else None,
                   design_s=sum(d.timings.values()))
        if "simulation" in tasks:
            from .simulate import simulate_large

            tr = simulate_large(d, t_final=point.get("t_final", 10.0),
                                dt=point.get("dt", 0.02), delay=point.get("delay", 0.0),
                                seed=point.get("sim_seed", 0), record_e=False)
            row.update(sim_final_error=float(tr.e_norm[-1]),
                       sim_max_envelope_ratio=float(tr.max_ratio)
                       if tr.envelope is not None else None,
                       sim_agrees=bool(tr.envelope_ok) if tr.envelope is not None else None)
    except Exception as exc:  # noqa: BLE001 - a failed point is a result
        row["status"] = "failed"
        msg = str(exc).splitlines()[0] if str(exc) else ""
        row["error"] = f"{type(exc).__name__}: {msg}"[:500]
        row["traceback"] = traceback.format_exc()[-2000:]
    row["seconds"] = time.perf_counter() - t0
    return row


def _perturb_weights(prob, rel, seed):
    """Multiply every follower edge weight by ``1 + rel * U(-1, 1)`` (kept positive)."""
    import scipy.sparse as sp

    from .problem import LargeCORP

    rng = np.random.default_rng(10_000 + int(seed or 0))
    A = prob.adjacency.tolil()
    Af = sp.csr_matrix(A[1:, 1:])
    Af.data = Af.data * np.maximum(1 + rel * rng.uniform(-1, 1, Af.nnz), 1e-3)
    A[1:, 1:] = Af
    return LargeCORP(prob.leader, prob.types, prob.type_of, A.tocsr(), name=prob.name,
                     meta=prob.meta)


# --------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------


def _connect(address, timeout=5.0):
    try:
        from distributed import Client
    except ImportError:
        raise InputValueError("--scheduler needs the 'distributed' package (pip install "
                              "'dask[distributed]')") from None
    try:
        return Client(address, timeout=timeout)
    except Exception as exc:  # noqa: BLE001 - any connection failure is bad input
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputValueError(f"cannot reach the Dask scheduler at {address!r}: {msg[:200]}"
                              ) from None


def _progress(total, enabled):
    if not enabled:
        return None
    try:
        from tqdm import tqdm

        return tqdm(total=total, desc="sweep", unit="pt", file=sys.stderr)
    except ImportError:  # pragma: no cover - tqdm is optional
        return None


def _write_json_atomic(path: Path, data: dict):
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, sort_keys=True, default=_jsonable), encoding="utf-8")
    os.replace(tmp, path)


def _jsonable(x):
    if isinstance(x, np.integer | np.floating | np.bool_):
        return x.item()
    return str(x)


def run_sweep(spec, *, out="sweep-out", scheduler=None, resume=False, workers=None,
              progress=True) -> dict:
    """Run a sweep (spec: path or dict).  Returns a summary dict.

    Raises
    ------
    InputValueError
        Bad spec, unreachable scheduler, or an existing output folder without ``resume``
        (nothing is written in these cases).
    """
    spec = load_spec(spec) if isinstance(spec, str | Path) else validate_spec(spec)
    points = expand_points(spec)
    out = Path(out)
    spec_hash = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()
    meta_path = out / "spec.json"
    if out.exists() and any(out.iterdir()):
        if not resume:
            raise InputValueError(f"output folder {out} is not empty; use --resume to continue "
                                  "it or choose another --out")
        if meta_path.exists():
            old = json.loads(meta_path.read_text())
            if old.get("spec_hash") != spec_hash:
                raise InputValueError(f"{out} holds a different sweep (spec changed); use "
                                      "another --out")
    client = _connect(scheduler) if scheduler else None
    try:
        (out / "points").mkdir(parents=True, exist_ok=True)
        _write_json_atomic(meta_path, {"spec_hash": spec_hash, "spec": spec,
                                       "n_points": len(points)})
        done = {pth.stem for pth in (out / "points").glob("*.json")}
        todo = [pt for pt in points if pt["id"] not in done]
        bar = _progress(len(points), progress)
        if bar is not None:
            bar.update(len(points) - len(todo))
        tasks = tuple(spec["tasks"])
        n_fail = 0

        def finish(row):
            nonlocal n_fail
            n_fail += row.get("status") != "ok"
            _write_json_atomic(out / "points" / f"{row['id']}.json", row)
            if bar is not None:
                bar.update(1)

        if client is not None:
            from distributed import as_completed

            futs = [client.submit(run_point, pt, tasks, pure=False, key=f"lmicoop-{pt['id']}")
                    for pt in todo]
            by_key = {f.key: pt for f, pt in zip(futs, todo)}
            for f in as_completed(futs):
                try:
                    row = f.result()
                except Exception as exc:  # noqa: BLE001 - worker died: record the point
                    row = {**by_key[f.key], "status": "failed",
                           "error": f"{type(exc).__name__}: {str(exc)[:300]}"}
                finish(row)
        elif workers == 1 or len(todo) <= 1:
            for pt in todo:
                finish(run_point(pt, tasks))
        else:
            from concurrent.futures import ProcessPoolExecutor
            from concurrent.futures import as_completed as fas

            with ProcessPoolExecutor(max_workers=workers or os.cpu_count()) as ex:
                futs = {ex.submit(run_point, pt, tasks): pt for pt in todo}
                for f in fas(futs):
                    try:
                        row = f.result()
                    except Exception as exc:  # noqa: BLE001 - worker crash
                        row = {**futs[f], "status": "failed",
                               "error": f"{type(exc).__name__}: {str(exc)[:300]}"}
                    finish(row)
        if bar is not None:
            bar.close()
    finally:
        if client is not None:
            client.close()
    rows = [json.loads(pth.read_text()) for pth in sorted((out / "points").glob("*.json"))]
    table = _write_table(out, rows, spec["outputs"]["format"])
    plots = _plots(out, rows, sorted(spec["axes"])) if spec["outputs"]["plots"] else []
    n_ok = sum(r.get("status") == "ok" for r in rows)
    return {"points": len(points), "ok": n_ok, "failed": len(rows) - n_ok, "table": str(table),
            "plots": [str(p) for p in plots], "out": str(out)}


_COLUMNS_FIRST = ["id", "status", "error"]


def _write_table(out: Path, rows: list, fmt: str) -> Path:
    cols = []
    for r in rows:
        for k in r:
            if k not in cols and k != "traceback":
                cols.append(k)
    cols = [c for c in _COLUMNS_FIRST if c in cols] + [c for c in cols if c not in _COLUMNS_FIRST]
    path = out / "results.csv"
    tmp = out / "results.csv.tmp"
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in cols})
    os.replace(tmp, path)
    if fmt == "parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return path
        data = {c: [_cell(r.get(c)) for r in rows] for c in cols}
        table = pa.table({c: pa.array(v) if len({type(x) for x in v if x is not None}) <= 1
                          else pa.array([None if x is None else str(x) for x in v])
                          for c, v in data.items()})
        pq.write_table(table, out / "results.parquet")
        return out / "results.parquet"
    return path


def _cell(x):
    return x


#: axis labels with units for the swept parameters of the plots
_AXIS_LABELS = {"mu": "mu (observer coupling gain) [-]", "N": "N (number of agents)",
                "seed": "seed (random problem)", "t_final": "t_final [s]",
                "passive_fraction": "passive fraction [-]", "decay_fraction": "decay fraction [-]"}


def _plots(out: Path, rows: list, axes: list) -> list:
    """One plot per numeric swept parameter: certified decay rate [1/s] against it, the points
    of one seed (random problem) joined and coloured alike, with a seed legend (on the seed
    axis itself: grouped by the other swept parameter, when there is one)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plots import agent_color

    pdir = out / "plots"
    pdir.mkdir(exist_ok=True)
    ok = [r for r in rows if r.get("status") == "ok" and r.get("decay_rate") is not None]
    made = []
    for ax_name in axes:
        xs = [r.get(ax_name) for r in ok]
        if not xs or not all(isinstance(x, int | float) for x in xs):
            continue
        fig, ax = plt.subplots(figsize=(5.5, 3.6))
        others = [a for a in axes if a != ax_name and all(a in r for r in ok)]
        group = "seed" if "seed" in others else (others[0] if len(others) == 1 else None)
        keys = sorted({r[group] for r in ok}) if group else [None]
        for k, key in enumerate(keys):
            pts = sorted((r[ax_name], r["decay_rate"]) for r in ok
                         if group is None or r[group] == key)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=4, lw=0.9,
                    color=agent_color(k), label=None if group is None else f"{group} = {key}")
        ax.set_xlabel(_AXIS_LABELS.get(ax_name, ax_name))
        ax.set_ylabel("certified decay rate [1/s]")
        ax.set_yscale("log")
        ax.set_title(f"{len(ok)} certified points", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        if group is not None:
            ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        path = pdir / f"decay_vs_{ax_name}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        made.append(path)
    return made


# --------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------


def cli_main(argv: list[str]) -> int:
    """``lmicoop sweep SPEC [--scheduler ADDRESS] [--out DIR] [--resume] [--workers N]``.

    Exit codes: 0 every point succeeded, 1 some point failed (recorded in the table),
    2 bad input (one-line message on stderr, no result files).
    """
    ap = argparse.ArgumentParser(
        prog="lmicoop sweep",
        description="Run a parameter sweep of structured CORP designs (docs/scale.md).",
        epilog="example: lmicoop sweep sweep.yaml --out runs/mu --scheduler tcp://host:8786")
    ap.add_argument("spec", help="sweep spec file (YAML or JSON)")
    ap.add_argument("--scheduler", metavar="ADDRESS", default=None,
                    help="Dask distributed scheduler address (default: local process pool)")
    ap.add_argument("--out", metavar="DIR", default="sweep-out",
                    help="output folder (default: sweep-out)")
    ap.add_argument("--resume", action="store_true",
                    help="continue an interrupted sweep (default: start afresh)")
    ap.add_argument("--workers", type=int, default=None, help="local pool size (default: CPUs)")
    ap.add_argument("--no-progress", action="store_true",
                    help="no progress bar (default: a progress bar)")
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0) if exc.code in (0, None) else 2
    if args.workers is not None and args.workers < 1:
        print("lmicoop sweep: error: --workers must be >= 1", file=sys.stderr)
        return 2
    try:
        summary = run_sweep(args.spec, out=args.out, scheduler=args.scheduler,
                            resume=args.resume, workers=args.workers,
                            progress=not args.no_progress)
    except LmicoopError as exc:
        print(f"lmicoop sweep: error: {exc}", file=sys.stderr)
        return 2
    print(f"{summary['ok']}/{summary['points']} points ok, {summary['failed']} failed; "
          f"table {summary['table']}")
    return 0 if summary["failed"] == 0 else 1
