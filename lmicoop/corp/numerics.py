"""Scale-invariant numerics: power-of-two balancing and rank decisions with a verdict.

Rank, stabilizability, detectability and regulator tests on raw data depend on the
units of the states: a double integrator with ``A[0, 1] = 1e10`` is controllable, but
``[A - lam I, B]`` has singular values ``1e10`` and ``1`` and a relative test at
``1e-9`` calls it rank deficient.  The tests of :mod:`lmicoop.corp.checks` first scale
states, inputs and outputs by **powers of two** (exact in binary floating point, so
nothing is rounded) chosen by least squares on ``log2 |entries|`` (geometric balancing,
:func:`state_scaling`), then decide the rank from the singular values with the *two*
thresholds below: clearly full, clearly deficient, or "cannot decide at this precision".
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "balance_exponents",
    "state_scaling",
    "FULL_TOL",
    "DEFICIENT_TOL",
    "log_search",
]

#: ``s_min / s_max`` above this: full rank (decided).
FULL_TOL = 1e-8
#: ``s_min / s_max`` below this: rank deficient (decided); in between: undecided.
DEFICIENT_TOL = 1e-12


def _safe_log2(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.abs(M)
    nz = np.isfinite(a) & (a > 0)
    out = np.zeros(a.shape)
    with np.errstate(divide="ignore"):
        out[nz] = np.log2(a[nz])
    return out, nz


def balance_exponents(entries: list, n_vars: int, *, reg: float = 1e-3) -> np.ndarray:
    """Integer exponents ``s`` minimising ``sum (log2|v| + s_col - s_row)^2 + reg |s|^2``.

    Parameters
    ----------
    entries : list of (matrix, row_vars, col_vars)
        Each nonzero ``M[i, j]`` becomes ``M[i, j] 2^(s[col_vars[j]] - s[row_vars[i]])``.
        ``row_vars`` / ``col_vars`` may be ``None`` (that side is not scaled).
    n_vars : int
    """
    rows, rhs = [], []
    for M, rv, cv in entries:
        M = np.asarray(M)
        if M.size == 0:
            continue
        L, nz = _safe_log2(M)
        for i, j in zip(*np.nonzero(nz)):
            r = np.zeros(n_vars)
            if cv is not None:
                r[cv[j]] += 1.0
            if rv is not None:
                r[rv[i]] -= 1.0
            if not np.any(r):
                continue
            rows.append(r)
            rhs.append(-L[i, j])
    if not rows:
        return np.zeros(n_vars, dtype=int)
    Amat = np.vstack(rows + [np.sqrt(reg) * np.eye(n_vars)])
    b = np.concatenate([rhs, np.zeros(n_vars)])
    s, *_ = np.linalg.lstsq(Amat, b, rcond=None)
    s = np.clip(np.round(s), -1000, 1000)
    return s.astype(int)


def state_scaling(A: np.ndarray, ins: list = (), outs: list = ()) -> tuple:
    """Power-of-two state scaling ``T = diag(2^d)`` balancing ``A`` with inputs and outputs.

    ``x = T z`` turns ``A`` into ``T^{-1} A T``, each input matrix ``B`` into
    ``T^{-1} B D_u`` and each output matrix ``C`` into ``D_y^{-1} C T``.

    Returns
    -------
    d : int array (state exponents), din : list of int arrays, dout : list of int arrays
    """
    n = A.shape[0]
    sizes_in = [np.asarray(B).shape[1] for B in ins]
    sizes_out = [np.asarray(C).shape[0] for C in outs]
    nv = n + sum(sizes_in) + sum(sizes_out)
    xs = np.arange(n)
    entries = [(A - np.diag(np.diag(A)), xs, xs)]
    off = n
    groups = []  # the variables of each input (output) block, coupled to x by its entries
    for mats, sizes, as_input in ((ins, sizes_in, True), (outs, sizes_out, False)):
        vs = []
        for M, k in zip(mats, sizes):
            v = off + np.arange(k)
            entries.append((M, xs, v) if as_input else (M, v, xs))
            vs.append(v)
            off += k
        groups.append(vs)
    vin, vout = groups
    s = balance_exponents(entries, nv)
    return s[:n], [s[v] for v in vin], [s[v] for v in vout]


def log_search(f, lo: float, hi: float, *, maximize: bool, grid: int = 25, steps: int = 40,
               xtol: float = 1e-3) -> tuple[float, float]:
    """Optimise a scalar ``f`` over ``log x`` in ``[lo, hi]``: a geometric grid, then
    golden-section refinement around the best grid point.  Returns ``(x, f(x))``."""
    sgn = 1.0 if maximize else -1.0
    xs = np.geomspace(lo, hi, grid)
    vals = [sgn * f(x) for x in xs]
    k = int(np.argmax(vals))
    la = math.log(xs[max(k - 1, 0)])
    lb = math.log(xs[min(k + 1, len(xs) - 1)])
    best_x, best_v = xs[k], vals[k]
    g = (math.sqrt(5) - 1) / 2
    c, d = lb - g * (lb - la), la + g * (lb - la)
    fc, fd = sgn * f(math.exp(c)), sgn * f(math.exp(d))
    for _ in range(steps):
        if fc > fd:
            lb, d, fd = d, c, fc
            c = lb - g * (lb - la)
            fc = sgn * f(math.exp(c))
        else:
            la, c, fc = c, d, fd
            d = la + g * (lb - la)
            fd = sgn * f(math.exp(d))
        if lb - la < xtol:
            break
    for x, v in ((math.exp(c), fc), (math.exp(d), fd)):
        if v > best_v:
            best_x, best_v = x, v
    return float(best_x), float(sgn * best_v)


def round_bits(M: np.ndarray, bits: int = 30) -> np.ndarray:
    """Round every entry to ``bits`` significant bits (relative to *its own* size).

    Used for gains that carry no solver noise (Riccati, pole placement, the observer
    families): short mantissas keep exact verification cheap, and unlike
    :func:`round_dyadic` an entry 1e-8 next to an entry 1 (badly scaled states) survives.
    """
    M = np.asarray(M, dtype=float)
    m, e = np.frexp(M)
    return np.ldexp(np.round(np.ldexp(m, bits)), e - bits)


def round_dyadic(M: np.ndarray, rel: float = 1e-7) -> np.ndarray:
    """Round to a multiple of a power of two ~``rel`` times the largest entry.

    Designed gains come out of an SDP with noise of the order of the solver tolerance
    (entries like ``1e-12`` that should be 0).  Rounding to a dyadic grid is exact in
    binary floating point, so structural zeros become exact zeros and non-strict
    conditions such as Lemma 2.4.3's can hold *exactly*; strict claims keep their margins
    (the certificate is re-verified after rounding).
    """
    M = np.asarray(M, dtype=float)
    amax = float(np.max(np.abs(M))) if M.size else 0.0
    if amax == 0.0:
        return M.copy()
    k = int(np.floor(np.log2(amax * rel)))
    step = 2.0**k
    return np.round(M / step) * step
