"""Linear systems with delays, and the observer error systems of Chapters 6 and 7.

A :class:`DelaySystem` is

.. math::

    \\dot x(t) = A_0 x(t) + \\sum_{k=1}^K A_k\\, x(t - \\tau_k(t)),
    \\qquad \\tau_k(t) \\in [r_k h_{\\min},\\; r_k h],

with fixed *ratios* ``r_k`` (default 1) and one scalar delay scale ``h``: the
certificates of :mod:`lmicoop.delay.lk` and the exact analysis of
:mod:`lmicoop.delay.spectrum` search over ``h``.  How the delays may
vary in time is a separate choice, the *variation*:

``"constant"``  ``tau_k(t) = r_k h`` for all ``t`` (``h_min`` is ignored);
``"rate"``      differentiable, ``tau_k(t) in [r_k h_min, r_k h]`` and ``tau_k'(t) <= d``;
``"fast"``      any piecewise-continuous ``tau_k(t) in [r_k h_min, r_k h]`` (no rate bound).

Builders
--------
:func:`observer_error_system` gives the Chapter 7 observer error (7.4)
(observer (7.3), no predictor) and :func:`predictor_error_system` the Chapter 6
predictor-based forms (6.4)/(6.17)/(6.34).  Both stack the errors
``eta~ = col(eta~_1, ..., eta~_N)`` (``eta~_i = eta_i - w``) of *all* followers
of a :class:`~lmicoop.model.CORP`, use the follower Laplacian ``calL`` (leader
links excluded) for the inter-agent terms and the leader weights ``a_i0`` for
the measurement terms, exactly as in (6.3)/(7.3).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import block_diag, expm

from ..errors import DimensionError, InputValueError
from ..model.problems import CORP
from ..validation import check_matrix, check_scalar

__all__ = [
    "DelaySystem",
    "VARIATIONS",
    "check_variation",
    "observer_error_system",
    "predictor_error_system",
]

#: Allowed ways a delay may vary in time.
VARIATIONS = ("constant", "rate", "fast")


def check_variation(variation, rate) -> tuple[str, float | None]:
    """Validate a ``(variation, rate)`` pair and return it normalised.

    ``"rate"`` needs a finite real ``rate`` (the bound ``d`` on ``tau'``);
    ``"constant"`` and ``"fast"`` take no rate.
    """
    if not isinstance(variation, str) or variation not in VARIATIONS:
        raise InputValueError(
            f"variation must be one of {', '.join(VARIATIONS)}, got {variation!r}"
        )
    if variation == "rate":
        if rate is None:
            raise InputValueError('variation="rate" needs a rate bound d (tau\' <= d)')
        return variation, check_scalar(rate, name="rate")
    if rate is not None:
        raise InputValueError(
            f'variation="{variation}" takes no rate; use variation="rate" for a rate bound'
        )
    return variation, None


@dataclass(frozen=True, eq=False)
class DelaySystem:
    """``x' = A0 x + sum_k A_k x(t - tau_k(t))`` with ``tau_k(t) in [r_k h_min, r_k h]``.

    Parameters
    ----------
    A0 : array_like, shape (n, n)
        Non-delayed matrix.
    Ad : sequence of array_like, each (n, n)
        Delayed matrices ``A_1, ..., A_K`` (a single 2-D array means ``K = 1``).
    ratios : sequence of float, optional
        ``r_k >= 0`` with at least one positive; default all 1.  Delay ``k`` is
        bounded by ``r_k h``.  A zero ratio is a non-delayed term.
    h_min : float
        Lower end of the delay interval (time-varying delays only), ``>= 0``.
    name : str
        Used in reports and certificates.
    meta : dict
        Free provenance (the builders record the thesis equation and the link
        to term map here).

    Notes
    -----
    Terms with equal ratios stay separate: for time-varying delays they are
    different delay functions (e.g. heterogeneous per-link delays).  For
    constant delays the analysis merges them (:meth:`merged`).

    Examples
    --------
    >>> sys = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    >>> sys.n, sys.K, sys.ratios
    (2, 1, (1.0,))
    """

    A0: np.ndarray
    Ad: tuple
    ratios: tuple | None = None
    h_min: float = 0.0
    name: str = "delay system"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        A0 = check_matrix(self.A0, name="A0", square=True, allow_empty=False)
        n = A0.shape[0]
        Ad = self.Ad
        if isinstance(Ad, np.ndarray):
            if Ad.ndim == 2:
                Ad = [Ad]
            elif Ad.ndim == 3:
                Ad = list(Ad)
            else:
                raise DimensionError(f"Ad must be a list of n x n matrices, got {Ad.ndim}-D data")
        elif isinstance(Ad, Sequence) and not isinstance(Ad, str):
            Ad = list(Ad)
            if Ad and all(np.ndim(a) <= 1 for a in Ad):  # one matrix given as nested rows
                Ad = [Ad]
        else:
            raise InputValueError("Ad must be a list of delayed matrices [A1, ..., AK]")
        if not Ad:
            raise InputValueError("a DelaySystem needs at least one delayed matrix A_1")
        mats = tuple(
            check_matrix(a, name=f"A{k}", shape=(n, n)) for k, a in enumerate(Ad, start=1)
        )
        K = len(mats)
        if self.ratios is None:
            ratios = (1.0,) * K
        else:
            try:
                ratios = tuple(self.ratios)
            except TypeError:
                raise InputValueError("ratios must be a sequence of numbers") from None
            if len(ratios) != K:
                raise DimensionError(f"{K} delayed matrices but {len(ratios)} ratios were given")
            ratios = tuple(
                check_scalar(r, name=f"ratio r_{k}", low=0.0) for k, r in enumerate(ratios, 1)
            )
            if max(ratios) <= 0.0:
                raise InputValueError("at least one ratio r_k must be positive")
        h_min = check_scalar(self.h_min, name="h_min", low=0.0)
        if not isinstance(self.name, str):
            raise InputValueError("name must be a string")
        if not isinstance(self.meta, dict):
            raise InputValueError("meta must be a dict")
        object.__setattr__(self, "A0", A0)
        object.__setattr__(self, "Ad", mats)
        object.__setattr__(self, "ratios", ratios)
        object.__setattr__(self, "h_min", h_min)

    # ------------------------------------------------------------------ facts
    @property
    def n(self) -> int:
        """State dimension."""
        return self.A0.shape[0]

    @property
    def K(self) -> int:
        """Number of delayed terms."""
        return len(self.Ad)

    @property
    def scale(self) -> float:
        """Data scale ``max(1, ||A0|| + sum ||A_k||)`` (spectral norms), used for margins."""
        s = np.linalg.norm(self.A0, 2) + sum(np.linalg.norm(a, 2) for a in self.Ad)
        return float(max(1.0, s))

    def delays(self, h: float) -> tuple[float, ...]:
        """Delay bounds ``r_k h`` at scale ``h``."""
        h = check_scalar(h, name="h", low=0.0)
        return tuple(r * h for r in self.ratios)

    def merged(self) -> tuple[np.ndarray, tuple[np.ndarray, ...], tuple[float, ...]]:
        """Constant-delay canonical form ``(B0, (B_1..B_J), (rho_1 < ... < rho_J))``.

        Terms with equal ratios are summed and zero-ratio terms are added to
        ``A0``; valid for constant (or identical) delays only.
        """
        B0 = np.array(self.A0, dtype=float)
        groups: dict[float, np.ndarray] = {}
        for a, r in zip(self.Ad, self.ratios):
            if r == 0.0:
                B0 = B0 + a
            else:
                groups[r] = groups.get(r, 0.0) + a
        rhos = tuple(sorted(groups))
        return B0, tuple(np.asarray(groups[r], dtype=float) for r in rhos), rhos

    def components(self) -> list[list[int]]:
        """Coordinates (0-based) of the exactly decoupled subsystems.

        Connected parts of the joint sparsity pattern of ``A0, A_1, ..., A_K``:
        no matrix has a nonzero entry between two parts, so the system is the
        direct sum of its parts (:meth:`subsystem`).
        """
        pattern = np.abs(self.A0) > 0
        for a in self.Ad:
            pattern = pattern | (np.abs(a) > 0)
        pattern = pattern | pattern.T
        seen = [False] * self.n
        comps = []
        for s0 in range(self.n):
            if seen[s0]:
                continue
            stack, comp = [s0], []
            seen[s0] = True
            while stack:
                i = stack.pop()
                comp.append(i)
                for j in np.flatnonzero(pattern[i]):
                    if not seen[j]:
                        seen[j] = True
                        stack.append(int(j))
            comps.append(sorted(comp))
        return sorted(comps)

    def subsystem(self, idx) -> DelaySystem:
        """The system restricted to the coordinates ``idx`` (a decoupled part)."""
        idx = list(idx)
        if not idx or any(not 0 <= i < self.n for i in idx):
            raise InputValueError(f"subsystem coordinates must lie in 0..{self.n - 1}")
        ix = np.ix_(idx, idx)
        return DelaySystem(self.A0[ix], [a[ix] for a in self.Ad], ratios=self.ratios,
                           h_min=self.h_min, name=f"{self.name} [part]", meta=dict(self.meta))

    def delay_free_matrix(self) -> np.ndarray:
        """``A0 + sum_k A_k``: the system at ``h = 0``."""
        return self.A0 + sum(self.Ad)

    def characteristic_matrix(self, s: complex, h: float) -> np.ndarray:
        """``Delta(s) = s I - A0 - sum_k A_k exp(-s r_k h)`` (constant delays)."""
        D = s * np.eye(self.n) - self.A0
        for a, r in zip(self.Ad, self.ratios):
            D = D - a * np.exp(-s * r * h)
        return D

    def __repr__(self) -> str:
        return (
            f"DelaySystem(name={self.name!r}, n={self.n}, K={self.K}, "
            f"ratios={tuple(round(r, 6) for r in self.ratios)}, h_min={self.h_min})"
        )


# ---------------------------------------------------------------------------
# builders
# ---------------------------------------------------------------------------


def _check_gains(corp: CORP, gains) -> list[np.ndarray]:
    if not isinstance(corp, CORP):
        raise InputValueError(f"expected an lmicoop CORP, got {type(corp).__name__}")
    try:
        gains = list(gains)
    except TypeError:
        raise InputValueError("gains must be a sequence G_1, ..., G_N (one per agent)") from None
    if len(gains) != corp.N:
        raise DimensionError(f"{corp.N} agents but {len(gains)} observer gains were given")
    out = []
    for i, (ag, G) in enumerate(zip(corp.agents, gains), start=1):
        p = ag.Cw.shape[0]
        if G is None or (np.isscalar(G) and float(G) == 0.0):
            G = np.zeros((corp.q, p))
        out.append(check_matrix(G, name=f"G_{i}", shape=(corp.q, p)))
    return out


def _measurement_gain(corp: CORP, gains) -> np.ndarray:
    """``blkdiag(a_i0 G_i C_wi)`` (``N q x N q``)."""
    a0 = corp.graph.leader_weights
    return block_diag(*[a0[i] * (G @ ag.Cw) for i, (G, ag) in enumerate(zip(gains, corp.agents))])


def _check_mu(mu) -> float:
    return check_scalar(mu, name="mu", low=0.0, strict_low=True)


def observer_error_system(
    corp: CORP,
    gains,
    mu: float,
    *,
    delays="common",
    ratios: Mapping | None = None,
    name: str | None = None,
) -> DelaySystem:
    """Observer error (7.4) of the observer (7.3), without predictor, as a DelaySystem.

    .. math::

        \\dot{\\tilde\\eta}_i = S\\tilde\\eta_i
        + \\mu\\sum_{j} a_{ij}\\big(\\tilde\\eta_j(t-\\tau_{ij})
        - \\tilde\\eta_i(t-\\tau_{ij})\\big)
        - \\mu a_{i0} G_i C_{w_i}\\tilde\\eta_i(t-\\tau_{i0}).

    Mapping onto :class:`DelaySystem`: ``A0 = I_N (x) S``; every link ``(i, j)``
    (``j = 0``: the leader measurement) is assigned to a delay *group*; group
    ``k`` gives one delayed term ``A_k`` collecting ``+mu a_ij`` in block
    ``(i, j)`` and ``-mu a_ij I`` (or ``-mu a_i0 G_i C_wi``) in block ``(i, i)``
    of all its links, with ratio ``r_k``.  All links of a group share one delay
    function ``tau_k(t)``.  With ``delays="common"`` and constant delays this is
    ``x' = (I(x)S) x - mu (calL (x) I + G C) x(t - h)``, whose delay-free matrix
    is the thesis's ``M`` of (7.8).

    Parameters
    ----------
    corp : CORP
        Leader ``S``, agents (their ``Cw``) and the digraph.
    gains : sequence of array_like
        ``G_i`` (``q x p_i``, ``p_i`` = rows of ``Cw_i``); ``None`` or ``0`` for none.
    mu : float
        Low gain ``mu > 0``.
    delays : {"common", "per-link", "two"} or mapping, keyword-only
        ``"common"``: one delay for every link (``K = 1``); ``"per-link"``: one
        delay function per link; ``"two"``: one for inter-agent links and one
        for leader measurements (the ``tau_1``/``tau_2`` split of Chapter 6);
        or a mapping ``{(i, j): key}`` giving each link (``j = 0`` for the
        leader) a hashable group key (every link must be listed).
    ratios : mapping, optional
        ``{key: r_k}``; missing keys get ratio 1 (``"common"`` uses key
        ``"tau"``, ``"two"`` uses ``"comm"`` and ``"meas"``, ``"per-link"`` the
        link tuples).

    Returns
    -------
    DelaySystem
        ``meta`` records ``equation="(7.4)"``, ``groups`` (key -> links) and
        ``states_per_agent`` (the leader's order ``q``; a hint for ``method="auto"``'s
        exact decoupling, :func:`lmicoop.delay.decouple.detect_decoupling`).

    References
    ----------
    Thesis Ch. 7, eqs. (7.3), (7.4), (7.8).
    """
    gains = _check_gains(corp, gains)
    mu = _check_mu(mu)
    N, q = corp.N, corp.q
    adj = corp.graph.adjacency
    links = [(i, j) for i in range(1, N + 1) for j in range(0, N + 1) if adj[i, j] > 0]
    meas_links = [(i, 0) for i in range(1, N + 1) if adj[i, 0] > 0]
    links = [lk for lk in links if lk[1] != 0] + meas_links
    if isinstance(delays, str):
        if delays == "common":
            key_of = {lk: "tau" for lk in links}
        elif delays == "per-link":
            key_of = {lk: lk for lk in links}
        elif delays == "two":
            key_of = {lk: ("meas" if lk[1] == 0 else "comm") for lk in links}
        else:
            raise InputValueError(
                f'delays must be "common", "per-link", "two" or a mapping, got {delays!r}'
            )
    elif isinstance(delays, Mapping):
        key_of = {}
        for lk, key in delays.items():
            if not (isinstance(lk, tuple) and len(lk) == 2):
                raise InputValueError(f"delay map key {lk!r} is not a link (i, j)")
            if lk not in links:
                raise InputValueError(f"delay map lists {lk!r}, which is not a link of the graph")
            if not isinstance(key, Hashable):
                raise InputValueError(f"delay group of link {lk!r} is not hashable")
            key_of[lk] = key
        missing = [lk for lk in links if lk not in key_of]
        if missing:
            raise InputValueError(f"delay map misses the link(s) {missing}")
    else:
        raise InputValueError("delays must be a string or a mapping {(i, j): group}")
    order: list = []
    for lk in links:
        if key_of[lk] not in order:
            order.append(key_of[lk])
    ratios = dict(ratios or {})
    unknown = [k for k in ratios if k not in order]
    if unknown:
        raise InputValueError(f"ratios given for unknown delay group(s) {unknown}")
    Iq = np.eye(q)
    mats, rs, groups = [], [], {}
    for key in order:
        Ak = np.zeros((N * q, N * q))
        for (i, j) in (lk for lk in links if key_of[lk] == key):
            bi = slice((i - 1) * q, i * q)
            if j == 0:
                Ak[bi, bi] -= mu * adj[i, 0] * (gains[i - 1] @ corp.agents[i - 1].Cw)
            else:
                bj = slice((j - 1) * q, j * q)
                Ak[bi, bj] += mu * adj[i, j] * Iq
                Ak[bi, bi] -= mu * adj[i, j] * Iq
        mats.append(Ak)
        rs.append(ratios.get(key, 1.0))
        groups[key] = [lk for lk in links if key_of[lk] == key]
    if not mats:
        raise InputValueError("the graph has no links: there is no delayed term")
    A0 = np.kron(np.eye(N), corp.S)
    return DelaySystem(
        A0,
        mats,
        ratios=rs,
        name=name or f"{corp.name}: observer error (7.4)",
        meta={"equation": "(7.4)", "groups": groups, "mu": mu,
              "states_per_agent": int(corp.S.shape[0])},
    )


def predictor_error_system(
    corp: CORP,
    gains,
    mu: float,
    *,
    tau1: float,
    tau2: float,
    name: str | None = None,
) -> DelaySystem:
    """Predictor-based observer error (6.4) / (6.17) / (6.34) at given delays.

    .. math::

        \\dot{\\tilde\\eta} = (I_N\\otimes S)\\tilde\\eta
        - \\mu (I_N\\otimes e^{\\tau_2 S}) G C_w\\,\\tilde\\eta(t-\\tau_2)
        - \\mu (\\mathcal L\\otimes e^{\\tau_1 S})\\,\\tilde\\eta(t-\\tau_1)

    (6.34), the stacked form of the per-agent error (6.4) of observer (6.3);
    ``tau1`` is the inter-agent delay, ``tau2`` the measurement delay and
    ``G C_w = blkdiag(a_i0 G_i C_wi)``.

    Mapping onto :class:`DelaySystem`: ``h = max(tau1, tau2)``,
    ``A0 = I (x) S``, ``A_1 = -mu calL (x) e^{tau1 S}`` with ratio ``tau1/h``
    and ``A_2 = -mu (I (x) e^{tau2 S}) G C_w`` with ratio ``tau2/h``.  When
    ``tau1 == tau2`` the two terms are merged into the single term of (6.17),
    ``A_1 = -mu (I (x) e^{tau S})(calL (x) I + G C_w)``.

    Warning: the predictor factors ``e^{tau S}`` are built for these delays,
    so the system is meaningful at the single scale ``h = max(tau1, tau2)``
    (recorded as ``meta["h_nominal"]``): use
    :func:`lmicoop.delay.certify_max_gain` at that ``h``, or the exact
    analysis at that ``h``; scanning ``h`` with these matrices does not model
    the Chapter 6 observer at other delays.

    References
    ----------
    Thesis Ch. 6, eqs. (6.3), (6.4), (6.17), (6.34).
    """
    gains = _check_gains(corp, gains)
    mu = _check_mu(mu)
    tau1 = check_scalar(tau1, name="tau1", low=0.0)
    tau2 = check_scalar(tau2, name="tau2", low=0.0)
    h = max(tau1, tau2)
    if h == 0.0:
        raise InputValueError("predictor_error_system needs tau1 > 0 or tau2 > 0")
    N, S = corp.N, corp.S
    Lf = corp.graph.follower_laplacian()
    GC = _measurement_gain(corp, gains)
    E1, E2 = expm(tau1 * S), expm(tau2 * S)
    A0 = np.kron(np.eye(N), S)
    A1 = -mu * np.kron(Lf, E1)
    A2 = -mu * np.kron(np.eye(N), E2) @ GC
    if tau1 == tau2:
        mats, rs, eq = [A1 + A2], [1.0], "(6.17)"
    else:
        mats, rs, eq = [A1, A2], [tau1 / h, tau2 / h], "(6.34)"
    return DelaySystem(
        A0,
        mats,
        ratios=rs,
        name=name or f"{corp.name}: predictor observer error {eq}",
        meta={"equation": eq, "h_nominal": h, "tau1": tau1, "tau2": tau2, "mu": mu},
    )
