"""An independent derivation of the constant-delay margin (numpy/scipy only, no lmicoop).

For ``x'(t) = A0 x(t) + sum_k A_k x(t - r_k h)`` with commensurate ratios ``r_k = p_k b``
(``p_k`` integers), a root ``s = i w`` of the characteristic equation means that
``z = e^{-i w b h}`` (on the unit circle) makes ``i w`` an eigenvalue of
``M(z) = A0 + sum_k A_k z^{p_k}``.  The matrices are real, so ``-i w`` is then an eigenvalue
of ``M(conj z) = M(1/z)``, and ``0`` an eigenvalue of the Kronecker sum
``M(z) (+) M(1/z) = M(z) (x) I + I (x) M(1/z)``.  Multiplied by ``z^P`` (``P = max p_k``)
that is a polynomial eigenvalue problem in ``z`` of size ``n^2`` and degree ``2P``: its
unit-modulus eigenvalues are every candidate ``z`` (Chen, Gu & Nett 1995), no frequency scan.
For each, ``w`` is read off the imaginary-axis eigenvalues of ``M(z)`` and
``h = (-arg z mod 2 pi) / (w b)``.  The smallest ``h`` is where a root first reaches the
imaginary axis: the system (stable at ``h = 0``) is *not* exponentially stable there, so a
sound certificate of stability for the constant delays ``tau_k = r_k h`` must certify a
delay scale below it.
"""

from __future__ import annotations

from fractions import Fraction
from math import gcd

import numpy as np
from scipy.linalg import eig


def _base(ratios):
    fr = [Fraction(r).limit_denominator(1000) for r in ratios]
    den = int(np.lcm.reduce([f.denominator for f in fr]))
    nums = [int(f * den) for f in fr]
    g = 0
    for v in nums:
        g = gcd(g, v)
    return g / den, [v // g for v in nums]


def _poly_eig(D):
    """Finite eigenvalues z of sum_j D_j z^j (companion pencil)."""
    m = D[0].shape[0]
    P = len(D) - 1
    A = np.zeros((m * P, m * P))
    B = np.eye(m * P)
    for j in range(P - 1):
        A[j * m:(j + 1) * m, (j + 1) * m:(j + 2) * m] = np.eye(m)
    for j in range(P):
        A[(P - 1) * m:, j * m:(j + 1) * m] = -D[j]
    B[(P - 1) * m:, (P - 1) * m:] = D[P]
    z = eig(A, B, right=False)
    return z[np.isfinite(z)]


def first_crossing_delay(A0, Ad, ratios=None, *, tol=1e-7):
    """Smallest ``h > 0`` at which ``x' = A0 x + sum A_k x(t - r_k h)`` has a root on the
    imaginary axis (``inf`` if none): an upper bound on any sound certified delay scale."""
    A0 = np.asarray(A0, dtype=float)
    Ad = [np.asarray(A, dtype=float) for A in Ad]
    ratios = [1.0] * len(Ad) if ratios is None else list(ratios)
    b, powers = _base(ratios)
    n, P = A0.shape[0], max(powers)
    C = [np.zeros((n, n)) for _ in range(P + 1)]
    C[0] += A0
    for A, p in zip(Ad, powers):
        C[p] += A
    eye = np.eye(n)
    D = [np.zeros((n * n, n * n)) for _ in range(2 * P + 1)]
    for p in range(P + 1):
        D[P + p] += np.kron(C[p], eye)
        D[P - p] += np.kron(eye, C[p])
    scale = 1 + sum(np.linalg.norm(Cp, 2) for Cp in C)
    best = np.inf
    for z in _poly_eig(D):
        if abs(abs(z) - 1) > 1e-6:
            continue
        z = z / abs(z)
        M = sum(Cp * z**p for p, Cp in enumerate(C))
        for lam in np.linalg.eigvals(M):
            if abs(lam.real) < tol * scale and lam.imag > tol * scale:
                w = lam.imag
                best = min(best, ((-np.angle(z)) % (2 * np.pi)) / (w * b))
    return best
