"""Delay-independent certificates for *positive* delay systems (found by LPs).

A linear delay system ``x' = A0 x + sum_k A_k x(t - tau_k(t))`` is *positive*
when ``A0`` is Metzler (off-diagonal entries ``>= 0``) and every ``A_k >= 0``
entrywise.  For such a system, with ``M = A0 + sum_k A_k`` (itself Metzler),
the following are equivalent and each certifies stability **for every bounded
delay** (constant or time-varying, no rate bound, any heterogeneity):

* ``M`` is Hurwitz;
* there is ``v > 0`` with ``v^T M < 0`` (componentwise).  Then
  ``V(x_t) = v^T x(t) + sum_k int_{t - tau_k}^t v^T A_k x(s) ds`` is a linear
  copositive Lyapunov-Krasovskii functional: on nonnegative solutions and
  constant delays ``dV/dt = v^T M x(t) <= -min_j |(v^T M)_j| |x(t)|_1``
  (Haddad & Chellaboina, Syst. Control Lett. 51, 2004; Ait Rami, POSTA 2009);
* there is ``w > 0`` with ``M w < 0``.  Then for **arbitrary** delays
  ``tau_k(t) in [0, tau_bar]`` (measurable, jumps allowed, as in Table 8.1) and
  *any* (signed) initial function, ``|x_i(t)| <= w_i sup_{theta} ||phi(theta)||_w``
  (``||x||_w = max_i |x_i| / w_i``): by comparison with the positive system
  (``A0`` Metzler, ``A_k >= 0``), the box ``|x| <= c w`` is invariant, and
  ``||x(t)||_w <= e^{-lambda t} sup ||phi||_w`` with ``lambda > 0`` the largest
  rate with ``(A0 + lambda I + e^{lambda tau_bar} sum A_k) w <= 0`` (Ait Rami 2009;
  Liu, Yu & Wang, IEEE TAC 55, 2010; Shen & Zheng, IEEE TAC 60, 2015).

Both vectors are found by a linear program (:func:`scipy.optimize.linprog`, not
an SDP) and stored in the certificate; every inequality becomes a 1x1
constraint (``select`` of one entry), so the verifier checks them exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog

from ..claims import Claim, Constraint, number_str
from ..delay import DelaySystem
from ..errors import AssumptionError, InputValueError, SolverError

__all__ = ["PositiveCertificate", "certify_positive", "positive_decay_rate", "positive_claims",
           "sign_violations", "comparison_matrix", "EPS"]

REFERENCE = ("positive delay systems: Haddad & Chellaboina, SCL 51 (2004); Ait Rami, POSTA "
             "2009; Liu, Yu & Wang, IEEE TAC 55 (2010)")


def _t(op, **kw):
    return {"op": op, **kw}


def _mat(name):
    return _t("mat", name=name)


def _sel(tree, i, j):
    return _t("select", arg=tree, rows=[int(i)], cols=[int(j)])


def _M_tree(K: int) -> dict:
    args = [_mat("A0")] + [_mat(f"A{k}") for k in range(1, K + 1)]
    return args[0] if len(args) == 1 else _t("add", args=args)


def sign_violations(system: DelaySystem) -> list[str]:
    """Entries that break positivity: negative off-diagonal of ``A0`` or negative ``A_k``."""
    out = []
    A0 = system.A0
    n = system.n
    for i in range(n):
        for j in range(n):
            if i != j and A0[i, j] < 0:
                out.append(f"A0[{i},{j}] = {A0[i, j]:.6g} < 0 (A0 is not Metzler)")
    for k, A in enumerate(system.Ad, start=1):
        for i, j in zip(*np.nonzero(A < 0)):
            out.append(f"A{k}[{i},{j}] = {A[i, j]:.6g} < 0 (delayed term not nonnegative)")
    return out


def _lp_vector(M: np.ndarray, *, left: bool) -> tuple[np.ndarray | None, dict]:
    """Minimal ``v >= 0`` with ``(v^T M)_j <= -1`` (left) or ``(M w)_i <= -1`` (right).

    For a Metzler ``M`` the LP is feasible iff ``M`` is Hurwitz, and then its solution
    is ``-M^{-T} 1 > 0`` (resp. ``-M^{-1} 1``).  Returns ``(None, info)`` when the LP
    reports infeasibility.
    """
    n = M.shape[0]
    G = M.T if left else M
    res = linprog(np.ones(n), A_ub=G, b_ub=-np.ones(n), bounds=[(0.0, None)] * n,
                  method="highs")
    info = {"status": int(res.status), "message": str(res.message),
            "side": "left" if left else "right"}
    if res.status == 2:
        return None, info
    if res.status != 0 or res.x is None:
        raise SolverError(f"positive-system LP ({info['side']} vector): status {res.status} "
                          f"({res.message}); verdict unknown")
    return np.asarray(res.x, dtype=float), info


@dataclass(frozen=True, eq=False)
class PositiveCertificate:
    """Evidence that a positive delay system is stable for every bounded delay.

    Attributes
    ----------
    system : DelaySystem
    v, w : ndarray
        ``v > 0`` with ``v^T M < 0`` and ``w > 0`` with ``M w < 0`` (``M = A0 + sum A_k``).
    slack_v, slack_w : float
        ``-max_j (v^T M)_j`` and ``-max_i (M w)_i`` (floating point).
    lp : dict
        LP statuses (provenance).
    """

    system: DelaySystem
    v: np.ndarray
    w: np.ndarray
    slack_v: float
    slack_w: float
    lp: dict = field(default_factory=dict)

    @property
    def M(self) -> np.ndarray:
        return self.system.delay_free_matrix()

    def matrices(self) -> dict:
        out = {"A0": self.system.A0}
        out.update({f"A{k}": a for k, a in enumerate(self.system.Ad, start=1)})
        out["v"] = self.v.reshape(-1, 1)
        out["w"] = self.w.reshape(-1, 1)
        out["one"] = np.ones((self.system.n, 1))
        return out

    def claims(self) -> list[Claim]:
        return positive_claims(self.system, self.v, self.w)

    def decay_rate(self, tau_bar: float) -> float:
        """Largest ``lambda`` with ``||x(t)||_w <= e^{-lambda t} sup ||phi||_w`` for delays
        in ``[0, tau_bar]`` (floating point, for reports)."""
        return positive_decay_rate(self.system, tau_bar)


def _margin(x: float) -> str:
    """Half of a positive float slack, as an exact string (the verifier proves it)."""
    return number_str(0.5 * float(x))


#: Entry tolerance of the sign claims: every entry is proved ``>= -EPS`` (a strict,
#: decidable inequality in both verification modes; an exact zero is proved by
#: ``0 + EPS >= EPS/2``) and the decrease claims are proved for the comparison matrix
#: ``M + 2 EPS (K+1) 1 1^T``, which dominates ``|A0|_offdiag + diag(A0) + sum |A_k|``.
EPS = 2.0**-60


#: the claims of :func:`positive_claims`: name -> (kind, statement)
_CLAIMS = {
    "positive_structure": (
        "sign",
        "A0 is Metzler and every delayed matrix A_k is entrywise nonnegative, up to eps = 2^-60: "
        "every off-diagonal entry of A0 and every entry of A_k is >= -eps, so the comparison "
        "system with matrices A0 + 2 eps 1 1^T, A_k + 2 eps 1 1^T (which dominate |x|' "
        "entrywise) is a positive delay system with delay-free matrix "
        "M~ = A0 + sum_k A_k + 2 eps (K+1) 1 1^T"),
    "copositive_lk": (
        "lp",
        "v > 0 and v^T M~ < 0 componentwise: the linear copositive Lyapunov-Krasovskii "
        "functional V = v^T y(t) + sum_k int_{t-tau_k}^t v^T A~_k y(s) ds of the comparison "
        "system decreases for every constant delay, so the Metzler matrix M~ is Hurwitz; with "
        "positive_structure, x' = A0 x + sum_k A_k x(t - tau_k(t)) is asymptotically stable "
        "for every bounded delay (constant or time-varying, no rate bound)"),
    "max_separable": (
        "lp",
        "w > 0 and M~ w < 0 componentwise: with positive_structure, |x_i(t)| <= w_i "
        "sup_theta ||phi(theta)||_w (||x||_w = max_i |x_i|/w_i) for all t and every "
        "measurable delay tau_k(t) in [0, tau_bar], any tau_bar, and x(t) -> 0 exponentially "
        "(the box |y| <= c w is invariant for the positive comparison system, which bounds "
        "|x|)"),
}


def _sign_constraint(name: str, A: np.ndarray, i: int, j: int) -> Constraint:
    """``A[i, j] >= -EPS`` as the strict 1x1 constraint ``A[i, j] + EPS >= (A[i, j] + EPS)/2``."""
    a = float(A[i, j])
    tree = _t("add", args=[_sel(_mat(name), i, j), _t("scale", factor=number_str(EPS),
                                                       arg=_t("eye", n=1))])
    what = "metzler" if name == "A0" else "nonneg"
    return Constraint(f"{name}_{i}_{j}_{what}", tree, ">", _margin(max(a, 0.0) + EPS))


def _comparison_tree(K: int) -> dict:
    """``M~ = A0 + sum_k A_k + 2 EPS (K+1) 1 1^T`` (``1`` the stored column ``one``)."""
    c = 2.0 * EPS * (K + 1)
    J = _t("matmul", args=[_mat("one"), _t("T", arg=_mat("one"))])
    return _t("add", args=[_M_tree(K), _t("scale", factor=number_str(c), arg=J)])


def comparison_matrix(system: DelaySystem) -> np.ndarray:
    """The float value of ``M~`` (see :data:`EPS`)."""
    n = system.n
    return system.delay_free_matrix() + 2.0 * EPS * (system.K + 1) * np.ones((n, n))


def positive_claims(system: DelaySystem, v: np.ndarray, w: np.ndarray) -> list[Claim]:
    """The three claims of a positive-system certificate over ``A0, A1.., v, w, one``."""
    n, K = system.n, system.K
    Mc = comparison_matrix(system)
    v = np.asarray(v, dtype=float).reshape(-1)
    w = np.asarray(w, dtype=float).reshape(-1)
    sign = []
    mats = [("A0", system.A0)] + [(f"A{k}", a) for k, a in enumerate(system.Ad, start=1)]
    for name, A in mats:
        for i in range(n):
            for j in range(n):
                if name == "A0" and i == j:
                    continue
                sign.append(_sign_constraint(name, A, i, j))
    Mt = _comparison_tree(K)
    vM = v @ Mc
    Mw = Mc @ w
    cv = [Constraint(f"v_{i}_pos", _sel(_mat("v"), i, 0), ">", _margin(v[i])) for i in range(n)]
    cv += [Constraint(f"vM_{j}_neg", _sel(_t("matmul", args=[_t("T", arg=_mat("v")), Mt]), 0, j),
                      "<", _margin(-vM[j])) for j in range(n)]
    cw = [Constraint(f"w_{i}_pos", _sel(_mat("w"), i, 0), ">", _margin(w[i])) for i in range(n)]
    cw += [Constraint(f"Mw_{i}_neg", _sel(_t("matmul", args=[Mt, _mat("w")]), i, 0), "<",
                      _margin(-Mw[i])) for i in range(n)]
    eps = {"eps": number_str(EPS)}
    return [Claim(name=name, reference=REFERENCE, kind=kind, values=eps, statement=statement,
                  constraints=tuple(cons))
            for (name, (kind, statement)), cons in zip(_CLAIMS.items(), (sign, cv, cw))]


def certify_positive(system: DelaySystem) -> PositiveCertificate:
    """LP certificate that a positive delay system is stable for every bounded delay.

    Raises
    ------
    AssumptionError
        When the system is not positive (``A0`` not Metzler or some ``A_k`` has a
        negative entry) or ``M = A0 + sum A_k`` is not Hurwitz (no ``v > 0`` with
        ``v^T M < 0``): for the microgrid, when ``-H`` is not Metzler-Hurwitz.
    SolverError
        When the LP does not report success (verdict unknown).
    """
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    bad = sign_violations(system)
    if bad:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise AssumptionError(f"not a positive delay system: {bad[0]}{more}")
    M = comparison_matrix(system)
    v, iv = _lp_vector(M, left=True)
    w, iw = _lp_vector(M, left=False)
    if v is None or w is None:
        raise AssumptionError(
            "A0 + sum_k A_k is Metzler but not Hurwitz (the LP proves there is no v > 0 with "
            "v^T M < 0): for the microgrid, -H is not Metzler-Hurwitz (Assumption 8.2.1 fails)")
    vM = v @ M
    Mw = M @ w
    slack_v, slack_w = float(-np.max(vM)), float(-np.max(Mw))
    if not (slack_v > 0 and slack_w > 0 and np.all(v > 0) and np.all(w > 0)):
        raise SolverError("positive-system LP returned a point that fails the float check; "
                          "verdict unknown")
    return PositiveCertificate(system, v, w, slack_v, slack_w, {"v": iv, "w": iw})


def positive_decay_rate(system: DelaySystem, tau_bar: float, *, tol: float = 1e-10) -> float:
    """Largest ``lambda >= 0`` with ``A0 + lambda I + e^{lambda tau_bar} sum A_k`` Hurwitz-or-
    singular (Perron root ``<= 0``): the rate of the max-separable bound for delays in
    ``[0, tau_bar]``.  Returns 0.0 when the system is not positive or ``M`` is not Hurwitz."""
    if sign_violations(system):
        return 0.0
    n = system.n
    S = sum(system.Ad)

    def perron(lam):
        return float(np.max(np.linalg.eigvals(system.A0 + lam * np.eye(n)
                                              + math.exp(lam * tau_bar) * S).real))

    if perron(0.0) >= 0:
        return 0.0
    lo, hi = 0.0, 1.0
    while perron(hi) < 0 and hi < 1e6:
        lo, hi = hi, 2 * hi
    while hi - lo > tol * max(1.0, hi):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if perron(mid) < 0 else (lo, mid)
    return lo
