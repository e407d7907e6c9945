"""Benchmarks of issue #8 (large scale): one run, ratios side by side, printed table.

    python bench/bench_scale.py [--quick] [--mono 10,20]

* design + structured certificate + verification for N = 10, 100, 1000, 5000 agents
  (q = 4, mean degree 3, "local" random digraphs, 20 % passive agents), time and peak RSS;
* the monolithic formulation (one SDP with the full lq x lq network LMI) against the
  structured one at small N: time ratio and certified decay rates;
* vectorised simulation of N = 1000 agents for 50 s, without and with one delay.

BLAS threads are pinned to 1 (set OPENBLAS_NUM_THREADS before running to override):
on a small or loaded machine multithreaded BLAS makes small factorizations erratic.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

warnings.filterwarnings("ignore")


def rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="N up to 1000, monolithic N = 10 only")
    ap.add_argument("--mono", default="10,25", help="N values for the monolithic comparison")
    ap.add_argument("--sizes", default="10,100,1000,5000")
    args = ap.parse_args(argv)
    from lmicoop.scale import design_corp_large
    from lmicoop.scale.generators import random_large_problem
    from lmicoop.scale.simulate import simulate_large

    sizes = [int(x) for x in args.sizes.split(",")]
    monos = [int(x) for x in args.mono.split(",")]
    if args.quick:
        sizes = [n for n in sizes if n <= 1000]
        monos = monos[:1]
    print(f"python {sys.version.split()[0]}, OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS')}, cpus {os.cpu_count()}")
    design_corp_large(random_large_problem(8, seed=0))  # warm-up (imports, solver)
    print("\n== design + certificate + verify (structured) ==")
    print(f"{'N':>6} {'types':>5} {'build s':>8} {'checks':>7} {'synth':>7} {'network':>8} "
          f"{'cert':>7} {'verify':>7} {'total s':>8} {'s/agent*1e3':>11} {'decay':>10} "
          f"{'peakRSS GB':>10}")
    prev = None
    for N in sizes:
        t0 = time.perf_counter()
        p = random_large_problem(N, seed=1)
        tb = time.perf_counter() - t0
        t0 = time.perf_counter()
        d = design_corp_large(p)
        tot = time.perf_counter() - t0
        assert d.verification.ok
        tm = d.timings
        print(f"{N:>6} {len(p.types):>5} {tb:>8.2f} {tm['checks']:>7.2f} {tm['synthesis']:>7.2f} "
              f"{tm['network']:>8.2f} {tm['certificate']:>7.2f} {tm['verify']:>7.2f} "
              f"{tot:>8.2f} {1e3 * tot / N:>11.3f} {d.decay_rate:>10.3g} {rss_gb():>10.2f}",
              flush=True)
        prev = (N, tot) if prev is None else prev
    print("\n== structured vs monolithic (one SDP with the full lq x lq LMI) ==")
    print(f"{'N':>4} {'struct s':>9} {'mono s':>9} {'ratio':>7} {'decay struct':>13} "
          f"{'decay mono':>11} {'rel diff':>9}")
    for N in monos:
        p = random_large_problem(N, seed=1)
        t0 = time.perf_counter()
        a = design_corp_large(p)
        ta = time.perf_counter() - t0
        t0 = time.perf_counter()
        b = design_corp_large(p, observer="monolithic")
        tb = time.perf_counter() - t0
        rel = abs(a.decay_rate - b.decay_rate) / b.decay_rate
        print(f"{N:>4} {ta:>9.2f} {tb:>9.2f} {tb / ta:>7.1f} {a.decay_rate:>13.6g} "
              f"{b.decay_rate:>11.6g} {rel:>9.2e}", flush=True)
    print("\n== vectorised simulation, N = 1000, 50 s (RK4, dt = 0.02) ==")
    d = design_corp_large(random_large_problem(1000, seed=1), verify_mode="none")
    for delay in (0.0, 0.05):
        t0 = time.perf_counter()
        tr = simulate_large(d, t_final=50.0, dt=0.02, delay=delay, record_e=False)
        ts = time.perf_counter() - t0
        extra = (f"max |x_e|/envelope = {tr.max_ratio:.3g}" if delay == 0 else
                 f"|e(50)| = {tr.e_norm[-1]:.3g}")
        print(f"delay {delay:>5}: {ts:6.2f} s  ({extra})", flush=True)
    print(f"\npeak RSS {rss_gb():.2f} GB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
