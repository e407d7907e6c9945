"""The ``delay-network`` problem kind: a ch. 2 CORP with a delay on every link, from a file.

Implements the contract of :mod:`lmicoop.model.kinds` (``parse``, ``check``, ``design``,
``simulate``).  The file is a ``corp`` problem file (same keys, read by
:func:`lmicoop.model.io.problem_from_dict`) plus::

    kind: delay-network
    delays:
      h: 0.01                     # a delay for every link not listed below (optional)
      edges:                      # [source, target, h] or [source, target, h, group]
        - [2, 1, 0.01, tau12]     #   target listens to source (as in graph.edges)
        - [0, 1, 0.006, tau10]    #   source 0 = the leader measurement of agent `target`
      measurements: [[2, 0.006, tau10]]   # optional: [agent, h] or [agent, h, group]
      variation: fast             # constant | slow (with rate) | fast
      rate: 0.5                   # slow only: tau' <= rate < 1
      h_min: 0.0                  # time-varying only: tau_ij(t) in [h_ij h_min / h_ref, h_ij]
    gains:                        # optional observer gains of (7.3); default: designed
      mu: 0.06
      G: [[[1, 0], [0, 1], [0, 0], [0, 0]], ...]   # one q x p_i matrix per agent (or null)
      K1: [[-8, -4]]              # optional, for the closed-loop simulation only
    thesis_gains: {mu: ..., G: ...}          # optional (design option use_thesis_gains)
    observer: plain               # plain: observer (7.3) (default); predictor: (6.3), ch. 6
    design:                       # optional: what `design` certifies
      certify: max                # max (default; predictor: gain): largest delay scale;
                                  # given: the file's delays; gain: largest mu at them
      mu_max: 1.0                 # certify gain: upper end of the gain search
      method: auto                # auto | jensen | wirtinger | bessel-legendre | frequency-sweep
      order: 2
      rtol: 1.0e-3
      h_max: 1.0

Links with the same ``group`` carry one delay function (and must have one bound); links
without a group share a term when their constant delays are equal, and are separate delay
functions when delays vary in time (see :mod:`lmicoop.delay.network`).

``design`` returns the :class:`~lmicoop.delay.bound.DelayBound` of
:func:`lmicoop.delay.certify_max_delay` (or :func:`~lmicoop.delay.certify_delay` for
``certify: given``) on the observer error (7.4) with the given, thesis or designed gains;
its certificate verifies with ``lmicoop verify``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputValueError
from ..model.io import problem_from_dict
from ..validation import check_options
from .network import VARIATION_ALIASES, DelayNetwork, network_links

__all__ = ["DelayNetworkFile", "parse", "check", "design", "simulate", "describe",
           "network_from_file", "CERTIFICATE_KINDS"]

#: the problem class of this module (``lmicoop.model.kinds``; not a certificate kind)
PROBLEM = "delay-network"

#: certificate kinds :func:`simulate` reads (``lmicoop simulate CERT`` dispatches on them)
CERTIFICATE_KINDS = ("delay-max-h", "delay-max-gain", "delay-at-h", "delay-sweep-max-h",
                     "delay-decay")

_CORP_KEYS = {"name", "leader", "defaults", "agents", "graph", "description"}
_TOP = _CORP_KEYS | {"kind", "delays", "gains", "thesis_gains", "design", "observer"}
_DELAYS = {"h", "edges", "measurements", "variation", "rate", "h_min"}
_GAINS = {"mu", "G", "K1", "K2"}
_DESIGN = {"certify", "method", "order", "rtol", "h_max", "h_lo", "mu", "mu_max"}
_CERTIFY = ("max", "given", "gain")


@dataclass(frozen=True, eq=False)
class DelayNetworkFile:
    """A parsed ``delay-network`` file: the CORP, delays, optional gains and design options."""

    problem: object
    delays: dict
    groups: dict
    variation: str
    rate: float | None
    gains: dict | None
    thesis_gains: dict | None
    design: dict
    source: str = "problem"
    raw: dict = field(default_factory=dict)
    observer: str = "plain"
    h_min: float = 0.0
    #: the problem kind (``lmicoop.model.kinds``)
    kind: str = PROBLEM


def _bad(source, msg):
    return InputValueError(f"{source}: {msg}")


def _number(x, source, where) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise _bad(source, f"{where} must be a number, got {x!r}")
    x = float(x)
    if not np.isfinite(x) or x < 0:
        raise _bad(source, f"{where} must be a finite number >= 0, got {x!r}")
    return x


def _link_entries(spec, source, N) -> tuple[dict, dict]:
    delays, groups = {}, {}
    edges = spec.get("edges") or []
    meas = spec.get("measurements") or []
    if not isinstance(edges, list) or not isinstance(meas, list):
        raise _bad(source, "delays: 'edges' and 'measurements' must be lists")
    rows = [("edges", e, e) for e in edges]
    for m in meas:
        if not isinstance(m, list) or len(m) not in (2, 3):
            raise _bad(source, f"delays: a measurement must be [agent, h] or [agent, h, group], "
                               f"got {m!r}")
        rows.append(("measurements", m, [0, *m]))
    for where, orig, e in rows:
        if not isinstance(e, list) or len(e) not in (3, 4):
            raise _bad(source, f"delays: an edge must be [source, target, h] or [source, target, "
                               f"h, group], got {orig!r}")
        src, tgt = e[0], e[1]
        if any(isinstance(v, bool) or not isinstance(v, int) for v in (src, tgt)) or not (
                0 <= src <= N and 1 <= tgt <= N):
            raise _bad(source, f"delays: {where} entry {orig!r}: source must be 0..{N} and "
                               f"target 1..{N}")
        lk = (tgt, src)
        if lk in delays:
            raise _bad(source, f"delays: the link {src} -> {tgt} is listed twice")
        delays[lk] = _number(e[2], source, f"delays: delay of {src} -> {tgt}")
        if len(e) == 4:
            if not isinstance(e[3], str | int):
                raise _bad(source, f"delays: group of {src} -> {tgt} must be a name")
            groups[lk] = str(e[3])
    return delays, groups


def parse(data: dict, *, source: str = "problem") -> DelayNetworkFile:
    """A :class:`DelayNetworkFile` from a parsed YAML/JSON mapping (one-line errors)."""
    if not isinstance(data, dict):
        raise _bad(source, "the top level must be a mapping")
    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise _bad(source, f"unknown top-level key(s) {unknown}; known: {sorted(_TOP)}")
    if data.get("kind", PROBLEM) != PROBLEM:
        raise _bad(source, f"kind {data.get('kind')!r} is not {PROBLEM}")
    pf = problem_from_dict({k: v for k, v in data.items() if k in _CORP_KEYS}, source=source)
    corp = pf.problem
    spec = data.get("delays")
    if not isinstance(spec, dict):
        raise _bad(source, "a delay-network needs a 'delays' mapping (h, edges, measurements, "
                           "variation, rate)")
    bad = sorted(set(spec) - _DELAYS)
    if bad:
        raise _bad(source, f"delays: unknown key(s) {bad}; known: {sorted(_DELAYS)}")
    delays, groups = _link_entries(spec, source, corp.N)
    links = network_links(corp)
    extra = [lk for lk in delays if lk not in links]
    if extra:
        src, tgt = extra[0][1], extra[0][0]
        raise _bad(source, f"delays: {src} -> {tgt} is not an edge of the graph")
    if "h" in spec and spec["h"] is not None:
        h = _number(spec["h"], source, "delays: h")
        for lk in links:
            delays.setdefault(lk, h)
    missing = [lk for lk in links if lk not in delays]
    if missing:
        names = ", ".join(f"{j} -> {i}" for i, j in missing)
        raise _bad(source, f"delays: no delay for the edge(s) {names} (give them or a common h)")
    variation = spec.get("variation", "constant")
    if variation not in VARIATION_ALIASES:
        raise _bad(source, f"delays: variation must be constant, slow or fast, got {variation!r}")
    rate = spec.get("rate")
    if variation in ("slow", "rate"):
        if rate is None:
            raise _bad(source, "delays: variation slow needs a rate (tau' <= rate < 1)")
        rate = _number(rate, source, "delays: rate")
        if rate >= 1:
            raise _bad(source, f"delays: rate {rate:g} >= 1; use variation: fast")
    elif rate is not None:
        raise _bad(source, f"delays: rate is for variation slow, not {variation}")
    gains = {}
    for key in ("gains", "thesis_gains"):
        g = data.get(key)
        if g is not None:
            if not isinstance(g, dict) or set(g) - _GAINS:
                raise _bad(source, f"'{key}' may only hold {sorted(_GAINS)}")
        gains[key] = g
    design = data.get("design") or {}
    if not isinstance(design, dict) or set(design) - _DESIGN:
        raise _bad(source, f"'design' may only hold {sorted(_DESIGN)}")
    if design.get("certify", "max") not in _CERTIFY:
        raise _bad(source, f"design: certify must be one of {', '.join(_CERTIFY)}")
    observer = data.get("observer", "plain")
    if observer not in ("plain", "predictor"):
        raise _bad(source, f"observer must be plain (7.3) or predictor (6.3), got {observer!r}")
    if observer == "predictor" and VARIATION_ALIASES[variation] != "constant":
        raise _bad(source, "observer: predictor needs known constant delays (variation: "
                           "constant)")
    h_min = _number(spec.get("h_min", 0.0), source, "delays: h_min")
    if h_min > 0 and VARIATION_ALIASES[variation] == "constant":
        raise _bad(source, "delays: h_min (a delay range) is for variation slow or fast")
    out = DelayNetworkFile(corp, delays, groups, VARIATION_ALIASES[variation], rate,
                           gains["gains"], gains["thesis_gains"], dict(design), source, data,
                           observer, h_min)
    network_from_file(out, gains=out.gains or {"mu": 1.0, "G": None}, _validate_only=True)
    return out


def _observer_gains(pf: DelayNetworkFile, gains: dict | None) -> tuple:
    """``(G, mu, how)``: the file's gains, or gains designed for the delay-free ch. 2 problem."""
    from ..corp.gains import observer_gains

    corp = pf.problem
    if gains and gains.get("G") is not None:
        if gains.get("mu") is None:
            raise _bad(pf.source, "gains: G given without mu")
        return observer_gains(corp, list(gains["G"])), float(gains["mu"]), "given"
    from ..corp.gain_design import design_distributed_observer

    mu = (gains or {}).get("mu", pf.design.get("mu"))
    obs = design_distributed_observer(corp, mu=mu, mu_given=mu is not None)
    return list(obs.G), float(obs.mu), f"designed (ch. 2 {obs.family} family, delay-free)"


def network_from_file(pf: DelayNetworkFile, *, gains: dict | None = None,
                      _validate_only: bool = False) -> DelayNetwork:
    """The :class:`DelayNetwork` of a parsed file (``gains``: override the file's)."""
    corp = pf.problem
    g = pf.gains if gains is None else gains
    if _validate_only:  # shapes and links only; gains may be designed later
        G = [np.zeros((corp.q, ag.Cw.shape[0])) for ag in corp.agents]
        if g and g.get("G") is not None:
            from ..corp.gains import observer_gains

            G = observer_gains(corp, list(g["G"]))
        mu = float(g.get("mu") or 1.0) if g else 1.0
        return DelayNetwork(corp, G, mu, pf.delays, variation=pf.variation, rate=pf.rate,
                            groups=pf.groups, observer=pf.observer, h_min=pf.h_min)
    G, mu, _how = _observer_gains(pf, g)
    return DelayNetwork(corp, G, mu, pf.delays, variation=pf.variation, rate=pf.rate,
                        groups=pf.groups, observer=pf.observer, h_min=pf.h_min)


# ---------------------------------------------------------------------------
# the kind contract
# ---------------------------------------------------------------------------


def check(pf: DelayNetworkFile, *, feedback: str | None = None,
          use_thesis_gains: bool = False, **options):
    """The ch. 2 assumptions of the CORP, the delay-free observer error and its delay margin.

    Returns a :class:`lmicoop.corp.checks.CheckReport` (``.ok``, ``str``, ``.to_dict()``).
    """
    from ..corp.checks import CheckItem, CheckReport
    from ..corp.checks import check as corp_check
    from .spectrum import exact_delay_margin

    check_options(options, (), where="check")
    rep = corp_check(pf.problem, feedback=feedback or "state")
    items = list(rep.items)
    gains = pf.thesis_gains if use_thesis_gains else pf.gains
    net = network_from_file(pf, gains=gains)
    sys = net.observer_system()
    if net.observer == "predictor":
        from .spectrum import spectral_abscissa

        sa = spectral_abscissa(sys, net.h_ref)
        items.append(CheckItem("predictor observer error at the file's delays",
                               "(6.4), spectrum", sa < 0,
                               f"rightmost characteristic root Re s = {sa:.4g} at mu = "
                               f"{net.mu:g}"))
        return CheckReport(tuple(items))
    M = sys.delay_free_matrix()
    a = float(np.max(np.linalg.eigvals(M).real))
    items.append(CheckItem("delay-free observer error", "(7.8), Theorem 7.2.1", a < 0,
                           "" if a < 0 else f"M = I(x)S - mu(calL(x)I + G C) has spectral "
                                            f"abscissa {a:.4g} >= 0"))
    if a < 0 and net.variation == "constant":
        hstar = exact_delay_margin(sys)
        ok = hstar > 1.0
        items.append(CheckItem("delays inside the exact margin", "(7.4), spectrum",
                               ok, f"exact margin at {hstar:.6g} x the file's delays"
                               + ("" if ok else ": the file's delays are not stable")))
    return CheckReport(tuple(items))


def design(pf: DelayNetworkFile, *, use_thesis_gains: bool = False,
           feedback: str | None = None, progress=None, **options):
    """Certify the largest delay scale (or the file's delays) of the observer error (7.4).

    Options: ``use_thesis_gains`` (bool), ``method``, ``order``, ``rtol``, ``h_max``,
    ``h_lo``, ``certify`` (``"max"`` / ``"given"`` / ``"gain"``), ``mu_max``, ``progress``
    (bool or a :class:`lmicoop.progress.Progress`); ``feedback`` is ignored (the observer
    error does not depend on it).  Returns the
    :class:`~lmicoop.delay.bound.DelayBound`; ``info["network"]`` records the gains
    (given / thesis / designed), ``mu`` and the file's delay scale ``h_ref``.
    """
    from ..errors import InfeasibleError
    from .search import certify_delay, certify_max_delay

    check_options(options, {"method", "order", "rtol", "h_max", "h_lo", "certify", "mu_max",
                            "verify_mode"}, where="design")
    opts = {**pf.design, **{k: v for k, v in options.items() if v is not None}}
    if progress is not None:
        opts["progress"] = progress
    use_thesis = bool(use_thesis_gains)
    del feedback
    opts.pop("verify_mode", None)  # the certificate is verified (mode auto) before it returns
    if use_thesis and not pf.thesis_gains:
        raise _bad(pf.source, "this problem file has no 'thesis_gains'")
    gains = pf.thesis_gains if use_thesis else pf.gains
    G, mu, how = _observer_gains(pf, gains)
    if use_thesis:
        how = "thesis"
    net = DelayNetwork(pf.problem, G, mu, pf.delays, variation=pf.variation, rate=pf.rate,
                       groups=pf.groups, observer=pf.observer, h_min=pf.h_min)
    system = net.observer_system()
    what = opts.pop("certify", "gain" if net.observer == "predictor" else "max")
    opts.pop("mu", None)
    kw = {k: opts[k] for k in ("method", "order", "progress") if k in opts}
    if net.observer == "predictor" and what == "max":
        raise _bad(pf.source, "the predictor observer is built for the file's delays: certify "
                              "gain (largest mu) or given, not max")
    if what == "gain":
        bound = _certify_gain(net, opts, kw)
        if bound.value is None:
            raise InfeasibleError(f"{pf.source}: no gain mu certified for {net.name}")
        bound.info["network"] = {"gains": how, "mu_file": mu, "h_ref": net.h_ref,
                                 "G": [np.asarray(g).tolist() for g in G]}
        return bound
    if what == "given":
        bound = certify_delay(system, net.h_ref, variation=net.variation, rate=net.rate, **kw)
    else:
        kw.update({k: opts[k] for k in ("rtol", "h_max", "h_lo") if k in opts})
        bound = certify_max_delay(system, variation=net.variation, rate=net.rate, **kw)
    if bound.value is None:
        raise InfeasibleError(f"{pf.source}: no delay scale certified for the observer error "
                              f"(7.4) of {net.name} ({bound.method}, {net.variation} delays)")
    bound.info["network"] = {"gains": how, "mu": mu, "h_ref": net.h_ref,
                             "scale_of_file_delays": bound.value / net.h_ref,
                             "G": [np.asarray(g).tolist() for g in G]}
    return bound


def describe(pf: DelayNetworkFile, result) -> str:
    """What ``lmicoop design`` prints: the bound's table and what it means for the file."""
    net = result.info.get("network", {})
    lines = [result.summary()]
    if result.parameter == "gain":
        exact = result.info.get("exact_gain_margin")
        lines.append(f"largest certified gain mu = {result.value:.6g} at the file's delays "
                     f"(exact gain margin {exact:.6g}; the file's mu = {net.get('mu_file')}); "
                     f"observer gains: {net.get('gains')}")
    elif net:
        var = {"rate": "slow"}.get(pf.variation, pf.variation)
        lines.append(f"every link's delay may be up to {net['scale_of_file_delays']:.4g} x the "
                     f"file's ({var} delays, largest file delay h_ref = {net['h_ref']:g}); "
                     f"observer gains: {net['gains']}, mu = {net['mu']:g}")
    return "\n".join(lines)


def _certify_gain(net: DelayNetwork, opts: dict, kw: dict):
    """Largest certified ``mu`` at the file's delays (``h = h_ref``), below the exact one."""
    from .search import certify_max_gain
    from .spectrum import exact_gain_margin

    mu_max = float(opts.get("mu_max", 1.0))

    def family(m):
        return net.with_mu(m).observer_system()

    h = net.h_ref
    exact = exact_gain_margin(family, h, mu_min=0.01 * mu_max, mu_max=mu_max, grid=25,
                              rtol=1e-5)
    if exact <= 0:
        raise InputValueError(f"{net.name}: unstable at the file's delays for every mu in "
                              f"[{0.01 * mu_max:g}, {mu_max:g}]")
    bound = certify_max_gain(family, h, mu_min=0.005 * mu_max, mu_max=exact,
                             mu_max_is_limit=exact < mu_max,
                             rtol=float(opts.get("rtol", 1e-3)), **kw)
    bound.info["exact_gain_margin"] = exact
    return bound


def simulate(certificate, *, t_final: float | None = None, dt: float | None = None,
             plot: str | None = None):
    """Simulate the certified system (constant delays at the certified ``h``; time-varying:
    delays switching at random inside their ranges) and compare with the claim (decay).

    Returns ``(ok, message)``: ``ok`` when the state's peak over the last tenth of the run is
    below half its peak over the first tenth (a sanity check of the stability claim); for a
    ``delay-decay`` certificate (rate ``alpha``) also when ``e^{alpha t} ||x(t)||`` does not
    grow: its peak over the last tenth is at most its peak over the first half.
    """
    from ..certificate import Certificate
    from .simulate import simulate_delay
    from .spectrum import spectral_abscissa
    from .systems import DelaySystem

    cert = certificate if isinstance(certificate, Certificate) else Certificate.load(certificate)
    rep = cert.verify(mode="auto")
    if not rep.ok:
        return False, f"the certificate does not verify ({', '.join(rep.failed)})"
    sd = cert.problem["system"]

    def mat(rows):
        return np.array([[float.fromhex(x) for x in r] for r in rows])

    system = DelaySystem(mat(sd["A0"]), [mat(a) for a in sd["Ad"]],
                         ratios=[float.fromhex(r) for r in sd["ratios"]],
                         h_min=float.fromhex(sd["h_min"]), name=sd["name"])
    h = float(cert.matrix("h")[0, 0])
    where = ""
    if cert.kind == "delay-sweep-max-h":  # every h in [0, end] is certified: simulate inside,
        h, where = 0.9 * h, " (0.9 x the certified end)"  # where the decay shows in time
    variation = cert.problem["variation"]
    rng = np.random.default_rng(0)
    if t_final is None:
        sa = spectral_abscissa(system, h)
        t_final = float(min(600.0, max(20.0, 6.0 / max(-sa, 1e-3))))
    dt = dt or min(0.01, h / 20)
    if variation == "constant":
        delays = [r * h for r in system.ratios]
    else:
        def switching(r):
            lo, hi = r * system.h_min, r * h
            times = np.sort(rng.uniform(0, t_final, 200))
            vals = rng.uniform(lo, hi, 201)
            return lambda t: float(vals[np.searchsorted(times, t)])
        delays = [switching(r) for r in system.ratios]
    x0 = rng.standard_normal(system.n)
    t, x = simulate_delay(system, t_final=t_final, dt=dt, delays=delays, x0=x0)
    nrm = np.linalg.norm(x, axis=1)
    k = max(1, len(t) // 10)
    first, last = float(np.max(nrm[:k])), float(np.max(nrm[-k:]))
    ok = bool(np.all(np.isfinite(nrm)) and last < 0.5 * first)
    envelope = ""
    if cert.kind == "delay-decay":
        alpha = float(cert.matrix("alpha")[0, 0])
        z = nrm * np.exp(alpha * np.asarray(t))
        grows = float(np.max(z[-k:])) > float(np.max(z[: len(t) // 2]))
        ok = ok and not grows
        envelope = (f"; exp({alpha:.4g} t) ||x|| {'GROWS' if grows else 'does not grow'} "
                    "(certified decay rate)")
    if plot:
        from ..plots import _plt

        plt = _plt()
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.semilogy(t, np.maximum(nrm, 1e-300))
        ax.set_xlabel("t [s]")
        ax.set_ylabel("||x(t)||")
        ax.set_title(f"{system.name}: h = {h:.6g}, {variation} delays")
        fig.tight_layout()
        fig.savefig(plot, dpi=120)
        plt.close(fig)
    verdict = "decays" if last < 0.5 * first else "does NOT decay"
    msg = (f"{variation} delays at h = {h:.6g}{where}, {t_final:g} s: peak ||x|| {first:.3g} on "
           f"the first tenth, {last:.3g} on the last ({verdict}){envelope}")
    return ok, msg
