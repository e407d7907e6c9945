"""Exact (non-conservative) analysis of linear systems with constant delays.

For ``x' = A0 x + sum_k A_k x(t - r_k h)`` (a
:class:`~lmicoop.delay.systems.DelaySystem` with constant delays) the
characteristic equation is

.. math::

    \\det \\Delta(s) = 0, \\qquad \\Delta(s) = sI - A_0 - \\sum_k A_k e^{-s r_k h}.

* :func:`rightmost_roots`: spectral collocation of the infinitesimal generator
  on Chebyshev points (Breda, Maset & Vermiglio, SIAM J. Sci. Comput. 27, 2005),
  each eigenvalue refined by Newton's method on ``det Delta(s)``.
* :func:`delay_crossings`, :func:`exact_delay_margin`,
  :func:`stability_windows`: imaginary-axis crossings ``s = j omega``.  For
  commensurate ratios (``r_k = m_k c`` with small integers ``m_k``) all
  crossings come from the unit-circle eigenvalues ``z = e^{-j omega c h}`` of the
  Kronecker-sum matrix polynomial ``z^m [B(z) (+) B(1/z)]``, ``B(z) = A0 +
  sum A_k z^{m_k}`` (Chen, Gu & Nett, Systems & Control Letters 26, 1995); for
  other ratios the phase ``phi = omega h`` is swept (frequency sweeping).  Each
  crossing ``(omega, phi)`` is refined by Newton's method, gives the delays
  ``h = (phi + 2 pi k)/(omega c)`` and a crossing direction
  ``sign Re ds/dh``.  Stability of each interval between crossings is decided
  by the rightmost root at its midpoint, so stability can be lost and regained.

These are numerical computations in floating point (not proofs); their role is
to measure how conservative a certificate is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.linalg as sla

from ..errors import InputValueError
from ..validation import check_scalar
from .systems import DelaySystem

__all__ = [
    "Crossing",
    "rightmost_roots",
    "spectral_abscissa",
    "delay_crossings",
    "exact_delay_margin",
    "stability_windows",
    "exact_gain_margin",
]


@dataclass(frozen=True)
class Crossing:
    """A root ``s = j omega`` of the characteristic equation at delay scale ``h``.

    ``direction`` is ``Re ds/dh`` at the crossing: positive means a pair of
    roots moves into the right half-plane as ``h`` grows.
    """

    h: float
    omega: float
    direction: float


def _check_system(system) -> DelaySystem:
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    return system


def _canonical(system: DelaySystem):
    B0, Bs, rhos = system.merged()
    return B0, list(Bs), list(rhos)


def _delta(B0, Bs, taus, s):
    D = s * np.eye(B0.shape[0]) - B0
    for B, t in zip(Bs, taus):
        D = D - B * np.exp(-s * t)
    return D


# ---------------------------------------------------------------------------
# rightmost roots: spectral collocation + Newton
# ---------------------------------------------------------------------------


def _cheb(M: int):
    """Chebyshev extremal points on [-1, 1] (x_0 = 1) and differentiation matrix."""
    x = np.cos(np.pi * np.arange(M + 1) / M)
    c = np.ones(M + 1)
    c[0] = c[-1] = 2.0
    c = c * (-1.0) ** np.arange(M + 1)
    X = np.tile(x, (M + 1, 1)).T
    dX = X - X.T
    D = np.outer(c, 1.0 / c) / (dX + np.eye(M + 1))
    D = D - np.diag(D.sum(axis=1))
    return x, D


def _lagrange_row(x, xs):
    """Values at ``xs`` of the Lagrange basis on the Chebyshev extremal points ``x``."""
    M = len(x) - 1
    w = (-1.0) ** np.arange(M + 1)
    w[0] *= 0.5
    w[-1] *= 0.5
    d = xs - x
    hit = np.isclose(d, 0.0, atol=1e-15)
    if np.any(hit):
        out = np.zeros(M + 1)
        out[np.argmax(hit)] = 1.0
        return out
    q = w / d
    return q / q.sum()


def _generator(B0, Bs, taus, M):
    n = B0.shape[0]
    tmax = max(taus)
    x, D = _cheb(M)
    A = np.zeros(((M + 1) * n, (M + 1) * n))
    Dth = (2.0 / tmax) * D
    A[n:, :] = np.kron(Dth[1:, :], np.eye(n))
    row0 = np.zeros((n, (M + 1) * n))
    row0[:, :n] += B0
    for B, t in zip(Bs, taus):
        ell = _lagrange_row(x, 2.0 * (-t) / tmax + 1.0)
        row0 += np.kron(ell[None, :], B)
    A[:n, :] = row0
    return A


def _newton_root(B0, Bs, taus, s0, *, maxit=50):
    n = B0.shape[0]
    s = complex(s0)
    for _ in range(maxit):
        D = _delta(B0, Bs, taus, s)
        Dp = np.eye(n, dtype=complex)
        for B, t in zip(Bs, taus):
            Dp = Dp + t * B * np.exp(-s * t)
        try:
            tr = np.trace(np.linalg.solve(D, Dp))
        except np.linalg.LinAlgError:
            return s, True
        if tr == 0 or not np.isfinite(tr):
            return s, False
        step = 1.0 / tr
        s = s - step
        if abs(step) <= 1e-14 * (1.0 + abs(s)):
            return s, True
    return s, abs(step) <= 1e-9 * (1.0 + abs(s))


def _nodes_for(B0, Bs, taus, nodes):
    if nodes is not None:
        if isinstance(nodes, bool) or not isinstance(nodes, int | np.integer) or nodes < 4:
            raise InputValueError(f"nodes must be an integer >= 4, got {nodes!r}")
        return int(nodes)
    bound = np.linalg.norm(B0, 2) + sum(np.linalg.norm(B, 2) for B in Bs)
    return int(min(160, max(24, math.ceil(0.5 * max(taus) * bound) + 24)))


def rightmost_roots(
    system: DelaySystem, h: float, *, count: int = 6, nodes: int | None = None,
    refine: bool = True,
) -> np.ndarray:
    """Rightmost characteristic roots at constant delays ``tau_k = r_k h``.

    Parameters
    ----------
    system : DelaySystem
    h : float
        Delay scale (``h = 0``: eigenvalues of ``A0 + sum A_k``).
    count : int
        How many roots to return (conjugates counted separately).
    nodes : int, optional
        Number ``M`` of Chebyshev intervals (default grows with ``h`` and the data norm).
    refine : bool
        Newton refinement on ``det Delta(s)`` (kept only when it converges nearby).

    Returns
    -------
    ndarray of complex
        Sorted by decreasing real part.

    References
    ----------
    D. Breda, S. Maset, R. Vermiglio, SIAM J. Sci. Comput. 27 (2005) 482-495.
    """
    system = _check_system(system)
    h = check_scalar(h, name="h", low=0.0)
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 1:
        raise InputValueError(f"count must be a positive integer, got {count!r}")
    comps = system.components()
    if len(comps) > 1:
        roots = np.concatenate([
            rightmost_roots(system.subsystem(c), h, count=count, nodes=nodes, refine=refine)
            for c in comps
        ])
        return roots[np.argsort(-roots.real, kind="stable")][:count]
    B0, Bs, rhos = _canonical(system)
    taus = [r * h for r in rhos]
    if h == 0.0 or not Bs:
        ev = np.linalg.eigvals(B0 + sum(Bs)) if Bs else np.linalg.eigvals(B0)
        return ev[np.argsort(-ev.real, kind="stable")][:count]
    M = _nodes_for(B0, Bs, taus, nodes)
    ev = np.linalg.eigvals(_generator(B0, Bs, taus, M))
    ev = ev[np.argsort(-ev.real, kind="stable")][: max(count + 4, 2 * count)]
    out = []
    for lam in ev:
        if refine:
            s, ok = _newton_root(B0, Bs, taus, lam)
            if ok and abs(s - lam) <= 1e-2 * (1.0 + abs(lam)):
                lam = s
        out.append(lam)
    out = np.array(out)
    return out[np.argsort(-out.real, kind="stable")][:count]


def spectral_abscissa(system: DelaySystem, h: float, *, nodes: int | None = None) -> float:
    """Largest real part of the characteristic roots at delay scale ``h``."""
    return float(rightmost_roots(system, h, count=1, nodes=nodes)[0].real)


# ---------------------------------------------------------------------------
# imaginary-axis crossings
# ---------------------------------------------------------------------------


def _commensurate(rhos, max_den=64, max_m=12):
    """``rho_k = m_k c`` with integers ``m_k`` (gcd 1), or None."""
    fr = []
    for r in rhos:
        f = Fraction(r).limit_denominator(max_den)
        if abs(float(f) - r) > 1e-12 * max(1.0, r):
            return None
        fr.append(f)
    L = 1
    for f in fr:
        L = L * f.denominator // math.gcd(L, f.denominator)
    ints = [int(f * L) for f in fr]
    g = 0
    for i in ints:
        g = math.gcd(g, i)
    m = [i // g for i in ints]
    if max(m) > max_m:
        return None
    return Fraction(g, L), m


def _refine_crossing(B0, Bs, expo, omega, phi, maxit=60):
    """Newton on ``det(j omega I - B0 - sum B_k e^{-j e_k phi}) = 0`` in real (omega, phi)."""
    n = B0.shape[0]
    for _ in range(maxit):
        D = 1j * omega * np.eye(n) - B0
        Dphi = np.zeros((n, n), dtype=complex)
        for B, e in zip(Bs, expo):
            E = B * np.exp(-1j * e * phi)
            D = D - E
            Dphi = Dphi + 1j * e * E
        try:
            t_om = np.trace(np.linalg.solve(D, 1j * np.eye(n)))
            t_ph = np.trace(np.linalg.solve(D, Dphi))
        except np.linalg.LinAlgError:
            return omega, phi, True
        J = np.array([[t_om.real, t_ph.real], [t_om.imag, t_ph.imag]])
        try:
            d = np.linalg.solve(J, np.array([-1.0, 0.0]))
        except np.linalg.LinAlgError:
            return omega, phi, False
        if not np.all(np.isfinite(d)):
            return omega, phi, False
        omega, phi = omega + d[0], phi + d[1]
        if abs(d[0]) <= 1e-14 * (1 + abs(omega)) and abs(d[1]) <= 1e-14 * (1 + abs(phi)):
            return omega, phi, True
    D = 1j * omega * np.eye(n) - B0 - sum(B * np.exp(-1j * e * phi) for B, e in zip(Bs, expo))
    sv = np.linalg.svd(D, compute_uv=False)
    return omega, phi, sv[-1] <= 1e-9 * max(1.0, sv[0])


def _pencil_candidates(B0, Bs, m):
    """Unit-circle solutions ``z`` of ``det z^M [B(z) (+) B(1/z)] = 0`` (Chen-Gu-Nett)."""
    n = B0.shape[0]
    I = np.eye(n)
    M = max(m)
    d = 2 * M
    C = [np.zeros((n * n, n * n)) for _ in range(d + 1)]
    C[M] += np.kron(B0, I) + np.kron(I, B0)
    for B, mk in zip(Bs, m):
        C[M + mk] += np.kron(B, I)
        C[M - mk] += np.kron(I, B)
    N = n * n
    A = np.zeros((d * N, d * N))
    Bm = np.eye(d * N)
    for i in range(d - 1):
        A[i * N:(i + 1) * N, (i + 1) * N:(i + 2) * N] = np.eye(N)
    for i in range(d):
        A[(d - 1) * N:, i * N:(i + 1) * N] = -C[i]
    Bm[(d - 1) * N:, (d - 1) * N:] = C[d]
    alpha, beta = sla.eig(A, Bm, right=False, homogeneous_eigvals=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = alpha / beta
    z = z[np.isfinite(z)]
    return z[np.abs(np.abs(z) - 1.0) < 1e-6]


def _families_commensurate(B0, Bs, c, m, scale):
    """Crossing families ``(omega, theta)``: ``h = (theta + 2 pi k) / (omega c)``."""
    fam = []
    tol = 1e-6 * scale
    for z in _pencil_candidates(B0, Bs, m):
        z = z / abs(z)
        theta = (-np.angle(z)) % (2 * np.pi)
        Bz = B0 + sum(B * z**mk for B, mk in zip(Bs, m))
        for lam in np.linalg.eigvals(Bz):
            if abs(lam.real) < 1e-4 * scale and lam.imag > tol:
                om, th, ok = _refine_crossing(B0, Bs, m, lam.imag, theta)
                if ok and om > tol:
                    th = th % (2 * np.pi)
                    if not any(abs(om - o) < 1e-7 * (1 + om) and
                               abs(np.angle(np.exp(1j * (th - t)))) < 1e-7 for o, t in fam):
                        fam.append((float(om), float(th)))
    return fam


def _families_sweep(B0, Bs, rhos, phi_max, scale, npts=None):
    """Frequency sweeping over ``phi = omega h`` for incommensurate ratios."""
    from scipy.optimize import linear_sum_assignment

    if npts is None:
        npts = int(min(200_000, max(4000, 200 * phi_max * max(rhos))))
    phis = np.linspace(0.0, phi_max, npts)
    tol = 1e-6 * scale

    def eig(phi):
        return np.linalg.eigvals(B0 + sum(B * np.exp(-1j * r * phi) for B, r in zip(Bs, rhos)))

    prev = eig(phis[0])
    fam = []
    for phi in phis[1:]:
        cur = eig(phi)
        cost = np.abs(prev[:, None] - cur[None, :])
        r, c = linear_sum_assignment(cost)
        cur = cur[c[np.argsort(r)]]
        for a, b in zip(prev, cur):
            if np.sign(a.real) != np.sign(b.real) and 0.5 * (a.imag + b.imag) > tol:
                w = a.real / (a.real - b.real)
                om0 = (1 - w) * a.imag + w * b.imag
                ph0 = phi - (1 - w) * (phis[1] - phis[0])
                om, ph, ok = _refine_crossing(B0, Bs, rhos, om0, ph0)
                if ok and om > tol and ph >= 0 and not any(
                    abs(om - o) < 1e-7 * (1 + om) and abs(ph - p) < 1e-7 * (1 + ph)
                    for o, p in fam
                ):
                    fam.append((float(om), float(ph)))
        prev = cur
    return fam


def _direction(B0, Bs, rhos, omega, h):
    """``Re ds/dh`` at the root ``s = j omega`` (simple-root formula)."""
    s = 1j * omega
    taus = [r * h for r in rhos]
    D = _delta(B0, Bs, taus, s)
    U, sv, Vh = np.linalg.svd(D)
    u, v = U[:, -1], Vh[-1].conj()
    Dh = sum(B * s * r * np.exp(-s * r * h) for B, r in zip(Bs, rhos))
    Ds = np.eye(B0.shape[0]) + sum(B * r * h * np.exp(-s * r * h) for B, r in zip(Bs, rhos))
    den = u.conj() @ Ds @ v
    if abs(den) < 1e-14:
        return float("nan")
    return float((-(u.conj() @ Dh @ v) / den).real)


def _crossings(system: DelaySystem, h_max: float) -> list[Crossing]:
    comps = system.components()
    if len(comps) > 1:
        out = [c for part in comps for c in _crossings(system.subsystem(part), h_max)]
        out.sort(key=lambda c: c.h)
        return out
    B0, Bs, rhos = _canonical(system)
    if not Bs:
        return []
    scale = system.scale
    comm = _commensurate(rhos)
    size_ok = comm is not None and 2 * max(comm[1]) * system.n**2 <= 3000
    out = []
    if size_ok:
        c, m = comm
        cf = float(c)
        for om, th in _families_commensurate(B0, Bs, c, m, scale):
            k = 0
            while True:
                h = (th + 2 * np.pi * k) / (om * cf)
                k += 1
                if h <= 1e-12:
                    continue
                if h > h_max:
                    break
                out.append(Crossing(float(h), om, _direction(B0, Bs, rhos, om, h)))
    else:
        wmax = np.linalg.norm(B0, 2) + sum(np.linalg.norm(B, 2) for B in Bs)
        for om, ph in _families_sweep(B0, Bs, rhos, wmax * h_max, scale):
            h = ph / om
            if 1e-12 < h <= h_max:
                out.append(Crossing(float(h), om, _direction(B0, Bs, rhos, om, h)))
    out.sort(key=lambda c: c.h)
    return out


def delay_crossings(system: DelaySystem, h_max: float) -> list[Crossing]:
    """All imaginary-axis crossings ``s = j omega`` (``omega > 0``) with ``0 < h <= h_max``.

    References
    ----------
    J. Chen, G. Gu, C. N. Nett, Systems & Control Letters 26 (1995) 107-117.
    """
    system = _check_system(system)
    h_max = check_scalar(h_max, name="h_max", low=0.0, strict_low=True)
    return _crossings(system, h_max)


def _delay_free_stable(system: DelaySystem) -> bool:
    ev = np.linalg.eigvals(system.delay_free_matrix())
    return bool(np.max(ev.real) < -1e-12 * system.scale)


def _singular_at_zero(system: DelaySystem) -> bool:
    sv = np.linalg.svd(system.delay_free_matrix(), compute_uv=False)
    return bool(sv[-1] <= 1e-12 * max(1.0, sv[0]))


def _first_horizon(system: DelaySystem) -> float | None:
    """A horizon containing the first crossing of every family (commensurate case)."""
    comps = system.components()
    if len(comps) > 1:
        hs = [_first_horizon(system.subsystem(c)) for c in comps]
        return None if any(v is None for v in hs) else max(hs)
    B0, Bs, rhos = _canonical(system)
    comm = _commensurate(rhos)
    if comm is None or 2 * max(comm[1]) * system.n**2 > 3000:
        return None
    c, m = comm
    fam = _families_commensurate(B0, Bs, c, m, system.scale)
    if not fam:
        return 0.0
    return max((th + 2 * np.pi) / (om * float(c)) for om, th in fam)


def exact_delay_margin(system: DelaySystem, *, h_max: float | None = None) -> float:
    """First constant delay scale ``h`` at which stability is lost.

    Returns ``0.0`` when ``A0 + sum A_k`` is not Hurwitz (unstable already for
    small delays), ``inf`` when no crossing destabilises the system.  For
    commensurate ratios the search is over all ``h``; otherwise (frequency
    sweeping) over ``h <= h_max`` (default 100).

    Examples
    --------
    >>> from lmicoop.delay.systems import DelaySystem
    >>> sys = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    >>> round(exact_delay_margin(sys), 6)
    6.172581
    """
    system = _check_system(system)
    if not _delay_free_stable(system):
        return 0.0
    horizon = _first_horizon(system)
    if horizon is None:
        horizon = 100.0 if h_max is None else check_scalar(h_max, name="h_max", low=0.0,
                                                            strict_low=True)
    elif horizon == 0.0:
        return float("inf")
    for cr in _crossings(system, max(horizon, 1e-9)):
        after = cr.h * (1 + 1e-6) + 1e-9
        if cr.direction > 1e-9 or spectral_abscissa(system, after) > 0:
            return float(cr.h)
    return float("inf")


def stability_windows(system: DelaySystem, h_max: float) -> list[tuple[float, float]]:
    """Intervals of ``h in [0, h_max]`` where the system is exponentially stable.

    The crossings of :func:`delay_crossings` split ``[0, h_max]``; each piece is
    classified by the real part of its rightmost root at the midpoint, and
    adjacent stable pieces are merged.  An interval's ends are crossing delays
    (where a root sits on the imaginary axis), ``0`` or ``h_max``.

    Examples
    --------
    >>> from lmicoop.delay.systems import DelaySystem
    >>> sys = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    >>> [(round(a, 4), round(b, 4)) for a, b in stability_windows(sys, 10.0)]
    [(0.0, 6.1726)]
    """
    system = _check_system(system)
    h_max = check_scalar(h_max, name="h_max", low=0.0, strict_low=True)
    if _singular_at_zero(system):
        return []
    cuts = sorted({c.h for c in _crossings(system, h_max) if c.h < h_max})
    if len(cuts) > 400:
        raise InputValueError(
            f"{len(cuts)} crossings below h_max = {h_max}: choose a smaller h_max"
        )
    pts = [0.0] + cuts + [h_max]
    windows: list[list[float]] = []
    for a, b in zip(pts[:-1], pts[1:]):
        if b - a <= 0:
            continue
        if a == 0.0:
            stable = _delay_free_stable(system) and spectral_abscissa(
                system, min(0.5 * b, 1e-6 * max(b, 1.0))) < 0
        else:
            stable = spectral_abscissa(system, 0.5 * (a + b)) < 0
        if stable:
            if windows and windows[-1][1] == a:
                windows[-1][1] = b
            else:
                windows.append([a, b])
    return [(float(a), float(b)) for a, b in windows]


def exact_gain_margin(
    builder, h: float, *, mu_max: float, mu_min: float | None = None, grid: int = 60,
    rtol: float = 1e-6,
) -> float:
    """Largest ``mu`` such that ``builder(mu')`` is stable at delay scale ``h`` for all
    ``mu' in [mu_min, mu]`` (grid scan of the spectral abscissa, then bisection).

    Returns ``0.0`` when ``builder(mu_min)`` is not stable and ``mu_max`` when no
    loss of stability is seen up to ``mu_max``.  A numerical measurement (the
    grid may step over a narrow unstable gap), used to rate certificates of
    :func:`lmicoop.delay.lk.certify_max_gain`.
    """
    h = check_scalar(h, name="h", low=0.0)
    mu_max = check_scalar(mu_max, name="mu_max", low=0.0, strict_low=True)
    mu_min = 1e-3 * mu_max if mu_min is None else check_scalar(
        mu_min, name="mu_min", low=0.0, strict_low=True)
    if not mu_min < mu_max:
        raise InputValueError(f"need mu_min < mu_max, got [{mu_min}, {mu_max}]")

    def stable(mu):
        system = builder(mu)
        if not isinstance(system, DelaySystem):
            raise InputValueError(f"builder({mu:g}) did not return a DelaySystem")
        return spectral_abscissa(system, h) < 0

    if not stable(mu_min):
        return 0.0
    mus = np.linspace(mu_min, mu_max, max(2, int(grid)))
    a = mu_min
    for b in mus[1:]:
        if not stable(b):
            while b - a > rtol * b:
                mid = 0.5 * (a + b)
                a, b = (mid, b) if stable(mid) else (a, mid)
            return float(a)
        a = b
    return float(mu_max)
