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
:func:`lmicoop.verification.definiteness.fp_environment_ok`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from fractions import Fraction
from typing import Any

import numpy as np

from lmicoop.errors import CertificateFormatError, DimensionError, InputValueError
from lmicoop.verification import numbers as _nb
from lmicoop.verification.numbers import ExactMatrix, format_fraction, parse_number

__all__ = [
    "MAX_DEPTH",
    "MAX_NODES",
    "MAX_RESULT_DIM",
    "MAX_RESULT_ENTRIES",
    "OPS",
    "infer_shape",
    "eval_exact",
    "eval_float",
    "structurally_symmetric",
    "matrix_names",
    "mat",
    "eye",
    "zeros",
    "add",
    "sub",
    "neg",
    "matmul",
    "scale",
    "T",
    "sym",
    "kron",
    "blkdiag",
    "block",
    "expm",
    "contains_expm",
    "eval_ball",
    "UNIT_ROUNDOFF",
    "ETA",
    "float_up",
    "gamma",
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
}
#: [switching] largest order of an expm argument (cost guard of the ball arithmetic)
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


def scale(q: Fraction | int | str, a: dict) -> dict:
    """Node for ``q * a``; ``q`` a Fraction, int or number string (kept exact)."""
    if isinstance(q, str):
        parse_number(q)
        factor = q
    elif isinstance(q, float):
        factor = _nb.format_float(q)
    else:
        factor = format_fraction(q)
    return {"op": "scale", "factor": factor, "arg": a}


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
    if isinstance(t, str):
        parse_number(t)
        ts = t
    elif isinstance(t, float):
        ts = _nb.format_float(t)
    else:
        ts = format_fraction(t)
    return {"op": "expm", "arg": a, "t": ts}


def contains_expm(tree: Any) -> bool:
    """[switching] True when the (validated) tree has an ``expm`` node."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if not isinstance(node, dict):
            continue
        if node.get("op") == "expm":
            return True
        if "arg" in node:
            stack.append(node["arg"])
        if isinstance(node.get("args"), list):
            stack.extend(node["args"])
        if isinstance(node.get("rows"), list) and node.get("op") == "block":
            for r in node["rows"]:
                if isinstance(r, list):
                    stack.extend(r)
    return False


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


def _shape(
    node: Any,
    shapes: Mapping[str, tuple[int, int]],
    ctx: str,
    path: str,
    depth: int,
    counter: _Counter,
) -> tuple[int, int]:
    counter.n += 1
    if counter.n > MAX_NODES:
        raise _fail(ctx, path, f"expression has more than {MAX_NODES} nodes")
    if depth > MAX_DEPTH:
        raise _fail(ctx, path, f"expression deeper than {MAX_DEPTH}")
    if not isinstance(node, dict):
        raise _fail(ctx, path, f"expected an object, got {type(node).__name__}")
    op = node.get("op")
    if not isinstance(op, str) or op not in OPS:
        raise _fail(ctx, path, f"unknown op {op!r}"[:120])
    keys = set(node.keys())
    if keys != OPS[op]:
        extra = sorted(map(str, keys - OPS[op]))
        missing = sorted(OPS[op] - keys)
        msg = []
        if missing:
            msg.append("missing " + ", ".join(repr(k) for k in missing))
        if extra:
            msg.append("unexpected " + ", ".join(repr(k[:40]) for k in extra))
        raise _fail(ctx, path, f"'{op}': " + "; ".join(msg))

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
    if op == "expm":  # [switching]
        r, c = sub_shape(node["arg"], "arg")
        if r != c:
            raise _fail(ctx, path, f"'expm' needs a square argument, got ({r}, {c})")
        if r > MAX_EXPM_DIM:
            raise _fail(ctx, path, f"'expm' argument of order {r} exceeds {MAX_EXPM_DIM}")
        if not isinstance(node["t"], str):
            raise _fail(ctx, path, "'t' must be a number string")
        try:
            parse_number(node["t"])
        except CertificateFormatError as exc:
            raise _fail(ctx, path, f"t: {exc}") from None
        return r, c
    if op in ("neg", "T", "sym"):
        r, c = sub_shape(node["arg"], "arg")
        if op == "T":
            return c, r
        if op == "sym" and r != c:
            raise _fail(ctx, path, f"'sym' needs a square argument, got ({r}, {c})")
        return r, c
    if op == "scale":
        f = node["factor"]
        if not isinstance(f, str):
            raise _fail(ctx, path, "'factor' must be a number string")
        try:
            parse_number(f)
        except CertificateFormatError as exc:
            raise _fail(ctx, path, f"factor: {exc}") from None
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


def matrix_names(tree: Any) -> set[str]:
    """Names of all matrices referenced by a (validated) tree."""
    out: set[str] = set()
    stack = [tree]
    while stack:
        node = stack.pop()
        if not isinstance(node, dict):
            continue
        if node.get("op") == "mat":
            out.add(node.get("name"))
        if "arg" in node:
            stack.append(node["arg"])
        if isinstance(node.get("args"), list):
            stack.extend(node["args"])
        if isinstance(node.get("rows"), list):
            for r in node["rows"]:
                if isinstance(r, list):
                    stack.extend(r)
    return out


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
        return _nb.blkdiag([_exact(a, env, backend) for a in node["args"]])
    return _nb.block([[_exact(b, env, backend) for b in r] for r in node["rows"]])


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


# --------------------------------------------------------------------------
# floating-point evaluation with rigorous error bounds
# --------------------------------------------------------------------------


def float_up(q: Fraction | int | float) -> float:
    """Smallest double ``>= q`` (exact rational comparison)."""
    q = Fraction(q)
    f = _nb.fraction_to_float(q)
    if math.isfinite(f) and Fraction(f) < q:
        f = math.nextafter(f, math.inf)
    return f


def gamma(k: int) -> float:
    """Upper bound (a double) of ``gamma_k = k u / (1 - k u)``, ``u = 2**-53``."""
    if k <= 0:
        return 0.0
    u = Fraction(1, 2**53)
    if k * u >= Fraction(1, 2):
        return math.inf
    return float_up(k * u / (1 - k * u))


_INFL_CACHE: dict[int, float] = {}


def _infl(k: int) -> float:
    f = _INFL_CACHE.get(k)
    if f is None:
        f = float_up(1 + Fraction(2 * (k + 2), 2**53))
        _INFL_CACHE[k] = f
    return f


def _up(x: np.ndarray, k: int) -> np.ndarray:
    """Cover the rounding of a non-negative bound computed with <= k roundings."""
    return x * _infl(k) + (k + 2) * ETA


_U_REL = float_up(Fraction(1, 2**53) / (1 - Fraction(1, 2**53)))


def _clean(V: np.ndarray, E: np.ndarray) -> np.ndarray:
    bad = ~(np.isfinite(V) & np.isfinite(E))
    if bad.any():
        E = np.where(bad, np.inf, E)
    return E


def _mm(
    a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    Va, Ea = a
    Vb, Eb = b
    n = Va.shape[1]
    V = Va @ Vb
    Aa, Ab = np.abs(Va), np.abs(Vb)
    E = gamma(n) * (Aa @ Ab)
    if Ea.any():
        E = E + Ea @ (Ab + Eb)
    if Eb.any():
        E = E + Aa @ Eb
    E = _up(E + 3 * (n + 1) * ETA, n + 8)
    return V, _clean(V, E)


def _float(node: dict, env: Mapping[str, ExactMatrix]) -> tuple[np.ndarray, np.ndarray]:
    op = node["op"]
    if op == "mat":
        M = env[node["name"]]
        V = M.to_float()
        if M.is_float_exact:
            E = np.zeros_like(V)
        else:
            E = _up(np.abs(V) * _U_REL, 2) + ETA
        return V, _clean(V, E)
    if op == "eye":
        V = np.eye(node["n"])
        return V, np.zeros_like(V)
    if op == "zeros":
        V = np.zeros((node["rows"], node["cols"]))
        return V, np.zeros_like(V)
    if op == "select":
        Va, Ea = _float(node["arg"], env)
        ix = np.ix_(node["rows"], node["cols"])
        return np.ascontiguousarray(Va[ix]), np.ascontiguousarray(Ea[ix])
    if op == "expm":  # [switching] rigorous enclosure of expm(t A) for A in [Va +- Ea]
        from lmicoop.verification.rigorous_expm import expm_enclosure

        Va, Ea = _float(node["arg"], env)
        if not (np.all(np.isfinite(Va)) and np.all(np.isfinite(Ea))):
            return Va, np.full_like(Va, np.inf)
        try:
            V, E = expm_enclosure(Va, parse_number(node["t"]), radius=Ea)
        except Exception:  # noqa: BLE001 - overflow etc.: no bound
            return Va, np.full_like(Va, np.inf)
        return V, _clean(V, E)
    if op == "laplacian":
        Va, Ea = _float(node["arg"], env)
        n = Va.shape[0]
        off = Va - np.diag(np.diag(Va))
        Eoff = Ea - np.diag(np.diag(Ea))
        V = np.diag(off.sum(axis=1)) - off
        # row sums of n - 1 terms: |fl(sum) - sum| <= gamma_{n-1} sum |a| (+ input errors)
        dE = _up(gamma(max(n - 1, 1)) * np.abs(off).sum(axis=1) + Eoff.sum(axis=1), n + 4)
        E = Eoff + np.diag(dE)
        return V, _clean(V, E)
    if op == "neg":
        V, E = _float(node["arg"], env)
        return -V, E
    if op == "T":
        V, E = _float(node["arg"], env)
        return np.ascontiguousarray(V.T), np.ascontiguousarray(E.T)
    if op == "sym":
        Va, Ea = _float(node["arg"], env)
        V = Va + Va.T
        E = _up(np.abs(V) * _U_REL + Ea + Ea.T, 6)
        return V, _clean(V, E)
    if op == "scale":
        q = parse_number(node["factor"])
        qf = _nb.fraction_to_float(q)
        Va, Ea = _float(node["arg"], env)
        if not math.isfinite(qf):
            V = Va * qf
            return V, np.full_like(V, np.inf)
        dq = float_up(abs(q - Fraction(qf)))
        V = qf * Va
        E = np.abs(V) * _U_REL + ETA + (abs(qf) + dq) * Ea
        if dq:
            E = E + dq * np.abs(Va)
        return V, _clean(V, _up(E, 8))
    if op == "add":
        parts = [_float(a, env) for a in node["args"]]
        if len(parts) == 1:
            return parts[0]
        k = len(parts)
        V = parts[0][0].copy()
        S = np.abs(parts[0][0])
        Es = parts[0][1].copy()
        for Vi, Ei in parts[1:]:
            V = V + Vi
            S = S + np.abs(Vi)
            Es = Es + Ei
        E = _up(gamma(k - 1) * S + Es, 2 * k + 4)
        return V, _clean(V, E)
    if op == "sub":
        (Va, Ea), (Vb, Eb) = (_float(a, env) for a in node["args"])
        V = Va - Vb
        E = _up(np.abs(V) * _U_REL + Ea + Eb, 6)
        return V, _clean(V, E)
    if op == "matmul":
        parts = [_float(a, env) for a in node["args"]]
        acc = parts[0]
        for p in parts[1:]:
            acc = _mm(acc, p)
        return acc
    if op == "kron":
        (Va, Ea), (Vb, Eb) = (_float(a, env) for a in node["args"])
        V = np.kron(Va, Vb)
        E = np.abs(V) * _U_REL + ETA
        if Ea.any():
            E = E + np.kron(Ea, np.abs(Vb))
        if Eb.any():
            E = E + np.kron(np.abs(Va) + Ea, Eb)
        return V, _clean(V, _up(E, 8))
    if op == "blkdiag":
        parts = [_float(a, env) for a in node["args"]]
        return _assemble(
            [[p if i == j else None for j, p in enumerate(parts)] for i, _ in enumerate(parts)],
            parts,
        )
    grid = [[_float(b, env) for b in r] for r in node["rows"]]
    return _assemble(grid, None)


def _assemble(
    grid: list[list[tuple[np.ndarray, np.ndarray] | None]],
    diag: list[tuple[np.ndarray, np.ndarray]] | None,
) -> tuple[np.ndarray, np.ndarray]:
    if diag is not None:
        heights = [p[0].shape[0] for p in diag]
        widths = [p[0].shape[1] for p in diag]
    else:
        heights = [r[0][0].shape[0] for r in grid]
        widths = [p[0].shape[1] for p in grid[0]]
    V = np.zeros((sum(heights), sum(widths)))
    E = np.zeros_like(V)
    r0 = 0
    for i, row in enumerate(grid):
        c0 = 0
        for j, p in enumerate(row):
            if p is not None:
                V[r0 : r0 + heights[i], c0 : c0 + widths[j]] = p[0]
                E[r0 : r0 + heights[i], c0 : c0 + widths[j]] = p[1]
            c0 += widths[j]
        r0 += heights[i]
    return V, E


def eval_float(
    tree: Any, env: Mapping[str, ExactMatrix], *, context: str = "expression"
) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate in floating point with a rigorous entrywise error bound.

    Parameters
    ----------
    tree : object
        Expression (validated first with :func:`infer_shape`).
    env : mapping of str to ExactMatrix
    context : str
        Prefix of error messages.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``(V, E)`` with ``|V - X| <= E`` entrywise, ``X`` the exact value of
        the expression.  The error model is described in the module
        docstring: rounding of every input entry to double (``u``, plus
        underflow), a-priori bounds ``gamma_n |x|.|y|`` for every dot
        product, propagated through the tree in absolute values; computed
        bounds are inflated to cover their own rounding.  Non-finite values
        get ``E = inf``.
    """
    infer_shape(tree, _shapes_of(env), context=context)
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        V, E = _float(tree, env)
    return np.array(V, dtype=np.float64), np.array(E, dtype=np.float64)


# --------------------------------------------------------------------------
# [switching] ball evaluation: exact center, rigorous radius (for trees with expm)
# --------------------------------------------------------------------------


def _absup(M: ExactMatrix) -> np.ndarray:
    """Entrywise upper bound (doubles) of ``|M|``."""
    V = np.abs(M.to_float())
    if M.is_float_exact:
        return V
    return _up(V * _U_REL + V, 2) + ETA


def _ball(node: dict, env: Mapping[str, ExactMatrix], backend: str):
    """``(C, R)``: exact center and a double radius (None = 0) with ``|X - C| <= R``."""
    if not contains_expm(node):
        return _exact(node, env, backend), None
    op = node["op"]

    def z(R, shape):
        return np.zeros(shape) if R is None else R

    if op == "expm":
        from lmicoop.verification.rigorous_expm import expm_enclosure

        C, R = _ball(node["arg"], env, backend)
        V, Rv = expm_enclosure(C, parse_number(node["t"]), radius=R)
        return ExactMatrix.from_floats(V, backend), _clean(V, Rv)
    if op == "neg":
        C, R = _ball(node["arg"], env, backend)
        return -C, R
    if op == "T":
        C, R = _ball(node["arg"], env, backend)
        return C.T, None if R is None else np.ascontiguousarray(R.T)
    if op == "sym":
        C, R = _ball(node["arg"], env, backend)
        return C + C.T, None if R is None else _up(R + R.T, 2)
    if op == "scale":
        q = parse_number(node["factor"])
        C, R = _ball(node["arg"], env, backend)
        return C.scale(q), None if R is None else _up(float_up(abs(q)) * R, 2)
    if op in ("add", "sub"):
        parts = [_ball(a, env, backend) for a in node["args"]]
        C = parts[0][0]
        for Ci, _ in parts[1:]:
            C = C + Ci if op == "add" else C - Ci
        Rs = [R for _, R in parts if R is not None]
        R = None
        if Rs:
            R = Rs[0].copy()
            for Ri in Rs[1:]:
                R = R + Ri
            R = _up(R, len(Rs) + 2)
        return C, R
    if op == "matmul":
        parts = [_ball(a, env, backend) for a in node["args"]]
        C, R = parts[0]
        for Cb, Rb in parts[1:]:
            Cn = C @ Cb
            if R is None and Rb is None:
                C, R = Cn, None
                continue
            Aa, Ab = _absup(C), _absup(Cb)
            Ra, Rb2 = z(R, C.shape), z(Rb, Cb.shape)
            n = C.shape[1]
            Rn = _up(Aa @ Rb2 + Ra @ Ab + Ra @ Rb2, n + 8)
            C, R = Cn, _clean(Rn, Rn)
        return C, R
    if op == "kron":
        (Ca, Ra), (Cb, Rb) = (_ball(a, env, backend) for a in node["args"])
        Aa, Ab = _absup(Ca), _absup(Cb)
        Ra, Rb = z(Ra, Ca.shape), z(Rb, Cb.shape)
        return Ca.kron(Cb), _up(np.kron(Aa, Rb) + np.kron(Ra, Ab) + np.kron(Ra, Rb), 4)
    if op == "blkdiag":
        parts = [_ball(a, env, backend) for a in node["args"]]
        Cs = [p[0] for p in parts]
        Rs = [z(p[1], p[0].shape) for p in parts]
        from scipy.linalg import block_diag

        return _nb.blkdiag(Cs), block_diag(*Rs)
    if op == "block":
        grid = [[_ball(b, env, backend) for b in r] for r in node["rows"]]
        C = _nb.block([[p[0] for p in r] for r in grid])
        R = np.block([[z(p[1], p[0].shape) for p in r] for r in grid])
        return C, R
    if op == "select":
        C, R = _ball(node["arg"], env, backend)
        fr = C.to_fractions()
        Cs = ExactMatrix.from_rows([[fr[i][j] for j in node["cols"]] for i in node["rows"]],
                                   backend)
        return Cs, None if R is None else np.ascontiguousarray(R[np.ix_(node["rows"],
                                                                          node["cols"])])
    if op == "laplacian":
        C, R = _ball(node["arg"], env, backend)
        Cl = _exact({"op": "laplacian", "arg": {"op": "mat", "name": "_"}},
                    {"_": C}, backend)
        if R is None:
            return Cl, None
        off = R - np.diag(np.diag(R))
        return Cl, off + np.diag(_up(off.sum(axis=1), R.shape[0] + 2))
    raise CertificateFormatError(f"'{op}' cannot be evaluated as a ball")  # pragma: no cover


def eval_ball(
    tree: Any, env: Mapping[str, ExactMatrix], *, context: str = "expression"
) -> tuple[ExactMatrix, np.ndarray]:
    """[switching] Evaluate a tree that may contain ``expm`` as a rigorous ball.

    Everything but ``expm`` is evaluated exactly; an ``expm`` node is replaced by the exact
    rational value of the (double) center of a rigorous enclosure, and its radius is
    propagated with upward-rounded absolute-value bounds.

    Returns
    -------
    (ExactMatrix, numpy.ndarray)
        ``(C, R)`` with ``|X - C| <= R`` entrywise, ``X`` the exact value (``R = 0`` for a tree
        without ``expm``).
    """
    infer_shape(tree, _shapes_of(env), context=context)
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        C, R = _ball(tree, env, _backend_of(env))
    if R is None:
        R = np.zeros(C.shape)
    return C, np.array(R, dtype=np.float64)


# --------------------------------------------------------------------------
# structural symmetry
# --------------------------------------------------------------------------


def _is_transpose_of(a: Any, b: Any, names: frozenset[str], depth: int = 0) -> bool:
    """Sound sufficient test that value(a) == value(b)^T (trees already validated)."""
    if depth > MAX_DEPTH:
        return False
    if a.get("op") == "T" and a.get("arg") == b:
        return True
    if b.get("op") == "T" and b.get("arg") == a:
        return True
    if a.get("op") == "T" and b.get("op") == "T":
        return _is_transpose_of(a["arg"], b["arg"], names, depth + 1)
    if a == b and _sym(a, names):
        return True
    oa, ob = a.get("op"), b.get("op")
    if oa == "zeros" and ob == "zeros":
        return a["rows"] == b["cols"] and a["cols"] == b["rows"]
    if oa == ob == "matmul" and len(a["args"]) == len(b["args"]):
        k = len(a["args"])
        return all(
            _is_transpose_of(a["args"][i], b["args"][k - 1 - i], names, depth + 1) for i in range(k)
        )
    if oa == ob and oa in ("neg",):
        return _is_transpose_of(a["arg"], b["arg"], names, depth + 1)
    if oa == ob == "scale" and parse_number(a["factor"]) == parse_number(b["factor"]):
        return _is_transpose_of(a["arg"], b["arg"], names, depth + 1)
    return False


def _sym_sum(args: list, names: frozenset[str]) -> bool:
    """True when the terms split into symmetric terms and transposed pairs."""
    rest = [a for a in args if not _sym(a, names)]
    while rest:
        a = rest.pop()
        for i, b in enumerate(rest):
            if _is_transpose_of(a, b, names):
                del rest[i]
                break
        else:
            return False
    return True


def _sym(node: Any, names: frozenset[str]) -> bool:
    op = node["op"]
    if op in ("eye", "sym"):
        return True
    if op == "zeros":
        return node["rows"] == node["cols"]
    if op == "mat":
        return node["name"] in names
    if op in ("neg", "T", "scale"):
        return _sym(node["arg"], names)
    if op == "add":
        return _sym_sum(node["args"], names)
    if op in ("sub", "blkdiag"):
        return all(_sym(a, names) for a in node["args"])
    if op == "kron":
        return all(_sym(a, names) for a in node["args"])
    if op == "matmul":
        args = node["args"]
        k = len(args)
        for i in range(k // 2):
            if not _is_transpose_of(args[i], args[k - 1 - i], names):
                return False
        return k % 2 == 0 or _sym(args[k // 2], names)
    if op == "block":
        rows = node["rows"]
        if len(rows) != len(rows[0]):
            return False
        for i in range(len(rows)):
            if not _sym(rows[i][i], names):
                return False
            for j in range(i + 1, len(rows)):
                if not _is_transpose_of(rows[i][j], rows[j][i], names):
                    return False
        return True
    return False


def structurally_symmetric(
    tree: Any, env: Mapping[str, ExactMatrix], *, context: str = "expression"
) -> bool:
    """Sound (not complete) test that the exact value of ``tree`` is symmetric.

    True is returned only when symmetry follows from the structure: ``sym``,
    ``eye``, square ``zeros``, exactly symmetric named matrices, sums / scalar
    multiples / Kronecker products / block-diagonals of symmetric terms,
    palindromic products ``X1 ... Xk`` with ``X_{k+1-i} = X_i^T`` and a
    symmetric middle factor, and block matrices with symmetric diagonal
    blocks and transposed off-diagonal pairs.  Named matrices are checked
    exactly (``O(n^2)``).

    Parameters
    ----------
    tree : object
    env : mapping of str to ExactMatrix
    context : str

    Returns
    -------
    bool
    """
    r, c = infer_shape(tree, _shapes_of(env), context=context)
    if r != c:
        return False
    names = frozenset(n for n in matrix_names(tree) if n in env and env[n].is_symmetric())
    return _sym(tree, names)
