"""Constraint expressions of lmicoop certificates (JSON trees, never ``eval``).

A constraint is a small JSON expression tree over named matrices.  Every node
is an object with key ``"op"``:

===========  ==========================================  ====================
op           other keys                                  meaning
===========  ==========================================  ====================
``mat``      ``name`` (str)                              named matrix
``eye``      ``n`` (int >= 0)                            identity
``zeros``    ``rows``, ``cols`` (int >= 0)               zero matrix
``add``      ``args`` (>= 1 nodes, equal shapes)         sum
``sub``      ``args`` (exactly 2 nodes)                  difference
``neg``      ``arg``                                     negation
``matmul``   ``args`` (>= 2 nodes)                       chained product
``scale``    ``factor`` (number string), ``arg``         scalar multiple
``T``        ``arg``                                     transpose
``sym``      ``arg`` (square)                            ``x + x^T``
``kron``     ``args`` (exactly 2 nodes)                  Kronecker product
``blkdiag``  ``args`` (>= 1 nodes)                       block diagonal
``block``    ``rows`` (grid of nodes)                    block matrix
===========  ==========================================  ====================

Unknown ops or keys, wrong arity, non-object nodes, depth > 64 and more than
10 000 nodes are rejected with :class:`~lmicoop.errors.CertificateFormatError`
naming the path of the offending node.

Floating-point error model of :func:`eval_float`
------------------------------------------------
IEEE double, round to nearest, gradual underflow (``u = 2**-53``,
``eta = 2**-1074``).  Each node returns a value ``V`` and a bound ``E`` with
``|V - X| <= E`` entrywise, ``X`` the exact value.  The bounds used are

* leaf ``mat``: ``V = fl(X)`` (correct rounding), ``E = u|V|/(1-u) + eta``
  (``E = 0`` when the matrix is known to be exactly a double array);
* ``add`` of k terms: ``E = gamma_{k-1} sum|V_i| + sum E_i``;
* ``sub`` / ``sym``: ``E = u|V|/(1-u) + E_a + E_b``;
* ``scale`` by q (``q_f = fl(q)``, ``dq = |q - q_f|``):
  ``E = u|V|/(1-u) + eta + dq|V_a| + (|q_f| + dq) E_a``;
* ``matmul`` with inner dimension n (from the dot-product bound
  ``|fl(x.y) - x.y| <= gamma_n |x|.|y|`` plus ``n eta`` for underflow and
  ``|AB - A_f B_f| <= E_A |B_f| + |A_f| E_B + E_A E_B``):
  ``E = gamma_n |V_a||V_b| + E_a (|V_b| + E_b) + |V_a| E_b + 3(n+1) eta``;
* ``kron``: ``E = u|V|/(1-u) + eta + E_a (x) |V_b| + (|V_a| + E_a) (x) E_b``;
* ``neg``, ``T``, ``eye``, ``zeros``, ``blkdiag``, ``block``: exact.

with ``gamma_k = k u / (1 - k u)``.  The bound formulas are themselves
evaluated in floating point on non-negative numbers; every computed bound
with at most k roundings on its critical path is multiplied by
``1 + 2(k+2)u`` (rounded up) and increased by ``(k+2) eta``, which dominates
the worst-case relative loss ``(1-u)^{-k} <= 1 + gamma_k`` and the absolute
loss by underflow.  Any non-finite value or bound becomes ``E = inf``.  The
bound is pessimistic (worst case, absolute values throughout) but never
smaller than the true error, provided the floating-point environment is
IEEE round-to-nearest without flush-to-zero (see
:func:`lmicoop.verification.decision.fp_environment_ok`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from fractions import Fraction
from typing import Any

from lmicoop.errors import CertificateFormatError, DimensionError, InputValueError
from lmicoop.verification import exact_matrix as _xm
from lmicoop.verification import numbers as _nb

from .exact_matrix import ExactMatrix
from .numbers import format_fraction, parse_number

__all__ = [
    "MAX_DEPTH", "MAX_NODES", "MAX_RESULT_DIM", "MAX_RESULT_ENTRIES", "OPS", "SPECIAL_OPS",
    "infer_shape", "delay_char", "segment", "delay_sweep", "delay_interval",
    "eval_exact", "matrix_names", "map_matrices", "mat", "eye", "zeros", "add", "sub", "neg",
    "matmul", "scale", "T", "sym", "kron", "blkdiag", "block", "expm", "contains_expm",
    "UNIT_ROUNDOFF", "ETA",
]


MAX_DEPTH = 64


MAX_NODES = 10_000


MAX_RESULT_DIM = 20_000


"""Largest number of rows / columns of any intermediate result."""


MAX_RESULT_ENTRIES = 16_000_000


"""Largest number of entries of any intermediate result."""


UNIT_ROUNDOFF = 2.0**-53


ETA = math.ldexp(1.0, -1074)


OPS: dict[str, frozenset[str]] = {
    "mat": frozenset({"op", "name"}),
    "eye": frozenset({"op", "n"}),
    "zeros": frozenset({"op", "rows", "cols"}),
    "add": frozenset({"op", "args"}),
    "sub": frozenset({"op", "args"}),
    "neg": frozenset({"op", "arg"}),
    "matmul": frozenset({"op", "args"}),
    "scale": frozenset({"op", "factor", "arg"}),
    "T": frozenset({"op", "arg"}),
    "sym": frozenset({"op", "arg"}),
    "kron": frozenset({"op", "args"}),
    "blkdiag": frozenset({"op", "args"}),
    "block": frozenset({"op", "rows"}),
    # graph ops (added for CORP certificates): a sub-matrix by index lists, and the
    # Laplacian diag(row sums) - X of a square (adjacency) matrix
    "select": frozenset({"op", "arg", "rows", "cols"}),
    "laplacian": frozenset({"op", "arg"}),
    # [switching, ch. 4] matrix exponential expm(t * arg) of a square argument, t a number
    # string.  It has no exact rational value: eval_float encloses it rigorously (python-flint
    # arb_mat.exp), eval_ball returns an exact center and a rigorous radius, eval_exact refuses.
    "expm": frozenset({"op", "arg", "t"}),
    # [two-sided, issue 15] top-level ops of the special senses (only at the root of a tree):
    # the characteristic matrix sI - A0 - sum_k A_k exp(-s tau_k) of a delay system with a
    # complex box (sense "root", lmicoop.verification.roots), and the segment A + t D,
    # t in [lo, hi] (senses "segment-hurwitz" / "segment-unstable",
    # lmicoop.verification.segment).  No evaluator computes them; their deciders do.
    "delay_char": frozenset({"op", "A", "tau", "box"}),
    "segment": frozenset({"op", "A", "D", "lo", "hi"}),
    # [issue 13] the characteristic matrix on the imaginary axis over a cover of
    # [0, wmax] x [0, h] (sense "no-crossing", lmicoop.verification.frequency_sweep)
    "delay_sweep": frozenset({"op", "A", "ratios", "h", "wmax", "boxes"}),
    # [interval, issue 14] every characteristic root right of Re s = -alpha absent for every
    # constant h in [lo, hi] (sense "interval-stable", lmicoop.verification.delay_interval)
    "delay_interval": frozenset({"op", "A", "r", "lo", "hi", "h0", "omega", "tree"}),
}

#: the special top-level ops and the sense each one belongs to
SPECIAL_OPS = {"delay_char": ("root",), "segment": ("segment-hurwitz", "segment-unstable"),
               "delay_sweep": ("no-crossing",), "delay_interval": ("interval-stable",)}


MAX_EXPM_DIM = 400


_ARITY = {
    "add": (1, None),
    "sub": (2, 2),
    "matmul": (2, None),
    "kron": (2, 2),
    "blkdiag": (1, None),
}


# --------------------------------------------------------------------------
# builders
# --------------------------------------------------------------------------


def mat(name: str) -> dict:
    """Node for the named matrix ``name``."""
    return {"op": "mat", "name": name}


def eye(n: int) -> dict:
    """Node for the ``n x n`` identity."""
    return {"op": "eye", "n": int(n)}


def zeros(rows: int, cols: int) -> dict:
    """Node for the ``rows x cols`` zero matrix."""
    return {"op": "zeros", "rows": int(rows), "cols": int(cols)}


def add(*args: dict) -> dict:
    """Node for the sum of one or more nodes."""
    return {"op": "add", "args": list(args)}


def sub(a: dict, b: dict) -> dict:
    """Node for ``a - b``."""
    return {"op": "sub", "args": [a, b]}


def neg(a: dict) -> dict:
    """Node for ``-a``."""
    return {"op": "neg", "arg": a}


def matmul(*args: dict) -> dict:
    """Node for the chained product of two or more nodes."""
    return {"op": "matmul", "args": list(args)}


def _number_string(q: Fraction | int | float | str) -> str:
    """The exact number string of ``q`` (a number string is validated and kept as is)."""
    if isinstance(q, str):
        parse_number(q)
        return q
    if isinstance(q, float):
        return _nb.format_float(q)
    return format_fraction(q)


def scale(q: Fraction | int | str, a: dict) -> dict:
    """Node for ``q * a``; ``q`` a Fraction, int or number string (kept exact)."""
    return {"op": "scale", "factor": _number_string(q), "arg": a}


def T(a: dict) -> dict:  # noqa: N802 - mathematical notation
    """Node for the transpose of ``a``."""
    return {"op": "T", "arg": a}


def sym(a: dict) -> dict:
    """Node for ``a + a^T``."""
    return {"op": "sym", "arg": a}


def kron(a: dict, b: dict) -> dict:
    """Node for the Kronecker product ``a (x) b``."""
    return {"op": "kron", "args": [a, b]}


def blkdiag(*args: dict) -> dict:
    """Node for the block-diagonal matrix of the given nodes."""
    return {"op": "blkdiag", "args": list(args)}


def block(rows: Sequence[Sequence[dict]]) -> dict:
    """Node for a block matrix given as a grid (list of rows of nodes)."""
    return {"op": "block", "rows": [list(r) for r in rows]}


def expm(a: dict, t: Fraction | int | str = 1) -> dict:
    """[switching] Node for the matrix exponential ``expm(t a)`` (``t`` kept exact)."""
    return {"op": "expm", "arg": a, "t": _number_string(t)}


def delay_char(A: Sequence[dict], tau: Sequence[dict], box: dict) -> dict:
    """[two-sided] ``sI - A[0] - sum_k A[k] exp(-s tau[k-1])`` with a complex box (2x2 tree
    ``[[re_lo, re_hi], [im_lo, im_hi]]``); the root of a ``"root"`` constraint."""
    return {"op": "delay_char", "A": list(A), "tau": list(tau), "box": box}


def delay_sweep(A: Sequence[dict], ratios: dict, h: dict, wmax: dict,
                boxes: Sequence[dict]) -> dict:
    """[issue 13] ``i omega I - A[0] - sum_k A[k] exp(-i omega r_k h)`` over the cover
    ``boxes`` (m_j x 4 trees, rows ``w_lo, w_hi, h_lo, h_hi``) of ``[0, wmax] x [0, h]``
    (``ratios``: 1 x K tree); the root of a ``"no-crossing"`` constraint."""
    return {"op": "delay_sweep", "A": list(A), "ratios": ratios, "h": h, "wmax": wmax,
            "boxes": list(boxes)}


def delay_interval(A: Sequence[dict], r: Sequence[dict], lo: dict, hi: dict, h0: dict,
                   omega: dict, tree: dict) -> dict:
    """[interval] ``x' = A0 x + sum_k A_k x(t - r_k h)`` for ``h in [lo, hi]`` with the
    point ``h0``, the frequency range ``omega`` (1x1 trees) and the subdivision ``tree`` (a
    matrix read row by row); the root of an ``"interval-stable"`` constraint."""
    return {"op": "delay_interval", "A": list(A), "r": list(r), "lo": lo, "hi": hi, "h0": h0,
            "omega": omega, "tree": tree}


def segment(A: dict, D: dict, lo: dict, hi: dict) -> dict:
    """[two-sided] The segment ``A + t D``, ``t in [lo, hi]`` (1x1 trees); the root of a
    ``"segment-hurwitz"`` / ``"segment-unstable"`` constraint."""
    return {"op": "segment", "A": A, "D": D, "lo": lo, "hi": hi}


def contains_expm(tree: Any) -> bool:
    """[switching] True when the (validated) tree has an ``expm`` node."""
    return any(node.get("op") == "expm" for node in _nodes(tree))


# --------------------------------------------------------------------------
# validation / shape inference
# --------------------------------------------------------------------------


class _Counter:
    __slots__ = ("n",)

    def __init__(self) -> None:
        self.n = 0


def _fmt_path(path: str) -> str:
    return path if path else "(root)"


def _fail(ctx: str, path: str, msg: str) -> CertificateFormatError:
    return CertificateFormatError(f"{ctx}: node {_fmt_path(path)}: {msg}")


def _check_number_field(node: dict, key: str, ctx: str, path: str) -> None:
    """``node[key]`` must be a valid number string (``scale``'s factor, ``expm``'s t)."""
    if not isinstance(node[key], str):
        raise _fail(ctx, path, f"'{key}' must be a number string")
    try:
        parse_number(node[key])
    except CertificateFormatError as exc:
        raise _fail(ctx, path, f"{key}: {exc}") from None


def _join(path: str, part: str) -> str:
    if part.startswith("["):
        return path + part
    return f"{path}.{part}" if path else part


def _check_size(ctx: str, path: str, r: int, c: int) -> tuple[int, int]:
    if r > MAX_RESULT_DIM or c > MAX_RESULT_DIM or r * c > MAX_RESULT_ENTRIES:
        raise _fail(ctx, path, f"result shape ({r}, {c}) exceeds the size limits")
    return r, c


def _get_int(node: dict, key: str, ctx: str, path: str) -> int:
    v = node[key]
    if type(v) is not int:
        raise _fail(ctx, path, f"'{key}' must be an integer, got {type(v).__name__}")
    if v < 0 or v > MAX_RESULT_DIM:
        raise _fail(ctx, path, f"'{key}' = {v} out of range [0, {MAX_RESULT_DIM}]")
    return v


def _node_list(node: dict, ctx: str, path: str) -> list:
    args = node["args"]
    if not isinstance(args, list):
        raise _fail(ctx, path, "'args' must be a list")
    lo, hi = _ARITY[node["op"]]
    if len(args) < lo or (hi is not None and len(args) > hi):
        want = f"exactly {lo}" if lo == hi else f"at least {lo}"
        raise _fail(ctx, path, f"'{node['op']}' takes {want} args, got {len(args)}")
    return args


def _node_op(node: Any, ops: Mapping[str, frozenset], ctx: str, path: str, depth: int,
             count: int, max_nodes: int) -> str:
    """The op of the ``count``-th node of a tree after the checks every node passes (node
    count, depth, an object with a known op and exactly that op's keys)."""
    if count > max_nodes:
        raise _fail(ctx, path, f"expression has more than {max_nodes} nodes")
    if depth > MAX_DEPTH:
        raise _fail(ctx, path, f"expression deeper than {MAX_DEPTH}")
    if not isinstance(node, dict):
        raise _fail(ctx, path, f"expected an object, got {type(node).__name__}")
    op = node.get("op")
    if not isinstance(op, str) or op not in ops:
        raise _fail(ctx, path, f"unknown op {op!r}"[:120])
    keys = set(node.keys())
    if keys != ops[op]:
        extra = sorted(map(str, keys - ops[op]))
        missing = sorted(ops[op] - keys)
        msg = []
        if missing:
            msg.append("missing " + ", ".join(repr(k) for k in missing))
        if extra:
            msg.append("unexpected " + ", ".join(repr(k[:40]) for k in extra))
        raise _fail(ctx, path, f"'{op}': " + "; ".join(msg))
    return op


def _shape(
    node: Any,
    shapes: Mapping[str, tuple[int, int]],
    ctx: str,
    path: str,
    depth: int,
    counter: _Counter,
) -> tuple[int, int]:
    counter.n += 1
    op = _node_op(node, OPS, ctx, path, depth, counter.n, MAX_NODES)

    def sub_shape(child: Any, part: str) -> tuple[int, int]:
        return _shape(child, shapes, ctx, _join(path, part), depth + 1, counter)

    if op == "mat":
        name = node["name"]
        if not isinstance(name, str):
            raise _fail(ctx, path, "'name' must be a string")
        if name not in shapes:
            raise _fail(ctx, path, f"unknown matrix {name[:80]!r}")
        r, c = shapes[name]
        return int(r), int(c)
    if op == "eye":
        n = _get_int(node, "n", ctx, path)
        return n, n
    if op == "zeros":
        return _get_int(node, "rows", ctx, path), _get_int(node, "cols", ctx, path)
    if op == "select":
        r, c = sub_shape(node["arg"], "arg")
        for key, lim in (("rows", r), ("cols", c)):
            idx = node[key]
            if (not isinstance(idx, list) or not idx or len(idx) > lim
                    or not all(isinstance(k, int) and not isinstance(k, bool) and 0 <= k < lim
                               for k in idx)):
                raise _fail(ctx, path, f"'select': {key} must be a non-empty list of indices "
                                       f"in 0..{lim - 1}")
        return len(node["rows"]), len(node["cols"])
    if op == "laplacian":
        r, c = sub_shape(node["arg"], "arg")
        if r != c:
            raise _fail(ctx, path, f"'laplacian' needs a square argument, got ({r}, {c})")
        return r, c
    if op in SPECIAL_OPS:  # [two-sided]
        return _special_shape(node, op, sub_shape, ctx, path)
    if op == "expm":  # [switching]
        r, c = sub_shape(node["arg"], "arg")
        if r != c:
            raise _fail(ctx, path, f"'expm' needs a square argument, got ({r}, {c})")
        if r > MAX_EXPM_DIM:
            raise _fail(ctx, path, f"'expm' argument of order {r} exceeds {MAX_EXPM_DIM}")
        _check_number_field(node, "t", ctx, path)
        return r, c
    if op in ("neg", "T", "sym"):
        r, c = sub_shape(node["arg"], "arg")
        if op == "T":
            return c, r
        if op == "sym" and r != c:
            raise _fail(ctx, path, f"'sym' needs a square argument, got ({r}, {c})")
        return r, c
    if op == "scale":
        _check_number_field(node, "factor", ctx, path)
        return sub_shape(node["arg"], "arg")
    if op in ("add", "sub"):
        args = _node_list(node, ctx, path)
        shs = [sub_shape(a, f"args[{i}]") for i, a in enumerate(args)]
        for i, s in enumerate(shs):
            if s != shs[0]:
                raise _fail(ctx, path, f"'{op}': args[{i}] has shape {s}, args[0] has {shs[0]}")
        return shs[0]
    if op == "matmul":
        args = _node_list(node, ctx, path)
        shs = [sub_shape(a, f"args[{i}]") for i, a in enumerate(args)]
        r, c = shs[0]
        for i in range(1, len(shs)):
            if shs[i][0] != c:
                raise _fail(
                    ctx,
                    path,
                    f"'matmul': inner dimensions disagree at args[{i}]: ({r}, {c}) x {shs[i]}",
                )
            r, c = _check_size(ctx, path, r, shs[i][1])
        return r, c
    if op == "kron":
        args = _node_list(node, ctx, path)
        (r1, c1), (r2, c2) = (sub_shape(a, f"args[{i}]") for i, a in enumerate(args))
        return _check_size(ctx, path, r1 * r2, c1 * c2)
    if op == "blkdiag":
        args = _node_list(node, ctx, path)
        shs = [sub_shape(a, f"args[{i}]") for i, a in enumerate(args)]
        return _check_size(ctx, path, sum(s[0] for s in shs), sum(s[1] for s in shs))
    # block
    rows = node["rows"]
    if not isinstance(rows, list) or not rows:
        raise _fail(ctx, path, "'rows' must be a non-empty list of lists")
    ncol = None
    heights: list[int] = []
    widths: list[int] = []
    for i, brow in enumerate(rows):
        if not isinstance(brow, list) or not brow:
            raise _fail(ctx, path, f"rows[{i}] must be a non-empty list")
        if ncol is None:
            ncol = len(brow)
        elif len(brow) != ncol:
            raise _fail(ctx, path, f"rows[{i}] has {len(brow)} blocks, rows[0] has {ncol}")
        h = None
        for j, b in enumerate(brow):
            r, c = sub_shape(b, f"rows[{i}][{j}]")
            if h is None:
                h = r
            elif r != h:
                raise _fail(ctx, path, f"rows[{i}][{j}] has height {r}, rows[{i}][0] has {h}")
            if i == 0:
                widths.append(c)
            elif c != widths[j]:
                raise _fail(
                    ctx, path, f"rows[{i}][{j}] has width {c}, rows[0][{j}] has {widths[j]}"
                )
        heights.append(h)
    return _check_size(ctx, path, sum(heights), sum(widths))


def _special_shape(node: dict, op: str, sub_shape, ctx: str, path: str) -> tuple[int, int]:
    """[two-sided] Shapes of ``delay_char`` / ``segment`` / ``delay_interval`` (allowed only at
    the root)."""
    if path:
        raise _fail(ctx, path, f"'{op}' is only allowed at the root of a constraint")

    def square(child, part):
        r, c = sub_shape(child, part)
        if r != c or r == 0:
            raise _fail(ctx, path, f"'{op}': {part} must be a non-empty square matrix, got "
                                   f"({r}, {c})")
        return r

    def scalar(child, part):
        if sub_shape(child, part) != (1, 1):
            raise _fail(ctx, path, f"'{op}': {part} must be 1x1")

    if op == "delay_sweep":
        A = node["A"]
        if not isinstance(A, list) or len(A) < 2:
            raise _fail(ctx, path, "'delay_sweep': A must list A0, A1, ..., AK (K >= 1)")
        sizes = {square(a, f"A[{i}]") for i, a in enumerate(A)}
        if len(sizes) != 1:
            raise _fail(ctx, path, "'delay_sweep': the matrices A_k differ in size")
        if sub_shape(node["ratios"], "ratios") != (1, len(A) - 1):
            raise _fail(ctx, path, f"'delay_sweep': ratios must be 1x{len(A) - 1}")
        scalar(node["h"], "h")
        scalar(node["wmax"], "wmax")
        if not isinstance(node["boxes"], list) or not node["boxes"]:
            raise _fail(ctx, path, "'delay_sweep': boxes must list m_j x 4 matrices")
        for j, b in enumerate(node["boxes"]):
            rb, cb = sub_shape(b, f"boxes[{j}]")
            if cb != 4 or rb < 1:
                raise _fail(ctx, path, "'delay_sweep': boxes must be m_j x 4 matrices (w_lo, "
                                       "w_hi, h_lo, h_hi)")
        n = sizes.pop()
        return n, n
    if op == "segment":
        n = square(node["A"], "A")
        if square(node["D"], "D") != n:
            raise _fail(ctx, path, "'segment': A and D differ in size")
        scalar(node["lo"], "lo")
        scalar(node["hi"], "hi")
        return n, n

    def delay_mats(key, what, k_min):
        A, t = node["A"], node[key]
        if not isinstance(A, list) or len(A) < k_min + 1 or not isinstance(t, list) \
                or len(t) != len(A) - 1:
            raise _fail(ctx, path, f"'{op}': A must list A0, A1, ..., AK (K >= {k_min}) and "
                                   f"{key} the K {what}")
        sizes = {square(a, f"A[{i}]") for i, a in enumerate(A)}
        if len(sizes) != 1:
            raise _fail(ctx, path, f"'{op}': the matrices A_k differ in size")
        for i, x in enumerate(t):
            scalar(x, f"{key}[{i}]")
        return sizes.pop()

    if op == "delay_interval":
        n = delay_mats("r", "ratios", 1)
        for key in ("lo", "hi", "h0", "omega"):
            scalar(node[key], key)
        rows, cols = sub_shape(node["tree"], "tree")
        if rows == 0 or cols == 0:
            raise _fail(ctx, path, "'delay_interval': tree must be a non-empty matrix")
        return n, n
    # delay_char; K = 0: det(sI - A0), an eigenvalue (matrix-instability)
    n = delay_mats("tau", "delays", 0)
    if sub_shape(node["box"], "box") != (2, 2):
        raise _fail(ctx, path, "'delay_char': box must be 2x2 [[re_lo, re_hi], [im_lo, im_hi]]")
    return n, n


def infer_shape(
    tree: Any, shapes: Mapping[str, tuple[int, int]], *, context: str = "expression"
) -> tuple[int, int]:
    """Validate an expression tree and return the shape of its value.

    Nothing is computed; every structural rule is checked.

    Parameters
    ----------
    tree : object
        Parsed JSON expression.
    shapes : mapping of str to (int, int)
        Shapes of the named matrices.
    context : str
        Prefix of error messages, e.g. ``"constraint 'lyap'"``.

    Returns
    -------
    tuple of int
        ``(rows, cols)``.

    Raises
    ------
    CertificateFormatError
        With the path of the offending node, e.g. ``"constraint 'lyap':
        node args[1].arg: unknown matrix 'Q'"``.
    """
    return _shape(tree, shapes, context, "", 0, _Counter())


def _nodes(tree: Any):
    """Every node of a (validated) tree, depth first: arguments, block entries and the
    matrices of the special ops."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if not isinstance(node, dict):
            continue
        yield node
        if "arg" in node:
            stack.append(node["arg"])
        if isinstance(node.get("args"), list):
            stack.extend(node["args"])
        if isinstance(node.get("rows"), list):
            for r in node["rows"]:
                if isinstance(r, list):
                    stack.extend(r)
        if node.get("op") in SPECIAL_OPS:  # [two-sided]
            for key in ("A", "tau", "D", "box", "lo", "hi", "ratios", "h", "wmax", "boxes", "r",
                        "h0", "omega", "tree"):
                v = node.get(key)
                stack.extend(v if isinstance(v, list) else [v])


def matrix_names(tree: Any) -> set[str]:
    """Names of all matrices referenced by a (validated) tree."""
    return {node.get("name") for node in _nodes(tree) if node.get("op") == "mat"}


def map_matrices(tree: Any, fn) -> Any:
    """A copy of ``tree`` with every ``mat`` node ``node`` replaced by ``fn(node)`` (kept, as
    a copy, where ``fn`` returns None): renaming stored matrices, or substituting a tree for
    one."""
    if isinstance(tree, dict):
        if tree.get("op") == "mat":
            out = fn(tree)
            return dict(tree) if out is None else out
        return {k: map_matrices(v, fn) for k, v in tree.items()}
    if isinstance(tree, list):
        return [map_matrices(v, fn) for v in tree]
    return tree


def _shapes_of(env: Mapping[str, ExactMatrix]) -> dict[str, tuple[int, int]]:
    out = {}
    for k, v in env.items():
        if not isinstance(v, ExactMatrix):
            raise InputValueError(f"env[{k!r}] is not an ExactMatrix")
        out[k] = v.shape
    return out


# --------------------------------------------------------------------------
# exact evaluation
# --------------------------------------------------------------------------


def _backend_of(env: Mapping[str, ExactMatrix]) -> str:
    return _nb.get_backend()


def _exact(node: dict, env: Mapping[str, ExactMatrix], backend: str) -> ExactMatrix:
    op = node["op"]
    if op == "mat":
        return env[node["name"]]._with_backend(backend)
    if op == "eye":
        return ExactMatrix.identity(node["n"], backend)
    if op == "zeros":
        return ExactMatrix.zeros(node["rows"], node["cols"], backend)
    if op == "select":
        fr = _exact(node["arg"], env, backend).to_fractions()
        return ExactMatrix.from_rows([[fr[i][j] for j in node["cols"]] for i in node["rows"]],
                                     backend)
    if op == "expm":  # [switching] no exact rational value; see eval_ball
        raise CertificateFormatError("'expm' has no exact rational value; it is evaluated as a "
                                     "rigorous ball (eval_ball / eval_float)")
    if op == "laplacian":
        fr = _exact(node["arg"], env, backend).to_fractions()
        n = len(fr)
        return ExactMatrix.from_rows(
            [[(sum(fr[i], Fraction(0)) - fr[i][i]) if i == j else -fr[i][j] for j in range(n)]
             for i in range(n)], backend)
    if op == "neg":
        return -_exact(node["arg"], env, backend)
    if op == "T":
        return _exact(node["arg"], env, backend).T
    if op == "sym":
        x = _exact(node["arg"], env, backend)
        return x + x.T
    if op == "scale":
        return _exact(node["arg"], env, backend).scale(parse_number(node["factor"]))
    if op == "add":
        vals = [_exact(a, env, backend) for a in node["args"]]
        out = vals[0]
        for v in vals[1:]:
            out = out + v
        return out
    if op == "sub":
        a, b = (_exact(x, env, backend) for x in node["args"])
        return a - b
    if op == "matmul":
        vals = [_exact(a, env, backend) for a in node["args"]]
        out = vals[0]
        for v in vals[1:]:
            out = out @ v
        return out
    if op == "kron":
        a, b = (_exact(x, env, backend) for x in node["args"])
        return a.kron(b)
    if op == "blkdiag":
        return _xm.blkdiag([_exact(a, env, backend) for a in node["args"]])
    return _xm.block([[_exact(b, env, backend) for b in r] for r in node["rows"]])


def eval_exact(
    tree: Any, env: Mapping[str, ExactMatrix], *, context: str = "expression"
) -> ExactMatrix:
    """Evaluate an expression exactly in rational arithmetic.

    Parameters
    ----------
    tree : object
        Expression (validated first with :func:`infer_shape`).
    env : mapping of str to ExactMatrix
        The certificate's matrix table.
    context : str
        Prefix of error messages.

    Returns
    -------
    ExactMatrix
    """
    infer_shape(tree, _shapes_of(env), context=context)
    try:
        return _exact(tree, env, _backend_of(env))
    except DimensionError as exc:  # pragma: no cover - infer_shape catches these
        raise CertificateFormatError(f"{context}: {exc}") from None
