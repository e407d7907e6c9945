"""Claims of the structured certificate (:mod:`lmicoop.scale.design`): small dense blocks,
weighted network Lyapunov inequalities and coupling-norm bounds, as expression trees."""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.linalg import solve_continuous_lyapunov

from ..claims import Claim, Constraint, number_str
from ..verification import expr as E

__all__ = ["one", "mat", "margin_lt", "hurwitz_block_claim", "lyapunov_evidence",
           "norm_claim_parts", "weighted_lyapunov_claim", "rename", "sparse_norm2_upper"]

# --------------------------------------------------------------------------
# certificate construction
# --------------------------------------------------------------------------


def one(x: float) -> np.ndarray:
    return np.array([[float(x)]])


def mat(name):
    return E.mat(name)


def margin_lt(lam_max: float) -> float:
    return 0.5 * -lam_max if lam_max < 0 else 0.0


def hurwitz_block_claim(name, ref, stmt, X, Atree, Xf, Af, alpha, gname, bname, aname):
    """Claim: X > gamma I, X < beta I, sym(X A) + 2 alpha X < 0 (small, dense)."""
    n = Xf.shape[0]
    ev = np.linalg.eigvalsh(Xf)
    gamma, beta = 0.5 * float(ev[0]), 1.5 * float(ev[-1])
    F = Xf @ Af + Af.T @ Xf + 2 * alpha * Xf
    lam = float(np.max(np.linalg.eigvalsh((F + F.T) / 2)))
    claim = Claim(
        name=name, reference=ref, kind="hurwitz", statement=stmt,
        values={"decay_rate": alpha},
        constraints=(
            Constraint("lower", E.sub(mat(X), E.kron(mat(gname), E.eye(n))), ">",
                       number_str(0.25 * ev[0])),
            Constraint("upper", E.sub(E.kron(mat(bname), E.eye(n)), mat(X)), ">",
                       number_str(0.25 * ev[-1])),
            Constraint("decrease", E.add(E.sym(E.matmul(mat(X), Atree)),
                                         E.kron(E.scale(2, mat(aname)), mat(X))), "<",
                       number_str(margin_lt(lam))),
        ))
    return claim, gamma, beta


def lyapunov_evidence(A, alpha):
    n = A.shape[0]
    As = A + alpha * np.eye(n)
    X = solve_continuous_lyapunov(As.T, -np.eye(n))
    X = (X + X.T) / 2
    return X / float(np.max(np.linalg.eigvalsh(X)))


def norm_claim_parts(cname, Ctree, Cf):
    """Constraint c^2 I - C^T C > 0 and the value of c (small, dense)."""
    s = float(np.linalg.norm(Cf, 2)) if Cf.size else 0.0
    c = 1.05 * s + 1e-12
    n = Cf.shape[1]
    lam = c * c - s * s
    con = Constraint(f"norm_{cname}", E.sub(E.kron(E.matmul(mat(cname), mat(cname)), E.eye(n)),
                                            E.matmul(E.T(Ctree), Ctree)), ">",
                     number_str(0.5 * lam))
    return con, c


def weighted_lyapunov_claim(name: str, reference: str, statement: str, W_tree, M_tree, dim: int,
                            lo: float, hi: float, margin: float, alpha: float, sfx: str) -> Claim:
    """Claim ``gamma I < W < beta I`` and ``sym(W M) + 2 alpha W < 0`` for a sparse network
    block (``W`` block diagonal; scalars ``gamma{sfx}``, ``beta{sfx}``, ``alpha{sfx}`` are
    matrices of the certificate, with ``gamma = lo/2``, ``beta = 3 hi/2``)."""
    g, b, a = f"gamma{sfx}", f"beta{sfx}", f"alpha{sfx}"
    return Claim(
        name=name, reference=reference, kind="hurwitz", statement=statement,
        values={"decay_rate": alpha},
        constraints=(
            Constraint("lower", E.sub(W_tree, E.kron(mat(g), E.eye(dim))), ">",
                       number_str(0.25 * lo)),
            Constraint("upper", E.sub(E.kron(mat(b), E.eye(dim)), W_tree), ">",
                       number_str(0.25 * hi)),
            Constraint("decrease", E.add(E.sym(E.matmul(W_tree, M_tree)),
                                         E.kron(E.scale(2, mat(a)), W_tree)), "<",
                       number_str(margin)),
        ))


def rename(tree, old, new):
    """``tree`` with the stored matrix ``old`` read as ``new``."""
    return E.map_matrices(tree, lambda node: {"op": "mat", "name": new}
                        if node.get("name") == old else None)


def sparse_norm2_upper(C: sp.csr_matrix) -> float:
    """An upper estimate of ||C||_2 (the certificate checks c^2 I - C^T C > 0 rigorously)."""
    if C.nnz == 0:
        return 0.0
    a = abs(C)
    r = float(np.max(np.asarray(a.sum(axis=1)).ravel()))
    c = float(np.max(np.asarray(a.sum(axis=0)).ravel()))
    return math.sqrt(r * c)
