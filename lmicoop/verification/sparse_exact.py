"""Exact evaluation of sparse expression trees and their structural symmetry.

:func:`eval_exact_sparse` evaluates over rows of dicts of rationals (python-flint ``fmpq``
when available) and stops with :class:`_ExactTooBig` past
:data:`~lmicoop.verification.sparse.EXACT_SPARSE_LIMIT` entries;
:func:`structurally_symmetric_sparse` proves symmetry from the tree's form (sound, not
complete).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction
from typing import Any

import numpy as np
import scipy.sparse as sp

from lmicoop.errors import CertificateFormatError
from lmicoop.verification import expr as _ex
from lmicoop.verification import numbers as _nb

from .exact_matrix import ExactMatrix
from .expr_symmetry import _sym
from .numbers import parse_number
from .sparse import (
    _U_REL,
    ETA,
    EXACT_SPARSE_LIMIT,
    SparseExact,
    _int_vectors,
    _shapes,
    infer_shape_sparse,
)
from .sparse_float import _zero

__all__ = ["eval_exact_sparse", "structurally_symmetric_sparse"]

try:  # pragma: no cover - depends on the environment
    import flint as _flint

    def _q(fr: Fraction):
        return _flint.fmpq(fr.numerator, fr.denominator)

    def _to_fr(x) -> Fraction:
        return Fraction(int(x.p), int(x.q)) if hasattr(x, "p") else Fraction(x)

    _QZERO = _flint.fmpq(0)
except ImportError:  # pragma: no cover
    def _q(fr: Fraction):
        return fr

    def _to_fr(x) -> Fraction:
        return Fraction(x)

    _QZERO = Fraction(0)


class _XS:
    """Exact sparse matrix: shape and a list of row dicts {col: rational}."""

    __slots__ = ("shape", "rows")

    def __init__(self, shape, rows):
        self.shape = (int(shape[0]), int(shape[1]))
        self.rows = rows

    @property
    def nnz(self) -> int:
        return sum(len(r) for r in self.rows)

    def T(self):  # noqa: N802
        out = [dict() for _ in range(self.shape[1])]
        for i, row in enumerate(self.rows):
            for j, v in row.items():
                out[j][i] = v
        return _XS((self.shape[1], self.shape[0]), out)

    def to_float_pair(self):
        r, c = self.shape
        I, J, D = [], [], []
        for i, row in enumerate(self.rows):
            for j, v in row.items():
                fr = _to_fr(v)
                I.append(i)
                J.append(j)
                D.append(_nb.fraction_to_float(fr) if fr.denominator != 1
                         or abs(fr.numerator) > 2**53 else float(fr.numerator))
        V = sp.csr_matrix((np.array(D, dtype=np.float64), (I, J)), shape=(r, c))
        # exactness per entry: rational equals its double
        flags = []
        k = 0
        for row in self.rows:
            for _, v in row.items():
                fr = _to_fr(v)
                flags.append(Fraction(D[k]) == fr if math.isfinite(D[k]) else False)
                k += 1
        flags = np.array(flags, dtype=bool)
        exact = bool(flags.all()) if flags.size else True
        if exact:
            return V, _zero((r, c))
        Dv = np.abs(np.array(D, dtype=np.float64))
        with np.errstate(over="ignore", invalid="ignore"):
            Ed = np.where(flags, 0.0, Dv * _U_REL * (1 + 2.0**-50) + ETA)
        Ed[~np.isfinite(Dv)] = np.inf
        E = sp.csr_matrix((Ed, (I, J)), shape=(r, c))
        E.eliminate_zeros()
        return V, E

    def to_exact_matrix(self) -> ExactMatrix:
        r, c = self.shape
        rows = [[Fraction(0)] * c for _ in range(r)]
        for i, row in enumerate(self.rows):
            for j, v in row.items():
                rows[i][j] = _to_fr(v)
        return ExactMatrix.from_rows(rows) if r and c else ExactMatrix.zeros(r, c)


class _ExactEval:
    def __init__(self, env: Mapping, limit: int):
        self.env = env
        self.limit = limit
        self.int_vectors = _int_vectors(env)
        self._leaf_cache: dict = {}

    def _guard(self, X: _XS) -> _XS:
        if X.nnz > self.limit:
            raise _ExactTooBig(X.nnz)
        return X

    def leaf(self, name):
        if name in self._leaf_cache:
            return self._leaf_cache[name]
        M = self.env[name]
        r, c = M.shape
        rows = [dict() for _ in range(r)]
        if isinstance(M, SparseExact):
            for i, j, v in zip(M.rows.tolist(), M.cols.tolist(), M.values):
                rows[i][j] = _q(v)
        else:
            fr = M.flat_fractions()
            for k, v in enumerate(fr):
                if v:
                    rows[k // c][k % c] = _q(v)
        X = _XS((r, c), rows)
        self._leaf_cache[name] = X
        return X

    def ev(self, node):  # noqa: C901
        op = node["op"]
        if op == "mat":
            return self.leaf(node["name"])
        if op == "eye":
            n = node["n"]
            one = _q(Fraction(1))
            return _XS((n, n), [{i: one} for i in range(n)])
        if op == "zeros":
            return _XS((node["rows"], node["cols"]), [dict() for _ in range(node["rows"])])
        if op == "neg":
            X = self.ev(node["arg"])
            return _XS(X.shape, [{j: -v for j, v in r.items()} for r in X.rows])
        if op == "T":
            return self.ev(node["arg"]).T()
        if op == "sym":
            X = self.ev(node["arg"])
            return self._guard(_add(X, X.T()))
        if op == "scale":
            q = _q(parse_number(node["factor"]))
            X = self.ev(node["arg"])
            if q == 0:
                return _XS(X.shape, [dict() for _ in X.rows])
            return _XS(X.shape, [{j: v * q for j, v in r.items()} for r in X.rows])
        if op == "add":
            parts = [self.ev(a) for a in node["args"]]
            out = parts[0]
            for p in parts[1:]:
                out = _add(out, p)
            return self._guard(out)
        if op == "sub":
            a, b = (self.ev(x) for x in node["args"])
            nb = _XS(b.shape, [{j: -v for j, v in r.items()} for r in b.rows])
            return self._guard(_add(a, nb))
        if op == "matmul":
            parts = [self.ev(a) for a in node["args"]]
            out = parts[0]
            for p in parts[1:]:
                out = self._guard(_matmul(out, p))
            return out
        if op == "kron":
            A, B = (self.ev(x) for x in node["args"])
            rB, cB = B.shape
            rows = [dict() for _ in range(A.shape[0] * rB)]
            for i, ra in enumerate(A.rows):
                for j, a in ra.items():
                    for k, rb in enumerate(B.rows):
                        tgt = rows[i * rB + k]
                        for l_, b in rb.items():
                            tgt[j * cB + l_] = a * b
            return self._guard(_XS((A.shape[0] * rB, A.shape[1] * cB), rows))
        if op in ("blkdiag", "blkdiag_index"):
            parts = [self.ev(a) for a in node["args"]]
            seq = parts if op == "blkdiag" else [parts[k] for k in
                                                  self.int_vectors[node["index"]].tolist()]
            rows, c0 = [], 0
            for X in seq:
                for r in X.rows:
                    rows.append({j + c0: v for j, v in r.items()})
                c0 += X.shape[1]
            return self._guard(_XS((len(rows), c0), rows))
        if op == "block":
            grid = [[self.ev(b) for b in row] for row in node["rows"]]
            widths = [g.shape[1] for g in grid[0]]
            offs = np.concatenate([[0], np.cumsum(widths)]).tolist()
            rows = []
            for grow in grid:
                for i in range(grow[0].shape[0]):
                    d = {}
                    for jb, X in enumerate(grow):
                        for j, v in X.rows[i].items():
                            d[j + offs[jb]] = v
                    rows.append(d)
            return self._guard(_XS((len(rows), offs[-1]), rows))
        if op in ("select", "permute"):
            X = self.ev(node["arg"])
            rsel = node["rows"] if op == "select" else node["perm"]
            csel = node["cols"] if op == "select" else node["perm"]
            cmap: dict[int, list[int]] = {}
            for new, old in enumerate(csel):
                cmap.setdefault(old, []).append(new)
            rows = []
            for old in rsel:
                d = {}
                for j, v in X.rows[old].items():
                    for new in cmap.get(j, ()):
                        d[new] = v
                rows.append(d)
            return _XS((len(rsel), len(csel)), rows)
        if op == "range":
            X = self.ev(node["arg"])
            (r0, r1), (c0, c1) = node["rows"], node["cols"]
            rows = [{j - c0: v for j, v in X.rows[i].items() if c0 <= j < c1}
                    for i in range(r0, r1)]
            return _XS((r1 - r0, c1 - c0), rows)
        if op == "diag":
            X = self.ev(node["arg"])
            return _XS((X.shape[0], X.shape[0]),
                       [({i: r[0]} if 0 in r else {}) for i, r in enumerate(X.rows)])
        if op == "laplacian":
            X = self.ev(node["arg"])
            rows = []
            for i, r in enumerate(X.rows):
                d = {}
                s = _QZERO
                for j, v in r.items():
                    if j != i:
                        d[j] = -v
                        s = s + v
                if s != 0:
                    d[i] = s
                rows.append(d)
            return _XS(X.shape, rows)
        raise CertificateFormatError(f"unsupported op {op!r}")  # pragma: no cover


class _ExactTooBig(Exception):
    pass


def _add(A: _XS, B: _XS) -> _XS:
    rows = []
    for ra, rb in zip(A.rows, B.rows):
        if not rb:
            rows.append(dict(ra))
            continue
        d = dict(ra)
        for j, v in rb.items():
            w = d.get(j)
            w = v if w is None else w + v
            if w == 0:
                d.pop(j, None)
            else:
                d[j] = w
        rows.append(d)
    return _XS(A.shape, rows)


def _matmul(A: _XS, B: _XS) -> _XS:
    rows = []
    brows = B.rows
    for ra in A.rows:
        d: dict = {}
        for k, a in ra.items():
            for j, b in brows[k].items():
                w = d.get(j)
                d[j] = a * b if w is None else w + a * b
        rows.append({j: v for j, v in d.items() if v != 0})
    return _XS((A.shape[0], B.shape[1]), rows)


def eval_exact_sparse(tree: Any, env: Mapping, *, context: str = "expression",
                      limit: int = EXACT_SPARSE_LIMIT):
    """Evaluate exactly (sparse rational); returns an internal sparse exact matrix.

    Raises
    ------
    VerificationError-like ``_ExactTooBig`` (internal) above ``limit`` stored entries.
    """
    iv = _int_vectors(env)
    infer_shape_sparse(tree, _shapes(env), context=context, int_vectors=iv)
    return _ExactEval(env, limit).ev(tree)


def structurally_symmetric_sparse(tree: Any, env: Mapping) -> bool:
    """Sound test that the exact value of ``tree`` is symmetric: the rules of
    :func:`lmicoop.verification.expr_symmetry.structurally_symmetric`, over dense and
    sparse stored matrices."""
    names = frozenset(n for n in _ex.matrix_names(tree) if (M := env.get(n)) is not None
                      and M.shape[0] == M.shape[1] and M.is_symmetric())
    return _sym(tree, names)
