"""Helpers of the verification-core tests (importable; conftest.py holds fixtures only)."""

from __future__ import annotations

from fractions import Fraction

from lmicoop.verification import numbers as nb

BACKENDS = ["python"] + (["flint"] if nb.flint_available() else [])


def frac_inv(A: list[list[Fraction]]) -> list[list[Fraction]]:
    """Exact inverse by Gauss-Jordan (small matrices only)."""
    n = len(A)
    M = [
        list(map(Fraction, row)) + [Fraction(int(i == j)) for j in range(n)]
        for i, row in enumerate(A)
    ]
    for k in range(n):
        p = next(i for i in range(k, n) if M[i][k] != 0)
        M[k], M[p] = M[p], M[k]
        pk = M[k][k]
        M[k] = [x / pk for x in M[k]]
        for i in range(n):
            if i != k and M[i][k] != 0:
                f = M[i][k]
                M[i] = [a - f * b for a, b in zip(M[i], M[k])]
    return [row[n:] for row in M]


def frac_mul(A, B):
    return [[sum((a * b for a, b in zip(row, col)), Fraction(0)) for col in zip(*B)] for row in A]


def rational_orthogonal(S: list[list[int]]) -> list[list[Fraction]]:
    """Cayley transform Q = (I - K)(I + K)^{-1} of the skew part K of S (exactly orthogonal)."""
    n = len(S)
    K = [[Fraction(S[i][j] - S[j][i], 2) for j in range(n)] for i in range(n)]
    I = [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]
    IminusK = [[I[i][j] - K[i][j] for j in range(n)] for i in range(n)]
    IplusK = [[I[i][j] + K[i][j] for j in range(n)] for i in range(n)]
    return frac_mul(IminusK, frac_inv(IplusK))


def with_eigenvalues(lams: list[Fraction], S: list[list[int]]) -> list[list[Fraction]]:
    """Exact symmetric Q diag(lams) Q^T with rational orthogonal Q."""
    Q = rational_orthogonal(S)
    n = len(lams)
    QD = [[Q[i][j] * lams[j] for j in range(n)] for i in range(n)]
    QT = [list(r) for r in zip(*Q)]
    return frac_mul(QD, QT)
