"""A networked delay problem: a CORP, its observer gains and a delay on every link.

:class:`DelayNetwork` holds a ch. 2 :class:`~lmicoop.model.CORP`, the distributed observer
gains ``G_i`` and ``mu`` of (7.3), and a delay bound per communication link ``(i, j)``
(agent ``i`` receives from agent ``j``) and per leader measurement ``(i, 0)``.  It builds

* :meth:`DelayNetwork.observer_system`: the observer error (7.4) as a
  :class:`~lmicoop.delay.systems.DelaySystem`, for any ``N`` and digraph;
* :meth:`DelayNetwork.closed_loop_system`: the whole closed loop ``z = [w; eta_1..eta_N;
  x_1..x_N]`` of (7.2), (7.3), (7.24)-(7.27) (leader, observers, followers with
  ``u_i = K1_i x_i + K2_i eta_i``), for simulation.

``observer="predictor"`` is the ch. 6 observer (6.3) instead: every coupling term carries
the predictor factor ``e^{h_ij S}`` of its link's (known, constant) delay, error (6.4) /
(6.34), generalised to a delay per link; the factors are built for the given delays, so
that system is meaningful at ``h = h_ref`` only (certify the gain ``mu`` there).

Delays and delay functions
--------------------------
A :class:`~lmicoop.delay.systems.DelaySystem` has one delay scale ``h``: here ``h`` is the
largest link delay ``h_ref`` and every link ``(i, j)`` with bound ``h_ij`` gets the ratio
``r = h_ij / h_ref``, so a certificate at scale ``h`` covers the delays
``tau_ij <= r h`` (``h = h_ref`` is the network as given).  Links that share one delay
function share one delayed term: with ``variation="constant"`` every set of links with equal
delays (a constant delay *is* its function), with time-varying delays only the links put in
one ``group`` (e.g. the thesis's ``tau_12 = tau_21``); otherwise every time-varying link is
its own delay function (the sound default: two links with the same bound need not carry the
same delay at the same time).  A link with delay 0 is a non-delayed term.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from ..errors import InputValueError
from ..model.problems import CORP
from ..validation import check_matrix, check_scalar
from .systems import DelaySystem, _check_gains, check_variation, observer_error_system

__all__ = ["DelayNetwork", "network_links"]

#: names of the variations a problem file may use (``slow`` = rate-bounded)
VARIATION_ALIASES = {"constant": "constant", "slow": "rate", "rate": "rate", "fast": "fast"}


def network_links(corp: CORP) -> list[tuple[int, int]]:
    """Every link ``(i, j)`` of the digraph (``i`` receives from ``j``; ``j = 0``: leader).

    Inter-agent links first (row-major), then the leader measurements, as in
    :func:`lmicoop.delay.systems.observer_error_system`.
    """
    adj = corp.graph.adjacency
    N = corp.N
    inter = [(i, j) for i in range(1, N + 1) for j in range(1, N + 1) if adj[i, j] > 0]
    return inter + [(i, 0) for i in range(1, N + 1) if adj[i, 0] > 0]


def _check_delays(corp: CORP, delays) -> dict:
    links = network_links(corp)
    if isinstance(delays, int | float | np.integer | np.floating) and not isinstance(delays, bool):
        h = check_scalar(delays, name="delay", low=0.0)
        return {lk: h for lk in links}
    if not isinstance(delays, Mapping):
        raise InputValueError("delays must be a number (one delay for every link) or a mapping "
                              "{(i, j): h} (agent i receives from j; j = 0: the leader)")
    out = {}
    for lk, h in delays.items():
        if not (isinstance(lk, tuple) and len(lk) == 2):
            raise InputValueError(f"delay key {lk!r} is not a link (i, j)")
        lk = (int(lk[0]), int(lk[1]))
        if lk not in links:
            raise InputValueError(f"a delay is given for {lk}, which is not a link of the graph "
                                  f"(links: {links})")
        out[lk] = check_scalar(h, name=f"delay of link {lk}", low=0.0)
    missing = [lk for lk in links if lk not in out]
    if missing:
        raise InputValueError(f"no delay given for the link(s) {missing} (i receives from j)")
    return {lk: out[lk] for lk in links}


def _per_agent(value, N: int, name: str) -> list:
    if isinstance(value, list | tuple) and len(value) == N and all(
            np.ndim(v) == 2 or v is None for v in value):
        return list(value)
    return [value] * N


@dataclass(frozen=True, eq=False)
class DelayNetwork:
    """A CORP with observer gains and a delay on every link (thesis ch. 7, (7.3)-(7.4)).

    Parameters
    ----------
    problem : CORP
        Leader, agents (their ``Cw_i``; ``A_i, B_i`` for the closed loop) and digraph.
    gains : sequence of array_like
        Observer gains ``G_i`` (``q x p_i``; ``None`` for an agent without measurement).
    mu : float
        Coupling gain ``mu > 0`` of (7.3).
    delays : float or mapping
        One delay for every link, or ``{(i, j): h_ij}`` for every link of the digraph
        (``i`` receives from ``j``, ``j = 0``: the leader measurement of agent ``i``).
        For time-varying delays ``h_ij`` is the bound: ``tau_ij(t) in [0, h_ij]``.
    variation : {"constant", "rate", "fast"}
        ``"slow"`` is accepted for ``"rate"`` (differentiable delays, ``tau' <= rate``).
    rate : float, optional
        Rate bound (``variation="rate"``).
    groups : mapping, optional
        ``{(i, j): key}``: links with the same key carry one delay function (they must have
        equal delays).  Default: equal constant delays are shared; time-varying links are
        separate functions.
    name : str
    observer : {"plain", "predictor"}
        ``"plain"``: observer (7.3) (ch. 7); ``"predictor"``: observer (6.3) with the
        factors ``e^{h_ij S}`` (ch. 6; constant delays only).
    h_min : float
        Time-varying delays only: the lower end of the delay range, on the scale of
        ``h_ref``: link ``(i, j)`` has ``tau_ij(t) in [h_ij h_min / h_ref, h_ij]`` (one
        common delay ``h``: ``[h_min, h]``); the ``DelaySystem``'s ``h_min``.
    """

    problem: CORP
    gains: tuple
    mu: float
    delays: dict
    variation: str = "constant"
    rate: float | None = None
    groups: dict = field(default_factory=dict)
    name: str = ""
    observer: str = "plain"
    h_min: float = 0.0

    def __post_init__(self):
        if not isinstance(self.problem, CORP):
            raise InputValueError(f"expected an lmicoop CORP, got {type(self.problem).__name__}")
        corp = self.problem
        var = VARIATION_ALIASES.get(self.variation) if isinstance(self.variation, str) else None
        if var is None:
            raise InputValueError(f"variation must be constant, slow (or rate) or fast, got "
                                  f"{self.variation!r}")
        var, rate = check_variation(var, self.rate)
        if self.observer not in ("plain", "predictor"):
            raise InputValueError(f"observer must be plain (7.3) or predictor (6.3), got "
                                  f"{self.observer!r}")
        if self.observer == "predictor" and var != "constant":
            raise InputValueError("the predictor observer (6.3) needs known constant delays "
                                  "(variation constant)")
        raw = self.gains
        try:  # an empty matrix means "no gain" here, like None or 0
            raw = [None if Gi is not None and np.size(Gi) == 0 else Gi for Gi in raw]
        except TypeError:
            pass  # _check_gains names the problem
        gains = _check_gains(corp, raw)
        mu = check_scalar(self.mu, name="mu", low=0.0, strict_low=True)
        delays = _check_delays(corp, self.delays)
        if max(delays.values()) <= 0.0:
            raise InputValueError("every link delay is 0: there is no delay to certify")
        groups = dict(self.groups or {})
        for lk in groups:
            if lk not in delays:
                raise InputValueError(f"delay group given for {lk!r}, which is not a link")
        for key in set(groups.values()):
            hs = {delays[lk] for lk, k in groups.items() if k == key}
            if len(hs) > 1:
                raise InputValueError(f"links of delay group {key!r} have different delays "
                                      f"{sorted(hs)}; one delay function needs one bound")
        h_min = check_scalar(self.h_min, name="h_min", low=0.0)
        if h_min > 0 and var == "constant":
            raise InputValueError("h_min (a delay range) is for time-varying delays; a constant "
                                  "delay certificate is for one delay value")
        if h_min >= max(delays.values()):
            raise InputValueError(f"h_min = {h_min:g} must be below the largest delay "
                                  f"{max(delays.values()):g}")
        object.__setattr__(self, "h_min", h_min)
        object.__setattr__(self, "gains", tuple(gains))
        object.__setattr__(self, "mu", mu)
        object.__setattr__(self, "delays", delays)
        object.__setattr__(self, "variation", var)
        object.__setattr__(self, "rate", rate)
        object.__setattr__(self, "groups", groups)
        if not self.name:
            object.__setattr__(self, "name", corp.name)

    @classmethod
    def from_observer(cls, S, Cw, gains, mu: float, graph, delays, **kw) -> DelayNetwork:
        """A network from the observer data alone: leader ``S``, ``Cw_i``, ``G_i``, ``mu``, digraph.

        The agents' own dynamics are not needed for the observer error (7.4); placeholder
        agents (``x' = -x + u``, no regulated output) stand in for them, so
        :meth:`closed_loop_system` of such a network is not meaningful (``problem.meta``
        says ``observer_only``).  ``graph`` is a :class:`~lmicoop.model.Digraph`;
        ``kw`` as for the constructor (``variation``, ``rate``, ``groups``, ``h_min``, ...).
        """
        from ..model import Agent, Digraph, Exosystem

        S = check_matrix(S, name="S", square=True, allow_empty=False)
        q = S.shape[0]
        if not isinstance(graph, Digraph):
            raise InputValueError("graph must be an lmicoop.Digraph (e.g. Digraph.from_edges)")
        try:
            Cw = list(Cw)
        except TypeError:
            raise InputValueError("Cw must be a sequence Cw_1, ..., Cw_N") from None
        agents = [Agent(A=[[-1.0]], B=[[1.0]], C=[[0.0]], D=0, E=np.zeros((1, q)),
                        F=np.zeros((1, q)), Cw=c, name=f"observer {i}")
                  for i, c in enumerate(Cw, start=1)]
        corp = CORP(Exosystem(S), agents, graph, name=kw.pop("name", "observer network"),
                    meta={"observer_only": True})
        return cls(corp, gains, mu, delays, **kw)

    # ------------------------------------------------------------------ delay terms
    @property
    def h_ref(self) -> float:
        """The largest link delay: the delay scale ``h`` at which the network is as given."""
        return max(self.delays.values())

    def term_keys(self) -> dict:
        """Link -> key of its delayed term (see the module docstring for the sharing rule)."""
        out = {}
        for lk, h in self.delays.items():
            if lk in self.groups:
                out[lk] = ("group", self.groups[lk])
            elif self.variation == "constant" or h == 0.0:
                out[lk] = ("h", h)  # equal constant delays are one delay function
            else:
                out[lk] = ("link", lk)
        return out

    def _terms(self) -> tuple[list, dict, dict]:
        """``(keys in term order, link -> key, key -> ratio)``."""
        key_of = self.term_keys()
        order: list = []
        for lk in network_links(self.problem):
            if key_of[lk] not in order:
                order.append(key_of[lk])
        ratios = {key: self.delays[next(lk for lk in key_of if key_of[lk] == key)] / self.h_ref
                  for key in order}
        return order, key_of, ratios

    def observer_system(self) -> DelaySystem:
        """The observer error (7.4) as a :class:`DelaySystem` (scale ``h = h_ref``).

        ``meta``: ``equation="(7.4)"``, ``groups`` (term key -> links), ``h_ref``,
        ``variation``, ``rate`` and ``delays`` (link -> delay).
        """
        order, key_of, ratios = self._terms()
        if self.observer == "predictor":
            return self._predictor_system(order, key_of, ratios)
        system = observer_error_system(self.problem, self.gains, self.mu, delays=key_of,
                                       ratios=ratios, name=f"{self.name}: observer error (7.4)")
        system.meta.update(self._meta(order, key_of))
        if self.h_min > 0:
            from dataclasses import replace

            system = replace(system, h_min=self.h_min)
        return system

    def _coupling(self, n: int, blocks, order, key_of) -> dict:
        """Delayed matrices: per link ``mu a_ij F (x_j - x_i)`` (``F = e^{h_ij S}`` for the
        predictor, else ``I``; the leader's term ``mu a_i0 F G_i C_i (w - eta_i)``).

        ``blocks(i)`` is the slice of ``eta_i`` (``i = 1..N``) and ``blocks(0)`` that of the
        leader's state, or None (error coordinates: the leader term is ``-.. eta~_i``).
        """
        corp = self.problem
        adj = corp.graph.adjacency
        mats = {key: np.zeros((n, n)) for key in order}
        for (i, j), key in key_of.items():
            F = expm(self.delays[(i, j)] * corp.S) if self.observer == "predictor" \
                else np.eye(corp.q)
            Ak, bi = mats[key], blocks(i)
            if j == 0:
                T = self.mu * adj[i, 0] * (F @ self.gains[i - 1] @ corp.agents[i - 1].Cw)
                if blocks(0) is not None:
                    Ak[bi, blocks(0)] += T
            else:
                T = self.mu * adj[i, j] * F
                Ak[bi, blocks(j)] += T
            Ak[bi, bi] -= T
        return mats

    def _predictor_system(self, order, key_of, ratios) -> DelaySystem:
        corp = self.problem
        q, N = corp.q, corp.N
        mats = self._coupling(N * q, lambda i: None if i == 0 else slice((i - 1) * q, i * q),
                              order, key_of)
        meta = {"equation": "(6.4), (6.34)", "h_nominal": self.h_ref, "mu": self.mu,
                **self._meta(order, key_of)}
        return DelaySystem(np.kron(np.eye(N), corp.S), [mats[k] for k in order],
                           ratios=[ratios[k] for k in order], meta=meta,
                           name=f"{self.name}: predictor observer error (6.4)")

    def with_mu(self, mu: float) -> DelayNetwork:
        """The same network with the coupling gain ``mu``."""
        from dataclasses import replace

        return replace(self, mu=mu)

    def _meta(self, order, key_of) -> dict:
        return {"h_ref": self.h_ref, "h_min": self.h_min, "variation": self.variation,
                "rate": self.rate,
                "delays": dict(self.delays),
                "groups": {key: [lk for lk in key_of if key_of[lk] == key] for key in order}}

    def delays_at(self, h: float) -> dict:
        """Link -> delay bound at the delay scale ``h`` (``h_ij h / h_ref``)."""
        h = check_scalar(h, name="h", low=0.0)
        return {lk: d * h / self.h_ref for lk, d in self.delays.items()}

    # ------------------------------------------------------------------ closed loop
    def layout(self) -> dict:
        """Slices of ``z = [w; eta_1..eta_N; x_1..x_N]``: ``{"w", "eta": [..], "x": [..], "n"}``."""
        corp = self.problem
        q, N = corp.q, corp.N
        eta = [slice(q + i * q, q + (i + 1) * q) for i in range(N)]
        x, at = [], q + N * q
        for ag in corp.agents:
            x.append(slice(at, at + ag.A.shape[0]))
            at += ag.A.shape[0]
        return {"w": slice(0, q), "eta": eta, "x": x, "n": at}

    def feedback_gains(self, K1, K2=None) -> tuple[list, list]:
        """``K1_i`` (one for all agents or one per agent) and ``K2_i = U_i - K1_i X_i``.

        ``K2`` defaults to the regulator feed-forward (7.26)-(7.27) of each agent.
        """
        from ..corp.regulator import feedforward_gain, solve_regulator

        corp = self.problem
        K1s = _per_agent(K1, corp.N, "K1")
        K1s = [check_matrix(k, name=f"K1_{i}", shape=(ag.B.shape[1], ag.A.shape[0]))
               for i, (k, ag) in enumerate(zip(K1s, corp.agents), start=1)]
        if K2 is None:
            K2s = [np.asarray(feedforward_gain(solve_regulator(ag, corp.S, who=f"agent {i}"), k),
                              dtype=float).reshape(ag.B.shape[1], corp.q)
                   for i, (k, ag) in enumerate(zip(K1s, corp.agents), start=1)]
        else:
            K2s = [check_matrix(k, name=f"K2_{i}", shape=(ag.B.shape[1], corp.q))
                   for i, (k, ag) in enumerate(zip(_per_agent(K2, corp.N, "K2"), corp.agents),
                                               start=1)]
        return K1s, K2s

    def closed_loop_system(self, K1, K2=None) -> DelaySystem:
        """Leader (7.2) + observers (7.3) + followers ``u_i = K1_i x_i + K2_i eta_i`` (7.27).

        ``z = [w; eta_1..eta_N; x_1..x_N]`` (:meth:`layout`); the delayed terms are those of
        :meth:`observer_system` (same keys, order and ratios), acting on ``eta_j - eta_i``
        (agents) and ``w - eta_i`` (leader measurements).  The leader's modes are on the
        imaginary axis, so this system is for simulation, not for a stability certificate
        (certify :meth:`observer_system`).
        """
        corp = self.problem
        K1s, K2s = self.feedback_gains(K1, K2)
        lay = self.layout()
        n, w, eta, x = lay["n"], lay["w"], lay["eta"], lay["x"]
        A0 = np.zeros((n, n))
        A0[w, w] = corp.S
        for i, ag in enumerate(corp.agents):
            A0[eta[i], eta[i]] = corp.S
            A0[x[i], x[i]] = ag.A + ag.B @ K1s[i]
            A0[x[i], eta[i]] = ag.B @ K2s[i]
        order, key_of, ratios = self._terms()
        mats = self._coupling(n, lambda i: w if i == 0 else eta[i - 1], order, key_of)
        eq = "(6.1), (6.3), (6.52)-(6.56)" if self.observer == "predictor" else \
            "(7.2), (7.3), (7.24)-(7.27)"
        meta = {"equation": eq, **self._meta(order, key_of)}
        return DelaySystem(A0, [mats[k] for k in order], ratios=[ratios[k] for k in order],
                           name=f"{self.name}: closed loop (7.3), (7.27)", meta=meta,
                           h_min=self.h_min)

    def __repr__(self) -> str:
        return (f"DelayNetwork(name={self.name!r}, N={self.problem.N}, mu={self.mu:g}, "
                f"links={len(self.delays)}, h_ref={self.h_ref:g}, variation={self.variation!r})")
