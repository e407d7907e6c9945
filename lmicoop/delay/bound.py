"""The result of a certified delay or gain bound (:class:`DelayBound`) and its certificate.

A certified point carries its evidence: the decision matrices and each LMI as an expression
tree over named matrices (system data ``A0, A1, ...`` and the decision matrices; delays enter
through ``scale`` factors holding exact number strings), so the kernel verifier rebuilds every
LMI from stored data (certificate kinds ``delay-max-h``, ``delay-max-gain``, ``delay-at-h``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from fractions import Fraction

import numpy as np

from .. import sdp
from ..claims import Claim, Constraint, number_str
from ..errors import CertificateError
from ..results import ResultProtocol
from .solve import CHECK_MODE, SAFETY, SOLVER_SETTINGS, _Point
from .systems import DelaySystem

__all__ = ["DelayBound"]


# ---------------------------------------------------------------------------
# result and certificate
# ---------------------------------------------------------------------------


def _short(x):
    return "None" if x is None else f"{x:.6g}"


@dataclass(frozen=True, eq=False)
class DelayBound(ResultProtocol):
    """Largest *verified* delay scale (or gain) of a Lyapunov–Krasovskii LMI.

    Attributes
    ----------
    parameter : str
        ``"h"`` (:func:`certify_max_delay`, :func:`certify_delay`) or ``"gain"``
        (:func:`certify_max_gain`).
    value : float or None
        The certified value: the largest point whose LMI solution passed the
        rigorous check (``None`` when no point was verified).
    h : float or None
        Delay scale of the certified point (the fixed ``h`` for a gain bound).
    gain : float or None
        Certified gain (gain bounds only); also :attr:`mu`.
    variation, rate, method, order
        What was certified (see :mod:`lmicoop.delay.systems`).
    delays : dict
        Delay values at the certified point (floats of the exact values in the trees).
    bracket : tuple
        Final search bracket ``(verified, not verified)``.
    steps : tuple of dict
        Every point tried: value, solver status, margin ``t`` reached, verdict, times.
    margin : float
        Margin of the check (``<= -margin`` / ``>= margin``, times ``h`` for the
        LMIs multiplied by ``h``).
    constraints : tuple of Constraint
        The LMIs at the certified point as expression trees.
    decision : dict
        Decision matrices at the certified point.
    data : dict
        System matrices referenced by the trees, and the 1x1 matrix ``h``.
    certificate : Certificate or None
        The verified certificate (``lmicoop verify`` re-checks it without a solver).
    statement, reference : str
    time_s : float
    system_name : str
    info : dict
        How the result was obtained: ``method_choice`` (what ``method="auto"`` chose and
        why, :func:`lmicoop.delay.cost.choose_spec`), ``window`` (the stability window
        searched), ``progress`` notes.
    """

    _SUMMARY = (("parameter", "parameter"), ("certified value", "value"), ("h", "h"),
                ("gain", "gain"), ("variation", "variation"), ("method", "method"))

    parameter: str
    value: float | None
    h: float | None
    gain: float | None
    variation: str
    rate: float | None
    method: str
    order: int | None
    delays: dict
    bracket: tuple
    steps: tuple
    margin: float
    constraints: tuple = ()
    decision: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict)
    statement: str = ""
    reference: str = ""
    time_s: float = 0.0
    system_name: str = ""
    certificate: object = None
    exact_delays: dict = field(default_factory=dict)
    #: how the result was obtained: e.g. ``method_choice`` (``method="auto"``), ``window``
    info: dict = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        """True when some point was verified."""
        return self.value is not None

    @property
    def mu(self) -> float | None:
        """The certified gain (alias of :attr:`gain`)."""
        return self.gain

    def matrices(self) -> dict:
        """Name -> ndarray of every matrix the constraint trees reference."""
        return {**{k: np.array(v) for k, v in self.data.items()},
                **{k: np.array(v) for k, v in self.decision.items()}}

    def claims(self) -> list[Claim]:
        """The certificate claims (empty when nothing was certified)."""
        if not self.certified:
            return []
        values = {k: v for k, v in self.exact_delays.items()}
        if self.gain is not None:
            values["gain"] = self.gain
        if self.h is not None:
            values["h"] = self.h
        values["margin"] = self.margin
        name = "delay_stability" if self.parameter == "h" else "delay_stability_gain"
        return [
            Claim(
                name=name,
                reference=self.reference,
                statement=self.statement,
                constraints=self.constraints,
                kind="lmi",
                values=values,
            )
        ]

    def to_dict(self) -> dict:
        """Plain data (numbers as exact strings), for certificates and reports."""
        return {
            "parameter": self.parameter,
            "value": None if self.value is None else number_str(self.value),
            "h": None if self.h is None else number_str(self.h),
            "gain": None if self.gain is None else number_str(self.gain),
            "variation": self.variation,
            "rate": None if self.rate is None else number_str(self.rate),
            "method": self.method,
            "order": self.order,
            "delays": {k: number_str(v) for k, v in self.exact_delays.items()},
            "bracket": [number_str(b) for b in self.bracket],
            "margin": number_str(self.margin),
            "statement": self.statement,
            "reference": self.reference,
            "system": self.system_name,
            "claims": [c.to_dict() for c in self.claims()],
            "matrices": {
                k: [[float(x).hex() for x in row] for row in np.atleast_2d(v)]
                for k, v in self.matrices().items()
            },
            "steps": [dict(s) for s in self.steps],
            "info": _jsonable(self.info),
        }

    def __repr__(self) -> str:
        what = f"order={self.order}, " if self.order is not None else ""
        rate = f", rate={self.rate:g}" if self.rate is not None else ""
        return (
            f"DelayBound({self.parameter}={_short(self.value)}, method={self.method!r}, "
            f"{what}variation={self.variation!r}{rate}, bracket=({_short(self.bracket[0])}, "
            f"{_short(self.bracket[1])}), steps={len(self.steps)}, time={self.time_s:.2f}s)"
        )


def _hex_rows(a) -> list:
    return [[float(x).hex() for x in row] for row in np.atleast_2d(np.asarray(a, dtype=float))]


def _system_dict(system: DelaySystem) -> dict:
    return {
        "name": system.name,
        "n": system.n,
        "K": system.K,
        "A0": _hex_rows(system.A0),
        "Ad": [_hex_rows(a) for a in system.Ad],
        "ratios": [float(r).hex() for r in system.ratios],
        "h_min": float(system.h_min).hex(),
        "equation": str(system.meta.get("equation", "")),
    }


def _jsonable(x):
    """Steps and settings as plain JSON (non-finite floats -> None)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, bool) or x is None or isinstance(x, str | int):
        return x
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return str(x)


#: certificate kinds by search
KINDS = {"h": "delay-max-h", "gain": "delay-max-gain", "point": "delay-at-h"}


def _build_certificate(bound: DelayBound, system: DelaySystem, point: _Point, kind: str,
                       search: dict):
    """The certificate of a certified bound, verified (``mode="auto"``) before it is returned."""
    from ..certificate import Certificate

    what = {"delay-max-h": "largest certified delay scale",
            "delay-max-gain": "largest certified gain",
            "delay-at-h": "certified delay scale"}[kind]
    val = bound.gain if bound.parameter == "gain" else bound.h
    order = f" N={bound.order}" if bound.method == "bessel-legendre" else ""
    title = (f"{bound.system_name}: {what} {val:.10g} ({bound.method}{order}, "
             f"{bound.variation} delays)")
    problem = {
        "system": _system_dict(system),
        "variation": bound.variation,
        "rate": None if bound.rate is None else float(bound.rate).hex(),
        "method": bound.method,
        "order": bound.order,
        "parameter": bound.parameter,
        "search": _jsonable(search),
        "bracket": [float(b).hex() for b in bound.bracket],
        "steps": _jsonable(list(bound.steps)),
        "info": _jsonable(bound.info),
        "note": ("constant-delay certificates speak of the stored h only; the LMIs are "
                 "multiplied by powers of h where they contain 1/h (named matrix 'h')"),
    }
    provenance = {
        "generator": "lmicoop.delay.lk",
        "solver_versions": sdp.solver_versions(),
        "solver_settings": _jsonable(SOLVER_SETTINGS),
        "solver_attempts_at_certified_point": _jsonable(point.attempts),
        "margin_t_at_certified_point": _jsonable(point.t),
        "check": {"mode": CHECK_MODE, "margin": float(bound.margin).hex(), "safety": SAFETY},
        "time_s": round(bound.time_s, 3),
    }
    cert = Certificate.build(kind=kind, title=title, matrices=bound.matrices(),
                             claims=bound.claims(), problem=problem, provenance=provenance)
    rep = cert.verify(mode="auto")
    if not rep.ok:
        raise CertificateError(
            f"the {kind} certificate of {bound.system_name!r} does not verify "
            f"({', '.join(rep.failed) or 'hash mismatch'}); please report this")
    return cert


def _make_bound(parameter, best, bis, log, spec, margin, t0, system, fixed_h=None,
                kind=None, search=None, info=None):
    point: _Point | None = bis.best_payload
    info = dict(info or {})
    if best is None or point is None:
        return DelayBound(
            parameter=parameter, value=None, h=fixed_h, gain=None, variation=spec["variation"],
            rate=spec["rate"], method=spec["method"], order=spec["order"], delays={},
            bracket=tuple(bis.bracket), steps=tuple(log), margin=margin,
            time_s=time.perf_counter() - t0, system_name=system.name, info=info,
        )
    prog = point.program
    cons = tuple(
        Constraint(lmi.name, lmi.tree(), lmi.sense, Fraction(margin) * prog.g**lmi.shift)
        for lmi in prog.lmis)
    bound = DelayBound(
        parameter=parameter,
        value=float(best),
        h=float(best) if parameter == "h" else fixed_h,
        gain=float(best) if parameter == "gain" else None,
        variation=spec["variation"],
        rate=spec["rate"],
        method=spec["method"],
        order=spec["order"],
        delays={k: float(v) for k, v in prog.delays.items()},
        exact_delays=dict(prog.delays),
        bracket=tuple(float(b) for b in bis.bracket),
        steps=tuple(log),
        margin=margin,
        constraints=cons,
        decision={k: np.array(v) for k, v in point.values.items()},
        data={k: np.array(v) for k, v in prog.data.items()},
        statement=prog.statement + (f" (gain {best:.10g})" if parameter == "gain" else ""),
        reference=prog.reference,
        time_s=time.perf_counter() - t0,
        system_name=system.name,
        info=info,
    )
    cert = _build_certificate(bound, system, point, kind or KINDS[parameter], search or {})
    return replace(bound, certificate=cert, time_s=time.perf_counter() - t0)
