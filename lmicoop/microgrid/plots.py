"""Figures of the Chapter 8 example (matplotlib, Agg backend, no display needed)."""

from __future__ import annotations

import numpy as np

from ..plots import _plt, agent_color, agent_style
from ..plots import _save_figure as _save

__all__ = ["plot_linear", "plot_nonlinear", "plot_delays", "plot_sharing_comparison"]


def plot_linear(trajs: dict, path, *, ylabel: str, title: str):
    """Linearized responses (cf. Figs. 8.8-8.9); ``trajs``: label -> LinearTrajectory."""
    plt = _plt()
    fig, axes = plt.subplots(len(trajs), 1, figsize=(7, 2.8 * len(trajs)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (label, tr) in zip(axes, trajs.items()):
        n = tr.y.shape[1]
        for i in range(n):
            ax.plot(tr.t, tr.y[:, i], label=f"DG {i + 1}", **agent_style(i, n))
        ax.axhline(tr.ref, color="k", lw=0.8, ls="--")
        ax.set_ylabel(ylabel)
        ax.set_title(label, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(ncol=4, fontsize=7)
    axes[0].figure.suptitle(title, fontsize=10)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def plot_nonlinear(traj, path, *, title: str):
    """``V_odi``, ``f_i``, ``mP_i P_i`` and ``nQ_i Q_i`` of the large-signal simulation."""
    plt = _plt()
    fig, axes = plt.subplots(4, 1, figsize=(7, 9.5), sharex=True)
    N = traj.V_od.shape[1]
    for i in range(N):
        st = agent_style(i, N)
        axes[0].plot(traj.t, traj.V_od[:, i], label=f"DG {i + 1}", **st)
        axes[1].plot(traj.t, traj.f[:, i], label=f"DG {i + 1}", **st)
        axes[2].plot(traj.t, traj.P[:, i] / 1e3, label=f"DG {i + 1}", **st)
        axes[3].plot(traj.t, traj.Q[:, i] / 1e3, label=f"DG {i + 1}", **st)
    axes[0].axhline(traj.V_ref, color="k", lw=0.8, ls="--")
    axes[1].axhline(traj.f_ref, color="k", lw=0.8, ls="--")
    axes[0].set_ylabel("V_od [V]")
    axes[1].set_ylabel("f [Hz]")
    axes[2].set_ylabel("P [kW]")
    axes[3].set_ylabel("Q [kVar]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(ncol=4, fontsize=7)
    axes[0].set_title(title, fontsize=9)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def plot_sharing_comparison(trajs: dict, path):
    """``mP_i P_i / mean`` (proportional sharing (8.4) is the line 1) for several runs."""
    plt = _plt()
    fig, axes = plt.subplots(len(trajs), 1, figsize=(7, 2.6 * len(trajs)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (label, tr) in zip(axes, trajs.items()):
        y = tr.mP * tr.P
        r = y / np.mean(y, axis=1, keepdims=True)
        for i in range(r.shape[1]):
            ax.plot(tr.t, r[:, i], label=f"DG {i + 1}", **agent_style(i, r.shape[1]))
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_ylabel("mP_i P_i / mean [-]")
        ax.set_title(label, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(ncol=4, fontsize=7)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def plot_delays(table, path, *, t_final: float = 20.0):
    """The delay functions of Table 8.1 over two periods, one panel per link (delays that
    coincide over long stretches would hide each other on one axis).  Link ``(i, j)``, DG i
    receiving from DG j, has the colour of the receiving DG."""
    plt = _plt()
    links = list(table.links)
    fig, axes = plt.subplots(len(links), 1, figsize=(7, 0.95 * len(links) + 1.0), sharex=True,
                             sharey=True)
    axes = np.atleast_1d(axes)
    t = np.linspace(0.0, t_final, 4001)
    for ax, lk in zip(axes, links):
        f = table.function(lk)
        ax.step(t, [f(s) for s in t], where="post", color=agent_color(lk[0] - 1), lw=1.4)
        ax.axhline(table.bound, color="k", lw=0.8, ls="--")
        ax.set_ylabel(f"tau_{lk[0]}{lk[1]} [s]", rotation=0, ha="right", va="center")
        ax.set_ylim(-0.05 * table.bound, 1.15 * table.bound)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"Communication delays tau_ij(t) [s] (Table 8.1, T = 10 s); dashed: "
                      f"bound {table.bound:g} s", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)
