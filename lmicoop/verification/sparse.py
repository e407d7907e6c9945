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

Leaves (``mat``) are dense :class:`~lmicoop.verification.numbers.ExactMatrix` objects or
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
import time
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from lmicoop.errors import CertificateFormatError, InputValueError
from lmicoop.verification import expr as _ex
from lmicoop.verification import numbers as _nb
from lmicoop.verification.definiteness import Decision, decimal_floor, fp_environment_ok
from lmicoop.verification.numbers import ExactMatrix, parse_number, parse_ratio

__all__ = [
    "EXTRA_OPS",
    "ALL_OPS",
    "SparseExact",
    "encode_sparse",
    "decode_sparse",
    "infer_shape_sparse",
    "eval_float_sparse",
    "eval_exact_sparse",
    "structurally_symmetric_sparse",
    "decide_sparse",
    "decide_norm_sparse",
    "decide_constraint_sparse",
    "maybe_decide",
    "diag",
    "blkdiag_index",
    "permute",
    "range_",
    "SPARSE_MIN_ROWS",
    "EXACT_SPARSE_LIMIT",
    "MAX_BAND_FLOPS",
]

U = 2.0**-53
ETA = math.ldexp(1.0, -1074)
_U_REL = _ex.float_up(Fraction(1, 2**53) / (1 - Fraction(1, 2**53)))
_FLOOR = 2.0**-500
_UQ = Fraction(1, 2**53)
_ETAQ = Fraction(1, 2**1074)

#: Hook for standard certificates: constraints with at least this many rows are
#: tried on the sparse path (``maybe_decide``).
SPARSE_MIN_ROWS = 1500
#: Exact sparse evaluation is refused above this many stored entries of any
#: intermediate result (the cost is ~1 us per rational multiply-add).
EXACT_SPARSE_LIMIT = 2_000_000
#: Largest ``n b^2`` accepted for the banded factorization.
MAX_BAND_FLOPS = 4e10
#: Wide-band matrices up to this order are decided by the dense Rump test instead.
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
        if counter[0] > MAX_SPARSE_NODES:
            raise _fail(context, path, f"expression has more than {MAX_SPARSE_NODES} nodes")
        if depth > _ex.MAX_DEPTH:
            raise _fail(context, path, f"expression deeper than {_ex.MAX_DEPTH}")
        if not isinstance(node, dict):
            raise _fail(context, path, f"expected an object, got {type(node).__name__}")
        op = node.get("op")
        if not isinstance(op, str) or op not in ALL_OPS:
            raise _fail(context, path, f"unknown op {op!r}"[:120])
        if set(node.keys()) != ALL_OPS[op]:
            raise _fail(context, path, f"'{op}': keys must be {sorted(ALL_OPS[op])}")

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
            f = node["factor"]
            if not isinstance(f, str):
                raise _fail(context, path, "'factor' must be a number string")
            try:
                parse_number(f)
            except CertificateFormatError as exc:
                raise _fail(context, path, f"factor: {exc}") from None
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


# --------------------------------------------------------------------------
# floating-point evaluation with rigorous bounds (sparse)
# --------------------------------------------------------------------------

_INFL: dict[int, float] = {}


def _infl(k: int) -> float:
    f = _INFL.get(k)
    if f is None:
        f = _ex.float_up(1 + Fraction(2 * (k + 2), 2**53))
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
            dq = _ex.float_up(abs(q - Fraction(qf)))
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
            E = _up(_ex.gamma(k - 1) * S + Es, 2 * k + 4)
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
            dE = (_ex.gamma(max(k - 1, 1)) * ab + es) * _infl(k + 4) + (k + 6) * ETA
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
    E = AB * _ex.gamma(k)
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
        return _zero(shape)
    return sp.csr_matrix((np.concatenate(D), (np.concatenate(R), np.concatenate(C))),
                         shape=shape)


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


# --------------------------------------------------------------------------
# exact sparse evaluation (rows of dicts; python-flint fmpq when available)
# --------------------------------------------------------------------------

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


# --------------------------------------------------------------------------
# structural symmetry (sound, not complete)
# --------------------------------------------------------------------------


def _transposes(a, b, names, depth=0) -> bool:
    if depth > _ex.MAX_DEPTH:
        return False
    if a.get("op") == "T" and a.get("arg") == b:
        return True
    if b.get("op") == "T" and b.get("arg") == a:
        return True
    if a == b and _symm(a, names):
        return True
    oa, ob = a.get("op"), b.get("op")
    if oa == ob == "matmul" and len(a["args"]) == len(b["args"]):
        k = len(a["args"])
        return all(_transposes(a["args"][i], b["args"][k - 1 - i], names, depth + 1)
                   for i in range(k))
    if oa == ob == "neg":
        return _transposes(a["arg"], b["arg"], names, depth + 1)
    return False


def _symm(node, names) -> bool:  # noqa: C901
    op = node["op"]
    if op in ("eye", "sym", "diag"):
        return True
    if op == "zeros":
        return node["rows"] == node["cols"]
    if op == "mat":
        return node["name"] in names
    if op in ("neg", "T", "scale", "permute"):
        return _symm(node["arg"], names)
    if op == "laplacian":
        return False
    if op == "add":
        rest = [a for a in node["args"] if not _symm(a, names)]
        while rest:
            a = rest.pop()
            for i, b in enumerate(rest):
                if _transposes(a, b, names):
                    del rest[i]
                    break
            else:
                return False
        return True
    if op in ("sub", "blkdiag", "kron", "blkdiag_index"):
        return all(_symm(a, names) for a in node["args"])
    if op == "matmul":
        args = node["args"]
        k = len(args)
        for i in range(k // 2):
            if not _transposes(args[i], args[k - 1 - i], names):
                return False
        return k % 2 == 0 or _symm(args[k // 2], names)
    if op == "range":
        return node["rows"] == node["cols"] and _symm(node["arg"], names)
    if op == "select":
        return node["rows"] == node["cols"] and _symm(node["arg"], names)
    if op == "block":
        rows = node["rows"]
        if len(rows) != len(rows[0]):
            return False
        for i in range(len(rows)):
            if not _symm(rows[i][i], names):
                return False
            for j in range(i + 1, len(rows)):
                if not _transposes(rows[i][j], rows[j][i], names):
                    return False
        return True
    return False


def _names(tree) -> set:
    out, stack = set(), [tree]
    while stack:
        n = stack.pop()
        if not isinstance(n, dict):
            continue
        if n.get("op") == "mat":
            out.add(n.get("name"))
        if "arg" in n:
            stack.append(n["arg"])
        if isinstance(n.get("args"), list):
            stack.extend(n["args"])
        if n.get("op") == "block":
            for r in n["rows"]:
                stack.extend(r)
    return out


def structurally_symmetric_sparse(tree: Any, env: Mapping) -> bool:
    """Sound test that the exact value of ``tree`` is symmetric (see expr's rules)."""
    names = set()
    for n in _names(tree):
        M = env.get(n)
        if M is not None and M.shape[0] == M.shape[1] and M.is_symmetric():
            names.add(n)
    return _symm(tree, frozenset(names))


# --------------------------------------------------------------------------
# rigorous definiteness of sparse symmetric matrices
# --------------------------------------------------------------------------


def _fsum_up(x: np.ndarray) -> Fraction:
    """Upper bound of the exact sum of non-negative finite doubles."""
    t = math.fsum(x.tolist())
    return Fraction(t) * (1 + Fraction(1, 2**51)) + _ETAQ


def _max_up(x: np.ndarray) -> Fraction:
    return Fraction(float(np.max(x))) if x.size else Fraction(0)


def _rowsum_up(M: sp.csr_matrix) -> Fraction:
    """Upper bound of max_i sum_j M_ij for a non-negative sparse matrix."""
    if not M.nnz:
        return Fraction(0)
    rs = np.asarray(M.sum(axis=1)).ravel()
    k = _row_nnz_max(M)
    if not np.all(np.isfinite(rs)):
        return Fraction(10**400)
    return Fraction(float(np.max(rs))) * Fraction(_infl(k)) + (k + 2) * _ETAQ


def _sym_lower(V: sp.csr_matrix) -> sp.csr_matrix:
    L = sp.tril(V, format="csr")
    return (L + sp.tril(L, -1).T).tocsr()


def _sym_err(E: sp.csr_matrix) -> sp.csr_matrix:
    L = sp.tril(E, format="csr")
    return (L + sp.tril(L, -1).T).tocsr()


def _simplify_down(q: Fraction, bits: int = 96) -> Fraction:
    if q == 0 or q.denominator.bit_length() <= 2 * bits:
        return q
    e = q.numerator.bit_length() - q.denominator.bit_length()
    k = bits - e
    s = Fraction(2) ** k
    return Fraction(math.floor(q * s)) / s


def _mk(status, cm, method, tolerance, detail, sense, m, estimate=None) -> Decision:
    if status == "unknown":
        cm = None
    if cm is not None:
        cm = Fraction(cm)
        simple = _simplify_down(cm)
        floor = m if status == "proved" and sense in ("<", ">") else Fraction(0)
        if status == "proved" and cm >= floor > simple:
            simple = floor
        cm = simple
    md = None if cm is None else decimal_floor(cm)
    est = None if estimate is None or not math.isfinite(estimate) else float(estimate)
    return Decision(status, cm, md, method, tolerance, detail, sense, Fraction(m), est)


@dataclass
class _Band:
    perm: np.ndarray
    b: int
    ab: np.ndarray  # (b+1, n) lower band storage of H~ (before the shift)


def _band(Hs: sp.csr_matrix) -> _Band:
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    n = Hs.shape[0]
    perm = reverse_cuthill_mckee(Hs, symmetric_mode=True) if n > 1 else np.arange(n)
    Hp = Hs[perm][:, perm].tocoo()
    low = Hp.row >= Hp.col
    r, c, v = Hp.row[low], Hp.col[low], Hp.data[low]
    b = int(np.max(r - c)) if r.size else 0
    ab = np.zeros((b + 1, n))
    ab[r - c, c] = v
    return _Band(np.asarray(perm), b, ab)


def _chol_bound(ab: np.ndarray, s: float):
    """Factor fl(band - sI); returns (lower bound of lambda_min(band) as Fraction, factor)
    or None when the factorization breaks down."""
    bp1, n = ab.shape
    b = bp1 - 1
    A = ab.copy(order="F")
    with np.errstate(all="ignore"):
        d = ab[0] - s
    A[0] = d
    if not np.all(np.isfinite(A)):
        return None
    c, info = lapack.dpbtrf(A, lower=1, overwrite_ab=1)
    if info != 0 or not np.all(np.isfinite(c)):
        return None
    Lab = np.abs(c)
    # column sums of |L|: L[i, j] = c[i - j, j]
    colsum = Lab.sum(axis=0) * _infl(b + 2)
    # r_i = sum_j |L_ij| colsum_j = sum_k |c[k, i-k]| colsum[i-k]
    r = np.zeros(n)
    for k in range(bp1):
        if k == 0:
            r += Lab[0] * colsum
        else:
            r[k:] += Lab[k, : n - k] * colsum[: n - k]
    rmax = Fraction(float(np.max(r))) * Fraction(_infl(2 * b + 4)) if n else Fraction(0)
    kk = b + 4
    gam = Fraction(kk, 2**53) / (1 - Fraction(kk, 2**53))
    amax = Fraction(float(np.max(np.abs(d)))) if n else Fraction(0)
    under = (2 * b + 1) * 4 * (b + 2) * (2 + amax) * _ETAQ
    lower = Fraction(s) - gam * rmax - under - _UQ / (1 - _UQ) * amax
    return lower, c


def _inverse_iteration_band(c: np.ndarray, iters: int = 15) -> float:
    from scipy.linalg import cho_solve_banded

    n = c.shape[1]
    rng = np.random.default_rng(12345)
    x = rng.standard_normal(n)
    x /= np.linalg.norm(x)
    rq = 0.0
    old = 0.0
    for _ in range(iters):
        z = cho_solve_banded((c, True), x, check_finite=False)
        rq = float(x @ z)
        nz = float(np.linalg.norm(z))
        if not (math.isfinite(nz) and nz > 0 and rq > 0):
            return 0.0
        x = z / nz
        if abs(rq - old) <= 1e-4 * rq:
            break
        old = rq
    return 1.0 / rq if rq > 0 else 0.0


def _inverse_vector_band(c: np.ndarray, iters: int = 30):
    from scipy.linalg import cho_solve_banded

    n = c.shape[1]
    x = np.random.default_rng(7).standard_normal(n)
    for _ in range(iters):
        z = cho_solve_banded((c, True), x, check_finite=False)
        nz = float(np.linalg.norm(z))
        if not (math.isfinite(nz) and nz > 0):
            return None
        x = z / nz
    return x


def _refute(Hs: sp.csr_matrix, Es: sp.csr_matrix, m: Fraction, v: np.ndarray | None = None):
    """Rigorous refutation of lambda_min(H) >= m: a diagonal entry, or a trial vector
    (inverse-iteration vector from a banded factor, else Lanczos)."""
    dg = Hs.diagonal()
    de = Es.diagonal()
    bad = np.flatnonzero(dg + de * (1 + 2.0**-40) < float(m) * (1 - 2.0**-40) - 1e-300)
    for i in bad[:5].tolist():
        if Fraction(float(dg[i])) + Fraction(float(de[i])) < m:
            return Fraction(float(dg[i])) + Fraction(float(de[i])), f"diagonal entry {i}"
    n = Hs.shape[0]
    if v is None:
        if n < 3:
            return None
        try:
            from scipy.sparse.linalg import eigsh

            _, vecs = eigsh(Hs, k=1, which="SA", tol=1e-8, maxiter=max(300, n // 10))
        except Exception:  # noqa: BLE001 - ARPACK failures mean "no refutation"
            return None
        v = vecs[:, 0]
    if not np.all(np.isfinite(v)) or not np.any(v):
        return None
    v = v / np.max(np.abs(v))
    Hv = Hs @ v
    val = float(v @ Hv)
    # |fl(v^T H v) - v^T H v| <= gamma_{k+n} |v|^T |H| |v| (k = max row length)
    # v^T G v with G = H - m I:  |fl(v^T H~ v) - v^T H~ v| <= gamma_k |v|^T |H~| |v|
    # (k = longest row + n for the final dot product), |v^T (H - H~) v| <= |v|^T E |v|
    k = _row_nnz_max(Hs) + n
    av = np.abs(v)
    mag = float(av @ (abs(Hs) @ av))
    err = (Fraction(float(av @ (Es @ av))) + 2 * Fraction(_ex.gamma(k)) * Fraction(mag)) \
        * Fraction(_infl(2 * k)) + (k + 4) * n * _ETAQ
    vv = Fraction(math.fsum((v * v).tolist()))  # correctly rounded
    vv_lo = vv * (1 - Fraction(n + 2, 2**52))
    vv_hi = vv * (1 + Fraction(n + 2, 2**52))
    quot_hi = Fraction(val) + err  # >= v^T H v
    rhs = m * vv_lo if m >= 0 else m * vv_hi  # <= m v^T v
    if vv_lo > 0 and quot_hi < rhs:
        return quot_hi / vv_lo if quot_hi >= 0 else quot_hi / vv_hi, "trial vector"
    return None


def decide_sparse(V: sp.spmatrix, E: sp.spmatrix, sense: str, margin=0, *,
                  symmetric: bool, improve_margin: bool = True,
                  max_band_flops: float = MAX_BAND_FLOPS) -> Decision:
    """Decide a definiteness claim about a large sparse symmetric matrix rigorously.

    Parameters
    ----------
    V, E : scipy sparse
        Float value and entrywise bound ``|V - F| <= E`` (``F`` the exact matrix).
    sense : {"<", ">", "<=", ">="}
    margin : Fraction, int or str
    symmetric : bool
        True when the exact ``F`` is known to be symmetric (structure).
    improve_margin : bool
        Spend one more factorization on a margin close to ``lambda_min``.

    Returns
    -------
    Decision
        Methods ``"sparse-band-cholesky"``, ``"sparse-refute"``.
    """
    m = Fraction(parse_number(margin) if isinstance(margin, str) else margin)
    strict = sense in ("<", ">")
    if sense not in ("<", ">", "<=", ">="):
        raise CertificateFormatError(f"unknown sense {sense!r}")
    if (strict and m <= 0) or (not strict and m != 0):
        raise CertificateFormatError(f"sense {sense!r} with margin {m} is not a valid claim")
    V = sp.csr_matrix(V, dtype=np.float64)
    E = sp.csr_matrix(E, dtype=np.float64)
    n = V.shape[0]
    if V.shape[0] != V.shape[1] or n == 0:
        raise CertificateFormatError(f"definiteness claim on a {V.shape} matrix")
    if not symmetric:
        return _mk("unknown", None, "sparse", "", "symmetry of F does not follow from its "
                   "structure; a float matrix cannot be proved symmetric", sense, m)
    ok, why = fp_environment_ok()
    if not ok:
        return _mk("unknown", None, "sparse", "", f"floating-point environment: {why}", sense, m)
    H = -V if sense in ("<", "<=") else V
    Hs = _sym_lower(H.tocsr())
    Es = _sym_err(E)
    if Es.nnz and not np.all(np.isfinite(Es.data)) or not np.all(np.isfinite(Hs.data)):
        return _mk("unknown", None, "sparse", "", "non-finite value or error bound", sense, m)
    bnorm = _rowsum_up(Es)
    t0 = time.perf_counter()
    band = _band(Hs)
    b = band.b
    if n * (b + 1) ** 2 > max_band_flops or (b > n // 3 and n <= DENSE_FALLBACK):
        if n <= DENSE_FALLBACK:
            from lmicoop.verification import definiteness

            d = definiteness.decide((V.toarray(), E.toarray()), sense, m, mode="fast",
                                    symmetric=True, improve_margin=improve_margin)
            return Decision(d.status, d.certified_margin, d.margin_decimal,
                            "dense-fallback:" + d.method, d.tolerance,
                            d.detail + f" (bandwidth {b} after RCM: dense Rump test)", d.sense,
                            d.claimed_margin, d.estimate)
        return _mk("unknown", None, "sparse-band-cholesky", "",
                   f"bandwidth {b} after RCM ordering makes the banded factorization too costly "
                   f"(n b^2 = {n * (b + 1) ** 2:.3g} > {max_band_flops:.3g})", sense, m)
    dmax = float(np.max(np.abs(band.ab[0]))) if n else 0.0
    kk = b + 4
    need = (float(_ex.gamma(kk)) * (b + 1) * 4 * max(dmax, 1e-300) + float(bnorm)
            + 2 * U * dmax + 1e-300)
    best = None
    note = ""
    est = math.nan
    s0 = float(m) + 4 * need
    res = _chol_bound(band.ab, s0)
    if res is not None:
        lower, c = res
        best = lower - bnorm
        note = f"shift {s0:.3g}"
        if improve_margin:
            mu = _inverse_iteration_band(c)
            est = s0 + mu
            for frac in (0.9, 0.6):
                s1 = s0 + frac * mu
                if not s1 > s0:
                    break
                r1 = _chol_bound(band.ab, s1)
                if r1 is not None and r1[0] - bnorm > best:
                    best = r1[0] - bnorm
                    note = f"shift {s1:.6g}"
                    break
    dt = time.perf_counter() - t0
    detail_sz = f"n = {n}, bandwidth {b} (RCM), {dt:.2f} s"
    if best is not None and best >= m and (strict or best >= 0):
        kind = "negative" if sense in ("<", "<=") else "positive"
        return _mk("proved", best, "sparse-band-cholesky",
                   f"any symmetric perturbation of F with spectral norm < {decimal_floor(best)} "
                   f"keeps F {kind} definite",
                   f"banded Cholesky of H - sI succeeded ({note}); {detail_sz}; "
                   f"||E|| <= {float(bnorm):.3g}", sense, m, est)
    # not proved: a certified lower bound from a lower shift, then refute with the
    # inverse-iteration vector of that factor (in the RCM order; mapped back)
    lb = None
    vec = None
    scale = max(dmax, 1.0)
    for c in (float(m) - 1e-8 * scale, -1e-8 * scale, -1e-4 * scale, -scale, -1e4 * scale):
        r = _chol_bound(band.ab, c)
        if r is not None:
            lb = r[0] - bnorm
            vp = _inverse_vector_band(r[1])
            if vp is not None:
                vec = np.empty_like(vp)
                vec[band.perm] = vp
            break
    ref = _refute(Hs, Es, m, vec)
    if ref is None and vec is None and n <= 50_000:
        ref = _refute(Hs, Es, m, None)
    if ref is not None:
        val, how = ref
        return _mk("refuted", val, "sparse-refute", "", f"{how} shows lambda_min(H) < {m} "
                   f"({detail_sz})", sense, m)
    if not strict and lb is not None and lb > -Fraction(1, 10**6) * max(int(dmax), 1):
        t = -lb
        return _mk("within_tolerance", lb, "sparse-band-cholesky",
                   f"H + {decimal_floor(t) if t > 0 else '0'} I is positive semidefinite",
                   f"semidefinite claim proved only up to a tolerance; {detail_sz}", sense, m)
    return _mk("unknown", None, "sparse-band-cholesky", "",
               f"neither proved nor refuted (best certified bound "
               f"{'none' if lb is None else decimal_floor(lb)}); {detail_sz}", sense, m)


def decide_norm_sparse(V: sp.spmatrix, E: sp.spmatrix, bound) -> Decision:
    """Decide ``||F||_F <= bound`` for a sparse ``F`` with ``|V - F| <= E``."""
    bq = Fraction(parse_number(bound) if isinstance(bound, str) else bound)
    V = sp.csr_matrix(V)
    E = sp.csr_matrix(E)
    if bq < 0:
        raise CertificateFormatError("a norm bound must be >= 0")
    if not V.nnz and not E.nnz:
        return _mk("proved", bq, "sparse-norm", f"||F||_F = 0 <= {bq}", "F is exactly zero",
                   "norm<=", bq)
    hi = (abs(V) + E).tocsr()
    sq = hi.multiply(hi).data
    if not np.all(np.isfinite(sq)):
        return _mk("unknown", None, "sparse-norm", "", "non-finite entries", "norm<=", bq)
    up = _fsum_up(sq) * Fraction(_infl(4))
    if up <= bq * bq:
        slack = bq - _sqrt_up(up)
        return _mk("proved", max(slack, Fraction(0)), "sparse-norm",
                   f"||F||_F <= {decimal_floor(_sqrt_up(up))}", "norm bound proved",
                   "norm<=", bq)
    lo = (abs(V) - E).tocsr()
    lo.data = np.maximum(lo.data, 0.0)
    sq = lo.multiply(lo).data
    low = Fraction(math.fsum(sq.tolist())) * (1 - Fraction(len(sq) + 4, 2**52)) \
        if sq.size else Fraction(0)
    if low > bq * bq:
        return _mk("refuted", bq - _sqrt_up(low), "sparse-norm", "",
                   "||F||_F exceeds the bound", "norm<=", bq)
    return _mk("unknown", None, "sparse-norm", "", "norm bound neither proved nor refuted",
               "norm<=", bq)


def _sqrt_up(q: Fraction) -> Fraction:
    if q <= 0:
        return Fraction(0)
    num = math.isqrt(q.numerator * q.denominator * 4**60) + 1
    return Fraction(num, q.denominator * 2**60)


# --------------------------------------------------------------------------
# constraint decisions
# --------------------------------------------------------------------------

_SMALL = 400


def _standard_tree(node) -> bool:
    stack = [node]
    while stack:
        n = stack.pop()
        if not isinstance(n, dict):
            return False
        if n.get("op") in EXTRA_OPS:
            return False
        if "arg" in n:
            stack.append(n["arg"])
        if isinstance(n.get("args"), list):
            stack.extend(n["args"])
        if n.get("op") == "block" and isinstance(n.get("rows"), list):
            for r in n["rows"]:
                stack.extend(r)
    return True


def decide_constraint_sparse(con, env: Mapping, mode: str = "auto", *,
                             exact_auto_limit: int = 300) -> tuple[Decision, str]:
    """Decide one constraint (a :class:`~lmicoop.claims.Constraint`) over an environment of
    dense :class:`ExactMatrix` and sparse :class:`SparseExact` leaves.

    Small results go to :func:`lmicoop.verification.definiteness.decide` (exact or fast),
    large ones to :func:`decide_sparse`.  Returns ``(decision, mode_used)``.
    """
    from lmicoop.verification import definiteness

    if mode not in ("auto", "exact", "fast"):
        raise InputValueError(f"unknown mode {mode!r}")
    ctx = f"constraint '{con.name}'"
    margin = parse_number(con.margin)
    iv = _int_vectors(env)
    rows, cols = infer_shape_sparse(con.expr, _shapes(env), context=ctx, int_vectors=iv)
    use = mode if mode != "auto" else ("exact" if rows <= exact_auto_limit else "fast")
    all_dense = all(isinstance(env[n], ExactMatrix) for n in _names(con.expr) if n in env)
    small = rows <= _SMALL and cols <= _SMALL
    if con.sense == "norm<=":
        if small and all_dense and _standard_tree(con.expr):
            sub = {k: v for k, v in env.items() if isinstance(v, ExactMatrix)}
            return definiteness.decide_norm_constraint(con.expr, sub, margin, mode=use,
                                                       context=ctx), use
        if use == "exact":
            try:
                X = eval_exact_sparse(con.expr, env, context=ctx)
            except _ExactTooBig as exc:
                return _too_big(con, margin, exc), use
            if small:
                return definiteness.decide_norm_bound(X.to_exact_matrix(), margin,
                                                      mode="exact"), use
            V, E = X.to_float_pair()
        else:
            V, E = eval_float_sparse(con.expr, env, context=ctx)
        return decide_norm_sparse(V, E, margin), use
    symmetric = rows == cols == 1 or structurally_symmetric_sparse(con.expr, env)
    if small and all_dense and _standard_tree(con.expr):
        sub = {k: v for k, v in env.items() if isinstance(v, ExactMatrix)}
        if use == "exact":
            F = _ex.eval_exact(con.expr, sub, context=ctx)
            return definiteness.decide(F, con.sense, margin, mode="exact"), use
        V, E = _ex.eval_float(con.expr, sub, context=ctx)
        return definiteness.decide((V, E), con.sense, margin, mode="fast",
                                   symmetric=symmetric), use
    if use == "exact":
        try:
            X = eval_exact_sparse(con.expr, env, context=ctx)
        except _ExactTooBig as exc:
            return _too_big(con, margin, exc), use
        if small:
            return definiteness.decide(X.to_exact_matrix(), con.sense, margin,
                                       mode="exact"), use
        V, E = X.to_float_pair()
        d = decide_sparse(V, E, con.sense, margin, symmetric=symmetric)
        return Decision(d.status, d.certified_margin, d.margin_decimal,
                        "exact-eval+" + d.method, d.tolerance, d.detail, d.sense,
                        d.claimed_margin, d.estimate), use
    V, E = eval_float_sparse(con.expr, env, context=ctx)
    if small:
        return definiteness.decide((V.toarray(), E.toarray()), con.sense, margin, mode="fast",
                                   symmetric=symmetric), use
    return decide_sparse(V, E, con.sense, margin, symmetric=symmetric), use


def _too_big(con, margin, exc) -> Decision:
    return _mk("unknown", None, "exact-sparse", "",
               f"exact sparse evaluation stopped: an intermediate result has more than "
               f"{EXACT_SPARSE_LIMIT} entries ({exc.args[0]}); use mode 'fast'",
               con.sense, margin)


def maybe_decide(con, env: Mapping, margin, use: str, rows: int):
    """Hook for :func:`lmicoop.verify._decide_constraint` (standard certificates).

    Returns ``Decision`` for large (``rows >= SPARSE_MIN_ROWS``) definiteness
    constraints in fast mode whose value is sparse (density < 5 %) and whose ordered
    bandwidth is small enough; ``None`` means "use the dense path".
    """
    if use != "fast" or rows < SPARSE_MIN_ROWS or con.sense == "norm<=":
        return None
    try:
        V, E = eval_float_sparse(con.expr, env, context=f"constraint '{con.name}'")
    except (CertificateFormatError, MemoryError, ValueError):
        return None
    if V.nnz > 0.05 * rows * rows:
        return None
    symmetric = structurally_symmetric_sparse(con.expr, env)
    d = decide_sparse(V, E, con.sense, margin, symmetric=symmetric)
    if d.status == "unknown":
        return None
    return d
