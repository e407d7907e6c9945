"""Large-signal model of the islanded microgrid (8.2)-(8.19) with delayed secondary control.

Per DG ``i`` (own ``(d-q)_i`` frame rotating at ``omega_i``), 15 states::

    delta, P, Q,                 angle (8.2), power filters (8.8)
    phi_d, phi_q, gamma_d, gamma_q   inner PI voltage / current controllers
    I_Ld, I_Lq, V_od, V_oq,      LC filter (8.9)-(8.12)
    I_od, I_oq,                  coupling inductor (8.13)-(8.14)
    V_n, omega_n                 secondary set points (8.21)-(8.22)

and in the common ``(D-Q)`` frame (DG 1's, ``omega_com = omega_1``) the line and
load currents (8.16)-(8.19).  Droop (8.3)/(8.5): ``omega_i = omega_ni - mP_i P_i``,
``V*_odi = V_ni - nQ_i Q_i``, ``V*_oqi = 0``; the inner loops make ``V_odi``
track ``V*_odi`` (the thesis's (8.6) idealises them away, we keep them).  Frames are
related by (8.7), ``x_DQ = T(delta_i) x_dq``.

Bus voltages: every branch at a bus is inductive, so Kirchhoff's current law
``B I = 0`` (``B`` bus-branch incidence) is kept by choosing ``V_b`` so that
``d/dt (B I) = -kappa B I``: a linear solve with the constant matrix
``B L^{-1} B^T`` (no virtual resistors, no extra stiffness).

Secondary control (:class:`SecondaryControl`), measured signals ``V_odj``,
``omega_j`` and ``mP_j P_j`` are received with the delays of a
:class:`~lmicoop.microgrid.comm.DelayTable`:

``V_ni' = u_Vi + nQ_i Q_i'`` (8.21), ``u_Vi`` from (8.23) (``"known"``) or (8.46) (``"unknown"``);
``omega_ni' = u_wi + mP_i P_i'`` (8.22) with ``frequency_law="thesis"``, or
``omega_ni' = u_wi + u_Pi`` with ``frequency_law="sharing"`` (default), where
``u_Pi = c_P sum_j a_ij (mP_j P_j(t - tau_ij) - mP_i P_i(.))`` is the active-power
sharing term of Bidram et al. (IET GTD 2013, ref. [93] of the thesis).

Why the default is not (8.22) literally: (8.22) cancels the droop, so
``omega_i' = u_wi`` exactly and the DG angles ``delta_i = int (omega_i - omega_1)``
are set by the consensus transient alone; the active power then follows those
angles, not (8.4).  ``frequency_law="thesis"`` is kept to measure this
(docs/microgrid.md).

Integration: method of steps with a stiff-capable scipy solver (``BDF`` by
default) driven step by step.  Steps are no longer than the smallest positive
delay, so every delayed signal is read from the dense output of finished steps;
the solver is restarted at the delay table's switching times (the right-hand
side jumps there).
"""

from __future__ import annotations

import math
import time
from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import BDF, LSODA, RK45, Radau
from scipy.optimize import root

from ..errors import InputValueError, SolverError
from ..model import Digraph
from ..validation import check_options, check_scalar
from .comm import DelayTable, check_communication
from .params import MicrogridParams

__all__ = [
    "SecondaryControl",
    "MicrogridModel",
    "MicrogridTrajectory",
    "simulate_microgrid",
    "FREQUENCY_LAWS",
    "NDG",
]

#: States per DG.
NDG = 15
(DELTA, PP, QQ, PHID, PHIQ, GAMD, GAMQ, ILD, ILQ, VOD, VOQ, IOD, IOQ, VN, WN) = range(NDG)
FREQUENCY_LAWS = ("sharing", "thesis")
KAPPA = 50.0  # KCL drift damping (1/s)


@dataclass(frozen=True, eq=False)
class SecondaryControl:
    """Delayed distributed secondary control of Section 8.2 (voltage and frequency).

    Parameters
    ----------
    graph : Digraph
        Communication digraph (node 0 = reference), Assumption 8.2.1 checked.
    table : DelayTable
        Link delays (every link of ``graph`` must have a column).
    mu : float
        Low gain of (8.23)/(8.46) for voltage and frequency.
    protocol : {"known", "unknown"}
        (8.23)-(8.24) (self term delayed with the link) or (8.46) (self term undelayed).
    frequency_law : {"sharing", "thesis"}
        ``omega_ni' = u_wi + u_Pi`` (default) or (8.22) literally.
    c_P : float
        Gain of the power-sharing term (``"sharing"`` only), 1/s.
    t_on : float
        Time the secondary control is switched on (primary droop only before).
    """

    graph: Digraph
    table: DelayTable
    mu: float = 0.1153
    protocol: str = "unknown"
    frequency_law: str = "sharing"
    c_P: float = 1.0
    t_on: float = 0.0

    def __post_init__(self):
        check_communication(self.graph, self.table)
        object.__setattr__(self, "mu", check_scalar(self.mu, name="mu", low=0.0,
                                                    strict_low=True))
        if self.protocol not in ("known", "unknown"):
            raise InputValueError(f'protocol must be "known" or "unknown", got {self.protocol!r}')
        if self.frequency_law not in FREQUENCY_LAWS:
            raise InputValueError(f"frequency_law must be one of {FREQUENCY_LAWS}, got "
                                  f"{self.frequency_law!r}")
        object.__setattr__(self, "c_P", check_scalar(self.c_P, name="c_P", low=0.0))
        object.__setattr__(self, "t_on", check_scalar(self.t_on, name="t_on", low=0.0))

    @property
    def links(self) -> list[tuple[int, int]]:
        adj = self.graph.adjacency
        N = self.graph.N
        return [(i, j) for i in range(1, N + 1) for j in range(N + 1) if adj[i, j] > 0]


class MicrogridModel:
    """Right-hand side, steady states and outputs of the large-signal model."""

    def __init__(self, params: MicrogridParams):
        if not isinstance(params, MicrogridParams):
            raise InputValueError(f"expected MicrogridParams, got {type(params).__name__}")
        self.p = params
        N = params.N
        self.N = N
        g = lambda key: np.array([getattr(d, key) for d in params.dgs], dtype=float)  # noqa: E731
        (self.mP, self.nQ, self.Rf, self.Lf, self.Cf, self.Rc, self.Lc, self.wc, self.KPV,
         self.KIV, self.KPC, self.KIC, self.F, self.Vn0, self.wn0) = (
            g(k) for k in ("mP", "nQ", "Rf", "Lf", "Cf", "Rc", "Lc", "omega_c", "KPV", "KIV",
                           "KPC", "KIC", "F", "V_n", "omega_n"))
        self.w_nom = self.wn0.copy()  # decoupling frequency of the inner loops
        self.nl = len(params.lines)
        self.nd = len(params.loads)
        self.n_state = NDG * N + 2 * self.nl + 2 * self.nd
        # branches: couplers (N), lines, loads; incidence B (bus x branch)
        nb = N + self.nl + self.nd
        B = np.zeros((N, nb))
        Lb = np.zeros(nb)
        Rb = np.zeros(nb)
        for i in range(N):
            B[i, i] = 1.0
            Lb[i], Rb[i] = self.Lc[i], self.Rc[i]
        for k, ln in enumerate(params.lines):
            c = N + k
            B[ln.a - 1, c] = -1.0
            B[ln.b - 1, c] = 1.0
            Lb[c], Rb[c] = ln.L, ln.R
        for k, ld in enumerate(params.loads):
            c = N + self.nl + k
            B[ld.bus - 1, c] = -1.0
            Lb[c], Rb[c] = ld.L, ld.R
        self.B, self.Linv, self.Rb = B, 1.0 / Lb, Rb
        K = B @ np.diag(self.Linv) @ B.T
        self.Kinv = np.linalg.inv(K)
        self.BLinv = B * self.Linv  # B diag(1/L)
        self.i_line = slice(NDG * N, NDG * N + 2 * self.nl)
        self.i_load = slice(NDG * N + 2 * self.nl, self.n_state)

    # ------------------------------------------------------------------ helpers
    def dg(self, x: np.ndarray) -> np.ndarray:
        """DG states as an ``(N, 15)`` view (or ``(T, N, 15)`` for a trajectory)."""
        if x.ndim == 1:
            return x[: NDG * self.N].reshape(self.N, NDG)
        return x[:, : NDG * self.N].reshape(x.shape[0], self.N, NDG)

    def omega(self, X: np.ndarray) -> np.ndarray:
        """Inverter frequencies ``omega_i = omega_ni - mP_i P_i`` (rad/s)."""
        return X[..., WN] - self.mP * X[..., PP]

    def _bus(self, X, xl, xd, w_com):
        """Bus voltages (D, Q) and the common-frame coupler currents/voltages."""
        N = self.N
        c, s = np.cos(X[:, DELTA]), np.sin(X[:, DELTA])
        IoD = c * X[:, IOD] - s * X[:, IOQ]
        IoQ = s * X[:, IOD] + c * X[:, IOQ]
        VoD = c * X[:, VOD] - s * X[:, VOQ]
        VoQ = s * X[:, VOD] + c * X[:, VOQ]
        ID = np.concatenate([IoD, xl[0::2], xd[0::2]])
        IQ = np.concatenate([IoQ, xl[1::2], xd[1::2]])
        sD = np.zeros(ID.size)
        sQ = np.zeros(IQ.size)
        sD[:N], sQ[:N] = VoD, VoQ
        BID, BIQ = self.B @ ID, self.B @ IQ
        rhsD = self.BLinv @ (sD - self.Rb * ID) + w_com * BIQ + KAPPA * BID
        rhsQ = self.BLinv @ (sQ - self.Rb * IQ) - w_com * BID + KAPPA * BIQ
        return self.Kinv @ rhsD, self.Kinv @ rhsQ, ID, IQ, c, s

    def rhs(self, x: np.ndarray, uV: np.ndarray | None, uW: np.ndarray | None,
            law: str = "sharing") -> np.ndarray:
        """``x'`` given the secondary inputs ``uV`` (``u_Vi``) and ``uW`` (``u_wi`` or, for
        ``law="sharing"``, ``u_wi + u_Pi``); ``None``: primary control only."""
        N = self.N
        X = self.dg(x)
        xl = x[self.i_line]
        xd = x[self.i_load]
        d = np.empty_like(x)
        D = d[: NDG * N].reshape(N, NDG)
        P, Q = X[:, PP], X[:, QQ]
        w = X[:, WN] - self.mP * P
        w_com = w[0]
        VbD, VbQ, ID, IQ, c, s = self._bus(X, xl, xd, w_com)
        Vod, Voq, Iod, Ioq = X[:, VOD], X[:, VOQ], X[:, IOD], X[:, IOQ]
        ILd, ILq = X[:, ILD], X[:, ILQ]
        # bus voltage in the DG frame (T^{-1})
        Vbd = c * VbD + s * VbQ
        Vbq = -s * VbD + c * VbQ
        # droop (8.5) and inner loops
        Vref_d = X[:, VN] - self.nQ * Q
        evd, evq = Vref_d - Vod, -Voq
        ILd_ref = self.F * Iod - self.w_nom * self.Cf * Voq + self.KPV * evd + self.KIV * X[:, PHID]
        ILq_ref = self.F * Ioq + self.w_nom * self.Cf * Vod + self.KPV * evq + self.KIV * X[:, PHIQ]
        eid, eiq = ILd_ref - ILd, ILq_ref - ILq
        VId = -self.w_nom * self.Lf * ILq + self.KPC * eid + self.KIC * X[:, GAMD]
        VIq = self.w_nom * self.Lf * ILd + self.KPC * eiq + self.KIC * X[:, GAMQ]
        D[:, DELTA] = w - w_com
        dP = self.wc * (-P + Vod * Iod + Voq * Ioq)
        dQ = self.wc * (-Q + Voq * Iod - Vod * Ioq)
        D[:, PP], D[:, QQ] = dP, dQ
        D[:, PHID], D[:, PHIQ] = evd, evq
        D[:, GAMD], D[:, GAMQ] = eid, eiq
        D[:, ILD] = (-self.Rf * ILd + VId - Vod) / self.Lf + w * ILq
        D[:, ILQ] = (-self.Rf * ILq + VIq - Voq) / self.Lf - w * ILd
        D[:, VOD] = w * Voq + (ILd - Iod) / self.Cf
        D[:, VOQ] = -w * Vod + (ILq - Ioq) / self.Cf
        D[:, IOD] = (-self.Rc * Iod + Vod - Vbd) / self.Lc + w * Ioq
        D[:, IOQ] = (-self.Rc * Ioq + Voq - Vbq) / self.Lc - w * Iod
        if uV is None:
            D[:, VN] = 0.0
            D[:, WN] = 0.0
        else:
            D[:, VN] = uV + self.nQ * dQ  # (8.21)
            D[:, WN] = uW + (self.mP * dP if law == "thesis" else 0.0)  # (8.22) / sharing
        # lines and loads (8.16)-(8.19), common frame; branch voltage drop from bus voltages
        nl, nd = self.nl, self.nd
        N0 = N
        VbD_all = -(self.B.T @ VbD)
        VbQ_all = -(self.B.T @ VbQ)
        for k in range(nl):
            c_ = N0 + k
            iD, iQ = ID[c_], IQ[c_]
            d[self.i_line.start + 2 * k] = w_com * iQ + self.Linv[c_] * (VbD_all[c_]
                                                                         - self.Rb[c_] * iD)
            d[self.i_line.start + 2 * k + 1] = -w_com * iD + self.Linv[c_] * (VbQ_all[c_]
                                                                              - self.Rb[c_] * iQ)
        for k in range(nd):
            c_ = N0 + nl + k
            iD, iQ = ID[c_], IQ[c_]
            d[self.i_load.start + 2 * k] = w_com * iQ + self.Linv[c_] * (VbD_all[c_]
                                                                         - self.Rb[c_] * iD)
            d[self.i_load.start + 2 * k + 1] = -w_com * iD + self.Linv[c_] * (VbQ_all[c_]
                                                                              - self.Rb[c_] * iQ)
        return d

    def bus_voltages(self, x: np.ndarray) -> np.ndarray:
        """Bus voltage magnitudes ``|V_b|`` (N,) for one state."""
        X = self.dg(x)
        w_com = float(X[0, WN] - self.mP[0] * X[0, PP])
        VbD, VbQ, *_ = self._bus(X, x[self.i_line], x[self.i_load], w_com)
        return np.hypot(VbD, VbQ)

    def kcl_residual(self, x: np.ndarray) -> float:
        X = self.dg(x)
        _, _, ID, IQ, *_ = self._bus(X, x[self.i_line], x[self.i_load], 0.0)
        return float(np.max(np.abs(self.B @ ID) + np.abs(self.B @ IQ)))

    # ------------------------------------------------------------ steady state
    def _phasor_guess(self, V_n=None, omega=None) -> np.ndarray:
        """Consistent state from the 60 Hz phasor solution with every DG at ``V_n`` angle 0."""
        N = self.N
        V_n = self.Vn0 if V_n is None else np.asarray(V_n, dtype=float)
        w = float(self.wn0[0]) if omega is None else float(omega)
        Z = self.Rb + 1j * w / self.Linv
        Y = 1.0 / Z
        Ybus = (self.B * Y) @ self.B.T
        src = np.zeros(N, dtype=complex)
        for i in range(N):
            src[i] = Y[i] * V_n[i]
        Vb = np.linalg.solve(Ybus, src)
        Vo = V_n.astype(complex)
        Io = (Vo - Vb) * Y[:N]
        IL = Io + 1j * w * self.Cf * Vo
        VI = Vo + (self.Rf + 1j * w * self.Lf) * IL
        S = Vo * np.conj(Io)
        x = np.zeros(self.n_state)
        X = self.dg(x)
        X[:, PP], X[:, QQ] = S.real, S.imag
        X[:, ILD], X[:, ILQ] = IL.real, IL.imag
        X[:, VOD], X[:, VOQ] = Vo.real, Vo.imag
        X[:, IOD], X[:, IOQ] = Io.real, Io.imag
        X[:, PHID] = (IL.real - self.F * Io.real + self.w_nom * self.Cf * Vo.imag) / self.KIV
        X[:, PHIQ] = (IL.imag - self.F * Io.imag - self.w_nom * self.Cf * Vo.real) / self.KIV
        X[:, GAMD] = (VI.real + self.w_nom * self.Lf * IL.imag) / self.KIC
        X[:, GAMQ] = (VI.imag - self.w_nom * self.Lf * IL.real) / self.KIC
        X[:, VN] = V_n + self.nQ * S.imag
        X[:, WN] = w + self.mP * S.real
        for k in range(self.nl):
            c_ = N + k
            Ib = (-(self.B[:, c_] @ Vb)) * Y[c_]
            x[self.i_line.start + 2 * k: self.i_line.start + 2 * k + 2] = (Ib.real, Ib.imag)
        for k in range(self.nd):
            c_ = N + self.nl + k
            Ib = (-(self.B[:, c_] @ Vb)) * Y[c_]
            x[self.i_load.start + 2 * k: self.i_load.start + 2 * k + 2] = (Ib.real, Ib.imag)
        return x

    def droop_steady_state(self, *, V_n=None, omega_n=None, tol: float = 1e-9) -> np.ndarray:
        """Equilibrium of primary (droop) control with set points ``V_n``, ``omega_n``.

        Solved by Newton's method (``scipy.optimize.root``) on every state except
        ``delta_1 = 0`` and the fixed set points, from the 60 Hz phasor solution.
        """
        N = self.N
        Vn = self.Vn0 if V_n is None else np.broadcast_to(np.asarray(V_n, float), (N,))
        wn = self.wn0 if omega_n is None else np.broadcast_to(np.asarray(omega_n, float), (N,))
        x0 = self._phasor_guess(Vn)
        X0 = self.dg(x0)
        X0[:, VN], X0[:, WN] = Vn, wn
        fixed = np.zeros(self.n_state, dtype=bool)
        Xf = self.dg(fixed)
        Xf[0, DELTA] = True
        Xf[:, VN] = True
        Xf[:, WN] = True
        free = ~fixed
        scale = np.maximum(np.abs(x0), 1.0)

        def f(z):
            x = x0.copy()
            x[free] = z * scale[free]
            return self.rhs(x, None, None)[free] / scale[free]

        sol = root(f, x0[free] / scale[free], method="hybr", tol=1e-13)
        x = x0.copy()
        x[free] = sol.x * scale[free]
        res = float(np.max(np.abs(self.rhs(x, None, None)[free] / scale[free])))
        if not np.all(np.isfinite(x)) or res > tol * 1e3:
            raise SolverError(f"droop steady state not found (residual {res:.3g}: "
                              f"{sol.message})")
        return x

    def jacobian(self, x: np.ndarray, *, eps: float = 1e-6) -> np.ndarray:
        """Finite-difference Jacobian of the primary-control vector field (for damping checks)."""
        n = x.size
        J = np.zeros((n, n))
        f0 = self.rhs(x, None, None)
        for k in range(n):
            h = eps * max(1.0, abs(x[k]))
            xp = x.copy()
            xp[k] += h
            J[:, k] = (self.rhs(xp, None, None) - f0) / h
        return J


@dataclass
class MicrogridTrajectory:
    """Recorded outputs: ``t`` (T,), per DG ``(T, N)`` arrays, and run information."""

    t: np.ndarray
    V_od: np.ndarray
    V_oq: np.ndarray
    f: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    V_n: np.ndarray
    omega_n: np.ndarray
    delta: np.ndarray
    V_bus: np.ndarray
    mP: np.ndarray
    nQ: np.ndarray
    V_ref: float
    f_ref: float
    x_final: np.ndarray
    info: dict = field(default_factory=dict)

    def voltage_error(self, k: int = -1) -> float:
        """``max_i |V_odi - V_ref|`` at sample ``k``."""
        return float(np.max(np.abs(self.V_od[k] - self.V_ref)))

    def frequency_error(self, k: int = -1) -> float:
        """``max_i |f_i - f_ref|`` (Hz) at sample ``k``."""
        return float(np.max(np.abs(self.f[k] - self.f_ref)))

    def sharing_error(self, kind: str = "P", k: int = -1) -> float:
        """Largest relative deviation from proportional sharing (8.4):
        ``max_i |m_i X_i / mean_j(m_j X_j) - 1|`` (``m = mP`` for P, ``nQ`` for Q)."""
        if kind == "P":
            y = self.mP * self.P[k]
        elif kind == "Q":
            y = self.nQ * self.Q[k]
        else:
            raise InputValueError(f'kind must be "P" or "Q", got {kind!r}')
        m = float(np.mean(y))
        if m == 0:
            return math.inf
        return float(np.max(np.abs(y / m - 1.0)))

    def summary(self) -> str:
        return (f"t = {self.t[-1]:g} s: max|V_od - {self.V_ref:g}| = {self.voltage_error():.4g} V, "
                f"max|f - {self.f_ref:g}| = {self.frequency_error():.3g} Hz, P sharing error "
                f"{100 * self.sharing_error('P'):.3g} %, Q sharing error "
                f"{100 * self.sharing_error('Q'):.3g} %")


class _History:
    """Dense outputs of finished solver steps; constant initial state before ``t = 0``."""

    def __init__(self, x0):
        self.x0 = np.array(x0, dtype=float)
        self.starts: list[float] = []
        self.sols: list = []

    def add(self, t0, sol):
        self.starts.append(t0)
        self.sols.append(sol)

    def __call__(self, t):
        if t <= 0.0 or not self.sols:
            return self.x0
        k = bisect_right(self.starts, t) - 1
        if k < 0:
            return self.x0
        return self.sols[k](t)

    def prune(self, t_keep):
        n = bisect_right(self.starts, t_keep) - 1
        if n > 0:
            del self.starts[:n]
            del self.sols[:n]


def _segments(t_final: float, control: SecondaryControl | None):
    """Breakpoints: delay-table switching times and ``t_on`` (the right-hand side is smooth
    in between)."""
    pts = {0.0, t_final}
    if control is not None:
        pts.update(control.table.switch_times(t_final))
        if 0 < control.t_on < t_final:
            pts.add(control.t_on)
    return sorted(pts)


def simulate_microgrid(
    params: MicrogridParams,
    control: SecondaryControl | None,
    *,
    t_final: float,
    x0: np.ndarray | None = None,
    rtol: float = 1e-5,
    atol: float = 1e-6,
    method: str = "BDF",
    max_chunk: float = 0.1,
    record_dt: float = 0.01,
    **unknown,
) -> MicrogridTrajectory:
    """Simulate the microgrid from droop operation (or ``x0``) under ``control``.

    Parameters
    ----------
    params : MicrogridParams
    control : SecondaryControl or None
        ``None``: primary droop control only.
    t_final : float
    x0 : ndarray, optional
        Initial state; default :meth:`MicrogridModel.droop_steady_state` (droop operation
        after islanding), also used as the history before ``t = 0``.
    rtol, atol, method
        :func:`scipy.integrate.solve_ivp` settings (``atol`` is relative to each state's
        initial magnitude, at least 1).
    max_chunk : float
        Longest solver step (shortened to the smallest positive delay, so that every
        delayed value is read from finished steps: the method of steps).
    record_dt : float
        Sampling of the returned outputs.
    """
    check_options(unknown, (), where="simulate_microgrid")
    model = MicrogridModel(params)
    t_final = check_scalar(t_final, name="t_final", low=0.0, strict_low=True)
    record_dt = check_scalar(record_dt, name="record_dt", low=0.0, strict_low=True)
    max_chunk = check_scalar(max_chunk, name="max_chunk", low=0.0, strict_low=True)
    if control is not None and not isinstance(control, SecondaryControl):
        raise InputValueError(f"control must be a SecondaryControl or None, got "
                              f"{type(control).__name__}")
    if control is not None and control.graph.N != model.N:
        raise InputValueError(f"the communication graph has {control.graph.N} DGs, the "
                              f"microgrid {model.N}")
    t_start = time.perf_counter()
    x = model.droop_steady_state() if x0 is None else np.array(x0, dtype=float)
    if x.shape != (model.n_state,):
        raise InputValueError(f"x0 must have {model.n_state} entries, got {x.size}")
    hist = _History(x)
    atol_v = atol * np.maximum(np.abs(x), 1.0)
    seg = _segments(t_final, control)
    t_rec = np.linspace(0.0, t_final, int(round(t_final / record_dt)) + 1)
    rec = np.zeros((t_rec.size, model.n_state))
    rec[0] = x
    ir = 1
    nfev = nsteps = 0
    N = model.N
    Vref, wref = params.V_ref, params.omega_ref
    h_max = max_chunk
    if control is not None:
        adj = control.graph.adjacency
        links = control.links
        taus = [control.table.function(lk) for lk in links]
        mu, cP = control.mu, control.c_P
        known = control.protocol == "known"
        law = control.frequency_law
        pos = [v for col in control.table.values.values() for v in col if v > 0]
        if pos:
            h_max = min(h_max, min(pos))
    solvers = {"LSODA": LSODA, "BDF": BDF, "Radau": Radau, "RK45": RK45}
    if method not in solvers:
        raise InputValueError(f"method must be one of {sorted(solvers)}, got {method!r}")
    Solver = solvers[method]
    for a, b in zip(seg[:-1], seg[1:]):
        active = control is not None and a >= control.t_on
        if active:
            tau_now = [f(0.5 * (a + b)) for f in taus]

            def fun(t, y, tau_now=tau_now):
                X = y[: NDG * N].reshape(N, NDG)
                V = X[:, VOD]
                W = X[:, WN] - model.mP * X[:, PP]
                YP = model.mP * X[:, PP]
                uV = np.zeros(N)
                uW = np.zeros(N)
                uP = np.zeros(N)
                cache = {}
                for (i, j), tau in zip(links, tau_now):
                    a_ = adj[i, j]
                    if tau not in cache:
                        xd = y if tau == 0.0 else hist(t - tau)
                        cache[tau] = xd[: NDG * N].reshape(N, NDG)
                    Xd = cache[tau]
                    ii = i - 1
                    if known:
                        Vi, Wi = Xd[ii, VOD], Xd[ii, WN] - model.mP[ii] * Xd[ii, PP]
                        YPi = model.mP[ii] * Xd[ii, PP]
                    else:
                        Vi, Wi, YPi = V[ii], W[ii], YP[ii]
                    if j == 0:
                        uV[ii] += a_ * (Vref - Vi)
                        uW[ii] += a_ * (wref - Wi)
                    else:
                        jj = j - 1
                        uV[ii] += a_ * (Xd[jj, VOD] - Vi)
                        uW[ii] += a_ * (Xd[jj, WN] - model.mP[jj] * Xd[jj, PP] - Wi)
                        uP[ii] += a_ * (model.mP[jj] * Xd[jj, PP] - YPi)
                uWtot = mu * uW + (cP * uP if law == "sharing" else 0.0)
                return model.rhs(y, mu * uV, uWtot, law)
        else:
            def fun(t, y):
                return model.rhs(y, None, None)
        solver = Solver(fun, a, x, b, rtol=rtol, atol=atol_v, max_step=h_max)
        while solver.status == "running":
            msg = solver.step()
            if solver.status == "failed":
                raise SolverError(f"microgrid simulation failed at t = {solver.t:.6g}: {msg}")
            nsteps += 1
            dense = solver.dense_output()
            hist.add(solver.t_old, dense)
            while ir < t_rec.size and t_rec[ir] <= solver.t + 1e-12:
                rec[ir] = dense(min(t_rec[ir], solver.t))
                ir += 1
            if not np.all(np.isfinite(solver.y)):
                raise SolverError(f"microgrid simulation diverged at t = {solver.t:.6g}")
        nfev += int(solver.nfev)
        x = solver.y.copy()
        hist.prune(b - 1.0 - (control.table.max_delay if control is not None else 0.0))
    while ir < t_rec.size:
        rec[ir] = x
        ir += 1
    X = model.dg(rec)
    Vb = np.array([model.bus_voltages(r) for r in rec])
    w = X[..., WN] - model.mP * X[..., PP]
    return MicrogridTrajectory(
        t=t_rec, V_od=X[..., VOD].copy(), V_oq=X[..., VOQ].copy(), f=w / (2 * math.pi),
        P=X[..., PP].copy(), Q=X[..., QQ].copy(), V_n=X[..., VN].copy(),
        omega_n=X[..., WN].copy(), delta=X[..., DELTA].copy(), V_bus=Vb, mP=model.mP.copy(),
        nQ=model.nQ.copy(), V_ref=params.V_ref, f_ref=params.f_ref, x_final=x,
        info={"nfev": nfev, "steps": nsteps, "method": method, "rtol": rtol,
              "time_s": round(time.perf_counter() - t_start, 2),
              "control": None if control is None else {
                  "protocol": control.protocol, "mu": control.mu,
                  "frequency_law": control.frequency_law, "c_P": control.c_P}},
    )
