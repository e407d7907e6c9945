"""Closed-form delay and gain bounds of thesis Chapters 6 and 7, implemented literally.

One function per equation; each takes the scalar ingredients the equation
uses, so a printed number can be traced to its inputs:

=================  ===========================================================
function           equation
=================  ===========================================================
``gamma_star``     Proposition 1: ``gamma* = min{gamma > 0 : S^T + S + gamma I > 0}``
``omega_prop1``    Proposition 1: ``omega = q - 1``
``eps_d``          Lemma 6.2.1 / 6.2.2: ``||e^{-tau S}||^2 e^{omega gamma* tau}``
``sigma_L``        ``||calL||^2``;  ``sigma_G``: ``||G C||^2``;  ``sigma_M``: ``||M||^2``
``observer_M``     ``M = I(x)S - mu calL(x)I - mu G C`` ((6.20), (7.8))
``alpha_lmi``      largest ``alpha`` with ``M^T(Sigma(x)P) + (Sigma(x)P)M <= -alpha I``
``c0_711``         ``c0 = (N-1) d_out,max^2 + (N-1) d_in,max^2 + 1`` (Theorem 7.2.1)
``mu_bar_623``     (6.23), Lemma 6.2.1 (``tau1 = tau2``)
``mu_bar_633``     (6.33) solved for ``mu`` when ``alpha = a mu`` (the Example 6.5 route)
``mu_bar_643``     (6.43), Lemma 6.2.2 (``tau1 != tau2``)
``mu_bar_645``     (6.45) solved for ``mu`` when ``alpha = a mu``
``mu_bar_646``     (6.46), semi-simple ``S``
``D_bar_711``      (7.11), Theorem 7.2.1 (time-varying delays, no rate bound)
``mu_star_723``    (7.23), Remark 7.2.2
=================  ===========================================================

:func:`thesis_example_ch6` builds the data of Examples 6.5 / 7.4 and
:func:`thesis_bounds_ch6`, :func:`thesis_bounds_ch7` evaluate the bounds on it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import block_diag, expm

from ..errors import DimensionError, InputValueError
from ..model import CORP, Agent, Digraph, Exosystem
from ..validation import check_matrix, check_scalar
from .systems import DelaySystem, observer_error_system, predictor_error_system

__all__ = [
    "gamma_star",
    "omega_prop1",
    "eps_d",
    "sigma_L",
    "sigma_G",
    "sigma_M",
    "observer_M",
    "alpha_lmi",
    "c0_711",
    "mu_bar_623",
    "mu_bar_633",
    "mu_bar_643",
    "mu_bar_645",
    "mu_bar_646",
    "D_bar_711",
    "mu_star_723",
    "ThesisDelayExample",
    "thesis_example_ch6",
    "thesis_example_ch7",
    "thesis_bounds_ch6",
    "thesis_bounds_ch7",
]


def _pos(x, name):
    return check_scalar(x, name=name, low=0.0, strict_low=True)


def _nonneg(x, name):
    return check_scalar(x, name=name, low=0.0)


# ---------------------------------------------------------------------------
# ingredients
# ---------------------------------------------------------------------------


def gamma_star(S) -> float:
    """``gamma* = min{gamma > 0 : S^T + S + gamma I > 0}`` (Proposition 1, (6.5)).

    The set is open, so the value returned is its infimum
    ``max(0, -lambda_min(S^T + S))``; it is ``0`` for a skew-symmetric ``S``
    (Remark 6.2.2).
    """
    S = check_matrix(S, name="S", square=True, allow_empty=False)
    return float(max(0.0, -np.linalg.eigvalsh(S + S.T)[0]))


def omega_prop1(q: int) -> int:
    """``omega = q - 1`` of Proposition 1 (``q`` = exosystem dimension)."""
    if isinstance(q, bool) or not isinstance(q, int | np.integer) or q < 1:
        raise InputValueError(f"q must be a positive integer, got {q!r}")
    return int(q) - 1


def eps_d(S, tau: float, *, omega: float, gamma: float) -> float:
    """``eps_d = ||e^{-tau S}||^2 e^{omega gamma* tau}`` (Lemma 6.2.1; ``tau = tau2`` in (6.43))."""
    S = check_matrix(S, name="S", square=True, allow_empty=False)
    tau = _nonneg(tau, "tau")
    return float(np.linalg.norm(expm(-tau * S), 2) ** 2 * math.exp(omega * gamma * tau))


def sigma_L(L) -> float:
    """``sigma_L = ||calL||^2`` (spectral norm; Section 6.2.1)."""
    L = check_matrix(L, name="L", square=True, allow_empty=False)
    return float(np.linalg.norm(L, 2) ** 2)


def sigma_G(GC) -> float:
    """``sigma_G = ||G C_w||^2`` with ``G C_w = blkdiag(a_i0 G_i C_wi)`` (Sections 6.2.1, 7.2)."""
    GC = check_matrix(GC, name="GC", allow_empty=False)
    return float(np.linalg.norm(GC, 2) ** 2)


def sigma_M(M) -> float:
    """``sigma_M = ||M||^2`` (Section 7.2)."""
    M = check_matrix(M, name="M", square=True, allow_empty=False)
    return float(np.linalg.norm(M, 2) ** 2)


def observer_M(S, L, GC, mu: float) -> np.ndarray:
    """``M = (I_N (x) S) - mu (calL (x) I_q) - mu G C`` ((6.20) and (7.8))."""
    S = check_matrix(S, name="S", square=True, allow_empty=False)
    L = check_matrix(L, name="L", square=True, allow_empty=False)
    N, q = L.shape[0], S.shape[0]
    GC = check_matrix(GC, name="GC", shape=(N * q, N * q))
    mu = _pos(mu, "mu")
    return np.kron(np.eye(N), S) - mu * np.kron(L, np.eye(q)) - mu * GC


def alpha_lmi(M, zeta, P) -> float:
    """Largest ``alpha`` with ``M^T (Sigma (x) P) + (Sigma (x) P) M <= -alpha I``.

    ``Sigma = diag(zeta)``; this is ``-lambda_max`` of the left-hand side (an
    eigenvalue, no SDP needed).  Chapter 6 uses it as ``alpha`` ((6.23), (6.26));
    Chapter 7 writes the same inequality as ``<= -alpha mu I`` (7.14), i.e.
    divide by ``mu``.
    """
    zeta = np.asarray(zeta, dtype=float).reshape(-1)
    P = check_matrix(P, name="P", symmetric=True, allow_empty=False)
    X = np.kron(np.diag(zeta), P)
    M = check_matrix(M, name="M", shape=X.shape)
    return float(-np.linalg.eigvalsh(M.T @ X + X @ M)[-1])


def c0_711(L) -> float:
    """``c0 = (N-1) d_out,max^2 + (N-1) d_in,max^2 + 1`` of Theorem 7.2.1.

    ``L`` is the follower Laplacian ``calL``: ``d_in`` are its diagonal entries
    (row sums of the adjacency), ``d_out`` the column sums of the adjacency.
    """
    L = check_matrix(L, name="L", square=True, allow_empty=False)
    A = -L.copy()
    np.fill_diagonal(A, 0.0)
    N = L.shape[0]
    return float((N - 1) * A.sum(axis=0).max() ** 2 + (N - 1) * A.sum(axis=1).max() ** 2 + 1)


# ---------------------------------------------------------------------------
# the bounds
# ---------------------------------------------------------------------------


def mu_bar_623(*, alpha, lambda_max_P, zeta_max, eps_d, tau, sigma_L, sigma_G, omega,
               gamma_star) -> float:
    """Low-gain bound (6.23) of Lemma 6.2.1 (``tau1 = tau2 = tau``).

    ``mu_bar = sqrt(alpha / (lambda_max(P) zeta_max (4 eps_d + tau^2 (sigma_L + sigma_G)^2
    e^{2 omega gamma* tau})))`` with ``alpha`` from ``M^T(Sigma(x)P)+(Sigma(x)P)M < -alpha I``.
    """
    a = _pos(alpha, "alpha")
    den = _pos(lambda_max_P, "lambda_max_P") * _pos(zeta_max, "zeta_max") * (
        4 * _nonneg(eps_d, "eps_d")
        + _nonneg(tau, "tau") ** 2 * (_nonneg(sigma_L, "sigma_L") + _nonneg(sigma_G, "sigma_G"))
        ** 2 * math.exp(2 * omega * gamma_star * tau)
    )
    return math.sqrt(a / den)


def mu_bar_633(*, alpha_per_mu, lambda_max_P, zeta_max, S_norm_sq, tau, sigma_L, sigma_G,
               omega, gamma_star) -> float:
    """``mu`` bound from (6.33) when ``alpha = a mu`` (the route of Example 6.5).

    (6.33) reads ``-alpha e^{-omega gamma* tau} + 4 lambda mu^2 zeta ||e^{-tau S}||^2
    + lambda mu^2 tau^2 zeta e^{omega gamma* tau} (sigma_L + sigma_G)^2 < 0``; with
    ``alpha = a mu`` it holds iff ``mu < a e^{-omega gamma* tau} / (lambda zeta
    (4 ||e^{-tau S}||^2 + tau^2 e^{omega gamma* tau} (sigma_L + sigma_G)^2))``.
    ``S_norm_sq`` is ``||e^{-tau S}||^2``.
    """
    a = _pos(alpha_per_mu, "alpha_per_mu")
    e = math.exp(omega * gamma_star * tau)
    den = _pos(lambda_max_P, "lambda_max_P") * _pos(zeta_max, "zeta_max") * (
        4 * _nonneg(S_norm_sq, "S_norm_sq")
        + _nonneg(tau, "tau") ** 2 * e * (_nonneg(sigma_L, "sigma_L") + _nonneg(sigma_G, "sigma_G"))
        ** 2
    )
    return a / e / den


def mu_bar_643(*, alpha, lambda_max_P, zeta_max, eps_d, tau1, tau2, sigma_L, sigma_G, omega,
               gamma_star) -> float:
    """Low-gain bound (6.43) of Lemma 6.2.2 (``tau1 != tau2``).

    ``mu_bar = sqrt(alpha / (lambda_max(P) zeta_max (4 eps_d + c1 c2)))``,
    ``c1 = sigma_G e^{omega gamma* tau2} + sigma_L e^{omega gamma* tau1}``,
    ``c2 = tau1^2 sigma_L e^{omega gamma* tau1} + tau2^2 sigma_G e^{omega gamma* tau2}``.
    """
    t1, t2 = _nonneg(tau1, "tau1"), _nonneg(tau2, "tau2")
    sL, sG = _nonneg(sigma_L, "sigma_L"), _nonneg(sigma_G, "sigma_G")
    e1, e2 = math.exp(omega * gamma_star * t1), math.exp(omega * gamma_star * t2)
    c1 = sG * e2 + sL * e1
    c2 = t1**2 * sL * e1 + t2**2 * sG * e2
    den = _pos(lambda_max_P, "lambda_max_P") * _pos(zeta_max, "zeta_max") * (
        4 * _nonneg(eps_d, "eps_d") + c1 * c2
    )
    return math.sqrt(_pos(alpha, "alpha") / den)


def mu_bar_645(*, alpha_per_mu, lambda_max_P, zeta_max, S_norm_sq, tau1, tau2, sigma_L,
               sigma_G, omega, gamma_star) -> float:
    """``mu`` bound from (6.45) when ``alpha = a mu`` (the route of (6.59)).

    (6.45): ``-alpha e^{-omega gamma* tau2} + 4 lambda mu^2 zeta ||e^{-tau2 S}||^2
    + lambda mu^2 zeta (tau1^2 sigma_L^2 e^{2 omega gamma* (2 tau1 - tau2)}
    + tau2^2 sigma_G^2 e^{omega gamma* tau2} + (tau1^2 + tau2^2) sigma_L sigma_G
    e^{omega gamma* tau1}) < 0``, solved for ``mu``.
    """
    a = _pos(alpha_per_mu, "alpha_per_mu")
    t1, t2 = _nonneg(tau1, "tau1"), _nonneg(tau2, "tau2")
    sL, sG = _nonneg(sigma_L, "sigma_L"), _nonneg(sigma_G, "sigma_G")
    g = omega * gamma_star
    inner = (t1**2 * sL**2 * math.exp(2 * g * (2 * t1 - t2)) + t2**2 * sG**2 * math.exp(g * t2)
             + (t1**2 + t2**2) * sL * sG * math.exp(g * t1))
    den = _pos(lambda_max_P, "lambda_max_P") * _pos(zeta_max, "zeta_max") * (
        4 * _nonneg(S_norm_sq, "S_norm_sq") + inner
    )
    return a * math.exp(-g * t2) / den


def mu_bar_646(*, alpha, lambda_max_P, zeta_max, tau1, tau2, sigma_L, sigma_G) -> float:
    """Low-gain bound (6.46) (semi-simple ``S`` on the imaginary axis, Remark 6.2.2).

    ``mu_bar = sqrt(alpha / (lambda_max zeta_max (4 + (sigma_L + sigma_G)(tau1^2 sigma_L
    + tau2^2 sigma_G))))``.
    """
    t1, t2 = _nonneg(tau1, "tau1"), _nonneg(tau2, "tau2")
    sL, sG = _nonneg(sigma_L, "sigma_L"), _nonneg(sigma_G, "sigma_G")
    den = _pos(lambda_max_P, "lambda_max_P") * _pos(zeta_max, "zeta_max") * (
        4 + (sL + sG) * (t1**2 * sL + t2**2 * sG)
    )
    return math.sqrt(_pos(alpha, "alpha") / den)


def D_bar_711(*, alpha, mu, sigma_G, c0, zeta_max, lambda_max_P, sigma_M) -> float:
    """Delay bound (7.11) of Theorem 7.2.1.

    ``D_bar = 1/2 sqrt((alpha mu - mu^2 (2 + sigma_G)) / (c0 (zeta_max^2 lambda_max^2(P)
    sigma_M + alpha mu^3 - mu^4 (2 + sigma_G))))`` with ``alpha`` from (7.14),
    ``M^T(Sigma(x)P) + (Sigma(x)P)M < -alpha mu I``.  Meaningful for
    ``mu < mu*`` (7.23); otherwise the numerator is not positive and this
    function raises.
    """
    a, m = _pos(alpha, "alpha"), _pos(mu, "mu")
    sG = _nonneg(sigma_G, "sigma_G")
    num = a * m - m**2 * (2 + sG)
    if num <= 0:
        raise InputValueError(
            f"(7.11) needs alpha mu > mu^2 (2 + sigma_G), i.e. mu < mu* = {a / (2 + sG):.6g}"
        )
    den = _pos(c0, "c0") * (
        _pos(zeta_max, "zeta_max") ** 2 * _pos(lambda_max_P, "lambda_max_P") ** 2
        * _nonneg(sigma_M, "sigma_M") + a * m**3 - m**4 * (2 + sG)
    )
    return 0.5 * math.sqrt(num / den)


def mu_star_723(*, alpha, sigma_G) -> float:
    """Low-gain bound (7.23): ``mu* = alpha / (2 + sigma_G)`` (Remark 7.2.2)."""
    return _pos(alpha, "alpha") / (2 + _nonneg(sigma_G, "sigma_G"))


# ---------------------------------------------------------------------------
# Example 6.5 / 7.4
# ---------------------------------------------------------------------------


def _tau12(t):
    return 0.005 * (1 + math.sin(1000 * t) ** 2)


def _tau23(t):
    return 0.01 * math.cos(500 * t) ** 2


def _tau31(t):
    return 0.01 * (1 - math.sin(1000 * t) ** 2)


def _tau10(t):
    return 0.006 * math.cos(1000 * t) ** 2


@dataclass(frozen=True, eq=False)
class ThesisDelayExample:
    """Data of Examples 6.5 and 7.4 (three observers on a directed cycle).

    Attributes
    ----------
    corp : CORP
        Leader ``S = blkdiag([[0,-1],[1,0]], [[0,-2],[2,0]])``; agents: double
        integrators ``e = x1 - (w1 + w3)`` (6.60)/(7.30) with ``C_w1 = [I 0]``,
        ``C_w2 = [0 I]``, ``C_w3 = 0``; graph: leader -> agents 1, 2 (weight 1)
        and the cycle ``calL = [[1,-1,0],[0,1,-1],[-1,0,1]]``.
    gains : tuple of ndarray
        ``G_1 = [I 0]^T``, ``G_2 = [0 I]^T``, ``G_3 = 0`` (6.58).
    P, zeta : ndarray
        ``P = 1.5 I``, ``zeta = (1/3, 1/3, 1/3)``.
    delay_groups : dict
        Ch. 7 link -> delay-function key (``tau12 = tau21``, ... after (7.29)).
    delay_functions : dict
        key -> ``tau(t)`` of the thesis (bounded by ``D = 0.01``).
    printed : dict
        The numbers printed in the thesis, for comparison.
    """

    corp: CORP
    gains: tuple
    P: np.ndarray
    zeta: np.ndarray
    delay_groups: dict
    delay_functions: dict
    printed: dict = field(default_factory=dict)

    @property
    def S(self) -> np.ndarray:
        """Exosystem matrix."""
        return self.corp.S

    @property
    def L(self) -> np.ndarray:
        """Follower Laplacian ``calL``."""
        return self.corp.graph.follower_laplacian()

    @property
    def GC(self) -> np.ndarray:
        """``blkdiag(a_i0 G_i C_wi)``."""
        a0 = self.corp.graph.leader_weights
        return block_diag(*[a0[i] * (G @ ag.Cw)
                            for i, (G, ag) in enumerate(zip(self.gains, self.corp.agents))])

    def M(self, mu: float) -> np.ndarray:
        """``M`` of (6.20)/(7.8) at gain ``mu``."""
        return observer_M(self.S, self.L, self.GC, mu)

    def observer_error(self, mu: float = 0.06, *, delays="thesis") -> DelaySystem:
        """Ch. 7 observer error (7.4); ``delays="thesis"``: the four delay functions of (7.29)ff.

        Other values of ``delays`` are passed to
        :func:`lmicoop.delay.systems.observer_error_system` (e.g. ``"common"``).
        """
        groups = self.delay_groups if (isinstance(delays, str) and delays == "thesis") else delays
        return observer_error_system(self.corp, self.gains, mu, delays=groups)

    def delay_functions_for(self, system: DelaySystem) -> list[Callable[[float], float]]:
        """The thesis delay functions in the term order of ``observer_error(delays="thesis")``."""
        groups = system.meta.get("groups", {})
        try:
            return [self.delay_functions[key] for key in groups]
        except KeyError as exc:
            raise InputValueError(f"no thesis delay function for group {exc}") from None

    def predictor_error(self, mu: float, *, tau1: float, tau2: float) -> DelaySystem:
        """Ch. 6 predictor observer error (6.17)/(6.34) at delays ``tau1``, ``tau2``."""
        return predictor_error_system(self.corp, self.gains, mu, tau1=tau1, tau2=tau2)


def thesis_example_ch6() -> ThesisDelayExample:
    """Examples 6.5 / 7.4: three observers, directed cycle, ``zeta = 1/3``, ``P = 1.5 I``.

    Examples
    --------
    >>> ex = thesis_example_ch6()
    >>> ex.corp.N, ex.corp.q
    (3, 4)
    """
    S = np.zeros((4, 4))
    S[0, 1], S[1, 0], S[2, 3], S[3, 2] = -1.0, 1.0, -2.0, 2.0
    I2, Z2 = np.eye(2), np.zeros((2, 2))
    Cw = [np.hstack([I2, Z2]), np.hstack([Z2, I2]), np.zeros((2, 4))]
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    agents = tuple(
        Agent(A=A, B=B, C=[[1.0, 0.0]], D=0, E=np.zeros((2, 4)), F=[[-1.0, 0.0, -1.0, 0.0]],
              Cw=Cw[i], name=f"observer {i + 1}")
        for i in range(3)
    )
    # information flow source -> target: leader -> 1, 2; cycle 2 -> 1, 3 -> 2, 1 -> 3
    graph = Digraph.from_edges(3, [(0, 1), (0, 2), (2, 1), (3, 2), (1, 3)])
    corp = CORP(Exosystem(S), agents, graph, name="thesis Ex. 6.5/7.4")
    gains = (np.vstack([I2, Z2]), np.vstack([Z2, I2]), np.zeros((4, 2)))
    groups = {(1, 2): "tau12", (2, 3): "tau23", (3, 1): "tau31", (1, 0): "tau10", (2, 0): "tau10"}
    funcs = {"tau12": _tau12, "tau23": _tau23, "tau31": _tau31, "tau10": _tau10}
    if corp.graph.follower_laplacian().tolist() != [[1, -1, 0], [0, 1, -1], [-1, 0, 1]]:
        raise DimensionError("internal: the example graph does not give the thesis Laplacian")
    printed = {
        "ch6_case1": {"tau1": 1.2, "tau2": 1.2, "mu": 0.014, "mu_bar": 0.0147,
                      "formula": "0.1/(1 + 4 tau^2)", "alpha_per_mu": 0.2},
        "ch6_case2": {"tau1": 0.8, "tau2": 1.2, "mu": 0.022, "mu_bar": 0.029,
                      "formula": "0.1/(1 + 1.5 tau1^2 + tau2^2)", "alpha_per_mu": 0.2},
        "ch7": {"D": 0.01, "mu": 0.06, "c0": 5, "D_bar": 0.0106, "mu_star": 0.0731,
                "alpha_per_mu": 0.2},
        "sigma_L": 3, "sigma_G": 1, "zeta_max": 1 / 3, "lambda_max_P": 1.5,
    }
    return ThesisDelayExample(corp, gains, 1.5 * np.eye(4), np.full(3, 1 / 3), groups, funcs,
                              printed)


def thesis_example_ch7() -> ThesisDelayExample:
    """Example 7.4 uses the data of Example 6.5: same object as :func:`thesis_example_ch6`."""
    return thesis_example_ch6()


def _ingredients(ex: ThesisDelayExample, mu: float) -> dict:
    M = ex.M(mu)
    a_abs = alpha_lmi(M, ex.zeta, ex.P)
    return {
        "M": M,
        "alpha": a_abs,
        "alpha_per_mu": a_abs / mu,
        "sigma_L": sigma_L(ex.L),
        "sigma_G": sigma_G(ex.GC),
        "sigma_M": sigma_M(M),
        "zeta_max": float(np.max(ex.zeta)),
        "lambda_max_P": float(np.linalg.eigvalsh(ex.P)[-1]),
        "gamma_star": gamma_star(ex.S),
        "omega": omega_prop1(ex.corp.q),
        "c0": c0_711(ex.L),
    }


def thesis_bounds_ch6(ex: ThesisDelayExample | None = None, *, tau1: float, tau2: float,
                      mu: float) -> dict:
    """Chapter 6 bounds for the example at delays ``(tau1, tau2)`` and gain ``mu``.

    Returns the ingredients and, literally, (6.23) (when ``tau1 == tau2``),
    (6.43), (6.46) with ``alpha`` computed at ``mu``, and the self-consistent
    readings (6.33)/(6.45) with ``alpha = a mu`` (``a`` computed, and ``a = 0.2``
    as printed).
    """
    ex = ex or thesis_example_ch6()
    g = _ingredients(ex, mu)
    common = dict(lambda_max_P=g["lambda_max_P"], zeta_max=g["zeta_max"],
                  sigma_L=g["sigma_L"], sigma_G=g["sigma_G"])
    out = {k: v for k, v in g.items() if k != "M"}
    e2 = eps_d(ex.S, tau2, omega=g["omega"], gamma=g["gamma_star"])
    nsq2 = float(np.linalg.norm(expm(-tau2 * ex.S), 2) ** 2)
    out["eps_d"] = e2
    if tau1 == tau2:
        out["mu_bar_623"] = mu_bar_623(alpha=g["alpha"], eps_d=e2, tau=tau1, omega=g["omega"],
                                       gamma_star=g["gamma_star"], **common)
        for label, a in (("", g["alpha_per_mu"]), ("_printed_alpha", 0.2)):
            out["mu_bar_633" + label] = mu_bar_633(
                alpha_per_mu=a, S_norm_sq=nsq2, tau=tau1, omega=g["omega"],
                gamma_star=g["gamma_star"], **common)
    out["mu_bar_643"] = mu_bar_643(alpha=g["alpha"], eps_d=e2, tau1=tau1, tau2=tau2,
                                   omega=g["omega"], gamma_star=g["gamma_star"], **common)
    out["mu_bar_646"] = mu_bar_646(alpha=g["alpha"], tau1=tau1, tau2=tau2, **common)
    for label, a in (("", g["alpha_per_mu"]), ("_printed_alpha", 0.2)):
        out["mu_bar_645" + label] = mu_bar_645(
            alpha_per_mu=a, S_norm_sq=nsq2, tau1=tau1, tau2=tau2, omega=g["omega"],
            gamma_star=g["gamma_star"], **common)
    return out


def thesis_bounds_ch7(ex: ThesisDelayExample | None = None, *, mu: float = 0.06) -> dict:
    """Chapter 7 bounds for the example: alpha of (7.14), mu* (7.23) and D_bar (7.11)."""
    ex = ex or thesis_example_ch6()
    g = _ingredients(ex, mu)
    out = {k: v for k, v in g.items() if k != "M"}
    a = g["alpha_per_mu"]  # (7.14) writes -alpha mu I
    out["mu_star_723"] = mu_star_723(alpha=a, sigma_G=g["sigma_G"])
    out["D_bar_711"] = D_bar_711(alpha=a, mu=mu, sigma_G=g["sigma_G"], c0=g["c0"],
                                 zeta_max=g["zeta_max"], lambda_max_P=g["lambda_max_P"],
                                 sigma_M=g["sigma_M"])
    out["D_bar_711_printed_alpha"] = D_bar_711(
        alpha=0.2, mu=mu, sigma_G=g["sigma_G"], c0=g["c0"], zeta_max=g["zeta_max"],
        lambda_max_P=g["lambda_max_P"], sigma_M=g["sigma_M"])
    return out
