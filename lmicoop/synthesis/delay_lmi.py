"""Lyapunov–Krasovskii LMI certificates for linear delay systems.

For a :class:`~lmicoop.model.delays.DelaySystem`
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
from dataclasses import dataclass, field
from fractions import Fraction

import cvxpy as cp
import numpy as np

from .. import sdp
from ..claims import Claim, Constraint, number_str
from ..errors import InputValueError, LmicoopError
from ..model.delays import DelaySystem, check_variation
from ..validation import check_options, check_scalar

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
# constant matrices known numerically and as trees; LMI terms
# ---------------------------------------------------------------------------


class _C:
    """A constant matrix with its numeric value and its expression tree."""

    __slots__ = ("val", "tree")

    def __init__(self, val, tree):
        self.val = np.asarray(val, dtype=float)
        self.tree = tree

    @property
    def shape(self):
        return self.val.shape

    @staticmethod
    def eye(n):
        return _C(np.eye(n), _t_eye(n))

    @staticmethod
    def zeros(r, c):
        return _C(np.zeros((r, c)), _t_zeros(r, c))

    @staticmethod
    def data(name, val):
        return _C(val, _t_mat(name))

    @staticmethod
    def total(parts: list[_C]) -> _C:
        return _C(sum(p.val for p in parts), _t_add([p.tree for p in parts]))

    def scaled(self, f) -> _C:
        f = Fraction(f)
        if f == 1:
            return self
        return _C(float(f) * self.val, _t_scale(f, self.tree))

    @staticmethod
    def vstack(rows: list[_C]) -> _C:
        if len(rows) == 1:
            return rows[0]
        return _C(np.vstack([r.val for r in rows]), _t_block([[r.tree] for r in rows]))


def _row(nblk: int, n: int, entries: dict) -> _C:
    """Block row ``[.. c_i ..]`` of ``nblk`` blocks of width ``n``.

    ``entries`` maps a block index to a number (times ``I_n``) or a :class:`_C`.
    """
    vals, trees = [], []
    for b in range(nblk):
        e = entries.get(b)
        if e is None:
            vals.append(np.zeros((n, n)))
            trees.append(_t_zeros(n, n))
        elif isinstance(e, _C):
            vals.append(e.val)
            trees.append(e.tree)
        else:
            c = _C.eye(n).scaled(e)
            vals.append(c.val)
            trees.append(c.tree)
    return _C(np.hstack(vals), _t_block([trees]))


@dataclass
class _Term:
    """``coef * L^T X R`` (``he``: plus its transpose); ``R is None`` means ``L^T X L``."""

    coef: Fraction
    L: _C
    var: str
    R: _C | None = None
    he: bool = False

    def value(self, X):
        R = self.L if self.R is None else self.R
        out = self.L.val.T @ X @ R.val
        if self.he:
            out = out + out.T
        return float(self.coef) * out

    def cvx(self, X):
        R = self.L if self.R is None else self.R
        out = self.L.val.T @ X @ R.val
        if self.he:
            out = out + out.T
        return float(self.coef) * out

    def tree(self):
        R = self.L if self.R is None else self.R
        t = _t_mm([_t_T(self.L.tree), _t_mat(self.var), R.tree])
        if self.he:
            t = _t_sym(t)
        return t if self.coef == 1 else _t_scale(self.coef, t)


@dataclass
class _Lmi:
    name: str
    size: int
    sense: str  # "<" (negative definite) or ">" (positive definite)
    terms: list
    meaning: str = ""

    def tree(self):
        return _t_add([t.tree() for t in self.terms])


@dataclass
class _Program:
    """An LK LMI at one point: variables, LMIs and the data they use."""

    variables: dict  # name -> (rows, cols, symmetric)
    lmis: list
    data: dict  # name -> ndarray (system data referenced by the trees)
    delays: dict  # name -> float (exact values used in the trees)
    statement: str
    reference: str
    parts: list = field(default_factory=list)  # independent sub-SDPs: (variable names, lmis)
    fixed: list = field(default_factory=list)  # (name, tree) with ||tree||_F <= 0 (decoupling)


def _prefixed(prog: _Program, prefix: str) -> _Program:
    if not prefix:
        return prog
    variables = {prefix + k: v for k, v in prog.variables.items()}
    lmis = []
    for lmi in prog.lmis:
        terms = [_Term(t.coef, t.L, prefix + t.var, t.R, t.he) for t in lmi.terms]
        lmis.append(_Lmi(prefix + lmi.name, lmi.size, lmi.sense, terms, lmi.meaning))
    return _Program(variables, lmis, prog.data, prog.delays, prog.statement, prog.reference)


def _sym_var(variables, name, n):
    variables[name] = (n, n, True)
    return name


# ---------------------------------------------------------------------------
# exact decoupling into independent subsystems
# ---------------------------------------------------------------------------


def _selection(n: int, idx) -> _C:
    """``n x len(idx)`` 0/1 matrix selecting the coordinates ``idx`` (a block tree)."""
    m = len(idx)
    val = np.zeros((n, m))
    rows = []  # one 1 x m block per row (a one-column grid)
    for i in range(n):
        if i in idx:
            j = idx.index(i)
            val[i, j] = 1.0
            cells = ([_t_zeros(1, j)] if j else []) + [_t_eye(1)] + (
                [_t_zeros(1, m - j - 1)] if j < m - 1 else [])
            rows.append([cells[0] if len(cells) == 1 else _t_block([cells])])
        else:
            rows.append([_t_zeros(1, m)])
    return _C(val, _t_block(rows))


class _View:
    """The data a builder needs: a whole system, or one exactly decoupled part of it.

    A part ``c`` refers to its own named sub-blocks ``"c<i>:A<k>"``; the
    decoupling constraints tie them to the system data (:func:`_decoupling_trees`).
    """

    def __init__(self, system: DelaySystem, idx=None, prefix: str = ""):
        mats = [system.A0, *system.Ad]
        self.ratios = system.ratios
        self.h_min = system.h_min
        if idx is None:
            self.idx = list(range(system.n))
            self.data = {f"A{k}": a for k, a in enumerate(mats)}
        else:
            self.idx = list(idx)
            self.data = {f"{prefix}A{k}": np.array(a[np.ix_(self.idx, self.idx)])
                         for k, a in enumerate(mats)}
        self._C = [_C.data(name, a) for name, a in self.data.items()]
        self.n = len(self.idx)

    def C(self, k: int) -> _C:
        return self._C[k]


def _components(system: DelaySystem) -> list[list[int]]:
    return system.components()


def _decoupling_trees(system: DelaySystem, comps) -> list[tuple[str, dict]]:
    """``A_k - sum_c Pi_c A_k^(c) Pi_c^T = 0`` for every ``k``: the parts are exact sub-blocks."""
    n = system.n
    sels = [_selection(n, c) for c in comps]
    out = []
    for k in range(system.K + 1):
        blocks = [_t_mm([S.tree, _t_mat(f"c{i}:A{k}"), _t_T(S.tree)])
                  for i, S in enumerate(sels, start=1)]
        out.append((f"decoupling_A{k}", {"op": "sub", "args": [_t_mat(f"A{k}"), _t_add(blocks)]}))
    return out


# ---------------------------------------------------------------------------
# constant delays: Bessel-Legendre of order N (N=0 Jensen, N=1 Wirtinger)
# ---------------------------------------------------------------------------


def _build_constant(system: _View, h: float, order: int) -> _Program:
    n, N = system.n, order
    data = system.data
    # distinct positive delays; zero-ratio terms join A0
    groups: dict[float, list[int]] = {}
    zero = []
    for k, r in enumerate(system.ratios, start=1):
        if r == 0.0:
            zero.append(k)
        else:
            groups.setdefault(float(r * h), []).append(k)
    taus = sorted(groups)
    if not taus or taus[0] <= 0.0:
        raise InputValueError("constant-delay certificate needs h > 0")
    J = len(taus)
    ftau = [Fraction(0)] + [Fraction(t) for t in taus]
    delta = [ftau[j] - ftau[j - 1] for j in range(1, J + 1)]  # exact segment lengths
    nblk = 1 + J + J * N

    def om(j, k):  # index of Omega_{j,k} in zeta (j = 1..J, k = 0..N-1)
        return 1 + J + (j - 1) * N + k

    def E(b):
        return _row(nblk, n, {b: 1})

    a0 = _C.total([system.C(0)] + [system.C(k) for k in zero])
    F0 = _row(
        nblk,
        n,
        {0: a0, **{
            j: _C.total([system.C(k) for k in groups[taus[j - 1]]])
            for j in range(1, J + 1)
        }},
    )

    def Gamma(j, k):  # int_{segment j} L_k(theta) x'(.) dtheta in terms of zeta
        ent = {j - 1: 1, j: -((-1) ** k)}
        for i in range(k - 1, -1, -2):
            ent[om(j, i)] = -2 * (2 * i + 1)
        return _row(nblk, n, ent)

    variables: dict = {}
    nP = (1 + J * N) * n
    P = _sym_var(variables, "P", nP)
    Ss = [_sym_var(variables, f"S{j}", n) for j in range(1, J + 1)]
    Rs = [_sym_var(variables, f"R{j}", n) for j in range(1, J + 1)]
    # x_N = [x; Omega^_{j,k}] (normalised Legendre moments); d/dt Omega^_{j,k} = Gamma_{j,k}/delta_j
    G = _C.vstack([E(0)] + [E(om(j, k)) for j in range(1, J + 1) for k in range(N)])
    H = _C.vstack([F0] + [Gamma(j, k).scaled(1 / delta[j - 1])
                          for j in range(1, J + 1) for k in range(N)])
    phi = [_Term(Fraction(1), G, P, H, he=True)]
    for j in range(1, J + 1):
        phi.append(_Term(Fraction(1), E(j - 1), Ss[j - 1]))
        phi.append(_Term(Fraction(-1), E(j), Ss[j - 1]))
        phi.append(_Term(delta[j - 1] ** 2, F0, Rs[j - 1]))
        for k in range(N + 1):
            phi.append(_Term(Fraction(-(2 * k + 1)), Gamma(j, k), Rs[j - 1]))
    nN = 1 + J * N
    pos = [_Term(Fraction(1), _C.eye(nP), P)]
    for j in range(1, J + 1):
        for k in range(N):
            sel = _row(nN, n, {1 + (j - 1) * N + k: 1})
            pos.append(_Term(Fraction(2 * k + 1) * delta[j - 1], sel, Ss[j - 1]))
    lmis = [
        _Lmi("lk_derivative", nblk * n, "<", phi, "dV/dt <= zeta' Phi zeta"),
        _Lmi("lk_positivity", nP, ">", pos, "V >= x_N' (P + Legendre bound of S) x_N"),
    ]
    for j in range(1, J + 1):
        lmis.append(_Lmi(f"S{j}_pos", n, ">", [_Term(Fraction(1), _C.eye(n), Ss[j - 1])]))
        lmis.append(_Lmi(f"R{j}_pos", n, ">", [_Term(Fraction(1), _C.eye(n), Rs[j - 1])]))
    delays = {f"tau_{k}": float(r * h) for k, r in enumerate(system.ratios, start=1)}
    ref = REFERENCES.get(("constant", N), REFERENCES[("constant", None)])
    if N >= 2:
        ref = f"{REFERENCES[('constant', None)]}, order N={N}"
    statement = (
        f"x' = A0 x + sum_k A_k x(t - tau_k) is exponentially stable for the constant delays "
        f"{', '.join(f'{k} = {v:.10g}' for k, v in delays.items())}"
    )
    return _Program(variables, lmis, data, delays, statement, ref)


# ---------------------------------------------------------------------------
# time-varying delays: Jensen / Wirtinger + reciprocally convex combination
# ---------------------------------------------------------------------------


def _build_varying(
    system: _View, h: float, method: str, variation: str, rate: float | None
) -> _Program:
    n = system.n
    wirt = method == "wirtinger"
    data = system.data
    zero = [k for k, r in enumerate(system.ratios, start=1) if r == 0.0]
    active = [k for k, r in enumerate(system.ratios, start=1) if r > 0.0]
    hm = {k: float(system.ratios[k - 1] * system.h_min) for k in active}
    hM = {k: float(system.ratios[k - 1] * h) for k in active}
    for k in active:
        if not hM[k] > hm[k]:
            raise InputValueError(
                f"time-varying certificate needs h > h_min ({h} <= {system.h_min})"
            )
    # zeta layout: x, fixed points x(t - c), x(t - tau_k), Wirtinger means
    idx: dict = {"x": 0}

    def slot(key):
        if key not in idx:
            idx[key] = len(idx)
        return idx[key]

    for k in active:
        if hm[k] > 0:
            slot(("fix", hm[k]))
        slot(("fix", hM[k]))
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

    def pt_hm(k):
        return "x" if hm[k] == 0 else ("fix", hm[k])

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

    variables: dict = {}
    I_n = _C.eye(n)
    extra: list[_Lmi] = []
    vertex_terms: list[list[_Term]] = [[]]
    if not wirt:
        P = _sym_var(variables, "P", n)
        phi = [_Term(Fraction(1), E("x"), P, F0, he=True)]
        extra.append(_Lmi("P_pos", n, ">", [_Term(Fraction(1), I_n, P)]))
    else:
        # augmented state (Seuret & Gouaisbaut 2013) x~ = [x; mean of x over
        # [t-hM_k, t-hm_k]; mean over [t-hm_k, t] (hm_k > 0)]: x~ = G(tau) zeta is affine
        # in each tau_k, so the derivative LMI is imposed at every vertex tau_k in {hm_k, hM_k}.
        aug = [("I", k) for k in active] + [("J", k) for k in active if hm[k] > 0]
        na = 1 + len(aug)
        P = _sym_var(variables, "P", na * n)
        H = _C.vstack(
            [F0]
            + [_row(nblk, n, {idx[pt_hm(k)]: 1, idx[("fix", hM[k])]: -1}).scaled(
                1 / (Fraction(hM[k]) - Fraction(hm[k]))) for k in active]
            + [_row(nblk, n, {0: 1, idx[pt_hm(k)]: -1}).scaled(1 / Fraction(hm[k]))
               for k in active if hm[k] > 0]
        )
        vertex_terms = []
        for corner in itertools.product((0, 1), repeat=len(active)):
            rows = [E("x")]
            for k, c in zip(active, corner):
                fhm, fhM = Fraction(hm[k]), Fraction(hM[k])
                tau = fhM if c else fhm
                ent = {}
                if tau - fhm != 0:
                    ent[idx[("nu1", k)]] = (tau - fhm) / (fhM - fhm)
                if fhM - tau != 0:
                    ent[idx[("nu2", k)]] = (fhM - tau) / (fhM - fhm)
                rows.append(_row(nblk, n, ent))
            for k in active:
                if hm[k] > 0:
                    rows.append(_row(nblk, n, {idx[("nu0", k)]: 1}))
            vertex_terms.append([_Term(Fraction(1), _C.vstack(rows), P, H, he=True)])
        phi = []
        pos = [_Term(Fraction(1), _C.eye(na * n), P)]
        extra.append(_Lmi("lk_positivity", na * n, ">", pos,
                          "V >= x~' (P + Jensen bound of Q2, U) x~"))
    m = 2 if wirt else 1  # blocks per Jensen/Wirtinger vector
    for k in active:
        fhm, fhM = Fraction(hm[k]), Fraction(hM[k])
        dlt = fhM - fhm
        ph = pt_hm(k)
        Q2 = _sym_var(variables, f"Q2_{k}", n)
        phi += [_Term(Fraction(1), E(ph), Q2), _Term(Fraction(-1), E(("fix", hM[k])), Q2)]
        extra.append(_Lmi(f"Q2_{k}_pos", n, ">", [_Term(Fraction(1), I_n, Q2)]))
        if wirt:
            sel = _row(na, n, {1 + active.index(k): 1})
            pos.append(_Term(dlt, sel, Q2))
        if variation == "rate":
            Q1 = _sym_var(variables, f"Q1_{k}", n)
            phi += [
                _Term(Fraction(1), E(ph), Q1),
                _Term(-(1 - Fraction(rate)), E(("tau", k)), Q1),
            ]
            extra.append(_Lmi(f"Q1_{k}_pos", n, ">", [_Term(Fraction(1), I_n, Q1)]))
        if hm[k] > 0:
            U = _sym_var(variables, f"U_{k}", n)
            R1 = _sym_var(variables, f"R1_{k}", n)
            phi += [_Term(Fraction(1), E("x"), U), _Term(Fraction(-1), E(ph), U)]
            phi.append(_Term(fhm**2, F0, R1))
            for c, v in enumerate(pieces("x", ph, ("nu0", k))):
                phi.append(_Term(Fraction(-(2 * c + 1)), v, R1))
            extra.append(_Lmi(f"U_{k}_pos", n, ">", [_Term(Fraction(1), I_n, U)]))
            if wirt:
                sel = _row(na, n, {aug.index(("J", k)) + 1: 1})
                pos.append(_Term(fhm, sel, U))
            extra.append(_Lmi(f"R1_{k}_pos", n, ">", [_Term(Fraction(1), I_n, R1)]))
        R2 = _sym_var(variables, f"R2_{k}", n)
        X = f"X_{k}"
        variables[X] = (m * n, m * n, False)
        phi.append(_Term(dlt**2, F0, R2))
        xi1 = pieces(ph, ("tau", k), ("nu1", k))
        xi2 = pieces(("tau", k), ("fix", hM[k]), ("nu2", k))
        for c in range(m):
            phi.append(_Term(Fraction(-(2 * c + 1)), xi1[c], R2))
            phi.append(_Term(Fraction(-(2 * c + 1)), xi2[c], R2))
        phi.append(_Term(Fraction(-1), _C.vstack(xi1), X, _C.vstack(xi2), he=True))
        # reciprocally convex matrix [[R~, X], [X', R~]] >= 0, R~ = diag(R, 3R) (Wirtinger)
        rcc = []
        for c in range(2 * m):
            rcc.append(_Term(Fraction(2 * (c % m) + 1), _row(2 * m, n, {c: 1}), R2))
        sel1 = _C.vstack([_row(2 * m, n, {c: 1}) for c in range(m)])
        sel2 = _C.vstack([_row(2 * m, n, {m + c: 1}) for c in range(m)])
        rcc.append(_Term(Fraction(1), sel1, X, sel2, he=True))
        extra.append(_Lmi(f"rcc_{k}", 2 * m * n, ">", rcc, "reciprocally convex combination"))
        extra.append(_Lmi(f"R2_{k}_pos", n, ">", [_Term(Fraction(1), I_n, R2)]))
    if len(vertex_terms) == 1:
        lmis = [_Lmi("lk_derivative", nblk * n, "<", vertex_terms[0] + phi,
                     "dV/dt <= zeta' Phi zeta")]
    else:
        lmis = [
            _Lmi(f"lk_derivative_v{v}", nblk * n, "<", vt + phi,
                 f"dV/dt <= zeta' Phi zeta at delay vertex {v}")
            for v, vt in enumerate(vertex_terms)
        ]
    lmis += extra
    delays = {}
    for k in active:
        delays[f"tau_{k}_max"] = hM[k]
        if hm[k] > 0:
            delays[f"tau_{k}_min"] = hm[k]
    rng = ", ".join(f"tau_{k}(t) in [{hm[k]:.10g}, {hM[k]:.10g}]" for k in active)
    if variation == "rate":
        what = f"differentiable delays with tau_k'(t) <= {rate:.10g}"
    else:
        what = "any piecewise-continuous delays (no rate bound)"
    statement = (
        f"x' = A0 x + sum_k A_k x(t - tau_k(t)) is exponentially stable for {what}, {rng}"
    )
    return _Program(variables, lmis, data, delays, statement, REFERENCES[("varying", method)])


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


def _solve_part(variables: dict, lmis: list):
    X = {}
    for name, (r, c, symm) in variables.items():
        X[name] = cp.Variable((r, c), symmetric=True) if symm else cp.Variable((r, c))
    t = cp.Variable()
    cons = []
    for lmi in lmis:
        F = sum(term.cvx(X[term.var]) for term in lmi.terms)
        Fs = sdp.sym(F)
        eye = np.eye(lmi.size)
        cons.append(Fs + t * eye << 0 if lmi.sense == "<" else Fs - t * eye >> 0)
    # normalisation (the LMIs are homogeneous): sum of traces of the symmetric variables
    sym_names = [k for k, (_r, _c, symm) in variables.items() if symm]
    cons.append(sum(cp.trace(X[k]) for k in sym_names) <= sum(variables[k][0] for k in sym_names))
    cons.append(t <= 1)
    res = sdp.solve(cp.Maximize(t), cons, variables={**X, "t": t}, settings=SOLVER_SETTINGS)
    values = {}
    for name, (_r, _c, symm) in variables.items():
        if name in res.values:
            v = np.array(res.values[name], dtype=float)
            values[name] = (v + v.T) / 2 if symm else v
    tval = float(res.values["t"]) if "t" in res.values else None
    return res, values, tval


def _solve_program(prog: _Program):
    """Maximise the common margin ``t`` of the LMIs (variables normalised by their traces).

    Each exactly decoupled part is an independent SDP; the returned status is
    ``"optimal"`` only when every part is, and ``t`` is the smallest margin.
    """
    parts = prog.parts or [(list(prog.variables), prog.lmis)]
    values, ts, statuses, solvers, attempts = {}, [], [], [], []
    for names, lmis in parts:
        res, vals, tval = _solve_part({k: prog.variables[k] for k in names}, lmis)
        values.update(vals)
        ts.append(tval)
        statuses.append(res.status)
        solvers.append(res.solver)
        attempts.extend(res.attempts)
    status = "optimal" if all(st == "optimal" for st in statuses) else next(
        st for st in statuses if st != "optimal")
    tval = None if any(t is None for t in ts) else min(ts)
    res = sdp.SolveResult(status, {}, None, "+".join(sorted(set(solvers))), attempts)
    return res, values, tval


def _check_point(prog: _Program, values: dict, margin: float) -> tuple[bool, dict]:
    """Solver-free check of every LMI of ``prog`` at the decision matrices ``values``.

    Each LMI is rebuilt from its expression tree with numpy from the system
    data and the decision matrices; an LMI with sense ``"<"`` passes when its
    largest eigenvalue is ``<= -margin``, one with sense ``">"`` when its
    smallest is ``>= margin``.  (Floating-point check; the rigorous checker of
    :mod:`lmicoop.verification` is meant to replace this one function.)

    Returns
    -------
    ok : bool
    slack : dict
        LMI name -> signed slack (``-lambda_max`` or ``lambda_min``), positive when it holds.
    """
    env = {**prog.data, **values}
    slack = {}
    ok = True
    for name, tree in prog.fixed:
        M = evaluate_expr(tree, env)
        nrm = float(np.linalg.norm(M))
        slack[name] = -nrm
        if not nrm <= 0.0:
            ok = False
    for lmi in prog.lmis:
        try:
            M = evaluate_expr(lmi.tree(), env)
        except KeyError:
            return False, {lmi.name: float("nan")}
        M = 0.5 * (M + M.T)
        if not np.all(np.isfinite(M)):
            return False, {lmi.name: float("nan")}
        ev = np.linalg.eigvalsh(M)
        s = float(-ev[-1]) if lmi.sense == "<" else float(ev[0])
        slack[lmi.name] = s
        if not s >= margin:
            ok = False
    return ok, slack


@dataclass
class _Point:
    program: _Program
    values: dict
    t: float | None
    slack: dict
    status: str


def _test_point(prog_fn: Callable[[], _Program], margin: float, log: list, x: float, label):
    t0 = time.perf_counter()
    prog = prog_fn()
    res, values, tval = _solve_program(prog)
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
        lmi_slack = [v for k, v in slack.items() if not k.startswith("decoupling")]
        entry["min_slack"] = min(lmi_slack) if lmi_slack else None
    entry["verdict"] = verdict
    entry["time_s"] = round(time.perf_counter() - t0, 4)
    entry["solver"] = res.solver
    log.append(entry)
    return verdict, _Point(prog, values, tval, slack, res.status)


# ---------------------------------------------------------------------------
# result
# ---------------------------------------------------------------------------


def _short(x):
    return "None" if x is None else f"{x:.6g}"


@dataclass(frozen=True, eq=False)
class DelayBound:
    """Largest *verified* delay scale (or gain) of a Lyapunov–Krasovskii LMI.

    Attributes
    ----------
    parameter : str
        ``"h"`` (from :func:`certify_max_delay`) or ``"gain"`` (:func:`certify_max_gain`).
    value : float or None
        The certified value: the largest point whose LMI solution passed the
        solver-free check (``None`` when no point was verified).
    h : float or None
        Delay scale of the certified point (the fixed ``h`` for a gain bound).
    gain : float or None
        Certified gain (gain bounds only).
    variation, rate, method, order
        What was certified (see :mod:`lmicoop.model.delays`).
    delays : dict
        Delay values (exact floats used in the LMI) at the certified point.
    bracket : tuple
        Final bisection bracket ``(verified, not verified)``.
    steps : tuple of dict
        Every point tried: value, solver status, margin ``t`` reached, verdict, time.
    margin : float
        Margin of the check (``<= -margin`` / ``>= margin``).
    constraints : tuple of Constraint
        The LMIs at the certified point as expression trees.
    decision : dict
        Decision matrices at the certified point.
    data : dict
        System matrices referenced by the trees.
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

    @property
    def certified(self) -> bool:
        """True when some point was verified."""
        return self.value is not None

    def matrices(self) -> dict:
        """Name -> ndarray of every matrix the constraint trees reference."""
        return {**{k: np.array(v) for k, v in self.data.items()},
                **{k: np.array(v) for k, v in self.decision.items()}}

    def claims(self) -> list[Claim]:
        """The certificate claims (empty when nothing was certified)."""
        if not self.certified:
            return []
        values = {k: v for k, v in self.delays.items()}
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
            "delays": {k: number_str(v) for k, v in self.delays.items()},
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


def _make_bound(parameter, best, bis, log, spec, margin, t0, system_name, fixed_h=None):
    point: _Point | None = bis.best_payload
    if best is None or point is None:
        return DelayBound(
            parameter=parameter, value=None, h=fixed_h, gain=None, variation=spec["variation"],
            rate=spec["rate"], method=spec["method"], order=spec["order"], delays={},
            bracket=tuple(bis.bracket), steps=tuple(log), margin=margin,
            time_s=time.perf_counter() - t0, system_name=system_name,
        )
    prog = point.program
    mstr = number_str(margin)
    cons = tuple(Constraint(lmi.name, lmi.tree(), lmi.sense, mstr) for lmi in prog.lmis)
    cons += tuple(Constraint(name, tree, "norm<=", "0") for name, tree in prog.fixed)
    return DelayBound(
        parameter=parameter,
        value=float(best),
        h=float(best) if parameter == "h" else fixed_h,
        gain=float(best) if parameter == "gain" else None,
        variation=spec["variation"],
        rate=spec["rate"],
        method=spec["method"],
        order=spec["order"],
        delays=dict(prog.delays),
        bracket=tuple(float(b) for b in bis.bracket),
        steps=tuple(log),
        margin=margin,
        constraints=cons,
        decision={k: np.array(v) for k, v in point.values.items()},
        data={k: np.array(v) for k, v in prog.data.items()},
        statement=prog.statement + (f" (gain {best:.10g})" if parameter == "gain" else ""),
        reference=prog.reference,
        time_s=time.perf_counter() - t0,
        system_name=system_name,
    )


def _spec(variation, rate, method, order):
    variation, rate = check_variation(variation, rate)
    method, order = _resolve_method(variation, method, order)
    return {"variation": variation, "rate": rate, "method": method, "order": order}


def _program_for(system: DelaySystem, h: float, spec: dict) -> _Program:
    """The LK program at ``h``; an exactly decoupled system gets one sub-program per part."""
    comps = _components(system)
    if len(comps) == 1:
        views = [(_View(system), "")]
    else:
        views = [(_View(system, c, f"c{i}:"), f"c{i}:") for i, c in enumerate(comps, start=1)]
    progs = []
    for view, prefix in views:
        if spec["variation"] == "constant":
            prog = _build_constant(view, h, spec["order"])
        else:
            prog = _build_varying(view, h, spec["method"], spec["variation"], spec["rate"])
        progs.append(_prefixed(prog, prefix))
    first = progs[0]
    if len(progs) == 1:
        first.parts = [(list(first.variables), first.lmis)]
        return first
    variables, lmis, parts = {}, [], []
    data = {"A0": system.A0, **{f"A{k}": a for k, a in enumerate(system.Ad, start=1)}}
    for prog in progs:
        data.update(prog.data)
        variables.update(prog.variables)
        lmis.extend(prog.lmis)
        parts.append((list(prog.variables), prog.lmis))
    coords = "; ".join("{" + ", ".join(str(i + 1) for i in c) + "}" for c in comps)
    statement = (
        f"{first.statement}. The system decouples exactly into {len(comps)} subsystems on the "
        f"coordinates {coords} (data and decision matrices prefixed c1:, c2:, ...), each with "
        f"its own LK certificate"
    )
    return _Program(variables, lmis, data, first.delays, statement, first.reference,
                    parts, _decoupling_trees(system, comps))


def _margin_for(system: DelaySystem, margin) -> float:
    if margin is None:
        return MARGIN_REL * system.scale
    return check_scalar(margin, name="margin", low=0.0, strict_low=True)


def _check_rtol(rtol) -> float:
    return check_scalar(rtol, name="rtol", low=0.0, strict_low=True, high=0.5)


def _bisect_verified(test, lo: float, hi: float, *, rtol: float, max_steps: int, tries: int = 6):
    """:func:`lmicoop.sdp.bisect` from the first verified point of a short upward scan.

    When ``lo`` is not verified (often a conditioning failure at tiny delays),
    up to ``tries`` geometrically spaced points in ``(lo, hi)`` are tried before
    giving up; the bisection then starts from the first verified one.  Results
    are cached, so no point is solved twice.
    """
    cache: dict = {}

    def cached(x):
        if x not in cache:
            cache[x] = test(x)
        return cache[x]

    start = lo
    if cached(lo)[0] is not True:
        for x in np.geomspace(lo, hi, tries + 2)[1:-1]:
            if cached(float(x))[0] is True:
                start = float(x)
                break
    return sdp.bisect(cached, start, hi, rtol=rtol, max_steps=max_steps)


def _default_h_max(system: DelaySystem) -> float:
    """Exact constant-delay margin when finite (no sound certificate exceeds it), else 100."""
    try:
        from ..analysis.delay_spectrum import exact_delay_margin

        hstar = exact_delay_margin(system)
    except LmicoopError:
        return 100.0
    if np.isfinite(hstar) and hstar > 0:
        return float(hstar)
    return 100.0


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
    ``h`` is feasible and passes the solver-free check, else ``None``.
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
    return _make_bound("h", h if verdict else None, bis, log, spec, m, t0, system.name)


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

    Bisection (:func:`lmicoop.sdp.bisect`) over ``h in [h_lo, h_max]``; at each
    point the LMI is solved maximising a common margin, and the point counts as
    verified only if the solver status is optimal, the margin reached is at
    least ``10 * margin`` and :func:`_check_point` (numpy, no solver) confirms
    every LMI with ``margin``.  Any other outcome is "not verified": the bound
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
        (:func:`lmicoop.analysis.delay_spectrum.exact_delay_margin`) when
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
    :func:`lmicoop.analysis.delay_spectrum.stability_windows`).

    References
    ----------
    Seuret & Gouaisbaut, Automatica 49 (2013) and SCL 81 (2015); Park, Ko & Jeong,
    Automatica 47 (2011); Fridman & Shaked, IEEE TAC 47 (2002).

    Examples
    --------
    >>> from lmicoop.model.delays import DelaySystem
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
    if h_max is None:
        h_max = _default_h_max(system)
    h_max = check_scalar(h_max, name="h_max", low=0.0, strict_low=True)
    floor = system.h_min if spec["variation"] != "constant" else 0.0
    if h_max <= floor:
        raise InputValueError(f"h_max = {h_max} must exceed h_min = {floor}")
    if h_lo is None:
        h_lo = max(1e-3 * h_max, floor + 1e-3 * (h_max - floor))
    h_lo = check_scalar(h_lo, name="h_lo", low=0.0, strict_low=True)
    if not floor < h_lo < h_max:
        raise InputValueError(f"need h_min < h_lo < h_max, got h_lo = {h_lo}, h_max = {h_max}")
    log: list = []

    def test(h):
        return _test_point(lambda: _program_for(system, h, spec), m, log, h, "h")

    bis = _bisect_verified(test, h_lo, h_max, rtol=rtol, max_steps=max_steps)
    return _make_bound("h", bis.best, bis, log, spec, m, t0, system.name)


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
    **unknown,
) -> DelayBound:
    """Largest verified gain ``mu`` of a family ``mu -> DelaySystem`` at delay scale ``h``.

    Same verification rules as :func:`certify_max_delay`, bisecting over
    ``mu in [mu_min, mu_max]`` (``mu_min`` tested first; default
    ``1e-3 mu_max``).  Typical use: the low-gain parameter of the Chapter 6/7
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
    names: dict = {}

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
        names[mu] = system.name
        prog = _program_for(system, h, spec)
        return _test_point(lambda: prog, margins[mu], log, mu, "gain")

    bis = _bisect_verified(test, mu_min, mu_max, rtol=rtol, max_steps=max_steps)
    m = margins.get(bis.best, next(iter(margins.values()), 0.0))
    name = names.get(bis.best, next(iter(names.values()), ""))
    return _make_bound("gain", bis.best, bis, log, spec, m, t0, name, fixed_h=h)
