"""Floating-point evaluation of sparse expression trees with rigorous entrywise error bounds.

The sparse counterpart of :func:`lmicoop.verification.expr_float.eval_float`: values and error
bounds are ``scipy.sparse`` CSR matrices, every product carries the a-priori bound
``gamma_k |x| |y|`` with ``k`` the largest row/column fill, and exact powers of two pass
without rounding (:func:`eval_float_sparse`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction
from typing import Any

import numpy as np
import scipy.sparse as sp

from lmicoop.errors import CertificateFormatError
from lmicoop.verification import expr_float as _exf
from lmicoop.verification import numbers as _nb

from .numbers import parse_number
from .sparse import (
    _FLOOR,
    _U_REL,
    ETA,
    SparseExact,
    _blkdiag_index,
    _int_vectors,
    _shapes,
    infer_shape_sparse,
)

__all__ = ["eval_float_sparse"]


# --------------------------------------------------------------------------
# floating-point evaluation with rigorous bounds (sparse)
# --------------------------------------------------------------------------

_INFL: dict[int, float] = {}


def _infl(k: int) -> float:
    f = _INFL.get(k)
    if f is None:
        f = _exf.float_up(1 + Fraction(2 * (k + 2), 2**53))
        _INFL[k] = f
    return f


def _up(X: sp.csr_matrix, k: int) -> sp.csr_matrix:
    """Cover the rounding of a non-negative sparse bound computed with <= k roundings."""
    X = X.tocsr(copy=True)
    X.data = X.data * _infl(k) + (k + 2) * ETA
    return X


def _absf(V: sp.csr_matrix) -> sp.csr_matrix:
    """|V| with stored entries floored at 2^-500 (for bounds only)."""
    A = abs(V).tocsr()
    A.data = np.maximum(A.data, _FLOOR)
    return A


def _floor(E: sp.csr_matrix) -> sp.csr_matrix:
    E = E.tocsr()
    if E.nnz:
        E.data = np.maximum(E.data, _FLOOR)
        E.data[~np.isfinite(E.data)] = np.inf
    return E


def _zero(shape) -> sp.csr_matrix:
    return sp.csr_matrix(shape, dtype=np.float64)


def _row_nnz_max(M: sp.csr_matrix) -> int:
    return int(np.max(np.diff(M.indptr))) if M.shape[0] and M.nnz else 0


def _col_nnz_max(M: sp.csr_matrix) -> int:
    if not M.nnz:
        return 0
    return int(np.max(np.bincount(M.indices, minlength=M.shape[1])))


def _pat(M: sp.csr_matrix) -> sp.csr_matrix:
    P = M.tocsr(copy=True)
    P.data = np.ones_like(P.data)
    return P


class _FloatEval:
    def __init__(self, env: Mapping):
        self.env = env
        self.int_vectors = _int_vectors(env)

    def leaf(self, name):
        M = self.env[name]
        if isinstance(M, SparseExact):
            V = M.to_csr()
            exact = M.float_exact
        else:
            V = sp.csr_matrix(M.to_float())
            exact = M.is_float_exact
        if exact:
            return V, _zero(V.shape)
        E = _up(abs(V) * _U_REL, 2)
        E.data = E.data + ETA
        return V, _floor(E)

    def ev(self, node):  # noqa: C901 - one dispatch
        op = node["op"]
        if op == "mat":
            return self.leaf(node["name"])
        if op == "eye":
            n = node["n"]
            return sp.identity(n, format="csr"), _zero((n, n))
        if op == "zeros":
            s = (node["rows"], node["cols"])
            return _zero(s), _zero(s)
        if op == "neg":
            V, E = self.ev(node["arg"])
            return -V, E
        if op == "T":
            V, E = self.ev(node["arg"])
            return V.T.tocsr(), E.T.tocsr()
        if op == "sym":
            Va, Ea = self.ev(node["arg"])
            V = (Va + Va.T).tocsr()
            if not Ea.nnz and not V.nnz:
                return V, _zero(V.shape)
            E = _absf(V) * _U_REL + Ea + Ea.T if V.nnz else (Ea + Ea.T)
            return V, _floor(_up(E, 6))
        if op == "scale":
            q = parse_number(node["factor"])
            qf = _nb.fraction_to_float(q)
            Va, Ea = self.ev(node["arg"])
            if not math.isfinite(qf):
                V = Va * qf
                return V, _inf_like(V, Ea)
            dq = _exf.float_up(abs(q - Fraction(qf)))
            V = (Va * qf).tocsr()
            if (Fraction(qf) == q and (qf == 0 or _is_pow2(qf)) and not Ea.nnz
                    and _no_under_over(Va, abs(qf))):
                return V, _zero(V.shape)  # exact: binary scaling without under/overflow
            E = _absf(Va) * (abs(qf) * _U_REL) + (abs(qf) + dq) * Ea
            if dq:
                E = E + dq * _absf(Va)
            E = _up(E, 8)
            E.data = E.data + ETA
            return V, _floor(E)
        if op == "add":
            parts = [self.ev(a) for a in node["args"]]
            if len(parts) == 1:
                return parts[0]
            k = len(parts)
            V = parts[0][0]
            S = _absf(parts[0][0])
            Es = parts[0][1]
            for Vi, Ei in parts[1:]:
                V = V + Vi
                S = S + _absf(Vi)
                Es = Es + Ei
            E = _up(_exf.gamma(k - 1) * S + Es, 2 * k + 4)
            return V.tocsr(), _floor(E)
        if op == "sub":
            (Va, Ea), (Vb, Eb) = (self.ev(a) for a in node["args"])
            V = (Va - Vb).tocsr()
            E = _up(_absf(Va) * _U_REL + _absf(Vb) * _U_REL + Ea + Eb, 6)
            return V, _floor(E)
        if op == "matmul":
            parts = [self.ev(a) for a in node["args"]]
            acc = parts[0]
            for p in parts[1:]:
                acc = _mm(acc, p)
            return acc
        if op == "kron":
            (Va, Ea), (Vb, Eb) = (self.ev(a) for a in node["args"])
            V = sp.kron(Va, Vb, format="csr")
            exact_lr = (not Ea.nnz and not Eb.nnz and _all_pow2_or_exact(Va, Vb))
            if exact_lr:
                return V, _zero(V.shape)
            E = sp.kron(_absf(Va), _absf(Vb), format="csr") * _U_REL
            E.data = E.data + ETA
            if Ea.nnz:
                E = E + sp.kron(Ea, _absf(Vb), format="csr")
            if Eb.nnz:
                E = E + sp.kron(_absf(Va) + Ea, Eb, format="csr")
            return V, _floor(_up(E, 8))
        if op == "blkdiag":
            parts = [self.ev(a) for a in node["args"]]
            return (sp.block_diag([p[0] for p in parts], format="csr"),
                    sp.block_diag([p[1] for p in parts], format="csr"))
        if op == "blkdiag_index":
            parts = [self.ev(a) for a in node["args"]]
            idx = self.int_vectors[node["index"]]
            return (_blkdiag_index([p[0] for p in parts], idx),
                    _blkdiag_index([p[1] for p in parts], idx))
        if op == "block":
            grid = [[self.ev(b) for b in row] for row in node["rows"]]
            V = sp.bmat([[g[0] for g in row] for row in grid], format="csr")
            E = sp.bmat([[g[1] for g in row] for row in grid], format="csr")
            return V, E
        if op == "select":
            Va, Ea = self.ev(node["arg"])
            r, c = node["rows"], node["cols"]
            return Va[r][:, c].tocsr(), Ea[r][:, c].tocsr()
        if op == "permute":
            Va, Ea = self.ev(node["arg"])
            p = node["perm"]
            return Va[p][:, p].tocsr(), Ea[p][:, p].tocsr()
        if op == "range":
            Va, Ea = self.ev(node["arg"])
            (r0, r1), (c0, c1) = node["rows"], node["cols"]
            return Va[r0:r1, c0:c1].tocsr(), Ea[r0:r1, c0:c1].tocsr()
        if op == "diag":
            Va, Ea = self.ev(node["arg"])
            v = np.asarray(Va.toarray()).ravel()
            e = np.asarray(Ea.toarray()).ravel()
            return sp.diags(v, format="csr"), _floor(sp.diags(e, format="csr"))
        if op == "laplacian":
            Va, Ea = self.ev(node["arg"])
            n = Va.shape[0]
            off = (Va - sp.diags(Va.diagonal())).tocsr()
            Eoff = (Ea - sp.diags(Ea.diagonal())).tocsr()
            rs = np.asarray(off.sum(axis=1)).ravel()
            V = (sp.diags(rs) - off).tocsr()
            k = max(_row_nnz_max(off), 1)
            ab = np.asarray(_absf(off).sum(axis=1)).ravel() if off.nnz else np.zeros(n)
            es = np.asarray(Eoff.sum(axis=1)).ravel() if Eoff.nnz else np.zeros(n)
            dE = (_exf.gamma(max(k - 1, 1)) * ab + es) * _infl(k + 4) + (k + 6) * ETA
            has = (ab > 0) | (es > 0)
            dE = np.where(has, dE, 0.0)
            E = (Eoff + sp.diags(dE)).tocsr()
            E.eliminate_zeros()
            return V, _floor(E)
        raise CertificateFormatError(f"unsupported op {op!r}")  # pragma: no cover


def _no_under_over(X, f: float) -> bool:
    if X.nnz == 0 or f == 0:
        return True
    d = np.abs(X.data)
    d = d[d > 0]
    if not d.size:
        return True
    return float(np.min(d)) * f >= 2.0**-1000 and float(np.max(d)) * f < 2.0**1000


def _is_pow2(x: float) -> bool:
    m, _ = math.frexp(abs(x))
    return m == 0.5


def _all_pow2_or_exact(Va, Vb) -> bool:
    """Kronecker products are exact when one factor holds only powers of two and zeros
    and no product under/overflows (checked on the extreme magnitudes)."""
    for X, Y in ((Va, Vb), (Vb, Va)):
        if X.nnz == 0 or Y.nnz == 0:
            return True
        d = np.abs(X.data)
        if np.all(np.frexp(d)[0] == 0.5):
            lo = float(np.min(np.abs(X.data))) * float(np.min(np.abs(Y.data)))
            hi = float(np.max(np.abs(X.data))) * float(np.max(np.abs(Y.data)))
            if lo >= 2.0**-1000 and math.isfinite(hi) and hi < 2.0**1000:
                return True
    return False


def _inf_like(V, E):
    P = _pat(V + _pat(E)) if E.nnz else _pat(V)
    P.data[:] = np.inf
    return P


def _mm(a, b):
    Va, Ea = a
    Vb, Eb = b
    V = (Va @ Vb).tocsr()
    Aa, Ab = _absf(Va), _absf(Vb)
    k = max(min(_row_nnz_max(Va), _col_nnz_max(Vb)), 1)
    exact = (not Ea.nnz and not Eb.nnz and _all_pow2_or_exact_mm(Va, Vb, k))
    if exact:
        return V, _zero(V.shape)
    AB = (Aa @ Ab).tocsr()
    E = AB * _exf.gamma(k)
    E.data = E.data + 3 * (k + 1) * ETA
    if Ea.nnz:
        E = E + Ea @ (Ab + Eb)
    if Eb.nnz:
        E = E + Aa @ Eb
    return V, _floor(_up(E, k + 8))


def _all_pow2_or_exact_mm(Va, Vb, k) -> bool:
    """A product is exact when one factor is a signed permutation-like matrix of powers of
    two (at most one nonzero per row of A, or per column of B) without under/overflow."""
    if Va.nnz == 0 or Vb.nnz == 0:
        return True
    for X, rowwise in ((Va, True), (Vb, False)):
        cnt = _row_nnz_max(X) if rowwise else _col_nnz_max(X)
        if cnt <= 1 and np.all(np.frexp(np.abs(X.data))[0] == 0.5):
            Y = Vb if rowwise else Va
            lo = float(np.min(np.abs(X.data))) * float(np.min(np.abs(Y.data)))
            hi = float(np.max(np.abs(X.data))) * float(np.max(np.abs(Y.data)))
            if lo >= 2.0**-1000 and math.isfinite(hi) and hi < 2.0**1000:
                return True
    return False


def eval_float_sparse(tree: Any, env: Mapping, *, context: str = "expression"
                      ) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Evaluate in floating point: sparse value ``V`` and sparse bound ``E >= |V - X|``.

    Entries absent from ``E`` are exact.  See the module docstring for the model.
    """
    iv = _int_vectors(env)
    infer_shape_sparse(tree, _shapes(env), context=context, int_vectors=iv)
    ev = _FloatEval(env)
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        V, E = ev.ev(tree)
    V = sp.csr_matrix(V, dtype=np.float64)
    E = sp.csr_matrix(E, dtype=np.float64)
    bad = ~np.isfinite(V.data)
    if bad.any():
        # non-finite values: make the bound infinite at those entries
        P = _pat(V)
        P.data = np.where(bad, np.inf, 0.0)
        E = E + P
    return V, E
