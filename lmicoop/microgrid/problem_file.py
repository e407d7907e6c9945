"""Problem kind ``microgrid`` (thesis ch. 8): delayed secondary control of a DG network.

::

    kind: microgrid
    name: Section 8.4
    graph: {edges: [[0, 1], [1, 2], [2, 3], [3, 4]]}   # communication, node 0 = reference
    protocol: unknown            # (8.46) (delays unknown to the DGs) or known (8.23)
    mu: 0.1153                   # low gain; omit it to certify the largest mu at tau_bar
    tau_bar: 0.5                 # delay bound; omit it (protocol known) for the largest one
    delays:                      # optional: Table 8.1, periodic piecewise-constant delays
      period: 10
      breaks: [0, 0.2, ..., 1]   # row boundaries, fractions of the period
      links: [{link: [1, 0], tau: [0.1, ...]}, ...]   # link (i, j): DG i hears j
    network:                     # optional: the DG network (8.59), checked and recorded
      V_ref: 380
      f_ref: 60
      dgs: [{mP: 9.4e-5, nQ: 1.3e-3, Rf: 0.1, Lf: 2.25e-3, Cf: 5.0e-5, Rc: 0.3, Lc: 0.03535}, ...]
      lines: [[1, 2, 0.23, 3.18e-4], ...]    # [bus a, bus b, R, L]
      loads: [[1, 6.017, 0.01596], ...]     # [bus, R, L] (series RL)
    design: {variation: fast, method: jensen}

What ``design`` certifies (:mod:`lmicoop.microgrid.certify`): ``protocol: unknown`` with
``mu`` -- the positive-system LP certificate (8.46) (stable for every bounded delay);
``mu`` omitted -- the largest Lyapunov-Krasovskii certified ``mu`` at ``tau_bar``;
``protocol: known`` with ``mu`` and no ``tau_bar`` -- the largest certified delay bound.
``simulate`` re-reads the certificate's graph, gain and protocol and runs the linearized
error system (8.25) / (8.48) with the stored delay table (or every delay at its bound).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import DimensionError, InputValueError
from ..model.io import KindFile, graph_from_spec, reject_unknown
from ..results import ResultProtocol
from ..validation import check_scalar

__all__ = ["CERTIFICATE_KINDS", "MicrogridProblemFile", "MicrogridCertificate", "parse",
           "check", "design", "simulate", "describe"]

#: certificate kinds (prefixes) whose error system :func:`simulate` rebuilds
CERTIFICATE_KINDS = ("microgrid-lk-delay", "microgrid-positive-delay")

_TOP = {"kind", "name", "description", "graph", "protocol", "mu", "tau_bar", "delays",
        "network", "design"}
_DESIGN = {"variation", "method", "groups", "rtol"}


@dataclass(frozen=True, eq=False, kw_only=True)
class MicrogridProblemFile(KindFile):
    """A parsed ``microgrid`` problem file (see the module docstring for the keys).

    Attributes
    ----------
    name : str
    graph : Digraph
        Communication among the DGs, node 0 = the reference.
    protocol : {"known", "unknown"}
    mu, tau_bar : float or None
    delays : DelayTable or None
    network : MicrogridParams or None
    """

    name: str
    graph: object
    protocol: str
    mu: float | None
    tau_bar: float | None
    delays: object = None
    network: object = None
    kind: str = "microgrid"


@dataclass(frozen=True)
class MicrogridCertificate(ResultProtocol):
    """A certified secondary-control gain or delay bound of ch. 8.

    Attributes
    ----------
    what : {"positive", "gain", "delay"}
        Positive-system LP (any delay), largest certified ``mu``, largest certified delay.
    protocol : str
    mu, tau_bar : float or None
        The certified gain and delay bound (``tau_bar = inf`` for the positive certificate).
    certificate : Certificate
    verification : VerificationReport
    bound : DelayBound or None
    positive : PositiveCertificate or None
    """

    _SUMMARY = (("certified", "what"), ("protocol", "protocol"), ("mu", "mu"),
                ("tau_bar", "tau_bar"))

    what: str
    protocol: str
    mu: float | None
    tau_bar: float | None
    certificate: object
    verification: object
    bound: object = None
    positive: object = None


def _number(data, key, source, *, positive=True):
    v = data.get(key)
    if v is None:
        return None
    try:
        v = check_scalar(v, name=key)
    except InputValueError as exc:
        raise InputValueError(f"{source}: {exc}") from None
    if positive and not v > 0:
        raise InputValueError(f"{source}: '{key}' must be > 0, got {v:g}")
    return v


def _delays(spec, bound, source):
    from .comm import DelayTable

    spec = reject_unknown(spec, {"period", "breaks", "links", "bound"}, "'delays'", source)
    for key in ("period", "breaks", "links"):
        if key not in spec:
            raise InputValueError(f"{source}: 'delays' needs the key '{key}'")
    links = spec["links"]
    if not isinstance(links, list) or not links:
        raise InputValueError(f"{source}: 'delays.links' must be a list of {{link: [i, j], "
                              "tau: [...]}}")
    values = {}
    for k, ent in enumerate(links):
        ent = reject_unknown(ent, {"link", "tau"}, f"'delays.links' entry {k}", source)
        lk = ent.get("link")
        if not isinstance(lk, list) or len(lk) != 2:
            raise InputValueError(f"{source}: 'delays.links' entry {k}: link must be [i, j]")
        values[tuple(lk)] = ent.get("tau") or []
    b = spec.get("bound", bound)
    if b is None:
        raise InputValueError(f"{source}: 'delays' needs a bound (the key 'bound' or "
                              "'tau_bar')")
    try:
        return DelayTable(spec["period"], spec["breaks"], values, b)
    except (InputValueError, DimensionError) as exc:
        raise type(exc)(f"{source}: delays: {exc}") from None


def _network(spec, source):
    from .params import DGParams, Line, Load, MicrogridParams

    spec = reject_unknown(spec, {"dgs", "lines", "loads", "V_ref", "f_ref"}, "'network'",
                          source)
    fields = {f.name for f in dataclasses.fields(DGParams)}
    dgs = spec.get("dgs")
    if not isinstance(dgs, list) or not dgs:
        raise InputValueError(f"{source}: 'network.dgs' must be a non-empty list of DG "
                              "parameter mappings")
    try:
        out = []
        for i, d in enumerate(dgs, start=1):
            d = reject_unknown(d, fields, f"network DG {i}", source)
            out.append(DGParams(**{"name": f"DG {i}", **d}))
        lines, loads = [], []
        for k, ln in enumerate(spec.get("lines") or []):
            if not isinstance(ln, list) or len(ln) != 4:
                raise InputValueError(f"network line {k}: expected [bus a, bus b, R, L]")
            lines.append(Line(*ln))
        for k, ld in enumerate(spec.get("loads") or []):
            if not isinstance(ld, list) or len(ld) != 3:
                raise InputValueError(f"network load {k}: expected [bus, R, L]")
            loads.append(Load(*ld))
        kw = {k: spec[k] for k in ("V_ref", "f_ref") if k in spec}
        return MicrogridParams(tuple(out), tuple(lines), tuple(loads), **kw)
    except (InputValueError, DimensionError, TypeError) as exc:
        msg = str(exc)
        if msg.startswith(source):
            raise
        raise InputValueError(f"{source}: network: {msg}") from None


def parse(data: dict, *, source: str = "problem") -> MicrogridProblemFile:
    """A :class:`MicrogridProblemFile` from a parsed ``kind: microgrid`` mapping."""
    reject_unknown(data, _TOP, "the top level", source)
    if "graph" not in data:
        raise InputValueError(f"{source}: the top level needs the key 'graph' (communication)")
    g = data["graph"]
    n_dg = None
    if isinstance(g, dict) and "edges" in g and isinstance(g["edges"], list):
        n_dg = max([int(x) for e in g["edges"] if isinstance(e, list) for x in e[:2]
                    if isinstance(x, int)] or [0])
    graph = graph_from_spec(g, n_dg or 0, source)
    protocol = data.get("protocol", "unknown")
    if protocol not in ("known", "unknown"):
        raise InputValueError(f"{source}: 'protocol' must be known (8.23) or unknown (8.46), "
                              f"got {protocol!r}")
    mu, tau_bar = _number(data, "mu", source), _number(data, "tau_bar", source)
    if mu is None and tau_bar is None:
        raise InputValueError(f"{source}: give 'mu', 'tau_bar' or both (what is certified "
                              "depends on which is given)")
    delays = _delays(data["delays"], tau_bar, source) if data.get("delays") else None
    if delays is not None:
        if tau_bar is not None and delays.bound > tau_bar:
            raise InputValueError(f"{source}: the delay table's bound {delays.bound:g} exceeds "
                                  f"tau_bar = {tau_bar:g}")
        try:
            delays.check_graph(graph)
        except InputValueError as exc:
            raise InputValueError(f"{source}: delays: {exc}") from None
    network = _network(data["network"], source) if data.get("network") else None
    if network is not None and network.N != graph.N:
        raise DimensionError(f"{source}: the network has {network.N} DGs but the communication "
                             f"graph {graph.N}")
    design_opts = reject_unknown(data.get("design"), _DESIGN, "'design'", source)
    return MicrogridProblemFile(name=str(data.get("name", "microgrid")), graph=graph,
                                protocol=protocol, mu=mu, tau_bar=tau_bar, delays=delays,
                                network=network, design=dict(design_opts), raw=data)


def check(pf: MicrogridProblemFile, **_options):
    """Assumption 8.2.1 (spanning tree), delays within the bound, the network (when given)."""
    from ..corp.checks import CheckItem, CheckReport
    from ..errors import AssumptionError
    from .comm import check_communication

    items = []
    try:
        check_communication(pf.graph)
        items.append(CheckItem("spanning_tree", "Assumption 8.2.1", True))
    except AssumptionError as exc:
        items.append(CheckItem("spanning_tree", "Assumption 8.2.1", False, str(exc)))
    if pf.delays is not None:
        items.append(CheckItem("delays_within_bound", "Table 8.1, tau_ij(t) <= tau_bar", True,
                               f"max delay {pf.delays.max_delay:g} <= {pf.delays.bound:g}"))
    if pf.network is not None:
        items.append(CheckItem("network", "(8.59), Fig. 8.7", True,
                               f"{pf.network.N} DGs, {len(pf.network.lines)} lines, "
                               f"{len(pf.network.loads)} loads, every bus connected"))
    return CheckReport(tuple(items))


def _what(pf) -> str:
    if pf.mu is None:
        return "gain"
    if pf.protocol == "unknown":
        return "positive"
    if pf.tau_bar is None:
        return "delay"
    return "gain"


def design(pf: MicrogridProblemFile, *, progress=None, **options) -> MicrogridCertificate:
    """Certify the file's secondary control (see the module docstring); verified certificate."""
    from ..claims import number_str
    from .certify import (
        certify_mu,
        certify_tau,
        lk_certificate_file,
        positive_certificate,
        positive_certificate_file,
    )
    from .linear import error_system

    opts = pf.design_options(options)
    bad = sorted(set(opts) - _DESIGN)
    if bad:
        raise InputValueError(f"unknown microgrid design option(s) {bad}; known: "
                              f"{sorted(_DESIGN)}")
    opts = {k: v for k, v in opts.items() if k in _DESIGN}
    what = _what(pf)
    meta = {"name": pf.name, "what": what}
    if pf.delays is not None:
        meta["delays"] = {"period": number_str(pf.delays.period),
                          "breaks": [number_str(b) for b in pf.delays.breaks],
                          "bound": number_str(pf.delays.bound),
                          "links": [{"link": list(k), "tau": [number_str(v) for v in col]}
                                    for k, col in pf.delays.values.items()]}
    if pf.tau_bar is not None:
        meta["tau_bar"] = number_str(pf.tau_bar)
    if pf.network is not None:
        meta["network"] = {"DGs": pf.network.N, "lines": len(pf.network.lines),
                           "loads": len(pf.network.loads)}
    if progress is not None:
        progress.step(f"{what} certificate, {pf.protocol}-delay protocol")
    groups = opts.pop("groups", "per-link")
    if what == "positive":
        pos = positive_certificate(pf.graph, pf.mu, groups=groups)
        cert = positive_certificate_file(
            pos, title=f"{pf.name}: unknown-delay protocol (8.46), mu = {pf.mu:g}: positive "
                       "delay system, stable for every bounded delay", problem=meta)
        mu, tau, bound = pf.mu, math.inf, None
    else:
        kw = {k: opts[k] for k in ("variation", "method", "rtol") if k in opts}
        if what == "gain":
            bound = certify_mu(pf.graph, pf.tau_bar, protocol=pf.protocol, groups=groups, **kw)
            mu, tau = bound.value, pf.tau_bar
        else:
            bound = certify_tau(pf.graph, pf.mu, protocol=pf.protocol, groups=groups, **kw)
            mu, tau = pf.mu, bound.value
            meta["tau_bar"] = number_str(tau) if tau is not None else None
        if not bound.certified:
            from ..errors import InfeasibleError

            raise InfeasibleError(f"{pf.name}: no {what} bound could be certified "
                                  f"({pf.protocol}-delay protocol)")
        sysb = error_system(pf.graph, mu, protocol=pf.protocol, groups=groups)
        pos = None
        cert = lk_certificate_file(
            bound, sysb, title=f"{pf.name}: {pf.protocol}-delay protocol, LK {bound.method}, "
                               f"mu = {mu:.6g}, delays in [0, {tau:.6g}]",
            problem=meta | {"variation": bound.variation})
    ver = cert.verify(mode="exact")
    if not ver.ok:
        from ..errors import CertificateError

        raise CertificateError("the certificate does not verify; failing claim(s): "
                               + ", ".join(ver.failed))
    return MicrogridCertificate(what, pf.protocol, mu, tau, cert, ver, bound, pos)


def describe(pf: MicrogridProblemFile, result) -> str:
    """Headline and the result's summary table."""
    if result.what == "positive":
        head = (f"certified {pf.name} ({result.protocol}-delay protocol, mu = {result.mu:g}): "
                "positive delay system, stable for every bounded delay")
    else:
        head = (f"certified {pf.name} ({result.protocol}-delay protocol): mu = {result.mu:.6g}"
                f" with every delay in [0, {result.tau_bar:.6g}]")
    return head + "\n" + result.summary()


def simulate(certificate, *, t_final: float | None = None, dt: float | None = None,
             plot: str | None = None) -> tuple[bool, str]:
    """The linearized error system of the certificate's graph, gain and protocol, with the
    stored delay table (else every delay at its bound): the error must decay by 100x.

    Defaults: ``t_final = 100`` s, ``dt = 0.01`` s.
    """
    from ..model.graphs import Digraph
    from ..verification.numbers import parse_number
    from .comm import DelayTable
    from .linear import simulate_linear

    if not any(certificate.kind.startswith(k) for k in CERTIFICATE_KINDS):
        raise InputValueError(f"not a microgrid certificate (kind {certificate.kind!r})")
    pr = certificate.problem
    g = Digraph(certificate.matrix("Adj"))
    mu = float(certificate.matrix("mu")[0, 0])
    protocol = pr.get("protocol", "unknown")

    def num(x):
        return float(parse_number(str(x)))

    if "delays" in pr:
        d = pr["delays"]
        table = DelayTable(num(d["period"]), [num(b) for b in d["breaks"]],
                           {tuple(e["link"]): [num(v) for v in e["tau"]] for e in d["links"]},
                           num(d["bound"]))
        what = "the stored delay table"
    else:
        tau = num(pr["tau_bar"]) if "tau_bar" in pr else 0.5
        links = [(i, j) for i in range(1, g.N + 1) for j in range(g.N + 1)
                 if g.adjacency[i, j] > 0]
        table = DelayTable(1.0, (0.0, 1.0), {lk: [tau] for lk in links}, tau)
        what = f"every delay = {tau:g} s"
    t_final = 100.0 if t_final is None else t_final
    y0 = np.random.default_rng(0).standard_normal(g.N)
    tr = simulate_linear(g, mu, table, protocol=protocol, y0=y0, ref=0.0, t_final=t_final,
                         dt=0.01 if dt is None else dt)
    e0 = float(np.max(np.abs(tr.y[0])))
    ratio = tr.final_error() / e0
    ok = bool(np.all(np.isfinite(tr.y))) and ratio <= 1e-2
    msg = (f"simulated the linearized error system ({protocol}-delay protocol, mu = {mu:.6g}, "
           f"{what}) for {t_final:g} s: max|x(T)| / max|x(0)| = {ratio:.3g} "
           f"({'OK' if ok else 'not'} below 1e-2)")
    if plot:
        from pathlib import Path

        from .plots import plot_linear

        p = plot_linear({protocol: tr}, Path(plot), ylabel="error", title=certificate.title)
        msg += f"\nplot written to {p}"
    return ok, msg
