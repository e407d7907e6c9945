"""Shared evaluation of a CORP design: certified vs true decay, kappa vs sampled peak."""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm


def true_decay(Acl):
    return float(-np.max(np.linalg.eigvals(Acl).real))


def sampled_peak(Acl, alpha, n_steps=4000):
    """max over a time grid of ||exp(Acl t)||_2 exp(alpha t)."""
    a = true_decay(Acl)
    margin = max(a - alpha, 1e-3 * a)
    T = min(60.0 / margin, 1e4 / max(a, 1e-9))
    # geometric-then-linear grid: fine near 0
    ts = np.unique(np.concatenate([np.geomspace(1e-4 * T, T, n_steps // 2),
                                   np.linspace(0, T, n_steps // 2)]))
    peak = 1.0
    Ash = Acl + alpha * np.eye(Acl.shape[0])
    Phi = np.eye(Acl.shape[0])
    t_prev = 0.0
    for t in ts:
        dt = t - t_prev
        if dt > 0:
            Phi = expm(Ash * dt) @ Phi
            t_prev = t
        v = np.linalg.norm(Phi, 2)
        peak = max(peak, v)
        if not np.isfinite(v):
            return float("inf")
    return float(peak)
