"""Every default call of issue 13's list, timed: does each finish within 60 s? (issue 13)

Run:  .venv/bin/python bench/bench_delay_defaults.py [--only SUB[,SUB...]] [--json OUT]
      [--timeout SECONDS] [--exact-cache FILE] [--no-exact]

Each case is one *default* call (``method="auto"``, no ``h_max`` / ``h_lo``) in a fresh
subprocess killed after ``--timeout`` seconds (default 150):

* the thesis's systems: the ch. 7 observer error (7.4) (4 delay functions; one common delay),
  constant and fast-varying; the ch. 6 predictor observer (the gain ``mu`` at ``h = 1.2``,
  ``certify_max_gain``); Ex1 (page 192), constant and fast;
* the networks of ``bench/bench_delay_scale.py`` (ring plus chords, ``q = 4``), ``N = 3, 5,
  10, 20, 50, 100``, identical agents with a common delay and heterogeneous agents with three
  delay classes, constant and fast-varying delays;
* the dense random 12-state 5-delay system;
* every PIETOOLS example through ``certify_windows`` (defaults).

Recorded per case: time of the call, the method chosen (``info["method_choice"]``),
certified value, exact value (constant-delay margin / window end, computed after the call
and cached in ``--exact-cache``; for fast-varying delays the constant-delay margin, an upper
reference), ratio, the 1-minute load average before and after (``os.getloadavg``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("LMICOOP_QUIET", "1")

import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

NS = (3, 5, 10, 20, 50, 100)


def cases() -> list[dict]:
    out = [
        {"name": "ch7 observer 4 delays constant", "sys": "ch7", "variation": "constant"},
        {"name": "ch7 observer 4 delays fast", "sys": "ch7", "variation": "fast"},
        {"name": "ch7 observer common constant", "sys": "ch7common", "variation": "constant"},
        {"name": "ch7 observer common fast", "sys": "ch7common", "variation": "fast"},
        {"name": "ch6 predictor gain tau=1.2", "sys": "ch6", "variation": "constant"},
        {"name": "Ex1 constant", "sys": "ex1", "variation": "constant"},
        {"name": "Ex1 fast", "sys": "ex1", "variation": "fast"},
    ]
    for kind, delays in (("identical", "common"), ("hetero", "classes")):
        for var in ("constant", "fast"):
            for N in NS:
                out.append({"name": f"{kind} N={N} {var}", "sys": "net", "N": N, "kind": kind,
                            "delays": delays, "variation": var})
    out.append({"name": "dense 12x5 constant", "sys": "dense", "variation": "constant"})
    for ex in ("A", "B", "D", "E", "page192", "spring3", "spring5", "spring10"):
        out.append({"name": f"PIETOOLS {ex} windows", "sys": "pietools", "ex": ex,
                    "variation": "constant"})
    return out


def build(spec):
    from lmicoop import delay as dl
    from lmicoop.delay import benchmarks as B

    s = spec["sys"]
    if s == "ch7":
        return dl.thesis_example_ch6().observer_error(0.06)
    if s == "ch7common":
        return dl.thesis_example_ch6().observer_error(0.06, delays="common")
    if s == "ex1":
        return B.page_192()
    if s == "dense":
        from bench_delay_scale import random_dense

        return random_dense()
    if s == "net":
        from bench_delay_scale import network

        return network(spec["N"], spec["kind"], spec["delays"])
    if s == "pietools":
        ex = spec["ex"]
        if ex.startswith("spring"):
            return B.spring_network(int(ex[6:]))
        return {"A": B.example_A, "B": B.example_B, "D": B.example_D, "E": B.example_E,
                "page192": B.page_192}[ex]()
    raise ValueError(s)


def run_case(spec: dict) -> dict:
    from lmicoop import delay as dl

    out = dict(spec)
    out["load_start"] = round(os.getloadavg()[0], 2)
    t0 = time.perf_counter()
    try:
        if spec["sys"] == "ch6":
            ex = dl.thesis_example_ch6()
            fam = lambda m: ex.predictor_error(m, tau1=1.2, tau2=1.2)  # noqa: E731
            b = dl.certify_max_gain(fam, 1.2, mu_max=1.0)
            out.update(value=b.value, method=_method(b))
        elif spec["sys"] == "pietools":
            w = dl.certify_windows(build(spec))
            out["windows"] = [
                {"start": x.start, "end": x.end, "upper": x.h_upper, "lower": x.h_lower,
                 "interval": None if x.interval is None else [x.interval.h_lo,
                                                              x.interval.h_hi],
                 "order": x.order, "time_s": round(x.time_s, 2)} for x in w.windows]
            out["method"] = w.info.get("method_choice", {}).get("chosen")
            out["ratios"] = [_window_ratio(x) for x in out["windows"]]
            out["value"] = min(out["ratios"]) if out["ratios"] else None
        else:
            b = dl.certify_max_delay(build(spec), variation=spec["variation"])
            out.update(value=b.value, method=_method(b))
            out["note"] = (b.info.get("method_choice") or {}).get("reason", "")[:200]
    except Exception as exc:  # report, do not crash the bench
        out["error"] = f"{type(exc).__name__}: {str(exc)[:300]}"
    out["time_s"] = round(time.perf_counter() - t0, 2)
    out["load_end"] = round(os.getloadavg()[0], 2)
    return out


def _window_ratio(x: dict) -> float | None:
    best = max([v for v in (x["upper"], (x["interval"] or [None, None])[1]) if v is not None],
               default=None)
    return None if best is None else best / x["end"]


def _method(b) -> str:
    mc = b.info.get("method_choice") if hasattr(b, "info") else None
    if mc:
        return mc["chosen"]
    return b.method + (f" N={b.order}" if b.order not in (None, 0, 1) else "")


def exact_of(spec: dict):
    """The reference value (not timed): constant-delay margin, ch. 6 gain margin."""
    from lmicoop import delay as dl
    from lmicoop.delay import decouple, spectrum_sparse

    if spec["sys"] == "pietools":
        return None
    if spec["sys"] == "ch6":
        ex = dl.thesis_example_ch6()
        return dl.exact_gain_margin(lambda m: ex.predictor_error(m, tau1=1.2, tau2=1.2), 1.2,
                                    mu_min=0.01, mu_max=1.0, grid=25, rtol=1e-5)
    system = build(spec)
    if spec["sys"] == "net" and spec["kind"] == "identical":
        return decouple.decoupled_delay_margin(system, 4)[0]
    if system.n >= 40:
        return spectrum_sparse.exact_delay_margin_sparse(system)
    return dl.exact_delay_margin(system)


def _sub(args: list[str], timeout: float):
    env = {**os.environ, "PYTHONPATH": os.environ.get("PYTHONPATH", "")}
    try:
        p = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True,
                           timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return None
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        return {"error": (p.stderr.strip().splitlines() or ["no output"])[-1][:300]}
    return json.loads(lines[-1])


def _fmt(x, nd=6):
    return "-" if x is None else (f"{x:.{nd}g}" if isinstance(x, float) else str(x))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ("--case", "--exact"):
        spec = json.loads(argv[1])
        res = run_case(spec) if argv[0] == "--case" else {"exact": exact_of(spec)}
        print(json.dumps(res, default=float))
        return 0
    opt = {a.split("=")[0]: (a.split("=", 1)[1] if "=" in a else True) for a in argv}
    timeout = float(opt.get("--timeout", 150))
    only = [s for s in str(opt.get("--only", "")).split(",") if s]
    cache_path = Path(opt.get("--exact-cache", "/tmp/bench_delay_defaults_exact.json"))
    cache = json.loads(cache_path.read_text()) if cache_path.exists() else {}
    print(f"uptime: {os.popen('uptime').read().strip()}")
    rows = []
    for spec in cases():
        if only and not any(s in spec["name"] for s in only):
            continue
        res = _sub(["--case", json.dumps(spec)], timeout)
        if res is None:
            res = {**spec, "time_s": f">{timeout:g} (killed)", "load_end":
                   round(os.getloadavg()[0], 2)}
        if "--no-exact" not in opt and spec["sys"] != "pietools" and spec["name"] not in cache:
            key = json.dumps({k: v for k, v in spec.items() if k not in ("name", "variation")},
                             sort_keys=True)
            if key not in cache:
                ex = _sub(["--exact", json.dumps(spec)], 900)
                cache[key] = None if ex is None else ex.get("exact")
                cache_path.write_text(json.dumps(cache))
            res["exact"] = cache[key]
        exact = res.get("exact")
        if res.get("ratio") is None and exact and res.get("value") is not None:
            res["ratio"] = res["value"] / exact
        if spec["sys"] == "pietools":
            res["ratio"] = res.get("value")
        rows.append(res)
        print(f"| {spec['name']} | {res.get('method', '-')} | {_fmt(res.get('value'))} | "
              f"{_fmt(exact)} | {_fmt(res.get('ratio'), 4)} | {res['time_s']} | "
              f"{res.get('load_start', '-')}-{res.get('load_end', '-')} | "
              f"{res.get('error', '')[:120]} |", flush=True)
    if "--json" in opt:
        Path(opt["--json"]).write_text(json.dumps(rows, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
