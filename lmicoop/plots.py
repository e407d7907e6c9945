"""Figures like the thesis's, plus the certified envelope (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_regulated_errors", "plot_estimates", "plot_error_envelope", "save_all"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def plot_regulated_errors(traj, path, *, title: str = "Regulated errors e_i (cf. Fig. 2.2)"):
    """``e_i(t)`` of every agent on a linear scale."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.8))
    e = traj.e if traj.e.ndim == 3 else traj.e[:, :, None]
    for i in range(e.shape[1]):
        for k in range(e.shape[2]):
            lab = f"e_{i + 1}" + (f"[{k + 1}]" if e.shape[2] > 1 else "")
            ax.plot(traj.t, e[:, i, k], label=lab)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("e_i")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=2, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_estimates(traj, path, *, components=(0, 2),
                   title: str = "Leader state and observer estimates (cf. Fig. 2.3)"):
    """Estimates ``eta_ij`` of leader components ``w_j`` by every agent."""
    plt = _plt()
    fig, axes = plt.subplots(len(components), 1, figsize=(7, 2.6 * len(components)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, j in zip(axes, components):
        ax.plot(traj.t, traj.w[:, j], "k", lw=2.2, label=f"w_{j + 1}")
        for i in range(traj.eta.shape[1]):
            ax.plot(traj.t, traj.eta[:, i, j], "--", lw=1.1, label=f"eta_{i + 1},{j + 1}")
        ax.grid(True, alpha=0.3)
        ax.legend(ncol=3, fontsize=7)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_error_envelope(traj, path, *, title: str = "|e(t)| and the certified envelope"):
    """``|e(t)|`` (all agents stacked), log scale, under ``kappa |C_c| e^{-alpha t} |x_e(0)|``."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.8))
    e = traj.e.reshape(len(traj.t), -1)
    en = np.linalg.norm(e, axis=1)
    ax.semilogy(traj.t, np.maximum(en, 1e-300), label="|e(t)| (simulated)")
    ax.semilogy(traj.t, traj.envelope, "r--", label="certified envelope")
    for i in range(traj.e.shape[1]):
        ax.semilogy(traj.t, np.maximum(np.linalg.norm(np.atleast_2d(
            traj.e[:, i].reshape(len(traj.t), -1)), axis=1), 1e-300), lw=0.7, alpha=0.6,
            label=f"|e_{i + 1}|")
    ax.set_ylim(bottom=max(1e-14, float(np.min(np.maximum(en, 1e-300))) / 10))
    ax.set_xlabel("t [s]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def save_all(traj, out_dir, prefix: str = "") -> list:
    """The three figures into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_regulated_errors(traj, out / f"{prefix}regulated_errors.png"),
        plot_estimates(traj, out / f"{prefix}estimates.png"),
        plot_error_envelope(traj, out / f"{prefix}error_envelope.png"),
    ]
