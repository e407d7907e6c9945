"""Vectorised simulation of N agents with sparse coupling (Chapter 2 closed loop at scale).

The *original* closed loop is simulated (leader (2.2), agents (2.1), distributed
observers (2.4)-(2.5), control (2.8) or (2.23) with local observers (2.24)), all agents
of one type at once (NumPy arrays ``(N_t, n_t)``), the observer coupling by one sparse
product with the follower Laplacian per stage.  Fixed-step classical Runge-Kutta (RK4).

One constant communication delay ``tau`` (method of steps with a history buffer)::

    eta_i' = S eta_i + mu ( sum_j a_ij (eta_j(t - tau) - eta_i(t - tau))
                            + a_i0 G_i (y_mi(t - tau) - Cw_i eta_i(t - tau)) )

(every received or compared quantity delayed by ``tau``; the history before ``t = 0``
is the constant initial value; stage values between stored steps are interpolated
linearly, ``dt`` is adjusted so that ``tau`` is a multiple of it).  The certificates
of :mod:`lmicoop.scale` speak of ``tau = 0`` only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputValueError
from ..validation import check_scalar

__all__ = ["VectorTrajectory", "simulate_large", "simulate_network"]


@dataclass(frozen=True)
class VectorTrajectory:
    """Recorded trajectory of a vectorised simulation.

    Attributes
    ----------
    t : (T,) record times
    e : (T, N, p) regulated errors (agents of equal p) or None
    e_norm : (T,) ``|e(t)|`` stacked over agents
    xe_norm : (T,) ``|x_e(t)|``, the error state of (2.16) (``x~ = x - X w``, ``eta~``, ...)
    eta_error_norm : (T,) ``|eta(t) - 1 ⊗ w(t)|``
    envelope : (T,) certified bound ``kappa exp(-rate t) |x_e(0)|`` on ``|x_e(t)|`` (or None)
    max_ratio : float
        ``max_t |x_e(t)| / envelope(t)`` (<= 1 means inside the certified envelope).
    delay : float
    dt : float
    """

    t: np.ndarray
    e: np.ndarray | None
    e_norm: np.ndarray
    xe_norm: np.ndarray
    eta_error_norm: np.ndarray
    envelope: np.ndarray | None
    max_ratio: float
    delay: float
    dt: float

    @property
    def envelope_ok(self) -> bool:
        """Trajectory inside the certified envelope (1e-6 relative slack for the integrator)."""
        return self.envelope is None or self.max_ratio <= 1.0 + 1e-6

    def __repr__(self) -> str:
        return (f"VectorTrajectory(T={self.t[-1]:g}, steps dt={self.dt:g}, delay={self.delay:g}, "
                f"|e(T)|={self.e_norm[-1]:.3g}, max |x_e|/envelope={self.max_ratio:.3g})")


def simulate_large(design, *, t_final: float = 50.0, dt: float = 0.02, delay: float = 0.0,
                   seed: int | None = 0, w0=None, scale: float = 1.0, record_dt: float = 0.1,
                   record_e: bool = True) -> VectorTrajectory:
    """Simulate a :class:`~lmicoop.scale.LargeDesign` (random initial states from ``seed``).

    Parameters
    ----------
    design : LargeDesign
    t_final, dt : float
    delay : float
        One constant communication delay (0: none).
    seed : int
        Agent and observer initial states are standard normal times ``scale``.
    w0 : array_like, optional
        Leader initial state (default ``[1, 0, 1, 0, ...]``).
    record_dt : float
    record_e : bool
        Keep the per-agent errors ``e`` (memory ``T N p``).
    """
    p = design.problem
    env = None
    if delay == 0.0:
        env = (design.kappa, design.envelope_rate)
    return simulate_network(p, design.type_gains, design.mu, design.feedback,
                            regulator=design.regulator, t_final=t_final, dt=dt, delay=delay,
                            seed=seed, w0=w0, scale=scale, record_dt=record_dt,
                            record_e=record_e, envelope=env)


def simulate_network(problem, type_gains, mu: float, feedback: str = "state", *, regulator,
                     t_final: float = 50.0, dt: float = 0.02, delay: float = 0.0,
                     seed: int | None = 0, w0=None, scale: float = 1.0, record_dt: float = 0.1,
                     record_e: bool = True, envelope=None, x0=None, eta0=None
                     ) -> VectorTrajectory:
    """Vectorised RK4 simulation of a :class:`~lmicoop.scale.LargeCORP` with per-type gains.

    ``envelope = (kappa, rate)`` adds the certified envelope on ``|x_e(t)|``; ``x0``
    (``N x n``, agents of equal ``n``) and ``eta0`` (``N x q``) override the random
    initial states.
    """
    from .problem import as_large

    p = as_large(problem)
    t_final = check_scalar(t_final, name="t_final", low=0.0, strict_low=True)
    dt = check_scalar(dt, name="dt", low=0.0, strict_low=True)
    delay = check_scalar(delay, name="delay", low=0.0)
    record_dt = check_scalar(record_dt, name="record_dt", low=0.0, strict_low=True)
    if feedback not in ("state", "output"):
        raise InputValueError(f"feedback must be 'state' or 'output', got {feedback!r}")
    if delay > 0:
        m = max(1, math.ceil(delay / dt - 1e-9))
        dt = delay / m
    else:
        m = 0
    N, q, S = p.N, p.q, p.S
    rng = np.random.default_rng(seed)
    w = np.asarray(w0, dtype=float).ravel() if w0 is not None else \
        np.array([1.0 if k % 2 == 0 else 0.0 for k in range(q)])
    if w.size != q:
        raise InputValueError(f"w0 must have {q} entries")
    groups = []
    for t in sorted(set(p.type_of.tolist())):
        idx = np.flatnonzero(p.type_of == t)
        ag, g = p.types[t], type_gains[t]
        gc = (g["G"] @ ag.Cw) if ag.measures_leader else None
        groups.append(dict(idx=idx, ag=ag, g=g, GCw=gc, X=regulator[t].X))
    Lf = p.follower_laplacian.tocsr()
    a0 = p.leader_weights
    x = {k: scale * rng.standard_normal((gr["idx"].size, gr["ag"].n)) for k, gr in
         enumerate(groups)}
    xh = {k: np.zeros_like(v) for k, v in x.items()} if feedback == "output" else None
    eta = scale * rng.standard_normal((N, q))
    if x0 is not None:
        X0 = np.asarray(x0, dtype=float)
        for k, gr in enumerate(groups):
            x[k] = X0[gr["idx"]].reshape(gr["idx"].size, gr["ag"].n).copy()
    if eta0 is not None:
        eta = np.asarray(eta0, dtype=float).reshape(N, q).copy()

    def pack(w, x, xh, eta):
        parts = [w, eta.ravel()] + [x[k].ravel() for k in range(len(groups))]
        if xh is not None:
            parts += [xh[k].ravel() for k in range(len(groups))]
        return np.concatenate(parts)

    sizes = [gr["idx"].size * gr["ag"].n for gr in groups]

    def unpack(z):
        w = z[:q]
        eta = z[q:q + N * q].reshape(N, q)
        off = q + N * q
        x = {}
        for k, gr in enumerate(groups):
            x[k] = z[off:off + sizes[k]].reshape(gr["idx"].size, gr["ag"].n)
            off += sizes[k]
        xh = None
        if feedback == "output":
            xh = {}
            for k, gr in enumerate(groups):
                xh[k] = z[off:off + sizes[k]].reshape(gr["idx"].size, gr["ag"].n)
                off += sizes[k]
        return w, x, xh, eta

    def rhs(z, zd):
        """zd: the delayed state (or z itself without delay)."""
        w, x, xh, eta = unpack(z)
        wd, _, _, etad = unpack(zd)
        dw = S @ w
        # observer (2.4)-(2.5): delayed relative information
        coup = -(Lf @ etad)
        deta = eta @ S.T + mu * coup
        dx, dxh = {}, ({} if feedback == "output" else None)
        for k, gr in enumerate(groups):
            idx, ag, g = gr["idx"], gr["ag"], gr["g"]
            if gr["GCw"] is not None:
                err = (wd[None, :] - etad[idx]) @ gr["GCw"].T
                deta[idx] += mu * a0[idx, None] * err
            xs = x[k] if feedback == "state" else xh[k]
            u = xs @ g["K1"].T + eta[idx] @ g["K2"].T
            dx[k] = x[k] @ ag.A.T + u @ ag.B.T + w[None, :] @ ag.E.T
            if feedback == "output":
                y = x[k] @ ag.Cx.T
                dxh[k] = xh[k] @ ag.A.T + u @ ag.B.T + eta[idx] @ ag.E.T + \
                    (xh[k] @ ag.Cx.T - y) @ g["H"].T
        return pack(dw, dx, dxh, deta)

    z = pack(w, x, xh, eta)
    steps = int(math.ceil(t_final / dt - 1e-9))
    rec_every = max(1, int(round(record_dt / dt)))
    hist = None
    if m:
        hist = np.empty((m + 1, z.size))
        hist[:] = z  # constant initial function
    rec_t, rec_e, rec_en, rec_xe, rec_eta = [], [], [], [], []

    def record(tt, z):
        w, x, xh, eta = unpack(z)
        es, xe2 = [], float(np.sum((eta - w[None, :]) ** 2))
        e_full = None
        for k, gr in enumerate(groups):
            ag, g = gr["ag"], gr["g"]
            xs = x[k] if feedback == "state" else xh[k]
            u = xs @ g["K1"].T + eta[gr["idx"]] @ g["K2"].T
            ek = x[k] @ ag.C.T + u @ ag.D.T + w[None, :] @ ag.F.T
            es.append((gr["idx"], ek))
            xt = x[k] - w[None, :] @ gr["X"].T
            xe2 += float(np.sum(xt ** 2))
            if feedback == "output":
                xe2 += float(np.sum((xh[k] - x[k]) ** 2))
        ps = {ek.shape[1] for _, ek in es}
        if record_e and len(ps) == 1:
            e_full = np.empty((N, ps.pop()))
            for idx, ek in es:
                e_full[idx] = ek
        rec_t.append(tt)
        rec_e.append(e_full)
        rec_en.append(math.sqrt(sum(float(np.sum(ek ** 2)) for _, ek in es)))
        rec_xe.append(math.sqrt(xe2))
        rec_eta.append(float(np.linalg.norm(eta - w[None, :])))

    record(0.0, z)
    for k in range(steps):
        if m:
            zd0 = hist[k % (m + 1)]                 # z(t - tau)
            zd1 = hist[(k + 1) % (m + 1)] if m > 1 else z  # z(t - tau + dt)
            zdh = 0.5 * (zd0 + zd1)
            k1 = rhs(z, zd0)
            k2 = rhs(z + 0.5 * dt * k1, zdh)
            k3 = rhs(z + 0.5 * dt * k2, zdh)
            k4 = rhs(z + dt * k3, zd1)
        else:
            k1 = rhs(z, z)
            z2 = z + 0.5 * dt * k1
            k2 = rhs(z2, z2)
            z3 = z + 0.5 * dt * k2
            k3 = rhs(z3, z3)
            z4 = z + dt * k3
            k4 = rhs(z4, z4)
        z = z + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        if m:
            hist[k % (m + 1)] = z  # slot of t - tau becomes z(t + dt)
        if not np.all(np.isfinite(z)):
            raise InputValueError(f"the simulation diverged at t = {(k + 1) * dt:g} (dt too "
                                  "large for these gains?)")
        if (k + 1) % rec_every == 0 or k + 1 == steps:
            record((k + 1) * dt, z)
    t = np.array(rec_t)
    xe = np.array(rec_xe)
    env = None
    ratio = float("nan")
    if envelope is not None:
        kappa, rate = envelope
        env = kappa * np.exp(-rate * t) * xe[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(env > 0, xe / env, 0.0)
        ratio = float(np.max(r))
    e = None
    if record_e and all(v is not None for v in rec_e):
        e = np.array(rec_e)
    return VectorTrajectory(t=t, e=e, e_norm=np.array(rec_en), xe_norm=xe,
                            eta_error_norm=np.array(rec_eta), envelope=env, max_ratio=ratio,
                            delay=delay, dt=dt)

