"""Rightmost characteristic roots and delay margins of large delay systems (sparse, Krylov).

The spectral collocation of :func:`lmicoop.delay.spectrum.rightmost_roots` (Breda, Maset &
Vermiglio 2005) gives a matrix of order ``(M + 1) n``; for networks (``n`` in the hundreds)
its dense eigenvalues are out of reach, but the matrix is sparse (``kron(D, I_n)`` plus one
block row holding the data).  :func:`rightmost_roots_sparse` finds its eigenvalues near the
imaginary axis by shift-and-invert Arnoldi (:func:`scipy.sparse.linalg.eigs` with shifts
``j omega``, ``0 <= omega <= ||A0|| + sum ||A_k||``: every root with ``Re s >= 0`` has ``|s|``
below that bound) and refines each by Newton's method on ``det Delta(s)``.
:func:`exact_delay_margin_sparse` scans ``h`` and bisects the first sign change of the
spectral abscissa, then cross-checks it with the frequency sweep's first crossing (the
Arnoldi shifts can miss a root in a packed spectrum; :func:`spectral_abscissa_sparse` has
that limitation).

Floating-point measurements, not proofs (like :mod:`lmicoop.delay.spectrum`): they rate the
certificates at network size.  Validated against the dense analysis on small networks
(``tests/delay/test_delay_spectrum_sparse.py``).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputValueError
from ..validation import check_scalar
from .spectrum import _canonical, _cheb, _lagrange_row, _newton_root
from .systems import DelaySystem

__all__ = ["exact_delay_margin_sparse", "rightmost_roots_sparse", "spectral_abscissa_sparse"]


def _generator_sparse(B0, Bs, taus, M) -> sp.csc_matrix:
    n = B0.shape[0]
    tmax = max(taus)
    x, D = _cheb(M)
    Dth = (2.0 / tmax) * D
    low = sp.kron(sp.csr_matrix(Dth[1:, :]), sp.identity(n), format="csr")
    top = sp.hstack([sp.csr_matrix(B0), sp.csr_matrix((n, M * n))], format="csr")
    for B, t in zip(Bs, taus):
        ell = _lagrange_row(x, 2.0 * (-t) / tmax + 1.0)
        top = top + sp.kron(sp.csr_matrix(ell[None, :]), sp.csr_matrix(B), format="csr")
    return sp.vstack([top, low], format="csc")


def _bound(B0, Bs) -> float:
    return float(np.linalg.norm(B0, 2) + sum(np.linalg.norm(B, 2) for B in Bs))


def rightmost_roots_sparse(system: DelaySystem, h: float, *, count: int = 6,
                           nodes: int | None = None, shifts: int | None = None,
                           per_shift: int = 12) -> np.ndarray:
    """Characteristic roots near and right of the imaginary axis at ``tau_k = r_k h``.

    Parameters
    ----------
    system : DelaySystem
    h : float
        Delay scale (``> 0``).
    count : int
        Roots returned (largest real part first).
    nodes : int, optional
        Chebyshev intervals ``M`` (default as in the dense method).
    shifts : int, optional
        Number of shifts ``j omega`` on ``[0, omega_max]`` (default from ``omega_max h``).
    per_shift : int
        Eigenvalues computed per shift.

    Returns
    -------
    ndarray of complex, sorted by decreasing real part.
    """
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    B0, Bs, rhos = _canonical(system)
    taus = [r * h for r in rhos]
    n = B0.shape[0]
    wmax = _bound(B0, Bs)
    if nodes is None:
        nodes = int(min(160, max(24, math.ceil(0.5 * max(taus) * wmax) + 24)))
    A = _generator_sparse(B0, Bs, taus, int(nodes))
    if shifts is None:
        shifts = int(min(64, max(4, math.ceil(wmax * max(taus) / 2.0) + 4)))
    k = int(min(per_shift, A.shape[0] - 2))
    Ac = A.astype(complex)
    found = []
    for om in np.linspace(0.0, wmax, int(shifts)):
        try:
            vals = spla.eigs(A if om == 0 else Ac, k=k, sigma=1j * om if om else 0.0,
                             which="LM", return_eigenvectors=False, tol=1e-10, maxiter=2000)
        except (spla.ArpackNoConvergence, RuntimeError, ValueError) as exc:
            vals = getattr(exc, "eigenvalues", np.array([]))
        found.extend(vals.tolist())
    out = []
    for lam in found:
        s, ok = _newton_root(B0, Bs, taus, lam)
        if ok and abs(s - lam) <= 1e-2 * (1.0 + abs(lam)):
            lam = s
        if not any(abs(lam - o) <= 1e-8 * (1 + abs(lam)) for o in out):
            out.append(lam)
    out = np.array(out if out else [complex(-np.inf)])
    del n
    return out[np.argsort(-out.real, kind="stable")][:count]


def spectral_abscissa_sparse(system: DelaySystem, h: float, **kw) -> float:
    """Largest real part of the roots found by :func:`rightmost_roots_sparse`."""
    return float(rightmost_roots_sparse(system, h, count=1, **kw)[0].real)


def _track(B0, Bs, rhos, s0, h):
    s, ok = _newton_root(B0, Bs, [r * h for r in rhos], s0)
    return s if ok else None


#: box budget of the frequency-sweep cross-check of :func:`exact_delay_margin_sparse`
CROSSCHECK_BOXES = 200_000


def exact_delay_margin_sparse(system: DelaySystem, *, h_start: float | None = None,
                              h_max: float = 100.0, step: float = 0.05,
                              rtol: float = 1e-7, crosscheck: bool = True) -> float:
    """First constant delay scale at which a characteristic root reaches the imaginary axis.

    The Krylov scan (:func:`_krylov_margin`) and, with ``crosscheck`` (default), the
    frequency sweep's first crossing on ``[0, that margin]``
    (:func:`lmicoop.delay.sweep.first_crossing_estimate`: ``det(j w I - A0 - sum_k A_k
    e^{-j w r_k h}) = 0``, branch and bound over ``(w, h)``); the smaller one is returned.
    The cross-check is there because shift-and-invert Arnoldi with a dozen eigenvalues per
    shift can miss the root that crosses when the spectrum is packed: on the 100-agent
    heterogeneous ring of ``bench/bench_delay_scale.py`` the scan alone reported 0.5616,
    while a root sits on the axis at ``h = 0.41788``, ``w = 2.04595`` (``sigma_min`` of the
    characteristic matrix 1.2e-9 there).  When the sweep exceeds its box budget the scan's
    value is returned.
    """
    m = _krylov_margin(system, h_start=h_start, h_max=h_max, step=step, rtol=rtol)
    if not crosscheck or m == 0.0:
        return m
    from .sweep import first_crossing_estimate

    top = m if math.isfinite(m) else h_max
    hc, _w, count = first_crossing_estimate(system, top * (1 + 1e-6),
                                            tol=min(rtol, 1e-9), max_boxes=CROSSCHECK_BOXES)
    return float(hc) if count <= CROSSCHECK_BOXES and hc < m else m


def _krylov_margin(system: DelaySystem, *, h_start: float | None = None,
                   h_max: float = 100.0, step: float = 0.05,
                   rtol: float = 1e-7) -> float:
    """First constant delay scale at which the Krylov spectral abscissa becomes non-negative.

    ``A0 + sum A_k`` must be Hurwitz (else ``0.0``).  From ``h_start`` (a delay known to be
    stable, e.g. a certified bound; default ``1e-2 / (||A0|| + sum ||A_k||)``) the spectral
    abscissa (:func:`spectral_abscissa_sparse`) is evaluated on ``h_start (1 + step)^k``
    until it is non-negative; in the last bracket the rightmost root is tracked by
    Newton's method on ``det Delta(s) = 0`` and its crossing bisected to ``rtol``.  Returns
    ``inf`` when no loss of stability is seen up to ``h_max``.  (A crossing of another
    root inside the last bracket would be missed: ``step`` sets that resolution.)
    """
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    h_max = check_scalar(h_max, name="h_max", low=0.0, strict_low=True)
    step = check_scalar(step, name="step", low=0.0, strict_low=True)
    if np.max(np.linalg.eigvals(system.delay_free_matrix()).real) >= 0:
        return 0.0
    B0, Bs, rhos = _canonical(system)
    if h_start is None:  # doubling from a small delay brackets the first loss coarsely
        a = 1e-2 / max(_bound(B0, Bs), 1e-12)
        if spectral_abscissa_sparse(system, a) >= 0:
            return float(a)  # unstable at once: the margin is below the data's time scale
        while a < h_max and spectral_abscissa_sparse(system, min(2 * a, h_max)) < 0:
            a = 2 * a
        if a >= h_max:
            return float("inf")
    else:
        a = check_scalar(h_start, name="h_start", low=0.0, strict_low=True)
        if spectral_abscissa_sparse(system, a) >= 0:
            raise InputValueError(f"h_start = {a:g} is not a stable delay scale")
    b = a
    while True:
        b = min(h_max, a * (1 + step))
        roots = rightmost_roots_sparse(system, b, count=1)
        if roots[0].real >= 0:
            break
        if b >= h_max:
            return float("inf")
        a = b
    s_b, hb = roots[0], b
    while hb - a > rtol * hb:
        mid = 0.5 * (a + hb)
        s = _track(B0, Bs, rhos, s_b, mid)
        if s is None:  # tracking lost: fall back to the global abscissa
            if spectral_abscissa_sparse(system, mid) >= 0:
                hb = mid
            else:
                a = mid
            continue
        if s.real >= 0:
            hb, s_b = mid, s
        else:
            a = mid
    return float(0.5 * (a + hb))
