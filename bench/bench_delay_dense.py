"""Dense random 12-state, 5-delay system (issue 13): Jensen bound, old search vs lift search.

Run:  .venv/bin/python bench/bench_delay_dense.py [--json OUT] [--only old,lift]

The system is ``random_dense()`` of ``bench_delay_scale.py`` (seeded; exact margin 1.534597,
passed as ``h_max`` so the exact analysis is not timed).  Each variant runs in a fresh
subprocess, one after the other in the same run (the machine is shared: compare ratios):

* ``old``: ``certify_max_delay(..., method="jensen", lift=False)``, the bracketing search;
* ``lift``: ``lift=True`` (the default), the generalized-eigenvalue lift and Newton steps of
  :mod:`lmicoop.delay.gevp`.

Printed per variant: certified ``h``, final bracket, solver calls, lifted points, time,
fast verification and the load average.  One BLAS thread.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import json  # noqa: E402
import pathlib  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

EXACT = 1.534597  # exact_delay_margin(random_dense()), docs/delay.md
VARIANTS = {"old": {"lift": False}, "lift": {"lift": True}}


def run_variant(name: str) -> dict:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_delay_scale import random_dense

    from lmicoop.delay import certify_max_delay

    sysd = random_dense()
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    b = certify_max_delay(sysd, method="jensen", h_max=EXACT, rtol=1e-3, progress=True,
                          **VARIANTS[name])
    dt = time.perf_counter() - t0
    solves = [s for s in b.steps if s.get("status") != "lifted"]
    out = {"variant": name, "certified": b.value, "bracket": list(b.bracket),
           "rel_width": (b.bracket[1] - b.bracket[0]) / b.bracket[1],
           "solves": len(solves), "lifts": sum(1 for s in b.steps if s.get("status") == "lifted"),
           "solve_s": round(sum(s.get("time_s", 0.0) for s in solves), 2),
           "certify_s": round(dt, 2), "load": [round(load0, 1), round(os.getloadavg()[0], 1)],
           "steps": [{k: s.get(k) for k in ("h", "status", "t", "verdict", "time_s",
                                            "lifted_from")} for s in b.steps]}
    if b.certificate is not None:
        out["verified"] = bool(b.certificate.verify(mode="fast").ok)
    return out


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "--variant":
        print(json.dumps(run_variant(argv[1])))
        return 0
    names = argv[argv.index("--only") + 1].split(",") if "--only" in argv else list(VARIANTS)
    out_json = argv[argv.index("--json") + 1] if "--json" in argv else None
    rows = []
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores", flush=True)
    print("variant | certified | bracket | solves | lifts | certify s | solver s | verified | load")
    for name in names:
        p = subprocess.run([sys.executable, __file__, "--variant", name], stdout=subprocess.PIPE,
                           text=True)  # progress lines (stderr) pass through
        try:
            r = json.loads(p.stdout.strip().splitlines()[-1])
        except (IndexError, json.JSONDecodeError):
            r = {"variant": name, "error": f"exit {p.returncode}"}
            print(f"{name} | error: {r['error']}", flush=True)
            rows.append(r)
            continue
        rows.append(r)
        print(f"{name} | {r['certified']:.6f} | [{r['bracket'][0]:.6f}, {r['bracket'][1]:.6f}] "
              f"| {r['solves']} | {r['lifts']} | {r['certify_s']} | {r['solve_s']} | "
              f"{r.get('verified')} | {r['load']}", flush=True)
    if out_json:
        pathlib.Path(out_json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
