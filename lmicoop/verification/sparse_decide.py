"""Deciding one claim constraint whose matrices are sparse (issue 8).

:func:`decide_constraint_sparse` evaluates the constraint's tree (exactly when small,
otherwise in rigorous floating point) and decides it with :mod:`.sparse_psd` or, for small
results, with :func:`lmicoop.verification.definiteness.decide`; :func:`maybe_decide` is the
hook the kernel verifier calls for large blocks.
"""

from __future__ import annotations

from collections.abc import Mapping

from lmicoop.errors import CertificateFormatError, InputValueError
from lmicoop.verification import expr as _ex
from lmicoop.verification import expr_float as _exf

from .decision import Decision, _decision
from .exact_matrix import ExactMatrix
from .numbers import parse_number
from .sparse import EXACT_SPARSE_LIMIT, EXTRA_OPS, _int_vectors, _shapes, infer_shape_sparse
from .sparse_exact import _ExactTooBig, eval_exact_sparse, structurally_symmetric_sparse
from .sparse_float import eval_float_sparse
from .sparse_psd import decide_norm_sparse, decide_sparse

__all__ = ["SPARSE_MIN_ROWS", "decide_constraint_sparse", "maybe_decide"]

#: Hook for standard certificates: constraints with at least this many rows are
#: tried on the sparse path (``maybe_decide``).
SPARSE_MIN_ROWS = 1500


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
    all_dense = all(isinstance(env[n], ExactMatrix) for n in _ex.matrix_names(con.expr) if n in env)
    small = rows <= _SMALL and cols <= _SMALL
    norm = con.sense == "norm<="
    symmetric = not norm and (rows == cols == 1 or structurally_symmetric_sparse(con.expr, env))

    def dense(F, how: str) -> Decision:
        """The dense deciders, on an ExactMatrix (exact) or a float pair (fast; ``symmetric``
        is read for a float pair only)."""
        if norm:
            return definiteness.decide_norm_bound(F, margin, mode=how)
        return definiteness.decide(F, con.sense, margin, mode=how, symmetric=symmetric)

    if small and all_dense and _standard_tree(con.expr):
        sub = {k: v for k, v in env.items() if isinstance(v, ExactMatrix)}
        if norm:
            return definiteness.decide_norm_constraint(con.expr, sub, margin, mode=use,
                                                       context=ctx), use
        if use == "exact":
            return dense(_ex.eval_exact(con.expr, sub, context=ctx), "exact"), use
        return dense(_exf.eval_float(con.expr, sub, context=ctx), "fast"), use
    if use == "exact":
        try:
            X = eval_exact_sparse(con.expr, env, context=ctx)
        except _ExactTooBig as exc:
            return _too_big(con, margin, exc), use
        if small:
            return dense(X.to_exact_matrix(), "exact"), use
        V, E = X.to_float_pair()
    else:
        V, E = eval_float_sparse(con.expr, env, context=ctx)
        if small and not norm:
            return dense((V.toarray(), E.toarray()), "fast"), use
    if norm:
        return decide_norm_sparse(V, E, margin), use
    d = decide_sparse(V, E, con.sense, margin, symmetric=symmetric)
    if use == "exact":
        d = Decision(d.status, d.certified_margin, d.margin_decimal, "exact-eval+" + d.method,
                     d.tolerance, d.detail, d.sense, d.claimed_margin, d.estimate)
    return d, use


def _too_big(con, margin, exc) -> Decision:
    return _decision("unknown", None, "exact-sparse", "",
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
