"""Every constant delay of an interval certified (issue 14): box counts and times.

Run:  .venv/bin/python bench/bench_delay_interval.py [--quick]

For the PIETOOLS DDE stability examples (:mod:`lmicoop.delay.benchmarks`): each exact window
``(a, b)`` certified as the interval ``[a + d, b - d]`` (``d = 1e-4 (b - a)``, ``[0, b - d]``
from 0) by :func:`lmicoop.delay.certify_interval`; then the issue-14 target, the ch. 7 observer
at ``mu = 0.06`` designed by ``lc.delay.design`` for ``[0.6, 1.6]``, at decay rates 0 and 0.002
(``--quick``: decay 0 only).  Prints boxes, tree entries, contour segments, producing and
verifying times, and the machine load.  Exit code 1 when a certificate is not produced.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("LMICOOP_QUIET", "1")

import sys  # noqa: E402
import time  # noqa: E402

import lmicoop as lc  # noqa: E402
from lmicoop.delay import benchmarks as B  # noqa: E402
from lmicoop.delay import certify_interval, stability_windows  # noqa: E402

BACKOFF = 1e-4


def _row(name, r, extra=""):
    seg = r.info["detail"].rsplit("(", 1)[-1].split()[0]
    print(f"| {name} | [{r.h_lo:.6g}, {r.h_hi:.6g}] | {r.decay:g} | {r.exact_worst_decay:.4g} | "
          f"{r.boxes} | {r.tree_size} | {seg} | {r.time_s:.2f} | {r.verify_time_s:.2f} |{extra}")


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("| system | interval | decay | exact worst decay | boxes | tree entries | contour "
          "segments | time [s] | verify [s] |")
    print("|---|---|---|---|---|---|---|---|---|")
    ok = True
    systems = [(B.example_B(), 3.0), (B.example_D(), 2.0), (B.example_E(), 4.5),
               (B.page_192(), 7.0), (B.spring_network(3), 0.3)]
    for s, H in systems:
        for a, b in stability_windows(s, H):
            b = min(b, H)
            d = BACKOFF * (b - a)
            try:
                _row(s.name, certify_interval(s, a + d if a > 0 else 0.0, b - d))
            except lc.CertificateError as exc:
                ok = False
                print(f"| {s.name} | ({a:.6g}, {b:.6g}) | - | not certified: {exc} |")
    ex = lc.delay.thesis_example_ch6()
    t0 = time.perf_counter()
    d = lc.delay.design(lambda mu: ex.observer_error(mu, delays="common"), ex.S, ex.corp.N,
                        (0.6, 1.6), mu=0.06)
    name = f"ch. 7 observer, mu 0.06, theta {d.theta:.6g}"
    _row(name, d.bound, f" design {time.perf_counter() - t0:.1f} s in all")
    if "--quick" not in argv:
        _row(name, certify_interval(d.system, 0.6, 1.6, decay=0.002))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
