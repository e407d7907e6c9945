"""Benchmark: lc.design_corp alone on random valid ch. 2 problems (issue 11).

Over ``--count`` problems of the family of :func:`lmicoop.corp.random_problems.random_corp`
(N = 2..6, agent state dimension 1..4, leaders with zero / imaginary spectrum, some in an
integer basis, no agent detects the leader alone), state and output feedback, reports
the share designed *and* verified, certified / true decay (true: -max Re eig A_c),
kappa / sampled peak of |e^{A_c t}| e^{alpha t} (scipy expm), and time per design.

    .venv/bin/python bench/bench_design.py --count 200 [--jordan]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _design_eval import sampled_peak, true_decay  # noqa: E402

import lmicoop as lc  # noqa: E402
from lmicoop.corp.random_problems import random_corp  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200, help="problems (default 200)")
    ap.add_argument("--seed0", type=int, default=10_000, help="first seed (default 10000)")
    ap.add_argument("--jordan", action="store_true", help="leaders with a Jordan block")
    args = ap.parse_args(argv)
    rows, fails = [], []
    for k in range(args.count):
        seed = args.seed0 + k
        fb = "state" if k % 2 == 0 else "output"
        p = random_corp(seed, feedback=fb, jordan=args.jordan or None)
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                d = lc.design_corp(p, feedback=fb)
            dt = time.perf_counter() - t0
            ok = bool(d.verification.ok)
        except lc.LmicoopError as exc:
            fails.append((seed, fb, f"{type(exc).__name__}: {str(exc)[:120]}"))
            continue
        a = true_decay(d.closed_loop)
        pk = sampled_peak(d.closed_loop, d.decay_rate)
        rows.append((ok, d.decay_rate / a, d.kappa / pk, dt, p.N, len(d.closed_loop)))
        print(f"{seed} {fb:6s} N={p.N} n_cl={len(d.closed_loop):3d} ratio={d.decay_rate / a:.3f} "
              f"kappa/peak={d.kappa / pk:8.3g} {dt:5.2f}s", flush=True)
    ok = [r for r in rows if r[0]]
    r = np.array([x[1] for x in ok])
    kp = np.array([x[2] for x in ok])
    t = np.array([x[3] for x in ok])
    print(f"\ndesigned and verified: {len(ok)}/{args.count} ({100 * len(ok) / args.count:.1f} %)")
    if ok:
        print(f"certified/true decay: min {r.min():.3f}  median {np.median(r):.3f}")
        print(f"kappa/peak: median {np.median(kp):.3g}  90th pct {np.percentile(kp, 90):.3g}  "
              f"max {kp.max():.3g}  share <= 10: {np.mean(kp <= 10):.2f}")
        print(f"time per design: median {np.median(t):.2f} s  max {t.max():.2f} s")
    for f in fails:
        print("FAILED", *f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
