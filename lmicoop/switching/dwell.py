"""Exact certificates for dwell-time classes of switching signals (ch. 4-5).

Mode-dependent clock-dependent Lyapunov functions ``X_i(theta)`` of the time ``theta`` since
the last switch (Geromel & Colaneri 2006 in the clock form of Allerhand & Shaked 2011 /
Briat 2014): piecewise linear on ``[0, tau_d]`` then constant, decreasing in every mode, and
``X_j(0) <= X_i(tau_d)`` at every allowed switch ``i -> j``
(:func:`dwell_time_certificate`).  With a maximum dwell (ranged class) the clock runs on
``[0, tau_max]`` and modes need not be Hurwitz. :func:`minimum_dwell_time` and
:func:`maximum_dwell_time` bisect on the dwell time with a certificate at every accepted
point.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from scipy.linalg import expm

from .. import sdp
from ..claims import Claim, Constraint, number_str
from ..errors import AssumptionError, CertificateError, InputValueError
from ..results import ResultProtocol
from ..validation import check_scalar
from ..verification import expr as E
from .periodic import _step_tree
from .systems import SwitchedSystem, _certify, _lam_max, _lam_min, _one, _tok
from .topology import DwellTimeClass

__all__ = [
    "DwellTimeCertificate", "DwellBisection", "dwell_time_certificate", "minimum_dwell_time",
    "maximum_dwell_time",
]


# ---------------------------------------------------------------------------
# dwell-time certificates
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class DwellTimeCertificate(ResultProtocol):
    """Certificate that every signal of ``dwell_class`` is exponentially stable.

    ``rate``, ``kappa``: ``|x(t)| <= kappa e^{-rate t} |x(0)|`` for every signal in the class.
    """

    _SUMMARY = (("decay rate", "rate"), ("kappa", "kappa"), ("clock grid steps", "steps"))

    certificate: object
    verification: object
    dwell_class: DwellTimeClass
    rate: float
    kappa: float
    steps: int


def _require_hurwitz(system, modes):
    for k in modes:
        ev = np.linalg.eigvals(system.floats[k])
        a = float(np.max(ev.real))
        if not a < 0:
            lam = ev[np.argmax(ev.real)]
            raise AssumptionError(
                f"mode {k!r} of {system.description} is not Hurwitz (eigenvalue "
                f"{lam.real:+.4g}{lam.imag:+.4g}j): a dwell-time class without a maximum dwell "
                f"allows staying in mode {k!r} forever, so no dwell time can be certified; use "
                "a periodic signal or a ranged class (max_dwell) with restricted transitions"
            )


def _dwell_grid(dc: DwellTimeClass, K: int):
    """Clock grid: list of (theta_g, part) and the step list [(g, g+1, part)]."""
    if dc.max_dwell is None:
        return K + 1, [(s, s + 1, 0) for s in range(K)], [K]
    if dc.max_dwell == dc.min_dwell:
        return K + 1, [(s, s + 1, 0) for s in range(K)], [K]
    ng = 2 * K + 1
    steps = [(s, s + 1, 0) for s in range(K)] + [(K + s, K + s + 1, 1) for s in range(K)]
    return ng, steps, list(range(K, 2 * K + 1))


def _dwell_attempt(system, dc, alpha, K, eps=1e-4):
    modes = list(dc.modes)
    n = system.n
    ng, steps, jump_pts = _dwell_grid(dc, K)
    tmin = dc.min_dwell
    tmax = dc.max_dwell
    hs = [tmin / K, 0.0 if tmax is None or tmax == tmin else (tmax - tmin) / K]
    X = {k: [cp.Variable((n, n), symmetric=True) for _ in range(ng)] for k in modes}
    bnd = cp.Variable()
    I = np.eye(n)
    cons = []
    for k in modes:
        A = system.floats[k]
        for a, b, part in steps:
            h = hs[part]
            for at in (a, b):
                F = h * (A.T @ X[k][at] + X[k][at] @ A + 2 * alpha * X[k][at]) + X[k][b] - X[k][a]
                cons.append(sdp.sym(F) << -eps * h * I)
        if tmax is None:
            Xe = X[k][ng - 1]
            cons.append(sdp.sym(A.T @ Xe + Xe @ A + 2 * alpha * Xe) << -eps * I)
        for Xg in X[k]:
            cons += [Xg >> I, Xg << bnd * I]
        for j in dc.successors(k):
            for g in jump_pts:
                cons.append(sdp.sym(X[k][g] - X[j][0]) >> eps * I)
    variables = {f"X_{_tok(k)}_{g}": X[k][g] for k in modes for g in range(ng)}
    res = sdp.solve(cp.Minimize(bnd), cons, variables=variables)
    if not res.ok:
        return None, res
    Xv = {k: [(res.values[f"X_{_tok(k)}_{g}"] + res.values[f"X_{_tok(k)}_{g}"].T) / 2
              for g in range(ng)] for k in modes}
    return Xv, res


def _dwell_claim(system, dc, alpha, K, Xv, mats):
    modes = list(dc.modes)
    n = system.n
    ng, steps, jump_pts = _dwell_grid(dc, K)
    mats["tau_min"] = _one(dc.min_dwell)
    ranged = dc.max_dwell is not None and dc.max_dwell > dc.min_dwell
    if ranged:
        mats["tau_max"] = _one(dc.max_dwell)
    mats["alpha"] = _one(alpha)
    h_trees = [E.scale(f"1/{K}", E.mat("tau_min")),
               E.scale(f"1/{K}", E.sub(E.mat("tau_max"), E.mat("tau_min"))) if ranged else None]
    hs = [dc.min_dwell / K, (dc.max_dwell - dc.min_dwell) / K if ranged else 0.0]
    cons = [Constraint("tau_min_pos", E.mat("tau_min"), ">", number_str(dc.min_dwell / 2))]
    if ranged:
        cons.append(Constraint("range_pos", E.sub(E.mat("tau_max"), E.mat("tau_min")), ">",
                               number_str((dc.max_dwell - dc.min_dwell) / 2)))
    if alpha > 0:
        cons.append(Constraint("alpha_pos", E.mat("alpha"), ">", number_str(alpha / 2)))
    names = {k: [f"X_{_tok(k)}_{g}" for g in range(ng)] for k in modes}
    lo, hi = np.inf, -np.inf
    for k in modes:
        A = system.floats[k]
        for g, nm in enumerate(names[k]):
            mats[nm] = Xv[k][g]
            ev = np.linalg.eigvalsh(Xv[k][g])
            lo, hi = min(lo, ev[0]), max(hi, ev[-1])
        for a, b, part in steps:
            h = hs[part]
            for end, at in (("a", a), ("b", b)):
                F = h * (A.T @ Xv[k][at] + Xv[k][at] @ A + 2 * alpha * Xv[k][at]) \
                    + Xv[k][b] - Xv[k][a]
                lm = _lam_max(F)
                if lm >= 0:
                    return None
                cons.append(Constraint(
                    f"decrease_{_tok(k)}_{a}_{end}",
                    _step_tree(names[k][a], names[k][b], system.trees[k], h_trees[part],
                               "alpha", 1, names[k][at]), "<", number_str(-0.5 * lm)))
        if dc.max_dwell is None:
            Xe = Xv[k][ng - 1]
            lm = _lam_max(A.T @ Xe + Xe @ A + 2 * alpha * Xe)
            if lm >= 0:
                return None
            tree = E.add(E.sym(E.matmul(E.mat(names[k][-1]), system.trees[k])),
                         E.kron(E.scale(2, E.mat("alpha")), E.mat(names[k][-1])))
            cons.append(Constraint(f"tail_{_tok(k)}", tree, "<", number_str(-0.5 * lm)))
        for j in dc.successors(k):
            for g in jump_pts:
                lm = _lam_min(Xv[k][g] - Xv[j][0])
                if lm <= 0:
                    return None
                cons.append(Constraint(f"jump_{_tok(k)}_{g}_to_{_tok(j)}",
                                       E.sub(E.mat(names[k][g]), E.mat(names[j][0])), ">",
                                       number_str(0.5 * lm)))
    gamma, beta = lo * (1 - 1e-4), hi * (1 + 1e-4)
    kappa = math.sqrt(beta / gamma) * (1 + 1e-9)
    mats.update({"gamma": _one(gamma), "beta": _one(beta), "kappa": _one(kappa)})
    for k in modes:
        for g, nm in enumerate(names[k]):
            ev = np.linalg.eigvalsh(Xv[k][g])
            cons.append(Constraint(f"lower_{_tok(k)}_{g}",
                                   E.sub(E.mat(nm), E.kron(E.mat("gamma"), E.eye(n))), ">",
                                   number_str(0.5 * (ev[0] - gamma))))
            cons.append(Constraint(f"upper_{_tok(k)}_{g}",
                                   E.sub(E.mat(nm), E.kron(E.mat("beta"), E.eye(n))), "<",
                                   number_str(0.5 * (beta - ev[-1]))))
    cons.append(Constraint("kappa", E.sub(E.matmul(E.mat("kappa"), E.mat("kappa"),
                                                   E.mat("gamma")), E.mat("beta")), ">=", "0"))
    rng = ("dwell >= tau_min" if dc.max_dwell is None else
           "dwell in [tau_min, tau_max]")
    statement = (
        f"every switching signal among modes {[str(k) for k in modes]} with {rng} and "
        f"switches only along {[(str(a), str(b)) for a, b in dc.transitions]} is exponentially "
        "stable with decay rate alpha: V = x^T X_sigma(theta) x, theta the time since the last "
        f"switch, X_i piecewise linear in theta ({K} steps per clock interval"
        + ("" if ranged else ", constant after tau_min") + "), decreasing at rate 2 alpha in "
        "every mode (affine-in-theta step LMIs at both ends"
        + ("" if ranged else ", and the tail LMI sym(X A) + 2 alpha X < 0")
        + "), X_j(0) < X_i(theta) at every allowed switch after an admissible dwell, "
        "gamma I < X < beta I, kappa^2 gamma >= beta: |x(t)| <= kappa exp(-alpha t) |x(0)|"
    )
    return Claim(name="dwell_time_stable",
                 reference="Geromel & Colaneri (2006) / Allerhand & Shaked (2011), clock form",
                 statement=statement, kind="dwell-time",
                 values={"decay_rate": alpha, "kappa": kappa}, constraints=tuple(cons)), kappa


def dwell_time_certificate(
    system: SwitchedSystem,
    dwell_class: DwellTimeClass,
    *,
    alpha: float = 0.0,
    steps: Sequence[int] = (2, 4, 8),
    verify_mode: str = "exact",
    method: str = "auto",
) -> DwellTimeCertificate:
    """Certify every signal of ``dwell_class`` (exactly verifiable certificate).

    ``method="expm"`` (minimum-dwell classes; the default there): Geromel & Colaneri (2006),
    ``X_i > 0``, ``sym(X_i A_i) + 2 alpha X_i < 0`` and
    ``expm(tau A_i)^T X_j expm(tau A_i) - c X_i < 0`` for every allowed switch ``i -> j``
    with ``c <= exp(-2 alpha tau)`` (the verifier encloses ``expm`` rigorously).
    ``method="clock"`` (the default for ranged classes): clock-dependent piecewise-linear
    ``X_i(theta)`` (only the basic expression ops; may need fine grids).

    Raises
    ------
    AssumptionError
        A minimum-dwell class (no ``max_dwell``) with a mode that is not Hurwitz.
    CertificateError
        The LMIs are infeasible for this class or the certificate does not verify.
    """
    if not isinstance(dwell_class, DwellTimeClass):
        raise InputValueError("dwell_time_certificate needs a DwellTimeClass")
    if method not in ("auto", "expm", "clock"):
        raise InputValueError(f"method must be 'auto', 'expm' or 'clock', got {method!r}")
    system.require(dwell_class.modes)
    alpha = check_scalar(alpha, name="alpha", low=0.0)
    if dwell_class.max_dwell is None:
        _require_hurwitz(system, dwell_class.modes)
    if method == "auto":
        method = "expm" if dwell_class.max_dwell is None else "clock"
    if method == "expm":
        if dwell_class.max_dwell is not None:
            raise InputValueError("method 'expm' certifies minimum-dwell classes (max_dwell None)")
        return _gc_certificate(system, dwell_class, alpha, verify_mode)
    last = "no attempt"
    for K in steps:
        Xv, res = _dwell_attempt(system, dwell_class, alpha, K)
        if Xv is None:
            last = f"{K} steps: solver status {res.status}"
            continue
        mats = dict(system.matrices)
        out = _dwell_claim(system, dwell_class, alpha, K, Xv, mats)
        if out is None:
            last = f"{K} steps: the solver's X misses an LMI in floating point"
            continue
        claim, kappa = out
        problem = {"system": system.kind, "description": system.description,
                   "modes": [str(k) for k in dwell_class.modes],
                   "min_dwell": number_str(dwell_class.min_dwell),
                   "max_dwell": None if dwell_class.max_dwell is None
                   else number_str(dwell_class.max_dwell),
                   "transitions": [[str(a), str(b)] for a, b in dwell_class.transitions],
                   "steps": K}
        cert, ver = _certify("switching-dwell-time", f"{system.description}: {dwell_class}",
                             mats, [claim, *system.extra_claims], problem, verify_mode)
        if ver.ok:
            return DwellTimeCertificate(cert, ver, dwell_class, alpha, kappa, K)
        last = f"{K} steps: verification failed ({', '.join(ver.failed)})"
    raise CertificateError(f"{system.description}: the {dwell_class} cannot be certified "
                           f"({last})")


def _gc_certificate(system, dc: DwellTimeClass, alpha: float, verify_mode: str,
                    eps: float = 1e-6) -> DwellTimeCertificate:
    """Geromel-Colaneri minimum dwell-time certificate with the ``expm`` op."""
    modes = list(dc.modes)
    n = system.n
    tau = dc.min_dwell
    c = math.exp(-2 * alpha * tau) * (1 - 1e-9) if alpha > 0 else 1.0
    Ex = {k: expm(system.floats[k] * tau) for k in modes}
    X = {k: cp.Variable((n, n), symmetric=True) for k in modes}
    bnd = cp.Variable()
    I = np.eye(n)
    cons = []
    for k in modes:
        A = system.floats[k]
        cons += [X[k] >> I, X[k] << bnd * I,
                 sdp.sym(A.T @ X[k] + X[k] @ A + 2 * alpha * X[k]) << -eps * I]
        for j in dc.successors(k):
            cons.append(sdp.sym(Ex[k].T @ X[j] @ Ex[k] - c * X[k]) << -eps * I)
    res = sdp.solve(cp.Minimize(bnd), cons, variables={f"X_{_tok(k)}": X[k] for k in modes})
    if not res.ok:
        raise CertificateError(f"{system.description}: the {dc} cannot be certified (Geromel-"
                               f"Colaneri LMIs: solver status {res.status})")
    Xv = {k: (res.values[f"X_{_tok(k)}"] + res.values[f"X_{_tok(k)}"].T) / 2 for k in modes}
    mats = dict(system.matrices)
    mats.update({"tau_d": _one(tau), "alpha": _one(alpha), "c_jump": _one(c)})
    cons_c = [Constraint("tau_d_pos", E.mat("tau_d"), ">", number_str(tau / 2))]
    if alpha > 0:
        cons_c.append(Constraint("alpha_pos", E.mat("alpha"), ">", number_str(alpha / 2)))
        # c <= exp(-2 alpha tau_d): a 1x1 expm enclosure
        ex = E.expm(E.kron(E.scale(-2, E.mat("alpha")), E.mat("tau_d")), 1)
        gap = math.exp(-2 * alpha * tau) - c
        cons_c.append(Constraint("c_jump_rate", E.sub(ex, E.mat("c_jump")), ">",
                                 number_str(gap / 2)))
    lo, hi = np.inf, -np.inf
    for k in modes:
        nm = f"X_{_tok(k)}"
        mats[nm] = Xv[k]
        ev = np.linalg.eigvalsh(Xv[k])
        lo, hi = min(lo, ev[0]), max(hi, ev[-1])
        A = system.floats[k]
        F = A.T @ Xv[k] + Xv[k] @ A + 2 * alpha * Xv[k]
        lm = _lam_max(F)
        if lm >= 0:
            raise CertificateError(f"{system.description}: the solver's X misses an LMI")
        cons_c.append(Constraint(f"flow_{_tok(k)}", E.add(
            E.sym(E.matmul(E.mat(nm), system.trees[k])),
            E.kron(E.scale(2, E.mat("alpha")), E.mat(nm))), "<", number_str(-0.5 * lm)))
        et = E.expm(E.kron(E.mat("tau_d"), system.trees[k]), 1)
        for j in dc.successors(k):
            F = Ex[k].T @ Xv[j] @ Ex[k] - c * Xv[k]
            lm = _lam_max(F)
            if lm >= 0:
                raise CertificateError(f"{system.description}: the solver's X misses an LMI")
            cons_c.append(Constraint(
                f"jump_{_tok(k)}_to_{_tok(j)}",
                E.sub(E.matmul(E.T(et), E.mat(f"X_{_tok(j)}"), et),
                      E.kron(E.mat("c_jump"), E.mat(nm))), "<", number_str(-0.5 * lm)))
    gamma, beta = lo * (1 - 1e-4), hi * (1 + 1e-4)
    kappa = math.sqrt(beta / gamma) * (1 + 1e-9)
    mats.update({"gamma": _one(gamma), "beta": _one(beta), "kappa": _one(kappa)})
    for k in modes:
        nm = f"X_{_tok(k)}"
        ev = np.linalg.eigvalsh(Xv[k])
        cons_c.append(Constraint(f"lower_{_tok(k)}", E.sub(E.mat(nm), E.kron(E.mat("gamma"),
                                                                           E.eye(n))), ">",
                                 number_str(0.5 * (ev[0] - gamma))))
        cons_c.append(Constraint(f"upper_{_tok(k)}", E.sub(E.mat(nm), E.kron(E.mat("beta"),
                                                                           E.eye(n))), "<",
                                 number_str(0.5 * (beta - ev[-1]))))
    cons_c.append(Constraint("kappa", E.sub(E.matmul(E.mat("kappa"), E.mat("kappa"),
                                                     E.mat("gamma")), E.mat("beta")), ">=", "0"))
    claim = Claim(
        name="dwell_time_stable", reference="Geromel & Colaneri (2006), Theorem 1",
        kind="dwell-time", values={"decay_rate": alpha, "kappa": kappa, "dwell_time": tau},
        statement=(f"every switching signal among modes {[str(k) for k in modes]} with dwell "
                   f">= tau_d and switches along {[(str(a), str(b)) for a, b in dc.transitions]} "
                   "is exponentially stable: V = x^T X_sigma x with sym(X_i A_i) + 2 alpha X_i "
                   "< 0 in every mode and expm(tau_d A_i)^T X_j expm(tau_d A_i) < c X_i, "
                   "c <= exp(-2 alpha tau_d), at every allowed switch i -> j (expm enclosed "
                   "rigorously); gamma I < X_i < beta I, kappa^2 gamma >= beta: "
                   "|x(t)| <= kappa exp(-alpha t) |x(0)|"),
        constraints=tuple(cons_c))
    problem = {"system": system.kind, "description": system.description,
               "modes": [str(k) for k in modes], "min_dwell": number_str(tau),
               "max_dwell": None,
               "transitions": [[str(a), str(b)] for a, b in dc.transitions], "method": "expm"}
    cert, ver = _certify("switching-dwell-time", f"{system.description}: {dc}", mats,
                         [claim, *system.extra_claims], problem, verify_mode)
    if not ver.ok:
        raise CertificateError(f"{system.description}: the {dc} certificate does not verify "
                               f"({', '.join(ver.failed)})")
    return DwellTimeCertificate(cert, ver, dc, alpha, kappa, 0)


@dataclass(frozen=True, eq=False)
class DwellBisection:
    """Result of :func:`minimum_dwell_time` / :func:`maximum_dwell_time`: both sides (issue 15).

    Attributes
    ----------
    value : float
        The certified dwell bound (also ``.certified``).
    certificate : DwellTimeCertificate
        The certified side: every signal of the class is stable (kind
        ``switching-dwell-time``; ``.certificate.certificate`` is the
        :class:`~lmicoop.certificate.Certificate`).
    bracket, steps
        The bisection's last bracket and its trials.
    bound : {"min", "max"}
        Minimum dwell (class "dwell >= value": ``refuted <= true <= certified``) or maximum
        dwell (ranged class ``[min_dwell, value]``: ``certified <= true <= refuted``).
    refuted : float or None
        The dwell bound of an admissible periodic signal proved unstable: ``min`` of its
        durations (minimum dwell) or ``max`` (maximum dwell).
    refutation : PeriodicCertificate or None
        Its monodromy certificate (kind ``switching-monodromy-unstable``).
    unstable_signal : PeriodicSignal or None
    beyond : DwellTimeCertificate or None
        Maximum dwell only: a certificate of the minimum-dwell class "dwell >= min_dwell",
        which contains every ranged class, so no maximum dwell is destabilizing (proved).
    note : str
    attempts : tuple of dict
        The refutation search (dwell bounds tried, candidates certified or not).
    """

    value: float
    certificate: DwellTimeCertificate
    bracket: tuple
    steps: list
    bound: str = "min"
    refuted: float | None = None
    refutation: object | None = None
    unstable_signal: object | None = None
    beyond: DwellTimeCertificate | None = None
    note: str = ""
    attempts: tuple = ()
    system_name: str = ""

    @property
    def certified(self) -> float:
        return self.value

    @property
    def gap(self) -> float | None:
        """``|refuted - certified| / min(certified, refuted)`` (None without a refuted side)."""
        from ..results import two_sided_gap

        return two_sided_gap(self.value, self.refuted)

    @property
    def certificates(self) -> tuple:
        return tuple(c for c in (self.certificate.certificate,
                                 None if self.refutation is None
                                 else self.refutation.certificate,
                                 None if self.beyond is None else self.beyond.certificate)
                     if c is not None)

    def verify(self, mode: str = "auto"):
        """Re-check every certificate of both sides (no solver): a ``BracketReport``."""
        from ..results import BracketReport

        return BracketReport(
            self.certificate.certificate.verify(mode=mode),
            None if self.refutation is None else self.refutation.certificate.verify(mode=mode),
            None if self.beyond is None else self.beyond.certificate.verify(mode=mode))

    def summary(self) -> str:
        """``refuted <= true <= certified`` (minimum dwell) or ``certified <= true <=
        refuted`` (maximum dwell), with the gap and the certificates."""
        from ..results import two_sided_lines
        from .bracket import signal_text

        what = "minimum dwell" if self.bound == "min" else "maximum dwell"
        up = None if self.refutation is None else signal_text(self.unstable_signal,
                                                              self.refutation)
        dc = self.certificate.dwell_class
        lines = two_sided_lines(f"DwellBisection ({self.system_name}: {dc})", what,
                                self.value, self.refuted,
                                self.certificate.certificate.kind, up, self.note,
                                below=self.bound == "min")
        if self.beyond is not None:
            lines.append(f"  beyond                every dwell >= "
                         f"{self.beyond.dwell_class.min_dwell:g} certified stable "
                         f"[{self.beyond.certificate.kind}]: no maximum dwell destabilizes")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        from ..results import plain

        return {"result": "DwellBisection", "bound": self.bound, "certified": self.value,
                "refuted": self.refuted, "gap": self.gap, "note": self.note,
                "unstable_signal": None if self.unstable_signal is None else {
                    "sequence": [str(k) for k in self.unstable_signal.sequence],
                    "durations": plain(list(self.unstable_signal.durations))},
                "certificates": [{"kind": c.kind, "sha256": c.to_dict()["sha256"]}
                                 for c in self.certificates]}


def _final(cert):
    final = cert.certificate.verify(mode="exact")
    if not final.ok:  # pragma: no cover - fast and exact agree on these margins
        raise CertificateError("the bisection's best dwell-time certificate fails in exact mode")
    return DwellTimeCertificate(cert.certificate, final, cert.dwell_class, cert.rate,
                                cert.kappa, cert.steps)


def minimum_dwell_time(system: SwitchedSystem, modes: Sequence, *, transitions=None,
                       lo: float = 1e-3, hi: float = 10.0, alpha: float = 0.0,
                       steps: Sequence[int] = (4,), rtol: float = 2e-2,
                       verify_mode: str = "fast", method: str = "expm",
                       refute: bool = True, max_cycle: int = 2) -> DwellBisection:
    """Smallest certified dwell time ``tau_d`` in ``[lo, hi]`` (bisection, solver-free checks),
    and (``refute=True``) an admissible periodic signal proved unstable just below it.

    Each trial is a certificate verified in ``verify_mode`` (unknown counts as not verified);
    the returned certificate is re-verified in exact mode.  The refuted side
    (:func:`~lmicoop.switching.bracket.refute_min_dwell`) is a periodic signal over a cycle
    of at most ``max_cycle`` modes with every dwell ``>= refuted``, whose monodromy matrix has
    a Floquet multiplier of modulus ``> 1`` (kind ``switching-monodromy-unstable``, verified
    exactly): ``refuted <= true minimum dwell <= certified``.

    Raises
    ------
    AssumptionError
        A mode is not Hurwitz (no dwell time can work).
    CertificateError
        Not certified even with dwell ``hi``.
    """
    from ..sdp import bisect

    system.require(modes)
    _require_hurwitz(system, modes)

    def test(x):
        dc = DwellTimeClass(tuple(modes), -x, None, transitions)
        try:
            c = dwell_time_certificate(system, dc, alpha=alpha, steps=steps,
                                       verify_mode=verify_mode, method=method)
        except CertificateError:
            return False, None
        return True, c

    b = bisect(test, -hi, -lo, rtol=rtol, max_steps=30)
    if b.best is None:
        raise CertificateError(f"{system.description}: switching among {list(modes)} cannot be "
                               f"certified even with dwell time {hi:g}")
    cert = _final(b.best_payload)
    value = -b.best
    out = DwellBisection(value, cert, (-b.bracket[1], -b.bracket[0]), b.steps, "min",
                         system_name=system.description)
    if not refute:
        return out
    from .bracket import refute_min_dwell

    pc, sig, tried = refute_min_dwell(system, modes, value, transitions=transitions,
                                      max_cycle=max_cycle)
    note = "" if pc is not None else (
        f"no periodic signal over cycles of <= {max_cycle} modes with every dwell below "
        f"{value:.6g} was found unstable (floating-point search down to {value / 2:.6g})")
    return dataclasses.replace(out, refuted=None if sig is None else min(sig.durations),
                               refutation=pc, unstable_signal=sig, note=note,
                               attempts=tuple(tried))


def maximum_dwell_time(system: SwitchedSystem, modes: Sequence, min_dwell: float, *,
                       transitions=None, hi: float = 10.0, alpha: float = 0.0,
                       steps: Sequence[int] = (4,), rtol: float = 2e-2,
                       verify_mode: str = "fast", refute: bool = True,
                       max_cycle: int = 2, refute_hi: float | None = None) -> DwellBisection:
    """Largest ``max_dwell`` certified for a ranged class ``[min_dwell, max_dwell]`` (bisection),
    and (``refute=True``) the other side: an admissible periodic signal with dwells in
    ``[min_dwell, refuted]`` proved unstable (:func:`~lmicoop.switching.bracket.refute_max_dwell`,
    searched up to ``refute_hi``, default ``3 certified``), so ``certified <= true <= refuted``.
    When none is found and every mode is Hurwitz, the class "dwell >= min_dwell" is certified
    if it can be (``.beyond``): then no maximum dwell destabilizes, proved."""
    from ..sdp import bisect

    system.require(modes)
    min_dwell = check_scalar(min_dwell, name="min_dwell", low=0.0, strict_low=True)

    def test(x):
        dc = DwellTimeClass(tuple(modes), min_dwell, x, transitions)
        try:
            c = dwell_time_certificate(system, dc, alpha=alpha, steps=steps,
                                       verify_mode=verify_mode)
        except CertificateError:
            return False, None
        return True, c

    b = bisect(test, min_dwell, hi, rtol=rtol, max_steps=30)
    if b.best is None:
        raise CertificateError(f"{system.description}: the ranged class over {list(modes)} cannot "
                               f"be certified even with max_dwell = min_dwell = {min_dwell:g}")
    cert = _final(b.best_payload)
    out = DwellBisection(b.best, cert, b.bracket, b.steps, "max",
                         system_name=system.description)
    if not refute:
        return out
    from .bracket import refute_max_dwell

    top = 3.0 * b.best if refute_hi is None else float(refute_hi)
    pc, sig, tried = refute_max_dwell(system, modes, min_dwell, b.best,
                                      transitions=transitions, hi=max(top, b.best),
                                      max_cycle=max_cycle)
    if pc is not None:
        return dataclasses.replace(out, refuted=max(sig.durations), refutation=pc,
                                   unstable_signal=sig, attempts=tuple(tried))
    beyond, note = None, (f"no periodic signal over cycles of <= {max_cycle} modes with dwells "
                          f"in [{min_dwell:g}, {top:.6g}] was found unstable (floating-point "
                          "search)")
    if all(float(np.max(np.linalg.eigvals(system.floats[k]).real)) < 0 for k in modes):
        try:
            beyond = _final(dwell_time_certificate(
                system, DwellTimeClass(tuple(modes), min_dwell, None, transitions),
                alpha=alpha, verify_mode="exact", method="expm"))
            note = (f"no instability at any maximum dwell: every signal with dwell >= "
                    f"{min_dwell:g} is certified stable")
        except CertificateError as exc:
            note += f"; the class dwell >= {min_dwell:g} could not be certified ({exc})"
    return dataclasses.replace(out, beyond=beyond, note=note, attempts=tuple(tried))
