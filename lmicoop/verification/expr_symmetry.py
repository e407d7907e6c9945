"""Structural symmetry of expression trees (sound, not complete).

:func:`structurally_symmetric` proves that a tree is symmetric from its form alone
(``sym(.)``, ``X + X^T``, ``A^T P A`` with ``P`` a symmetric stored matrix, symmetric
blocks...), so a definiteness claim never rests on a float symmetry test.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .exact_matrix import ExactMatrix
from .expr import MAX_DEPTH, _shapes_of, infer_shape, matrix_names
from .numbers import parse_number

__all__ = ["structurally_symmetric"]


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
    """Sound test that value(node) is symmetric; dense and sparse trees (validated) alike.

    The sparse-only ops (``diag``, ``permute``, ``blkdiag_index``, ``range``) never reach
    here from a dense tree, whose shape check rejects them.
    """
    op = node["op"]
    if op in ("eye", "sym", "diag"):
        return True
    if op == "zeros":
        return node["rows"] == node["cols"]
    if op == "mat":
        return node["name"] in names
    if op in ("neg", "T", "scale", "permute"):
        return _sym(node["arg"], names)
    if op == "expm":  # expm(t A) of a symmetric A is symmetric (a power series in A)
        return _sym(node["arg"], names)
    if op == "add":
        return _sym_sum(node["args"], names)
    if op in ("sub", "blkdiag", "kron", "blkdiag_index"):
        return all(_sym(a, names) for a in node["args"])
    if op == "matmul":
        args = node["args"]
        k = len(args)
        for i in range(k // 2):
            if not _is_transpose_of(args[i], args[k - 1 - i], names):
                return False
        return k % 2 == 0 or _sym(args[k // 2], names)
    if op in ("range", "select"):  # a principal submatrix
        return node["rows"] == node["cols"] and _sym(node["arg"], names)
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
    multiples / Kronecker products / block-diagonals / exponentials of symmetric terms, principal
    submatrices (``select`` with equal row and column indices) of symmetric terms,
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
