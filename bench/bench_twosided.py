"""Two-sided certificates (issue 15): brackets certified <= true <= refuted and their cost.

Run:  .venv/bin/python bench/bench_twosided.py [--quick]

Prints, for the benchmark Ex1, the ch. 7 observer (7.4) at mu = 0.06 (common constant delay)
and the ch. 6 predictor observer (6.17) gain at tau = 1.2, the certified (LK) and refuted
(delay-instability) values with the gap against the targets 0.1 % / 0.1 % / 2 %, and, for the
ch. 3 loops along (3.27) + dC, dD, dF, the exact segment margin beside the common-Lyapunov
one, with the time to produce and to verify each certificate.  ``--quick`` skips the ch. 6
gain bracket (~1 min).  One BLAS thread.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402
import time  # noqa: E402

from lmicoop import delay as dl  # noqa: E402


def _delay_rows(quick: bool):
    ex = dl.thesis_example_ch6()
    cases = [("Ex1, constant delay", 1e-3,
              lambda: dl.bracket_max_delay(dl.DelaySystem([[-2, 0], [0, -0.9]],
                                                          [[[-1, 0], [-1, -1]]]))),
             ("ch. 7 observer (7.4), mu = 0.06, common delay", 1e-3,
              lambda: dl.bracket_max_delay(ex.observer_error(0.06, delays="common")))]
    if not quick:
        cases.append(("ch. 6 predictor (6.17) gain, tau = 1.2", 2e-2,
                      lambda: dl.bracket_max_gain(
                          lambda m: ex.predictor_error(m, tau1=1.2, tau2=1.2), 1.2,
                          mu_max=1.0, mu_min=0.01)))
    print(f"{'case':<48}{'certified':>12}{'refuted':>12}{'gap %':>9}{'target %':>10}"
          f"{'time [s]':>10}{'verify [s]':>11}")
    for label, target, run in cases:
        t0 = time.perf_counter()
        b = run()
        t1 = time.perf_counter()
        ok = b.verify("auto").ok
        t2 = time.perf_counter()
        print(f"{label:<48}{b.certified:>12.8g}{b.refuted:>12.8g}{100 * b.gap:>9.4f}"
              f"{100 * target:>10.2f}{t1 - t0:>10.1f}{t2 - t1:>11.2f}"
              + ("" if ok and b.gap <= target else "   ** MISSED **"))


def _segment_rows():
    from lmicoop.robust.internal_model import internal_model
    from lmicoop.robust.residual import robust_closed_loop
    from lmicoop.robust.segment import segment_certificate
    from lmicoop.robust.thesis import ch3_perturbation, ch3_problem, ch3_thesis_gains

    prob, g = ch3_problem(), ch3_thesis_gains("output")
    im = internal_model(prob.S, 1)
    print(f"\n{'ch. 3 output loop, (3.27) + dC, dD, dF':<40}{'certified':>14}{'refuted':>14}"
          f"{'degree':>8}{'time [s]':>10}{'verify [s]':>11}")
    for i in range(1, prob.N + 1):
        ag = prob.agent(i)
        A0 = robust_closed_loop(ag, g, im, "output")
        D = robust_closed_loop(ag, g, im, "output", ch3_perturbation(i, cdf=True)) - A0
        t0 = time.perf_counter()
        m = segment_certificate(A0, D, eps_max=20.0, title=f"agent {i}")
        t1 = time.perf_counter()
        ok = m.certificate.verify(mode="exact").ok
        t2 = time.perf_counter()
        print(f"{'agent ' + str(i):<40}{m.certified:>14.10g}{m.refuted:>14.10g}{m.degree:>8}"
              f"{t1 - t0:>10.2f}{t2 - t1:>11.2f}" + ("" if ok else "   ** FAILED **"))


if __name__ == "__main__":
    _delay_rows("--quick" in sys.argv)
    _segment_rows()
