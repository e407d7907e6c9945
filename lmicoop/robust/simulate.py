"""Simulation of the robust CORP closed loop (thesis Chapter 3, Figs. 3.1-3.2).

The simulated system is the *original* loop: leader (2.2), perturbed agents
``x' = A* x + B* u + E* w`` with the true error ``e = C* x + D* u + F* w``,
distributed observers (2.4)-(2.5) and the internal-model controllers — state
feedback (3.4) with ``e^ = C x + D u + F eta`` (nominal ``C, D, F``: the controller's
model), or output feedback (3.19) with ``y = C* x`` and ``e^ = y + F eta``.  The loop
is linear time-invariant, so it is propagated exactly on a uniform grid with the
matrix exponential.

:func:`residual_match` compares the simulated steady-state error with the residual
``R_i w(t)`` computed from the regulator-type equations (3.23) (eq. (3.26)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..corp.simulate import _initial_states, _LoopTrajectory, _propagate, add_observer_rows
from ..corp.stabilize import spectral_abscissa
from ..errors import InputValueError
from ..validation import check_scalar
from .residual import robust_closed_loop

__all__ = ["RobustTrajectory", "ResidualMatch", "simulate_robust", "residual_match",
           "robust_loop_matrix"]


@dataclass(frozen=True)
class RobustTrajectory(_LoopTrajectory):
    """Simulated robust closed loop: the fields of every loop trajectory (``t, w, x, e, eta,
    eta_error, feedback``), where ``e`` holds the true regulated errors
    ``e_i = C*_i x_i + D*_i u_i + F*_i w`` and ``x`` is ``(T, sum n_i)``, and

    Attributes
    ----------
    e_hat : (T, N, p) the controllers' estimates ``e^_i`` (3.6) / (3.19)
    perturbation : tuple of dict
        The perturbation applied to each agent (``{}`` = nominal).
    """

    e_hat: np.ndarray
    perturbation: tuple


def _perturbation(design, perturbation, scale: float) -> tuple:
    N = design.problem.N
    if perturbation is None or perturbation == "nominal":
        return tuple({} for _ in range(N))
    if isinstance(perturbation, str):
        if perturbation != "given":
            raise InputValueError(f"perturbation must be 'given', 'nominal', None or a list of "
                                  f"dicts, got {perturbation!r}")
        if design.uncertainty is None:
            raise InputValueError("the design has no uncertainty, so there is no given "
                                  "perturbation to simulate")
        return tuple(design.uncertainty.given_for(i, scale) for i in range(1, N + 1))
    if not isinstance(perturbation, list | tuple) or len(perturbation) != N:
        raise InputValueError(f"perturbation: one dict per agent ({N}) expected")
    out = []
    for i, (ag, d) in enumerate(zip(design.problem.agents, perturbation), start=1):
        d = dict(d or {})
        for k, M in d.items():
            if k not in "ABCDEF" or len(k) != 1:
                raise InputValueError(f"perturbation of agent {i}: unknown matrix {k!r}")
            M = np.asarray(M, dtype=float)
            if M.shape != getattr(ag, k).shape:
                raise InputValueError(f"perturbation d{k} of agent {i} has shape {M.shape}, "
                                      f"expected {getattr(ag, k).shape}")
            d[k] = scale * M
        out.append(d)
    return tuple(out)


def robust_loop_matrix(design, perturbation: tuple):
    """Big LTI matrix of ``col(w, x_1..N, eta_1..N, c_1..N)`` and output maps of ``e``, ``e^``.

    ``c_i = z_i`` (state feedback) or ``col(x^_i, zeta_i)`` (output feedback).
    """
    prob, gains, ims = design.problem, design.gains, design.internal_models
    S, adj, mu = prob.S, prob.graph.adjacency, design.mu
    q, N = prob.q, prob.N
    out = design.feedback == "output"
    ns = [a.n for a in prob.agents]
    nc = [(a.n if out else 0) + im.nz for a, im in zip(prob.agents, ims)]
    nx, ncs = sum(ns), sum(nc)
    dim = q + nx + N * q + ncs
    Z = np.zeros((dim, dim))
    ix = np.cumsum([0] + ns)
    ic = np.cumsum([0] + nc)
    W = slice(0, q)
    xs = [slice(q + ix[k], q + ix[k + 1]) for k in range(N)]
    es = [slice(q + nx + k * q, q + nx + (k + 1) * q) for k in range(N)]
    cs = [slice(q + nx + N * q + ic[k], q + nx + N * q + ic[k + 1]) for k in range(N)]
    ps = [a.p for a in prob.agents]
    Ce = np.zeros((sum(ps), dim))
    Ch = np.zeros((sum(ps), dim))
    Z[W, W] = S
    r = 0
    for k, (a, g, im, d) in enumerate(zip(prob.agents, gains, ims, perturbation)):
        As, Bs, Cs, Ds, Es, Fs = (getattr(a, m) + d[m] if m in d else getattr(a, m)
                                  for m in "ABCDEF")
        K1, K2, T1, T2 = g["K1"], g["K2"], im.T1, im.T2
        p = a.p
        # u = Ku c + Kx x
        Ku = np.zeros((a.m, dim))
        if out:
            n = a.n
            Ku[:, cs[k].start:cs[k].start + n] = K1
            Ku[:, cs[k].start + n:cs[k].stop] = K2
        else:
            Ku[:, xs[k]] = K1
            Ku[:, cs[k]] = K2
        Z[xs[k]] += Bs @ Ku
        Z[xs[k], xs[k]] += As
        Z[xs[k], W] += Es
        # true error
        rows = slice(r, r + p)
        Ce[rows] += Ds @ Ku
        Ce[rows, xs[k]] += Cs
        Ce[rows, W] += Fs
        # estimated error
        if out:
            Ch[rows, xs[k]] += Cs
        else:
            Ch[rows, xs[k]] += a.C
            Ch[rows] += a.D @ Ku
        Ch[rows, es[k]] += a.F
        # controller
        if out:
            J = g["J"]
            n = a.n
            xh = slice(cs[k].start, cs[k].start + n)
            ze = slice(cs[k].start + n, cs[k].stop)
            Z[xh, xh] += a.A + a.B @ K1 + J @ a.C
            Z[xh, ze] += a.B @ K2
            Z[xh] -= J @ Ch[rows]
            Z[xh, es[k]] += a.E
            Z[ze, ze] += T1
            Z[ze] += T2 @ Ch[rows] + T2 @ a.D @ Ku
        else:
            Z[cs[k], cs[k]] += T1
            Z[cs[k]] += T2 @ Ch[rows]
        r += p
        add_observer_rows(Z, k, W, es, S, adj, mu, g["G"], a.Cw)
    return Z, Ce, Ch, (W, xs, es, cs)


def simulate_robust(design, *, perturbation="given", scale: float = 1.0, t_final: float = 40.0,
                    dt: float = 0.01, w0=None, x0=None, eta0=None, c0=None,
                    seed: int = 0) -> RobustTrajectory:
    """Simulate the robust CORP loop of a :class:`~lmicoop.robust.design.RobustDesign`.

    Parameters
    ----------
    design : RobustDesign
    perturbation : {"given", "nominal"} or None or list of dict
        ``"given"``: the design's given perturbation (e.g. (3.27)) times ``scale``;
        ``"nominal"``/None: no perturbation; or one ``{"A": dA, ...}`` per agent (times
        ``scale``).
    t_final, dt : float
    w0, x0, eta0, c0 : array_like, optional
        Initial states; defaults ``w0 = 1``, the others standard normal (``seed``).

    Returns
    -------
    RobustTrajectory
    """
    scale = check_scalar(scale, name="scale")
    t_final = check_scalar(t_final, name="t_final", low=0.0, strict_low=True)
    dt = check_scalar(dt, name="dt", low=0.0, strict_low=True)
    steps = int(math.ceil(t_final / dt - 1e-9))
    if steps > 2_000_000:
        raise InputValueError(f"t_final/dt gives {steps} steps; use a larger dt")
    pert = _perturbation(design, perturbation, scale)
    Z, Ce, Ch, (W, xs, es, cs) = robust_loop_matrix(design, pert)
    prob = design.problem
    q, N = prob.q, prob.N
    ic = _initial_states(np.random.default_rng(seed))
    nx = xs[-1].stop - q
    ncs = cs[-1].stop - cs[0].start
    z0 = np.zeros(Z.shape[0])
    z0[W] = np.ones(q) if w0 is None else ic(w0, q, "w0")
    z0[q:q + nx] = ic(x0, nx, "x0")
    z0[q + nx:q + nx + N * q] = ic(eta0, N * q, "eta0")
    z0[cs[0].start:] = ic(c0, ncs, "c0")
    t, Zs = _propagate(Z, z0, dt, steps)
    ps = [a.p for a in prob.agents]
    e_all, h_all = Zs @ Ce.T, Zs @ Ch.T
    same_p = len(set(ps)) == 1
    e = e_all.reshape(len(t), N, ps[0]) if same_p else e_all
    eh = h_all.reshape(len(t), N, ps[0]) if same_p else h_all
    w = Zs[:, W]
    eta = np.stack([Zs[:, s] for s in es], axis=1)
    return RobustTrajectory(t=t, w=w, e=e, e_hat=eh, eta=eta, eta_error=eta - w[:, None, :],
                            x=Zs[:, q:q + nx], feedback=design.feedback, perturbation=pert)


@dataclass(frozen=True)
class ResidualMatch:
    """Simulated steady-state error amplitude vs the computed residual (3.26), per agent.

    ``simulated[i]`` and ``computed[i]`` are ``max_t ||e_i(t)||_inf`` and
    ``max_t ||R_i w(t)||_inf`` over the last common period of the run; ``deviation[i]`` is
    ``max_t ||e_i(t) - R_i w(t)||_inf`` there, relative to ``computed[i]``.
    """

    simulated: tuple
    computed: tuple
    relative_error: tuple
    deviation: tuple
    t_final: float
    tolerance: float
    trajectory: RobustTrajectory

    @property
    def ok(self) -> bool:
        return all(r <= self.tolerance for r in self.relative_error)


def residual_match(design, *, t_final: float | None = None, dt: float = 0.01,
                   tolerance: float = 0.01, seed: int = 0, w0=None) -> ResidualMatch:
    """Simulate the given perturbation long enough and compare with ``R_i w(t)`` (3.26).

    The horizon (when not given) is ``12 / |a|`` plus two periods, with ``a`` the
    slowest spectral abscissa of the perturbed loops and of the observer, so the
    transient has decayed by about ``e^-12``.
    """
    from .residual import common_period

    if not design.residuals or any(r is None for r in design.residuals):
        raise InputValueError("the design has no residual for every agent (no uncertainty, "
                              "or a given perturbation destabilizes a loop)")
    period, _ = common_period(design.problem.S)
    if t_final is None:
        a = max(spectral_abscissa(design.observer_matrix),
                *[spectral_abscissa(robust_closed_loop(ag, g, im, design.feedback,
                                                       design.uncertainty.given_for(i)))
                  for i, (ag, g, im) in enumerate(zip(design.problem.agents, design.gains,
                                                      design.internal_models), start=1)])
        t_final = 12.0 / abs(a) + 2 * period
    traj = simulate_robust(design, perturbation="given", t_final=t_final, dt=dt, seed=seed,
                           w0=w0)
    mask = traj.t >= traj.t[-1] - period
    sim, comp, rel, dev = [], [], [], []
    for k, res in enumerate(design.residuals):
        ek = traj.e[mask, k] if traj.e.ndim == 3 else traj.e[mask][:, [k]]
        pred = traj.w[mask] @ res.R.T
        s = float(np.max(np.abs(ek)))
        c = float(np.max(np.abs(pred)))
        sim.append(s)
        comp.append(c)
        rel.append(abs(s - c) / c if c > 0 else abs(s))
        dev.append(float(np.max(np.abs(ek - pred))) / c if c > 0 else float(np.max(np.abs(ek))))
    return ResidualMatch(tuple(sim), tuple(comp), tuple(rel), tuple(dev), float(t_final),
                         tolerance, traj)
