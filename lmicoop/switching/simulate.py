"""Simulation of the closed loop under switching topologies (thesis ch. 4 and 5).

The simulated system is the *original* loop: leader ``w' = S w``, agents (2.1), distributed
observers (4.2) (or the prior method's observer, see
:func:`lmicoop.switching.systems.prior_observer_matrices`), the control laws (4.3) or
(4.25)-(4.26).  Between switches the system is linear time-invariant and is propagated exactly
with ``scipy.linalg.expm`` (cached per mode and step length).

With a communication ``delay > 0`` the neighbours' estimates ``eta_j`` and the leader
measurements ``y_mi`` arrive ``delay`` seconds late; the delay-differential system is
discretised on a fixed step ``dt`` dividing the delay, exactly for the undelayed part and with
the delayed inputs held over each step (zero-order hold).  ``plant`` replaces the agents'
physics (``A, B, E``) by perturbed ones while the controller keeps the nominal model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ..corp.simulate import _LoopTrajectory
from ..errors import InputValueError
from ..validation import check_scalar

__all__ = ["SwitchedLoop", "SwitchedTrajectory", "simulate_switched", "loop_from_design"]


@dataclass(frozen=True)
class SwitchedLoop:
    """What the simulator needs: topology, gains per agent, ``mu`` and the feedback type.

    ``gains[i-1]`` holds ``K1``, ``K2``, ``G`` (and ``H`` for output feedback).
    """

    topology: object
    gains: tuple
    mu: float
    feedback: str = "state"


def loop_from_design(design) -> SwitchedLoop:
    """A :class:`SwitchedLoop` from a :class:`~lmicoop.switching.design.SwitchingDesign`."""
    return SwitchedLoop(design.topology, tuple(design.gains), design.mu, design.feedback)


@dataclass(frozen=True)
class SwitchedTrajectory(_LoopTrajectory):
    """Simulated switched closed loop: the fields of every loop trajectory (``t, w, x, e, eta,
    eta_error, feedback``; agents of equal order) with :meth:`final_ratio` and
    :meth:`tail_max`, and

    Attributes
    ----------
    xhat : (T, N, n) local state estimates (output feedback) or None
    V1 : (T,) ``|eta~|^2`` (Fig. 4.3)
    modes : list of the mode active at each sample
    observer : str
    """

    xhat: np.ndarray | None
    V1: np.ndarray
    modes: list
    observer: str


def _layout(top, feedback):
    N, q = top.N, top.q
    ns = [a.n for a in top.agents]
    nx = sum(ns)
    off_x = q
    off_eta = q + nx
    off_xh = off_eta + N * q
    n_tot = off_xh + (nx if feedback == "output" else 0)
    return N, q, ns, nx, off_x, off_eta, off_xh, n_tot


def _mode_matrices(loop: SwitchedLoop, k, observer: str, plant, split: bool):
    """``(A_loc, A_del)`` of the augmented state ``(w, x, eta[, xhat])`` in mode ``k``.

    Without ``split`` the delayed part is added to the local one (no delay).
    """
    top, gains, mu, fb = loop.topology, loop.gains, loop.mu, loop.feedback
    N, q, ns, nx, ox, oe, oh, n = _layout(top, fb)
    S = top.S
    Al = np.zeros((n, n))
    Ad = np.zeros((n, n))
    Al[:q, :q] = S
    cx = np.cumsum([0] + ns)
    g = top.graph(k)
    Adj = g.adjacency[1:, 1:]
    deg = Adj.sum(axis=1)
    a0 = g.leader_weights
    for i in range(N):
        ag = top.agents[i]
        pl = plant[i] if plant is not None else ag
        gi = gains[i]
        xi = slice(ox + cx[i], ox + cx[i + 1])
        ei = slice(oe + i * q, oe + (i + 1) * q)
        K1, K2 = np.asarray(gi["K1"]), np.asarray(gi["K2"])
        # plant
        Al[xi, xi] += pl.A
        Al[xi, :q] += pl.E
        Al[xi, ei] += pl.B @ K2
        if fb == "state":
            Al[xi, xi] += pl.B @ K1
        else:
            hi = slice(oh + cx[i], oh + cx[i + 1])
            Al[xi, hi] += pl.B @ K1
            H = np.asarray(gi["H"])
            # local observer (4.26) with the nominal model
            Al[hi, hi] += ag.A + ag.B @ K1 + H @ ag.Cx
            Al[hi, ei] += ag.B @ K2 + ag.E
            Al[hi, xi] += -H @ ag.Cx
        # distributed observer
        Al[ei, ei] += S - mu * deg[i] * np.eye(q)
        for j in range(N):
            if Adj[i, j] > 0:
                Ad[ei, oe + j * q: oe + (j + 1) * q] += mu * Adj[i, j] * np.eye(q)
        C = top.Cw_of(k, i + 1)
        if observer == "switching":
            Gi = np.asarray(gi["G"]) if gi.get("G") is not None else np.zeros((q, C.shape[0]))
            if C.size and Gi.size:
                GC = Gi @ C
                Al[ei, ei] -= mu * GC
                Ad[ei, :q] += mu * GC
        else:  # prior method: w^_i = C^+ y_mi fed as the leader state
            if a0[i] > 0:
                Pi = np.linalg.pinv(C) @ C if C.size and np.any(C != 0) else np.zeros((q, q))
                Al[ei, ei] -= mu * a0[i] * np.eye(q)
                Ad[ei, :q] += mu * a0[i] * Pi
    if not split:
        return Al + Ad, None
    return Al, Ad


def _outputs(loop, Z, plant):
    top, gains, fb = loop.topology, loop.gains, loop.feedback
    N, q, ns, nx, ox, oe, oh, n = _layout(top, fb)
    cx = np.cumsum([0] + ns)
    T = Z.shape[0]
    w = Z[:, :q]
    xs, es, etas, xh = [], [], [], []
    for i in range(N):
        ag = top.agents[i]
        pl = plant[i] if plant is not None else ag
        x = Z[:, ox + cx[i]: ox + cx[i + 1]]
        eta = Z[:, oe + i * q: oe + (i + 1) * q]
        K1, K2 = np.asarray(gains[i]["K1"]), np.asarray(gains[i]["K2"])
        if fb == "output":
            xhat = Z[:, oh + cx[i]: oh + cx[i + 1]]
            u = xhat @ K1.T + eta @ K2.T
            xh.append(xhat)
        else:
            u = x @ K1.T + eta @ K2.T
        e = x @ pl.C.T + u @ pl.D.T + w @ pl.F.T
        xs.append(x)
        es.append(e)
        etas.append(eta)
    same = len(set(ns)) == 1
    X = np.stack(xs, axis=1) if same else np.concatenate(xs, axis=1).reshape(T, N, -1)
    Eo = np.stack(es, axis=1)
    Et = np.stack(etas, axis=1)
    XH = (np.stack(xh, axis=1) if same else None) if fb == "output" else None
    return w, X, Eo, Et, XH


def simulate_switched(
    loop,
    signal,
    *,
    t_final: float,
    dt: float | None = None,
    w0=None,
    x0=None,
    eta0=None,
    xhat0=None,
    observer: str = "switching",
    delay: float = 0.0,
    plant=None,
) -> SwitchedTrajectory:
    """Simulate the switched closed loop.

    Parameters
    ----------
    loop : SwitchedLoop or SwitchingDesign
    signal : PeriodicSignal or SwitchingTimes
    t_final : float > 0
    dt : float, optional
        Output sampling step (default ``t_final / 2000``); with ``delay > 0`` also the
        integration step (must divide ``delay``).
    w0, x0, eta0, xhat0 : arrays, optional
        Initial leader state (default all ones), agent states (stacked, default 0), observer
        states (stacked ``N q``, default 0), local estimates (default 0).
    observer : {"switching", "prior"}
        The observer (4.2) or the prior method's ([41], [49], pseudo-inverse leader data).
    delay : float >= 0
        Communication delay of ``eta_j`` and ``y_mi``.
    plant : sequence of Agent, optional
        True plants (parameter errors); the controller keeps the nominal agents.

    Returns
    -------
    SwitchedTrajectory
    """
    from .topology import DwellTimeClass

    if not isinstance(loop, SwitchedLoop):
        loop = loop_from_design(loop)
    if observer not in ("switching", "prior"):
        raise InputValueError(f"observer must be 'switching' or 'prior', got {observer!r}")
    if isinstance(signal, DwellTimeClass):
        raise InputValueError("simulate a concrete signal (PeriodicSignal or SwitchingTimes), not "
                              "a dwell-time class")
    t_final = check_scalar(t_final, name="t_final", low=0.0, strict_low=True)
    delay = check_scalar(delay, name="delay", low=0.0)
    dt = t_final / 2000 if dt is None else check_scalar(dt, name="dt", low=0.0, strict_low=True)
    top = loop.topology
    N, q, ns, nx, ox, oe, oh, n = _layout(top, loop.feedback)
    if plant is not None:
        plant = tuple(plant)
        if len(plant) != N:
            raise InputValueError(f"plant must have one agent per agent ({N})")
    segs = signal.segments(t_final)
    top.require_modes({k for _, _, k in segs})
    z0 = np.zeros(n)
    z0[:q] = np.ones(q) if w0 is None else np.asarray(w0, float).ravel()
    if x0 is not None:
        z0[ox:ox + nx] = np.asarray(x0, float).ravel()
    if eta0 is not None:
        z0[oe:oe + N * q] = np.asarray(eta0, float).ravel()
    if xhat0 is not None and loop.feedback == "output":
        z0[oh:oh + nx] = np.asarray(xhat0, float).ravel()
    if delay == 0:
        t, Z, modes = _propagate_exact(loop, segs, z0, dt, t_final, observer, plant)
    else:
        t, Z, modes = _propagate_delayed(loop, signal, z0, dt, t_final, observer, plant, delay)
    w, X, Eo, Et, XH = _outputs(loop, Z, plant)
    err = Et - w[:, None, :]
    V1 = np.sum(err.reshape(len(t), -1) ** 2, axis=1)
    return SwitchedTrajectory(t=t, w=w, x=X, e=Eo, eta=Et, eta_error=err, feedback=loop.feedback,
                              xhat=XH, V1=V1, modes=modes, observer=observer)


def _propagate_exact(loop, segs, z0, dt, t_final, observer, plant):
    cache_A = {}
    cache_E = {}

    def A_of(k):
        if k not in cache_A:
            cache_A[k] = _mode_matrices(loop, k, observer, plant, split=False)[0]
        return cache_A[k]

    def step(k, h, z):
        if h <= 0:
            return z
        key = (k, round(h * 1e12))
        M = cache_E.get(key)
        if M is None:
            M = expm(A_of(k) * h)
            if len(cache_E) < 20000:
                cache_E[key] = M
        return M @ z

    ts = np.arange(0.0, t_final + 0.5 * dt, dt)
    Z = np.zeros((len(ts), len(z0)))
    modes = [None] * len(ts)
    z = z0.copy()
    tc = 0.0
    s = 0
    Z[0] = z
    modes[0] = segs[0][2]
    s = 1
    for _a, b, k in segs:
        while s < len(ts) and ts[s] <= b + 1e-12:
            z = step(k, ts[s] - tc, z)
            tc = ts[s]
            Z[s] = z
            modes[s] = k
            s += 1
        z = step(k, b - tc, z)
        tc = b
    return ts[:s], Z[:s], modes[:s]


def _propagate_delayed(loop, signal, z0, dt, t_final, observer, plant, delay):
    d = int(round(delay / dt))
    if d < 1 or abs(d * dt - delay) > 1e-9 * max(1.0, delay):
        raise InputValueError(f"dt = {dt:g} must divide the delay {delay:g}")
    n = len(z0)
    mats = {}

    def disc(k):
        if k not in mats:
            Al, Ad = _mode_matrices(loop, k, observer, plant, split=True)
            C = np.zeros((2 * n, 2 * n))
            C[:n, :n] = Al
            C[:n, n:] = np.eye(n)
            F = expm(C * dt)
            Phi, Gam = F[:n, :n], F[:n, n:]
            mats[k] = (Phi, Gam @ Ad)
        return mats[k]

    steps = int(round(t_final / dt))
    Z = np.zeros((steps + 1, n))
    Z[0] = z0
    modes = [signal.mode_at(0.0)]
    for s in range(steps):
        k = signal.mode_at(s * dt + 1e-12)
        Phi, Psi = disc(k)
        zd = Z[s - d] if s - d >= 0 else z0  # constant history before t = 0
        Z[s + 1] = Phi @ Z[s] + Psi @ zd
        modes.append(k)
    return np.arange(steps + 1) * dt, Z, modes
