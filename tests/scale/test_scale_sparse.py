"""Sparse rigorous evaluation and definiteness decisions."""

from fractions import Fraction

import numpy as np
import scipy.sparse as sp

from lmicoop.claims import Constraint
from lmicoop.verification import expr as E
from lmicoop.verification import sparse as SX
from lmicoop.verification import sparse_decide as SD
from lmicoop.verification import sparse_exact as SE
from lmicoop.verification import sparse_float as SF
from lmicoop.verification import sparse_psd as SP
from lmicoop.verification.exact_matrix import ExactMatrix


def _ring_laplacian(N, w=3, seed=0):
    rng = np.random.default_rng(seed)
    rows, cols = [], []
    for i in range(N):
        rows.append((i + 1) % N)
        cols.append(i)
        j = (i + int(rng.integers(1, w + 1))) % N
        rows.append(i)
        cols.append(j)
    A = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(N, N))
    A.data[:] = 1.0
    A = A + A.T
    return (sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A).tocsr()


def test_decide_sparse_proves_and_refutes():
    L = _ring_laplacian(2000)
    K = sp.kron(L + 1e-3 * sp.identity(2000), np.eye(3) + 0.1 * np.ones((3, 3))).tocsr()
    F = -K
    E0 = sp.csr_matrix(F.shape)
    d = SP.decide_sparse(F, E0, "<", Fraction(1, 10**5), symmetric=True)
    assert d.status == "proved" and d.certified_margin >= Fraction(1, 10**5)
    assert float(d.certified_margin) <= 1.001e-3  # a lower bound of lambda_min
    d = SP.decide_sparse(F, E0, "<", Fraction(1, 100), symmetric=True)
    assert d.status == "refuted"
    # an error bound that swamps the margin: not proved
    Eb = abs(F) * 1e-2
    d = SP.decide_sparse(F, Eb, "<", Fraction(1, 10**4), symmetric=True)
    assert d.status != "proved"
    # asymmetry not established -> never proved
    d = SP.decide_sparse(F, E0, "<", Fraction(1, 10**5), symmetric=False)
    assert d.status == "unknown"


def test_float_bound_encloses_exact_value():
    rng = np.random.default_rng(1)
    n = 30
    A = sp.random(n, n, density=0.2, random_state=2, data_rvs=lambda k: rng.normal(size=k))
    env = {"A": SX.SparseExact.from_scipy(A * 0.1 + sp.identity(n)),
           "P": ExactMatrix.from_rows([["1/3", "1/7"], ["1/7", "2/5"]]),
           "idx": SX.SparseExact((n, 1), list(range(n)), [0] * n, [k % 2 for k in range(n)])}
    tree = E.sym(E.matmul(E.kron(E.mat("A"), E.mat("P")),
                          SX.blkdiag_index("idx", E.mat("P"), E.scale("1/3", E.mat("P")))))
    tree = E.add(tree, E.kron({"op": "laplacian", "arg": E.mat("A")}, E.eye(2)))
    V, Eb = SF.eval_float_sparse(tree, env)
    X = SE.eval_exact_sparse(tree, env)
    Xe = X.to_exact_matrix().to_fractions()
    Vd, Ed = V.toarray(), Eb.toarray()
    for i in range(2 * n):
        for j in range(2 * n):
            assert abs(Fraction(Vd[i, j]) - Xe[i][j]) <= Fraction(Ed[i, j])
    assert SE.structurally_symmetric_sparse(E.sym(E.mat("A")), env)


def test_constraint_paths_and_hook():
    L = _ring_laplacian(600)
    env = {"L": SX.SparseExact.from_scipy(L), "P": ExactMatrix.from_rows([[2, 1], [1, 2]]),
           "eps": ExactMatrix.from_rows([["1/100"]])}
    tree = E.neg(E.add(E.kron(E.mat("L"), E.mat("P")), E.kron(E.mat("eps"), E.eye(1200))))
    con = Constraint("neg", tree, "<", "1/1000")
    for mode in ("fast", "exact"):
        d, used = SD.decide_constraint_sparse(con, env, mode)
        assert d.status == "proved", (mode, d.detail)
    # the hook for standard certificates (dense ExactMatrix leaves)
    envd = {"L": ExactMatrix.from_floats(L.toarray()), "P": env["P"], "eps": env["eps"]}
    assert SD.maybe_decide(con, envd, Fraction(1, 1000), "fast", 1200) is None  # < min rows
    old = SD.SPARSE_MIN_ROWS
    try:
        SD.SPARSE_MIN_ROWS = 1000
        d = SD.maybe_decide(con, envd, Fraction(1, 1000), "fast", 1200)
        assert d is not None and d.status == "proved"
    finally:
        SD.SPARSE_MIN_ROWS = old
