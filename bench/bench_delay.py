"""Delay benchmark: thesis bounds vs Lyapunov–Krasovskii certificates vs exact margins.

Run:  .venv/bin/python bench/bench_delay.py [--quick]

Prints, for the benchmark Ex1 and for the thesis example (Ex. 6.5 / 7.4), the
thesis's closed-form bound, each LK method's certified value and run time, the
exact margin and the ratio certified / exact.  (One BLAS thread: on a shared
2-core machine OpenBLAS threads otherwise fight other processes.)
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from lmicoop import delay as dl  # noqa: E402


def _row(cols, widths):
    return "  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w)
                     for i, (c, w) in enumerate(zip(cols, widths)))


def _fmt(x, nd=5):
    if x is None:
        return "none"
    if isinstance(x, float) and not np.isfinite(x):
        return "inf"
    return f"{x:.{nd}g}"


def table(title, rows, exact, thesis=None, unit="h"):
    print(f"\n{title}")
    widths = [44, 10, 9, 10, 9]
    print(_row(["method", f"certified {unit}", "time [s]", "exact", "ratio"], widths))
    print("-" * (sum(widths) + 8))
    if thesis is not None:
        for label, val in thesis:
            print(_row([label, _fmt(val), "-", _fmt(exact),
                        _fmt(val / exact if exact and np.isfinite(exact) else None, 3)], widths))
    for label, b in rows:
        v = b.value
        ratio = v / exact if (v is not None and exact and np.isfinite(exact)) else None
        print(_row([label, _fmt(v), f"{b.time_s:.2f}", _fmt(exact), _fmt(ratio, 3)], widths))


def bench_ex1(quick: bool):
    ex1 = dl.DelaySystem([[-2.0, 0.0], [0.0, -0.9]], [[[-1.0, 0.0], [-1.0, -1.0]]], name="Ex1")
    t0 = time.perf_counter()
    hstar = dl.exact_delay_margin(ex1)
    t_exact = time.perf_counter() - t0
    rtol = 1e-3 if quick else 1e-4
    runs = [
        ("constant: Jensen (BL N=0)", dict(method="jensen")),
        ("constant: Wirtinger (BL N=1)", dict(method="wirtinger")),
        ("constant: Bessel-Legendre N=2", dict(method="bessel-legendre", order=2)),
        ("constant: Bessel-Legendre N=3", dict(method="bessel-legendre", order=3)),
        ("tv d=0.5: Jensen + RCC", dict(variation="rate", rate=0.5, method="jensen")),
        ("tv d=0.9: Jensen + RCC", dict(variation="rate", rate=0.9, method="jensen")),
        ("tv fast: Jensen + RCC", dict(variation="fast", method="jensen")),
        ("tv d=0.5: Wirtinger + RCC", dict(variation="rate", rate=0.5, method="wirtinger")),
        ("tv fast: Wirtinger + RCC", dict(variation="fast", method="wirtinger")),
    ]
    rows = [(label, dl.certify_max_delay(ex1, rtol=rtol, **kw)) for label, kw in runs]
    table(f"Ex1  x' = A x + Ad x(t - h)   (exact margin {hstar:.6f}, {t_exact:.3f} s)", rows,
          hstar)


def bench_ch7(quick: bool):
    ex = dl.thesis_example_ch6()
    mu = 0.06
    tb = dl.thesis_bounds_ch7(ex, mu=mu)
    common = ex.observer_error(mu, delays="common")
    hetero = ex.observer_error(mu)
    t0 = time.perf_counter()
    hstar = dl.exact_delay_margin(hetero)
    t_exact = time.perf_counter() - t0
    rtol = 1e-2 if quick else 2e-3
    runs = [
        ("constant: Jensen", common, dict(method="jensen")),
        ("constant: Wirtinger", common, dict(method="wirtinger")),
        ("constant: Bessel-Legendre N=2", common, dict(method="bessel-legendre", order=2)),
        ("tv fast, 1 delay: Jensen + RCC", common, dict(variation="fast", method="jensen")),
        ("tv fast, 1 delay: Wirtinger + RCC", common, dict(variation="fast", method="wirtinger")),
        ("tv fast, 4 delays (7.29ff): Jensen + RCC", hetero,
         dict(variation="fast", method="jensen")),
    ]
    rows = [(label, dl.certify_max_delay(s, rtol=rtol, **kw)) for label, s, kw in runs]
    table(
        f"Thesis Ex. 7.4 observer error (7.4), mu = {mu}  (exact constant-delay margin "
        f"{hstar:.6f}, {t_exact:.3f} s)",
        rows, hstar,
        thesis=[("thesis (7.11), tv fast, 4 delays", tb["D_bar_711"])],
    )
    print(f"  alpha/mu = {tb['alpha_per_mu']:.6f}, mu* (7.23) = {tb['mu_star_723']:.6f}, "
          f"sigma_M = {tb['sigma_M']:.6f}")


def bench_ch6(quick: bool):
    ex = dl.thesis_example_ch6()
    rtol = 2e-2 if quick else 5e-3
    for tau1, tau2, mu_th in ((1.2, 1.2, 0.014), (0.8, 1.2, 0.022)):
        h = max(tau1, tau2)

        def family(m, tau1=tau1, tau2=tau2):
            return ex.predictor_error(m, tau1=tau1, tau2=tau2)

        t0 = time.perf_counter()
        exact = dl.exact_gain_margin(family, h, mu_min=0.01, mu_max=1.0, grid=25, rtol=1e-5)
        t_exact = time.perf_counter() - t0
        tb = dl.thesis_bounds_ch6(ex, tau1=tau1, tau2=tau2, mu=mu_th)
        if tau1 == tau2:
            thesis = [("thesis printed 0.0147 (= (6.33), a = 0.2)", tb["mu_bar_633_printed_alpha"]),
                      ("(6.23) literal, alpha at mu = 0.014", tb["mu_bar_623"]),
                      ("(6.33) with a = 0.2192", tb["mu_bar_633"])]
        else:
            thesis = [("thesis printed (6.59) 0.029", 0.1 / (1 + 1.5 * tau1**2 + tau2**2)),
                      ("(6.45) with a = 0.2 (printed alpha)", tb["mu_bar_645_printed_alpha"]),
                      ("(6.43) literal, alpha at mu = 0.022", tb["mu_bar_643"]),
                      ("(6.45) with a = 0.2192", tb["mu_bar_645"])]
        rows = []
        for label, kw in (("Jensen", dict(method="jensen")),
                          ("Wirtinger", dict(method="wirtinger")),
                          ("Bessel-Legendre N=2", dict(method="bessel-legendre", order=2))):
            rows.append((label, dl.certify_max_gain(family, h, mu_min=0.005, mu_max=exact,
                                                    rtol=rtol, **kw)))
        table(
            f"Thesis Ex. 6.5 predictor observer, tau1 = {tau1}, tau2 = {tau2}: largest gain mu "
            f"(exact {exact:.5f}, {t_exact:.1f} s)",
            rows, exact, thesis=thesis, unit="mu",
        )


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    t0 = time.perf_counter()
    bench_ex1(quick)
    bench_ch7(quick)
    bench_ch6(quick)
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
