"""Simulation of the CORP closed loop on a static digraph (Chapter 2).

The simulated system is the *original* closed loop (leader, agents, distributed
observers (2.4)-(2.5) and, for output feedback, local observers (2.24)), not the
error system the certificate speaks of; the trajectory is compared with the
certified envelope ``|e(t)| <= |C_c| kappa exp(-alpha t) |x_e(0)|``.  The system
is linear time-invariant, so it is propagated exactly on a uniform grid with the
matrix exponential (``scipy.linalg.expm``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import block_diag, expm

from ..errors import InputValueError
from ..validation import check_scalar

__all__ = ["Trajectory", "EnvelopeCheck", "simulate", "closed_loop_system", "ClosedLoopData"]


@dataclass(frozen=True)
class ClosedLoopData:
    """What the simulator needs, from a Design or from a Certificate alone."""

    S: np.ndarray
    agents: tuple  # per agent dict: A, B, C, D, E, F, Cw, Cx
    adjacency: np.ndarray
    gains: tuple  # per agent dict: K1, K2, G, H
    X: tuple  # regulator X_i
    mu: float
    feedback: str
    decay_rate: float
    kappa: float


@dataclass(frozen=True)
class EnvelopeCheck:
    """Simulation against the certificate: ``ok`` iff both checks pass."""

    envelope_ok: bool
    max_ratio: float  # max_t |e(t)| / envelope(t); <= 1 means inside
    final_relative: float  # |e(T)| / max_t |e(t)|
    final_ok: bool
    tolerance: float

    @property
    def ok(self) -> bool:
        return self.envelope_ok and self.final_ok

    def __str__(self) -> str:
        return (f"envelope {'OK' if self.envelope_ok else 'VIOLATED'} (max |e|/envelope = "
                f"{self.max_ratio:.3g}); final |e(T)|/max|e| = {self.final_relative:.3g} "
                f"({'OK' if self.final_ok else 'above'} {self.tolerance:g})")


@dataclass(frozen=True)
class _LoopTrajectory:
    """What every simulated leader-follower loop records (the rooms' trajectories extend it).

    Attributes
    ----------
    t : (T,) times
    w : (T, q) leader state
    x : agent states, (T, N, n) for agents of equal order
    e : (T, N, p) regulated errors ``e_i``
    eta : (T, N, q) observer states
    eta_error : (T, N, q) ``eta_i - w``
    feedback : {"state", "output"}
    """

    t: np.ndarray
    w: np.ndarray
    x: np.ndarray
    e: np.ndarray
    eta: np.ndarray
    eta_error: np.ndarray
    feedback: str

    def final_ratio(self, fraction: float = 0.1) -> float:
        """``max |e|`` over the last ``fraction`` of the horizon / ``max |e|`` overall."""
        en = np.linalg.norm(self.e.reshape(len(self.t), -1), axis=1)
        k = max(1, int(len(self.t) * (1 - fraction)))
        top = float(np.max(en)) or 1.0
        return float(np.max(en[k:])) / top

    def tail_max(self, fraction: float = 0.25) -> np.ndarray:
        """Per agent ``max |e_i|`` over the last ``fraction`` of the horizon."""
        k = max(1, int(len(self.t) * (1 - fraction)))
        return np.max(np.abs(self.e[k:].reshape(len(self.t) - k, self.e.shape[1], -1)),
                      axis=(0, 2))


@dataclass(frozen=True)
class Trajectory(_LoopTrajectory):
    """Simulated closed loop: the fields of every loop trajectory (``t, w, x, e, eta,
    eta_error, feedback``; ``x`` is ``(T, N, n)`` for agents of equal ``n``, else
    ``(T, sum n_i)``), and

    Attributes
    ----------
    envelope : (T,) certified bound on ``|e(t)|`` (stacked over agents)
    check : EnvelopeCheck
    """

    envelope: np.ndarray
    check: EnvelopeCheck


def _initial_states(rng: np.random.Generator):
    """``ic(value, size, name)``: a given initial state (checked) or a standard normal draw."""
    def ic(val, size, name):
        if val is None:
            return rng.standard_normal(size)
        v = np.asarray(val, dtype=float).ravel()
        if v.size != size or not np.all(np.isfinite(v)):
            raise InputValueError(f"{name} must be {size} finite numbers")
        return v
    return ic


def _propagate(Z: np.ndarray, z0: np.ndarray, dt: float, steps: int):
    """Exact samples ``z(k dt) = expm(Z dt)^k z0`` of ``z' = Z z``: ``(t, rows)``."""
    Phi = expm(Z * dt)
    Zs = np.empty((steps + 1, Z.shape[0]))
    Zs[0] = z0
    for k in range(steps):
        Zs[k + 1] = Phi @ Zs[k]
    return np.arange(steps + 1) * dt, Zs


def _from_design(design) -> ClosedLoopData:
    p = design.problem
    ags = tuple(dict(A=a.A, B=a.B, C=a.C, D=a.D, E=a.E, F=a.F, Cw=a.Cw, Cx=a.Cx)
                for a in p.agents)
    return ClosedLoopData(p.S, ags, p.graph.adjacency, design.gains,
                          tuple(r.X for r in design.regulator), design.mu, design.feedback,
                          design.decay_rate, design.kappa)


def _from_certificate(cert) -> ClosedLoopData:
    if not cert.kind.startswith("corp-static-"):
        raise InputValueError(f"cannot simulate a certificate of kind {cert.kind!r} here")
    feedback = cert.kind.rsplit("-", 1)[1]
    N = int(cert.problem["N"])
    q = int(cert.problem["q"])
    m = cert.matrix
    ags, gains, X = [], [], []
    for i in range(1, N + 1):
        has = f"Cw_{i}" in cert.matrices
        ags.append(dict(A=m(f"A_{i}"), B=m(f"B_{i}"), C=m(f"C_{i}"), D=m(f"D_{i}"),
                        E=m(f"E_{i}"), F=m(f"F_{i}"),
                        Cw=m(f"Cw_{i}") if has else np.zeros((0, q)),
                        Cx=m(f"Cx_{i}") if feedback == "output" else None))
        g = {"K1": m(f"K1_{i}"), "K2": m(f"K2_{i}"),
             "G": m(f"G_{i}") if has else np.zeros((q, 0))}
        if feedback == "output":
            g["H"] = m(f"H_{i}")
        gains.append(g)
        X.append(m(f"X_{i}"))
    vals = cert.claim("closed_loop_hurwitz").values
    from ..verification.numbers import parse_number

    return ClosedLoopData(m("S"), tuple(ags), m("Adj"), tuple(gains), tuple(X),
                          float(m("mu")[0, 0]), feedback, float(parse_number(vals["decay_rate"])),
                          float(parse_number(vals["kappa"])))


def add_observer_rows(Z, k, W, es, S, adj, mu, G, Cw) -> None:
    """Add the distributed observer (2.4)/(2.5) of agent ``k`` (0-based) to ``Z`` in place.

    ``eta_k' = S eta_k + mu (sum_j a_kj (eta_j - eta_k) + a_k0 G_k (Cw_k w - Cw_k eta_k))``;
    ``W`` is the slice of ``w`` and ``es[j]`` the slice of ``eta_j`` in the state.
    """
    q = S.shape[0]
    Z[es[k], es[k]] += S
    for j in range(1, adj.shape[0]):
        aij = adj[k + 1, j]
        if aij:
            Z[es[k], es[j - 1]] += mu * aij * np.eye(q)
            Z[es[k], es[k]] -= mu * aij * np.eye(q)
    a0 = adj[k + 1, 0]
    if a0 and Cw.shape[0]:
        GC = G @ Cw
        Z[es[k], W] += mu * a0 * GC
        Z[es[k], es[k]] -= mu * a0 * GC


def closed_loop_system(data: ClosedLoopData):
    """Big LTI matrix of ``z = col(w, x_1..N, eta_1..N[, xhat_1..N])`` and the output map of e."""
    S, ags, G, adj, mu = data.S, data.agents, data.gains, data.adjacency, data.mu
    q, N = S.shape[0], len(ags)
    ns = [a["A"].shape[0] for a in ags]
    nx = sum(ns)
    out = data.feedback == "output"
    dim = q + nx + N * q + (nx if out else 0)
    Z = np.zeros((dim, dim))
    ix = np.cumsum([0] + ns)
    xs = [slice(q + ix[k], q + ix[k + 1]) for k in range(N)]
    es = [slice(q + nx + k * q, q + nx + (k + 1) * q) for k in range(N)]
    hs = [slice(q + nx + N * q + ix[k], q + nx + N * q + ix[k + 1]) for k in range(N)] if out \
        else None
    W = slice(0, q)
    Z[W, W] = S
    Ce = np.zeros((sum(a["C"].shape[0] for a in ags), dim))
    r = 0
    for k, (a, g) in enumerate(zip(ags, G)):
        # u_k = K1 x (or xhat) + K2 eta
        ucol = hs[k] if out else xs[k]
        Z[xs[k], xs[k]] += a["A"]
        Z[xs[k], ucol] += a["B"] @ g["K1"]
        Z[xs[k], es[k]] += a["B"] @ g["K2"]
        Z[xs[k], W] += a["E"]
        p = a["C"].shape[0]
        Ce[r:r + p, xs[k]] += a["C"]
        Ce[r:r + p, ucol] += a["D"] @ g["K1"]
        Ce[r:r + p, es[k]] += a["D"] @ g["K2"]
        Ce[r:r + p, W] += a["F"]
        r += p
        add_observer_rows(Z, k, W, es, S, adj, mu, g["G"], a["Cw"])
        if out:
            # xhat' = A xhat + B u + E eta + H (Cx xhat - Cx x)
            H, Cx = g["H"], a["Cx"]
            Z[hs[k], hs[k]] += a["A"] + a["B"] @ g["K1"] + H @ Cx
            Z[hs[k], es[k]] += a["B"] @ g["K2"] + a["E"]
            Z[hs[k], xs[k]] -= H @ Cx
    return Z, Ce, (W, xs, es, hs)


def _regulated_output_norm_bound(data: ClosedLoopData) -> float:
    G, ags = data.gains, data.agents
    CDK = block_diag(*[a["C"] + a["D"] @ g["K1"] for a, g in zip(ags, G)])
    DK2 = block_diag(*[a["D"] @ g["K2"] for a, g in zip(ags, G)])
    parts = [CDK] + ([block_diag(*[a["D"] @ g["K1"] for a, g in zip(ags, G)])]
                     if data.feedback == "output" else []) + [DK2]
    return float(np.linalg.norm(np.hstack(parts), 2)) * (1 + 1e-9)


def simulate(source, *, t_final: float = 30.0, dt: float = 0.01, w0=None, x0=None, eta0=None,
             xhat0=None, seed: int = 0, tolerance: float = 1e-6) -> Trajectory:
    """Simulate the closed loop of a :class:`~lmicoop.Design` or a CORP certificate.

    Parameters
    ----------
    source : Design or Certificate
    t_final, dt : float
        Horizon and sample step (the propagation is exact at the samples).
    w0, x0, eta0, xhat0 : array_like, optional
        Initial conditions; defaults: ``w0 = 1``, others standard normal (``seed``).
    tolerance : float
        The final regulated error must be below ``tolerance`` relative to its maximum.

    Returns
    -------
    Trajectory
        With ``check``: whether the error stays under the certified envelope.
    """
    from ..certificate import Certificate

    data = _from_certificate(source) if isinstance(source, Certificate) else _from_design(source)
    t_final = check_scalar(t_final, name="t_final", low=0.0, strict_low=True)
    dt = check_scalar(dt, name="dt", low=0.0, strict_low=True)
    steps = int(np.ceil(t_final / dt))
    if steps > 2_000_000:
        raise InputValueError(f"t_final/dt gives {steps} steps; use a larger dt")
    Z, Ce, (W, xs, es, hs) = closed_loop_system(data)
    q, N = data.S.shape[0], len(data.agents)
    nx = sum(a["A"].shape[0] for a in data.agents)
    _ic = _initial_states(np.random.default_rng(seed))
    z0 = np.zeros(Z.shape[0])
    z0[W] = np.ones(q) if w0 is None else _ic(w0, q, "w0")
    z0[q:q + nx] = _ic(x0, nx, "x0")
    z0[q + nx:q + nx + N * q] = _ic(eta0, N * q, "eta0")
    if hs is not None:
        z0[q + nx + N * q:] = _ic(xhat0, nx, "xhat0")
    t, Zs = _propagate(Z, z0, dt, steps)
    e_all = Zs @ Ce.T
    w = Zs[:, W]
    eta = np.stack([Zs[:, s] for s in es], axis=1)
    eta_err = eta - w[:, None, :]
    ps = [a["C"].shape[0] for a in data.agents]
    same_n = len({a["A"].shape[0] for a in data.agents}) == 1
    x = np.stack([Zs[:, s] for s in xs], axis=1) if same_n else Zs[:, q:q + nx]
    e = e_all.reshape(len(t), N, ps[0]) if len(set(ps)) == 1 else e_all
    # certified envelope from x_e(0) in error coordinates
    xe_parts = [z0[xs[k]] - data.X[k] @ z0[W] for k in range(N)]
    if hs is not None:
        xe_parts += [z0[hs[k]] - z0[xs[k]] for k in range(N)]
    xe_parts += [z0[es[k]] - z0[W] for k in range(N)]
    xe0 = np.linalg.norm(np.concatenate(xe_parts))
    env = _regulated_output_norm_bound(data) * data.kappa * np.exp(-data.decay_rate * t) * xe0
    en = np.linalg.norm(e_all, axis=1)
    ratio = float(np.max(en / np.maximum(env, 1e-300)))
    peak = float(np.max(en))
    final_rel = float(en[-1] / peak) if peak > 0 else 0.0
    chk = EnvelopeCheck(envelope_ok=ratio <= 1.0, max_ratio=ratio, final_relative=final_rel,
                        final_ok=final_rel <= tolerance, tolerance=tolerance)
    return Trajectory(t=t, w=w, x=x, e=e, eta=eta, eta_error=eta_err, envelope=env, check=chk,
                      feedback=data.feedback)
