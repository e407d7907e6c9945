"""Figures like the thesis's, plus the certified envelope (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["agent_color", "agent_style", "plot_regulated_errors", "plot_estimates",
           "plot_error_envelope", "save_all"]

#: one colour per agent, the same in every figure of every room (matplotlib's tab10)
AGENT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                "#7f7f7f", "#bcbd22", "#17becf")
_DASHES = ("-", "--", "-.", ":")


def agent_color(i: int) -> str:
    """Colour of agent ``i`` (0-based) in every figure of every room."""
    return AGENT_COLORS[i % len(AGENT_COLORS)]


def agent_style(i: int, n: int = 4) -> dict:
    """Line style of agent ``i`` (0-based) among ``n``: its colour, a dash pattern, and a width
    that shrinks with ``i`` so that curves lying on top of each other all stay visible (the
    first agent's wide line shows around the later, thinner ones)."""
    w = 1.0 + 1.6 * (n - 1 - min(i, n - 1)) / max(n - 1, 1)
    return {"color": agent_color(i), "ls": _DASHES[i % len(_DASHES)], "lw": w,
            "zorder": 2 + 0.01 * i}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save_figure(fig, path, *, dpi: int = 110) -> Path:
    """Lay out, save and close ``fig`` (every figure of every room goes out through here)."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    _plt().close(fig)
    return Path(path)


def _finish(fig, ax, path, *, ylabel: str, title: str, xlabel: str = "t [s]",
            legend: dict | None = None, grid: str = "major", title_size=None) -> Path:
    """Label ``ax`` (``xlabel``, ``ylabel``, ``title``), draw its grid (``"major"`` or
    ``"both"`` for log scales) and legend (``legend``: its keywords; None: no legend), then
    :func:`_save_figure`."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, **({} if title_size is None else {"fontsize": title_size}))
    ax.grid(True, which=grid, alpha=0.3)
    if legend is not None:
        ax.legend(**legend)
    return _save_figure(fig, path)


def plot_regulated_errors(traj, path, *, title: str = "Regulated errors e_i (cf. Fig. 2.2)",
                          ylabel: str = "e_i(t) = C_i x_i + D_i u_i + F_i w (problem units)"):
    """``e_i(t)`` of every agent on a linear scale (one colour and dash pattern per agent)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.8))
    e = traj.e if traj.e.ndim == 3 else traj.e[:, :, None]
    for i in range(e.shape[1]):
        for k in range(e.shape[2]):
            lab = f"e_{i + 1}" + (f"[{k + 1}]" if e.shape[2] > 1 else "")
            ax.plot(traj.t, e[:, i, k], label=lab, **agent_style(i, e.shape[1]))
    return _finish(fig, ax, path, ylabel=ylabel, title=title, legend={"ncol": 2, "fontsize": 8})


def plot_estimates(traj, path, *, components=(0, 2),
                   title: str = "Leader state and observer estimates (cf. Fig. 2.3)"):
    """Estimates ``eta_ij`` of leader components ``w_j`` by every agent.

    ``components`` beyond the leader's dimension are dropped (a 2-state leader shows ``w_1``).
    """
    plt = _plt()
    components = tuple(j for j in components if j < traj.w.shape[1]) or (0,)
    fig, axes = plt.subplots(len(components), 1, figsize=(7, 2.6 * len(components)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, j in zip(axes, components):
        ax.plot(traj.t, traj.w[:, j], color="k", lw=3.2, alpha=0.35, label=f"w_{j + 1} (leader)")
        n = traj.eta.shape[1]
        for i in range(n):
            st = agent_style(i, n)
            st["lw"] = min(st["lw"], 1.6)
            ax.plot(traj.t, traj.eta[:, i, j], label=f"eta_{i + 1},{j + 1} (agent {i + 1})", **st)
        ax.set_ylabel(f"w_{j + 1}, eta_i,{j + 1} (problem units)")
        ax.grid(True, alpha=0.3)
        ax.legend(ncol=3, fontsize=7)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    return _save_figure(fig, path)


def plot_error_envelope(traj, path, *, title: str = "|e(t)| and the certified envelope"):
    """``|e(t)|`` (all agents stacked), log scale, under ``kappa |C_c| e^{-alpha t} |x_e(0)|``."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.8))
    e = traj.e.reshape(len(traj.t), -1)
    en = np.linalg.norm(e, axis=1)
    ax.semilogy(traj.t, np.maximum(en, 1e-300), color="k", lw=1.8, label="|e(t)| (simulated)")
    ax.semilogy(traj.t, traj.envelope, color="k", ls="--", lw=1.4,
                label="certified envelope kappa |C_c| e^(-alpha t) |x_e(0)|")
    n = traj.e.shape[1]
    for i in range(n):
        ax.semilogy(traj.t, np.maximum(np.linalg.norm(np.atleast_2d(
            traj.e[:, i].reshape(len(traj.t), -1)), axis=1), 1e-300), color=agent_color(i),
            lw=0.8, alpha=0.8, label=f"|e_{i + 1}|")
    ax.set_ylim(bottom=max(1e-14, float(np.min(np.maximum(en, 1e-300))) / 10))
    return _finish(fig, ax, path, ylabel="|e(t)| (Euclidean norm, log scale)", title=title,
                   legend={"fontsize": 8}, grid="both")


def save_all(traj, out_dir, prefix: str = "") -> list:
    """The three figures into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_regulated_errors(traj, out / f"{prefix}regulated_errors.png"),
        plot_estimates(traj, out / f"{prefix}estimates.png"),
        plot_error_envelope(traj, out / f"{prefix}error_envelope.png"),
    ]
