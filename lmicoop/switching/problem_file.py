"""Problem kind ``switching`` (thesis ch. 4-5): agents, the graphs of the modes and a signal.

::

    kind: switching
    name: Example 4.5
    leader: {S: [[...]]}
    defaults: {A: ..., B: ..., C: ..., D: 0, E: ..., F: ..., Cx: ...}
    agents: [{E: ...}, {}, ...]         # no Cw here: the leader measurement switches
    modes:                              # label -> graph of the mode + C_wi(k)
      1: {edges: [[0, 1]], Cw: {1: [[1, 0, 0, 0], [0, 1, 0, 0]]}}
      2: {edges: [[0, 2]], Cw: {2: [[...]]}}
      3: {edges: [[2, 1]]}
    signal:                             # exactly one of signal / dwell
      sequence: [1, 2, 3]               # a periodic signal (4.29) ...
      period: 1.0                       # ... uniform over the period, or
      # durations: [0.2, 0.3, 0.5]      # one duration per entry of the sequence
    # dwell: {min: 1.0, max: 2.0, modes: [1, 2], transitions: [[1, 2], [2, 1]]}
    gains: {K1: ..., H: ..., G: [...], P: ...}     # optional: check instead of design
    design: {feedback: state, mu: 1.5}

Edges follow the one convention of the package: ``(source, target, weight)``, *target
listens to source*, node 0 is the leader; ``C_wi(k)`` includes the leader weight (thesis
Section 4.3) and must be zero where mode ``k`` has no link ``0 -> i``.

``design`` with a periodic signal is :func:`~lmicoop.switching.design_switching` (gains, the
observer by the averaged LMIs of Lemma 4.3.2, exact periodic certificates of (4.5) and
(4.16)); with a dwell-time class it certifies the observer error (4.5) of the given ``G_i``
(:func:`~lmicoop.switching.dwell_time_certificate`). ``simulate`` rebuilds the switched loop
from a periodic certificate alone and checks the error state of (4.16) against the certified
envelope ``kappa exp(-alpha t)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DimensionError, InputValueError
from ..model.io import KindFile, agent_index, graph_from_spec, leader_and_agents, reject_unknown

__all__ = ["CERTIFICATE_KINDS", "SwitchingProblemFile", "parse", "check", "design",
           "simulate", "describe", "loop_from_certificate", "problem_mapping"]

#: certificate kinds (prefixes) whose loop :func:`simulate` rebuilds
CERTIFICATE_KINDS = ("corp-switching-periodic-",)

_TOP = {"kind", "name", "description", "leader", "defaults", "agents", "modes", "signal",
        "dwell", "gains", "thesis_gains", "design"}
_AGENT = {"A", "B", "C", "D", "E", "F", "Cx", "name"}
_DESIGN = {"feedback", "mu", "decay_K", "decay_H", "gain_bound", "observer_decay",
           "alpha_fraction", "steps", "verify_mode", "check_assumptions", "lemma_conditions",
           # dwell-time certification of the observer error (4.5)
           "alpha", "method"}
_DWELL_OPTIONS = {"alpha", "steps", "verify_mode", "method"}


@dataclass(frozen=True, eq=False, kw_only=True)
class SwitchingProblemFile(KindFile):
    """A parsed ``switching`` problem file (and the ``gains`` (``K1``, ``H``, ``G`` per agent
    ``q x p_i``, ``P``), ``design``, ... of :class:`~lmicoop.model.io.KindFile`).

    Attributes
    ----------
    topology : SwitchingTopology
    signal : PeriodicSignal or DwellTimeClass
    """

    topology: object
    signal: object
    kind: str = "switching"

    @property
    def name(self) -> str:
        return self.topology.name


def _label(k, labels, where, source):
    if k in labels:
        return k
    for lab in labels:  # "1" in a list may name the mode 1 (YAML keys and items differ)
        if str(lab) == str(k):
            return lab
    raise InputValueError(f"{source}: {where}: {k!r} is not one of the modes "
                          f"{[str(x) for x in labels]}")


def _modes(spec, N: int, q: int, source: str) -> tuple:
    if not isinstance(spec, dict) or not spec:
        raise InputValueError(f"{source}: 'modes' must be a non-empty mapping label -> "
                              "{edges: ..., Cw: {agent: matrix}}")
    graphs, Cw = {}, {}
    for k, m in spec.items():
        where = f"mode {k}"
        m = reject_unknown(m, {"edges", "laplacian", "adjacency", "Cw"}, where, source)
        graphs[k] = graph_from_spec({a: b for a, b in m.items() if a != "Cw"}, N, source,
                                    where)
        cw = m.get("Cw") or {}
        if not isinstance(cw, dict):
            raise InputValueError(f"{source}: {where}: Cw must be a mapping agent -> matrix")
        per = {}
        for i, M in cw.items():
            i = agent_index(i, N, f"{where}: Cw", source)
            per[i] = M if M is None else np.asarray(M, dtype=float)
            if per[i] is not None and (per[i].ndim != 2 or per[i].shape[1] != q):
                shape = "x".join(str(v) for v in per[i].shape)
                raise DimensionError(f"{source}: {where}: Cw of agent {i} must have q = {q} "
                                     f"columns (p_{i} x {q}), got {shape}")
        if per:
            Cw[k] = per
    return graphs, Cw


def _signal(data: dict, labels, source: str):
    from .topology import DwellTimeClass, PeriodicSignal

    if ("signal" in data) == ("dwell" in data):
        raise InputValueError(f"{source}: give exactly one of 'signal' (a periodic sequence) or "
                              "'dwell' (a dwell-time class)")
    try:
        if "signal" in data:
            s = reject_unknown(data["signal"], {"sequence", "period", "durations"}, "'signal'",
                               source)
            seq = s.get("sequence")
            if not isinstance(seq, list) or not seq:
                raise InputValueError("'signal' needs a non-empty 'sequence' of mode labels")
            seq = [_label(k, labels, "'signal.sequence'", source) for k in seq]
            if ("period" in s) == ("durations" in s):
                raise InputValueError("'signal' needs exactly one of period (uniform) or "
                                      "durations (one per entry of the sequence)")
            if "period" in s:
                return PeriodicSignal.uniform(seq, s["period"])
            dur = s["durations"]
            if not isinstance(dur, list) or len(dur) != len(seq):
                raise InputValueError(f"'signal.durations' needs one duration per entry of the "
                                      f"sequence ({len(seq)})")
            return PeriodicSignal(tuple(seq), tuple(dur))
        d = reject_unknown(data["dwell"], {"min", "max", "modes", "transitions"}, "'dwell'",
                           source)
        if "min" not in d:
            raise InputValueError("'dwell' needs the key 'min' (the minimum dwell time)")
        modes = [_label(k, labels, "'dwell.modes'", source) for k in d.get("modes", labels)]
        tr = d.get("transitions")
        if tr is not None:
            if not isinstance(tr, list) or not all(isinstance(t, list) and len(t) == 2
                                                   for t in tr):
                raise InputValueError("'dwell.transitions' must be a list of [from, to] pairs")
            tr = [tuple(_label(k, labels, "'dwell.transitions'", source) for k in t)
                  for t in tr]
        return DwellTimeClass(tuple(modes), d["min"], d.get("max"), tr)
    except (InputValueError, DimensionError) as exc:
        if str(exc).startswith(source):
            raise
        raise type(exc)(f"{source}: {exc}") from None


def parse(data: dict, *, source: str = "problem") -> SwitchingProblemFile:
    """A :class:`SwitchingProblemFile` from a parsed ``kind: switching`` mapping."""
    from .topology import SwitchingTopology

    reject_unknown(data, _TOP, "the top level", source)
    leader, agents = leader_and_agents(data, source, agent_keys=_AGENT)
    if "modes" not in data:
        raise InputValueError(f"{source}: the top level needs the key 'modes'")
    graphs, Cw = _modes(data["modes"], len(agents), leader.q, source)
    try:
        top = SwitchingTopology(leader, agents, graphs, Cw,
                                name=str(data.get("name", "switching")))
    except (InputValueError, DimensionError) as exc:
        raise type(exc)(f"{source}: {exc}") from None
    sig = _signal(data, top.labels, source)
    design_opts = reject_unknown(data.get("design"), _DESIGN, "'design'", source)
    for key in ("gains", "thesis_gains"):
        reject_unknown(data.get(key), {"K1", "H", "G", "P"}, f"'{key}'", source)
    return SwitchingProblemFile(topology=top, signal=sig, gains=data.get("gains"),
                                thesis_gains=data.get("thesis_gains"), design=dict(design_opts),
                                raw=data)


def problem_mapping(topology, signal, *, description: str | None = None) -> dict:
    """The file mapping of a :class:`SwitchingTopology` and a periodic signal (the inverse
    of :func:`parse`; used to generate ``examples/ch4.yaml``, ``ch5.yaml``)."""
    from ..model.io import agents_mapping, edges_mapping, plain
    from .topology import PeriodicSignal

    if not isinstance(signal, PeriodicSignal):
        raise InputValueError("problem_mapping writes periodic signals only")
    modes = {}
    # an agent that never measures the leader but has p_i rows keeps them (a zero C_wi in the
    # first mode), so that its G_i stays q x p_i
    silent = [i for i in range(1, topology.N + 1) if topology.p(i) and
              not any(topology.measures_leader(k, i) for k in topology.labels)]
    for n, k in enumerate(topology.labels):
        m = edges_mapping(topology.graph(k))
        cw = {i: plain(topology.Cw_of(k, i)) for i in range(1, topology.N + 1)
              if topology.measures_leader(k, i) or (n == 0 and i in silent)}
        if cw:
            m["Cw"] = cw
        modes[k] = m
    durs = set(signal.durations)
    sig = {"sequence": list(signal.sequence)}
    if len(durs) == 1:
        sig["period"] = plain(signal.period)
    else:
        sig["durations"] = plain(list(signal.durations))
    head = {"kind": "switching", "name": topology.name}
    if description:
        head["description"] = description
    return {**head,
            "leader": {"S": plain(topology.S)},
            **agents_mapping(topology.agents, keys=("A", "B", "C", "D", "E", "F", "Cx")),
            "modes": modes, "signal": sig}


def check(pf: SwitchingProblemFile, *, feedback: str | None = None):
    """Assumptions 2.3.1-2.3.3, 4.2.1 (and 2.5.1): :func:`~lmicoop.switching.check_switching`."""
    from .topology import check_switching

    return check_switching(pf.topology, pf.signal, feedback=pf.feedback_of(feedback))


def design(pf: SwitchingProblemFile, *, feedback: str | None = None,
           use_thesis_gains: bool = False, progress=None, **options):
    """Periodic signal: :func:`~lmicoop.switching.design_switching` (a ``SwitchingDesign``).
    Dwell-time class: the observer error (4.5) of the given ``G`` and ``mu`` certified for
    every signal of the class (a ``DwellTimeCertificate``)."""
    from .topology import DwellTimeClass

    fb = pf.feedback_of(feedback)
    opts = pf.design_options(options)
    g = pf.gains_to_check(fb, use_thesis_gains, output_only=("H",))
    if isinstance(pf.signal, DwellTimeClass):
        from ..validation import check_scalar
        from .dwell import dwell_time_certificate
        from .systems import observer_error_system

        if g.get("G") is None:
            raise InputValueError("a dwell-time class certifies given observer gains: the file "
                                  "needs gains: {G: [...]} (one q x p_i matrix per agent)")
        mu = check_scalar(opts.pop("mu", 1.5), name="mu", low=0.0, strict_low=True)
        bad = sorted(set(opts) - _DWELL_OPTIONS)
        if bad:
            raise InputValueError(f"design options {bad} do not apply to a dwell-time class; "
                                  f"known: {sorted(_DWELL_OPTIONS | {'mu'})}")
        G = [np.zeros((pf.topology.q, pf.topology.p(i))) if Gi is None else
             np.asarray(Gi, dtype=float) for i, Gi in enumerate(g["G"], start=1)]
        if progress is not None:
            progress.step(f"dwell-time certificate of the observer error (4.5), {pf.signal}")
        return dwell_time_certificate(observer_error_system(pf.topology, G, mu), pf.signal,
                                      **opts)
    from .design import design_switching

    for k in ("alpha", "method"):
        if k in opts:
            raise InputValueError(f"design option {k!r} belongs to a dwell-time class")
    if g:
        opts["gains"] = g
    if progress is not None:
        progress.step(f"{fb} feedback, periodic sequence {list(pf.signal.sequence)} over "
                      f"T = {pf.signal.period:g} s: gains, averaged observer, periodic "
                      "certificates")
    return design_switching(pf.topology, pf.signal, fb, **opts)


def describe(pf: SwitchingProblemFile, result) -> str:
    """Headline and the result's summary table."""
    from .dwell import DwellTimeCertificate

    if isinstance(result, DwellTimeCertificate):
        head = (f"certified the observer error (4.5) of {pf.name} for every signal of the "
                f"{result.dwell_class}: decay rate {result.rate:.4g}, kappa {result.kappa:.4g}")
    else:
        head = (f"designed {result.feedback} feedback for {pf.name} under {pf.signal}: "
                f"certified decay rate {result.decay_rate:.4g} (observer {result.observer_rate:.4g}"
                f"), rho(Phi) = {result.spectral_radius:.6g}")
    return head + "\n" + result.summary()


# ---------------------------------------------------------------------------
# simulation from the certificate alone
# ---------------------------------------------------------------------------

def loop_from_certificate(cert) -> tuple:
    """``(SwitchedLoop, PeriodicSignal, regulator X_i)`` of a periodic switching certificate.

    Agents, gains, ``mu``, the follower Laplacians ``Lf_k`` and leader measurements
    ``Cw_k_i`` of every mode and the durations ``tau_k`` are the stored data; the leader
    link ``0 -> i`` of mode ``k`` is present exactly where ``C_wi(k) != 0`` (the leader
    weight is folded into ``C_wi``, Section 4.3).
    """
    from ..model.graphs import Digraph
    from ..model.systems import Agent, Exosystem
    from ..verification.numbers import parse_number
    from .simulate import SwitchedLoop
    from .systems import _tok
    from .topology import PeriodicSignal, SwitchingTopology

    if not any(cert.kind.startswith(k) for k in CERTIFICATE_KINDS):
        raise InputValueError(f"not a periodic switching certificate (kind {cert.kind!r})")
    fb = cert.kind.rsplit("-", 1)[1]
    m, names, pr = cert.matrix, set(cert.matrices), cert.problem
    N, q = int(pr["N"]), int(pr["q"])
    labels = [str(k) for k in pr["modes"]]
    agents, gains, X = [], [], []
    for i in range(1, N + 1):
        agents.append(Agent(A=m(f"A_{i}"), B=m(f"B_{i}"), C=m(f"C_{i}"), D=m(f"D_{i}"),
                            E=m(f"E_{i}"), F=m(f"F_{i}"),
                            Cx=m(f"Cx_{i}") if f"Cx_{i}" in names else None, name=f"agent {i}"))
        g = {"K1": m(f"K1_{i}"), "K2": m(f"K2_{i}")}
        if fb == "output":
            g["H"] = m(f"H_{i}")
        gains.append(g)
        X.append(m(f"X_{i}"))
    graphs, Cw = {}, {}
    for k in labels:
        t = _tok(k)
        Lf = m(f"Lf_{t}")
        adj = np.zeros((N + 1, N + 1))
        adj[1:, 1:] = -Lf + np.diag(np.diag(Lf))
        per = {}
        for i in range(1, N + 1):
            if f"Cw_{t}_{i}" in names:
                per[i] = m(f"Cw_{t}_{i}")
                adj[i, 0] = 1.0 if np.any(per[i] != 0) else 0.0
        graphs[k] = Digraph(adj)
        Cw[k] = per
    top = SwitchingTopology(Exosystem(m("S")), agents, graphs, Cw, name=str(pr["name"]))
    for i, g in enumerate(gains, start=1):
        g["G"] = m(f"G_{i}") if f"G_{i}" in names else np.zeros((q, top.p(i)))
    seq = [str(k) for k in pr["sequence"]]
    dur = [float(parse_number(d)) for d in pr["durations"]]
    sig = PeriodicSignal(tuple(seq), tuple(dur))
    return SwitchedLoop(top, tuple(gains), float(m("mu")[0, 0]), fb), sig, tuple(X)


def simulate(certificate, *, t_final: float | None = None, dt: float | None = None,
             plot: str | None = None) -> tuple[bool, str]:
    """Simulate the certified switched loop; ``|z(t)| <= kappa e^(-alpha t) |z(0)|`` for the
    error state ``z = (x_i - X_i w, [x^_i - x_i,] eta_i - w)`` of (4.16).

    The envelope is the clock-dependent claim ``cl_periodic_stable`` (when the certificate
    has one); else only the decay of ``z`` is reported. ``t_final`` defaults to
    ``min(3 / alpha, 100 T)``, ``dt`` to ``T / 50``.
    """
    from ..verification.numbers import parse_number
    from .simulate import simulate_switched

    loop, sig, X = loop_from_certificate(certificate)
    claims = {c.name: c for c in certificate.claims}
    env = claims.get("cl_periodic_stable")
    mono = claims.get("cl_monodromy_stable")
    src = env or mono
    rate = float(parse_number(src.values["decay_rate"])) if src is not None else None
    kappa = float(parse_number(env.values["kappa"])) if env is not None else None
    T = sig.period
    if t_final is None:
        t_final = min(3.0 / rate, 100 * T) if rate else 20 * T
    dt = T / 50 if dt is None else dt
    rng = np.random.default_rng(0)
    top = loop.topology
    nx = sum(a.n for a in top.agents)
    tr = simulate_switched(loop, sig, t_final=t_final, dt=dt, x0=rng.standard_normal(nx),
                           eta0=rng.standard_normal(top.N * top.q),
                           xhat0=rng.standard_normal(nx) if loop.feedback == "output" else None)
    parts = [tr.x - np.stack([tr.w @ Xi.T for Xi in X], axis=1), tr.eta_error]
    if loop.feedback == "output":
        parts.append(tr.xhat - tr.x)
    z = np.sqrt(sum(np.sum(p.reshape(p.shape[0], -1) ** 2, axis=1) for p in parts))
    ratio = float(z[-1] / z[0])
    if kappa is not None:
        envelope = kappa * np.exp(-rate * tr.t) * z[0]
        worst = float(np.max(z / envelope))
        ok = worst <= 1.0 + 1e-6
        msg = (f"simulated {t_final:.4g} s under the certified signal ({len(sig.sequence)} modes"
               f", T = {T:g} s): max |z(t)| / (kappa e^(-alpha t) |z(0)|) = {worst:.3g} "
               f"({'inside' if ok else 'OUTSIDE'} the certified envelope), |z(T)|/|z(0)| = "
               f"{ratio:.3g}")
    else:
        ok = ratio < 1.0
        msg = (f"simulated {t_final:.4g} s: |z(T)|/|z(0)| = {ratio:.3g} (no clock envelope in "
               f"this certificate; decay {'OK' if ok else 'NOT seen'})")
    if plot:
        from pathlib import Path

        from .thesis import _plot_errors

        p = _plot_errors(tr, Path(plot), f"{top.name}: regulated errors")
        msg += f"\nplot written to {p}"
    return ok, msg
