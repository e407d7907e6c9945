"""Lyapunov–Krasovskii LMI certificates for linear delay systems.

For a :class:`~lmicoop.delay.systems.DelaySystem`
``x' = A0 x + sum_k A_k x(t - tau_k(t))`` this module finds the largest delay
scale ``h`` (:func:`certify_max_delay`) or the largest gain ``mu`` of a family
(:func:`certify_max_gain`) for which a Lyapunov–Krasovskii (LK) LMI is
feasible **and** its solution passes a solver-free re-check.

Methods
-------
Constant delays (``variation="constant"``), any number ``K`` of delays:
    the delays ``tau_k = r_k h`` are sorted, ``0 < tau_(1) < ... < tau_(J)``,
    and every segment ``[t - tau_(j), t - tau_(j-1)]`` carries the terms
    ``int x'S_j x`` and ``delta_j int int x'R_j x'`` of the LK functional,
    bounded by the Bessel–Legendre inequality of order ``N`` (Seuret &
    Gouaisbaut, SCL 2015, Theorem 1, generalised segment-wise).  ``N = 0`` is
    the Jensen-based condition (Gu, Kharitonov & Chen 2003; the delay-dependent
    bound of Fridman & Shaked 2002), ``N = 1`` the Wirtinger-based condition
    (Seuret & Gouaisbaut, Automatica 2013).
Time-varying delays (``"rate"``: ``tau_k' <= d``; ``"fast"``: no rate bound),
any ``K``, ``tau_k(t) in [r_k h_min, r_k h]``:
    ``V = x'Px + sum_k [int_{t-tau_k}^{t-hm_k} x'Q1_k x (rate only)
    + int_{t-hM_k}^{t-hm_k} x'Q2_k x + int_{t-hm_k}^t x'U_k x
    + hm_k int int x'R1_k x' + (hM_k - hm_k) int int x'R2_k x']``
    with the Jensen or Wirtinger inequality on each piece and the reciprocally
    convex combination (Park, Ko & Jeong, Automatica 2011) on the varying
    segment ``[t - hM_k, t - hm_k]``.

Every certified point carries its evidence: the decision matrices and each LMI
as an expression tree over named matrices (system data ``A0, A1, ...`` and the
decision matrices; delays enter through ``scale`` factors holding exact number
strings), so an independent checker can rebuild the LMI from stored data.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ..errors import InputValueError
from ..validation import check_scalar
from ..verification import expr as E
from ..verification import expr_float as EF
from ..verification.exact_matrix import ExactMatrix
from .systems import DelaySystem, check_variation

__all__ = ["METHODS", "delay_lmi_program"]


#: LK methods.
METHODS = ("auto", "jensen", "wirtinger", "bessel-legendre")


REFERENCES = {
    ("constant", 0): "Jensen-based LK condition (Gu, Kharitonov & Chen 2003; Fridman & Shaked "
    "2002), Bessel-Legendre order N=0",
    ("constant", 1): "Wirtinger-based LK condition (Seuret & Gouaisbaut, Automatica 49, 2013), "
    "Bessel-Legendre order N=1",
    ("constant", None): "Bessel-Legendre LK hierarchy (Seuret & Gouaisbaut, Systems & Control "
    "Letters 81, 2015, Theorem 1)",
    ("varying", "jensen"): "Jensen inequality with reciprocally convex combination (Park, Ko & "
    "Jeong, Automatica 47, 2011)",
    ("varying", "wirtinger"): "Wirtinger inequality (Seuret & Gouaisbaut 2013) with reciprocally "
    "convex combination (Park, Ko & Jeong 2011)",
}


# ---------------------------------------------------------------------------
# expression trees (the format of lmicoop.claims.Constraint.expr)
# ---------------------------------------------------------------------------


def _num(x) -> str:
    """Exact number string: a float as ``float.hex``, other rationals as ``p/q``."""
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    fr = Fraction(x)
    if fr.denominator == 1:
        return str(fr.numerator)
    f = float(fr)
    if Fraction(f) == fr:
        return f.hex()
    return f"{fr.numerator}/{fr.denominator}"


def _sum(args):
    args = list(args)
    return args[0] if len(args) == 1 else E.add(*args)


def _scaled(f, a):
    return E.scale(_num(f), a)


def evaluate_expr(tree: dict, values: dict) -> np.ndarray:
    """Value of an expression tree for float matrices ``values`` (name -> array).

    The floating-point evaluator of :mod:`lmicoop.verification.expr`
    (:func:`~lmicoop.verification.expr_float.eval_float`) without its error bound.
    """
    env = {k: ExactMatrix.from_floats(np.atleast_2d(np.asarray(v, dtype=float)))
           for k, v in values.items()}
    return EF.eval_float(tree, env)[0]


# ---------------------------------------------------------------------------
# constant matrices known numerically (by powers of g) and as trees; LMI terms
# ---------------------------------------------------------------------------
#
# Every builder works with one scalar ``g``: ``g = h`` (constant delays, and
# time-varying delays with h_min = 0) or ``g = h - h_min``.  All delays and
# segment lengths are ``c * g`` (or constants ``r * h_min``) with ``c`` an exact
# rational made from the ratios, so each LMI is ``sum_p g^p F_p(X)`` with
# constant ``F_p``.  The numeric side keeps the ``F_p`` (solver: cvxpy Parameters
# for ``g^p``, compiled once per search); the tree side writes ``g^p`` as
# ``kron(g, ...)`` over the named 1x1 matrix ``h`` of the certificate, so the
# checked LMI is the one at the stored ``h``.  LMIs with ``1/g`` terms are
# multiplied by ``g`` (``shift = 1``): the tree holds ``g * Phi``, the solver
# sees ``Phi``.


class _Ctx:
    """The scalar ``g`` of a builder: exact value and tree (over the 1x1 matrix ``h``)."""

    def __init__(self, h: float, h_min: float = 0.0, alpha: float = 0.0):
        self.h = float(h)
        self.h_min = float(h_min)
        #: decay rate of an exponentially weighted functional (0: none); the trees read it as
        #: the stored 1x1 matrix ``alpha``
        self.alpha = float(alpha)
        self.g = Fraction(self.h) - Fraction(self.h_min)
        if self.g <= 0:
            raise InputValueError(f"need h > h_min, got h = {h}, h_min = {h_min}")
        self.gf = float(self.g)
        base = E.mat("h")
        self.gtree = base if self.h_min == 0 else {
            "op": "sub", "args": [base, _scaled(Fraction(self.h_min), E.eye(1))]}

    def gpow(self, p: int):
        if p < 1:
            raise ValueError("gpow needs p >= 1")
        return self.gtree if p == 1 else E.matmul(*[self.gtree] * p)

    def factor(self, c: Fraction, p: int, tree):
        """Tree of ``c * g^p * tree``."""
        if p:
            tree = {"op": "kron", "args": [self.gpow(p), tree]}
        return tree if c == 1 else _scaled(c, tree)


class _C:
    """A constant matrix ``sum_p g^p pw[p]`` with its expression tree."""

    __slots__ = ("pw", "tree")

    def __init__(self, pw: dict, tree):
        self.pw = {int(p): np.asarray(v, dtype=float) for p, v in pw.items()}
        self.tree = tree

    @property
    def shape(self):
        return next(iter(self.pw.values())).shape

    def value(self, gf: float) -> np.ndarray:
        return sum(gf**p * M for p, M in self.pw.items())

    @staticmethod
    def eye(n):
        return _C({0: np.eye(n)}, E.eye(n))

    @staticmethod
    def zeros(r, c):
        return _C({0: np.zeros((r, c))}, E.zeros(r, c))

    @staticmethod
    def data(name, val):
        return _C({0: val}, E.mat(name))

    @staticmethod
    def total(parts: list[_C]) -> _C:
        if len(parts) == 1:
            return parts[0]
        pw: dict = {}
        for part in parts:
            for p, M in part.pw.items():
                pw[p] = pw[p] + M if p in pw else M
        return _C(pw, _sum([part.tree for part in parts]))

    def scaled(self, c, p: int = 0, ctx: _Ctx | None = None) -> _C:
        """``c * g^p * self`` (``c`` an exact constant)."""
        c = Fraction(c)
        if c == 1 and p == 0:
            return self
        tree = self.tree
        if p:
            tree = ctx.factor(Fraction(1), p, tree)
        if c != 1:
            tree = _scaled(c, tree)
        return _C({q + p: float(c) * M for q, M in self.pw.items()}, tree)

    @staticmethod
    def _stack(parts: list[_C], axis: int, tree) -> _C:
        powers = sorted({p for part in parts for p in part.pw})
        pw = {p: np.concatenate([part.pw.get(p, np.zeros(part.shape)) for part in parts],
                                axis=axis) for p in powers}
        return _C(pw, tree)

    @staticmethod
    def vstack(rows: list[_C]) -> _C:
        if len(rows) == 1:
            return rows[0]
        return _C._stack(rows, 0, E.block([[r.tree] for r in rows]))


def _row(nblk: int, n: int, entries: dict) -> _C:
    """Block row ``[.. c_i ..]`` of ``nblk`` blocks of width ``n``.

    ``entries`` maps a block index to an exact constant (times ``I_n``) or a :class:`_C`.
    """
    cells = []
    for b in range(nblk):
        e = entries.get(b)
        if e is None:
            cells.append(_C.zeros(n, n))
        elif isinstance(e, _C):
            cells.append(e)
        else:
            cells.append(_C.eye(n).scaled(e))
    return _C._stack(cells, 1, E.block([[c.tree for c in cells]]))


@dataclass
class _Term:
    """``coef * g^p * L^T X R`` (``he``: plus its transpose); ``R is None`` means ``L^T X L``.

    Exponentially weighted functionals (``ctx.alpha > 0``) multiply a term by
    ``alpha^la * exp(ef * alpha)`` (``ef`` an exact rational, ``la`` 0 or 1): the tree writes
    the factor over the stored 1x1 matrix ``alpha`` (``kron(expm(ef alpha), .)``,
    ``kron(alpha, .)``), so the verifier encloses it rigorously.
    """

    coef: Fraction
    p: int
    L: _C
    var: str
    R: _C | None
    he: bool
    ctx: _Ctx
    ef: Fraction | None = None
    la: int = 0

    def _factor(self) -> float:
        f = float(self.coef)
        if self.ef is not None:
            f *= float(np.exp(float(self.ef) * self.ctx.alpha))
        if self.la:
            f *= self.ctx.alpha
        return f

    def value(self, X):
        """Numeric value at the builder's ``g`` (for tests and inspection)."""
        gf = self.ctx.gf
        R = self.L if self.R is None else self.R
        out = self.L.value(gf).T @ X @ R.value(gf)
        if self.he:
            out = out + out.T
        return self._factor() * gf**self.p * out

    def parts(self):
        """``{power: constant pairs (c, La, Rb)}`` with ``term = sum g^power c La^T X Rb``."""
        R = self.L if self.R is None else self.R
        out: dict = {}
        for a, La in self.L.pw.items():
            if not La.any():
                continue
            for b, Rb in R.pw.items():
                if not Rb.any():
                    continue
                out.setdefault(self.p + a + b, []).append((self._factor(), La, Rb))
        return out

    def tree(self):
        R = self.L if self.R is None else self.R
        t = E.matmul(E.T(self.L.tree), E.mat(self.var), R.tree)
        if self.he:
            t = E.sym(t)
        if self.ef is not None:
            t = E.kron(E.expm(E.mat("alpha"), self.ef), t)
        if self.la:
            t = E.kron(E.mat("alpha"), t)
        return self.ctx.factor(self.coef, self.p, t)


@dataclass
class _Lmi:
    name: str
    size: int
    sense: str  # "<" (negative definite) or ">" (positive definite)
    terms: list
    meaning: str = ""
    shift: int = 0  # the tree is g^shift * (the LMI the solver sees)

    def tree(self):
        return _sum([t.tree() for t in self.terms])


@dataclass
class _Program:
    """An LK LMI at one point: variables, LMIs and the data they use."""

    variables: dict  # name -> (rows, cols, symmetric)
    lmis: list
    data: dict  # name -> ndarray (system data referenced by the trees, and "h")
    delays: dict  # name -> Fraction (exact delay values of the trees)
    statement: str
    reference: str
    g: Fraction = Fraction(1)
    n: int = 0
    # independent sub-SDPs solved separately: (coordinates, program over the part's data)
    parts: list = field(default_factory=list)


class _Builder:
    """Collects variables and terms of one program."""

    def __init__(self, ctx: _Ctx):
        self.ctx = ctx
        self.variables: dict = {}

    def sym(self, name, n):
        self.variables[name] = (n, n, True)
        return name

    def full(self, name, r, c):
        self.variables[name] = (r, c, False)
        return name

    def term(self, coef, p, L, var, R=None, he=False, ef=None, la=0):
        ef = None if ef is None or Fraction(ef) == 0 else Fraction(ef)
        return _Term(Fraction(coef), int(p), L, var, R, he, self.ctx, ef, int(la))


# ---------------------------------------------------------------------------
# the data of a whole system or of one exactly decoupled part
# ---------------------------------------------------------------------------


class _View:
    """The data a builder needs: a whole system, or one exactly decoupled part.

    Parts are solved separately; the certificate's LMIs are always over the
    whole system's data (the decision matrices of the parts are assembled).
    """

    def __init__(self, system: DelaySystem, idx=None):
        mats = [system.A0, *system.Ad]
        self.ratios = system.ratios
        self.h_min = system.h_min
        self.idx = list(range(system.n)) if idx is None else list(idx)
        ix = np.ix_(self.idx, self.idx)
        self.data = {f"A{k}": np.array(a[ix]) for k, a in enumerate(mats)}
        self._C = [_C.data(name, a) for name, a in self.data.items()]
        self.n = len(self.idx)

    def C(self, k: int) -> _C:
        return self._C[k]


def _assemble(full: _Program, part_values: list[tuple[list, dict]]) -> dict:
    """Decision matrices of the whole system from those of its decoupled parts.

    Every variable is a grid of ``n x n`` blocks (``n`` = state dimension); the
    part ``c`` fills the entries ``(b n + i, b' n + j)``, ``i, j`` in its
    coordinates.  With block-diagonal data this makes each LMI of the whole
    system a permutation of the direct sum of the parts' LMIs.
    """
    n = full.n
    out = {}
    for name, (r, c, _symm) in full.variables.items():
        M = np.zeros((r, c))
        br, bc = r // n, c // n
        for idx, vals in part_values:
            rows = [b * n + i for b in range(br) for i in idx]
            cols = [b * n + i for b in range(bc) for i in idx]
            M[np.ix_(rows, cols)] = vals[name]
        out[name] = M
    return out


# ---------------------------------------------------------------------------
# constant delays: Bessel-Legendre of order N (N=0 Jensen, N=1 Wirtinger)
# ---------------------------------------------------------------------------


def _build_constant(system: _View, h: float, order: int) -> _Program:
    n, N = system.n, order
    ctx = _Ctx(h)
    B = _Builder(ctx)
    # distinct positive ratios; zero-ratio terms join A0.  tau_(j) = rho_j h.
    groups: dict[float, list[int]] = {}
    zero = []
    for k, r in enumerate(system.ratios, start=1):
        if r == 0.0:
            zero.append(k)
        else:
            groups.setdefault(float(r), []).append(k)
    rhos = sorted(groups)
    J = len(rhos)
    fr = [Fraction(0)] + [Fraction(r) for r in rhos]
    cseg = [fr[j] - fr[j - 1] for j in range(1, J + 1)]  # segment j has length cseg_j * g
    nblk = 1 + J + J * N

    def om(j, k):  # index of Omega_{j,k} in zeta (j = 1..J, k = 0..N-1)
        return 1 + J + (j - 1) * N + k

    def E(b):
        return _row(nblk, n, {b: 1})

    a0 = _C.total([system.C(0)] + [system.C(k) for k in zero])
    F0 = _row(nblk, n, {0: a0, **{
        j: _C.total([system.C(k) for k in groups[rhos[j - 1]]]) for j in range(1, J + 1)}})

    def Gamma(j, k):  # int_{segment j} L_k(theta) x'(.) dtheta in terms of zeta
        ent = {j - 1: 1, j: -((-1) ** k)}
        for i in range(k - 1, -1, -2):
            ent[om(j, i)] = -2 * (2 * i + 1)
        return _row(nblk, n, ent)

    nP = (1 + J * N) * n
    P = B.sym("P", nP)
    Ss = [B.sym(f"S{j}", n) for j in range(1, J + 1)]
    Rs = [B.sym(f"R{j}", n) for j in range(1, J + 1)]
    # x_N = [x; Omega^_{j,k}] (normalised Legendre moments); d/dt Omega^ = Gamma / delta_j.
    # The derivative LMI is multiplied by g (no 1/g): H~ = [g F0; Gamma_{j,k} / c_j].
    G = _C.vstack([E(0)] + [E(om(j, k)) for j in range(1, J + 1) for k in range(N)])
    H = _C.vstack([F0.scaled(1, 1, ctx)] + [Gamma(j, k).scaled(1 / cseg[j - 1])
                                            for j in range(1, J + 1) for k in range(N)])
    phi = [B.term(1, 0, G, P, H, he=True)]
    for j in range(1, J + 1):
        c = cseg[j - 1]
        phi.append(B.term(1, 1, E(j - 1), Ss[j - 1]))
        phi.append(B.term(-1, 1, E(j), Ss[j - 1]))
        phi.append(B.term(c**2, 3, F0, Rs[j - 1]))
        for k in range(N + 1):
            phi.append(B.term(-(2 * k + 1), 1, Gamma(j, k), Rs[j - 1]))
    nN = 1 + J * N
    pos = [B.term(1, 0, _C.eye(nP), P)]
    for j in range(1, J + 1):
        for k in range(N):
            sel = _row(nN, n, {1 + (j - 1) * N + k: 1})
            pos.append(B.term((2 * k + 1) * cseg[j - 1], 1, sel, Ss[j - 1]))
    lmis = [
        _Lmi("lk_derivative", nblk * n, "<", phi, "h * dV/dt <= zeta' (h Phi) zeta", shift=1),
        _Lmi("lk_positivity", nP, ">", pos, "V >= x_N' (P + Legendre bound of S) x_N"),
    ]
    eye = _C.eye(n)
    for j in range(1, J + 1):
        lmis.append(_Lmi(f"S{j}_pos", n, ">", [B.term(1, 0, eye, Ss[j - 1])]))
        lmis.append(_Lmi(f"R{j}_pos", n, ">", [B.term(1, 0, eye, Rs[j - 1])]))
    delays = {f"tau_{k}": Fraction(r) * ctx.g for k, r in enumerate(system.ratios, start=1)}
    ref = REFERENCES.get(("constant", N), REFERENCES[("constant", None)])
    if N >= 2:
        ref = f"{REFERENCES[('constant', None)]}, order N={N}"
    statement = (
        f"x' = A0 x + sum_k A_k x(t - tau_k) is exponentially stable for the constant delays "
        f"{', '.join(f'{k} = {float(v):.10g}' for k, v in delays.items())} (tau_k = r_k h)"
    )
    data = {**system.data, "h": np.array([[ctx.h]])}
    return _Program(B.variables, lmis, data, delays, statement, ref, ctx.g, n)


# ---------------------------------------------------------------------------
# time-varying delays: Jensen / Wirtinger + reciprocally convex combination
# ---------------------------------------------------------------------------


def _build_varying(
    system: _View, h: float, method: str, variation: str, rate: float | None,
    alpha: float = 0.0,
) -> _Program:
    """The time-varying delay LMIs at ``h`` (module docstring).

    ``alpha > 0`` (Jensen only): the exponentially weighted functional, every integral
    weighted by ``e^{2 alpha (s - t)}``; the LMIs then prove ``dV/dt + 2 alpha V < 0``
    (:mod:`lmicoop.delay.decay`, time-varying delays): the boundary and Jensen terms of a
    piece ending at ``t - hm_k`` (``t - hM_k``) carry ``e^{-2 alpha hm_k}``
    (``e^{-2 alpha hM_k}``, a lower bound of the weight on the piece), and ``2 alpha P`` joins
    the ``x' P x`` block.
    """
    n = system.n
    wirt = method == "wirtinger"
    if alpha and wirt:
        raise InputValueError("the exponentially weighted (decay-rate) LK functional for "
                              "time-varying delays is Jensen-based: use method='jensen'")
    ctx = _Ctx(h, system.h_min, alpha)
    B = _Builder(ctx)
    s = 1 if wirt else 0  # Wirtinger: the derivative LMIs are multiplied by g
    zero = [k for k, r in enumerate(system.ratios, start=1) if r == 0.0]
    active = [k for k, r in enumerate(system.ratios, start=1) if r > 0.0]
    rk = {k: Fraction(system.ratios[k - 1]) for k in active}
    hm = {k: rk[k] * Fraction(system.h_min) for k in active}  # constants
    # tau_k(t) in [hm_k, hm_k + r_k g] (= [r_k h_min, r_k h])
    idx: dict = {"x": 0}

    def slot(key):
        if key not in idx:
            idx[key] = len(idx)
        return idx[key]

    def pt_hm(k):
        return "x" if hm[k] == 0 else ("m", rk[k])

    def pt_hM(k):
        return ("M", rk[k])

    for k in active:
        if hm[k] > 0:
            slot(pt_hm(k))
        slot(pt_hM(k))
    for k in active:
        slot(("tau", k))
    if wirt:
        for k in active:
            if hm[k] > 0:
                slot(("nu0", k))
            slot(("nu1", k))
            slot(("nu2", k))
    nblk = len(idx)

    def E(key):
        return _row(nblk, n, {idx[key]: 1})

    a0 = _C.total([system.C(0)] + [system.C(k) for k in zero])
    F0 = _row(nblk, n, {0: a0, **{idx[("tau", k)]: system.C(k) for k in active}})

    def pieces(new, old, nu):
        """Jensen/Wirtinger vectors of a segment from x(new) to x(old)."""
        out = [_row(nblk, n, {idx[new]: 1, idx[old]: -1} if new != old else {})]
        if wirt:
            ent = {idx[nu]: -2}
            ent[idx[new]] = ent.get(idx[new], 0) + 1
            ent[idx[old]] = ent.get(idx[old], 0) + 1
            out.append(_row(nblk, n, ent))
        return out

    I_n = _C.eye(n)
    extra: list[_Lmi] = []
    # exponential weights: e^{-2 alpha hm_k} on pieces ending at t - hm_k, e^{-2 alpha hM_k}
    # on pieces ending at t - hM_k (exact exponents; None without a weight)
    w_m = {k: (-2 * hm[k] if alpha else None) for k in active}
    w_M = {k: (-2 * rk[k] * Fraction(ctx.h) if alpha else None) for k in active}
    if not wirt:
        P = B.sym("P", n)
        vertex_terms = [[B.term(1, 0, E("x"), P, F0, he=True)]]
        if alpha:
            vertex_terms[0].append(B.term(2, 0, E("x"), P, la=1))
        extra.append(_Lmi("P_pos", n, ">", [B.term(1, 0, I_n, P)]))
        pos = None
    else:
        # augmented state (Seuret & Gouaisbaut 2013) x~ = [x; mean of x over
        # [t-hM_k, t-hm_k]; mean over [t-hm_k, t] (hm_k > 0)]: x~ = G(tau) zeta is affine
        # in each tau_k, so the derivative LMI is imposed at every vertex tau_k in {hm_k, hM_k}.
        # Multiplied by g: H~ = [g F0; (x(hm) - x(hM)) / r_k; g (x - x(hm)) / hm_k].
        aug = [("I", k) for k in active] + [("J", k) for k in active if hm[k] > 0]
        na = 1 + len(aug)
        P = B.sym("P", na * n)
        H = _C.vstack(
            [F0.scaled(1, 1, ctx)]
            + [_row(nblk, n, {idx[pt_hm(k)]: 1, idx[pt_hM(k)]: -1}).scaled(1 / rk[k])
               for k in active]
            + [_row(nblk, n, {0: 1, idx[pt_hm(k)]: -1}).scaled(1 / hm[k], 1, ctx)
               for k in active if hm[k] > 0]
        )
        vertex_terms = []
        for corner in itertools.product((0, 1), repeat=len(active)):
            rows = [E("x")]
            for k, c in zip(active, corner):
                # tau_k at the vertex: hm_k (c = 0) or hM_k (c = 1)
                rows.append(_row(nblk, n, {idx[("nu1", k)] if c else idx[("nu2", k)]: 1}))
            for k in active:
                if hm[k] > 0:
                    rows.append(_row(nblk, n, {idx[("nu0", k)]: 1}))
            vertex_terms.append([B.term(1, 0, _C.vstack(rows), P, H, he=True)])
        pos = [B.term(1, 0, _C.eye(na * n), P)]
    phi = []
    m = 2 if wirt else 1  # blocks per Jensen/Wirtinger vector
    for k in active:
        ph, pM = pt_hm(k), pt_hM(k)
        Q2 = B.sym(f"Q2_{k}", n)
        phi += [B.term(1, s, E(ph), Q2, ef=w_m[k]), B.term(-1, s, E(pM), Q2, ef=w_M[k])]
        extra.append(_Lmi(f"Q2_{k}_pos", n, ">", [B.term(1, 0, I_n, Q2)]))
        if wirt:
            sel = _row(na, n, {1 + active.index(k): 1})
            pos.append(B.term(rk[k], 1, sel, Q2))
        if variation == "rate":
            Q1 = B.sym(f"Q1_{k}", n)
            phi += [B.term(1, s, E(ph), Q1, ef=w_m[k]),
                    B.term(-(1 - Fraction(rate)), s, E(("tau", k)), Q1, ef=w_M[k])]
            extra.append(_Lmi(f"Q1_{k}_pos", n, ">", [B.term(1, 0, I_n, Q1)]))
        if hm[k] > 0:
            U = B.sym(f"U_{k}", n)
            R1 = B.sym(f"R1_{k}", n)
            phi += [B.term(1, s, E("x"), U), B.term(-1, s, E(ph), U, ef=w_m[k])]
            phi.append(B.term(hm[k] ** 2, s, F0, R1))
            for c, v in enumerate(pieces("x", ph, ("nu0", k))):
                phi.append(B.term(-(2 * c + 1), s, v, R1, ef=w_m[k]))
            extra.append(_Lmi(f"U_{k}_pos", n, ">", [B.term(1, 0, I_n, U)]))
            if wirt:
                sel = _row(na, n, {aug.index(("J", k)) + 1: 1})
                pos.append(B.term(hm[k], 0, sel, U))
            extra.append(_Lmi(f"R1_{k}_pos", n, ">", [B.term(1, 0, I_n, R1)]))
        R2 = B.sym(f"R2_{k}", n)
        X = B.full(f"X_{k}", m * n, m * n)
        phi.append(B.term(rk[k] ** 2, 2 + s, F0, R2))  # (hM - hm)^2 = r_k^2 g^2
        xi1 = pieces(ph, ("tau", k), ("nu1", k))
        xi2 = pieces(("tau", k), pM, ("nu2", k))
        for c in range(m):
            phi.append(B.term(-(2 * c + 1), s, xi1[c], R2, ef=w_M[k]))
            phi.append(B.term(-(2 * c + 1), s, xi2[c], R2, ef=w_M[k]))
        phi.append(B.term(-1, s, _C.vstack(xi1), X, _C.vstack(xi2), he=True, ef=w_M[k]))
        # reciprocally convex matrix [[R~, X], [X', R~]] >= 0, R~ = diag(R, 3R) (Wirtinger)
        rcc = []
        for c in range(2 * m):
            rcc.append(B.term(2 * (c % m) + 1, 0, _row(2 * m, n, {c: 1}), R2))
        sel1 = _C.vstack([_row(2 * m, n, {c: 1}) for c in range(m)])
        sel2 = _C.vstack([_row(2 * m, n, {m + c: 1}) for c in range(m)])
        rcc.append(B.term(1, 0, sel1, X, sel2, he=True))
        extra.append(_Lmi(f"rcc_{k}", 2 * m * n, ">", rcc, "reciprocally convex combination"))
        extra.append(_Lmi(f"R2_{k}_pos", n, ">", [B.term(1, 0, I_n, R2)]))
    what_v = "h * dV/dt" if wirt else ("dV/dt + 2 alpha V" if alpha else "dV/dt")
    if len(vertex_terms) == 1:
        lmis = [_Lmi("lk_derivative", nblk * n, "<", vertex_terms[0] + phi,
                     f"{what_v} <= zeta' Phi zeta", shift=s)]
    else:
        lmis = [
            _Lmi(f"lk_derivative_v{v}", nblk * n, "<", vt + phi,
                 f"{what_v} <= zeta' Phi zeta at delay vertex {v}", shift=s)
            for v, vt in enumerate(vertex_terms)
        ]
    if wirt:
        lmis.append(_Lmi("lk_positivity", na * n, ">", pos,
                         "V >= x~' (P + Jensen bound of Q2, U) x~"))
    lmis += extra
    delays = {}
    for k in active:
        delays[f"tau_{k}_max"] = rk[k] * Fraction(ctx.h)
        if hm[k] > 0:
            delays[f"tau_{k}_min"] = hm[k]
    rng = ", ".join(
        f"tau_{k}(t) in [{float(hm[k]):.10g}, {float(delays[f'tau_{k}_max']):.10g}]"
        for k in active)
    if variation == "rate":
        what = f"differentiable delays with tau_k'(t) <= {rate:.10g}"
    else:
        what = "any piecewise-continuous delays (no rate bound)"
    statement = (
        f"x' = A0 x + sum_k A_k x(t - tau_k(t)) is exponentially stable for {what}, {rng}"
    )
    data = {**system.data, "h": np.array([[ctx.h]])}
    if alpha:
        statement += (f", with decay rate alpha = {alpha:.10g}: the functional V (every "
                      "integral weighted by exp(2 alpha (s - t))) obeys dV/dt + 2 alpha V < 0")
        data["alpha"] = np.array([[ctx.alpha]])
    return _Program(B.variables, lmis, data, delays, statement,
                    REFERENCES[("varying", method)], ctx.g, n)


def _resolve_method(variation: str, method: str, order) -> tuple[str, int | None]:
    if not isinstance(method, str) or method not in METHODS:
        raise InputValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if order is not None:
        if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < 0:
            raise InputValueError(f"order must be a non-negative integer, got {order!r}")
        order = int(order)
    if variation == "constant":
        if method == "auto":
            method = "bessel-legendre"
        if method == "jensen":
            if order not in (None, 0):
                raise InputValueError("method 'jensen' is Bessel-Legendre order 0; drop order")
            return "jensen", 0
        if method == "wirtinger":
            if order not in (None, 1):
                raise InputValueError("method 'wirtinger' is Bessel-Legendre order 1; drop order")
            return "wirtinger", 1
        return "bessel-legendre", 2 if order is None else order
    if method == "auto":
        method = "wirtinger"
    if method == "bessel-legendre":
        raise InputValueError(
            "method 'bessel-legendre' is for constant delays; use 'jensen' or 'wirtinger' "
            "for time-varying delays"
        )
    if order is not None:
        raise InputValueError("order applies to constant delays (Bessel-Legendre) only")
    return method, None


def delay_lmi_program(
    system: DelaySystem, h: float, *, variation="constant", rate=None, method="auto", order=None
) -> _Program:
    """The LK LMI program at one delay scale ``h`` (for inspection and tests)."""
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    variation, rate = check_variation(variation, rate)
    method, order = _resolve_method(variation, method, order)
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    spec = {"variation": variation, "rate": rate, "method": method, "order": order}
    return _program_for(system, h, spec)


def _spec(variation, rate, method, order):
    variation, rate = check_variation(variation, rate)
    if variation == "rate" and not 0.0 <= rate < 1.0:
        raise InputValueError(
            f"rate bound d = {rate:g}: the rate-bounded LK method needs 0 <= d < 1 "
            "(tau' <= d); for d >= 1 use variation='fast'")
    method, order = _resolve_method(variation, method, order)
    return {"variation": variation, "rate": rate, "method": method, "order": order}


def _program_for(system: DelaySystem, h: float, spec: dict) -> _Program:
    """The LK program at ``h`` over the whole system; each decoupled part gets a sub-program.

    The parts (exact direct summands, :meth:`DelaySystem.components`) are solved
    separately; the program's own LMIs, which the certificate stores, are over
    the whole system's data with the parts' decision matrices assembled.
    """

    def build(view):
        if spec["variation"] == "constant":
            return _build_constant(view, h, spec["order"])
        return _build_varying(view, h, spec["method"], spec["variation"], spec["rate"],
                              spec.get("alpha", 0.0))

    full = build(_View(system))
    comps = system.components()
    if len(comps) == 1:
        full.parts = [(list(range(system.n)), full)]
        return full
    full.parts = [(c, build(_View(system, c))) for c in comps]
    coords = "; ".join("{" + ", ".join(str(i + 1) for i in c) + "}" for c in comps)
    full.statement += (
        f". (The system decouples exactly into {len(comps)} subsystems on the coordinates "
        f"{coords}; their LK functionals were computed separately and are assembled here.)"
    )
    return full
