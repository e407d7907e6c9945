"""Exact rational matrices (:class:`ExactMatrix`) and their JSON codec.

:class:`ExactMatrix` is an immutable matrix of rationals on the python-flint backend
(``fmpq_mat``) or pure Python (``Fraction``), chosen by
:func:`~lmicoop.verification.numbers.set_backend`;
:func:`block` / :func:`blkdiag` assemble them; :func:`encode_matrix` writes a matrix as
``{"shape": [r, c], "data": [exact number strings]}`` and :func:`decode_matrix` reads it back
with every limit of :mod:`lmicoop.verification.numbers` enforced.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction
from typing import Any

import numpy as np

from lmicoop.errors import CertificateFormatError, DimensionError, InputValueError

from . import numbers as _nums
from .numbers import (
    _FLINT_AVAILABLE,
    MAX_DIM,
    MAX_ENTRIES,
    _flint,
    _ratio_to_float,
    _to_fraction,
    format_float,
    format_fraction,
    parse_ratio,
)

__all__ = ["ExactMatrix", "block", "blkdiag", "encode_matrix", "decode_matrix"]


# --------------------------------------------------------------------------
# ExactMatrix
# --------------------------------------------------------------------------


class ExactMatrix:
    """Immutable exact rational matrix.

    Do not call the constructor directly; use :meth:`from_rows`,
    :meth:`from_floats`, :meth:`identity`, :meth:`zeros` or
    :func:`decode_matrix`.

    The entries are held either in a ``flint.fmpq_mat`` (backend ``"flint"``)
    or in a tuple of tuples of :class:`~fractions.Fraction` (backend
    ``"python"``).  A matrix made from a float array keeps that array and
    builds its exact form lazily (the doubles *are* the exact values).
    """

    __slots__ = ("_shape", "_backend", "_q", "_py", "_float", "_float_exact")

    def __init__(
        self,
        shape: tuple[int, int],
        backend: str,
        q: Any = None,
        py: tuple[tuple[Fraction, ...], ...] | None = None,
        floats: np.ndarray | None = None,
        float_exact: bool = False,
    ) -> None:
        object.__setattr__(self, "_shape", (int(shape[0]), int(shape[1])))
        object.__setattr__(self, "_backend", backend)
        object.__setattr__(self, "_q", q)
        object.__setattr__(self, "_py", py)
        object.__setattr__(self, "_float", floats)
        object.__setattr__(self, "_float_exact", float_exact)

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError("ExactMatrix is immutable")

    def __delattr__(self, key: str) -> None:
        raise AttributeError("ExactMatrix is immutable")

    # ---- constructors -------------------------------------------------
    @classmethod
    def from_rows(cls, rows: Sequence[Sequence[Any]], backend: str | None = None) -> ExactMatrix:
        """Build from a 2-D sequence of ints / Fractions / floats / number strings.

        Parameters
        ----------
        rows : sequence of sequences
            Row-major entries; all rows of equal length.  Floats are taken
            exactly; strings are parsed with :func:`parse_number`.
        backend : {"flint", "python"}, optional
            Defaults to :func:`get_backend`.

        Returns
        -------
        ExactMatrix
        """
        if isinstance(rows, np.ndarray):
            if rows.ndim != 2:
                raise DimensionError(f"expected a 2-D array, got {rows.ndim}-D")
            rows = rows.tolist()
        r = len(rows)
        c = len(rows[0]) if r else 0
        flat: list[Fraction] = []
        for i, row in enumerate(rows):
            if isinstance(row, (str, bytes)) or not isinstance(row, Sequence):
                raise DimensionError(f"row {i} is not a sequence (1-D input must be reshaped)")
            if len(row) != c:
                raise DimensionError(f"row {i} has {len(row)} entries, expected {c}")
            flat.extend(_to_fraction(x) for x in row)
        return cls._from_flat_fractions(r, c, flat, backend)

    @classmethod
    def _from_flat_fractions(
        cls, r: int, c: int, flat: Sequence[Fraction], backend: str | None = None
    ) -> ExactMatrix:
        b = backend or _nums._BACKEND
        if b == "flint":
            q = _flint.fmpq_mat(r, c, [_flint.fmpq(x.numerator, x.denominator) for x in flat])
            return cls((r, c), "flint", q=q)
        py = tuple(tuple(flat[i * c : (i + 1) * c]) for i in range(r))
        return cls((r, c), "python", py=py)

    @classmethod
    def _from_flat_ratios(
        cls, r: int, c: int, flat: Sequence[tuple[int, int]], backend: str | None = None
    ) -> ExactMatrix:
        b = backend or _nums._BACKEND
        if b == "flint":
            fq = _flint.fmpq
            q = _flint.fmpq_mat(r, c, [fq(p, d) for p, d in flat])
            return cls((r, c), "flint", q=q)
        fr = [Fraction(p, d) for p, d in flat]
        py = tuple(tuple(fr[i * c : (i + 1) * c]) for i in range(r))
        return cls((r, c), "python", py=py)

    @classmethod
    def from_floats(cls, a: Any, backend: str | None = None) -> ExactMatrix:
        """Wrap a 2-D float array; its doubles are the exact entries.

        Parameters
        ----------
        a : array_like
            Finite 2-D float array.
        backend : {"flint", "python"}, optional

        Returns
        -------
        ExactMatrix
            Lazily exact: the rational form is only built when needed.
        """
        arr = np.array(a, dtype=np.float64, copy=True)
        if arr.ndim != 2:
            raise DimensionError(f"expected a 2-D array, got {arr.ndim}-D (reshape 1-D input)")
        if not np.all(np.isfinite(arr)):
            raise InputValueError("matrix has non-finite entries")
        arr.setflags(write=False)
        return cls(arr.shape, backend or _nums._BACKEND, floats=arr, float_exact=True)

    @classmethod
    def identity(cls, n: int, backend: str | None = None) -> ExactMatrix:
        """Identity matrix of order ``n``."""
        b = backend or _nums._BACKEND
        if b == "flint":
            m = _flint.fmpq_mat(n, n)
            for i in range(n):
                m[i, i] = 1
            return cls((n, n), "flint", q=m)
        one, zero = Fraction(1), Fraction(0)
        py = tuple(tuple(one if i == j else zero for j in range(n)) for i in range(n))
        return cls((n, n), "python", py=py)

    @classmethod
    def zeros(cls, r: int, c: int, backend: str | None = None) -> ExactMatrix:
        """Zero matrix of shape ``(r, c)``."""
        b = backend or _nums._BACKEND
        if b == "flint":
            return cls((r, c), "flint", q=_flint.fmpq_mat(r, c))
        zero = Fraction(0)
        return cls((r, c), "python", py=tuple((zero,) * c for _ in range(r)))

    # ---- properties ---------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self._shape

    @property
    def backend(self) -> str:
        """``"flint"`` or ``"python"``."""
        return self._backend

    @property
    def is_float_exact(self) -> bool:
        """True when every entry is known to be exactly a double (``to_float`` is exact)."""
        return self._float_exact

    def _ensure_exact(self) -> None:
        if self._q is not None or self._py is not None:
            return
        r, c = self._shape
        flat = [Fraction(x) for x in self._float.ravel().tolist()]
        if self._backend == "flint":
            q = _flint.fmpq_mat(r, c, [_flint.fmpq(x.numerator, x.denominator) for x in flat])
            object.__setattr__(self, "_q", q)
        else:
            py = tuple(tuple(flat[i * c : (i + 1) * c]) for i in range(r))
            object.__setattr__(self, "_py", py)

    @property
    def flint(self) -> Any:
        """The ``flint.fmpq_mat`` (converting if needed; requires python-flint)."""
        if not _FLINT_AVAILABLE:
            raise InputValueError("python-flint is not installed")
        self._ensure_exact()
        if self._q is not None:
            return self._q
        r, c = self._shape
        return _flint.fmpq_mat(
            r, c, [_flint.fmpq(x.numerator, x.denominator) for row in self._py for x in row]
        )

    def _with_backend(self, backend: str) -> ExactMatrix:
        if backend == self._backend:
            return self
        if self._q is None and self._py is None:
            return ExactMatrix(self._shape, backend, floats=self._float, float_exact=True)
        r, c = self._shape
        return ExactMatrix._from_flat_fractions(r, c, self.flat_fractions(), backend)

    def flat_fractions(self) -> list[Fraction]:
        """Entries in row-major order as Fractions."""
        self._ensure_exact()
        if self._py is not None:
            return [x for row in self._py for x in row]
        return [Fraction(int(x.p), int(x.q)) for x in self._q.entries()]

    def flat_ratios(self) -> list[tuple[int, int]]:
        """Entries in row-major order as ``(p, q)`` int pairs (reduced, ``q > 0``)."""
        self._ensure_exact()
        if self._py is not None:
            return [(x.numerator, x.denominator) for row in self._py for x in row]
        return [(int(x.p), int(x.q)) for x in self._q.entries()]

    def to_fractions(self) -> list[list[Fraction]]:
        """Entries as a list of lists of :class:`~fractions.Fraction`."""
        r, c = self._shape
        flat = self.flat_fractions()
        return [flat[i * c : (i + 1) * c] for i in range(r)]

    def numer_denom(self) -> tuple[list[int], int]:
        """Integer numerators (row-major) over one common positive denominator.

        Returns
        -------
        tuple
            ``(N, d)`` with ``self == N / d`` entrywise.
        """
        self._ensure_exact()
        if self._q is not None:
            n, d = self._q.numer_denom()
            return [int(x) for x in n.entries()], int(d)
        ratios = self.flat_ratios()
        d = 1
        for _, q in ratios:
            if d % q:
                d = d * q // math.gcd(d, q)
        return [p * (d // q) for p, q in ratios], d

    def to_float(self) -> np.ndarray:
        """Entries rounded to nearest double (ties to even), overflow to +-inf.

        Returns
        -------
        numpy.ndarray
            Fresh float64 array of shape :attr:`shape`.
        """
        if self._float is None:
            r, c = self._shape
            ratios = self.flat_ratios()
            vals = [_ratio_to_float(p, q) for p, q in ratios]
            arr = np.array(vals, dtype=np.float64).reshape(r, c)
            arr.setflags(write=False)
            object.__setattr__(self, "_float", arr)
            exact = all(
                math.isfinite(v) and v.as_integer_ratio() == pq
                for v, pq in zip(vals, ratios, strict=True)
            )
            object.__setattr__(self, "_float_exact", exact)
        return np.array(self._float, copy=True)

    def entry(self, i: int, j: int) -> Fraction:
        """Entry ``(i, j)`` as a Fraction."""
        r, c = self._shape
        if not (0 <= i < r and 0 <= j < c):
            raise IndexError(f"entry ({i}, {j}) outside shape {self._shape}")
        if self._q is None and self._py is None:
            return Fraction(float(self._float[i, j]))
        if self._py is not None:
            return self._py[i][j]
        x = self._q[i, j]
        return Fraction(int(x.p), int(x.q))

    # ---- arithmetic ---------------------------------------------------
    def _coerce(self, other: ExactMatrix) -> ExactMatrix:
        if not isinstance(other, ExactMatrix):
            raise InputValueError(f"expected ExactMatrix, got {type(other).__name__}")
        return other._with_backend(self._backend)

    def _flintop(self) -> Any:
        self._ensure_exact()
        return self._q

    def _pyrows(self) -> tuple[tuple[Fraction, ...], ...]:
        self._ensure_exact()
        return self._py

    def __add__(self, other: ExactMatrix) -> ExactMatrix:
        o = self._coerce(other)
        if o.shape != self.shape:
            raise DimensionError(f"add: shapes {self.shape} and {o.shape} differ")
        if self._backend == "flint":
            return ExactMatrix(self._shape, "flint", q=self._flintop() + o._flintop())
        py = tuple(
            tuple(a + b for a, b in zip(ra, rb, strict=True))
            for ra, rb in zip(self._pyrows(), o._pyrows(), strict=True)
        )
        return ExactMatrix(self._shape, "python", py=py)

    def __sub__(self, other: ExactMatrix) -> ExactMatrix:
        o = self._coerce(other)
        if o.shape != self.shape:
            raise DimensionError(f"sub: shapes {self.shape} and {o.shape} differ")
        if self._backend == "flint":
            return ExactMatrix(self._shape, "flint", q=self._flintop() - o._flintop())
        py = tuple(
            tuple(a - b for a, b in zip(ra, rb, strict=True))
            for ra, rb in zip(self._pyrows(), o._pyrows(), strict=True)
        )
        return ExactMatrix(self._shape, "python", py=py)

    def __neg__(self) -> ExactMatrix:
        if self._q is None and self._py is None:
            return ExactMatrix(self._shape, self._backend, floats=-self._float, float_exact=True)
        if self._backend == "flint":
            return ExactMatrix(self._shape, "flint", q=-self._flintop())
        py = tuple(tuple(-a for a in row) for row in self._pyrows())
        return ExactMatrix(self._shape, "python", py=py)

    def __matmul__(self, other: ExactMatrix) -> ExactMatrix:
        o = self._coerce(other)
        r, k = self.shape
        k2, c = o.shape
        if k != k2:
            raise DimensionError(f"matmul: inner dimensions {self.shape} x {o.shape} disagree")
        if self._backend == "flint":
            return ExactMatrix((r, c), "flint", q=self._flintop() * o._flintop())
        a = self._pyrows()
        bt = list(zip(*o._pyrows(), strict=True)) if k else [() for _ in range(c)]
        zero = Fraction(0)
        py = tuple(tuple(sum((x * y for x, y in zip(ra, cb)), zero) for cb in bt) for ra in a)
        return ExactMatrix((r, c), "python", py=py)

    def scale(self, q: Fraction | int | str) -> ExactMatrix:
        """Multiply every entry by the exact scalar ``q``."""
        f = _to_fraction(q)
        if self._backend == "flint":
            return ExactMatrix(
                self._shape, "flint", q=self._flintop() * _flint.fmpq(f.numerator, f.denominator)
            )
        py = tuple(tuple(f * a for a in row) for row in self._pyrows())
        return ExactMatrix(self._shape, "python", py=py)

    def __mul__(self, q: Fraction | int) -> ExactMatrix:
        if isinstance(q, ExactMatrix):
            raise InputValueError("use @ for matrix products")
        return self.scale(q)

    __rmul__ = __mul__

    @property
    def T(self) -> ExactMatrix:  # noqa: N802 - mathematical notation
        """Transpose."""
        r, c = self._shape
        if self._q is None and self._py is None:
            return ExactMatrix((c, r), self._backend, floats=self._float.T, float_exact=True)
        if self._backend == "flint":
            return ExactMatrix((c, r), "flint", q=self._flintop().transpose())
        rows = self._pyrows()
        py = tuple(tuple(rows[i][j] for i in range(r)) for j in range(c))
        return ExactMatrix((c, r), "python", py=py)

    def transpose(self) -> ExactMatrix:
        """Transpose (same as :attr:`T`)."""
        return self.T

    def kron(self, other: ExactMatrix) -> ExactMatrix:
        """Kronecker product ``self (x) other``."""
        o = self._coerce(other)
        r1, c1 = self.shape
        r2, c2 = o.shape
        a = self.flat_fractions()
        b = o.flat_fractions()
        out: list[Fraction] = []
        for i1 in range(r1):
            for i2 in range(r2):
                brow = b[i2 * c2 : (i2 + 1) * c2]
                for j1 in range(c1):
                    x = a[i1 * c1 + j1]
                    out.extend(x * y for y in brow)
        return ExactMatrix._from_flat_fractions(r1 * r2, c1 * c2, out, self._backend)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ExactMatrix):
            return NotImplemented
        if other.shape != self.shape:
            return False
        if self._backend == "flint" and other._backend == "flint":
            return bool(self._flintop() == other._flintop())
        return self.flat_fractions() == other.flat_fractions()

    def __hash__(self) -> int:
        return hash((self._shape, tuple(self.flat_ratios())))

    def is_symmetric(self) -> bool:
        """Exact test ``self == self.T`` (False for non-square matrices)."""
        r, c = self._shape
        if r != c:
            return False
        if self._q is None and self._py is None:
            return bool(np.array_equal(self._float, self._float.T))
        return self == self.T

    def asymmetric_entry(self) -> tuple[int, int] | None:
        """Return one ``(i, j)`` with ``self[i, j] != self[j, i]``, or None if symmetric."""
        r, c = self._shape
        if r != c:
            return (0, 0)
        flat = self.flat_ratios()
        for i in range(r):
            for j in range(i + 1, r):
                if flat[i * r + j] != flat[j * r + i]:
                    return (i, j)
        return None

    def __repr__(self) -> str:
        return f"ExactMatrix(shape={self._shape}, backend={self._backend!r})"


def block(rows: Sequence[Sequence[ExactMatrix]]) -> ExactMatrix:
    """Assemble a block matrix from a rectangular grid of ExactMatrix blocks.

    Parameters
    ----------
    rows : sequence of sequences of ExactMatrix
        Blocks in one grid row must have equal heights; blocks in one grid
        column must have equal widths.

    Returns
    -------
    ExactMatrix
    """
    if not rows or not rows[0]:
        raise DimensionError("block: empty block grid")
    ncol = len(rows[0])
    heights = []
    widths = [b.shape[1] for b in rows[0]]
    for i, brow in enumerate(rows):
        if len(brow) != ncol:
            raise DimensionError(f"block: grid row {i} has {len(brow)} blocks, expected {ncol}")
        h = brow[0].shape[0]
        for j, b in enumerate(brow):
            if b.shape[0] != h:
                raise DimensionError(
                    f"block: block ({i},{j}) has height {b.shape[0]}, expected {h}"
                )
            if b.shape[1] != widths[j]:
                raise DimensionError(
                    f"block: block ({i},{j}) has width {b.shape[1]}, expected {widths[j]}"
                )
        heights.append(h)
    backend = rows[0][0].backend
    R, C = sum(heights), sum(widths)
    out: list[Fraction] = []
    for brow in rows:
        flats = [b._with_backend(backend).flat_fractions() for b in brow]
        for i in range(brow[0].shape[0]):
            for b, fl in zip(brow, flats, strict=True):
                w = b.shape[1]
                out.extend(fl[i * w : (i + 1) * w])
    return ExactMatrix._from_flat_fractions(R, C, out, backend)


def blkdiag(blocks: Sequence[ExactMatrix]) -> ExactMatrix:
    """Block-diagonal matrix of the given blocks."""
    if not blocks:
        raise DimensionError("blkdiag: no blocks")
    backend = blocks[0].backend
    grid = []
    for i, bi in enumerate(blocks):
        row = []
        for j, bj in enumerate(blocks):
            row.append(bi if i == j else ExactMatrix.zeros(bi.shape[0], bj.shape[1], backend))
        grid.append(row)
    return block(grid)


# --------------------------------------------------------------------------
# codec
# --------------------------------------------------------------------------


def encode_matrix(M: Any) -> dict:
    """Encode a matrix as ``{"shape": [r, c], "data": [...]}`` with exact strings.

    Parameters
    ----------
    M : numpy.ndarray, ExactMatrix or 2-D list
        Float arrays are written with :func:`format_float` (exact), integer
        arrays / ints / Fractions with :func:`format_fraction`.  1-D input is
        rejected: reshape it first.

    Returns
    -------
    dict
    """
    if isinstance(M, ExactMatrix):
        r, c = M.shape
        if M._q is None and M._py is None:
            data = [float(x).hex() for x in M._float.ravel().tolist()]
        else:
            data = [format_fraction(x) for x in M.flat_fractions()]
        return {"shape": [r, c], "data": data}
    if isinstance(M, np.ndarray):
        if M.ndim != 2:
            raise DimensionError(f"encode_matrix: expected a 2-D array, got {M.ndim}-D")
        r, c = M.shape
        if np.issubdtype(M.dtype, np.floating):
            flat = M.astype(np.float64).ravel().tolist()
            return {"shape": [r, c], "data": [format_float(x) for x in flat]}
        if np.issubdtype(M.dtype, np.integer) or np.issubdtype(M.dtype, np.bool_):
            return {"shape": [r, c], "data": [str(int(x)) for x in M.ravel().tolist()]}
        if M.dtype == object:
            M = M.tolist()
        else:
            raise InputValueError(f"encode_matrix: unsupported dtype {M.dtype}")
    if not isinstance(M, (list, tuple)):
        raise InputValueError(f"encode_matrix: unsupported type {type(M).__name__}")
    r = len(M)
    if r and not isinstance(M[0], (list, tuple)):
        raise DimensionError("encode_matrix: expected a 2-D list (reshape 1-D input)")
    c = len(M[0]) if r else 0
    data: list[str] = []
    for i, row in enumerate(M):
        if not isinstance(row, (list, tuple)) or len(row) != c:
            raise DimensionError(f"encode_matrix: row {i} is not a list of length {c}")
        for x in row:
            if isinstance(x, (float, np.floating)):
                data.append(format_float(x))
            elif isinstance(x, str):
                parse_ratio(x)
                data.append(x)
            else:
                data.append(format_fraction(x))
    return {"shape": [r, c], "data": data}


def _is_int(x: object) -> bool:
    return type(x) is int


def decode_matrix(d: Any, name: str) -> ExactMatrix:
    """Decode and validate ``{"shape": [r, c], "data": [...]}``.

    Parameters
    ----------
    d : object
        Parsed JSON value.
    name : str
        Matrix name used in error messages.

    Returns
    -------
    ExactMatrix

    Raises
    ------
    CertificateFormatError
        Naming the matrix, e.g. ``"matrix 'P': expected 16 entries for shape
        [4, 4], got 15"``.
    """
    pre = f"matrix {name!r}"
    if not isinstance(d, dict):
        raise CertificateFormatError(f"{pre}: expected an object with keys 'shape' and 'data'")
    keys = set(d.keys())
    if keys != {"shape", "data"}:
        extra = sorted(str(k) for k in keys - {"shape", "data"})
        missing = sorted({"shape", "data"} - keys)
        parts = []
        if missing:
            parts.append("missing " + ", ".join(repr(k) for k in missing))
        if extra:
            parts.append("unexpected " + ", ".join(repr(k) for k in extra))
        raise CertificateFormatError(f"{pre}: " + "; ".join(parts))
    shape = d["shape"]
    if not isinstance(shape, list) or len(shape) != 2 or not all(_is_int(x) for x in shape):
        shown = repr(shape)[:60]
        raise CertificateFormatError(f"{pre}: shape must be a list of two integers, got {shown}")
    r, c = shape
    if r < 0 or c < 0:
        raise CertificateFormatError(f"{pre}: negative shape {shape}")
    if r > MAX_DIM or c > MAX_DIM or r * c > MAX_ENTRIES:
        raise CertificateFormatError(
            f"{pre}: shape {shape} exceeds the limits ({MAX_DIM} rows/cols, {MAX_ENTRIES} entries)"
        )
    data = d["data"]
    if not isinstance(data, list):
        raise CertificateFormatError(f"{pre}: data must be a list of strings")
    if len(data) != r * c:
        raise CertificateFormatError(
            f"{pre}: expected {r * c} entries for shape [{r}, {c}], got {len(data)}"
        )
    ratios: list[tuple[int, int]] = []
    for k, s in enumerate(data):
        try:
            ratios.append(parse_ratio(s))
        except CertificateFormatError as exc:
            row = k // max(c, 1)
            raise CertificateFormatError(f"{pre}: entry {k} (row {row}): {exc}") from None
    return ExactMatrix._from_flat_ratios(r, c, ratios)
