"""The observer error's envelope from a ``delay-decay`` certificate, and its simulation check.

A ``delay-decay`` certificate (:mod:`lmicoop.delay.decay`) proves, for the transformed system
``z = e^{alpha t} x`` of ``x' = A0 x + sum_k A_k x(t - r_k h)``, that the Bessel-Legendre
Lyapunov-Krasovskii functional of order ``N`` (Seuret & Gouaisbaut 2015, Theorem 1, segment-wise
over the ``J`` distinct delays ``0 < tau_(1) < ... < tau_(J)``, ``delta_j = tau_(j) -
tau_(j-1)``)

.. math::

    V(z_t) = x_N^T P x_N + \\sum_j \\int_{t-\\tau_{(j)}}^{t-\\tau_{(j-1)}} z^T S_j z
    + \\sum_j \\delta_j \\int_{-\\tau_{(j)}}^{-\\tau_{(j-1)}}\\int_{t+\\theta}^{t}
    \\dot z^T R_j \\dot z,

``x_N = [z(t); hat Omega_{j,k}]`` (the normalised Legendre moments of ``z`` on each segment,
``k < N``), does not increase (``lk_derivative < 0``) and is bounded below by ``x_N^T M x_N``
with ``M`` the matrix of the ``lk_positivity`` constraint (``M > 0``; Bessel's inequality for
the ``S_j`` terms, ``R_j > 0`` for the double integrals). Hence, for ``t >= 0``,

* ``V(z_t) >= lambda_min(M) |x_N|^2 >= c |z(t)|^2`` with ``c = lambda_min(M)``;
* ``V(z_0) <= a ||z_0||^2 + b ||z_0'||^2``, with ``|L_k| <= 1`` on a segment so every moment
  is at most ``sup |z_0|``:
  ``a = (1 + J N) lambda_max(P) + sum_j delta_j lambda_max(S_j)`` and
  ``b = sum_j delta_j^2 tau_(j) lambda_max(R_j)`` (outer length ``delta_j``, inner at most
  ``tau_(j)``);
* ``z_0(theta) = e^{alpha theta} phi(theta)`` on ``[-h, 0]``: ``||z_0|| <= ||phi||``,
  ``||z_0'|| <= alpha ||phi|| + ||phi'||`` (sup norms).

So ``|x(t)| <= e^{-alpha t} sqrt((a ||phi||^2 + b (alpha ||phi|| + ||phi'||)^2) / c)``; for a
constant initial history (``phi' = 0``) ``|x(t)| <= kappa e^{-alpha t} ||phi||`` with
``kappa = sqrt((a + b alpha^2) / c)``. :func:`decay_envelope` computes ``a``, ``b``, ``c`` from
the certificate's stored matrices (floating-point eigenvalues moved 1 % outwards);
:func:`envelope_claims` writes the bounds ``M > c I``, ``P < beta_P I``, ... as a claim that
``lmicoop verify`` decides without a solver, so ``kappa`` is certified given the argument
above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputValueError
from ..results import ResultProtocol
from ..verification.expr import map_matrices
from ..verification.numbers import parse_number

__all__ = ["DecayEnvelope", "EnvelopeCheck", "check_envelope", "decay_envelope", "envelope_claims"]


@dataclass(frozen=True)
class DecayEnvelope(ResultProtocol):
    """``|x(t)| <= kappa e^{-alpha t} ||phi||`` for constant initial histories (see module).

    Attributes
    ----------
    alpha, h : float
        The certificate's decay rate and delay scale.
    kappa : float
        Envelope constant for constant histories, ``sqrt((a + b alpha^2) / c)``.
    a, b, c : float
        ``V(z_0) <= a ||z_0||^2 + b ||z_0'||^2`` and ``V >= c |z|^2``.
    order, segments : int
        Bessel-Legendre order ``N`` and number ``J`` of distinct delays.
    variation : str
        ``"constant"`` (transformed functional: ``b`` multiplies ``(alpha ||phi|| +
        ||phi'||)^2``) or ``"rate"`` / ``"fast"`` (weighted functional on ``x`` itself:
        ``b`` multiplies ``||phi'||^2``, so ``kappa = sqrt(a / c)``).
    """

    _SUMMARY = (("decay rate alpha", "alpha"), ("delay scale h", "h"), ("kappa", "kappa"),
                ("lambda_min(M)", "c"))

    alpha: float
    h: float
    kappa: float
    a: float
    b: float
    c: float
    order: int
    segments: int
    certificate: object = None
    #: the ``lambda_max`` bounds of ``P``, ``S_j``, ``R_j`` used in ``a`` and ``b``
    betas: dict = field(default_factory=dict)
    variation: str = "constant"
    h_min: float = 0.0
    #: the functional is on ``z = e^{alpha t} x`` (``b`` multiplies ``(alpha ||phi|| +
    #: ||phi'||)^2``); False: weighted functional on ``x`` (``b`` multiplies ``||phi'||^2``)
    transform: bool = True
    #: the constraint whose matrix bounds ``V`` from below (``c`` is its smallest eigenvalue)
    positivity: str = "lk_positivity"
    #: ``c kappa^2 = sum_X weights[X] betas[X]`` (the coefficient of each bound in kappa)
    weights: dict = field(default_factory=dict)

    def bound(self, t, phi_norm: float, dphi_norm: float = 0.0):
        """The envelope at times ``t`` for ``||phi|| = phi_norm``, ``||phi'|| = dphi_norm``."""
        d = self.alpha * phi_norm + dphi_norm if self.transform else dphi_norm
        k = math.sqrt((self.a * phi_norm**2 + self.b * d**2) / self.c)
        return k * np.exp(-self.alpha * np.asarray(t, dtype=float))


def _lam(M: np.ndarray, largest: bool) -> float:
    """A bound on the extreme eigenvalue, 1 % beyond it (room for the verifier's check)."""
    ev = np.linalg.eigvalsh((M + M.T) / 2)
    top = abs(float(ev[-1]))
    slack = M.shape[0] * np.finfo(float).eps * top
    return float(ev[-1]) * 1.01 + slack if largest else float(ev[0]) * 0.99 - slack


def decay_envelope(cert) -> DecayEnvelope:
    """The envelope constant of a (Bessel-Legendre) ``delay-decay`` certificate.

    ``c`` is 0.99 ``lambda_min(M)``, every ``lambda_max`` bound 1.01 times the eigenvalue (plus
    ``n eps``), so the inequalities ``M > c I``, ``P < beta_P I``, ``S_j < beta_Sj I``,
    ``R_j < beta_Rj I`` hold with room; :func:`envelope_claims` writes them as claims.

    Raises
    ------
    InputValueError
        Not a ``delay-decay`` certificate, or its positivity matrix is not positive.
    """
    if getattr(cert, "kind", None) != "delay-decay":
        raise InputValueError("decay_envelope needs a delay-decay certificate, got "
                              f"{getattr(cert, 'kind', type(cert).__name__)!r}")
    if cert.problem.get("variation", "constant") != "constant":
        return _varying_envelope(cert)
    order = int(cert.problem.get("order") or 0)
    vals, _pos, c, alpha, h, ratios = _read(cert, ("lk_positivity",))
    taus = sorted({r * h for r in ratios if r > 0})
    J = len(taus)
    lo = [0.0] + taus[:-1]
    betas = {"P": _lam(vals["P"], largest=True)}
    weights = {"P": float(1 + J * order)}
    a = (1 + J * order) * betas["P"]
    b = 0.0
    for j in range(1, J + 1):
        d = taus[j - 1] - lo[j - 1]
        betas[f"S{j}"] = max(_lam(vals[f"S{j}"], largest=True), 0.0)
        betas[f"R{j}"] = max(_lam(vals[f"R{j}"], largest=True), 0.0)
        a += d * betas[f"S{j}"]
        b += d * d * taus[j - 1] * betas[f"R{j}"]
        weights[f"S{j}"] = d
        weights[f"R{j}"] = d * d * taus[j - 1] * alpha**2
    kappa = math.sqrt((a + b * alpha**2) / c)
    return DecayEnvelope(alpha=alpha, h=h, kappa=kappa, a=a, b=b, c=c, order=order,
                         segments=J, certificate=cert, betas=betas, weights=weights)


def _read(cert, positivity: tuple) -> tuple:
    """``(matrices, positivity constraint name, c, alpha, h, ratios)`` of a ``delay-decay``
    certificate: ``c`` bounds the smallest eigenvalue of the first of ``positivity`` that the
    claim has (:func:`_lam`)."""
    from .lk import evaluate_expr

    claim = cert.claim("delay_decay")
    pos = next((k for name in positivity for k in claim.constraints if k.name == name), None)
    if pos is None:
        raise InputValueError("the delay-decay certificate has no positivity constraint "
                              f"({' or '.join(positivity)})")
    vals = {name: cert.matrix(name) for name in cert.matrices}
    c = _lam(evaluate_expr(pos.expr, vals), largest=False)
    if not c > 0:
        raise InputValueError("the certificate's positivity matrix is not positive definite")
    ratios = [float.fromhex(r) if isinstance(r, str) else float(r)
              for r in cert.problem["system"].get("ratios", ())]
    return (vals, pos.name, c, float(cert.matrix("alpha")[0, 0]),
            float(cert.matrix("h")[0, 0]), ratios)


def _varying_envelope(cert) -> DecayEnvelope:
    """The envelope of a time-varying ``delay-decay`` certificate (weighted Jensen functional,
    :func:`lmicoop.delay.lk._build_varying` with ``alpha``).

    ``V = x'Px + sum_k [int_{t-tau_k}^{t-hm_k} e^{2 alpha (s-t)} x'Q1_k x + int_{t-hM_k}^{t-hm_k}
    (.) x'Q2_k x + int_{t-hm_k}^t (.) x'U_k x + hm_k int_{-hm_k}^0 int_{t+theta}^t (.) x''R1_k x'
    + (hM_k - hm_k) int_{-hM_k}^{-hm_k} int_{t+theta}^t (.) x''R2_k x']`` with the weights at
    most 1: ``V(x_0) <= a ||phi||^2 + b ||phi'||^2``, ``a = beta_P + sum_k [(hM_k - hm_k)
    (beta_Q1_k + beta_Q2_k) + hm_k beta_U_k]``, ``b = sum_k [hm_k^3 beta_R1_k + (hM_k - hm_k)^2
    hM_k beta_R2_k]``; ``V >= x'Px >= c |x|^2``; ``dV/dt + 2 alpha V < 0``.
    """
    transform = cert.problem.get("functional", "weighted") == "vertex"
    # Wirtinger (vertex): lk_positivity over the augmented state; Jensen: P itself
    vals, pos_name, c, alpha, h, ratios = _read(cert, ("lk_positivity", "P_pos"))
    hmin = cert.problem.get("h_min", cert.problem["system"].get("h_min", 0.0))
    h_min = float(parse_number(hmin)) if isinstance(hmin, str) else float(hmin)
    n = int(np.asarray(cert.matrix("A0")).shape[0])
    betas = {"P": max(_lam(vals["P"], largest=True), 0.0)}
    # Wirtinger: P is over x~ = [x; means of x over the pieces], |x~|^2 <= (rows / n) sup|x|^2
    weights = {"P": float(vals["P"].shape[0] // n)}
    bw = alpha**2 if transform else 0.0
    a, b = betas["P"] * weights["P"], 0.0

    def beta(name, wa, wb=0.0):
        betas[name] = max(_lam(vals[name], largest=True), 0.0)
        weights[name] = wa + wb * bw
        return betas[name]

    for k, r in enumerate(ratios, start=1):
        if r <= 0:
            continue
        hm, hM = r * h_min, r * h
        # rounding of the products is covered by the 1 % room of the betas
        a += (hM - hm) * beta(f"Q2_{k}", hM - hm)
        if f"Q1_{k}" in vals:
            a += (hM - hm) * beta(f"Q1_{k}", hM - hm)
        if f"U_{k}" in vals:
            a += hm * beta(f"U_{k}", hm)
        if f"R1_{k}" in vals:
            b += hm**3 * beta(f"R1_{k}", 0.0, hm**3)
        b += (hM - hm) ** 2 * hM * beta(f"R2_{k}", 0.0, (hM - hm) ** 2 * hM)
    kappa = math.sqrt((a + b * bw) / c)
    return DecayEnvelope(alpha=alpha, h=h, kappa=kappa, a=a, b=b, c=c, order=0,
                         segments=sum(r > 0 for r in ratios), certificate=cert, betas=betas,
                         variation=str(cert.problem["variation"]), h_min=h_min,
                         transform=transform, positivity=pos_name, weights=weights)


def _renamed(tree, prefix: str):
    """``tree`` with every stored matrix ``name`` read as ``prefix + name``."""
    return map_matrices(tree, lambda node: {**node, "name": prefix + node["name"]})


def prefixed(cert, prefix: str) -> tuple[list, dict]:
    """A certificate's claims and encoded matrices with ``prefix`` on every matrix and claim
    name (trees read stored matrices only through ``mat`` nodes, so the claims are the same)."""
    from ..claims import Claim, Constraint

    claims = [Claim(name=prefix + cl.name, reference=cl.reference, statement=cl.statement,
                    kind=cl.kind, values=dict(cl.values), informative=cl.informative,
                    constraints=tuple(Constraint(k.name, _renamed(k.expr, prefix), k.sense,
                                                 k.margin) for k in cl.constraints))
              for cl in cert.claims]
    return claims, {prefix + name: enc for name, enc in cert.matrices.items()}


def envelope_claims(env: DecayEnvelope, prefix: str) -> tuple[list, dict]:
    """The point certificate's claims (matrices and claim names prefixed) and the claim
    ``<prefix>envelope``: ``M > c I``, ``beta I - P > 0``, ``beta I - S_j > 0``,
    ``beta I - R_j > 0``, from which ``kappa = sqrt((a + b alpha^2) / c)`` follows
    (module docstring). Returns ``(claims, encoded matrices)``."""
    from fractions import Fraction

    from ..claims import Claim, Constraint, number_str
    from ..corp.evidence import margin_gt
    from ..verification import expr as E
    from .lk import evaluate_expr

    cert = env.certificate
    claims, mats = prefixed(cert, prefix)
    vals = {name: cert.matrix(name) for name in cert.matrices}
    pos = next(c for c in cert.claim("delay_decay").constraints if c.name == env.positivity)
    M = evaluate_expr(pos.expr, vals)
    n = M.shape[0]
    cons = [Constraint("positivity_lower", E.sub(_renamed(pos.expr, prefix),
                                                 E.scale(Fraction(env.c), E.eye(n))), ">",
                       number_str(margin_gt(M - env.c * np.eye(n))))]
    for name, beta in env.betas.items():
        X = vals[name]
        cons.append(Constraint(f"{name}_upper", E.sub(E.scale(Fraction(beta), E.eye(
            X.shape[0])), E.mat(prefix + name)), ">",
            number_str(margin_gt(beta * np.eye(X.shape[0]) - X))))
    if env.variation != "constant":
        if env.transform:
            how = ("the functional V of z = exp(alpha t) x does not increase (lk_derivative at "
                   "every vertex), V(z_t) >= x~' M x~ >= c |z(t)|^2 (M the matrix of "
                   f"{env.positivity}), z_0 = exp(alpha theta) phi; so the general bound is "
                   "exp(-2 alpha t) (a |phi|^2 + b (alpha |phi| + |phi'|)^2) / c and kappa = "
                   "sqrt((a + b alpha^2) / c)")
        else:
            how = ("dV/dt + 2 alpha V < 0 (lk_derivative) and V >= x'Px >= c |x|^2; the "
                   "weights exp(2 alpha (s - t)) are at most 1; so the general bound is "
                   "exp(-2 alpha t) (a |phi|^2 + b |phi'|^2) / c and kappa = sqrt(a / c)")
        stmt = (f"For every {env.variation}-varying delay tau_k(t) in [r_k {env.h_min:.10g}, "
                f"r_k {env.h:.10g}] (claim {prefix}delay_decay): every solution of the observer "
                f"error obeys |x(t)| <= kappa exp(-alpha t) sup|phi| for a constant initial "
                f"history phi, alpha = {env.alpha:.10g}, kappa = {env.kappa:.6g}. V(0) <= a "
                "|phi|^2 + b |phi'|^2 with a = m beta_P + sum_k [(hM_k - hm_k)(beta_Q1_k + "
                "beta_Q2_k) + hm_k beta_U_k] (m = rows of P / n: the augmented state's blocks, "
                "each at most sup|phi|), b = sum_k [hm_k^3 beta_R1_k + (hM_k - hm_k)^2 hM_k "
                f"beta_R2_k]; {how}.")
    else:
        stmt = (f"At the constant delay scale h = {env.h:.10g} (claim {prefix}delay_decay): "
                "every "
                f"solution of the observer error obeys |x(t)| <= kappa exp(-alpha t) sup|phi| for "
                f"a constant initial history phi, alpha = {env.alpha:.10g}, kappa = sqrt((a + b "
                f"alpha^2) / c) = {env.kappa:.6g}; generally |x(t)|^2 <= exp(-2 alpha t) (a "
                "|phi|^2 + b (alpha |phi| + |phi'|)^2) / c. Here V(z_t) >= x_N' M x_N >= c "
                "|z(t)|^2 (M the lk_positivity matrix), V(z_0) <= a |z_0|^2 + b |z_0'|^2 with "
                "a = (1 + J N) beta_P + sum_j delta_j beta_Sj, b = sum_j delta_j^2 tau_j beta_Rj "
                "(Legendre moments are at most sup|z|), V does not increase (lk_derivative), "
                f"z = exp(alpha t) x; J = {env.segments}, N = {env.order}.")
    ref = ("bounds of the Bessel-Legendre LK functional (Seuret & Gouaisbaut 2015)"
           if env.variation == "constant" else "bounds of the exponentially weighted Jensen LK "
           "functional")
    claims.append(Claim(name=f"{prefix}envelope", reference=ref + "; lmicoop.delay.corp_envelope",
                        statement=stmt, constraints=tuple(cons), kind="bound",
                        values={"kappa": env.kappa, "a": env.a, "b": env.b, "c": env.c,
                                "alpha": env.alpha, "h": env.h}))
    return claims, mats


@dataclass(frozen=True)
class EnvelopeCheck(ResultProtocol):
    """A simulation of the closed loop checked against the certified envelope.

    Attributes
    ----------
    runs : tuple of dict
        Per simulated delay scenario: ``delays`` (description), ``worst_ratio``
        (``max_t |e(t)| / (kappa e^{-alpha t} ||phi||)``; ``None`` without an envelope),
        ``final_error`` (observer error norm at the end), ``final_tracking`` (norm of the
        regulated outputs ``e_i`` at the end), ``peak_tracking``, ``initial_error``,
        ``envelope`` (``kappa``, ``alpha``, ``h`` used, or ``None``).
    inside : bool
        Every run with an envelope stayed inside it (``worst_ratio <= 1``).
    """

    _SUMMARY = (("runs", "n_runs"), ("worst ratio to the envelope", "worst_ratio"),
                ("inside the envelope", "inside"))

    runs: tuple
    certificate: object = None

    @property
    def n_runs(self) -> int:
        return len(self.runs)

    @property
    def worst_ratio(self) -> float | None:
        rs = [r["worst_ratio"] for r in self.runs if r["worst_ratio"] is not None]
        return max(rs) if rs else None

    @property
    def inside(self) -> bool:
        return all(r["worst_ratio"] <= 1.0 for r in self.runs if r["worst_ratio"] is not None)


def check_envelope(design, *, hs=None, t_final: float | None = None, dt: float = 0.02,
                   varying: bool = True, seed: int = 0) -> EnvelopeCheck:
    """Simulate the closed loop of a :class:`~lmicoop.delay.corp_design.CorpDelayDesign`.

    Parameters
    ----------
    design : CorpDelayDesign
    hs : sequence of float, optional
        Constant delay scales simulated (default: the design's certified points and the
        range's ends; time-varying designs: ``h_min`` and the top of the certified decay
        range). A scale with a certified envelope (an LK decay point of the design, or inside
        a time-varying design's decay range, which covers constant delays too) is checked
        against it; other scales report convergence only. The time-varying runs are checked
        against the time-varying envelope.
    t_final : float, optional
        Horizon (default ``min(4 / alpha, 4000)`` with ``alpha`` the slowest certified rate,
        or the exact worst decay when no rate is certified; at least 20 delay lengths).
    dt : float
    varying : bool
        Also simulate time-varying delays in the certified range when the design's variation
        is ``"rate"`` or ``"fast"`` (sinusoids within the rate bound / a switching signal).
    seed : int
        Initial condition seed (random observer errors and agent states, unit leader).

    Returns
    -------
    EnvelopeCheck
    """
    from .simulate import simulate_delay

    rng = np.random.default_rng(seed)
    sysc = design.closed_loop_system()
    net = design.network
    lay = net.layout()
    corp = net.problem
    q, N = corp.q, corp.N
    S = corp.S
    from scipy.linalg import expm

    w0 = np.ones(q) / math.sqrt(q)
    e0 = rng.standard_normal(N * q)
    e0 /= np.linalg.norm(e0)
    x0 = rng.standard_normal(lay["n"] - q - N * q)
    phi = float(np.linalg.norm(e0))

    def history(theta):
        w = expm(S * theta) @ w0
        z = np.empty(lay["n"])
        z[lay["w"]] = w
        for i in range(N):
            z[lay["eta"][i]] = w + e0[i * q:(i + 1) * q]
        z[q + N * q:] = x0
        return z

    envs = {round(env.h, 12): env for env in design.envelopes if env.variation == "constant"}
    # a time-varying envelope covers every delay function of [h_min, h], constant ones too
    tv_env = next((env for env in design.envelopes if env.variation != "constant"), None)
    if hs is None:
        if design.variation == "constant":
            top = design.h_range
        else:
            top = (design.h_range[0], tv_env.h if tv_env is not None else
                   design.certified_h or 0.0)
        hs = sorted({*envs, *top} - {0.0})

    def env_at(h):
        if round(h, 12) in envs:
            return envs[round(h, 12)]
        if tv_env is not None and tv_env.h_min - 1e-12 <= h <= tv_env.h + 1e-12:
            return tv_env
        return None
    rates = [env.alpha for env in design.envelopes] or [design.observer_rate or 0.0]
    slow = min([r for r in rates if r and r > 0]
               or [max(design.info.get("exact_worst_decay", 0.05), 1e-3)])
    h_top = max(design.h_range)
    if t_final is None:
        t_final = max(min(4.0 / slow, 4000.0), 20.0 * h_top)
    runs = []
    cases = [(f"constant h = {float(h):.6g}", [r * float(h) for r in sysc.ratios],
              env_at(float(h))) for h in hs]
    if varying and design.variation in ("rate", "fast") and design.certified_h:
        lo = design.h_range[0]
        hi = tv_env.h if tv_env is not None else design.certified_h
        mid, amp = 0.5 * (lo + hi), 0.5 * (hi - lo)
        if design.variation == "rate":
            rate = float(design.network.rate or 0.0)
            om = rate / amp if amp > 0 else 0.0
            taus = [(lambda t, r=r, p=k: r * (mid + amp * math.sin(om * t + p)))
                    for k, r in enumerate(sysc.ratios)]
            cases.append((f"sinusoidal delays in [{lo:.4g}, {hi:.4g}], rate <= {rate:g}",
                          taus, tv_env))
        else:
            taus = [(lambda t, r=r, p=k: r * (lo if int(t / (0.37 + 0.11 * p)) % 2 else hi))
                    for k, r in enumerate(sysc.ratios)]
            cases.append((f"switching delays in {{{lo:.4g}, {hi:.4g}}}", taus, tv_env))
    for label, delays, env in cases:
        delays = [d if callable(d) else float(d) for d in delays]
        traj = simulate_delay(sysc, t_final=t_final, dt=dt, delays=delays, history=history)
        w = traj.x[:, lay["w"]]
        err = np.concatenate([traj.x[:, lay["eta"][i]] - w for i in range(N)], axis=1)
        en = np.linalg.norm(err, axis=1)
        track = design.tracking_errors(traj.x)
        ratio = None
        if env is not None:
            ratio = float(np.max(en / env.bound(traj.t, phi)))
        runs.append({"delays": label, "worst_ratio": ratio, "initial_error": float(en[0]),
                     "final_error": float(en[-1]), "final_tracking": float(track[-1]),
                     "peak_tracking": float(np.max(track)),
                     "t_final": float(t_final),
                     "envelope": None if env is None else {"kappa": env.kappa,
                                                           "alpha": env.alpha, "h": env.h}})
    return EnvelopeCheck(runs=tuple(runs), certificate=design.certificate)
