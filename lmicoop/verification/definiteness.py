"""Rigorous decisions about the definiteness of symmetric matrices.

A *claim* about a symmetric matrix ``F`` has a sense and a margin ``m``:

=========  =======================  ==========================
sense      claim                    margin
=========  =======================  ==========================
``"<"``    ``F <= -m I``            ``m > 0`` (F neg. definite)
``">"``    ``F >= m I``             ``m > 0`` (F pos. definite)
``"<="``   ``F`` neg. semidefinite  ``m = 0``
``">="``   ``F`` pos. semidefinite  ``m = 0``
=========  =======================  ==========================

With ``H = -F`` for ``"<"``/``"<="`` and ``H = F`` otherwise, the claim is
``G = H - m I >= 0`` (positive semidefinite).  :func:`decide` returns a
:class:`Decision`; its ``certified_margin`` is a rigorous *lower bound* of
``lambda_min(H)`` (that is of ``-lambda_max(F)`` resp. ``lambda_min(F)``).

Methods
-------
*Exact mode* (``F`` an :class:`~lmicoop.verification.exact_matrix.ExactMatrix`):

1. exact symmetry check (an asymmetric ``F`` is *refuted*: the claims are
   only defined for symmetric matrices and a certificate must state them so);
2. ``exact-residual-cholesky``: for a shift ``s`` just below a float estimate
   of ``lambda_min(G)``, a float Cholesky ``G_f - s I ~ L L^T`` and the exact
   residual ``E = G - s I - L L^T`` (``L`` rounded to a dyadic grid, ``G``
   rounded to a finer dyadic grid with the rounding accounted for, integer
   matrix product in ``flint.fmpz_mat``).  Since ``L L^T >= 0``,
   ``lambda_min(G) >= s - ||E||_2 >= s - ||E||_F`` (Weyl), with ``||E||_F``
   bounded above by an integer square root;
3. ``exact-eigen-refute``: a float eigenvector ``v`` of the smallest
   eigenvalue with ``v^T G v < 0`` computed exactly refutes the claim;
4. ``exact-charpoly`` (python-flint) / ``exact-ldl`` (pure Python): an exact
   PSD decision.  For a symmetric (real-rooted) characteristic polynomial
   ``sum c_k x^k`` all roots are ``>= 0`` iff ``(-1)^(n-k) c_k >= 0`` for all
   ``k`` (Descartes); the LDL^T variant is a fraction-free symmetric
   elimination in which a zero pivot requires a zero remaining row.

*Fast mode* (``F`` given as float value and rigorous error bound): Rump's
test (S. M. Rump, *Verification of positive definiteness*, BIT Numerical
Mathematics 46 (2006) 433-452; INTLAB ``isspd``), in the self-contained form

    if the float Cholesky of ``A' = fl(G~ - c I)`` runs to completion then
    ``lambda_min(G) >= c - kappa (tr A' + n U) - n U - u/(1-u) max|A'_ii| - ||G - G~||_2``

with ``kappa = k u / (1 - 2 k u)``, ``k = n + 3`` (Higham, *Accuracy and
Stability*, Thm 10.3, ``|R^T R - A'| <= gamma_{n+1} |R^T||R|``, plus one
extra rounding for reciprocal-based triangular solves and one of slack),
``U`` a generous underflow term and ``||G - G~||_2`` bounded by the
Frobenius or the infinity norm of the error-bound matrix.  Every quantity is
accumulated in exact rational arithmetic from the computed doubles.  Powers
of two diagonal scaling ``D G D`` (exact) is tried for badly scaled matrices;
the margin is then converted back as ``lambda_min(G) >= beta / max d_i^2``.
A floating-point environment self-test (:func:`fp_environment_ok`) runs
before the first fast decision; if it fails, nothing is proved.
"""

from __future__ import annotations

import math
import time
from fractions import Fraction
from typing import Any

import numpy as np

from lmicoop.errors import CertificateFormatError, InputValueError

from .decision import (
    DEFAULT_EXACT_LIMIT,
    DEFAULT_FALLBACK_LIMIT,
    DEFAULT_TIME_BUDGET,
    Decision,
    _as_float_pair,
    _check_claim,
    _decision,
    _exact_to_float_pair,
    _sqrt_down,
    _sqrt_up,
    _sumsq_down,
    _sumsq_up,
    decimal_floor,
    fp_environment_ok,
)
from .exact_matrix import ExactMatrix
from .exact_psd import _decide_exact
from .expr import eval_exact, infer_shape
from .expr_float import eval_float, float_up
from .expr_symmetry import structurally_symmetric
from .numbers import parse_number
from .rump import _decide_fast

__all__ = ["decide", "decide_norm_bound", "decide_constraint", "decide_norm_constraint"]


# --------------------------------------------------------------------------
# public entry points
# --------------------------------------------------------------------------


def decide(
    F: ExactMatrix | tuple[np.ndarray, np.ndarray],
    sense: str,
    margin: Fraction | int | str = 0,
    *,
    mode: str = "auto",
    exact_limit: int = DEFAULT_EXACT_LIMIT,
    fallback_limit: int = DEFAULT_FALLBACK_LIMIT,
    time_budget: float = DEFAULT_TIME_BUDGET,
    symmetric: bool | None = None,
    improve_margin: bool = True,
) -> Decision:
    """Decide a definiteness claim about a symmetric matrix rigorously.

    Parameters
    ----------
    F : ExactMatrix or (numpy.ndarray, numpy.ndarray)
        The exact matrix, or a float value with an entrywise rigorous error
        bound (e.g. from :func:`~lmicoop.verification.expr_float.eval_float`).
    sense : {"<", ">", "<=", ">="}
        See the module docstring.
    margin : Fraction, int or str
        ``m > 0`` for strict senses, ``0`` for semidefinite ones.
    mode : {"auto", "exact", "fast"}
        ``auto``: exact for an ExactMatrix with at most ``exact_limit`` rows,
        fast otherwise.
    exact_limit : int
        Largest order handled in exact mode (residual bound).
    fallback_limit : int
        Largest order for the exact charpoly / LDL decision.
    time_budget : float
        Seconds; the exact fallback is not started if its estimated cost
        exceeds the remaining budget.
    symmetric : bool, optional
        For float input only: True when exact symmetry of F is established
        elsewhere.  Without it a float pair can be refuted (provably
        asymmetric) but never proved.
    improve_margin : bool
        Fast mode: spend extra Cholesky factorizations on a larger margin.

    Returns
    -------
    Decision

    Raises
    ------
    CertificateFormatError
        Unknown sense, wrong margin, non-square or empty F.
    """
    t0 = time.perf_counter()
    m = _check_claim(sense, margin)
    if mode not in ("auto", "exact", "fast"):
        raise InputValueError(f"unknown mode {mode!r}")
    if isinstance(F, ExactMatrix):
        r, c = F.shape
        if r != c:
            raise CertificateFormatError(f"definiteness claim on a non-square {r}x{c} matrix")
        if r == 0:
            raise CertificateFormatError("definiteness claim on an empty matrix")
        if mode == "exact" or (mode == "auto" and r <= exact_limit):
            return _decide_exact(F, sense, m, exact_limit, fallback_limit, time_budget, t0)
        sym_ok = F.is_symmetric()
        if not sym_ok:
            return _decision(
                "refuted",
                None,
                "exact-symmetry",
                "",
                f"F is not symmetric: entry {F.asymmetric_entry()} differs from its transpose",
                sense,
                m,
            )
        V, E = _exact_to_float_pair(F)
        return _decide_fast(V, E, sense, m, True, improve_margin)
    if mode == "exact":
        raise InputValueError("exact mode needs an ExactMatrix, got a float pair")
    V, E = _as_float_pair(F)
    r, c = V.shape
    if r != c:
        raise CertificateFormatError(f"definiteness claim on a non-square {r}x{c} matrix")
    if r == 0:
        raise CertificateFormatError("definiteness claim on an empty matrix")
    return _decide_fast(V, E, sense, m, bool(symmetric), improve_margin)


def _check_bound(bound: Any) -> Fraction:
    if isinstance(bound, str):
        b = parse_number(bound)
    elif isinstance(bound, (int, Fraction)) and not isinstance(bound, bool):
        b = Fraction(bound)
    elif isinstance(bound, float) and math.isfinite(bound):
        b = Fraction(bound)
    else:
        raise CertificateFormatError(f"norm bound must be a number, got {bound!r}"[:100])
    if b < 0:
        raise CertificateFormatError(f"norm bound must be >= 0, got {b}")
    return b


def decide_norm_bound(
    M: ExactMatrix | tuple[np.ndarray, np.ndarray],
    bound: Fraction | int | str,
    *,
    mode: str = "auto",
    exact_limit: int = 2000,
) -> Decision:
    """Decide ``||M||_F <= bound`` rigorously.

    Parameters
    ----------
    M : ExactMatrix or (numpy.ndarray, numpy.ndarray)
        Exact matrix or float value with a rigorous entrywise error bound.
    bound : Fraction, int or str
        Non-negative bound.
    mode : {"auto", "exact", "fast"}
        ``auto``: exact for an ExactMatrix with at most ``exact_limit**2``
        entries.
    exact_limit : int

    Returns
    -------
    Decision
        ``certified_margin`` is a lower bound of ``bound - ||M||_F``.
    """
    b = _check_bound(bound)
    sense = "norm<="
    if mode not in ("auto", "exact", "fast"):
        raise InputValueError(f"unknown mode {mode!r}")
    if isinstance(M, ExactMatrix):
        r, c = M.shape
        if mode == "exact" or (mode == "auto" and r * c <= exact_limit**2):
            N, d = M.numer_denom()
            S = sum(x * x for x in N)
            nrm_up = _sqrt_up(Fraction(S, d * d))
            cm = b - nrm_up
            try:  # float estimate for the report only; huge norms overflow a double
                est = math.sqrt(float(Fraction(S, d * d))) if S else 0.0
            except OverflowError:
                est = math.inf
            if S * b.denominator**2 <= b.numerator**2 * d * d:
                return _decision(
                    "proved",
                    max(cm, Fraction(0)),
                    "exact-frobenius",
                    f"||M||_F <= {decimal_floor(b)} holds exactly",
                    "exact comparison of ||M||_F^2 with bound^2",
                    sense,
                    b,
                    est,
                )
            return _decision(
                "refuted",
                cm,
                "exact-frobenius",
                "",
                "exact ||M||_F^2 exceeds bound^2",
                sense,
                b,
                est,
            )
        V, E = _exact_to_float_pair(M)
    else:
        if mode == "exact":
            raise InputValueError("exact mode needs an ExactMatrix, got a float pair")
        V, E = _as_float_pair(M)
    ok, why = fp_environment_ok()
    if not ok:
        return _decision(
            "unknown", None, "fp-selftest", "", f"floating-point self-test failed: {why}", sense, b
        )
    with np.errstate(all="ignore"):
        hi = (np.abs(V) + E) * float_up(1 + Fraction(4, 2**53))
        lo = np.maximum(np.abs(V) - E, 0.0) * (1 - 2.0**-51)
    up = _sumsq_up(hi)
    if up is None or not np.all(np.isfinite(V)):
        return _decision(
            "unknown", None, "float-frobenius", "", "non-finite value or bound", sense, b
        )
    nrm_up = _sqrt_up(up)
    nrm_lo = _sqrt_down(_sumsq_down(lo))
    est = float(np.linalg.norm(V))
    if nrm_up <= b:
        return _decision(
            "proved",
            b - nrm_up,
            "float-frobenius",
            f"||M||_F <= {decimal_floor(b)} with rigorous rounding bounds",
            f"rigorous upper bound of ||M||_F is {float(nrm_up):.6e}",
            sense,
            b,
            est,
        )
    if nrm_lo > b:
        return _decision(
            "refuted",
            b - nrm_up,
            "float-frobenius",
            "",
            f"rigorous lower bound of ||M||_F is {float(nrm_lo):.6e} > bound",
            sense,
            b,
            est,
        )
    return _decision(
        "unknown",
        None,
        "float-frobenius",
        "",
        f"bound {float(b):.6e} lies within [{float(nrm_lo):.6e}, {float(nrm_up):.6e}]",
        sense,
        b,
        est,
    )


def decide_constraint(
    tree: Any,
    env: dict[str, ExactMatrix],
    sense: str,
    margin: Fraction | int | str = 0,
    *,
    mode: str = "auto",
    exact_limit: int = DEFAULT_EXACT_LIMIT,
    fallback_limit: int = DEFAULT_FALLBACK_LIMIT,
    time_budget: float = DEFAULT_TIME_BUDGET,
    context: str = "expression",
) -> Decision:
    """Evaluate a constraint expression and :func:`decide` its claim.

    Exact mode (or auto with at most ``exact_limit`` rows) evaluates the tree
    exactly; fast mode evaluates it in floating point with rigorous error
    bounds and needs the symmetry of the value to follow from the structure
    (:func:`~lmicoop.verification.expr_symmetry.structurally_symmetric`).

    Parameters
    ----------
    tree : object
    env : dict of str to ExactMatrix
    sense, margin, mode, exact_limit, fallback_limit, time_budget
        As in :func:`decide`.
    context : str
        Prefix of error messages.

    Returns
    -------
    Decision
    """
    shapes = {k: v.shape for k, v in env.items()}
    r, c = infer_shape(tree, shapes, context=context)
    if mode == "exact" or (mode == "auto" and r <= exact_limit):
        F = eval_exact(tree, env, context=context)
        return decide(
            F,
            sense,
            margin,
            mode="exact",
            exact_limit=exact_limit,
            fallback_limit=fallback_limit,
            time_budget=time_budget,
        )
    V, E = eval_float(tree, env, context=context)
    sym = structurally_symmetric(tree, env, context=context)
    return decide((V, E), sense, margin, mode="fast", symmetric=sym)


def decide_norm_constraint(
    tree: Any,
    env: dict[str, ExactMatrix],
    bound: Fraction | int | str,
    *,
    mode: str = "auto",
    exact_limit: int = 2000,
    context: str = "expression",
) -> Decision:
    """Evaluate an expression and decide ``||value||_F <= bound`` (:func:`decide_norm_bound`)."""
    shapes = {k: v.shape for k, v in env.items()}
    r, c = infer_shape(tree, shapes, context=context)
    if mode == "exact" or (mode == "auto" and r * c <= exact_limit**2):
        return decide_norm_bound(eval_exact(tree, env, context=context), bound, mode="exact")
    return decide_norm_bound(eval_float(tree, env, context=context), bound, mode="fast")
