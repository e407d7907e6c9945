"""Certificates for the secondary-control low gain ``mu`` of Chapter 8, and exact limits.

* :func:`certify_mu` -- largest ``mu`` for which a Lyapunov-Krasovskii LMI of the
  delay module (:func:`lmicoop.delay.certify_max_gain`) is feasible *and* passes
  the solver-free check, for delays ``tau_ij(t) in [0, tau_bar]``; the LMI
  optimises over the Lyapunov matrix (and the other LK matrices) instead of
  fixing ``P`` by (8.34)/(8.52) with a chosen ``beta``.
* :func:`exact_mu_limit` -- the exact constant-delay limit (all delays equal to
  ``tau_bar``), from the characteristic roots (:func:`lmicoop.delay.exact_gain_margin`).
* :func:`yorke_mu_limit` -- for an acyclic communication graph and the
  known-delay protocol, the sharp limit for *time-varying* delays: the error
  system is a cascade of scalar loops ``x_i' = -mu d_i x_i(t - tau(t)) + input``,
  asymptotically stable for every delay in ``[0, tau_bar]`` iff
  ``mu d_i tau_bar < 3/2`` (Myshkis 1949; Yorke, J. Differential Equations 7, 1970;
  the constant 3/2 cannot be improved).
* :func:`bracket_mu` -- both sides of the gain limit (issue 15): the LK certificate and a
  rigorously enclosed characteristic root with ``Re s > 0`` just above the exact limit.
* :func:`positive_certificate` -- for the unknown-delay protocol (8.46), the LP
  certificate of :mod:`lmicoop.microgrid.positive` (any ``mu > 0``, any bounded delay).
* :func:`lk_certificate_file`, :func:`positive_certificate_file` -- the
  :class:`~lmicoop.certificate.Certificate` objects, with a claim tying the
  stored delay system to the stored graph and gain (``A0 + sum A_k = -mu H``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import delay as dl
from ..certificate import Certificate
from ..claims import Claim, Constraint, number_str
from ..errors import InputValueError
from ..model import Digraph
from ..validation import check_scalar
from .comm import check_communication
from .linear import error_system
from .positive import PositiveCertificate, certify_positive

__all__ = [
    "bracket_mu",
    "refute_gain",
    "certify_mu",
    "certify_tau",
    "exact_mu_limit",
    "exact_tau_limit",
    "yorke_mu_limit",
    "positive_certificate",
    "graph_tie_claim",
    "lk_certificate_file",
    "positive_certificate_file",
    "BoundsRow",
]

TIE_TOL = 1e-12


def certify_mu(
    graph: Digraph,
    tau_bar: float,
    *,
    protocol: str = "known",
    variation: str = "fast",
    method: str = "jensen",
    groups="per-link",
    mu_max: float | None = None,
    rtol: float = 1e-2,
) -> dl.DelayBound:
    """Largest LK-certified ``mu`` at delay bound ``tau_bar``.

    ``variation="fast"``: any piecewise-continuous ``tau_ij(t) in [0, tau_bar]``
    (Table 8.1's jumps included); ``"constant"``: constant delays ``tau_bar``.
    ``mu_max`` defaults to the exact constant-delay limit (no sound certificate
    exceeds it) when finite, else ``20 / tau_bar``.
    """
    check_communication(graph)
    tau_bar = check_scalar(tau_bar, name="tau_bar", low=0.0, strict_low=True)

    def builder(mu):
        return error_system(graph, mu, protocol=protocol, groups=groups)

    if mu_max is None:
        lim = exact_mu_limit(graph, tau_bar, protocol=protocol, groups=groups)
        mu_max = lim if math.isfinite(lim) else 20.0 / tau_bar
    return dl.certify_max_gain(builder, tau_bar, mu_max=mu_max, variation=variation,
                               method=method, rtol=rtol)


def certify_tau(
    graph: Digraph,
    mu: float,
    *,
    protocol: str = "known",
    variation: str = "fast",
    method: str = "jensen",
    groups="per-link",
    h_max: float | None = None,
    rtol: float = 1e-2,
) -> dl.DelayBound:
    """Largest LK-certified delay bound ``tau_bar`` at gain ``mu``."""
    sys = error_system(graph, mu, protocol=protocol, groups=groups)
    return dl.certify_max_delay(sys, variation=variation, method=method, h_max=h_max,
                                rtol=rtol)


def exact_mu_limit(graph: Digraph, tau_bar: float, *, protocol: str = "known",
                   groups="per-link", mu_max: float | None = None) -> float:
    """Exact constant-delay limit on ``mu`` (every delay equal to ``tau_bar``).

    ``inf`` for the unknown-delay protocol (delay-independent, see
    :func:`positive_certificate`); otherwise the first ``mu`` at which a
    characteristic root reaches the imaginary axis.
    """
    check_communication(graph)
    tau_bar = check_scalar(tau_bar, name="tau_bar", low=0.0, strict_low=True)
    if protocol == "unknown":
        return math.inf
    sys1 = error_system(graph, 1.0, protocol=protocol, groups=groups)
    h1 = dl.exact_delay_margin(sys1)  # margin at mu = 1; the system scales: mu h is invariant
    if math.isfinite(h1):
        return float(h1 / tau_bar)
    return math.inf if mu_max is None else float(mu_max)


def exact_tau_limit(graph: Digraph, mu: float, *, protocol: str = "known",
                    groups="per-link") -> float:
    """Exact constant-delay limit on ``tau_bar`` at gain ``mu`` (``inf``: any delay)."""
    sys = error_system(graph, mu, protocol=protocol, groups=groups)
    return float(dl.exact_delay_margin(sys))


def yorke_mu_limit(graph: Digraph, tau_bar: float) -> float | None:
    """Sharp time-varying-delay limit ``3 / (2 tau_bar max_i d_i)`` of the known-delay protocol
    when the DGs' graph is acyclic (error system a cascade of scalar delayed loops), else None."""
    check_communication(graph)
    import networkx as nx

    G = graph.to_networkx().subgraph(range(1, graph.N + 1))
    if not nx.is_directed_acyclic_graph(G):
        return None
    d = graph.adjacency[1:, :].sum(axis=1)
    return 1.5 / (float(tau_bar) * float(np.max(d)))


def positive_certificate(graph: Digraph, mu: float, *, groups="per-link",
                         check: bool = True) -> PositiveCertificate:
    """LP certificate for the unknown-delay protocol (8.46) at gain ``mu`` (every delay)."""
    sys = error_system(graph, mu, protocol="unknown", groups=groups, check=check)
    return certify_positive(sys)


# ---------------------------------------------------------------------------
# certificates
# ---------------------------------------------------------------------------


def _mat(name):
    return {"op": "mat", "name": name}


def graph_tie_claim(system: dl.DelaySystem) -> tuple[dict, Claim]:
    """``(matrices, claim)``: the stored ``A0, A_k`` are the protocol's error system for the
    stored adjacency ``Adj`` and gain ``mu``: ``A0 + sum A_k + mu H = 0`` and ``A0 = 0``
    (known-delay protocol) or ``A0 = -mu diag(d_i)`` (unknown-delay protocol)."""
    meta = system.meta
    if "graph" not in meta or "mu" not in meta or "protocol" not in meta:
        raise InputValueError("graph_tie_claim needs a system built by error_system")
    Adj = np.asarray(meta["graph"], dtype=float)
    N = Adj.shape[0] - 1
    f = list(range(1, N + 1))
    mu_t = _mat("mu")
    lap = {"op": "laplacian", "arg": _mat("Adj")}
    H = {"op": "select", "arg": lap, "rows": f, "cols": f}
    D = {"op": "select", "arg": {"op": "add", "args": [lap, _mat("Adj")]}, "rows": f, "cols": f}
    Msum = {"op": "add", "args": [_mat("A0")] + [_mat(f"A{k}")
                                                 for k in range(1, system.K + 1)]}
    tie_H = {"op": "add", "args": [Msum, {"op": "kron", "args": [mu_t, H]}]}
    if meta["protocol"] == "known":
        tie_0, what0 = _mat("A0"), "A0 = 0 (every term of (8.25) is delayed)"
    else:
        tie_0 = {"op": "add", "args": [_mat("A0"), {"op": "kron", "args": [mu_t, D]}]}
        what0 = "A0 = -mu diag(d_i) (undelayed self term of (8.46))"
    mu = float(meta["mu"])
    tol = number_str(TIE_TOL * max(1.0, mu * float(np.max(np.abs(Adj).sum(axis=1)))))
    claim = Claim(
        name="error_system_of_graph", reference="(8.25) / (8.48), H = calL + G (8.27)",
        kind="residual",
        statement=(f"the stored delay system is the {meta['protocol']}-delay error system of the "
                   f"stored communication graph Adj with gain mu: A0 + sum_k A_k = -mu H and "
                   f"{what0} (up to floating-point rounding of mu a_ij)"),
        constraints=(Constraint("sum_is_minus_mu_H", tie_H, "norm<=", tol),
                     Constraint("undelayed_part", tie_0, "norm<=", tol)),
        values={"mu": mu},
    )
    return {"Adj": Adj, "mu": np.array([[mu]])}, claim


def lk_certificate_file(bound: dl.DelayBound, system: dl.DelaySystem, *, title: str,
                        problem: dict | None = None) -> Certificate:
    """Certificate of an LK gain/delay bound of a microgrid error system."""
    if not bound.certified:
        raise InputValueError("nothing was certified: no certificate to write")
    mats = bound.matrices()
    for key in ("A0", *[f"A{k}" for k in range(1, system.K + 1)]):
        if key in mats and not np.array_equal(mats[key], system.A0 if key == "A0"
                                              else system.Ad[int(key[1:]) - 1]):
            raise InputValueError(f"the bound's {key} is not the given system's")
    tie_m, tie = graph_tie_claim(system)
    mats.update(tie_m)
    prob = {"system": system.name, "protocol": system.meta["protocol"],
            "mu": number_str(float(system.meta["mu"])),
            "groups": {str(k): [list(lk) for lk in v] for k, v in system.meta["groups"].items()}}
    prob.update(problem or {})
    return Certificate.build(
        kind="microgrid-lk-delay", title=title, matrices=mats,
        claims=[tie, *bound.claims()], problem=prob,
        provenance={"method": bound.method, "variation": bound.variation,
                    "steps": [dict(s) for s in bound.steps]},
    )


def positive_certificate_file(cert: PositiveCertificate, *, title: str,
                              problem: dict | None = None) -> Certificate:
    """Certificate of the positive-system (delay-independent) stability claim."""
    mats = cert.matrices()
    claims = list(cert.claims())
    prob = {"system": cert.system.name}
    if "graph" in cert.system.meta:
        tie_m, tie = graph_tie_claim(cert.system)
        mats.update(tie_m)
        claims.insert(0, tie)
        prob.update({"protocol": cert.system.meta["protocol"],
                     "mu": number_str(float(cert.system.meta["mu"]))})
    prob.update(problem or {})
    return Certificate.build(kind="microgrid-positive-delay", title=title, matrices=mats,
                             claims=claims, problem=prob, provenance={"lp": cert.lp})


@dataclass(frozen=True)
class BoundsRow:
    """One row of the Chapter 8 bounds table."""

    protocol: str
    quantity: str
    thesis: str
    ours: str
    exact: str
    note: str = ""


def refute_gain(builder, tau_bar: float, mu_star: float):
    """A rigorously enclosed characteristic root with ``Re s > 0`` at ``mu`` just above
    ``mu_star`` (constant delays ``tau_bar``): the whole error system first, then its
    autonomous blocks (:func:`lmicoop.delay.refute.autonomous_blocks`; for the chain (8.60)
    every characteristic root is 4-fold, the scalar loop of DG 1 gives a simple one).
    Returns ``(DelayInstability or None, tried)``."""
    from ..delay.refute import autonomous_blocks, instability_above

    upper, tried = instability_above(lambda mu: (builder(mu), tau_bar, mu), mu_star)
    if upper is not None:
        return upper, tried
    for blk in autonomous_blocks(builder(mu_star))[:4]:
        if len(blk) == builder(mu_star).A0.shape[0]:
            continue
        upper, t2 = instability_above(lambda mu: (builder(mu), tau_bar, mu), mu_star,
                                      block=blk)
        tried += [dict(t, block=list(blk)) for t in t2]
        if upper is not None:
            return upper, tried
    return None, tried


def bracket_mu(
    graph: Digraph,
    tau_bar: float,
    *,
    protocol: str = "known",
    variation: str = "constant",
    groups="per-link",
    target_gap: float = 2e-2,
    max_order: int = 3,
    lower: dl.DelayBound | None = None,
) -> dl.DelayBracket:
    """Both sides of the gain limit ``mu`` at delay bound ``tau_bar`` (issue 15).

    * ``variation="constant"`` (every delay equal to ``tau_bar``):
      :func:`lmicoop.delay.bracket_max_gain` -- an LK certificate (Bessel-Legendre, order
      raised up to ``max_order`` until the gap is within ``target_gap``) and a characteristic
      root with ``Re s > 0`` enclosed rigorously just above the exact limit (kind
      ``delay-instability``, or ``delay-instability-block`` on an autonomous block when the
      root is multiple: :func:`refute_gain`).
    * ``variation="fast"`` (any ``tau_ij(t) in [0, tau_bar]``): the certified side is
      :func:`certify_mu` (LK Jensen); the refuted side is the constant-delay instability
      above :func:`exact_mu_limit` -- constant delays ``tau_bar`` belong to the class, so the
      class is unstable there.  The sharp time-varying limit (the 3/2 rule of
      :func:`yorke_mu_limit` for acyclic graphs) lies in between; no certificate refutes it.
    * ``protocol="unknown"``: the error system is a positive delay system, stable for every
      ``mu > 0`` and every bounded delay (:func:`positive_certificate`); nothing can be
      refuted, ``refuted`` is None and the note says so.

    ``lower``: an LK bound already computed for this graph, ``tau_bar``, protocol and
    variation (e.g. by :func:`certify_mu`); it is used as the certified side as it is (no LK
    search, no order raising).

    Returns
    -------
    DelayBracket
        ``parameter="gain"``, ``h = tau_bar``; ``certified <= true <= refuted``.
    """
    import time

    check_communication(graph)
    tau_bar = check_scalar(tau_bar, name="tau_bar", low=0.0, strict_low=True)
    if variation not in ("constant", "fast"):
        raise InputValueError(f"variation must be 'constant' or 'fast', got {variation!r}")

    def builder(mu):
        return error_system(graph, mu, protocol=protocol, groups=groups)

    t0 = time.perf_counter()
    lim = exact_mu_limit(graph, tau_bar, protocol=protocol, groups=groups)
    if lower is None and protocol == "known" and variation == "constant" and math.isfinite(lim):
        return dl.bracket_max_gain(builder, tau_bar, mu_max=2.0 * lim, target_gap=target_gap,
                                   max_order=max_order,
                                   refute=lambda m: refute_gain(builder, tau_bar, m))
    lo = lower if lower is not None else certify_mu(
        graph, tau_bar, protocol=protocol, variation=variation,
        method="jensen" if variation == "fast" else "bessel-legendre", groups=groups)
    upper, tried, note = None, [], ""
    if math.isfinite(lim):
        upper, tried = refute_gain(builder, tau_bar, lim)
        note = ("" if variation == "constant" else
                "refuted with constant delays tau = tau_bar, a member of the class "
                f"tau_ij(t) in [0, {tau_bar:g}]")
        y = yorke_mu_limit(graph, tau_bar) if variation == "fast" else None
        if y is not None:
            note += (f"; the sharp time-varying limit {y:.6g} (3/2 rule) lies in between and "
                     "is not refuted by a certificate")
        if upper is None:
            note = f"the constant-delay limit {lim:.8g} could not be certified unstable"
    else:
        note = ("positive delay system: stable for every mu > 0 and every bounded delay "
                "(LP certificate, positive_certificate, kind microgrid-positive-delay); "
                "nothing to refute")
    return dl.DelayBracket(
        parameter="gain", certified=lo.value, refuted=None if upper is None else upper.gain,
        lower=lo, upper=upper, estimate=float(lim), attempts=tuple({"refutation": t}
                                                                    for t in tried),
        note=note, time_s=time.perf_counter() - t0, system_name=lo.system_name, h=tau_bar)
