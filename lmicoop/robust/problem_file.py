"""Problem kind ``robust`` (thesis ch. 3): a CORP with an uncertainty set, read from a file.

The file is a ``corp`` file (``leader``, ``defaults``, ``agents``, ``graph``, ``gains``,
``thesis_gains``, ``design``) with ``kind: robust`` and an ``uncertainty`` section, either a
*direction* (one perturbation ``Delta``, ``theta in [0, 1]``; eq. (3.27)) or a *polytope*
(listed entries, each in its own interval: a box)::

    kind: robust
    uncertainty:
      name: (3.27)
      direction:                     # one entry per agent: {A: dA, B: dB, E: dE, C:, D:, F:}
        - {A: [[0, 0], [0.1, 0.2]], B: [[0], [0.2]]}
        - ...
      symmetric: false               # theta in [-1, 1] instead of [0, 1]
      fixed: {A: [[0, 0], [0, 1]]}   # entries no perturbation may touch (all agents)
      # or
      # boxes: [[agent, matrix, row, col, low, high], ...]   (a box polytope)
      # given: [...]                 # with boxes: a perturbation to certify on its own
    design: {feedback: state, mu: 1.0, eps_range: [0, 10]}

``design`` is :func:`lmicoop.robust.design_robust_corp` (gains ``K1, K2`` (and ``J``) of
(3.4) / (3.19), certified margin ``eps``); ``simulate`` rebuilds the perturbed loop from the
certificate alone and checks ``e_i(t) - Rres_i w(t) -> 0`` (eq. (3.26)) for every agent whose
perturbed loop the certificate proves Hurwitz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import DimensionError, InputValueError
from ..model.io import KindFile, agent_index, graph_from_spec, leader_and_agents, reject_unknown

__all__ = ["CERTIFICATE_KINDS", "RobustProblemFile", "parse", "check", "design", "simulate",
           "describe"]

#: certificate kinds (prefixes) whose loop :func:`simulate` rebuilds
CERTIFICATE_KINDS = ("robust-corp-",)

_TOP = {"kind", "name", "description", "leader", "defaults", "agents", "graph", "uncertainty",
        "gains", "thesis_gains", "design"}
_UNC = {"name", "direction", "symmetric", "fixed", "boxes", "given"}
_PERT = {"A", "B", "C", "D", "E", "F"}


@dataclass(frozen=True, eq=False, kw_only=True)
class RobustProblemFile(KindFile):
    """A parsed ``robust`` problem file (and the ``gains``, ``design``, ... of
    :class:`~lmicoop.model.io.KindFile`).

    Attributes
    ----------
    problem : CORP
        The nominal data.
    uncertainty : Uncertainty or None
        The perturbation set (:class:`lmicoop.robust.Uncertainty`).
    """

    problem: object
    uncertainty: object = None
    kind: str = "robust"

    @property
    def name(self) -> str:
        return self.problem.name


def _per_agent(spec, N: int, where: str, source: str) -> dict:
    """``{agent: {matrix: M}}`` from a list (one entry per agent) or a mapping agent -> dict."""
    if isinstance(spec, list):
        if len(spec) != N:
            raise InputValueError(f"{source}: {where} needs one entry per agent ({N}), got "
                                  f"{len(spec)}")
        items = list(enumerate(spec, start=1))
    elif isinstance(spec, dict):
        items = [(agent_index(k, N, where, source), v) for k, v in spec.items()]
    else:
        raise InputValueError(f"{source}: {where} must be a list with one mapping per agent")
    out = {}
    for i, d in items:
        if d is None:
            continue
        d = reject_unknown(d, _PERT, f"{where}, agent {i}", source)
        out[i] = {k: np.asarray(v, dtype=float) if isinstance(v, list) else v
                  for k, v in d.items()}
    return out


def _uncertainty(spec, problem, source: str):
    from .uncertainty import Uncertainty

    spec = reject_unknown(spec, _UNC, "'uncertainty'", source)
    if ("direction" in spec) == ("boxes" in spec):
        raise InputValueError(f"{source}: 'uncertainty' needs exactly one of direction (a "
                              "perturbation Delta) or boxes (a polytope of entries)")
    fixed = spec.get("fixed")
    if fixed is not None:
        fixed = reject_unknown(fixed, {f"{m}" for m in _PERT}
                               | {f"{m}_{i}" for m in _PERT for i in range(1, problem.N + 1)},
                               "'uncertainty.fixed'", source)
        # [[row, col], ...] entries or a boolean mask, as Uncertainty.along takes them
        fixed = {k: np.asarray(v) for k, v in fixed.items()}
    name = str(spec.get("name", "uncertainty"))
    sym = spec.get("symmetric", False)
    if not isinstance(sym, bool):
        raise InputValueError(f"{source}: 'uncertainty.symmetric' must be true or false")
    try:
        if "direction" in spec:
            if "given" in spec:
                raise InputValueError("'given' belongs to boxes (a direction is its own given "
                                      "perturbation)")
            per = _per_agent(spec["direction"], problem.N, "'uncertainty.direction'", source)
            return Uncertainty.along(problem, per, symmetric=sym, fixed=fixed, name=name)
        if sym:
            raise InputValueError("'symmetric' belongs to a direction (boxes give their own "
                                  "intervals)")
        boxes = spec["boxes"]
        if not isinstance(boxes, list) or not boxes:
            raise InputValueError("'boxes' must be a non-empty list of "
                                  "[agent, matrix, row, col, low, high]")
        given = spec.get("given")
        if given is not None:
            given = _per_agent(given, problem.N, "'uncertainty.given'", source)
        return Uncertainty.boxes(problem, [tuple(b) if isinstance(b, list) else b
                                           for b in boxes], fixed=fixed, given=given, name=name)
    except (InputValueError, DimensionError) as exc:
        msg = str(exc)
        if msg.startswith(source):
            raise
        raise type(exc)(f"{source}: uncertainty: {msg}") from None


def parse(data: dict, *, source: str = "problem") -> RobustProblemFile:
    """A :class:`RobustProblemFile` from a parsed ``kind: robust`` mapping."""
    from ..model.problems import CORP

    reject_unknown(data, _TOP, "the top level", source)
    leader, agents = leader_and_agents(data, source)
    if "graph" not in data:
        raise InputValueError(f"{source}: the top level needs the key 'graph'")
    g = graph_from_spec(data["graph"], len(agents), source)
    problem = CORP(leader, agents, g, name=str(data.get("name", "robust")))
    unc = _uncertainty(data["uncertainty"], problem, source) if data.get("uncertainty") \
        else None
    design_opts = reject_unknown(data.get("design"), _DESIGN, "'design'", source)
    for key in ("gains", "thesis_gains"):
        reject_unknown(data.get(key), {"K1", "K2", "J", "G", "P"}, f"'{key}'", source)
    return RobustProblemFile(problem=problem, uncertainty=unc, gains=data.get("gains"),
                             thesis_gains=data.get("thesis_gains"), design=dict(design_opts),
                             raw=data)


_DESIGN = {"feedback", "mu", "decay", "decay_J", "observer_decay", "gain_bound",
           "observer_gain_bound", "decay_fraction", "verify_mode", "check_assumptions",
           "eps_range", "eps_rtol", "limit_grid", "margin_solvers"}


def check(pf: RobustProblemFile, *, feedback: str | None = None):
    """Assumptions of ch. 2 plus (3.7), Remark 3.4.1 and 3.5.1 (:func:`check_robust`)."""
    from .radius import check_robust

    return check_robust(pf.problem, feedback=pf.feedback_of(feedback))


def design(pf: RobustProblemFile, *, feedback: str | None = None,
           use_thesis_gains: bool = False, progress=None, **options):
    """:func:`~lmicoop.robust.design_robust_corp` on the file (``options`` win over its
    ``design`` key); returns the :class:`~lmicoop.robust.RobustDesign`."""
    from .design import design_robust_corp

    fb = pf.feedback_of(feedback)
    opts = pf.design_options(options)
    g = pf.gains_to_check(fb, use_thesis_gains, output_only=("J",))
    if g:
        opts["gains"] = g
    if progress is not None:
        progress.step(f"robust {fb} feedback: gains, exact limits, certified eps (bisection)")
    return design_robust_corp(pf.problem, fb, pf.uncertainty, **opts)


def _fmt(x) -> str:
    if x is None:
        return "none"
    return "inf" if not math.isfinite(x) else f"{x:.4g}"


def describe(pf: RobustProblemFile, result) -> str:
    """Headline, gains of agent 1 and the result's summary table."""
    lines = [f"designed robust {result.feedback} feedback for {pf.name}: internal model "
             f"{result.internal_model.polynomial}, certified eps {_fmt(result.eps_certified)} "
             f"(exact limit {_fmt(result.eps_exact)})"]
    for i, g in enumerate(result.gains, start=1):
        parts = [f"{k}={np.round(g[k], 4).tolist()}" for k in ("K1", "K2", "J") if k in g]
        lines.append(f"  agent {i}: " + ", ".join(parts))
    lines.append(result.summary())
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# simulation from the certificate alone
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class _Loop:
    """What :func:`~lmicoop.robust.simulate.simulate_robust` reads of a design."""

    problem: object
    gains: tuple
    internal_models: tuple
    mu: float
    feedback: str
    uncertainty: object = None


def loop_from_certificate(cert) -> tuple:
    """``(loop, perturbation, residuals)`` of a ``robust-corp-*`` certificate.

    The nominal agents, gains, digraph and ``mu`` are the stored matrices; the internal
    model is rebuilt from ``S`` (eq. (3.5)) and must equal the stored ``gamma, beta``; the
    perturbation is the stored given one (``g*_i``); ``residuals[i]`` is ``Rres_i`` (zero
    when the certificate stores none) or None when the certificate does not prove the
    perturbed loop of agent ``i`` Hurwitz.
    """
    from ..model.graphs import Digraph
    from ..model.problems import CORP
    from ..model.systems import Agent, Exosystem
    from .internal_model import internal_model

    if not any(cert.kind.startswith(k) for k in CERTIFICATE_KINDS):
        raise InputValueError(f"not a robust CORP certificate (kind {cert.kind!r})")
    feedback = cert.kind.rsplit("-", 1)[1]
    m, names = cert.matrix, set(cert.matrices)
    N, q = int(cert.problem["N"]), int(cert.problem["q"])
    S = m("S")
    agents, gains, pert, res = [], [], [], []
    claims = {c.name for c in cert.claims}
    for i in range(1, N + 1):
        Cw = m(f"Cw_{i}") if f"Cw_{i}" in names else None
        agents.append(Agent(A=m(f"A_{i}"), B=m(f"B_{i}"), C=m(f"C_{i}"), D=m(f"D_{i}"),
                            E=m(f"E_{i}"), F=m(f"F_{i}"), Cw=Cw, name=f"agent {i}"))
        g = {"K1": m(f"K1_{i}"), "K2": m(f"K2_{i}"),
             "G": m(f"G_{i}") if f"G_{i}" in names else np.zeros((q, 0))}
        if feedback == "output":
            g["J"] = m(f"J_{i}")
        gains.append(g)
        pert.append({k: m(f"g{k}_{i}") for k in "ABCDEF" if f"g{k}_{i}" in names})
        if pert[-1] and f"perturbed_{i}_hurwitz" not in claims:
            res.append(None)
        else:
            R = m(f"Rres_{i}") if f"Rres_{i}" in names else np.zeros((agents[-1].p, q))
            res.append(R)
    problem = CORP(Exosystem(S), agents, Digraph(m("Adj")), name=str(cert.problem["name"]))
    ims, by_p = [], {}
    for ag in agents:
        if ag.p not in by_p:
            by_p[ag.p] = internal_model(S, ag.p)
        ims.append(by_p[ag.p])
    if not (np.array_equal(ims[0].gamma, m("gamma")) and np.array_equal(ims[0].beta, m("beta"))):
        raise InputValueError("the certificate's internal model (gamma, beta) is not the one "
                              "of its S (eq. (3.5))")
    loop = _Loop(problem, tuple(gains), tuple(ims), float(m("mu")[0, 0]), feedback)
    return loop, tuple(pert), tuple(res)


def simulate(certificate, *, t_final: float | None = None, dt: float | None = None,
             plot: str | None = None) -> tuple[bool, str]:
    """Simulate the certified perturbed loop; compare ``e_i(t)`` with ``Rres_i w(t)`` (3.26).

    ``t_final`` defaults to ``12 / |a| + 2 T`` (``a``: slowest certified loop, ``T``: the
    leader's common period), long enough for the transient to fall by ``e^-12``; the check
    is ``max |e_i - Rres_i w| <= 1e-3 max |e_i|`` over the last period, for every agent whose
    perturbed loop the certificate proves Hurwitz.
    """
    from ..corp.observer import observer_error_matrix
    from ..corp.stabilize import spectral_abscissa
    from .residual import common_period, robust_closed_loop
    from .simulate import simulate_robust

    loop, pert, res = loop_from_certificate(certificate)
    prob = loop.problem
    period, _ = common_period(prob.S)
    if t_final is None:
        G = [g["G"] for g in loop.gains]
        a = max([spectral_abscissa(observer_error_matrix(prob, G, loop.mu))]
                + [spectral_abscissa(robust_closed_loop(ag, g, im, loop.feedback, d or None))
                   for ag, g, im, d, r in zip(prob.agents, loop.gains, loop.internal_models,
                                              pert, res) if r is not None])
        t_final = min(12.0 / abs(a) + 2 * period, 5000.0)
    dt = 0.01 if dt is None else dt
    tr = simulate_robust(loop, perturbation=list(pert), t_final=t_final, dt=dt)
    tail = tr.t >= tr.t[-1] - period
    devs, skipped = [], []
    for k, R in enumerate(res):
        if R is None:
            skipped.append(k + 1)
            continue
        ek = tr.e[:, k] if tr.e.ndim == 3 else tr.e[:, [k]]
        peak = float(np.max(np.abs(ek))) or 1.0
        devs.append(float(np.max(np.abs(ek[tail] - tr.w[tail] @ R.T))) / peak)
    ok = bool(devs) and max(devs) <= 1e-3
    msg = (f"simulated {t_final:.4g} s ({loop.feedback} feedback, the certificate's given "
           f"perturbation): max over the last period of |e_i - Rres_i w| / max|e_i| = "
           f"{max(devs) if devs else float('nan'):.3g} ({'OK, below' if ok else 'ABOVE'} 1e-3)")
    if skipped:
        msg += f"; agent(s) {skipped} not certified under the given perturbation (skipped)"
    if plot:
        from pathlib import Path

        from .thesis import plot_errors

        p = plot_errors(tr, Path(plot), title=f"{prob.name}: regulated errors e_i(t)")
        msg += f"\nplot written to {p}"
    return ok, msg
