"""Dense random 12-state, 5-delay system (issue 13): Jensen bound, searches and solvers.

Run:  .venv/bin/python bench/bench_delay_dense.py [--json OUT] [--only old,lift,ipm]
      .venv/bin/python bench/bench_delay_dense.py --single [--h 1.3]
      .venv/bin/python bench/bench_delay_dense.py --bl2

The system is ``random_dense()`` of ``bench_delay_scale.py`` (seeded; exact margin 1.534597,
passed as ``h_max`` so the exact analysis is not timed).  Each variant runs in a fresh
subprocess, one after the other in the same run (the machine is shared: compare ratios):

* ``old``: ``certify_max_delay(..., method="jensen", lift=False)``, the bracketing search;
* ``lift``: ``lift=True`` (the default), the generalized-eigenvalue lift and Newton steps of
  :mod:`lmicoop.delay.gevp`, points proposed by Clarabel (``solver="clarabel"``);
* ``ipm``: the lift search with ``solver="ipm"`` (:mod:`lmicoop.delay.ipm`, CVXOPT ``conelp``
  with the structured KKT solver).

``--single``: one solve of the Jensen program at ``h`` (72-row LMI, 858 unknowns) by each
solver in a fresh process: Clarabel and CVXOPT through cvxpy, and :mod:`lmicoop.delay.ipm`
(solve time, iterations, t, whether the rigorous check passes).  ``--bl2``:
Bessel-Legendre N = 2 end to end with ``solver="ipm"`` (time, peak resident memory).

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
VARIANTS = {"old": {"lift": False, "solver": "clarabel"},
            "lift": {"lift": True, "solver": "clarabel"},
            "ipm": {"lift": True, "solver": "ipm"}}
SINGLE = ("CLARABEL", "CVXOPT", "ipm")


def run_single(name: str, h: float) -> dict:
    """One solve of the Jensen program at ``h`` by ``name`` (a cvxpy solver or ``ipm``)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_delay_scale import random_dense

    from lmicoop.delay.ipm import CvxoptKktSolver
    from lmicoop.delay.lk import _program_for, _spec
    from lmicoop.delay.solve import _check_point, _PartSolver

    sysd = random_dense()
    prog = _program_for(sysd, h, _spec("constant", None, "jensen", None))
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    if name == "ipm":
        s = CvxoptKktSolver(prog)
    else:
        s = _PartSolver(prog)
        s.solvers = (name,)
    t1 = time.perf_counter()
    res, values, t = s.solve(prog.g)
    t2 = time.perf_counter()
    att = res.attempts[-1] if res.attempts else {}
    iters = att.get("iterations")
    if iters is None and name != "ipm":
        st = s.prob.solver_stats
        iters = getattr(st, "num_iters", None)
        if iters is None and isinstance(getattr(st, "extra_stats", None), dict):
            iters = st.extra_stats.get("iterations")
    ok = _check_point(prog, values, 1e-9 * sysd.scale)[0] if values else False
    return {"solver": name, "h": h, "status": res.status, "t": t, "iterations": iters,
            "setup_s": round(t1 - t0, 2), "solve_s": round(t2 - t1, 2),
            "solver_s": att.get("time_s"), "checked": bool(ok),
            "unknowns": sum(r * (r + 1) // 2 if sy else r * c
                            for r, c, sy in prog.variables.values()),
            "rows": max(lmi.size for lmi in prog.lmis),
            "load": [round(load0, 1), round(os.getloadavg()[0], 1)]}


def run_bl2() -> dict:
    """Bessel-Legendre N = 2 with the structured backend: bound, time, peak memory."""
    import resource

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_delay_scale import random_dense

    from lmicoop.delay import certify_max_delay

    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    b = certify_max_delay(random_dense(), method="bessel-legendre", order=2, h_max=EXACT,
                          rtol=1e-3, solver="ipm", progress=True)
    dt = time.perf_counter() - t0
    return {"variant": "bl2-ipm", "certified": b.value, "ratio": (b.value or 0) / EXACT,
            "bracket": list(b.bracket), "solves": len(b.steps), "certify_s": round(dt, 2),
            "peak_rss_gb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
            "load": [round(load0, 1), round(os.getloadavg()[0], 1)]}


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
    if argv and argv[0] == "--single-one":
        print(json.dumps(run_single(argv[1], float(argv[2]))))
        return 0
    if "--bl2" in argv:
        print(json.dumps(run_bl2()))
        return 0
    if "--single" in argv:
        h = float(argv[argv.index("--h") + 1]) if "--h" in argv else 1.3
        print(f"load average {os.getloadavg()[0]:.1f}; one Jensen solve at h = {h}", flush=True)
        print("solver | status | t | iterations | solve s | solver s | checked | load")
        for name in SINGLE:
            p = subprocess.run([sys.executable, __file__, "--single-one", name, str(h)],
                               stdout=subprocess.PIPE, text=True)
            try:
                r = json.loads(p.stdout.strip().splitlines()[-1])
            except (IndexError, json.JSONDecodeError):
                print(f"{name} | error: exit {p.returncode}", flush=True)
                continue
            print(f"{name} | {r['status']} | {r['t']} | {r['iterations']} | {r['solve_s']} | "
                  f"{r['solver_s']} | {r['checked']} | {r['load']}", flush=True)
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
