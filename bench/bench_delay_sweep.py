"""Frequency-sweep delay margins (issue 13) beside the LK path: bound, exact, ratio, time, memory.

Run:  .venv/bin/python bench/bench_delay_sweep.py [--quick] [--with-lk] [--only SUBSTRING]

Cases (the networks of ``bench/bench_delay_scale.py``): heterogeneous ch. 7 observers on a
directed ring plus chords with a constant delay per link in three classes (N = 3, 10, 20,
50), identical observers with a common delay (N = 10, 100), and the dense random 12-state
5-delay system.  For each: ``certify_max_delay_sweep`` (kind ``delay-sweep-max-h``), its
certified end, the exact margin (``exact_delay_margin`` for <= 20 states, else
``exact_delay_margin_sparse``), their ratio, the time of the certificate (estimate + cover +
verification), the time of a fresh fast-mode verification of the saved file, the box count
and the peak memory of the case's process.  ``--with-lk`` adds the LK path of today's
``certify_max_delay`` / ``certify_max_delay_structured`` side by side where it still fits
(Jensen; minutes on this machine).  Every case runs in a fresh subprocess; one BLAS thread.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("LMICOOP_QUIET", "1")

import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def run_case(spec: dict) -> dict:
    from bench_delay_scale import network, random_dense

    from lmicoop import delay as dl
    from lmicoop.scale.certificate import load_certificate

    sysd = random_dense() if spec["kind"] == "dense" else network(
        spec["N"], spec["kind"], spec["delays"])
    out = {"name": spec["name"], "states": sysd.n}
    t0 = time.perf_counter()
    b = dl.certify_max_delay_sweep(sysd, progress=False)
    out["sweep_s"] = time.perf_counter() - t0
    out["certified"] = b.value
    out["boxes"] = b.info["boxes"]
    out["estimate"] = b.info["crossing_estimate"]
    with tempfile.TemporaryDirectory() as d:
        p = b.certificate.save(os.path.join(d, "c.json"))
        t1 = time.perf_counter()
        out["verify_ok"] = load_certificate(p).verify(mode="fast").ok
        out["verify_s"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    out["exact"] = (dl.exact_delay_margin(sysd) if sysd.n <= 20
                    else dl.exact_delay_margin_sparse(sysd, h_start=0.5 * b.value))
    out["exact_s"] = time.perf_counter() - t2
    out["ratio"] = out["certified"] / out["exact"]
    if spec.get("lk"):
        t3 = time.perf_counter()
        if spec["kind"] == "hetero" and spec["N"] > 3:
            lk = dl.certify_max_delay_structured(sysd, 4, method="jensen", rtol=1e-2,
                                                 progress=False)
        else:
            lk = dl.certify_max_delay(sysd, method="jensen", rtol=1e-3, progress=False)
        out["lk_s"] = time.perf_counter() - t3
        out["lk"] = lk.value
    out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def cases(quick: bool, lk: bool) -> list[dict]:
    out = [{"name": "hetero N=3 classes", "kind": "hetero", "N": 3, "delays": "classes",
            "lk": lk},
           {"name": "hetero N=10 classes", "kind": "hetero", "N": 10, "delays": "classes",
            "lk": lk},
           {"name": "dense random 12x5", "kind": "dense", "lk": lk}]
    if not quick:
        out += [{"name": "hetero N=20 classes", "kind": "hetero", "N": 20, "delays": "classes"},
                {"name": "hetero N=50 classes", "kind": "hetero", "N": 50, "delays": "classes"},
                {"name": "identical N=10 common", "kind": "identical", "N": 10,
                 "delays": "common"},
                {"name": "identical N=100 common", "kind": "identical", "N": 100,
                 "delays": "common"}]
    return out


def _fmt(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.{nd}f}" if abs(x) < 1e4 else f"{x:.3g}"
    return str(x)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--case":
        print(json.dumps(run_case(json.loads(argv[1]))))
        return 0
    only = argv[argv.index("--only") + 1].split(",") if "--only" in argv else None
    specs = [s for s in cases("--quick" in argv, "--with-lk" in argv)
             if only is None or any(o in s["name"] for o in only)]
    print(f"load {os.getloadavg()[0]:.1f} (1 min) on {os.cpu_count()} cores")
    print("| case | states | sweep h | exact | ratio | boxes | certify s | verify s | "
          "LK h (Jensen) | LK s | peak MB | verified |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    bad = 0
    for spec in specs:
        p = subprocess.run([sys.executable, __file__, "--case", json.dumps(spec)],
                           capture_output=True, text=True)
        if p.returncode != 0:
            print(f"| {spec['name']} | failed: {p.stderr.strip().splitlines()[-1][:120]} |")
            bad += 1
            continue
        r = json.loads(p.stdout.strip().splitlines()[-1])
        print(f"| {r['name']} | {r['states']} | {_fmt(r['certified'], 6)} | "
              f"{_fmt(r['exact'], 6)} | {_fmt(r['ratio'])} | {r['boxes']} | "
              f"{_fmt(r['sweep_s'], 1)} | {_fmt(r['verify_s'], 1)} | {_fmt(r.get('lk'), 6)} | "
              f"{_fmt(r.get('lk_s'), 1)} | {_fmt(r['peak_mb'], 0)} | {_fmt(r['verify_ok'])} |",
              flush=True)
        bad += not (r["verify_ok"] and r["ratio"] <= 1.0)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
