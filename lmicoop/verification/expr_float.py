"""Floating-point and ball evaluation of expression trees with rigorous error bounds.

:func:`eval_float` returns ``(V, E)`` with ``|V - X| <= E`` entrywise for the exact value
``X`` of the tree: every input entry rounded to double (``u``, plus underflow), a-priori
bounds ``gamma_n |x|.|y|`` for every dot product (:func:`gamma`), propagated through the tree
in absolute values; computed bounds are inflated to cover their own rounding.
:func:`eval_ball` (trees with ``expm``, ch. 4-5) keeps an exact center and a rigorous
radius.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction
from typing import Any

import numpy as np

from lmicoop.errors import CertificateFormatError
from lmicoop.verification import exact_matrix as _xm
from lmicoop.verification import numbers as _nb

from .exact_matrix import ExactMatrix
from .expr import ETA, _backend_of, _exact, _shapes_of, contains_expm, infer_shape
from .numbers import parse_number

__all__ = ["eval_float", "eval_ball", "float_up", "gamma"]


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

        return _xm.blkdiag(Cs), block_diag(*Rs)
    if op == "block":
        grid = [[_ball(b, env, backend) for b in r] for r in node["rows"]]
        C = _xm.block([[p[0] for p in r] for r in grid])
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
