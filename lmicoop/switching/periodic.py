"""Exact certificates of periodic switching: clock-dependent Lyapunov functions and monodromy.

*Periodic switching* (:func:`periodic_certificate`): a clock-dependent Lyapunov function
``V = x^T X(t) x`` with ``X`` periodic and piecewise linear in ``t`` on a grid refining every
mode interval (Allerhand & Shaked 2011, Briat 2013).  On a grid step ``[t_a, t_b]`` of length
``h`` in mode ``k``::

    F(t) = A_k^T X(t) + X(t) A_k + X' + 2 alpha X(t)

is affine in ``t``, so ``F < 0`` on the step iff it holds at both ends; multiplied by ``h > 0``
the two LMIs are ``h (sym(X_a A_k) + 2 alpha X_a) + X_b - X_a < 0`` and the same with ``X_b``.
The grid closes the period with ``X(T) = X(0)`` (the same stored matrix).  With
``gamma I < X_g < beta I`` this proves ``|x(t)| <= kappa e^{-alpha t} |x(0)|``,
``kappa = sqrt(beta / gamma)``, for the stored durations.  Instability
(:func:`periodic_instability_certificate`) uses the same grid with the inequality reversed,
``F - 2 alpha X > 0``, and a vector ``z`` with ``z^T X(0) z > 0``: then
``V`` grows like ``e^{2 alpha t}`` along the solution from ``z``, so the monodromy matrix has
an eigenvalue of modulus ``>= e^{alpha T} > 1``.

*Monodromy* (:func:`monodromy_certificate`): the spectral radius of the state-transition
matrix over one period, bounded through a Lyapunov inequality on the stored monodromy
(expression tree with ``expm`` nodes, checked with rigorous enclosures).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
from scipy.linalg import expm

from .. import sdp
from ..claims import Claim, Constraint, number_str
from ..errors import CertificateError, InputValueError
from ..validation import check_scalar
from ..verification import expr as E
from .systems import (
    SwitchedSystem,
    _certify,
    _lam_max,
    _lam_min,
    _one,
    _segments,
    _spectral_radius,
    monodromy,
)
from .topology import PeriodicSignal

__all__ = [
    "PeriodicCertificate", "periodic_certificate", "periodic_instability_certificate",
    "monodromy_certificate",
]


# ---------------------------------------------------------------------------
# periodic certificates (clock-dependent Lyapunov functions)
# ---------------------------------------------------------------------------

def _step_tree(Xa: str, Xb: str, Atree, h_tree, alpha_name: str | None, sign: int, at: str):
    """``h (sym(X_at A) + 2 sign alpha X_at) + X_b - X_a`` (``at`` in {Xa, Xb})."""
    inner = E.sym(E.matmul(E.mat(at), Atree))
    if alpha_name is not None:
        a = E.scale(2 * sign, E.mat(alpha_name))
        inner = E.add(inner, E.kron(a, E.mat(at)))
    return E.add(E.kron(h_tree, inner), E.sub(E.mat(Xb), E.mat(Xa)))


def _solve_clock_lyapunov(As: list, hs: list, closing: list, n: int, alpha: float, *,
                          grow: bool = False, eps: float = 1e-4, extra=None):
    """Solve the step LMIs over a grid.

    ``As[s]``, ``hs[s]``: matrix and length of step ``s`` from grid point ``closing[s][0]`` to
    ``closing[s][1]``.  Returns (list of X values, beta or c, SolveResult).
    """
    ng = 1 + max(max(a, b) for a, b in closing)
    X = [cp.Variable((n, n), symmetric=True) for _ in range(ng)]
    bnd = cp.Variable()
    cons = []
    I = np.eye(n)
    for A, h, (a, b) in zip(As, hs, closing):
        for at in (a, b):
            sgn = -1.0 if grow else 1.0
            F = h * (A.T @ X[at] + X[at] @ A + 2 * sgn * alpha * X[at]) + X[b] - X[a]
            F = sdp.sym(F)
            if grow:
                cons.append(F >> eps * h * I)
            else:
                cons.append(F << -eps * h * I)
    for Xg in X:
        if grow:
            cons += [Xg << bnd * I, Xg >> -bnd * I]
        else:
            cons += [Xg >> I, Xg << bnd * I]
    if extra is not None:
        cons += extra(X)
    res = sdp.solve(cp.Minimize(bnd), cons, variables={f"X{g}": X[g] for g in range(ng)}
                    | {"bnd": bnd})
    if not res.ok:
        return None, None, res
    Xv = [(res.values[f"X{g}"] + res.values[f"X{g}"].T) / 2 for g in range(ng)]
    return Xv, float(res.values["bnd"]), res


@dataclass(frozen=True)
class PeriodicCertificate:
    """Result of :func:`periodic_certificate` / :func:`periodic_instability_certificate`.

    Attributes
    ----------
    certificate : Certificate
    verification : VerificationReport
    stable : bool
        True for a stability certificate, False for an instability certificate.
    rate : float
        Certified decay rate ``alpha`` (stable) or growth rate (unstable).
    kappa : float
        ``|x(t)| <= kappa e^{-alpha t} |x(0)|`` (stable only; nan otherwise).
    spectral_radius : float
        ``max |eig(Phi)|`` of the float monodromy matrix (for information only).
    steps : int
        Grid steps per mode interval.
    """

    certificate: object
    verification: object
    stable: bool
    rate: float
    kappa: float
    spectral_radius: float
    steps: int
    claims: tuple = ()
    matrices: dict = field(default_factory=dict)
    method: str = "clock"


def _periodic_claims(prefix: str, system: SwitchedSystem, segs: list, K: int, X: list,
                     alpha: float, bnd: float, mats: dict, tau_names: list, *, grow: bool,
                     label: str, reference: str):
    """Claims of a stability (grow=False) or instability (grow=True) periodic certificate."""
    n = system.n
    m = len(segs)
    G = m * K
    names = [f"{prefix}X{g}" for g in range(G)]
    for nm, Xg in zip(names, X):
        mats[nm] = Xg
    an = f"{prefix}alpha"
    mats[an] = _one(alpha)
    cons = []
    for j, (tn, (_k, d)) in enumerate(zip(tau_names, segs)):
        cons.append(Constraint(f"duration_{j + 1}_pos", E.mat(tn), ">", number_str(d / 2)))
    if alpha > 0:
        cons.append(Constraint("alpha_pos", E.mat(an), ">", number_str(alpha / 2)))
    sign = -1 if grow else 1
    for j, (tn, (k, d)) in enumerate(zip(tau_names, segs)):
        A = system.floats[k]
        h = d / K
        h_tree = E.scale(f"1/{K}", E.mat(tn))
        for s in range(K):
            a, b = j * K + s, (j * K + s + 1) % G
            for end, at in (("a", a), ("b", b)):
                Xat = X[at]
                F = h * (A.T @ Xat + Xat @ A + 2 * sign * alpha * Xat) + X[b] - X[a]
                tree = _step_tree(names[a], names[b], system.trees[k], h_tree, an, sign,
                                  names[at])
                if grow:
                    lm = _lam_min(F)
                    if lm <= 0:
                        return None
                    cons.append(Constraint(f"grow_{j + 1}_{s}_{end}", tree, ">",
                                           number_str(0.5 * lm)))
                else:
                    lm = _lam_max(F)
                    if lm >= 0:
                        return None
                    cons.append(Constraint(f"decrease_{j + 1}_{s}_{end}", tree, "<",
                                           number_str(-0.5 * lm)))
    values = {}
    if grow:
        cn = f"{prefix}c"
        mats[cn] = _one(bnd * (1 + 1e-4) + 1e-12)
        for g, nm in enumerate(names):
            lm = _lam_max(X[g] - mats[cn][0, 0] * np.eye(n))
            if lm >= 0:
                return None
            cons.append(Constraint(f"upper_{g}", E.sub(E.mat(nm), E.kron(E.mat(cn), E.eye(n))),
                                   "<", number_str(-0.5 * lm)))
        w, V = np.linalg.eigh(X[0])
        zv = V[:, -1:]
        if w[-1] <= 0:
            return None
        zn = f"{prefix}z"
        mats[zn] = zv
        val = float((zv.T @ X[0] @ zv)[0, 0])
        cons.append(Constraint("witness", E.matmul(E.T(E.mat(zn)), E.mat(names[0]), E.mat(zn)),
                               ">", number_str(0.5 * val)))
        values = {"growth_rate": alpha}
        statement = (
            f"{label} is unstable under the periodic signal: with the periodic piecewise-linear "
            f"X(t) (grid {names[0]}..{names[-1]}, {K} steps per mode interval, X(T) = X(0)) "
            "x^T X(t) x grows at least like exp(2 alpha t) along every solution with "
            "x^T X x > 0 (affine-in-t step LMIs at both ends); z^T X(0) z > 0 and "
            "X(t) < c I give |x(t)| >= exp(alpha t) sqrt(z^T X(0) z / c) for x(0) = z "
            "(|z| = 1): the monodromy matrix has an eigenvalue of modulus >= exp(alpha T) > 1"
        )
        kind = "instability"
    else:
        lam = [np.linalg.eigvalsh(Xg) for Xg in X]
        lo = min(float(v[0]) for v in lam)
        hi = max(float(v[-1]) for v in lam)
        gamma, beta = lo * (1 - 1e-4), hi * (1 + 1e-4)
        kappa = math.sqrt(beta / gamma) * (1 + 1e-9)
        gn, bn, kn = f"{prefix}gamma", f"{prefix}beta", f"{prefix}kappa"
        mats.update({gn: _one(gamma), bn: _one(beta), kn: _one(kappa)})
        for g, nm in enumerate(names):
            cons.append(Constraint(f"lower_{g}", E.sub(E.mat(nm), E.kron(E.mat(gn), E.eye(n))),
                                   ">", number_str(0.5 * (float(lam[g][0]) - gamma))))
            cons.append(Constraint(f"upper_{g}", E.sub(E.mat(nm), E.kron(E.mat(bn), E.eye(n))),
                                   "<", number_str(0.5 * (beta - float(lam[g][-1])))))
        cons.append(Constraint("kappa", E.sub(E.matmul(E.mat(kn), E.mat(kn), E.mat(gn)),
                                              E.mat(bn)), ">=", "0"))
        values = {"decay_rate": alpha, "kappa": kappa}
        statement = (
            f"{label} is exponentially stable under the periodic signal with decay rate alpha: "
            f"V = x^T X(t) x with X periodic, piecewise linear on a grid of {K} steps per mode "
            f"interval ({names[0]}..{names[-1]}, X(T) = X(0)); on every step "
            "h (sym(X A_k) + 2 alpha X) + X_b - X_a < 0 at both ends (affine in t), "
            "gamma I < X < beta I and kappa^2 gamma >= beta, so "
            "|x(t)| <= kappa exp(-alpha t) |x(0)| for the stored durations"
        )
        kind = "periodic"
    claim = Claim(name=f"{prefix}periodic_{'unstable' if grow else 'stable'}",
                  reference=reference, statement=statement, kind=kind, values=values,
                  constraints=tuple(cons))
    return claim


def _store_durations(segs, mats, prefix="tau"):
    names = []
    for j, (_k, d) in enumerate(segs, start=1):
        nm = f"{prefix}_{j}"
        mats[nm] = _one(d)
        names.append(nm)
    return names


def periodic_certificate(
    system: SwitchedSystem,
    signal: PeriodicSignal,
    *,
    alpha: float | None = None,
    decay_fraction: float = 0.5,
    steps: Sequence[int] = (2, 4),
    verify_mode: str = "exact",
    label: str | None = None,
    reference: str = "Lemma 4.3.1 with a clock-dependent Lyapunov function (exact replacement "
                     "of Lemma 4.3.2)",
    method: str = "auto",
) -> PeriodicCertificate:
    """Certify exponential stability of ``system`` under the periodic ``signal``.

    Parameters
    ----------
    alpha : float, optional
        Decay rate to certify; default ``decay_fraction`` times the Floquet rate
        ``-ln(rho(Phi)) / T``.
    steps : sequence of int
        Grid steps per mode interval tried in turn (clock method).
    verify_mode : {"exact", "fast", "auto"}
    method : {"auto", "clock", "monodromy"}
        ``"clock"``: clock-dependent Lyapunov function (only the basic expression ops; gives
        the envelope ``kappa e^{-alpha t}``); ``"monodromy"``: :func:`monodromy_certificate`
        (needs the ``expm`` op; rate ``-ln(r)/T``); ``"auto"``: clock, then monodromy.

    Raises
    ------
    CertificateError
        When the system is not stable (spectral radius of the monodromy ``>= 1``) or no
        certificate verifies.
    """
    if method not in ("auto", "clock", "monodromy"):
        raise InputValueError(f"method must be 'auto', 'clock' or 'monodromy', got {method!r}")
    segs = _segments(signal)
    system.require(k for k, _ in segs)
    Phi = monodromy(system, signal)
    rho = _spectral_radius(Phi)
    T = signal.period
    if method == "monodromy" and rho < 1:
        return monodromy_certificate(system, signal, decay_fraction=decay_fraction,
                                     verify_mode=verify_mode, label=label)
    if not rho < 1:
        raise CertificateError(
            f"{system.description}: not stable under {signal}: the monodromy matrix has "
            f"spectral radius {rho:.6g} >= 1 (use periodic_instability_certificate)"
        )
    floquet = -math.log(rho) / T
    if alpha is None:
        alpha = decay_fraction * floquet
    alpha = check_scalar(alpha, name="alpha", low=0.0)
    if alpha >= floquet:
        raise CertificateError(f"alpha = {alpha:g} is not below the Floquet rate {floquet:g}")
    try:
        cert, ver, K, claim, mats = _periodic_attempts(
            system, segs, alpha, steps, verify_mode, grow=False, label=label,
            reference=reference, title=f"{system.description}: periodic stability")
    except CertificateError:
        if method == "clock":
            raise
        return monodromy_certificate(system, signal, decay_fraction=decay_fraction,
                                     verify_mode=verify_mode, label=label)
    vals = claim.values
    from ..verification.numbers import parse_number

    return PeriodicCertificate(cert, ver, True, alpha, float(parse_number(vals["kappa"])), rho,
                               K, (claim,), mats)


def _periodic_attempts(system, segs, alpha, steps, verify_mode, *, grow, label, reference,
                       title, prefix=""):
    n = system.n
    label = label or system.description
    last = "no attempt"
    for K in steps:
        As, hs, closing = [], [], []
        G = len(segs) * K
        for j, (k, d) in enumerate(segs):
            for s in range(K):
                As.append(system.floats[k])
                hs.append(d / K)
                closing.append((j * K + s, (j * K + s + 1) % G))
        X, bnd, res = _solve_clock_lyapunov(As, hs, closing, n, alpha, grow=grow)
        if X is None:
            last = f"{K} steps: solver status {res.status}"
            continue
        mats = dict(system.matrices)
        tau_names = _store_durations(segs, mats)
        claim = _periodic_claims(prefix, system, segs, K, X, alpha, bnd, mats, tau_names,
                                 grow=grow, label=label, reference=reference)
        if claim is None:
            last = f"{K} steps: the solver's X misses an LMI in floating point"
            continue
        claims = [claim, *system.extra_claims]
        problem = {"system": system.kind, "description": system.description,
                   "sequence": [str(k) for k, _ in segs],
                   "durations": [number_str(d) for _, d in segs], "steps_per_interval": K,
                   "n": n}
        cert, ver = _certify("switching-periodic-" + ("unstable" if grow else "stable"),
                             title, mats, claims, problem, verify_mode)
        if ver.ok:
            return cert, ver, K, claim, mats
        last = f"{K} steps: verification failed ({', '.join(ver.failed)})"
    raise CertificateError(f"{title}: no certificate verified ({last})")


def periodic_instability_certificate(
    system: SwitchedSystem,
    signal: PeriodicSignal,
    *,
    decay_fraction: float = 0.5,
    steps: Sequence[int] = (2, 4, 8, 16),
    verify_mode: str = "exact",
    label: str | None = None,
    method: str = "monodromy",
) -> PeriodicCertificate:
    """Certify that ``system`` is *unstable* under the periodic ``signal`` (exactly verifiable).

    ``method="monodromy"`` (default): :func:`monodromy_certificate` (rigorous ``expm``);
    ``method="clock"``: a clock-dependent indefinite Lyapunov function (no ``expm``; may need
    a fine grid and a large SDP).

    Raises
    ------
    CertificateError
        When the float monodromy matrix has spectral radius ``<= 1`` or nothing verifies.
    """
    if method not in ("monodromy", "clock"):
        raise InputValueError(f"method must be 'monodromy' or 'clock', got {method!r}")
    if method == "monodromy":
        rho = _spectral_radius(monodromy(system, signal))
        if not rho > 1:
            raise CertificateError(f"{system.description}: spectral radius {rho:.6g} <= 1 "
                                   f"under {signal}; nothing to certify as unstable")
        return monodromy_certificate(system, signal, decay_fraction=decay_fraction,
                                     verify_mode=verify_mode, label=label)
    segs = _segments(signal)
    system.require(k for k, _ in segs)
    rho = _spectral_radius(monodromy(system, signal))
    if not rho > 1:
        raise CertificateError(f"{system.description}: spectral radius {rho:.6g} <= 1 under "
                               f"{signal}; nothing to certify as unstable")
    growth = math.log(rho) / signal.period
    alpha = decay_fraction * growth
    cert, ver, K, claim, mats = _periodic_attempts(
        system, segs, alpha, steps, verify_mode, grow=True, label=label,
        reference="Lyapunov instability (clock-dependent, periodic)",
        title=f"{system.description}: periodic instability")
    return PeriodicCertificate(cert, ver, False, alpha, float("nan"), rho, K, (claim,), mats)


def _phi_tree(system: SwitchedSystem, segs, tau_names):
    """``expm(tau_m A_m) ... expm(tau_1 A_1)`` as an expression (first factor acts first)."""
    facs = [E.expm(E.kron(E.mat(tn), system.trees[k]), 1)
            for tn, (k, _) in zip(tau_names, segs)]
    facs = facs[::-1]
    return facs[0] if len(facs) == 1 else E.matmul(*facs)


def _monodromy_claim(prefix: str, system: SwitchedSystem, segs, tau_names, mats: dict,
                     decay_fraction: float, label: str):
    """Build the monodromy claim into ``mats``; returns (claim, stable, rate, kappa, rho)."""
    from scipy.linalg import solve_discrete_lyapunov

    Phi = np.eye(system.n)
    for k, d in segs:
        Phi = expm(system.floats[k] * d) @ Phi
    rho = _spectral_radius(Phi)
    T = float(sum(d for _, d in segs))
    if abs(rho - 1) < 1e-9:
        raise CertificateError(f"{label}: spectral radius {rho:.12g} is 1 to working "
                               "precision; neither stability nor instability can be certified "
                               "with a margin")
    stable = rho < 1
    r = rho ** check_scalar(decay_fraction, name="decay_fraction", low=0.0, high=0.99,
                            strict_low=True)
    n = system.n
    X = solve_discrete_lyapunov((Phi / r).T, np.eye(n) if stable else -np.eye(n))
    X = (X + X.T) / 2
    xn, rn, zn = f"{prefix}Xd", f"{prefix}r", f"{prefix}z"
    mats.update({xn: X, rn: _one(r)})
    Pt = _phi_tree(system, segs, tau_names)
    stein = E.sub(E.matmul(E.T(Pt), E.mat(xn), Pt),
                  E.kron(E.matmul(E.mat(rn), E.mat(rn)), E.mat(xn)))
    F = Phi.T @ X @ Phi - r * r * X
    if stable:
        lm = _lam_max(F)
        if not lm < 0 or not _lam_min(X) > 0:
            raise CertificateError(f"{label}: the Stein solution misses its inequality")
        cons = (Constraint("X_pos", E.mat(xn), ">", number_str(0.5 * _lam_min(X))),
                Constraint("stein", stein, "<", number_str(-0.5 * lm)),
                Constraint("r_below_1", E.sub(E.eye(1), E.mat(rn)), ">",
                           number_str(0.5 * (1 - r))))
        rate = -math.log(r) / T
        kappa = math.sqrt(_lam_max(X) / _lam_min(X)) * (1 + 1e-9)
        claim = Claim(
            name=f"{prefix}monodromy_stable",
            reference="eqs. (4.9)-(4.11): the monodromy matrix, enclosed rigorously",
            kind="monodromy", values={"r": r, "decay_rate": rate, "kappa_periods": kappa},
            statement=(f"{label}: Phi = expm(tau_m A_m) ... expm(tau_1 A_1) (rigorous ball) "
                       "satisfies X > 0 and Phi^T X Phi - r^2 X < 0 with r < 1, so "
                       "rho(Phi) <= r and |x(kT)| <= kappa_periods r^k |x(0)|: exponential "
                       "stability under the periodic signal with rate -ln(r)/T"),
            constraints=cons)
    else:
        lm = _lam_min(F)
        w, V = np.linalg.eigh(X)
        z = V[:, -1:]
        if not lm > 0 or not w[-1] > 0:
            raise CertificateError(f"{label}: the Stein solution misses its inequality")
        mats[zn] = z
        val = float((z.T @ X @ z)[0, 0])
        cons = (Constraint("stein", stein, ">", number_str(0.5 * lm)),
                Constraint("witness", E.matmul(E.T(E.mat(zn)), E.mat(xn), E.mat(zn)), ">",
                           number_str(0.5 * val)),
                Constraint("r_above_1", E.sub(E.mat(rn), E.eye(1)), ">",
                           number_str(0.5 * (r - 1))))
        rate = math.log(r) / T
        kappa = float("nan")
        claim = Claim(
            name=f"{prefix}monodromy_unstable",
            reference="eqs. (4.9)-(4.11): the monodromy matrix, enclosed rigorously",
            kind="instability", values={"r": r, "growth_rate": rate},
            statement=(f"{label}: Phi = expm(tau_m A_m) ... expm(tau_1 A_1) (rigorous ball) "
                       "satisfies Phi^T X Phi - r^2 X > 0, z^T X z > 0 and r > 1, so "
                       "|Phi^k z| >= r^k sqrt(z^T X z / |X|): rho(Phi) >= r > 1, the "
                       "switched system is unstable"),
            constraints=cons)
    return claim, stable, rate, kappa, rho


def monodromy_certificate(
    system: SwitchedSystem,
    signal: PeriodicSignal,
    *,
    decay_fraction: float = 0.5,
    verify_mode: str = "exact",
    label: str | None = None,
) -> PeriodicCertificate:
    """Certificate on the monodromy matrix ``Phi = prod_k expm(A_k tau_k)`` (discrete Lyapunov).

    Stable (``rho(Phi) < 1``): ``X > 0`` and ``Phi^T X Phi - r^2 X < 0`` with ``r < 1`` prove
    ``rho(Phi) <= r``, i.e. exponential stability with rate ``-ln(r) / T``
    (``|x(kT)| <= sqrt(cond X) r^k |x(0)|``).
    Unstable (``rho(Phi) > 1``): ``Phi^T X Phi - r^2 X > 0``, ``z^T X z > 0`` and ``r > 1``
    prove ``|Phi^k z| >= r^k sqrt(z^T X z / |X|)``, i.e. ``rho(Phi) >= r > 1``.
    ``r = rho^decay_fraction`` (float estimate of ``rho``); ``X`` solves the Stein equation.

    The expression uses the ``expm`` op: the verifier encloses ``Phi`` rigorously (ball
    arithmetic) and proves the inequality at the center with the radius folded into the
    margin (exact mode) or into the rounding-error bound (fast mode).

    Raises
    ------
    CertificateError
        ``rho(Phi)`` equal to 1 to working precision, or the certificate does not verify.
    """
    segs = _segments(signal)
    system.require(k for k, _ in segs)
    label = label or system.description
    mats = dict(system.matrices)
    tau_names = _store_durations(segs, mats)
    claim, stable, rate, kappa, rho = _monodromy_claim("", system, segs, tau_names, mats,
                                                       decay_fraction, label)
    problem = {"system": system.kind, "description": system.description,
               "sequence": [str(k) for k, _ in segs],
               "durations": [number_str(d) for _, d in segs], "n": system.n}
    title = f"{label}: monodromy {'stability' if stable else 'instability'}"
    cert, ver = _certify("switching-monodromy-" + ("stable" if stable else "unstable"), title,
                         mats, [claim, *system.extra_claims], problem, verify_mode)
    if not ver.ok:
        raise CertificateError(f"{title}: the certificate does not verify "
                               f"({', '.join(ver.failed)})")
    return PeriodicCertificate(cert, ver, stable, rate, kappa, rho, 0, (claim,), mats,
                               "monodromy")
