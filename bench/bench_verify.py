"""Benchmark of the verification core (not a test).

Run ``python bench/bench_verify.py``; prints a table of median timings over a
few runs:

* exact verification of one Lyapunov LMI block ``F = A^T P + P A < -m I`` of
  order 60 / 120 / 250 built like a real certificate (``A`` decimal with 3
  digits, ``P`` the solver's doubles written with ``float.hex``): decode,
  exact evaluation and exact decision;
* rigorous floating-point (Rump) verification of a 2000 x 2000 block;
* the ratio of the certified margin to the float estimate of the margin.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lmicoop.verification import expr as X  # noqa: E402
from lmicoop.verification import expr_float as XF  # noqa: E402
from lmicoop.verification import expr_symmetry as XS  # noqa: E402
from lmicoop.verification.definiteness import decide
from lmicoop.verification.exact_matrix import decode_matrix, encode_matrix

TARGETS = {60: 0.1, 120: 0.3, 250: 1.5}
RUNS = 5


def lyapunov_certificate(n: int, seed: int = 0) -> dict:
    """Matrix table of a Lyapunov certificate: decimal A, float-hex P."""
    rng = np.random.default_rng(seed)
    A = np.round(rng.standard_normal((n, n)) / np.sqrt(n), 3)
    shift = max(0.0, float(np.max(np.linalg.eigvals(A).real))) + 0.5
    A = np.round(A - shift * np.eye(n), 3)
    P = sla.solve_continuous_lyapunov(A.T, -np.eye(n))
    P = (P + P.T) / 2
    a_json = {"shape": [n, n], "data": [f"{x:.3f}" for x in A.ravel().tolist()]}
    return {"A": a_json, "P": encode_matrix(P)}


def lyap_tree() -> dict:
    return X.add(X.matmul(X.T(X.mat("A")), X.mat("P")), X.matmul(X.mat("P"), X.mat("A")))


def run_exact(n: int) -> dict:
    table = lyapunov_certificate(n)
    tree = lyap_tree()
    t_dec, t_eval, t_dec2, t_tot = [], [], [], []
    d = None
    for _ in range(RUNS):
        t0 = time.perf_counter()
        env = {k: decode_matrix(v, k) for k, v in table.items()}
        t1 = time.perf_counter()
        F = X.eval_exact(tree, env)
        t2 = time.perf_counter()
        d = decide(F, "<", "1/2", mode="exact")
        t3 = time.perf_counter()
        t_dec.append(t1 - t0)
        t_eval.append(t2 - t1)
        t_dec2.append(t3 - t2)
        t_tot.append(t3 - t0)
    return {
        "n": n,
        "decode": statistics.median(t_dec),
        "eval": statistics.median(t_eval),
        "decide": statistics.median(t_dec2),
        "total": statistics.median(t_tot),
        "status": d.status,
        "method": d.method,
        "ratio": float(d.certified_margin) / d.estimate if d.estimate else float("nan"),
    }


def run_fast(n: int = 2000, improve: bool = True) -> dict:
    rng = np.random.default_rng(1)
    Y = rng.standard_normal((n, n)) / np.sqrt(n)
    H = Y @ Y.T + np.eye(n)
    H = (H + H.T) / 2
    V = -H
    E = np.abs(V) * 2.0**-52  # pretend the block came with a rounding error bound
    lam = float(sla.eigh(H, eigvals_only=True, subset_by_index=[0, 0])[0])
    times = []
    d = None
    for _ in range(3):
        t0 = time.perf_counter()
        d = decide((V, E), "<", "1/100", mode="fast", symmetric=True, improve_margin=improve)
        times.append(time.perf_counter() - t0)
    return {
        "n": n,
        "decide": statistics.median(times),
        "status": d.status,
        "method": d.method,
        "ratio": float(d.certified_margin) / lam,
    }


def run_fast_lmi(n: int) -> dict:
    table = lyapunov_certificate(n)
    env = {k: decode_matrix(v, k) for k, v in table.items()}
    tree = lyap_tree()
    times = []
    d = None
    for _ in range(RUNS):
        t0 = time.perf_counter()
        V, E = XF.eval_float(tree, env)
        sym = XS.structurally_symmetric(tree, env)
        d = decide((V, E), "<", "1/2", mode="fast", symmetric=sym)
        times.append(time.perf_counter() - t0)
    return {
        "n": n,
        "decide": statistics.median(times),
        "status": d.status,
        "ratio": float(d.certified_margin) / d.estimate if d.estimate else float("nan"),
    }


def run_fallback(n: int) -> dict:
    """Exact PSD decision (charpoly / LDL) of a singular PSD matrix Y Y^T (decimal Y)."""
    rng = np.random.default_rng(n)
    Y = np.round(rng.standard_normal((n, n - 1)), 2)
    M = decode_matrix({"shape": [n, n - 1], "data": [f"{x:.2f}" for x in Y.ravel()]}, "Y")
    S = M @ M.T
    times = []
    d = None
    for _ in range(3):
        t0 = time.perf_counter()
        d = decide(S, ">=", 0, mode="exact", time_budget=600)
        times.append(time.perf_counter() - t0)
    return {"n": n, "decide": statistics.median(times), "status": d.status, "method": d.method}


def reference_cholesky(n: int = 2000) -> float:
    rng = np.random.default_rng(1)
    Y = rng.standard_normal((n, n)) / np.sqrt(n)
    H = Y @ Y.T + np.eye(n)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        np.linalg.cholesky(H)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    import os

    from lmicoop.verification import numbers as nb

    print(
        f"backend={nb.get_backend()}  OPENBLAS_NUM_THREADS="
        f"{os.environ.get('OPENBLAS_NUM_THREADS', '(unset)')}  cpus={os.cpu_count()}  "
        f"loadavg={os.getloadavg()[0]:.2f}"
    )
    print()
    print("exact verification of F = A^T P + P A <= -(1/2) I (decode + eval_exact + decide)")
    print(
        f"{'n':>5} {'decode':>8} {'eval':>8} {'decide':>8} {'total':>8} {'target':>7}  "
        f"{'status':<8} {'margin/est':>10}  method"
    )
    for n in (60, 120, 250):
        r = run_exact(n)
        print(
            f"{n:>5} {r['decode']:8.3f} {r['eval']:8.3f} {r['decide']:8.3f} {r['total']:8.3f} "
            f"{TARGETS[n]:7.2f}  {r['status']:<8} {r['ratio']:10.4f}  {r['method']}"
        )
    print()
    print("exact fallback decision of a singular PSD matrix (no float proof possible)")
    for n in (30, 60, 120):
        r = run_fallback(n)
        print(f"{r['n']:>5} {r['decide']:8.3f} s  {r['status']}  {r['method']}")
    print()
    print("rigorous float (Rump) verification of a well-conditioned block H > (1/100) I")
    print(f" 2000 reference: one numpy Cholesky takes {reference_cholesky():.3f} s here")
    for improve in (True, False):
        r = run_fast(2000, improve)
        print(
            f"{r['n']:>5} decide {r['decide']:.3f} s (target 0.50)  improve_margin={improve}  "
            f"{r['status']}  margin/lambda_min = {r['ratio']:.4f}"
        )
    print()
    print("fast mode on the Lyapunov LMI (eval_float + structural symmetry + Rump)")
    for n in (60, 250):
        r = run_fast_lmi(n)
        print(f"{r['n']:>5} {r['decide']:.3f} s  {r['status']}  margin/est = {r['ratio']:.4f}")


if __name__ == "__main__":
    main()
