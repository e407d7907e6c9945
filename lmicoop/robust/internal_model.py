"""The p-copy internal model ``(T1, T2)`` of the exosystem (thesis eq. (3.5), Remark 3.4.1).

``T1 = blkdiag(gamma, ..., gamma)`` and ``T2 = blkdiag(beta, ..., beta)`` (``p`` copies),
where ``(gamma, beta)`` is the controllable companion pair whose characteristic
polynomial is the *minimal* polynomial of ``S``.  The minimal polynomial is computed
exactly with sympy: every entry of ``S`` is read as the rational its shortest decimal
representation spells (``0.1`` is ``1/10``), the characteristic polynomial is factored
over the rationals and each factor's exponent is lowered while the product still
annihilates ``S``.

The checks of Remark 3.4.1 live here too: the rank condition (3.7) at every
eigenvalue of ``T1`` and the stabilizability of the augmented pair::

    ( [[A_i, 0], [T2 C_i, T1]],  [[B_i], [T2 D_i]] )
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import sympy as sp

from ..corp.checks import RANK_TOL, CheckItem, _fmt, pbh_defects
from ..errors import AssumptionError, InputValueError
from ..model.systems import Agent
from ..validation import check_matrix

__all__ = [
    "InternalModel",
    "rational_matrix",
    "minimal_polynomial",
    "exosystem_spectrum_on_axis",
    "require_marginal_spectrum",
    "internal_model",
    "augmented_pair",
    "rank_condition_defects",
    "internal_model_checks",
]

_S = sp.Symbol("s")


@dataclass(frozen=True, eq=False)
class InternalModel:
    """A p-copy internal model ``(T1, T2)`` of ``S`` (eq. (3.5)).

    Attributes
    ----------
    coefficients : tuple of Fraction
        ``(c_0, ..., c_{d-1})`` of the monic minimal polynomial
        ``m(s) = s^d + c_{d-1} s^{d-1} + ... + c_0`` of ``S`` (exact).
    factors : tuple of (str, int)
        Irreducible factors of ``m`` over the rationals with their exponents.
    gamma : ndarray, shape (d, d)
        Companion matrix: ones on the superdiagonal, last row ``-c``.
    beta : ndarray, shape (d, 1)
        Last unit vector, so ``(gamma, beta)`` is controllable.
    p : int
        Number of copies (the dimension of the regulated output).
    T1, T2 : ndarray
        ``I_p kron gamma`` (``p d x p d``) and ``I_p kron beta`` (``p d x p``).
    """

    coefficients: tuple
    factors: tuple
    gamma: np.ndarray
    beta: np.ndarray
    p: int
    T1: np.ndarray
    T2: np.ndarray

    @property
    def degree(self) -> int:
        """Degree ``d`` of the minimal polynomial."""
        return len(self.coefficients)

    @property
    def nz(self) -> int:
        """Dimension ``n_z = p d`` of the internal-model state ``z_i``."""
        return self.p * self.degree

    @property
    def polynomial(self) -> str:
        """The minimal polynomial as text, e.g. ``"s**4 + 5*s**2 + 4"``."""
        expr = _S ** self.degree + sum(sp.Rational(c.numerator, c.denominator) * _S**k
                                       for k, c in enumerate(self.coefficients))
        return str(sp.expand(expr))

    def annihilation_residual(self, S: np.ndarray) -> float:
        """Frobenius norm of ``m(S)`` in floating point (0 up to rounding)."""
        S = np.asarray(S, dtype=float)
        q = S.shape[0]
        acc = np.linalg.matrix_power(S, self.degree)
        for k, c in enumerate(self.coefficients):
            acc = acc + float(c) * np.linalg.matrix_power(S, k) if k else acc + float(c) * np.eye(q)
        return float(np.linalg.norm(acc))

    def __repr__(self) -> str:
        return f"InternalModel(p={self.p}, minimal polynomial {self.polynomial}, nz={self.nz})"


def rational_matrix(S) -> sp.Matrix:
    """``S`` as an exact sympy matrix; a float entry is read as the rational its ``repr`` spells."""
    S = check_matrix(S, name="S", square=True, allow_empty=False)
    return sp.Matrix(S.shape[0], S.shape[1],
                     [sp.Rational(repr(float(x))) for x in S.ravel()])


def _poly_at_matrix(poly: sp.Poly, M: sp.Matrix) -> sp.Matrix:
    """Horner evaluation of ``poly`` at the square matrix ``M`` (exact)."""
    n = M.shape[0]
    acc = sp.zeros(n, n)
    for c in poly.all_coeffs():
        acc = acc * M + c * sp.eye(n)
    return acc


def minimal_polynomial(S) -> tuple[tuple, tuple]:
    """Exact monic minimal polynomial of ``S`` over the rationals.

    Returns
    -------
    coefficients : tuple of Fraction
        ``(c_0, ..., c_{d-1})`` with ``m(s) = s^d + sum_k c_k s^k``.
    factors : tuple of (str, int)
        Irreducible factors and their exponents in ``m``.
    """
    M = rational_matrix(S)
    char = M.charpoly(_S)
    _, facs = sp.factor_list(char.as_expr(), _S)
    polys = [[sp.Poly(f, _S), k] for f, k in facs]
    for entry in polys:
        while entry[1] > 1:
            entry[1] -= 1
            prod = sp.Poly(1, _S)
            for f, k in polys:
                prod = prod * f**k
            if not _poly_at_matrix(prod, M).is_zero_matrix:
                entry[1] += 1
                break
    m = sp.Poly(1, _S)
    for f, k in polys:
        m = m * f**k
    m = m.monic()
    coeffs = m.all_coeffs()[::-1]  # c_0 .. c_d (c_d = 1)
    frac = tuple(Fraction(int(sp.fraction(c)[0]), int(sp.fraction(c)[1])) for c in coeffs[:-1])
    factors = tuple((str(f.as_expr()), int(k)) for f, k in polys)
    return frac, factors


def exosystem_spectrum_on_axis(S) -> tuple[bool, list]:
    """Exact test of Assumption 2.3.1: every root of the minimal polynomial is imaginary.

    With ``m(j w) = P(w) + j Q(w)`` (real rational polynomials), the distinct roots of
    ``m`` on the imaginary axis are the distinct real roots of ``gcd(P, Q)``; all roots
    lie on the axis iff their number equals the degree of the square-free part of ``m``.

    Returns
    -------
    ok : bool
    off_axis : list of complex
        Eigenvalues (floating approximations) off the imaginary axis, for messages.
    """
    coeffs, _ = minimal_polynomial(S)
    d = len(coeffs)
    m = sp.Poly([1] + [sp.Rational(c.numerator, c.denominator) for c in coeffs[::-1]], _S)
    w = sp.Symbol("w", real=True)
    val = sp.expand(m.as_expr().subs(_S, sp.I * w))
    P = sp.Poly(sp.re(val), w)
    Q = sp.Poly(sp.im(val), w)
    g = sp.gcd(P, Q)
    sqf = sp.Poly(sp.sqf_part(m.as_expr()), _S)
    n_axis = 0 if g.degree() <= 0 else sp.Poly(sp.sqf_part(g.as_expr()), w).count_roots()
    ok = n_axis == sqf.degree()
    off = []
    if not ok:
        roots = np.roots([1.0] + [float(c) for c in coeffs[::-1]]) if d else np.array([])
        off = [complex(r) for r in roots if abs(r.real) > 1e-9 * max(1.0, abs(r))]
    return ok, off


def require_marginal_spectrum(S) -> None:
    """Raise :class:`AssumptionError` unless Assumption 2.3.1 holds (exact test)."""
    ok, off = exosystem_spectrum_on_axis(S)
    if not ok:
        lst = ", ".join(sorted({_fmt(z) for z in off}))
        raise AssumptionError(
            f"Assumption 2.3.1 fails: eigenvalue(s) {lst} of S are off the imaginary axis "
            "(exact test on the minimal polynomial)"
        )


def internal_model(S, p: int = 1) -> InternalModel:
    """The p-copy internal model ``(T1, T2)`` of ``S`` (eq. (3.5)).

    Parameters
    ----------
    S : array_like, shape (q, q)
        Exosystem matrix (eq. (2.2)).
    p : int
        Number of copies, the dimension of the regulated output ``e_i``.

    Returns
    -------
    InternalModel
        ``gamma`` is the companion matrix of the minimal polynomial of ``S`` (so
        its characteristic polynomial *is* that minimal polynomial), ``beta`` the
        last unit vector; ``(gamma, beta)`` is controllable by construction.

    Examples
    --------
    >>> import numpy as np
    >>> S = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]])
    >>> internal_model(S).polynomial
    's**4 + 5*s**2 + 4'
    """
    if isinstance(p, bool) or not isinstance(p, int | np.integer) or p < 1:
        raise InputValueError(f"the number of copies p must be a positive integer, got {p!r}")
    p = int(p)
    coeffs, factors = minimal_polynomial(S)
    d = len(coeffs)
    gamma = np.zeros((d, d))
    if d > 1:
        gamma[:-1, 1:] = np.eye(d - 1)
    gamma[-1, :] = [-float(c) + 0.0 for c in coeffs]
    beta = np.zeros((d, 1))
    beta[-1, 0] = 1.0
    T1 = np.kron(np.eye(p), gamma)
    T2 = np.kron(np.eye(p), beta)
    for M in (gamma, beta, T1, T2):
        M.setflags(write=False)
    return InternalModel(coefficients=coeffs, factors=factors, gamma=gamma, beta=beta, p=p,
                         T1=T1, T2=T2)


def augmented_pair(agent: Agent, im: InternalModel) -> tuple[np.ndarray, np.ndarray]:
    """The augmented pair of Remark 3.4.1: ``([[A, 0], [T2 C, T1]], [[B], [T2 D]])``."""
    if agent.p != im.p:
        raise InputValueError(
            f"the internal model has p = {im.p} copies but the agent's regulated output has "
            f"dimension {agent.p}"
        )
    n, nz = agent.n, im.nz
    Aa = np.block([[agent.A, np.zeros((n, nz))], [im.T2 @ agent.C, im.T1]])
    Ba = np.vstack([agent.B, im.T2 @ agent.D])
    return Aa, Ba


def rank_condition_defects(agent: Agent, im: InternalModel) -> list:
    """Eigenvalues ``lambda`` of ``T1`` where ``rank [A - lambda I, B; C, D] < n + p`` (3.7)."""
    n, p = agent.n, agent.p
    lams = np.roots([1.0] + [float(c) for c in im.coefficients[::-1]])
    bad = []
    for lam in lams:
        if any(abs(lam - b) < 1e-9 * max(1.0, abs(b)) for b in bad):
            continue
        M = np.block([[agent.A - lam * np.eye(n), agent.B], [agent.C, agent.D]])
        s = np.linalg.svd(M, compute_uv=False)
        scale = max(1.0, float(s[0])) if s.size else 1.0
        if int(np.sum(s > RANK_TOL * scale)) < n + p:
            bad.append(complex(lam))
    return bad


def internal_model_checks(agents, ims) -> list:
    """Check items of Remark 3.4.1 for every agent: rank (3.7) and the augmented pair.

    Parameters
    ----------
    agents : sequence of Agent
    ims : sequence of InternalModel, one per agent

    Returns
    -------
    list of CheckItem
        ``"rank condition (3.7) at the internal-model modes"`` and
        ``"augmented pair stabilizable"``.
    """
    bad_rank, bad_aug = [], []
    for i, (ag, im) in enumerate(zip(agents, ims), start=1):
        if ag.m < ag.p:
            bad_rank.append(f"agent {i} has m = {ag.m} inputs for p = {ag.p} regulated outputs "
                            "(3.7 needs m >= p)")
        else:
            d = rank_condition_defects(ag, im)
            if d:
                bad_rank.append(
                    f"agent {i}: rank [A-lam I, B; C, D] < n+p = {ag.n + ag.p} at lam = "
                    f"{', '.join(_fmt(z) for z in d)} (a transmission zero at an internal-model "
                    "mode)")
        Aa, Ba = augmented_pair(ag, im)
        d = pbh_defects(Aa, Ba, side="input", unstable_only=True)
        if d:
            bad_aug.append(f"agent {i} at mode(s) {', '.join(_fmt(z) for z in d)}")
    items = [
        CheckItem("rank condition (3.7) at the internal-model modes", "Remark 3.4.1, eq. (3.7)",
                  not bad_rank, "; ".join(bad_rank)),
        CheckItem("augmented pair stabilizable", "Remark 3.4.1 (Lemma 1.26 of [23])",
                  not bad_aug,
                  "" if not bad_aug else
                  "([[A, 0], [T2 C, T1]], [[B], [T2 D]]) is not stabilizable: "
                  + "; ".join(bad_aug) + " — no K1, K2 can make A_nc (3.8) Hurwitz"),
    ]
    return items
