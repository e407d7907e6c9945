"""The decay-delay trade-off front of a delayed observer (issue 14, item 2).

Two fronts, each for the *designed* gains (``mu`` and the phase advance ``Gamma = exp(S
theta)`` of :func:`lmicoop.delay.design`, objective ``"decay"``) and for the *thesis* gains
(the given ``mu``, ``Gamma = I``), each point certified (kind ``delay-decay``,
:mod:`lmicoop.delay.decay`) beside its exact value (rightmost characteristic root):

* **decay vs delay**: for each ``h`` of a grid, the gains are designed for the range
  ``[0, h]`` (largest exact worst decay over it) and the largest decay rate is certified at
  the constant delays ``points * h`` (default ``h/2`` and ``h``; the front's value is the
  smallest); the exact value is the smallest exact decay at the same delays, and
  ``exact_range`` the exact worst decay over ``[0, h]`` (a grid, floating point);
* **delay vs decay**: for each rate ``alpha`` of a grid, the largest certified ``h`` with
  decay ``alpha`` (:func:`lmicoop.delay.decay.certify_max_delay_at_rate`) beside the largest
  ``h`` with exact decay ``>= alpha`` on all of ``(0, h]``; the designed gains are those of
  the decay front with the largest exact value at that rate.

Constant-delay certificates speak of the delays they store: the front is certified at its
points, not on the continuum between them. :meth:`TradeoffFront.target` checks the issue's
target "designed certified decay >= thesis exact decay" at every grid point.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputValueError
from ..results import ResultProtocol
from ..validation import check_scalar
from .systems import DelaySystem

__all__ = ["TradeoffFront", "tradeoff", "tradeoff_from_file"]

#: CSV columns of :meth:`TradeoffFront.write_csv`
CSV_COLUMNS = ("front", "grid", "gains", "mu", "theta", "certified", "exact", "exact_range",
               "certificate_sha256")


def _grid(values, name: str) -> tuple:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise InputValueError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if not out or not all(math.isfinite(v) and v > 0 for v in out):
        raise InputValueError(f"{name} must be positive numbers, got {values!r}")
    return tuple(sorted(set(out)))


@dataclass(frozen=True)
class FrontVerification:
    """The re-check of every certificate of a front: ``ok`` when all verify."""

    reports: tuple

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.reports)

    def summary(self) -> str:
        bad = sum(not r.ok for r in self.reports)
        return f"{len(self.reports)} certificates re-checked, {bad} not verified"


@dataclass(frozen=True, eq=False)
class TradeoffFront(ResultProtocol):
    """Certified and exact decay-delay fronts, designed beside thesis gains.

    Attributes
    ----------
    decay_rows : tuple of dict
        Per delay ``h`` and gains (``"designed"`` / ``"thesis"``): ``mu``, ``theta``,
        ``certified`` (smallest certified decay at the points, ``None`` if one fails),
        ``exact`` (smallest exact decay there), ``exact_range`` (exact worst over ``[0, h]``),
        ``certificates``.
    rate_rows : tuple of dict
        Per rate ``alpha`` and gains: ``certified`` (largest certified ``h``), ``exact``.
    name : str
    """

    _SUMMARY = (("delays h", "hs"), ("decay rates", "alphas"),
                ("target holds at every h", "target_holds"))

    decay_rows: tuple
    rate_rows: tuple
    name: str = ""
    time_s: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def hs(self) -> tuple:
        return tuple(sorted({r["grid"] for r in self.decay_rows}))

    @property
    def alphas(self) -> tuple:
        return tuple(sorted({r["grid"] for r in self.rate_rows}))

    @property
    def certificates(self) -> tuple:
        """Every certificate of the front (``delay-decay``), decay front first."""
        return tuple(c for r in (*self.decay_rows, *self.rate_rows) for c in r["certificates"])

    @property
    def certificate(self):
        """The first designed point's certificate (all: :attr:`certificates`)."""
        for r in self.decay_rows:
            if r["gains"] == "designed" and r["certificates"]:
                return r["certificates"][0]
        return self.certificates[0] if self.certificates else None

    def verify(self, mode: str = "auto") -> FrontVerification:
        """Re-check every certificate of the front (no solver)."""
        return FrontVerification(tuple(c.verify(mode=mode) for c in self.certificates))

    def row(self, front: str, gains: str, grid: float) -> dict:
        rows = self.decay_rows if front == "decay" else self.rate_rows
        return next(r for r in rows if r["gains"] == gains and r["grid"] == grid)

    def target(self) -> tuple:
        """Per ``h``: ``(h, designed certified, thesis exact, holds)`` of the issue's target
        "designed certified decay >= thesis exact decay" (a missing certificate fails)."""
        out = []
        for h in self.hs:
            d, t = self.row("decay", "designed", h), self.row("decay", "thesis", h)
            ok = d["certified"] is not None and d["certified"] >= t["exact"]
            out.append((h, d["certified"], t["exact"], bool(ok)))
        return tuple(out)

    @property
    def target_holds(self) -> bool:
        return all(t[3] for t in self.target())

    def csv_rows(self) -> list:
        rows = []
        for front, src in (("decay-at-h", self.decay_rows), ("h-at-decay", self.rate_rows)):
            for r in src:
                rows.append({
                    "front": front, "grid": r["grid"], "gains": r["gains"], "mu": r["mu"],
                    "theta": r["theta"], "certified": "" if r["certified"] is None
                    else r["certified"], "exact": r["exact"],
                    "exact_range": r.get("exact_range", ""),
                    "certificate_sha256": " ".join(c.to_dict()["sha256"][:16]
                                                   for c in r["certificates"])})
        return rows

    def write_csv(self, path) -> Path:
        """One row per front, grid point and gains (columns :data:`CSV_COLUMNS`): on the
        ``decay-at-h`` front ``grid`` is ``h`` and the values are decay rates, on the
        ``h-at-decay`` front ``grid`` is the rate and the values are delays."""
        path = Path(path)
        with path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
            w.writeheader()
            w.writerows(self.csv_rows())
        return path

    def plot(self, path=None):
        """Two panels: decay rate vs delay, delay vs decay rate; certified (solid, markers)
        and exact (dashed), designed (blue) and thesis (orange) gains. Returns the figure."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
        colors = {"designed": "tab:blue", "thesis": "tab:orange"}
        for ax, rows, xl, yl in ((axes[0], self.decay_rows, "constant delay h",
                                  "decay rate alpha"),
                                 (axes[1], self.rate_rows, "decay rate alpha",
                                  "largest delay h")):
            for gains in ("designed", "thesis"):
                rs = sorted((r for r in rows if r["gains"] == gains), key=lambda r: r["grid"])
                if not rs:
                    continue
                x = [r["grid"] for r in rs]
                ex = [max(r["exact"], 0.0) for r in rs]
                ce = [np.nan if r["certified"] is None else r["certified"] for r in rs]
                ax.plot(x, ex, "--", color=colors[gains], label=f"{gains} gains, exact")
                ax.plot(x, ce, "o-", color=colors[gains], label=f"{gains} gains, certified")
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
            ax.grid(alpha=0.3)
            ax.set_ylim(bottom=0)
        axes[0].set_title("decay rate at delay h (unstable: 0)")
        axes[1].set_title("delay tolerated with decay >= alpha")
        axes[0].legend(fontsize=8)
        fig.suptitle(f"{self.name}: certified (LK, solid) vs exact (spectrum, dashed); lines "
                     "join the grid points")
        fig.tight_layout()
        if path is not None:
            fig.savefig(path, dpi=120)
            plt.close(fig)
        return fig

    def summary(self) -> str:
        lines = [f"TradeoffFront: {self.name}",
                 "h        designed cert  designed exact  thesis cert  thesis exact  target"]
        for h, dc, te, ok in self.target():
            d, t = self.row("decay", "designed", h), self.row("decay", "thesis", h)
            lines.append(f"{h:<8.4g} {_c(dc):>13}  {_c(d['exact']):>14}  "
                         f"{_c(t['certified']):>11}  {_c(te):>12}  {'holds' if ok else 'FAILS'}")
        if self.rate_rows:
            lines.append("alpha    designed cert h  designed exact h  thesis cert h  thesis "
                         "exact h")
            for a in self.alphas:
                d, t = self.row("rate", "designed", a), self.row("rate", "thesis", a)
                lines.append(f"{a:<8.4g} {_c(d['certified']):>15}  {_c(d['exact']):>16}  "
                             f"{_c(t['certified']):>13}  {_c(t['exact']):>14}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        strip = [{k: v for k, v in r.items() if k != "certificates"} |
                 {"certificates": [c.to_dict()["sha256"] for c in r["certificates"]]}
                 for r in (*self.decay_rows, *self.rate_rows)]
        return {"result": "TradeoffFront", "name": self.name, "rows": strip,
                "target": [list(t) for t in self.target()], "target_holds": self.target_holds,
                "time_s": self.time_s}


def _c(x) -> str:
    return "-" if x is None else f"{x:.5g}"


def tradeoff(system_of_mu, S, N: int, *, thesis_mu: float, hs=None, alphas=None,
             points=(0.5, 1.0), mus=None, thetas=None, method: str = "bessel-legendre",
             order: int = 2, rtol: float = 1e-2, progress=None, name: str = "") -> TradeoffFront:
    """The certified decay-delay fronts of the observer (7.3), designed beside thesis gains.

    Parameters
    ----------
    system_of_mu : callable
        ``mu -> DelaySystem``: the uncoupled observer error (7.4) at gain ``mu`` (as for
        :func:`lmicoop.delay.design`).
    S : array_like
        Leader matrix (``Gamma = exp(S theta)``).
    N : int
        Number of agents.
    thesis_mu : float
        The thesis's gain (thesis gains: ``mu = thesis_mu``, ``Gamma = I``).
    hs : sequence of float, optional
        Delay grid (default 4 points up to 1.5 times the thesis gains' exact margin).
    alphas : sequence of float, optional
        Rate grid (default 1/4, 1/2, 3/4 and 2 times the thesis gains' delay-free decay
        rate: the last one the thesis gains reach at no delay).
    points : sequence of float, default (0.5, 1.0)
        Fractions of ``h`` certified on the decay front.
    mus, thetas : optional
        Candidates of the design (default ``mus``: ``thesis_mu`` times 1, 2, 4).
    method, order, rtol
        LK method of the decay certificates (constant delays) and search tolerance.
    progress : bool or Progress, optional
    name : str

    Returns
    -------
    TradeoffFront
    """
    from .decay import (
        certify_max_decay,
        certify_max_delay_at_rate,
        exact_decay,
        exact_delay_at_rate,
    )
    from .progress import Progress
    from .spectrum import exact_delay_margin
    from .synthesis import design_delay_observer

    if not callable(system_of_mu):
        raise InputValueError("tradeoff needs a function mu -> DelaySystem (the uncoupled "
                              f"observer error), got {type(system_of_mu).__name__}")
    thesis_mu = check_scalar(thesis_mu, name="thesis_mu", low=0.0, strict_low=True)
    fr = _grid(points, "points")
    if max(fr) > 1:
        raise InputValueError(f"points are fractions of h in (0, 1], got {points!r}")
    t0 = time.perf_counter()
    prog = Progress(f"tradeoff {name}".strip(), progress)
    thesis = system_of_mu(thesis_mu)
    if not isinstance(thesis, DelaySystem):
        raise InputValueError(f"system_of_mu({thesis_mu:g}) returned "
                              f"{type(thesis).__name__}, not a DelaySystem")
    margin = exact_delay_margin(thesis)
    decay0 = -float(np.max(np.linalg.eigvals(thesis.delay_free_matrix()).real))
    if hs is None:
        top = 1.5 * margin if math.isfinite(margin) else 1.0
        hs = tuple(top * k / 4 for k in range(1, 5))
    hs = _grid(hs, "hs")
    if alphas is None:
        alphas = tuple(decay0 * k for k in (0.25, 0.5, 0.75, 2.0)) if decay0 > 0 else (0.01,)
    alphas = _grid(alphas, "alphas")
    mus = tuple(mus) if mus is not None else (thesis_mu, 2 * thesis_mu, 4 * thesis_mu)
    prog(f"thesis gains: mu = {thesis_mu:g}, exact delay margin {margin:.4g}, delay-free "
         f"decay {decay0:.4g}; grid h = {', '.join(f'{h:.4g}' for h in hs)}; alpha = "
         f"{', '.join(f'{a:.4g}' for a in alphas)}")
    kw = dict(method=method, order=order, rtol=rtol, progress=False)

    def decay_row(gains, mu, theta, sys, h):
        rates = [certify_max_decay(sys, f * h, **kw) for f in fr]
        cert = None if any(r.alpha is None for r in rates) else min(r.alpha for r in rates)
        rng = np.linspace(h / 8, h, 8)
        return {"grid": h, "gains": gains, "mu": mu, "theta": theta, "certified": cert,
                "exact": min(r.exact for r in rates),
                "exact_range": min(exact_decay(sys, float(x)) for x in rng),
                "points": [f * h for f in fr],
                "certificates": [r.certificate for r in rates if r.certificate is not None]}

    decay_rows, designs = [], []
    for h in hs:
        d = design_delay_observer(system_of_mu, S, N, (0.0, h), mus=mus, thetas=thetas,
                                  objective="decay", points=[f * h for f in fr],
                                  method=method, order=order, rtol=rtol)
        designs.append(d)
        rates = d.decay
        decay_rows.append({
            "grid": h, "gains": "designed", "mu": d.mu, "theta": d.theta,
            "certified": d.certified_decay, "exact": min(r.exact for r in rates),
            "exact_range": min(exact_decay(d.system, float(x))
                               for x in np.linspace(h / 8, h, 8)),
            "points": [r.h for r in rates],
            "certificates": [r.certificate for r in rates if r.certificate is not None]})
        decay_rows.append(decay_row("thesis", thesis_mu, 0.0, thesis, h))
        dr, tr = decay_rows[-2], decay_rows[-1]
        prog(f"h = {h:.4g}: designed (mu {d.mu:g}, theta {d.theta:.3g}) certified "
             f"{_c(dr['certified'])} / exact {_c(dr['exact'])}; thesis certified "
             f"{_c(tr['certified'])} / exact {_c(tr['exact'])}")
    rate_rows = []
    h_top = 2.0 * max(hs)
    for a in alphas:
        best = max(designs, key=lambda d: exact_delay_at_rate(d.system, a, h_top))
        for gains, sys, mu, theta in (("designed", best.system, best.mu, best.theta),
                                      ("thesis", thesis, thesis_mu, 0.0)):
            r = certify_max_delay_at_rate(sys, a, h_max=h_top, **kw)
            rate_rows.append({"grid": a, "gains": gains, "mu": mu, "theta": theta,
                              "certified": r.h, "exact": r.exact_h,
                              "certificates": [r.certificate] if r.certificate else []})
        dr, tr = rate_rows[-2], rate_rows[-1]
        prog(f"alpha = {a:.4g}: designed (theta {best.theta:.3g}) certified h "
             f"{_c(dr['certified'])} / exact {_c(dr['exact'])}; thesis certified h "
             f"{_c(tr['certified'])} / exact {_c(tr['exact'])}")
    return TradeoffFront(decay_rows=tuple(decay_rows), rate_rows=tuple(rate_rows), name=name,
                         time_s=time.perf_counter() - t0,
                         info={"thesis_mu": thesis_mu, "thesis_exact_margin": margin,
                               "thesis_delay_free_decay": decay0, "points": list(fr),
                               "method": method, "order": order})


def tradeoff_from_file(path, **options) -> TradeoffFront:
    """:func:`tradeoff` for a ``delay-network`` problem file (observer ``plain``).

    The observer gains ``G_i`` and ``mu`` are the file's ``thesis_gains`` (else ``gains``);
    every link's delay is ``h`` times its ratio to the file's reference delay (constant).
    """
    from ..model.io import load_problem
    from .network import DelayNetwork
    from .network_file import PROBLEM, _observer_gains

    pf = load_problem(path)
    if getattr(pf, "kind", None) != PROBLEM:
        raise InputValueError(f"{path}: lmicoop tradeoff needs a {PROBLEM} problem file, "
                              f"got kind {getattr(pf, 'kind', '?')!r}")
    if pf.observer != "plain":
        raise InputValueError(f"{path}: the trade-off is for the observer (7.3) "
                              "(observer: plain)")
    G, mu, _how = _observer_gains(pf, pf.thesis_gains or pf.gains)
    corp = pf.problem

    def system_of_mu(m):
        return DelayNetwork(corp, G, m, pf.delays, variation="constant",
                            groups=pf.groups).observer_system()

    name = options.pop("name", None) or str(pf.raw.get("name", Path(path).stem))
    return tradeoff(system_of_mu, corp.S, corp.N,
                    thesis_mu=mu, name=name, **options)
