"""Stability windows and the automatic method choice (issue 13 items 3-4): targets and times.

Run:  .venv/bin/python bench/bench_delay_windows.py [--quick]

For the PIETOOLS DDE stability examples (:mod:`lmicoop.delay.benchmarks`): every window of
:func:`lmicoop.delay.certify_windows` with its certified ends, the ratio certified / exact end
(target >= 0.99) and the time (target <= 60 s per window); and the thesis's ch. 7 observer with
``method="auto"`` (target: <= 60 s).  ``--quick`` skips the spring network.  Prints the machine
load beside the figures (this 2-core machine is shared).  Exit code 1 when a target is missed.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("LMICOOP_QUIET", "1")

import sys  # noqa: E402
import time  # noqa: E402

from lmicoop import delay as dl  # noqa: E402
from lmicoop.delay import benchmarks as B  # noqa: E402

TARGET_RATIO, TARGET_S = 0.99, 60.0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    systems = [B.example_A(), B.example_B(), B.example_D(), B.example_E(), B.page_192()]
    if "--quick" not in argv:
        systems.append(B.spring_network(3))
    ok = True
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("| system | window (exact) | certified (lower, upper) | upper / end | order | time [s] |")
    print("|---|---|---|---|---|---|")
    for s in systems:
        res = dl.certify_windows(s)
        for w in res.windows:
            hit = w.ratio is not None and w.ratio >= TARGET_RATIO and w.time_s <= TARGET_S
            ok &= hit
            lo = "-" if w.h_lower is None else f"{w.h_lower:.6g}"
            up = "-" if w.h_upper is None else f"{w.h_upper:.6g}"
            r = "-" if w.ratio is None else f"{w.ratio:.4f}"
            print(f"| {s.name} | ({w.start:.6g}, {w.end:.6g}) | ({lo}, {up}) | {r} | {w.order} | "
                  f"{w.time_s:.1f}{'' if hit else ' MISSED'} |")
    ex = dl.thesis_example_ch7()
    for variation in ("fast", "constant"):
        t0 = time.perf_counter()
        b = dl.certify_max_delay(ex.observer_error(0.06), variation=variation)
        dt = time.perf_counter() - t0
        ok &= dt <= TARGET_S
        print(f"ch. 7 observer, 4 delay functions, {variation}, auto -> "
              f"{b.info['method_choice']['chosen']}: h = {b.value:.6g} in {dt:.1f} s "
              f"({len(b.steps)} points){'' if dt <= TARGET_S else ' MISSED'}")
    print(f"load average {os.getloadavg()[0]:.1f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
