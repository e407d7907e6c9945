"""Certified exponential decay rates of a delay system at constant delays (issue 14, item 1).

For ``x' = A0 x + sum_k A_k x(t - r_k h)`` the exact change of variables ``z = e^{alpha t} x``
gives

.. math::

    \\dot z(t) = (A_0 + \\alpha I) z(t) + \\sum_k e^{\\alpha r_k h} A_k\\, z(t - r_k h),

so "exponentially stable with rate ``alpha`` at delay ``h``" (every solution obeys
``|x(t)| <= c e^{-alpha t} max_{[-r h, 0]} |x|``) is the stability of the transformed system at
the same ``h``, which the room's Lyapunov-Krasovskii certificate proves (Bessel-Legendre
hierarchy, constant delays; Seuret & Gouaisbaut 2015). The factors ``e^{alpha r_k h}`` are
transcendental, so the certificate (kind ``delay-decay``) stores the *original* matrices
``A0, A1, ...`` and the 1x1 matrix ``alpha``, and its LMI trees build the transformed ones::

    A0 -> A0 + kron(alpha, I_n),     A_k -> kron(expm(r_k h * alpha), A_k)

(``expm`` of a 1x1 matrix: a rigorous enclosure of ``e^{alpha r_k h}``); ``lmicoop verify``
re-derives them from the stored data, exactly or in rigorous floating point, without a solver.

:func:`certify_decay` certifies one rate, :func:`certify_max_decay` the largest certified
rate by bisection (every accepted point verified), :func:`exact_decay` is the exact rate
``-max Re s`` of the rightmost characteristic root (:mod:`lmicoop.delay.spectrum`, floating
point, not a certificate), and :func:`certify_max_delay_at_rate` the largest ``h`` certified
with a required rate (the transformed system depends on ``h`` through ``e^{alpha r_k h}``, so
each ``h`` of that search is its own program).

**Time-varying delays** (``variation="rate"`` or ``"fast"``, ``tau_k(t) in [r_k h_min,
r_k h]``): the change of variables would give time-varying factors ``e^{alpha tau_k(t)}``, so
the certificate uses the exponentially weighted Jensen functional instead (every integral of
the time-varying LK functional of :mod:`lmicoop.delay.lk` weighted by ``e^{2 alpha (s - t)}``;
e.g. Fridman, *Introduction to Time-Delay Systems*, 2014, sec. 4.4): its LMIs prove ``dV/dt +
2 alpha V < 0``, hence ``|x(t)| <= c e^{-alpha t} ||phi||``. The weights ``e^{-2 alpha hm_k}``,
``e^{-2 alpha hM_k}`` are written over the stored ``alpha`` (``expm`` of a 1x1 matrix) and
enclosed by the verifier. The exact rate is not known for time-varying delays; ``exact`` is
then the smallest exact rate over constant delays of the range (an upper bound: a constant
delay is one of the admissible delay functions).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from .. import sdp
from ..claims import Claim, Constraint, number_str
from ..errors import InputValueError
from ..results import ResultProtocol
from ..validation import check_scalar
from ..verification import expr as E
from .systems import DelaySystem

__all__ = ["DecayRate", "DelayAtRate", "certify_decay", "certify_max_decay",
           "certify_max_delay_at_rate", "decay_system", "exact_decay", "exact_decay_over",
           "exact_delay_at_rate"]

#: certificate kind of a certified decay rate
KIND = "delay-decay"


def decay_system(system: DelaySystem, alpha: float, h: float) -> DelaySystem:
    """The transformed system of ``z = e^{alpha t} x`` at constant delays ``r_k h``.

    ``A0 + alpha I`` and ``e^{alpha r_k h} A_k`` (floating point: the solver's data; the
    certificate re-derives them rigorously). ``meta`` records ``alpha`` and ``h``.
    """
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    alpha = check_scalar(alpha, name="alpha")
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    meta = dict(system.meta)
    meta.update({"decay_transform": "z = exp(alpha t) x", "alpha": alpha, "h": h})
    Ad = [math.exp(alpha * r * h) * A for A, r in zip(system.Ad, system.ratios)]
    return DelaySystem(system.A0 + alpha * np.eye(system.n), Ad, ratios=system.ratios,
                       name=f"{system.name}, z = exp({alpha:.6g} t) x", meta=meta)


def exact_decay(system: DelaySystem, h: float) -> float:
    """Exact decay rate at constant delays ``r_k h``: ``-max Re s`` of the rightmost root.

    Floating point (:func:`lmicoop.delay.spectrum.spectral_abscissa`), not a certificate;
    negative when the system is unstable at ``h``.
    """
    from .spectrum import spectral_abscissa

    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    return -spectral_abscissa(system, h)


def exact_delay_at_rate(system: DelaySystem, alpha: float, h_max: float, *,
                        grid: int = 48, tol: float = 1e-4) -> float:
    """Largest ``h <= h_max`` with exact decay ``>= alpha`` at every delay in ``(0, h]``.

    The delay-free rate (``h -> 0``: ``-max Re eig(A0 + sum_k A_k)``) first, then a scan of
    :func:`exact_decay` on ``grid`` points and bisection on the first crossing (floating
    point, not a certificate: a dip between two grid points can be missed). Returns ``0.0``
    when the delay-free rate is below ``alpha`` and ``h_max`` when no point fails.
    """
    h_max = check_scalar(h_max, name="h_max", low=0.0, strict_low=True)
    if -float(np.max(np.linalg.eigvals(system.delay_free_matrix()).real)) < alpha:
        return 0.0
    hs = np.linspace(h_max / grid, h_max, grid)
    prev = 0.0
    for h in hs:
        if exact_decay(system, float(h)) < alpha:
            a, b = prev, float(h)
            while b - a > tol * h_max:
                m = 0.5 * (a + b)
                if m > 0 and exact_decay(system, m) >= alpha:
                    a = m
                else:
                    b = m
            return a
        prev = float(h)
    return h_max


# ---------------------------------------------------------------------------
# the certificate: trees over the original data and alpha
# ---------------------------------------------------------------------------


def _substitute(tree, n: int, shifts: dict):
    """``tree`` with ``A0 -> A0 + kron(alpha, I)`` and ``A_k -> kron(expm(s_k alpha), A_k)``."""
    def shifted(node):
        name = node["name"]
        if name == "A0":
            return E.add(E.mat("A0"), E.kron(E.mat("alpha"), E.eye(n)))
        if name in shifts:
            return E.kron(E.expm(E.mat("alpha"), shifts[name]), E.mat(name))
        return None
    return E.map_matrices(tree, shifted)


#: the tightening solve (Clarabel, one solve) runs up to this many rows of the largest LMI
TIGHTEN_MAX_ROWS = 80

#: largest number of derivative LMIs (coefficient vertices x delay vertices) of the
#: vertex functional for time-varying delays; beyond it the weighted Jensen functional is used
MAX_VERTEX_LMIS = 16


def _vertex_count(system: DelaySystem, method: str) -> int:
    K = sum(r > 0 for r in system.ratios)
    return 2**K * (2**K if method == "wirtinger" else 1)


def _vertex_program(system: DelaySystem, h: float, spec: dict, alpha: float):
    """The transformed system's time-varying LK program at its coefficient vertices.

    ``z = e^{alpha t} x`` solves ``z' = (A0 + alpha I) z + sum_k c_k(t) A_k z(t - tau_k(t))``
    with ``c_k(t) = e^{alpha tau_k(t)}`` in ``[e^{alpha r_k h_min}, e^{alpha r_k h}]``. The
    derivative LMI of :func:`lmicoop.delay.lk._build_varying` is affine in the system matrices
    but for the terms ``F0' R F0`` (``R > 0``), so it is matrix-convex in ``c``: holding at
    the ``2^K`` vertices of the box it holds for every ``c(t)`` in it. Every vertex's
    derivative LMIs (``lk_derivative_c<v>...``; the Wirtinger delay vertices inside) share
    the decision matrices; their trees build ``A0 + kron(alpha, I)`` and
    ``kron(expm(s alpha), A_k)`` (``s = r_k h_min`` or ``r_k h``) from the stored data.
    """
    import itertools
    from dataclasses import dataclass as _dc

    from .lk import _build_varying, _Lmi, _View

    @_dc
    class _Fixed(_Lmi):
        fixed: dict | None = None

        def tree(self):
            return self.fixed

    hq, hmq = Fraction(h), Fraction(system.h_min)
    active = [k for k, r in enumerate(system.ratios, start=1) if r > 0]
    lmis, base = [], None
    for v, corner in enumerate(itertools.product((0, 1), repeat=len(active))):
        ends = dict(zip(active, corner))
        shifts = {f"A{k}": Fraction(r) * (hq if ends.get(k) else hmq)
                  for k, r in enumerate(system.ratios, start=1) if k in ends}
        Ad = [math.exp(alpha * float(shifts[f"A{k}"])) * A if f"A{k}" in shifts else A
              for k, A in enumerate(system.Ad, start=1)]
        vsys = DelaySystem(system.A0 + alpha * np.eye(system.n), Ad, ratios=system.ratios,
                           h_min=system.h_min, name=system.name)
        prog = _build_varying(_View(vsys), h, spec["method"], spec["variation"], spec["rate"])
        if base is None:
            base = prog
        for lmi in prog.lmis:
            deriv = lmi.name.startswith("lk_derivative")
            if not deriv and v > 0:
                continue
            name = f"{lmi.name}_c{v}" if deriv and active else lmi.name
            lmis.append(_Fixed(name, lmi.size, lmi.sense, lmi.terms,
                               lmi.meaning + (f" at coefficient vertex {v}" if deriv else ""),
                               lmi.shift, _substitute(lmi.tree(), system.n, shifts)))
    base.lmis = lmis
    base.data = {**{f"A{k}": np.array(A, dtype=float)
                    for k, A in enumerate([system.A0, *system.Ad])},
                 "h": np.array([[float(h)]]), "alpha": np.array([[float(alpha)]])}
    base.statement += (f", for z = exp(alpha t) x with decay rate alpha = {alpha:.10g} (the "
                       "factors exp(alpha tau_k(t)) of the delayed terms at the vertices of "
                       "their ranges; the LMIs are convex in them)")
    base.parts = [(list(range(system.n)), base)]
    return base


def _statement(system: DelaySystem, alpha: float, h: float, base: str,
               variation: str = "constant", functional: str | None = None) -> str:
    if functional == "vertex":
        return (f"{system.name}: exponentially stable with decay rate alpha = {alpha:.10g} for "
                "every admissible time-varying delay of the range: |x(t)| <= c exp(-alpha t) "
                "max|x| on the initial interval. Proof: z = exp(alpha t) x solves z' = (A0 + "
                "alpha I) z + sum_k c_k(t) A_k z(t - tau_k(t)) with c_k(t) = exp(alpha "
                "tau_k(t)) in [exp(alpha r_k h_min), exp(alpha r_k h)]; the LK LMIs below hold "
                "at every vertex of that box (built from the stored A0, A_k and alpha, the "
                "factors enclosed rigorously) and are convex in c, so they prove the stability "
                f"of z for every c(t) and delay of the range: {base}")
    if variation != "constant":
        return (f"{system.name}: exponentially stable with decay rate alpha = {alpha:.10g} for "
                "every admissible time-varying delay of the range: |x(t)| <= c exp(-alpha t) "
                "max|x| on the initial interval. Proof: the exponentially weighted LK "
                "functional whose LMIs are below (built from the stored A0, A_k and alpha, the "
                f"weights exp(-2 alpha tau) enclosed rigorously) obeys dV/dt + 2 alpha V < 0: "
                f"{base}")
    return (f"{system.name}: exponentially stable with decay rate alpha = {alpha:.10g} at the "
            f"constant delays r_k h, h = {h:.10g}: |x(t)| <= c exp(-alpha t) max|x| on the "
            "initial interval. Proof: z = exp(alpha t) x solves z' = (A0 + alpha I) z + "
            "sum_k exp(alpha r_k h) A_k z(t - r_k h), and the LMIs below (built from the stored "
            "A0, A_k and alpha, the factors exp(alpha r_k h) enclosed rigorously) are the "
            f"Lyapunov-Krasovskii certificate of that system at h: {base}")


def _certificate(system: DelaySystem, alpha: float, h: float, point, margin: float, spec,
                 steps, search: dict):
    """The ``delay-decay`` certificate of one verified point (not yet verified itself)."""
    from ..certificate import Certificate
    from .bound import _jsonable, _system_dict
    from .solve import CHECK_MODE, SAFETY, SOLVER_SETTINGS

    prog = point.program
    a_exact = Fraction(alpha)
    hq = Fraction(h)
    variation = spec["variation"]
    if variation == "constant":
        shifts = {f"A{k}": Fraction(r) * hq for k, r in enumerate(system.ratios, start=1)}
        cons = tuple(Constraint(lmi.name, _substitute(lmi.tree(), system.n, shifts), lmi.sense,
                                Fraction(margin) * prog.g**lmi.shift) for lmi in prog.lmis)
    else:  # the weighted functional's trees read alpha already
        cons = tuple(Constraint(lmi.name, lmi.tree(), lmi.sense,
                                Fraction(margin) * prog.g**lmi.shift) for lmi in prog.lmis)
    data = {k: np.array(v) for k, v in prog.data.items()}
    for k, A in enumerate([system.A0, *system.Ad]):  # the original data, not the transformed
        data[f"A{k}"] = np.array(A, dtype=float)
    data["alpha"] = np.array([[float(a_exact)]])
    mats = {**data, **{k: np.array(v) for k, v in point.values.items()}}
    values = {**{k: v for k, v in prog.delays.items()}, "alpha": a_exact, "h": hq,
              "margin": margin}
    how = ("exponential transform z = exp(alpha t) x" if variation == "constant" else
           "exponential transform z = exp(alpha t) x, LMIs at the vertices of the factors "
           "exp(alpha tau_k(t))" if spec.get("functional") == "vertex" else
           "LK functional weighted by exp(2 alpha (s - t)) (Fridman 2014, sec. 4.4)")
    claim = Claim(name="delay_decay", reference=prog.reference + "; " + how,
                  statement=_statement(system, alpha, h, prog.statement, variation,
                                       spec.get("functional")),
                  constraints=cons, kind="lmi", values=values)
    order = f" N={spec['order']}" if spec["method"] == "bessel-legendre" else ""
    if variation == "constant":
        where = f"at constant delay scale h = {h:.10g}"
    else:
        where = (f"for {variation}-varying delays tau_k(t) in [r_k {system.h_min:.10g}, "
                 f"r_k {h:.10g}]")
    title = (f"{system.name}: certified decay rate {alpha:.10g} {where} "
             f"({spec['method']}{order})")
    problem = {"system": _system_dict(system), "variation": variation, "alpha": number_str(
        a_exact), "h": number_str(hq), "method": spec["method"], "order": spec["order"],
        "transform": ("z = exp(alpha t) x: A0 -> A0 + alpha I, A_k -> exp(alpha r_k h) A_k"
                      if variation == "constant" else "none (weighted functional)"),
        "search": _jsonable(search), "steps": _jsonable(list(steps))}
    if variation != "constant":
        problem.update({"rate": spec["rate"], "h_min": number_str(Fraction(system.h_min)),
                        "functional": spec.get("functional", "weighted")})
        if spec.get("functional") == "vertex":
            problem["transform"] = ("z = exp(alpha t) x: A0 -> A0 + alpha I, A_k -> "
                                    "exp(alpha s) A_k at s = r_k h_min and s = r_k h")
    provenance = {"generator": "lmicoop.delay.decay", "solver_versions": sdp.solver_versions(),
                  "solver_settings": _jsonable(SOLVER_SETTINGS),
                  "margin_t_at_certified_point": _jsonable(point.t),
                  "check": {"mode": CHECK_MODE, "margin": float(margin).hex(),
                            "safety": SAFETY}}
    return Certificate.build(kind=KIND, title=title, matrices=mats, claims=[claim],
                             problem=problem, provenance=provenance)


# ---------------------------------------------------------------------------
# the result
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DecayRate(ResultProtocol):
    """A certified decay rate at constant delays (common result protocol).

    Attributes
    ----------
    alpha : float or None
        Largest certified rate (``None``: no rate certified).
    exact : float
        Exact rate ``-max Re s`` at ``h`` (floating point; negative: unstable).
    h : float
        Delay scale (delays ``r_k h``).
    method, order : str, int
    bracket : tuple
        Final search bracket ``(verified, not verified)``.
    steps : tuple of dict
        Every rate tried: solver status, margin ``t``, verdict, times.
    certificate : Certificate or None
        Kind ``delay-decay``, verified (``mode="auto"``) before it is returned.
    """

    _SUMMARY = (("h", "h"), ("certified decay rate", "alpha"), ("exact decay rate", "exact"),
                ("method", "method"))

    alpha: float | None
    exact: float
    h: float
    method: str
    order: int | None
    bracket: tuple
    steps: tuple
    margin: float
    system_name: str = ""
    certificate: object = None
    time_s: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        return self.alpha is not None

    @property
    def ratio(self) -> float | None:
        """Certified over exact rate (``None`` when either is missing or not positive)."""
        if self.alpha is None or not self.exact > 0:
            return None
        return self.alpha / self.exact


# ---------------------------------------------------------------------------
# one rate, and the searches
# ---------------------------------------------------------------------------


def _spec_of(method: str | None, order, variation="constant", rate=None):
    from .lk import _spec
    from .systems import check_variation

    variation, rate = check_variation(variation, rate)
    if variation != "constant":
        if method not in (None, "auto", "jensen", "wirtinger"):
            raise InputValueError(f"time-varying delays: method must be 'auto', 'jensen' or "
                                  f"'wirtinger' for a decay certificate, got {method!r}")
        return {**_spec(variation, rate, "jensen" if method in (None, "auto") else method,
                        None), "requested": method or "auto"}
    method = "bessel-legendre" if method is None else method
    if method not in ("jensen", "wirtinger", "bessel-legendre"):
        raise InputValueError(f"method must be 'jensen', 'wirtinger' or 'bessel-legendre' for "
                              f"a decay certificate, got {method!r}")
    return _spec("constant", None, method, order if method == "bessel-legendre" else None)


def exact_decay_over(system: DelaySystem, h: float, points: int = 5) -> float:
    """Smallest exact decay rate over constant delays ``r_k s``, ``s`` on ``points`` points of
    ``[h_min, h]`` (``h_min = system.h_min``; floating point). For time-varying delays in that
    range it bounds the rate from above (a constant delay is admissible)."""
    lo = max(system.h_min, 0.0)
    ss = np.linspace(lo, h, points) if h > lo else np.array([h])
    out = math.inf
    for s_ in ss:
        if s_ > 0:
            out = min(out, exact_decay(system, float(s_)))
        else:
            out = min(out, -float(np.max(np.linalg.eigvals(system.delay_free_matrix()).real)))
    return out


def _tester(system: DelaySystem, spec: dict, margin: float, log: list, prog=None):
    """``test(alpha, h) -> (verdict, (point, certificate))``: solve, then verify the
    ``delay-decay`` certificate of the point solver-free (fast, then exact mode)."""
    from ..errors import LmicoopError
    from .solve import _test_point

    def test(alpha: float, h: float, label: str, x: float):
        verdict, point = _test_point(lambda: _program_at(system, alpha, h, spec), margin, log,
                                     x, label)
        cert = None
        if verdict is True:
            try:
                cert = _certificate(system, alpha, h, point, margin, spec, (), {})
                ok = cert.verify(mode="fast").ok or cert.verify(mode="exact").ok
            except LmicoopError as exc:  # e.g. an enclosure that does not fit a double
                log[-1]["certificate_error"] = str(exc)
                ok = False
            if not ok:
                verdict, cert = None, None
                log[-1]["verdict"] = None
                log[-1]["note"] = "the decay certificate did not verify"
        if prog is not None:
            t = log[-1].get("t")
            prog(f"{label} = {x:.6g}: {'verified' if verdict else 'not verified'} "
                 f"(t = {'-' if t is None else f'{t:.3g}'}, {log[-1]['time_s']:.1f} s)")
        return verdict, (point, cert)
    return test


def _tightened(system, alpha, h, spec, margin, cert, log, search):
    """The tightened point when its envelope's ``kappa`` is smaller than that of ``cert`` (the
    search point's certificate), else None; ``search["tightened"]`` says which and why."""
    from ..errors import LmicoopError
    from .corp_envelope import decay_envelope

    t0 = time.perf_counter()
    try:
        env0 = decay_envelope(cert)
        point, why = _tightened_point(system, alpha, h, spec, margin, env0)
        if point is not None:
            new = _certificate(system, alpha, h, point, margin, spec, log, search)
            k0, k1 = env0.kappa, decay_envelope(new).kappa
            if k1 < k0 and new.verify(mode="fast").ok:
                search["tightened"] = {"kappa_search_point": k0, "kappa": k1,
                                       "time_s": time.perf_counter() - t0}
                return point
            why = f"kappa {k1:.4g} not below {k0:.4g}"
    except LmicoopError as exc:
        why = str(exc)[:200]
    search["tightened"] = {"kept": "search point", "why": why,
                           "time_s": time.perf_counter() - t0}
    return None


def _check_range(system: DelaySystem, h: float, spec: dict) -> dict:
    """The spec completed with the time-varying functional: ``"vertex"`` (``z = e^{alpha t}
    x``, Wirtinger by default, when the vertex LMIs are at most :data:`MAX_VERTEX_LMIS`) or
    ``"weighted"`` (Jensen)."""
    if spec["variation"] == "constant":
        return spec
    if not h > system.h_min:
        raise InputValueError(f"time-varying delays tau_k(t) in [r_k h_min, r_k h] need h > "
                              f"h_min = {system.h_min:g}, got h = {h:g}")
    req = spec.pop("requested", "auto")
    if req == "auto":
        # Wirtinger at the vertices when they are few (K <= 2 delays), else the single
        # weighted Jensen LMI (the Jensen vertex form is no tighter and 2^K times larger)
        method = "wirtinger" if _vertex_count(system, "wirtinger") <= MAX_VERTEX_LMIS \
            else "jensen"
        functional = "vertex" if method == "wirtinger" else "weighted"
    elif req == "wirtinger":
        if _vertex_count(system, "wirtinger") > MAX_VERTEX_LMIS:
            raise InputValueError(
                f"time-varying decay with Wirtinger needs {_vertex_count(system, 'wirtinger')} "
                f"vertex LMIs (4^K, K = {sum(r > 0 for r in system.ratios)} delays; at most "
                f"{MAX_VERTEX_LMIS}); use method='jensen' (the weighted functional)")
        method, functional = "wirtinger", "vertex"
    else:
        method, functional = "jensen", "weighted"
    return {**spec, "method": method, "functional": functional}


def _program_at(system: DelaySystem, alpha: float, h: float, spec: dict):
    """The LK program the search solves at ``(alpha, h)`` (module docstring)."""
    from .lk import _program_for

    if spec["variation"] == "constant":
        return _program_for(decay_system(system, alpha, h), h, spec)
    if spec.get("functional") == "vertex":
        return _vertex_program(system, h, spec, float(alpha))
    return _program_for(system, h, {**spec, "alpha": float(alpha)})


def _tightened_point(system: DelaySystem, alpha: float, h: float, spec: dict, margin: float,
                     env0):
    """A better-conditioned point at the same ``(alpha, h)``: the envelope's ``kappa``.

    The search's point maximises the LMI margin, which drives the functional to the edge and
    makes ``kappa = sqrt(a / c)`` large. Here the LMIs are imposed with a fixed small margin,
    the positivity matrix (``lk_positivity`` / ``P_pos``) is normalised to ``>= I`` (so
    ``c >= 1``) and the weighted sum of the ``lambda_max`` bounds that ``a`` (and ``b
    alpha^2``) is made of is minimised (the search's LMIs, :class:`~lmicoop.delay.solve.
    _PartSolver`, under another objective; Clarabel, small programs only). ``env0`` is the
    search point's envelope (its weights). The point counts only if the rigorous check
    passes; returns ``(point, None)`` or ``(None, why)``.
    """
    import cvxpy as cp

    from .. import sdp
    from .solve import _check_point, _PartSolver, _Point

    prog = _program_at(system, alpha, h, spec)
    rows = max(lmi.size for lmi in prog.lmis)
    if rows > TIGHTEN_MAX_ROWS or len(prog.parts or [0]) > 1:
        return None, (f"largest LMI {rows} rows > {TIGHTEN_MAX_ROWS} (or decoupled parts): no "
                      "tightening solve")
    names = [lmi.name for lmi in prog.lmis]
    if env0.positivity not in names:
        return None, "no positivity LMI"
    ps = _PartSolver(prog, parametrized=False)
    X = ps.X
    # the LMIs with the margin t fixed (not maximised), c >= 1 instead of the trace bound
    pos = ps.exprs[names.index(env0.positivity)]
    cons = ps.cons[:len(prog.lmis)] + [ps.t == 10.0 * margin,
                                       pos >> np.eye(pos.shape[0])]
    # c kappa^2 = sum_X w_X beta_X (DecayEnvelope.weights)
    obj = 0
    for name, w in env0.weights.items():
        if name not in X or not w > 0:
            continue
        g = cp.Variable(nonneg=True)
        cons.append(X[name] << g * np.eye(X[name].shape[0]))
        obj = obj + w * g
    # Clarabel alone (cvxpy's CVXOPT interface was slower on ch. 7's 4 x 60-row program); an
    # "inaccurate" stop goes to the rigorous check, not to SCS (on the tests' toy SCS took
    # 25 s for a point that failed the check, where Clarabel's passes in 0.1 s)
    res = sdp.solve(cp.Minimize(obj), cons, variables=X, solvers=("CLARABEL",))
    if res.status not in ("optimal", "inaccurate") or not res.values:
        return None, f"tightening solve: {res.status}"
    values = {k: np.asarray(v, dtype=float) for k, v in res.values.items()}
    ok, slack = _check_point(prog, values, margin)
    if not ok:
        return None, "the tightened point did not pass the check"
    return _Point(prog, values, None, slack, res.status), None


def _finish(system, alpha: float, h: float, payload, log, spec, margin, search):
    """The certificate of the best point (with the search's steps), verified in auto mode."""
    from ..errors import CertificateError

    cert = None
    if payload is not None:
        point, _ = payload
        cert = _certificate(system, alpha, h, point, margin, spec, log, search)
        if search.get("tighten"):  # the certificate records the outcome either way
            better = _tightened(system, alpha, h, spec, margin, cert, log, search)
            cert = _certificate(system, alpha, h, better or point, margin, spec, log, search)
        rep = cert.verify(mode="auto")
        if not rep.ok:
            raise CertificateError(f"the {KIND} certificate of {system.name!r} does not verify "
                                   f"({', '.join(rep.failed) or 'hash mismatch'}); please "
                                   "report this")
    return cert


def certify_decay(system: DelaySystem, alpha: float, h: float, *,
                  method: str | None = None, order: int | None = 2,
                  margin: float | None = None, variation="constant",
                  rate: float | None = None) -> DecayRate:
    """Certify the decay rate ``alpha`` at delays up to scale ``h`` (one point).

    Constant delays ``r_k h`` (default; Bessel-Legendre of ``order``) or, with
    ``variation="rate"`` / ``"fast"``, every delay function ``tau_k(t) in [r_k h_min, r_k h]``
    (exponentially weighted Jensen functional; module docstring). Returns a
    :class:`DecayRate` with ``alpha`` set when the LK program is feasible and its
    ``delay-decay`` certificate verifies, else ``alpha=None``.
    """
    from .solve import _margin_for

    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    alpha = check_scalar(alpha, name="alpha", low=0.0, strict_low=True)
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    spec = _check_range(system, h, _spec_of(method, order, variation, rate))
    m = _margin_for(decay_system(system, alpha, h), margin)
    t0 = time.perf_counter()
    log: list = []
    ok, payload = _tester(system, spec, m, log)(alpha, h, "alpha", alpha)
    cert = _finish(system, alpha, h, payload if ok else None, log, spec, m,
                   {"alpha": alpha, "h": h})
    exact = exact_decay(system, h) if spec["variation"] == "constant" else \
        exact_decay_over(system, h)
    return DecayRate(alpha=alpha if ok else None, exact=exact, h=h,
                     method=spec["method"], order=spec["order"], bracket=(alpha, alpha),
                     steps=tuple(log), margin=m,
                     system_name=system.name, certificate=cert,
                     time_s=time.perf_counter() - t0)


def certify_max_decay(system: DelaySystem, h: float, *, method: str | None = None,
                      order: int | None = 2, rtol: float = 1e-2, max_steps: int = 20,
                      alpha_max: float | None = None, margin: float | None = None,
                      progress=None, variation="constant",
                      rate: float | None = None, tighten: bool = False) -> DecayRate:
    """Largest certified decay rate at delays of scale ``h`` (bisection on ``alpha``).

    The search runs over ``(0, alpha_max)``, ``alpha_max`` the exact rate
    (:func:`exact_decay`, never tried: no strict LMI holds at the exact limit; time-varying
    delays: :func:`exact_decay_over`, the smallest exact rate over constant delays of the
    range); every accepted rate is an LK program solved and its ``delay-decay`` certificate
    verified without the solver, so the result is the largest verified rate, never
    interpolated.

    Parameters
    ----------
    system : DelaySystem
        For time-varying delays, ``system.h_min`` is the lower end of the range.
    h : float
        Delay scale (constant delays ``r_k h``; time-varying ``tau_k(t) in [r_k h_min,
        r_k h]``).
    method : {"bessel-legendre", "wirtinger", "jensen"}, optional
        Default Bessel-Legendre (constant delays); time-varying delays: Jensen (the
        exponentially weighted functional, module docstring), the only choice.
    order : int, default 2
        Bessel-Legendre order.
    variation : {"constant", "rate", "fast"}, default "constant"
    rate : float, optional
        Rate bound ``tau_k' <= rate < 1`` (``variation="rate"``).
    tighten : bool, default False
        Re-solve at the certified rate for a better-conditioned functional (smaller envelope
        constant ``kappa``, :func:`lmicoop.delay.corp_envelope.decay_envelope`); the new point
        is kept only when it passes the rigorous check and its ``kappa`` is smaller
        (``certificate.problem["search"]["tightened"]`` reports both).
    rtol : float, default 1e-2
        Relative width of the final bracket.
    alpha_max : float, optional
        Upper end (default: the exact rate).
    progress : bool or Progress, optional

    Returns
    -------
    DecayRate
        ``alpha=None`` when no rate was certified (e.g. unstable at ``h``).

    Examples
    --------
    >>> sys = DelaySystem([[-2, 0], [0, -0.9]], [[[-1, 0], [-1, -1]]])
    >>> r = certify_max_decay(sys, 1.0, progress=False)
    >>> r.alpha <= r.exact
    True
    """
    from .progress import Progress
    from .search import _search
    from .solve import _margin_for

    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    h = check_scalar(h, name="h", low=0.0, strict_low=True)
    rtol = check_scalar(rtol, name="rtol", low=0.0, strict_low=True, high=0.5)
    spec = _check_range(system, h, _spec_of(method, order, variation, rate))
    t0 = time.perf_counter()
    exact = exact_decay(system, h) if spec["variation"] == "constant" else \
        exact_decay_over(system, h)
    top = exact if alpha_max is None else check_scalar(alpha_max, name="alpha_max", low=0.0,
                                                       strict_low=True)
    log: list = []
    prog = Progress(f"certify_max_decay({system.name}, h={h:.4g})", progress)
    if not top > 0:
        prog(f"exact decay rate {exact:.4g} <= 0 at h = {h:.4g}: nothing to certify")
        return DecayRate(alpha=None, exact=exact, h=h, method=spec["method"],
                         order=spec["order"], bracket=(0.0, 0.0), steps=(), margin=0.0,
                         system_name=system.name, time_s=time.perf_counter() - t0,
                         info={"note": "unstable (or not decaying) at this delay"})
    m = _margin_for(decay_system(system, top, h), margin)
    test = _tester(system, spec, m, log, prog)
    bis = _search(lambda a: test(a, h, "alpha", a), 1e-3 * top, top, rtol=rtol,
                  max_steps=max_steps, test_hi=alpha_max is not None)
    search = {"h": h, "alpha_lo": 1e-3 * top, "alpha_max": top, "alpha_max_is_exact":
              alpha_max is None, "rtol": rtol, "variation": spec["variation"],
              "tighten": bool(tighten)}
    cert = _finish(system, bis.best, h, bis.best_payload if bis.best is not None else None,
                   log, spec, m, search)
    prog(f"certified decay rate {bis.best} (exact {exact:.6g}, {len(log)} points)")
    return DecayRate(alpha=bis.best, exact=exact, h=h, method=spec["method"],
                     order=spec["order"], bracket=tuple(bis.bracket), steps=tuple(log),
                     margin=m, system_name=system.name, certificate=cert,
                     time_s=time.perf_counter() - t0)


@dataclass(frozen=True, eq=False)
class DelayAtRate(ResultProtocol):
    """The largest certified delay scale ``h`` with a required decay rate ``alpha``.

    Attributes
    ----------
    h : float or None
        Largest certified ``h`` (the certificate speaks of that constant delay).
    exact_h : float
        Largest ``h`` with exact decay ``>= alpha`` on all of ``(0, h]`` (floating point).
    alpha : float
    certificate : Certificate or None
        Kind ``delay-decay`` at ``(alpha, h)``.
    """

    _SUMMARY = (("decay rate", "alpha"), ("certified h", "h"), ("exact h", "exact_h"))

    alpha: float
    h: float | None
    exact_h: float
    bracket: tuple
    steps: tuple
    certificate: object = None
    time_s: float = 0.0
    info: dict = field(default_factory=dict)


def certify_max_delay_at_rate(system: DelaySystem, alpha: float, *, h_max: float,
                              method: str = "bessel-legendre", order: int | None = 2,
                              rtol: float = 1e-2, max_steps: int = 20,
                              margin: float | None = None, progress=None) -> DelayAtRate:
    """Largest ``h`` certified with decay rate ``alpha`` (bisection on ``h``).

    ``h_max`` bounds the search (and the exact scan of :func:`exact_delay_at_rate`); the
    search runs below the exact value when it is positive. Each ``h`` is its own program
    (the transformed delayed matrices are ``e^{alpha r_k h} A_k``). The certificate is a
    constant-delay one at the returned ``h`` (as :func:`certify_max_delay`'s).
    """
    from .progress import Progress
    from .search import _search
    from .solve import _margin_for

    alpha = check_scalar(alpha, name="alpha", low=0.0, strict_low=True)
    h_max = check_scalar(h_max, name="h_max", low=0.0, strict_low=True)
    spec = _spec_of(method, order)
    t0 = time.perf_counter()
    exact_h = exact_delay_at_rate(system, alpha, h_max)
    prog = Progress(f"certify_max_delay_at_rate({system.name}, alpha={alpha:.4g})", progress)
    if not exact_h > 0:
        prog(f"the exact decay is below {alpha:.4g} at the smallest delays: nothing to certify")
        return DelayAtRate(alpha=alpha, h=None, exact_h=exact_h, bracket=(0.0, 0.0), steps=(),
                           time_s=time.perf_counter() - t0)
    log: list = []
    m = _margin_for(decay_system(system, alpha, exact_h), margin)
    test = _tester(system, spec, m, log, prog)
    bis = _search(lambda h: test(alpha, h, "h", h), 1e-3 * exact_h, exact_h, rtol=rtol,
                  max_steps=max_steps, test_hi=exact_h >= h_max)
    search = {"alpha": alpha, "h_lo": 1e-3 * exact_h, "h_max": exact_h, "rtol": rtol}
    cert = _finish(system, alpha, bis.best, bis.best_payload if bis.best is not None else None,
                   log, spec, m, search)
    prog(f"certified h = {bis.best} at rate {alpha:.4g} (exact {exact_h:.6g})")
    return DelayAtRate(alpha=alpha, h=bis.best, exact_h=exact_h, bracket=tuple(bis.bracket),
                       steps=tuple(log), certificate=cert, time_s=time.perf_counter() - t0)
