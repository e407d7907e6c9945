"""Sparse rigorous verification of large structured constraints.

Large network claims (the observer Lyapunov inequality
``M^T (Sigma ⊗ P) + (Sigma ⊗ P) M < 0`` of a thousand agents) are sparse: this
module evaluates constraint trees as *sparse* matrices with a rigorous entrywise
error bound and decides definiteness by a banded Cholesky factorization after a
reverse Cuthill-McKee ordering, with an a-priori error bound whose size depends on
the bandwidth ``b`` of the ordered matrix instead of its order ``n``.

Expression language
-------------------
All ops of :mod:`lmicoop.verification.expr` with the same meaning and JSON form,
plus four ops for network data:

=================  ============================================  =======================
op                 other keys                                    meaning
=================  ============================================  =======================
``diag``           ``arg`` (an ``n x 1`` column)                 ``diag(v)`` (``n x n``)
``blkdiag_index``  ``index`` (matrix name, ``k x 1`` integers),   ``blkdiag(args[idx_1],
                   ``args`` (>= 1 nodes)                         ..., args[idx_k])``
``permute``        ``arg`` (square), ``perm`` (permutation)      ``X[perm][:, perm]``
``range``          ``arg``, ``rows`` = ``[r0, r1]``,              ``X[r0:r1, c0:c1]``
                   ``cols`` = ``[c0, c1]``
=================  ============================================  =======================

Leaves (``mat``) are dense :class:`~lmicoop.verification.exact_matrix.ExactMatrix` objects or
:class:`SparseExact` triplet matrices (:func:`decode_sparse`).

Floating-point error model (:func:`eval_float_sparse`)
-----------------------------------------------------
The one of :mod:`lmicoop.verification.expr` with two changes that keep it sound for
sparse storage: (1) the inner dimension ``n`` of a product is replaced by
``k = min(max nonzeros per row of A, max nonzeros per column of B)`` (the length of
the longest dot product actually formed); (2) every absolute value used *in a
bound* is floored at ``2^-500`` on its stored entries, so products of bound
matrices never underflow to zero and the pattern of every bound covers every entry
whose value may be inexact (an entry absent from the bound is exact).  Bounds are
inflated by ``1 + 2(k+2)u`` and increased by ``(k+2) eta`` like the dense ones.

Definiteness (:func:`decide_sparse`)
------------------------------------
For ``G = H - m I`` (``H = -F`` for ``<``, ``H = F`` for ``>``) with ``|F~ - F| <= E``:
order by RCM (bandwidth ``b``), factor ``A' = fl(H~ - sI)`` by LAPACK ``dpbtrf``.  If
it runs to completion, ``L L^T = A' + dA`` with ``|dA| <= gamma_{b+4} |L||L^T|``
(Higham, *Accuracy and Stability*, Thm 10.3, with the dot-product length ``b + 1``
of a band factor in place of ``n``; +1 for reciprocal-based triangular solves, +2
slack), so::

    lambda_min(H) >= s - gamma_{b+4} max_i (|L| |L|^T 1)_i - U_b
                       - u/(1-u) max|A'_ii| - ||E||_inf

(``U_b = (2b+1) 4 (b+2) (2 + max|A'_ii|) eta`` covers underflow).  All terms are
accumulated in exact rationals from computed doubles with upward inflation.
Refutation: a diagonal entry provably negative, or a Lanczos vector with a
rigorously negative Rayleigh quotient.  Cost ``O(n b^2)`` time, ``O(n b)`` memory.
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
from lmicoop.verification import expr_float as _exf
from lmicoop.verification import numbers as _nb

from .exact_matrix import ExactMatrix
from .numbers import parse_ratio

__all__ = [
    "EXTRA_OPS", "ALL_OPS", "SparseExact", "encode_sparse", "decode_sparse", "infer_shape_sparse",
    "diag", "blkdiag_index", "permute", "range_", "EXACT_SPARSE_LIMIT",
    "MAX_BAND_FLOPS",
]


U = 2.0**-53


ETA = math.ldexp(1.0, -1074)


_U_REL = _exf.float_up(Fraction(1, 2**53) / (1 - Fraction(1, 2**53)))


_FLOOR = 2.0**-500


_UQ = Fraction(1, 2**53)


_ETAQ = Fraction(1, 2**1074)




#: intermediate result (the cost is ~1 us per rational multiply-add).
EXACT_SPARSE_LIMIT = 2_000_000


MAX_BAND_FLOPS = 4e10


DENSE_FALLBACK = 6000


MAX_SPARSE_DIM = 10_000_000


MAX_SPARSE_NODES = 200_000


EXTRA_OPS: dict[str, frozenset[str]] = {
    "diag": frozenset({"op", "arg"}),
    "blkdiag_index": frozenset({"op", "index", "args"}),
    "permute": frozenset({"op", "arg", "perm"}),
    "range": frozenset({"op", "arg", "rows", "cols"}),
}


ALL_OPS: dict[str, frozenset[str]] = {**_ex.OPS, **EXTRA_OPS}


# --------------------------------------------------------------------------
# builders of the extra ops
# --------------------------------------------------------------------------


def diag(a: dict) -> dict:
    """Node for ``diag(v)`` of an ``n x 1`` column node."""
    return {"op": "diag", "arg": a}


def blkdiag_index(index: str, *args: dict) -> dict:
    """Node for ``blkdiag(args[index[0]], args[index[1]], ...)``; ``index`` names a k x 1
    integer matrix."""
    return {"op": "blkdiag_index", "index": index, "args": list(args)}


def permute(a: dict, perm) -> dict:
    """Node for ``X[perm][:, perm]`` (``perm`` a permutation of ``0..n-1``)."""
    return {"op": "permute", "arg": a, "perm": [int(p) for p in perm]}


def range_(a: dict, rows, cols) -> dict:
    """Node for the contiguous block ``X[r0:r1, c0:c1]``."""
    return {"op": "range", "arg": a, "rows": [int(rows[0]), int(rows[1])],
            "cols": [int(cols[0]), int(cols[1])]}


# --------------------------------------------------------------------------
# sparse exact leaves
# --------------------------------------------------------------------------


class SparseExact:
    """Immutable sparse rational matrix given by triplets (row, col, value).

    ``values`` are :class:`~fractions.Fraction`; ``floats`` their correctly rounded
    doubles; ``float_exact`` is True when every value is a double.
    """

    __slots__ = ("shape", "rows", "cols", "values", "floats", "float_exact", "_csr")

    def __init__(self, shape, rows, cols, values):
        r, c = int(shape[0]), int(shape[1])
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        # merge duplicates exactly, drop exact zeros, sort row-major
        acc: dict[tuple[int, int], Fraction] = {}
        for i, j, v in zip(rows.tolist(), cols.tolist(), values):
            acc[(i, j)] = acc.get((i, j), Fraction(0)) + Fraction(v)
        items = sorted((k, v) for k, v in acc.items() if v != 0)
        object.__setattr__(self, "shape", (r, c))
        object.__setattr__(self, "rows", np.array([k[0] for k, _ in items], dtype=np.int64))
        object.__setattr__(self, "cols", np.array([k[1] for k, _ in items], dtype=np.int64))
        vals = tuple(v for _, v in items)
        object.__setattr__(self, "values", vals)
        fl = np.array([_nb.fraction_to_float(v) for v in vals], dtype=np.float64)
        object.__setattr__(self, "floats", fl)
        object.__setattr__(self, "float_exact",
                           all(Fraction(f) == v for f, v in zip(fl.tolist(), vals)))
        object.__setattr__(self, "_csr", None)

    def __setattr__(self, key, value):
        raise AttributeError("SparseExact is immutable")

    @classmethod
    def from_scipy(cls, M) -> SparseExact:
        """Exact copy of a scipy sparse (or dense) float matrix; the doubles are exact."""
        C = sp.coo_matrix(M)
        return cls(C.shape, C.row, C.col, [Fraction(float(x)) for x in C.data.tolist()])

    @property
    def nnz(self) -> int:
        return len(self.values)

    def to_csr(self) -> sp.csr_matrix:
        """The float values as a CSR matrix (cached)."""
        if self._csr is None:
            M = sp.csr_matrix((self.floats, (self.rows, self.cols)), shape=self.shape)
            M.sum_duplicates()
            object.__setattr__(self, "_csr", M)
        return self._csr

    def is_symmetric(self) -> bool:
        r, c = self.shape
        if r != c:
            return False
        d = {(int(i), int(j)): v for i, j, v in zip(self.rows, self.cols, self.values)}
        return all(d.get((j, i)) == v for (i, j), v in d.items())

    def __repr__(self) -> str:
        return f"SparseExact(shape={self.shape}, nnz={self.nnz})"


def encode_sparse(M) -> dict:
    """Encode a scipy sparse / dense float matrix (or SparseExact) as
    ``{"shape": [r, c], "rows": [...], "cols": [...], "data": [exact strings]}``."""
    if isinstance(M, SparseExact):
        data = [_nb.format_fraction(v) if Fraction(f) != v else _nb.format_float(f)
                for v, f in zip(M.values, M.floats.tolist())]
        return {"shape": list(M.shape), "rows": M.rows.tolist(), "cols": M.cols.tolist(),
                "data": data}
    C = sp.coo_matrix(M)
    C.sum_duplicates()
    keep = C.data != 0
    return {"shape": [int(C.shape[0]), int(C.shape[1])],
            "rows": C.row[keep].astype(int).tolist(), "cols": C.col[keep].astype(int).tolist(),
            "data": [_nb.format_float(float(x)) for x in C.data[keep].tolist()]}


def decode_sparse(d: Any, name: str) -> SparseExact:
    """Decode and validate a sparse matrix (errors name the matrix)."""
    pre = f"sparse matrix {name!r}"
    want = {"shape", "rows", "cols", "data"}
    if not isinstance(d, dict) or set(d.keys()) != want:
        raise CertificateFormatError(f"{pre}: expected an object with keys {sorted(want)}")
    shape = d["shape"]
    if (not isinstance(shape, list) or len(shape) != 2
            or not all(type(x) is int and 0 <= x <= MAX_SPARSE_DIM for x in shape)):
        raise CertificateFormatError(f"{pre}: shape must be two integers in 0..{MAX_SPARSE_DIM}")
    rows, cols, data = d["rows"], d["cols"], d["data"]
    if not (isinstance(rows, list) and isinstance(cols, list) and isinstance(data, list)):
        raise CertificateFormatError(f"{pre}: rows, cols and data must be lists")
    if not len(rows) == len(cols) == len(data):
        raise CertificateFormatError(
            f"{pre}: rows, cols and data have lengths {len(rows)}, {len(cols)}, {len(data)}")
    r, c = shape
    for key, lst, lim in (("rows", rows, r), ("cols", cols, c)):
        for k, x in enumerate(lst):
            if type(x) is not int or not 0 <= x < lim:
                raise CertificateFormatError(f"{pre}: {key}[{k}] = {x!r} is not in 0..{lim - 1}")
    vals = []
    for k, s in enumerate(data):
        try:
            p, q = parse_ratio(s)
        except CertificateFormatError as exc:
            raise CertificateFormatError(f"{pre}: entry {k}: {exc}") from None
        vals.append(Fraction(p, q))
    seen = set(zip(rows, cols))
    if len(seen) != len(rows):
        raise CertificateFormatError(f"{pre}: duplicate (row, col) entries")
    return SparseExact((r, c), rows, cols, vals)


# --------------------------------------------------------------------------
# shape inference and validation
# --------------------------------------------------------------------------


def _leaf_shape(x) -> tuple[int, int]:
    return tuple(int(v) for v in x.shape)


def _fail(ctx: str, path: str, msg: str) -> CertificateFormatError:
    return CertificateFormatError(f"{ctx}: node {path or '(root)'}: {msg}")


def _is_idx_list(v, lim: int, nonempty: bool = True) -> bool:
    return (isinstance(v, list) and (bool(v) or not nonempty)
            and all(type(k) is int and 0 <= k < lim for k in v))


def infer_shape_sparse(tree: Any, shapes: Mapping[str, tuple[int, int]], *,
                       context: str = "expression", int_vectors: Mapping | None = None
                       ) -> tuple[int, int]:
    """Validate a tree of :data:`ALL_OPS` and return its shape (nothing is computed).

    ``int_vectors`` maps the names usable as ``blkdiag_index`` indices to their
    integer values (validated here: every index in range).
    """
    counter = [0]

    def walk(node, path, depth):
        counter[0] += 1
        op = _ex._node_op(node, ALL_OPS, context, path, depth, counter[0], MAX_SPARSE_NODES)

        def sub(child, part):
            p = f"{path}.{part}" if path and not part.startswith("[") else f"{path}{part}"
            return walk(child, p, depth + 1)

        def args_of(lo=1, hi=None):
            a = node["args"]
            if not isinstance(a, list) or len(a) < lo or (hi is not None and len(a) > hi):
                raise _fail(context, path, f"'{op}': wrong number of args")
            return [sub(x, f"args[{i}]") for i, x in enumerate(a)]

        if op == "mat":
            nm = node["name"]
            if not isinstance(nm, str) or nm not in shapes:
                raise _fail(context, path, f"unknown matrix {str(nm)[:80]!r}")
            return tuple(shapes[nm])
        if op == "eye":
            n = node["n"]
            if type(n) is not int or not 0 <= n <= MAX_SPARSE_DIM:
                raise _fail(context, path, "'n' must be an integer in range")
            return n, n
        if op == "zeros":
            r, c = node["rows"], node["cols"]
            if not all(type(v) is int and 0 <= v <= MAX_SPARSE_DIM for v in (r, c)):
                raise _fail(context, path, "'rows'/'cols' must be integers in range")
            return r, c
        if op in ("neg", "T", "sym", "laplacian", "diag"):
            r, c = sub(node["arg"], "arg")
            if op == "T":
                return c, r
            if op in ("sym", "laplacian") and r != c:
                raise _fail(context, path, f"'{op}' needs a square argument, got ({r}, {c})")
            if op == "diag":
                if c != 1:
                    raise _fail(context, path, f"'diag' needs an n x 1 column, got ({r}, {c})")
                return r, r
            return r, c
        if op == "scale":
            _ex._check_number_field(node, "factor", context, path)
            return sub(node["arg"], "arg")
        if op in ("add", "sub"):
            shs = args_of(1 if op == "add" else 2, None if op == "add" else 2)
            if any(s != shs[0] for s in shs):
                raise _fail(context, path, f"'{op}': shapes differ: {shs[:4]}")
            return shs[0]
        if op == "matmul":
            shs = args_of(2)
            r, c = shs[0]
            for i, s in enumerate(shs[1:], start=1):
                if s[0] != c:
                    raise _fail(context, path, f"'matmul': inner dimensions disagree at "
                                               f"args[{i}]: ({r}, {c}) x {s}")
                c = s[1]
            return r, c
        if op == "kron":
            (r1, c1), (r2, c2) = args_of(2, 2)
            r, c = r1 * r2, c1 * c2
            if r > MAX_SPARSE_DIM or c > MAX_SPARSE_DIM:
                raise _fail(context, path, f"result shape ({r}, {c}) exceeds the limits")
            return r, c
        if op == "blkdiag":
            shs = args_of(1)
            return sum(s[0] for s in shs), sum(s[1] for s in shs)
        if op == "blkdiag_index":
            shs = args_of(1)
            nm = node["index"]
            if not isinstance(nm, str) or int_vectors is None or nm not in int_vectors:
                raise _fail(context, path, f"'blkdiag_index': unknown integer index matrix "
                                           f"{str(nm)[:80]!r}")
            idx = int_vectors[nm]
            if idx.size and (idx.min() < 0 or idx.max() >= len(shs)):
                raise _fail(context, path, f"'blkdiag_index': index {nm!r} has entries outside "
                                           f"0..{len(shs) - 1}")
            return (int(sum(shs[k][0] for k in idx.tolist())),
                    int(sum(shs[k][1] for k in idx.tolist())))
        if op == "select":
            r, c = sub(node["arg"], "arg")
            if not _is_idx_list(node["rows"], r) or not _is_idx_list(node["cols"], c):
                raise _fail(context, path, "'select': rows/cols must be non-empty index lists "
                                           "in range")
            return len(node["rows"]), len(node["cols"])
        if op == "permute":
            r, c = sub(node["arg"], "arg")
            perm = node["perm"]
            if r != c or not _is_idx_list(perm, r, nonempty=False) or len(perm) != r \
                    or len(set(perm)) != r:
                raise _fail(context, path, "'permute': perm must be a permutation of 0..n-1 of a "
                                           "square argument")
            return r, c
        if op == "range":
            r, c = sub(node["arg"], "arg")
            for key, lim in (("rows", r), ("cols", c)):
                v = node[key]
                if (not isinstance(v, list) or len(v) != 2 or not all(type(x) is int for x in v)
                        or not 0 <= v[0] <= v[1] <= lim):
                    raise _fail(context, path, f"'range': {key} must be [start, stop] within "
                                               f"0..{lim}")
            return node["rows"][1] - node["rows"][0], node["cols"][1] - node["cols"][0]
        # block
        rows = node["rows"]
        if not isinstance(rows, list) or not rows or not all(isinstance(x, list) and x
                                                             for x in rows):
            raise _fail(context, path, "'rows' must be a non-empty grid")
        grid = [[sub(b, f"rows[{i}][{j}]") for j, b in enumerate(row)]
                for i, row in enumerate(rows)]
        if any(len(g) != len(grid[0]) for g in grid):
            raise _fail(context, path, "'block': ragged grid")
        for i, g in enumerate(grid):
            if any(s[0] != g[0][0] for s in g):
                raise _fail(context, path, f"'block': heights differ in row {i}")
        for j in range(len(grid[0])):
            if any(g[j][1] != grid[0][j][1] for g in grid):
                raise _fail(context, path, f"'block': widths differ in column {j}")
        return sum(g[0][0] for g in grid), sum(s[1] for s in grid[0])

    return walk(tree, "", 0)


def _int_vectors(env: Mapping) -> dict:
    """Integer-valued column matrices of ``env`` (usable as blkdiag_index indices)."""
    out = {}
    for k, v in env.items():
        if isinstance(v, SparseExact) and v.shape[1] == 1:
            if all(x.denominator == 1 for x in v.values):
                vec = np.zeros(v.shape[0], dtype=np.int64)
                vec[v.rows] = [int(x) for x in v.values]
                out[k] = vec
        elif isinstance(v, ExactMatrix) and v.shape[1] == 1 and v.shape[0] <= 100_000:
            fr = v.flat_fractions()
            if all(x.denominator == 1 for x in fr):
                out[k] = np.array([int(x) for x in fr], dtype=np.int64)
    return out


def _shapes(env: Mapping) -> dict:
    return {k: _leaf_shape(v) for k, v in env.items()}


def _blkdiag_index(blocks, idx) -> sp.csr_matrix:
    """``blkdiag(blocks[idx[0]], blocks[idx[1]], ...)`` assembled in COO form per type."""
    idx = np.asarray(idx, dtype=np.int64)
    hs = np.array([b.shape[0] for b in blocks], dtype=np.int64)
    ws = np.array([b.shape[1] for b in blocks], dtype=np.int64)
    r_off = np.concatenate([[0], np.cumsum(hs[idx])])[:-1]
    c_off = np.concatenate([[0], np.cumsum(ws[idx])])[:-1]
    R, C, D = [], [], []
    for t, B in enumerate(blocks):
        where = np.flatnonzero(idx == t)
        if not where.size:
            continue
        Bc = sp.coo_matrix(B)
        if not Bc.nnz:
            continue
        R.append((r_off[where][:, None] + Bc.row[None, :]).ravel())
        C.append((c_off[where][:, None] + Bc.col[None, :]).ravel())
        D.append(np.tile(Bc.data, where.size))
    shape = (int(hs[idx].sum()), int(ws[idx].sum()))
    if not R:
        return sp.csr_matrix(shape, dtype=np.float64)
    return sp.csr_matrix((np.concatenate(D), (np.concatenate(R), np.concatenate(C))),
                         shape=shape)
