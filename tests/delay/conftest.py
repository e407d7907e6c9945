"""Shared fixtures of the delay tests.

BLAS threads: on a shared 2-core machine a multi-threaded OpenBLAS spins against
other processes and small eigenvalue problems get ~100x slower; the delay tests
run with one BLAS thread (restored afterwards).
"""

from __future__ import annotations

import ctypes
import os
from fractions import Fraction

import numpy as np
import pytest

from lmicoop.delay.closed_forms import thesis_example_ch6
from lmicoop.delay.systems import DelaySystem


def _openblas_handles():
    out = []
    try:
        with open(f"/proc/{os.getpid()}/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower()})
    except OSError:
        return out
    for p in paths:
        try:
            lib = ctypes.CDLL(p)
        except OSError:
            continue
        for get, put in (("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
                         ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
                         ("openblas_get_num_threads", "openblas_set_num_threads"),
                         ("openblas_get_num_threads64_", "openblas_set_num_threads64_")):
            if hasattr(lib, get) and hasattr(lib, put):
                out.append((getattr(lib, get), getattr(lib, put)))
                break
    return out


@pytest.fixture(autouse=True, scope="session")
def _one_blas_thread():
    import scipy.linalg  # noqa: F401  (load scipy's OpenBLAS too)

    handles = _openblas_handles()
    old = [g() for g, _ in handles]
    for _, s in handles:
        s(1)
    yield
    for (_, s), n in zip(handles, old):
        s(n)


@pytest.fixture(scope="session")
def ex1():
    """Benchmark Ex1: A = [[-2,0],[0,-0.9]], Ad = [[-1,0],[-1,-1]]."""
    return DelaySystem([[-2.0, 0.0], [0.0, -0.9]], [[[-1.0, 0.0], [-1.0, -1.0]]], name="Ex1")


@pytest.fixture(scope="session")
def ex3():
    """Benchmark Ex3: A = [[0,1],[-1,-2]], Ad = [[0,0],[-1,1]]."""
    return DelaySystem([[0.0, 1.0], [-1.0, -2.0]], [[[0.0, 0.0], [-1.0, 1.0]]], name="Ex3")


@pytest.fixture(scope="session")
def thesis():
    return thesis_example_ch6()


H_STAR = float(np.arccos(-0.9) / np.sqrt(0.19))


@pytest.fixture(scope="session")
def h_star():
    """Exact delay margin of Ex1: arccos(-0.9)/sqrt(0.19) = 6.172581."""
    return H_STAR


@pytest.fixture(scope="session")
def tree_evaluator():
    return tree_eval


@pytest.fixture(scope="session")
def strings_only():
    return numbers_are_strings


def tree_eval(tree, env):
    """Independent tiny evaluator of the expression-tree format (for the tests)."""
    op = tree["op"]
    args = tree.get("args")
    if op == "mat":
        return np.asarray(env[tree["name"]], dtype=float)
    if op == "eye":
        return np.eye(tree["n"])
    if op == "zeros":
        return np.zeros((tree["rows"], tree["cols"]))
    if op == "add":
        return sum(tree_eval(a, env) for a in args)
    if op == "sub":
        return tree_eval(args[0], env) - tree_eval(args[1], env)
    if op == "neg":
        return -tree_eval(tree["arg"], env)
    if op == "matmul":
        out = tree_eval(args[0], env)
        for a in args[1:]:
            out = out @ tree_eval(a, env)
        return out
    if op == "scale":
        f = tree["factor"]
        assert isinstance(f, str)
        val = float.fromhex(f) if "0x" in f else float(Fraction(f))
        return val * tree_eval(tree["arg"], env)
    if op == "T":
        return tree_eval(tree["arg"], env).T
    if op == "sym":
        a = tree_eval(tree["arg"], env)
        return a + a.T
    if op == "kron":
        return np.kron(tree_eval(args[0], env), tree_eval(args[1], env))
    if op == "blkdiag":
        from scipy.linalg import block_diag

        return block_diag(*[tree_eval(a, env) for a in args])
    if op == "block":
        return np.block([[tree_eval(a, env) for a in row] for row in tree["rows"]])
    raise AssertionError(f"unknown op {op}")


def numbers_are_strings(tree) -> bool:
    """True when no JSON number other than sizes (n, rows, cols) occurs in the tree."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            if k in ("n", "rows", "cols") and isinstance(v, int):
                continue
            if k == "rows" and isinstance(v, list):
                if not all(numbers_are_strings(x) for row in v for x in row):
                    return False
                continue
            if isinstance(v, bool) or isinstance(v, int | float):
                return False
            if not numbers_are_strings(v):
                return False
        return True
    if isinstance(tree, list):
        return all(numbers_are_strings(x) for x in tree)
    return True
