"""Fixed-step simulation of linear delay systems (method of steps with RK4).

``x' = A0 x + sum_k A_k x(t - tau_k(t))`` is integrated with the classical
fourth-order Runge–Kutta scheme on a uniform grid.  Delayed values are read
from a history buffer of the computed grid values: cubic Hermite interpolation
with the stored derivatives (default) or linear interpolation; for
``t - tau <= 0`` the initial history function is used.  When a delay is
shorter than the current step the value is extrapolated from the step start
(first order).  Simulation is a sanity check, never a proof.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from ..errors import DimensionError, InputValueError
from ..validation import check_options, check_scalar
from .systems import DelaySystem

__all__ = ["DelayTrajectory", "simulate_delay"]

#: Refuse simulations with more steps than this (keeps mistakes cheap).
MAX_STEPS = 5_000_000


class DelayTrajectory(NamedTuple):
    """Simulated trajectory: ``t`` (``(T,)``) and ``x`` (``(T, n)``)."""

    t: np.ndarray
    x: np.ndarray


def _delay_functions(system: DelaySystem, h, delays) -> list[Callable[[float], float]]:
    if delays is None:
        if h is None:
            raise InputValueError("give the delay scale h (constant delays r_k h) or delays=")
        h = check_scalar(h, name="h", low=0.0)
        return [(lambda t, v=r * h: v) for r in system.ratios]
    if h is not None:
        raise InputValueError("give either h or delays=, not both")
    if not isinstance(delays, Sequence) or isinstance(delays, str):
        raise InputValueError("delays must be a sequence of numbers or functions tau_k(t)")
    if len(delays) != system.K:
        raise DimensionError(f"the system has {system.K} delayed terms but {len(delays)} delays")
    out = []
    for k, d in enumerate(delays, start=1):
        if callable(d):
            out.append(d)
        else:
            v = check_scalar(d, name=f"delay tau_{k}", low=0.0)
            out.append(lambda t, v=v: v)
    return out


def simulate_delay(
    system: DelaySystem,
    *,
    t_final: float,
    dt: float,
    h: float | None = None,
    delays=None,
    x0=None,
    history: Callable[[float], np.ndarray] | None = None,
    interpolation: str = "hermite",
    **unknown,
) -> DelayTrajectory:
    """Simulate ``x' = A0 x + sum_k A_k x(t - tau_k(t))`` on ``[0, t_final]``.

    Parameters
    ----------
    system : DelaySystem
    t_final, dt : float
        Horizon and step (the step is shrunk so that ``t_final`` is a grid point).
    h : float, optional
        Constant delays ``tau_k = r_k h``.
    delays : sequence, optional
        Instead of ``h``: per delayed term a number or a function ``tau_k(t) >= 0``.
    x0 : array_like, optional
        Constant initial history ``x(theta) = x0``, ``theta <= 0``.
    history : callable, optional
        Initial history ``theta -> x(theta)`` for ``theta <= 0`` (instead of ``x0``).
    interpolation : {"hermite", "linear"}
        How delayed values between grid points are read.

    Returns
    -------
    DelayTrajectory
        Named tuple ``(t, x)``.

    Examples
    --------
    >>> from lmicoop.delay.systems import DelaySystem
    >>> sys = DelaySystem([[-1.0]], [[[-0.5]]])
    >>> t, x = simulate_delay(sys, h=1.0, x0=[1.0], t_final=5.0, dt=0.01)
    >>> x.shape
    (501, 1)
    """
    check_options(unknown, (), where="simulate_delay")
    if not isinstance(system, DelaySystem):
        raise InputValueError(f"expected a DelaySystem, got {type(system).__name__}")
    taus = _delay_functions(system, h, delays)
    t_final = check_scalar(t_final, name="t_final", low=0.0, strict_low=True)
    dt = check_scalar(dt, name="dt", low=0.0, strict_low=True)
    if interpolation not in ("hermite", "linear"):
        raise InputValueError(f'interpolation must be "hermite" or "linear", got {interpolation!r}')
    nsteps = max(1, math.ceil(t_final / dt - 1e-9))
    if nsteps > MAX_STEPS:
        raise InputValueError(f"{nsteps} steps exceed the limit {MAX_STEPS}; increase dt")
    dt = t_final / nsteps
    n = system.n
    if (x0 is None) == (history is None):
        raise InputValueError("give exactly one of x0 (constant history) and history")
    if history is None:
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (n,):
            raise DimensionError(f"x0 has {x0.size} entries; the system has n = {n}")
        if not np.all(np.isfinite(x0)):
            raise InputValueError("x0 has non-finite entries")
        x0c = x0.copy()

        def hist(theta):
            return x0c
    else:
        if not callable(history):
            raise InputValueError("history must be a function theta -> x(theta)")

        def hist(theta):
            v = np.asarray(history(theta), dtype=float).reshape(-1)
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise InputValueError(f"history({theta}) is not a finite vector of length {n}")
            return v

    A0 = system.A0
    Ad = system.Ad
    X = np.zeros((nsteps + 1, n))
    F = np.zeros((nsteps + 1, n))
    X[0] = hist(0.0)
    hermite = interpolation == "hermite"

    def value(tq, cur, xc, fc):
        if tq <= 0.0:
            return hist(tq)
        tc = cur * dt
        if tq >= tc:
            return xc + (tq - tc) * fc
        i = min(int(tq / dt), cur - 1)
        s = tq / dt - i
        if not hermite:
            return (1 - s) * X[i] + s * X[i + 1]
        s2, s3 = s * s, s * s * s
        return ((2 * s3 - 3 * s2 + 1) * X[i] + (s3 - 2 * s2 + s) * dt * F[i]
                + (-2 * s3 + 3 * s2) * X[i + 1] + (s3 - s2) * dt * F[i + 1])

    def rhs(t, x, cur, xc, fc):
        out = A0 @ x
        for A, tau in zip(Ad, taus):
            d = float(tau(t))
            if not (d >= 0.0 and np.isfinite(d)):
                raise InputValueError(f"delay value {d} at t = {t} is not finite and >= 0")
            out = out + A @ value(t - d, cur, xc, fc)
        return out

    for cur in range(nsteps):
        t = cur * dt
        x = X[cur]
        k1 = rhs(t, x, cur, x, np.zeros(n))
        F[cur] = k1
        k2 = rhs(t + 0.5 * dt, x + 0.5 * dt * k1, cur, x, k1)
        k3 = rhs(t + 0.5 * dt, x + 0.5 * dt * k2, cur, x, k1)
        k4 = rhs(t + dt, x + dt * k3, cur, x, k1)
        X[cur + 1] = x + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.isfinite(X[cur + 1])):
            raise InputValueError(f"the simulation diverged to non-finite values at t = {t + dt}")
    F[nsteps] = rhs(nsteps * dt, X[nsteps], nsteps, X[nsteps], np.zeros(n))
    return DelayTrajectory(np.linspace(0.0, t_final, nsteps + 1), X)
