"""Delay benchmark: thesis bounds vs Lyapunov–Krasovskii certificates vs exact margins.

Run:  .venv/bin/python bench/bench_delay.py [--quick] [--no-old]

Prints, for the benchmark Ex1 and for the thesis example (Ex. 6.5 / 7.4), the
thesis's closed-form bound, each LK method's certified value and run time, the
exact margin and the ratio certified / exact -- side by side for the current
implementation ("new": rigorous point check, compiled cvxpy problem with
Parameters for the powers of h, search starting at 95 % of the range) and the
previous one ("old": numpy floating-point check, cp.Problem rebuilt per point,
plain bisection from the bottom), emulated by swapping those three pieces of
:mod:`lmicoop.delay.lk` (the LMIs are the same).  ``check [s]`` is
the total time of the point checks.  One BLAS thread: on a shared 2-core
machine OpenBLAS threads otherwise fight other processes.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import contextlib  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from lmicoop import delay as dl  # noqa: E402
from lmicoop import sdp  # noqa: E402
from lmicoop.delay import lk as D  # noqa: E402
from lmicoop.delay import search, solve  # noqa: E402
from lmicoop.delay.thesis import _fmt  # noqa: E402

# ---------------------------------------------------------------------------
# the previous implementation's pieces (for the side-by-side timing)
# ---------------------------------------------------------------------------


def _old_check_point(prog, values, margin, **_kw):
    """The former floating-point check: numpy eigenvalues of the rebuilt LMIs."""
    env = {**prog.data, **values}
    slack, ok = {}, True
    for lmi in prog.lmis:
        M = D.evaluate_expr(lmi.tree(), env)
        M = 0.5 * (M + M.T)
        if not np.all(np.isfinite(M)):
            return False, {lmi.name: float("nan")}
        ev = np.linalg.eigvalsh(M)
        m = margin * float(prog.g) ** lmi.shift
        s = float(-ev[-1]) if lmi.sense == "<" else float(ev[0])
        slack[lmi.name] = s
        ok &= s >= m
    return ok, slack


class _OldCache(solve._SolverCache):
    """No reuse: a new cp.Problem (with constants, no Parameters) at every point."""

    def get(self, i, prog):
        return solve._PartSolver(prog, parametrized=False)


def _old_search(test, lo, hi, *, rtol, max_steps, test_hi=True, tries=6):
    cache = {}

    def cached(x):
        if x not in cache:
            cache[x] = test(x)
        return cache[x]

    start = lo
    if cached(lo)[0] is not True:
        for x in np.geomspace(lo, hi, tries + 2)[1:-1]:
            if cached(float(x))[0] is True:
                start = float(x)
                break
    return sdp.bisect(cached, start, hi, rtol=rtol, max_steps=max_steps)


@contextlib.contextmanager
def old_implementation():
    saved = solve._check_point, search._SolverCache, search._search
    solve._check_point, search._SolverCache, search._search = (
        _old_check_point, _OldCache, _old_search)
    try:
        yield
    finally:
        solve._check_point, search._SolverCache, search._search = saved


# ---------------------------------------------------------------------------
# tables
# ---------------------------------------------------------------------------


def _check_time(b):
    return sum(s.get("check_s", 0.0) for s in b.steps)


def run_pair(fn, with_old):
    new = fn()
    old = None
    if with_old:
        with old_implementation():
            old = fn()
    return new, old


def table(title, rows, exact, thesis=None, unit="h"):
    print(f"\n{title}")
    head = (f"{'method':<42}{'new ' + unit:>10}{'time':>7}{'pts':>5}{'check':>7}"
            f"{'old ' + unit:>10}{'time':>7}{'pts':>5}{'check':>7}{'exact':>10}{'ratio':>7}")
    print(head)
    print("-" * len(head))
    for label, val in thesis or []:
        ratio = val / exact if exact and np.isfinite(exact) else None
        print(f"{label:<42}{_fmt(val):>10}{'-':>7}{'':>5}{'':>7}{'':>10}{'':>7}{'':>5}{'':>7}"
              f"{_fmt(exact):>10}{_fmt(ratio, 3):>7}")
    for label, (new, old) in rows:
        v = new.value
        ratio = v / exact if (v is not None and exact and np.isfinite(exact)) else None
        o = (f"{_fmt(old.value):>10}{old.time_s:>7.2f}{len(old.steps):>5}"
             f"{_check_time(old):>7.3f}") if old is not None else f"{'-':>10}{'':>7}{'':>5}{'':>7}"
        print(f"{label:<42}{_fmt(v):>10}{new.time_s:>7.2f}{len(new.steps):>5}"
              f"{_check_time(new):>7.3f}{o}{_fmt(exact):>10}{_fmt(ratio, 3):>7}")


def bench_ex1(rtol, with_old):
    ex1 = dl.DelaySystem([[-2.0, 0.0], [0.0, -0.9]], [[[-1.0, 0.0], [-1.0, -1.0]]], name="Ex1")
    t0 = time.perf_counter()
    hstar = dl.exact_delay_margin(ex1)
    t_exact = time.perf_counter() - t0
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
    rows = [(label, run_pair(lambda kw=kw: dl.certify_max_delay(ex1, rtol=rtol, **kw),
                             with_old)) for label, kw in runs]
    table(f"Ex1  x' = A x + Ad x(t - h)   (exact margin {hstar:.6f}, {t_exact:.3f} s; "
          f"rtol {rtol:g})", rows, hstar)


def bench_ch7(rtol, with_old):
    ex = dl.thesis_example_ch6()
    mu = 0.06
    tb = dl.thesis_bounds_ch7(ex, mu=mu)
    common = ex.observer_error(mu, delays="common")
    hetero = ex.observer_error(mu)
    t0 = time.perf_counter()
    hstar = dl.exact_delay_margin(hetero)
    t_exact = time.perf_counter() - t0
    runs = [
        ("constant: Jensen", common, dict(method="jensen")),
        ("constant: Wirtinger", common, dict(method="wirtinger")),
        ("constant: Bessel-Legendre N=2", common, dict(method="bessel-legendre", order=2)),
        ("tv fast, 1 delay: Jensen + RCC", common, dict(variation="fast", method="jensen")),
        ("tv fast, 1 delay: Wirtinger + RCC", common, dict(variation="fast", method="wirtinger")),
        ("tv fast, 4 delays (7.29ff): Jensen + RCC", hetero,
         dict(variation="fast", method="jensen")),
    ]
    rows = [(label, run_pair(lambda s=s, kw=kw: dl.certify_max_delay(s, rtol=rtol, **kw),
                             with_old)) for label, s, kw in runs]
    table(
        f"Thesis Ex. 7.4 observer error (7.4), mu = {mu}, 12 states  (exact constant-delay "
        f"margin {hstar:.6f}, {t_exact:.3f} s; rtol {rtol:g})",
        rows, hstar,
        thesis=[("thesis (7.11), tv fast, 4 delays", tb["D_bar_711"])],
    )
    print(f"  alpha/mu = {tb['alpha_per_mu']:.6f}, mu* (7.23) = {tb['mu_star_723']:.6f}, "
          f"sigma_M = {tb['sigma_M']:.6f}")


def bench_ch6(rtol, with_old):
    ex = dl.thesis_example_ch6()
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
            rows.append((label, run_pair(
                lambda kw=kw, family=family, h=h, exact=exact: dl.certify_max_gain(
                    family, h, mu_min=0.005, mu_max=exact, mu_max_is_limit=True, rtol=rtol,
                    **kw), with_old)))
        table(
            f"Thesis Ex. 6.5 predictor observer, tau1 = {tau1}, tau2 = {tau2}: largest gain mu "
            f"(exact {exact:.5f}, {t_exact:.1f} s; rtol {rtol:g})",
            rows, exact, thesis=thesis, unit="mu",
        )


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    with_old = "--no-old" not in argv
    rtol = 1e-2 if quick else 1e-3
    t0 = time.perf_counter()
    bench_ex1(rtol, with_old)
    bench_ch7(rtol, with_old)
    bench_ch6(rtol, with_old)
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
