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
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from fractions import Fraction

import cvxpy as cp
import numpy as np

from .. import sdp
from ..claims import Claim, Constraint, number_str
from ..errors import AssumptionError, CertificateError, InputValueError, LmicoopError
from ..validation import check_options, check_scalar
from ..verification.definiteness import decide_constraint
from ..verification.numbers import ExactMatrix
from .systems import DelaySystem, check_variation

__all__ = [
    "DelayBound",
    "METHODS",
    "certify_max_delay",
    "certify_max_gain",
    "certify_delay",
    "delay_lmi_program",
]

#: LK methods.
METHODS = ("auto", "jensen", "wirtinger", "bessel-legendre")

#: Mode of the rigorous point check (:func:`lmicoop.verification.definiteness.decide_constraint`):
#: ``"fast"`` (Rump's test with rigorous floating-point error bounds, ~10x faster here),
#: with an exact re-check of any LMI fast mode does not prove.
CHECK_MODE = "fast"
#: Margin of the solver-free check, relative to :attr:`DelaySystem.scale`.
MARGIN_REL = 1e-9  # symmetric decision matrices: sum of traces <= sum of sizes
#: Solver settings.  The solver only proposes a point: the solver-free check of
#: :func:`_check_point` decides, so Clarabel's tolerances are relaxed to 1e-7 (at
#: 1e-9 it often stops "almost solved" on these badly scaled LMIs, a status we must
#: treat as unknown), and the SCS fallback gets few iterations.
SOLVER_SETTINGS = {
    "CLARABEL": {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7, "max_iter": 200},
    "SCS": {"max_iters": 2000},
}
#: The SDP must reach ``SAFETY * margin`` before its point is re-checked.
SAFETY = 10.0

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


def _parse_num(s: str) -> float:
    if not isinstance(s, str):
        raise InputValueError(f"numbers in expression trees must be strings, got {s!r}")
    if "0x" in s.lower():
        return float.fromhex(s)
    return float(Fraction(s))


def _t_mat(name):
    return {"op": "mat", "name": name}


def _t_eye(n):
    return {"op": "eye", "n": int(n)}


def _t_zeros(r, c):
    return {"op": "zeros", "rows": int(r), "cols": int(c)}


def _t_add(args):
    args = list(args)
    return args[0] if len(args) == 1 else {"op": "add", "args": args}


def _t_mm(args):
    return {"op": "matmul", "args": list(args)}


def _t_scale(f, a):
    return {"op": "scale", "factor": _num(f), "arg": a}


def _t_T(a):
    return {"op": "T", "arg": a}


def _t_sym(a):
    return {"op": "sym", "arg": a}


def _t_block(rows):
    return {"op": "block", "rows": [list(r) for r in rows]}


def evaluate_expr(tree: dict, values: dict) -> np.ndarray:
    """Evaluate an expression tree in floating point (numpy).

    This is the private, solver-free evaluator used by :func:`_check_point`;
    the rigorous checker of :mod:`lmicoop.verification` replaces it.
    """
    op = tree["op"]
    if op == "mat":
        return np.asarray(values[tree["name"]], dtype=float)
    if op == "eye":
        return np.eye(tree["n"])
    if op == "zeros":
        return np.zeros((tree["rows"], tree["cols"]))
    if op == "add":
        out = evaluate_expr(tree["args"][0], values)
        for a in tree["args"][1:]:
            out = out + evaluate_expr(a, values)
        return out
    if op == "sub":
        a, b = tree["args"]
        return evaluate_expr(a, values) - evaluate_expr(b, values)
    if op == "neg":
        return -evaluate_expr(tree["arg"], values)
    if op == "matmul":
        out = evaluate_expr(tree["args"][0], values)
        for a in tree["args"][1:]:
            out = out @ evaluate_expr(a, values)
        return out
    if op == "scale":
        return _parse_num(tree["factor"]) * evaluate_expr(tree["arg"], values)
    if op == "T":
        return evaluate_expr(tree["arg"], values).T
    if op == "sym":
        a = evaluate_expr(tree["arg"], values)
        return a + a.T
    if op == "kron":
        a, b = tree["args"]
        return np.kron(evaluate_expr(a, values), evaluate_expr(b, values))
    if op == "blkdiag":
        from scipy.linalg import block_diag

        return block_diag(*[evaluate_expr(a, values) for a in tree["args"]])
    if op == "block":
        return np.block([[evaluate_expr(a, values) for a in row] for row in tree["rows"]])
    raise InputValueError(f"unknown expression op {op!r}")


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

    def __init__(self, h: float, h_min: float = 0.0):
        self.h = float(h)
        self.h_min = float(h_min)
        self.g = Fraction(self.h) - Fraction(self.h_min)
        if self.g <= 0:
            raise InputValueError(f"need h > h_min, got h = {h}, h_min = {h_min}")
        self.gf = float(self.g)
        base = _t_mat("h")
        self.gtree = base if self.h_min == 0 else {
            "op": "sub", "args": [base, _t_scale(Fraction(self.h_min), _t_eye(1))]}

    def gpow(self, p: int):
        if p < 1:
            raise ValueError("gpow needs p >= 1")
        return self.gtree if p == 1 else _t_mm([self.gtree] * p)

    def factor(self, c: Fraction, p: int, tree):
        """Tree of ``c * g^p * tree``."""
        if p:
            tree = {"op": "kron", "args": [self.gpow(p), tree]}
        return tree if c == 1 else _t_scale(c, tree)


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
        return _C({0: np.eye(n)}, _t_eye(n))

    @staticmethod
    def zeros(r, c):
        return _C({0: np.zeros((r, c))}, _t_zeros(r, c))

    @staticmethod
    def data(name, val):
        return _C({0: val}, _t_mat(name))

    @staticmethod
    def total(parts: list[_C]) -> _C:
        if len(parts) == 1:
            return parts[0]
        pw: dict = {}
        for part in parts:
            for p, M in part.pw.items():
                pw[p] = pw[p] + M if p in pw else M
        return _C(pw, _t_add([part.tree for part in parts]))

    def scaled(self, c, p: int = 0, ctx: _Ctx | None = None) -> _C:
        """``c * g^p * self`` (``c`` an exact constant)."""
        c = Fraction(c)
        if c == 1 and p == 0:
            return self
        tree = self.tree
        if p:
            tree = ctx.factor(Fraction(1), p, tree)
        if c != 1:
            tree = _t_scale(c, tree)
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
        return _C._stack(rows, 0, _t_block([[r.tree] for r in rows]))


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
    return _C._stack(cells, 1, _t_block([[c.tree for c in cells]]))


@dataclass
class _Term:
    """``coef * g^p * L^T X R`` (``he``: plus its transpose); ``R is None`` means ``L^T X L``."""

    coef: Fraction
    p: int
    L: _C
    var: str
    R: _C | None
    he: bool
    ctx: _Ctx

    def value(self, X):
        """Numeric value at the builder's ``g`` (for tests and inspection)."""
        gf = self.ctx.gf
        R = self.L if self.R is None else self.R
        out = self.L.value(gf).T @ X @ R.value(gf)
        if self.he:
            out = out + out.T
        return float(self.coef) * gf**self.p * out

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
                out.setdefault(self.p + a + b, []).append((float(self.coef), La, Rb))
        return out

    def tree(self):
        R = self.L if self.R is None else self.R
        t = _t_mm([_t_T(self.L.tree), _t_mat(self.var), R.tree])
        if self.he:
            t = _t_sym(t)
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
        return _t_add([t.tree() for t in self.terms])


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

    def term(self, coef, p, L, var, R=None, he=False):
        return _Term(Fraction(coef), int(p), L, var, R, he, self.ctx)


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
    system: _View, h: float, method: str, variation: str, rate: float | None
) -> _Program:
    n = system.n
    wirt = method == "wirtinger"
    ctx = _Ctx(h, system.h_min)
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
    if not wirt:
        P = B.sym("P", n)
        vertex_terms = [[B.term(1, 0, E("x"), P, F0, he=True)]]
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
        phi += [B.term(1, s, E(ph), Q2), B.term(-1, s, E(pM), Q2)]
        extra.append(_Lmi(f"Q2_{k}_pos", n, ">", [B.term(1, 0, I_n, Q2)]))
        if wirt:
            sel = _row(na, n, {1 + active.index(k): 1})
            pos.append(B.term(rk[k], 1, sel, Q2))
        if variation == "rate":
            Q1 = B.sym(f"Q1_{k}", n)
            phi += [B.term(1, s, E(ph), Q1),
                    B.term(-(1 - Fraction(rate)), s, E(("tau", k)), Q1)]
            extra.append(_Lmi(f"Q1_{k}_pos", n, ">", [B.term(1, 0, I_n, Q1)]))
        if hm[k] > 0:
            U = B.sym(f"U_{k}", n)
            R1 = B.sym(f"R1_{k}", n)
            phi += [B.term(1, s, E("x"), U), B.term(-1, s, E(ph), U)]
            phi.append(B.term(hm[k] ** 2, s, F0, R1))
            for c, v in enumerate(pieces("x", ph, ("nu0", k))):
                phi.append(B.term(-(2 * c + 1), s, v, R1))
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
            phi.append(B.term(-(2 * c + 1), s, xi1[c], R2))
            phi.append(B.term(-(2 * c + 1), s, xi2[c], R2))
        phi.append(B.term(-1, s, _C.vstack(xi1), X, _C.vstack(xi2), he=True))
        # reciprocally convex matrix [[R~, X], [X', R~]] >= 0, R~ = diag(R, 3R) (Wirtinger)
        rcc = []
        for c in range(2 * m):
            rcc.append(B.term(2 * (c % m) + 1, 0, _row(2 * m, n, {c: 1}), R2))
        sel1 = _C.vstack([_row(2 * m, n, {c: 1}) for c in range(m)])
        sel2 = _C.vstack([_row(2 * m, n, {m + c: 1}) for c in range(m)])
        rcc.append(B.term(1, 0, sel1, X, sel2, he=True))
        extra.append(_Lmi(f"rcc_{k}", 2 * m * n, ">", rcc, "reciprocally convex combination"))
        extra.append(_Lmi(f"R2_{k}_pos", n, ">", [B.term(1, 0, I_n, R2)]))
    what_v = "h * dV/dt" if wirt else "dV/dt"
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


# ---------------------------------------------------------------------------
# solving and the solver-free check
# ---------------------------------------------------------------------------



# ---------------------------------------------------------------------------
# solving (cvxpy, compiled once per search) and the rigorous check
# ---------------------------------------------------------------------------


class _PartSolver:
    """The SDP of one part: maximise the common margin ``t`` of its LMIs.

    Each LMI is ``sum_p g^p F_p(X)`` (divided by ``g^shift``); with
    ``parametrized=True`` the ``g^p`` are cvxpy Parameters, so the problem is
    compiled once and re-solved for every ``h`` of a search.  Symmetric
    decision matrices are normalised by the sum of their traces (the LMIs are
    homogeneous), and ``t <= 1``.
    """

    def __init__(self, prog: _Program, parametrized: bool = True):
        self.signature = _signature(prog)
        self.parametrized = parametrized
        self.variables = dict(prog.variables)
        X = {}
        for name, (r, c, symm) in prog.variables.items():
            X[name] = cp.Variable((r, c), symmetric=True) if symm else cp.Variable((r, c))
        t = cp.Variable()
        self.X, self.t = X, t
        self.params: dict = {}
        gf = float(prog.g)
        cons = []
        for lmi in prog.lmis:
            by_q: dict = {}
            for term in lmi.terms:
                Xv = X[term.var]
                for p, pairs in term.parts().items():
                    for c, La, Rb in pairs:
                        e = La.T @ Xv @ Rb
                        if term.he:
                            e = e + e.T
                        by_q.setdefault(p - lmi.shift, []).append(c * e)
            F = 0
            for q, exprs in sorted(by_q.items()):
                Fq = cp.sum(exprs) if len(exprs) > 1 else exprs[0]
                if q == 0:
                    F = F + Fq
                elif parametrized:
                    if q not in self.params:
                        self.params[q] = cp.Parameter(nonneg=True, value=gf**q)
                    F = F + self.params[q] * Fq
                else:
                    F = F + gf**q * Fq
            Fs = sdp.sym(F)
            eye = np.eye(lmi.size)
            cons.append(Fs + t * eye << 0 if lmi.sense == "<" else Fs - t * eye >> 0)
        sym_names = [k for k, (_r, _c, symm) in prog.variables.items() if symm]
        cons.append(sum(cp.trace(X[k]) for k in sym_names)
                    <= sum(prog.variables[k][0] for k in sym_names))
        cons.append(t <= 1)
        self.prob = cp.Problem(cp.Maximize(t), cons)

    def solve(self, g: Fraction):
        gf = float(g)
        for q, par in self.params.items():
            par.value = gf**q
        res = sdp.solve_problem(self.prob, variables={**self.X, "t": self.t},
                                settings=SOLVER_SETTINGS)
        values = {}
        for name, (_r, _c, symm) in self.variables.items():
            if name in res.values:
                v = np.array(res.values[name], dtype=float)
                values[name] = (v + v.T) / 2 if symm else v
        tval = float(res.values["t"]) if "t" in res.values else None
        return res, values, tval


def _signature(prog: _Program):
    return (tuple(sorted(prog.variables.items())),
            tuple((lmi.name, lmi.size, lmi.sense, lmi.shift, len(lmi.terms)) for lmi in prog.lmis))


class _SolverCache:
    """Compiled part SDPs of one search (reused while the program structure is the same)."""

    def __init__(self, parametrized: bool = True):
        self.parametrized = parametrized
        self.solvers: dict = {}

    def get(self, i: int, prog: _Program) -> _PartSolver:
        s = self.solvers.get(i)
        if s is None or s.signature != _signature(prog):
            s = _PartSolver(prog, self.parametrized)
            self.solvers[i] = s
        return s


def _solve_program(prog: _Program, cache: _SolverCache | None = None):
    """Solve every exactly decoupled part; assemble the whole system's decision matrices.

    The status is ``"optimal"`` only when every part's is, and ``t`` is the
    smallest margin of the parts (in the solver's scaling).
    """
    parts = prog.parts or [(list(range(prog.n)), prog)]
    part_values, ts, statuses, solvers, attempts = [], [], [], [], []
    for i, (idx, part) in enumerate(parts):
        solver = cache.get(i, part) if cache is not None else _PartSolver(part, False)
        res, vals, tval = solver.solve(part.g)
        part_values.append((idx, vals))
        ts.append(tval)
        statuses.append(res.status)
        solvers.append(res.solver)
        attempts.extend(res.attempts)
    status = "optimal" if all(st == "optimal" for st in statuses) else next(
        st for st in statuses if st != "optimal")
    tval = None if any(t is None for t in ts) else min(ts)
    complete = all(set(vals) == set(part.variables) for (_i, vals), (_j, part)
                   in zip(part_values, parts))
    if not complete:
        values = {}
    elif len(parts) == 1:
        values = part_values[0][1]
    else:
        values = _assemble(prog, part_values)
    res = sdp.SolveResult(status, {}, None, "+".join(sorted(set(solvers))), attempts)
    return res, values, tval


def _exact_env(prog: _Program, values: dict) -> dict | None:
    env = {}
    for name, v in {**prog.data, **values}.items():
        a = np.atleast_2d(np.asarray(v, dtype=float))
        if not np.all(np.isfinite(a)):
            return None
        env[name] = ExactMatrix.from_floats(a)
    return env


def _check_point(prog: _Program, values: dict, margin: float, *,
                 mode: str | None = None) -> tuple[bool, dict]:
    """Rigorous, solver-free check of every LMI of ``prog`` at the decision matrices ``values``.

    The system data and the decision matrices are read as exact rationals
    (:meth:`ExactMatrix.from_floats`); each LMI's expression tree is decided by
    :func:`lmicoop.verification.definiteness.decide_constraint` with the margin
    ``margin * g^shift`` (the tree of a ``shift = 1`` LMI is ``g`` times the
    solver's LMI).  A point passes only when every LMI is ``"proved"``.

    Returns
    -------
    ok : bool
    slack : dict
        LMI name -> certified margin (in the solver's scaling; the float
        estimate when nothing was certified), positive when it holds.
    """
    mode = CHECK_MODE if mode is None else mode
    missing = [k for k in prog.variables if k not in values]
    if missing:
        return False, {missing[0]: float("nan")}
    env = _exact_env(prog, values)
    if env is None:
        return False, {"values": float("nan")}
    slack = {}
    ok = True
    for lmi in prog.lmis:
        scale = prog.g**lmi.shift
        tree = lmi.tree()
        d = decide_constraint(tree, env, lmi.sense, Fraction(margin) * scale, mode=mode,
                              context=f"LMI '{lmi.name}'")
        if d.status != "proved" and mode == "fast":
            d = decide_constraint(tree, env, lmi.sense, Fraction(margin) * scale, mode="exact",
                                  context=f"LMI '{lmi.name}'")
        if d.certified_margin is not None:
            s = float(d.certified_margin / scale)
        elif d.estimate is not None:
            s = float(d.estimate) / float(scale)
        else:
            s = float("nan")
        slack[lmi.name] = s
        if d.status != "proved":
            ok = False
    return ok, slack


@dataclass
class _Point:
    program: _Program
    values: dict
    t: float | None
    slack: dict
    status: str
    attempts: list = field(default_factory=list)


def _test_point(prog_fn: Callable[[], _Program], margin: float, log: list, x: float, label,
                cache: _SolverCache | None = None):
    t0 = time.perf_counter()
    prog = prog_fn()
    res, values, tval = _solve_program(prog, cache)
    t1 = time.perf_counter()
    entry = {label: x, "status": res.status, "t": tval}
    verdict: bool | None
    slack: dict = {}
    if res.status != "optimal" or tval is None:
        verdict = None
    elif tval < 0:
        verdict = False
    elif tval < SAFETY * margin:
        verdict = None
    else:
        ok, slack = _check_point(prog, values, margin)
        verdict = True if ok else None
        finite = [v for v in slack.values() if np.isfinite(v)]
        entry["min_slack"] = min(finite) if finite else None
        entry["check_s"] = round(time.perf_counter() - t1, 4)
    entry["verdict"] = verdict
    entry["time_s"] = round(time.perf_counter() - t0, 4)
    entry["solver"] = res.solver
    log.append(entry)
    return verdict, _Point(prog, values, tval, slack, res.status, list(res.attempts))


# ---------------------------------------------------------------------------
# result and certificate
# ---------------------------------------------------------------------------


def _short(x):
    return "None" if x is None else f"{x:.6g}"


@dataclass(frozen=True, eq=False)
class DelayBound:
    """Largest *verified* delay scale (or gain) of a Lyapunov–Krasovskii LMI.

    Attributes
    ----------
    parameter : str
        ``"h"`` (:func:`certify_max_delay`, :func:`certify_delay`) or ``"gain"``
        (:func:`certify_max_gain`).
    value : float or None
        The certified value: the largest point whose LMI solution passed the
        rigorous check (``None`` when no point was verified).
    h : float or None
        Delay scale of the certified point (the fixed ``h`` for a gain bound).
    gain : float or None
        Certified gain (gain bounds only); also :attr:`mu`.
    variation, rate, method, order
        What was certified (see :mod:`lmicoop.delay.systems`).
    delays : dict
        Delay values at the certified point (floats of the exact values in the trees).
    bracket : tuple
        Final search bracket ``(verified, not verified)``.
    steps : tuple of dict
        Every point tried: value, solver status, margin ``t`` reached, verdict, times.
    margin : float
        Margin of the check (``<= -margin`` / ``>= margin``, times ``h`` for the
        LMIs multiplied by ``h``).
    constraints : tuple of Constraint
        The LMIs at the certified point as expression trees.
    decision : dict
        Decision matrices at the certified point.
    data : dict
        System matrices referenced by the trees, and the 1x1 matrix ``h``.
    certificate : Certificate or None
        The verified certificate (``lmicoop verify`` re-checks it without a solver).
    statement, reference : str
    time_s : float
    system_name : str
    """

    parameter: str
    value: float | None
    h: float | None
    gain: float | None
    variation: str
    rate: float | None
    method: str
    order: int | None
    delays: dict
    bracket: tuple
    steps: tuple
    margin: float
    constraints: tuple = ()
    decision: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict)
    statement: str = ""
    reference: str = ""
    time_s: float = 0.0
    system_name: str = ""
    certificate: object = None
    exact_delays: dict = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        """True when some point was verified."""
        return self.value is not None

    @property
    def mu(self) -> float | None:
        """The certified gain (alias of :attr:`gain`)."""
        return self.gain

    def matrices(self) -> dict:
        """Name -> ndarray of every matrix the constraint trees reference."""
        return {**{k: np.array(v) for k, v in self.data.items()},
                **{k: np.array(v) for k, v in self.decision.items()}}

    def claims(self) -> list[Claim]:
        """The certificate claims (empty when nothing was certified)."""
        if not self.certified:
            return []
        values = {k: v for k, v in self.exact_delays.items()}
        if self.gain is not None:
            values["gain"] = self.gain
        if self.h is not None:
            values["h"] = self.h
        values["margin"] = self.margin
        name = "delay_stability" if self.parameter == "h" else "delay_stability_gain"
        return [
            Claim(
                name=name,
                reference=self.reference,
                statement=self.statement,
                constraints=self.constraints,
                kind="lmi",
                values=values,
            )
        ]

    def to_dict(self) -> dict:
        """Plain data (numbers as exact strings), for certificates and reports."""
        return {
            "parameter": self.parameter,
            "value": None if self.value is None else number_str(self.value),
            "h": None if self.h is None else number_str(self.h),
            "gain": None if self.gain is None else number_str(self.gain),
            "variation": self.variation,
            "rate": None if self.rate is None else number_str(self.rate),
            "method": self.method,
            "order": self.order,
            "delays": {k: number_str(v) for k, v in self.exact_delays.items()},
            "bracket": [number_str(b) for b in self.bracket],
            "margin": number_str(self.margin),
            "statement": self.statement,
            "reference": self.reference,
            "system": self.system_name,
            "claims": [c.to_dict() for c in self.claims()],
            "matrices": {
                k: [[float(x).hex() for x in row] for row in np.atleast_2d(v)]
                for k, v in self.matrices().items()
            },
            "steps": [dict(s) for s in self.steps],
        }

    def __repr__(self) -> str:
        what = f"order={self.order}, " if self.order is not None else ""
        rate = f", rate={self.rate:g}" if self.rate is not None else ""
        return (
            f"DelayBound({self.parameter}={_short(self.value)}, method={self.method!r}, "
            f"{what}variation={self.variation!r}{rate}, bracket=({_short(self.bracket[0])}, "
            f"{_short(self.bracket[1])}), steps={len(self.steps)}, time={self.time_s:.2f}s)"
        )


def _hex_rows(a) -> list:
    return [[float(x).hex() for x in row] for row in np.atleast_2d(np.asarray(a, dtype=float))]


def _system_dict(system: DelaySystem) -> dict:
    return {
        "name": system.name,
        "n": system.n,
        "K": system.K,
        "A0": _hex_rows(system.A0),
        "Ad": [_hex_rows(a) for a in system.Ad],
        "ratios": [float(r).hex() for r in system.ratios],
        "h_min": float(system.h_min).hex(),
        "equation": str(system.meta.get("equation", "")),
    }


def _jsonable(x):
    """Steps and settings as plain JSON (non-finite floats -> None)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, bool) or x is None or isinstance(x, str | int):
        return x
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return str(x)


#: certificate kinds by search
KINDS = {"h": "delay-max-h", "gain": "delay-max-gain", "point": "delay-at-h"}


def _build_certificate(bound: DelayBound, system: DelaySystem, point: _Point, kind: str,
                       search: dict):
    """The certificate of a certified bound, verified (``mode="auto"``) before it is returned."""
    from ..certificate import Certificate

    what = {"delay-max-h": "largest certified delay scale",
            "delay-max-gain": "largest certified gain",
            "delay-at-h": "certified delay scale"}[kind]
    val = bound.gain if bound.parameter == "gain" else bound.h
    order = f" N={bound.order}" if bound.method == "bessel-legendre" else ""
    title = (f"{bound.system_name}: {what} {val:.10g} ({bound.method}{order}, "
             f"{bound.variation} delays)")
    problem = {
        "system": _system_dict(system),
        "variation": bound.variation,
        "rate": None if bound.rate is None else float(bound.rate).hex(),
        "method": bound.method,
        "order": bound.order,
        "parameter": bound.parameter,
        "search": _jsonable(search),
        "bracket": [float(b).hex() for b in bound.bracket],
        "steps": _jsonable(list(bound.steps)),
        "note": ("constant-delay certificates speak of the stored h only; the LMIs are "
                 "multiplied by powers of h where they contain 1/h (named matrix 'h')"),
    }
    provenance = {
        "generator": "lmicoop.delay.lk",
        "solver_versions": sdp.solver_versions(),
        "solver_settings": _jsonable(SOLVER_SETTINGS),
        "solver_attempts_at_certified_point": _jsonable(point.attempts),
        "margin_t_at_certified_point": _jsonable(point.t),
        "check": {"mode": CHECK_MODE, "margin": float(bound.margin).hex(), "safety": SAFETY},
        "time_s": round(bound.time_s, 3),
    }
    cert = Certificate.build(kind=kind, title=title, matrices=bound.matrices(),
                             claims=bound.claims(), problem=problem, provenance=provenance)
    rep = cert.verify(mode="auto")
    if not rep.ok:
        raise CertificateError(
            f"the {kind} certificate of {bound.system_name!r} does not verify "
            f"({', '.join(rep.failed) or 'hash mismatch'}); please report this")
    return cert


def _make_bound(parameter, best, bis, log, spec, margin, t0, system, fixed_h=None,
                kind=None, search=None):
    point: _Point | None = bis.best_payload
    if best is None or point is None:
        return DelayBound(
            parameter=parameter, value=None, h=fixed_h, gain=None, variation=spec["variation"],
            rate=spec["rate"], method=spec["method"], order=spec["order"], delays={},
            bracket=tuple(bis.bracket), steps=tuple(log), margin=margin,
            time_s=time.perf_counter() - t0, system_name=system.name,
        )
    prog = point.program
    cons = tuple(
        Constraint(lmi.name, lmi.tree(), lmi.sense, Fraction(margin) * prog.g**lmi.shift)
        for lmi in prog.lmis)
    bound = DelayBound(
        parameter=parameter,
        value=float(best),
        h=float(best) if parameter == "h" else fixed_h,
        gain=float(best) if parameter == "gain" else None,
        variation=spec["variation"],
        rate=spec["rate"],
        method=spec["method"],
        order=spec["order"],
        delays={k: float(v) for k, v in prog.delays.items()},
        exact_delays=dict(prog.delays),
        bracket=tuple(float(b) for b in bis.bracket),
        steps=tuple(log),
        margin=margin,
        constraints=cons,
        decision={k: np.array(v) for k, v in point.values.items()},
        data={k: np.array(v) for k, v in prog.data.items()},
        statement=prog.statement + (f" (gain {best:.10g})" if parameter == "gain" else ""),
        reference=prog.reference,
        time_s=time.perf_counter() - t0,
        system_name=system.name,
    )
    cert = _build_certificate(bound, system, point, kind or KINDS[parameter], search or {})
    return replace(bound, certificate=cert, time_s=time.perf_counter() - t0)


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
        return _build_varying(view, h, spec["method"], spec["variation"], spec["rate"])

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


def _margin_for(system: DelaySystem, margin) -> float:
    if margin is None:
        return MARGIN_REL * system.scale
    return check_scalar(margin, name="margin", low=0.0, strict_low=True)


def _check_rtol(rtol) -> float:
    return check_scalar(rtol, name="rtol", low=0.0, strict_low=True, high=0.5)


#: First probe of a search, as a fraction of the way from ``lo`` to ``hi`` (see :func:`_search`).
FIRST_PROBE = 0.95
#: While the upper end is an untested limit (the exact margin), probes sit this fraction of the
#: bracket below it.
TOP_SKEW = 0.2


def _search(test, lo: float, hi: float, *, rtol: float, max_steps: int, test_hi: bool = True,
            tries: int = 6):
    """Largest verified point of ``test`` in ``[lo, hi]``: a safeguarded bisection.

    ``test(x)`` returns ``(verdict, point)``; only ``verdict is True`` counts
    (anything else moves the upper end down), and the result is the largest
    verified point with the bracket and every step, as in
    :func:`lmicoop.sdp.bisect`.  Only the choice of the points differs:

    * the first probe is ``lo + 0.95 (hi - lo)`` (the good LK methods certify
      95-99.9 % of the exact limit); when it fails, the search halves towards
      ``lo`` (up to ``tries`` times, then ``lo`` itself);
    * ``hi`` is tried first only when ``test_hi``; when it is the exact limit
      (no strict LMI holds there) it is never tried, and while no point has
      failed the probes sit ``0.2`` of the bracket below it;
    * when the two largest verified points have decreasing margins ``t`` below
      the cap (``t`` is then informative: it vanishes at the edge of
      feasibility), the next probe is the secant zero of ``t`` plus
      ``rtol / 2`` (when that zero lies beyond the upper end, ``t`` is concave
      there and the probe sits ``0.2`` of the bracket below the upper end); a
      step that does not halve the bracket within two steps forces a bisection
      step.
    """
    cache: dict = {}
    steps: list = []

    def run(x):
        x = float(x)
        if x not in cache:
            cache[x] = test(x)
            steps.append({"x": x, "verdict": cache[x][0]})
        return cache[x]

    def t_of(payload):
        t = getattr(payload, "t", None)
        return float(t) if t is not None and np.isfinite(t) else None

    verified: list = []  # (x, t) of verified points
    top_failed = False
    if test_hi:
        ok, payload = run(hi)
        if ok is True:
            return sdp.BisectionResult(hi, payload, (hi, hi), steps)
        top_failed = True
    a = best = best_payload = None
    b = hi
    x = lo + FIRST_PROBE * (hi - lo)
    ok, payload = run(x)
    if ok is True:
        a, best, best_payload = x, x, payload
        verified.append((x, t_of(payload)))
    else:
        b, top_failed = x, True
        ladder = [lo + (x - lo) * 0.5**k for k in range(1, tries + 1)] + [lo]
        for y in ladder:
            ok, payload = run(y)
            if ok is True:
                a, best, best_payload = y, y, payload
                verified.append((y, t_of(payload)))
                break
            b = y
        if a is None:
            return sdp.BisectionResult(None, None, (lo, lo), steps)
    widths = [b - a]
    force_bisect = False
    for _ in range(max_steps):
        if b - a <= rtol * max(abs(a), abs(b), 1e-12):
            break
        x = None
        if not force_bisect and len(verified) >= 2:
            (x1, t1), (x2, t2) = sorted(verified)[-2:]
            if t1 is not None and t2 is not None and 0 < t2 < t1 < 0.99 and x2 > x1:
                xs = x2 + t2 * (x2 - x1) / (t1 - t2)  # predicted edge
                if xs >= b:  # t is concave here: the edge is close to b
                    x = b - TOP_SKEW * (b - a)
                elif xs > a:
                    x = xs + 0.5 * rtol * abs(x2)  # just beyond: a failure closes the bracket
                    if x >= b:  # the edge is within rtol of b: a success there closes it
                        x = max(b - 0.9 * rtol * abs(b), 0.5 * (a + b))
        if x is None:
            x = 0.5 * (a + b) if top_failed else b - TOP_SKEW * (b - a)
        ok, payload = run(x)
        if ok is True:
            a, best, best_payload = x, x, payload
            verified.append((x, t_of(payload)))
        else:
            b, top_failed = x, True
        widths.append(b - a)
        force_bisect = len(widths) >= 3 and widths[-1] > 0.5 * widths[-3]
    return sdp.BisectionResult(best, best_payload, (a, b), steps)


def _default_h_max(system: DelaySystem) -> tuple[float, bool]:
    """Exact constant-delay margin when finite (no sound certificate exceeds it), else 100.

    Returns ``(h_max, is_exact_margin)``.
    """
    try:
        from .spectrum import exact_delay_margin

        hstar = exact_delay_margin(system)
    except LmicoopError:
        return 100.0, False
    if np.isfinite(hstar) and hstar > 0:
        return float(hstar), True
    return 100.0, False



def _require_delay_free_stable(system: DelaySystem) -> None:
    """A search from ``h ~ 0`` needs ``A0 + sum_k A_k`` Hurwitz (stability at ``h = 0``)."""
    ev = np.linalg.eigvals(system.delay_free_matrix())
    a = float(np.max(ev.real))
    if not a < 0:
        raise AssumptionError(
            f"{system.name}: the delay-free system A0 + sum_k A_k is not Hurwitz (spectral "
            f"abscissa {a:.6g}), so it has no delay margin; to search a stability window away "
            "from h = 0 give h_lo (see stability_windows)")

def certify_delay(
    system: DelaySystem,
    h: float,
    *,
    variation: str = "constant",
    rate: float | None = None,
    method: str = "auto",
    order: int | None = None,
    margin: float | None = None,
    **unknown,
) -> DelayBound:
    """Certify one delay scale ``h`` (no bisection).

    Returns a :class:`DelayBound` whose ``value`` is ``h`` when the LMI at
    ``h`` is feasible and passes the rigorous check, else ``None``; a
    certified point carries its verified certificate (kind ``"delay-at-h"``).
    """
    check_options(unknown, (), where="certify_delay")
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    spec = _spec(variation, rate, method, order)
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    m = _margin_for(system, margin)
    t0 = time.perf_counter()
    log: list = []
    verdict, point = _test_point(lambda: _program_for(system, h, spec), m, log, h, "h")
    bis = sdp.BisectionResult(h if verdict else None, point if verdict else None, (h, h), [])
    return _make_bound("h", h if verdict else None, bis, log, spec, m, t0, system,
                       kind="delay-at-h", search={"h": h})


def certify_max_delay(
    system: DelaySystem,
    *,
    variation: str = "constant",
    rate: float | None = None,
    method: str = "auto",
    order: int | None = None,
    h_max: float | None = None,
    h_lo: float | None = None,
    rtol: float = 1e-3,
    max_steps: int = 40,
    margin: float | None = None,
    **unknown,
) -> DelayBound:
    """Largest verified delay scale ``h`` of a Lyapunov–Krasovskii LMI.

    A bisection that starts high (:func:`_search`) over ``h in [h_lo, h_max]``; at each
    point the LMI is solved maximising a common margin, and the point counts as
    verified only if the solver status is optimal, the margin reached is at
    least ``10 * margin`` and :func:`_check_point` (exact rationals, no solver)
    proves every LMI with ``margin``.  Any other outcome is "not verified": the bound
    moves down, never up, and the reported value is the largest verified point
    (below the bracket's top).

    Parameters
    ----------
    system : DelaySystem
    variation : {"constant", "rate", "fast"}
        Constant delays ``tau_k = r_k h`` (the certificate is for that ``h``),
        or time-varying delays ``tau_k(t) in [r_k h_min, r_k h]`` with
        ``tau_k' <= rate`` (``"rate"``) or no rate bound (``"fast"``).
    rate : float, optional
        The rate bound ``d`` (``variation="rate"`` only).
    method : {"auto", "jensen", "wirtinger", "bessel-legendre"}
        ``"auto"``: Bessel–Legendre of order 2 for constant delays, Wirtinger
        with reciprocally convex combination for time-varying ones.
    order : int, optional
        Bessel–Legendre order ``N`` (default 2).
    h_max : float, optional
        Upper end of the search; default: the exact constant-delay margin
        (:func:`lmicoop.delay.spectrum.exact_delay_margin`) when
        finite, else 100.
    h_lo : float, optional
        Lower end (tested first); default ``1e-3 h_max`` (above ``h_min`` for
        time-varying delays).
    rtol : float
        Relative width of the final bracket.
    margin : float, optional
        Check margin; default ``1e-9 * system.scale``.

    Returns
    -------
    DelayBound

    Notes
    -----
    Bisection presumes the certifiable set is an interval starting at
    ``h_lo``; a constant-delay certificate at ``h`` speaks of that ``h`` only
    (stability can be lost and regained as ``h`` grows, see
    :func:`lmicoop.delay.spectrum.stability_windows`).

    References
    ----------
    Seuret & Gouaisbaut, Automatica 49 (2013) and SCL 81 (2015); Park, Ko & Jeong,
    Automatica 47 (2011); Fridman & Shaked, IEEE TAC 47 (2002).

    Examples
    --------
    >>> from lmicoop.delay.systems import DelaySystem
    >>> sys = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    >>> b = certify_max_delay(sys, method="jensen", h_max=5.0)
    >>> round(b.value, 2)
    4.47
    """
    check_options(unknown, (), where="certify_max_delay")
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    spec = _spec(variation, rate, method, order)
    rtol = _check_rtol(rtol)
    m = _margin_for(system, margin)
    t0 = time.perf_counter()
    floor = system.h_min if spec["variation"] != "constant" else 0.0
    if h_lo is None and floor == 0.0:
        _require_delay_free_stable(system)
    exact_top = h_max is None
    if h_max is None:
        h_max, exact_top = _default_h_max(system)
    h_max = check_scalar(h_max, name="h_max", low=0.0, strict_low=True)
    if h_max <= floor:
        raise InputValueError(f"h_max = {h_max} must exceed h_min = {floor}")
    explicit_lo = h_lo is not None
    if h_lo is None:
        h_lo = max(1e-3 * h_max, floor + 1e-3 * (h_max - floor))
    h_lo = check_scalar(h_lo, name="h_lo", low=0.0, strict_low=True)
    if not floor < h_lo < h_max:
        raise InputValueError(f"need h_min < h_lo < h_max, got h_lo = {h_lo}, h_max = {h_max}")
    log: list = []
    cache = _SolverCache(parametrized=True)

    def test(h):
        return _test_point(lambda: _program_for(system, h, spec), m, log, h, "h", cache)

    bis = _search(test, h_lo, h_max, rtol=rtol, max_steps=max_steps, test_hi=not exact_top)
    search = {"h_lo": h_lo, "h_max": h_max, "h_lo_given": explicit_lo, "rtol": rtol,
              "max_steps": max_steps, "h_max_is_exact_margin": exact_top}
    return _make_bound("h", bis.best, bis, log, spec, m, t0, system, search=search)


def certify_max_gain(
    builder: Callable[[float], DelaySystem],
    h: float,
    *,
    mu_max: float,
    mu_min: float | None = None,
    variation: str = "constant",
    rate: float | None = None,
    method: str = "auto",
    order: int | None = None,
    rtol: float = 1e-3,
    max_steps: int = 40,
    margin: float | None = None,
    mu_max_is_limit: bool = False,
    **unknown,
) -> DelayBound:
    """Largest verified gain ``mu`` of a family ``mu -> DelaySystem`` at delay scale ``h``.

    Same verification rules and search as :func:`certify_max_delay` over
    ``mu in [mu_min, mu_max]`` (default ``mu_min = 1e-3 mu_max``);
    ``mu_max_is_limit=True`` says ``mu_max`` is known not to be certifiable
    (e.g. the exact gain margin of
    :func:`lmicoop.delay.spectrum.exact_gain_margin`), so it is not
    tried.  Typical use: the low-gain parameter of the Chapter 6/7
    observers, e.g. ``builder = lambda mu: predictor_error_system(corp, G, mu,
    tau1=1.2, tau2=1.2)`` at ``h = 1.2``.

    Returns
    -------
    DelayBound
        ``parameter="gain"``; ``value`` is the certified ``mu``.
    """
    check_options(unknown, (), where="certify_max_gain")
    if not callable(builder):
        raise InputValueError("builder must be a callable mu -> DelaySystem")
    spec = _spec(variation, rate, method, order)
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    mu_max = check_scalar(mu_max, name="mu_max", low=0.0, strict_low=True)
    if mu_min is None:
        mu_min = 1e-3 * mu_max
    mu_min = check_scalar(mu_min, name="mu_min", low=0.0, strict_low=True)
    if not mu_min < mu_max:
        raise InputValueError(f"need mu_min < mu_max, got [{mu_min}, {mu_max}]")
    rtol = _check_rtol(rtol)
    t0 = time.perf_counter()
    log: list = []
    margins: dict = {}
    systems: dict = {}

    def test(mu):
        try:
            system = builder(mu)
        except LmicoopError:
            raise
        except Exception as exc:  # a user callable: report it in one line
            raise InputValueError(f"builder({mu:g}) failed: {type(exc).__name__}: {exc}") from None
        if not isinstance(system, DelaySystem):
            raise InputValueError(
                f"builder({mu:g}) returned {type(system).__name__}, not a DelaySystem"
            )
        margins[mu] = _margin_for(system, margin)
        systems[mu] = system
        prog = _program_for(system, h, spec)
        return _test_point(lambda: prog, margins[mu], log, mu, "gain")

    bis = _search(test, mu_min, mu_max, rtol=rtol, max_steps=max_steps,
                  test_hi=not mu_max_is_limit)
    m = margins.get(bis.best, next(iter(margins.values()), 0.0))
    system = systems.get(bis.best, next(iter(systems.values()), None))
    search = {"h": h, "mu_min": mu_min, "mu_max": mu_max, "rtol": rtol, "max_steps": max_steps,
              "mu_max_is_limit": bool(mu_max_is_limit)}
    return _make_bound("gain", bis.best, bis, log, spec, m, t0, system, fixed_h=h,
                       search=search)
