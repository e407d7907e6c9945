"""End-to-end runs of the thesis's delay examples (Ch. 6 Example 6.5, Ch. 7 Example 7.4).

Used by ``lmicoop example ch6`` / ``lmicoop example ch7``.  Each run prints one
table per case -- thesis bound, our certified bound for each LK method, the
exact limit and the ratio certified / exact -- writes every certificate into
the output folder (re-loaded and verified there), and plots the observation
errors and the tracking errors of the leader-follower synchronization like the
thesis's Figs. 6.2-6.4 and 7.1-7.2, plus the noisy-measurement case (6.47)
against the bound (6.51) of Section 6.3.

Simulations (:func:`lmicoop.delay.simulate.simulate_delay`) integrate the
whole closed loop ``z = [w; eta_1..eta_N; x_1..x_N]`` of (6.1), (6.3),
(6.52)-(6.56) (resp. (7.2), (7.3), (7.24)-(7.27)) as one linear delay system;
the noise ``xi_i = 0.3 sin^2 t`` of (6.47) is generated exactly by three extra
states (``sin^2 t = (1 - cos 2t) / 2``).  Simulations illustrate; the
certificates prove.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from ..progress import Progress

__all__ = [
    "run_ch6_example",
    "run_ch7_example",
    "followers_ch6",
    "closed_loop_ch6",
    "closed_loop_ch7",
    "NOISE_AMPLITUDE",
]

#: amplitude of the measurement noise xi_i(t) = 0.3 |sin t|^2 of the (6.47) run
NOISE_AMPLITUDE = 0.3
K1_THESIS = np.array([[-8.0, -4.0]])
K2_THESIS = np.array([[7.0, -4.0, 4.0, -8.0]])


# ---------------------------------------------------------------------------
# models
# ---------------------------------------------------------------------------


def followers_ch6(ex=None):
    """Followers of Example 6.5 / (7.30): double integrators, ``e = x1 - (w1 + w3)``.

    Returns ``(A, B, K1, K2)`` with ``K1 = [-8, -4]`` and ``K2 = U - K1 X`` from the
    regulator equations (6.55) solved by :func:`lmicoop.corp.regulator.solve_regulator`.
    """
    from ..corp.regulator import feedforward_gain, solve_regulator
    from .closed_forms import thesis_example_ch6

    ex = ex or thesis_example_ch6()
    agent = ex.corp.agents[0]
    K2 = feedforward_gain(solve_regulator(agent, ex.S, who="follower"), K1_THESIS)
    return agent.A, agent.B, K1_THESIS.copy(), np.asarray(K2, dtype=float).reshape(1, -1)


def _layout(ex, extra: int = 0):
    q, N = ex.corp.q, ex.corp.N
    nx = ex.corp.agents[0].A.shape[0]
    n = q + N * q + N * nx + extra
    w = slice(0, q)

    def eta(i):  # i = 1..N
        return slice(q + (i - 1) * q, q + i * q)

    def x(i):
        return slice(q + N * q + (i - 1) * nx, q + N * q + i * nx)

    return n, w, eta, x


def _base(ex, K1, K2, extra=0):
    """``A0`` of the closed loop: leader, observers' ``S eta_i`` and followers (6.52), (6.56)."""
    n, w, eta, x = _layout(ex, extra)
    S = ex.S
    A0 = np.zeros((n, n))
    A0[w, w] = S
    for i, ag in enumerate(ex.corp.agents, start=1):
        A0[eta(i), eta(i)] = S
        A0[x(i), x(i)] = ag.A + ag.B @ K1
        A0[x(i), eta(i)] = ag.B @ K2
    return A0


def closed_loop_ch6(ex, mu: float, *, tau1: float, tau2: float, K1=None, K2=None,
                    noise: float = 0.0):
    """Leader + predictor observers (6.3) + followers (6.52)-(6.56) as one DelaySystem.

    ``z = [w; eta_1; ...; eta_N; x_1; ...; x_N]`` (and, with ``noise > 0``, three
    states ``[1; cos 2t; sin 2t]`` generating ``xi_i(t) = noise sin^2 t`` on every
    measurement channel of (6.47)).  Delays: term 1 is ``tau1`` (inter-agent),
    term 2 is ``tau2`` (measurements); ``h = max(tau1, tau2)``.
    """
    from .systems import DelaySystem

    if K1 is None or K2 is None:
        _A, _B, K1, K2 = followers_ch6(ex)
    extra = 3 if noise else 0
    n, w, eta, x = _layout(ex, extra)
    A0 = _base(ex, K1, K2, extra)
    adj = ex.corp.graph.adjacency
    E1, E2 = expm(tau1 * ex.S), expm(tau2 * ex.S)
    A1, A2 = np.zeros((n, n)), np.zeros((n, n))
    N = ex.corp.N
    for i in range(1, N + 1):
        for j in range(1, N + 1):
            if adj[i, j] > 0:
                A1[eta(i), eta(j)] += mu * adj[i, j] * E1
                A1[eta(i), eta(i)] -= mu * adj[i, j] * E1
        if adj[i, 0] > 0:
            G, Cw = ex.gains[i - 1], ex.corp.agents[i - 1].Cw
            A2[eta(i), w] += mu * adj[i, 0] * E2 @ G @ Cw
            A2[eta(i), eta(i)] -= mu * adj[i, 0] * E2 @ G @ Cw
    if noise:
        c, cs = n - 3, slice(n - 2, n)
        A0[cs, cs] = [[0.0, -2.0], [2.0, 0.0]]
        for i in range(1, N + 1):
            if adj[i, 0] > 0:
                G = ex.gains[i - 1]
                p = G.shape[1]
                col = 0.5 * noise * (mu * adj[i, 0] * E2 @ G @ np.ones(p))
                A0[eta(i), c] += col  # xi_i = noise (1 - cos 2t) / 2 on each channel
                A0[eta(i), n - 2] -= col
    h = max(tau1, tau2)
    return DelaySystem(A0, [A1, A2], ratios=[tau1 / h, tau2 / h],
                       name=f"Ex. 6.5 closed loop, tau1 = {tau1:g}, tau2 = {tau2:g}, mu = {mu:g}")


def closed_loop_ch7(ex, mu: float, *, K1=None, K2=None):
    """Leader + observers (7.3) without predictor + followers (7.24)-(7.27).

    One delayed term per delay group of the example (``tau12 = tau21``, ``tau23``,
    ``tau31``, ``tau10 = tau20``); returns ``(system, keys)`` with the group keys in
    term order (``ex.delay_functions[key]`` is the thesis's ``tau(t)``).
    """
    from .systems import DelaySystem

    if K1 is None or K2 is None:
        _A, _B, K1, K2 = followers_ch6(ex)
    n, w, eta, x = _layout(ex)
    A0 = _base(ex, K1, K2)
    adj = ex.corp.graph.adjacency
    keys: list = []
    mats: dict = {}
    for (i, j), key in ex.delay_groups.items():
        if key not in mats:
            keys.append(key)
            mats[key] = np.zeros((n, n))
        Ak = mats[key]
        if j == 0:
            GC = ex.gains[i - 1] @ ex.corp.agents[i - 1].Cw
            Ak[eta(i), w] += mu * adj[i, 0] * GC
            Ak[eta(i), eta(i)] -= mu * adj[i, 0] * GC
        else:
            Ak[eta(i), eta(j)] += mu * adj[i, j] * np.eye(ex.corp.q)
            Ak[eta(i), eta(i)] -= mu * adj[i, j] * np.eye(ex.corp.q)
    system = DelaySystem(A0, [mats[k] for k in keys], name=f"Ex. 7.4 closed loop, mu = {mu:g}")
    return system, keys


# ---------------------------------------------------------------------------
# simulation helpers
# ---------------------------------------------------------------------------

W0 = np.array([1.0, 0.0, 1.0, 0.0])


def _history(ex, n):
    """``w(theta) = e^{S theta} w0`` (the true leader), observers and followers at 0."""
    S = ex.S
    q = ex.corp.q

    def hist(theta):
        z = np.zeros(n)
        z[:q] = expm(theta * S) @ W0
        if n > q + ex.corp.N * q + ex.corp.N * 2:  # noise generator [1; cos 2t; sin 2t]
            z[n - 3:] = [1.0, math.cos(2 * theta), math.sin(2 * theta)]
        return z

    return hist


def _errors(ex, t, z):
    """Observation errors ``eta_i - w`` (``(T, N, q)``) and tracking errors ``x1_i - (w1+w3)``."""
    n = z.shape[1]
    q, N = ex.corp.q, ex.corp.N
    w = z[:, :q]
    eta = np.stack([z[:, q + i * q: q + (i + 1) * q] - w for i in range(N)], axis=1)
    base = q + N * q
    e = np.stack([z[:, base + 2 * i] - (w[:, 0] + w[:, 2]) for i in range(N)], axis=1)
    del n
    return eta, e


def _window_peak(t, y, lo, hi):
    sel = (t >= lo) & (t <= hi)
    return float(np.max(np.abs(y[sel]))) if np.any(sel) else float("nan")


_DELTA_LABEL = "delta_i(t) = sum_q |eta~_iq(t)| (problem units)"
_E_LABEL = "e_i(t) = x1_i - (w1 + w3) (problem units)"


def _plot(path, t, curves, labels, ylabel, title, extra=None):
    from ..plots import _finish, _plt, agent_style

    plt = _plt()

    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    curves = list(curves)
    for i, (y, lab) in enumerate(zip(curves, labels)):
        ax.plot(t, y, label=lab, **agent_style(i, len(curves)))
    if extra is not None:
        for y, lab, style in extra:
            ax.plot(t, y, style, lw=1.2, label=lab)
    return _finish(fig, ax, path, ylabel=ylabel, title=title, title_size=9,
                   legend={"fontsize": 8})


# ---------------------------------------------------------------------------
# tables and certificates
# ---------------------------------------------------------------------------


def _fmt(x, nd=5):
    if x is None:
        return "none"
    if isinstance(x, float) and not math.isfinite(x):
        return "inf"
    return f"{x:.{nd}g}"


def _table(title, thesis_rows, rows, exact, unit):
    print(f"\n{title}")
    head = f"  {'bound':<46}{'certified ' + unit:>14}{'time [s]':>10}{'exact':>10}{'ratio':>8}"
    print(head)
    print("  " + "-" * (len(head) - 2))
    for label, val in thesis_rows:
        ratio = val / exact if exact else None
        print(f"  {label:<46}{_fmt(val):>14}{'-':>10}{_fmt(exact):>10}{_fmt(ratio, 3):>8}")
    for label, b in rows:
        v = b.value
        ratio = v / exact if (v is not None and exact) else None
        print(f"  {label:<46}{_fmt(v):>14}{b.time_s:>10.2f}{_fmt(exact):>10}{_fmt(ratio, 3):>8}")


def _save_certificates(out: Path, stem: str, rows, exact) -> bool:
    """Write each certified bound's certificate, re-load and verify it; check bound <= exact."""
    from ..certificate import Certificate

    ok = True
    for label, b in rows:
        if not b.certified:
            continue
        slug = "".join(c if c.isalnum() else "_" for c in label.lower()).strip("_")
        while "__" in slug:
            slug = slug.replace("__", "_")
        path = b.certificate.save(out / f"{stem}_{slug}.json")
        rep = Certificate.load(path).verify(mode="auto")
        below = exact is None or b.value < exact
        ok &= rep.ok and below
        print(f"  certificate {path.name}: {'VERIFIED' if rep.ok else 'FAILED'}"
              + ("" if below else "  ** above the exact limit **"))
    return ok


def _two_sided(out: Path, stem: str, system_at, exact, rows, unit: str) -> bool:
    """[issue 15] The refuted side next to the best certified one: an instability certificate
    just above the exact limit (saved, re-loaded, verified), printed as
    ``certified <= true <= refuted`` with the gap."""
    from ..verify import verify_file
    from .refute import instability_above

    good = [b for _, b in rows if b.certified and b.variation == "constant"]
    if not good or exact is None or not math.isfinite(exact):
        return True
    best = max(good, key=lambda b: b.value)
    res, _ = instability_above(system_at, exact)
    if res is None:
        print(f"  two-sided: no instability certificate just above {exact:.6g} (see "
              "bracket_max_*)")
        return True
    path = res.certificate.save(out / f"{stem}_refuted.json")
    rep = verify_file(path)
    hi = res.h if unit == "h" else res.gain
    order = f" N={best.order}" if best.method == "bessel-legendre" else ""
    print(f"  two-sided: {best.value:.6g} <= true {unit} <= {hi:.6g}, gap "
          f"{100 * (hi - best.value) / best.value:.3g} % (stable: {best.method}{order}; "
          f"unstable: root {res.root.real:.3g}{res.root.imag:+.5g}j, {path.name}: "
          f"{'VERIFIED' if rep.ok else 'FAILED'})")
    if unit == "h":
        from .crossing import margin_crossing

        cr = margin_crossing(system_at(exact)[0], exact)
        if cr is not None:
            print(f"  exact margin: {cr.describe()}")
    return rep.ok


# ---------------------------------------------------------------------------
# Chapter 6
# ---------------------------------------------------------------------------


def run_ch6_example(out_dir: Path, *, t_final: float = 300.0) -> bool:
    """Example 6.5: largest certified low gain mu of the predictor observer (6.3), both cases.

    Tables: thesis bound (printed, (6.23)/(6.43) literal, (6.33)/(6.45)), certified
    ``mu`` for Jensen / Wirtinger / Bessel-Legendre N=2 at the thesis's delays, the
    exact largest stable ``mu`` and the ratio.  Plots: observation errors
    ``delta_i = sum_q |eta~_iq|`` (Figs. 6.2, 6.3), tracking errors (Fig. 6.4),
    and the noisy measurements (6.47) with ``xi_i = 0.3 sin^2 t`` against the
    bound (6.51) of Section 6.3.  Returns True when every certificate verifies
    and lies below the exact limit and every simulation stays finite.
    """
    from .closed_forms import thesis_bounds_ch6, thesis_example_ch6
    from .search import certify_max_gain
    from .simulate import simulate_delay
    from .spectrum import exact_gain_margin, spectral_abscissa

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prog = Progress("ch6")
    ex = thesis_example_ch6()
    _A, _B, K1, K2 = followers_ch6(ex)
    print("== Example 6.5 (thesis ch. 6): three predictor observers (6.3), directed cycle ==")
    print(f"followers: double integrators, K1 = {K1.ravel().tolist()}, K2 = U - K1 X = "
          f"{np.round(K2.ravel(), 10).tolist()} (thesis: {K2_THESIS.ravel().tolist()})")
    ok = bool(np.allclose(K2, K2_THESIS, atol=1e-8))
    cases = [(1.2, 1.2, 0.014, "fig6_2"), (0.8, 1.2, 0.022, "fig6_3")]
    for tau1, tau2, mu_th, fig in cases:
        h = max(tau1, tau2)

        def family(m, tau1=tau1, tau2=tau2):
            return ex.predictor_error(m, tau1=tau1, tau2=tau2)

        t0 = time.perf_counter()
        prog.step(f"case tau1 = {tau1}, tau2 = {tau2}: exact gain margin (characteristic roots)")
        exact = exact_gain_margin(family, h, mu_min=0.01, mu_max=1.0, grid=25, rtol=1e-5)
        t_exact = time.perf_counter() - t0
        tb = thesis_bounds_ch6(ex, tau1=tau1, tau2=tau2, mu=mu_th)
        if tau1 == tau2:
            thesis = [("thesis printed 0.0147 (= (6.33), alpha = 0.2 mu)",
                       tb["mu_bar_633_printed_alpha"]),
                      ("(6.23) literal, alpha at mu = 0.014", tb["mu_bar_623"])]
        else:
            thesis = [("thesis printed (6.59): 0.029", 0.1 / (1 + 1.5 * tau1**2 + tau2**2)),
                      ("(6.45) with alpha = 0.2 mu", tb["mu_bar_645_printed_alpha"]),
                      ("(6.43) literal, alpha at mu = 0.022", tb["mu_bar_643"])]
        rows = []
        for label, kw in (("LK Jensen", dict(method="jensen")),
                          ("LK Wirtinger", dict(method="wirtinger")),
                          ("LK Bessel-Legendre N=2", dict(method="bessel-legendre", order=2))):
            prog.step(f"case tau1 = {tau1}, tau2 = {tau2}: largest mu certified by {label}")
            rows.append((label, certify_max_gain(family, h, mu_min=0.005, mu_max=exact,
                                                 mu_max_is_limit=True, rtol=1e-3, **kw)))
        _table(f"Case tau1 = {tau1}, tau2 = {tau2}: largest low gain mu (exact {exact:.5f}, "
               f"{t_exact:.1f} s)", thesis, rows, exact, "mu")
        ok &= _save_certificates(out, f"ch6_tau1_{tau1:g}_tau2_{tau2:g}", rows, exact)
        ok &= _two_sided(out, f"ch6_tau1_{tau1:g}_tau2_{tau2:g}",
                         lambda m, f=family, h=h: (f(m), h, m), exact, rows, "mu")

        ok &= _designed_ch6(out, ex, family, h, mu_th, exact, (tau1, tau2), t_final, prog)

        # simulation at the thesis's gain (Figs. 6.2 / 6.3, and 6.4 for case 2)
        loop = closed_loop_ch6(ex, mu_th, tau1=tau1, tau2=tau2, K1=K1, K2=K2)
        prog.step(f"case tau1 = {tau1}, tau2 = {tau2}: simulation ({t_final:g} s)")
        t, z = simulate_delay(loop, h=h, history=_history(ex, loop.n), t_final=t_final, dt=0.02)
        eta, e = _errors(ex, t, z)
        delta = np.abs(eta).sum(axis=2)
        sa = spectral_abscissa(family(mu_th), h)
        ok &= bool(np.all(np.isfinite(z)))
        print(f"  simulation mu = {mu_th}: rightmost root Re = {sa:.4g}; max delta_i on "
              f"[0, 10] = {_window_peak(t, delta, 0, 10):.3g}, on the last 10 s = "
              f"{_window_peak(t, delta, t_final - 10, t_final):.3g}")
        p = _plot(out / f"{fig}_observation_errors.png", t, delta.T,
                  [f"delta_{i + 1}" for i in range(ex.corp.N)], _DELTA_LABEL,
                  f"Observation errors, tau1 = {tau1}, tau2 = {tau2}, mu = {mu_th}")
        print(f"  plot {p.name}")
        if tau1 != tau2:
            p = _plot(out / "fig6_4_tracking_errors.png", t, e.T,
                      [f"e_{i + 1}" for i in range(ex.corp.N)], _E_LABEL,
                      f"Tracking errors (6.56), tau1 = {tau1}, tau2 = {tau2}, mu = {mu_th}")
            print(f"  plot {p.name}")
            prog.step(f"noisy measurements (6.47): two simulations ({t_final:g} s)")
            ok &= _noisy_case(ex, out, mu_th, tau1, tau2, K1, K2, t_final, family, sa)
    return ok


def _designed_ch6(out, ex, family, h, mu_th, exact, taus, t_final, prog) -> bool:
    """Issue 14: the predictor observer's ``mu`` designed for the fastest certified decay at
    the thesis's delays (:func:`lmicoop.delay.fastest_certified_gain`, ``method="interval"``:
    16 gains up to 0.95 x the exact gain margin ranked by the spectrum, refined by golden
    section, the fastest certified at 0.99 x its exact rate), beside the thesis's ``mu``; the
    certificate saved and verified; the observation errors simulated at both gains."""
    from ..certificate import Certificate
    from .gain_decay import fastest_certified_gain
    from .simulate import simulate_delay

    tau1, tau2 = taus
    prog.step(f"case tau1 = {tau1}, tau2 = {tau2}: mu designed for the fastest certified decay")
    d = fastest_certified_gain(family, h, mus=np.geomspace(mu_th, 0.95 * exact, 16),
                               thesis_mu=mu_th, method="interval", refine=3)
    stem = f"designed_ch6_tau1_{tau1:g}_tau2_{tau2:g}"
    path = d.certificate.save(out / f"{stem}.json")
    rep = Certificate.load(path).verify(mode="auto")
    print(f"  designed for the delays ({d.time_s:.1f} s):")
    for line in d.lines():
        print(f"    {line}")
    print(f"    {path.name} ({d.certificate.kind}): {'VERIFIED' if rep.ok else 'FAILED'}")
    peaks = []
    for mu in (d.mu, mu_th):
        loop = closed_loop_ch6(ex, mu, tau1=tau1, tau2=tau2)
        t, z = simulate_delay(loop, h=h, history=_history(ex, loop.n), t_final=t_final, dt=0.02)
        delta = np.abs(_errors(ex, t, z)[0]).sum(axis=2)
        peaks.append(_window_peak(t, delta, 0.5 * t_final, t_final))
    print(f"    simulation: max delta_i on [{0.5 * t_final:g}, {t_final:g}] = {peaks[0]:.3g} at "
          f"the designed mu, {peaks[1]:.3g} at the thesis's")
    return bool(rep.ok and d.certified_decay <= d.exact_decay
                and d.certified_decay > d.thesis_exact_decay and all(np.isfinite(peaks)))


def _noisy_case(ex, out, mu, tau1, tau2, K1, K2, t_final, family, sa) -> bool:
    """(6.47)-(6.51): noisy measurements ``xi_i = 0.3 sin^2 t`` and the ISS bound (6.51).

    (6.51) has unspecified constants ``alpha_1, sigma_1``; we take ``sigma_1 =
    0.9 |Re s_max|`` (rightmost characteristic root of the error system) and fit
    ``alpha_1`` to the noise-free response from the same initial history, and use
    ``||B_xi||`` (``B_xi = mu (I (x) e^{tau2 S}) blkdiag(a_i0 G_i)``, the input
    matrix of ``xi``) for ``||M_1||``.  An estimate, not a proof.
    """
    from scipy.linalg import block_diag

    from .simulate import simulate_delay

    h = max(tau1, tau2)
    free = closed_loop_ch6(ex, mu, tau1=tau1, tau2=tau2, K1=K1, K2=K2)
    noisy = closed_loop_ch6(ex, mu, tau1=tau1, tau2=tau2, K1=K1, K2=K2, noise=NOISE_AMPLITUDE)
    t, zf = simulate_delay(free, h=h, history=_history(ex, free.n), t_final=t_final, dt=0.02)
    _t, zn = simulate_delay(noisy, h=h, history=_history(ex, noisy.n), t_final=t_final, dt=0.02)
    eta_f, _ = _errors(ex, t, zf)
    eta_n, e_n = _errors(ex, t, zn)
    nf = np.linalg.norm(eta_f.reshape(len(t), -1), axis=1)
    nn = np.linalg.norm(eta_n.reshape(len(t), -1), axis=1)
    sigma1 = 0.9 * max(-sa, 1e-6)
    hist_norm = float(np.linalg.norm(W0))  # ||eta~||_inf on [-h, 0] (eta = 0, |w| constant)
    alpha1 = float(np.max(nf * np.exp(sigma1 * t))) / (math.sqrt(1 + h) * hist_norm)
    a0 = ex.corp.graph.leader_weights
    Bxi = mu * np.kron(np.eye(ex.corp.N), expm(tau2 * ex.S)) @ block_diag(
        *[a0[i] * G for i, G in enumerate(ex.gains)])
    p_tot = sum(G.shape[1] for G in ex.gains)
    xi_norm = NOISE_AMPLITUDE * np.sin(t) ** 2 * math.sqrt(p_tot)
    nb = float(np.linalg.norm(Bxi, 2))
    conv = np.zeros_like(t)
    for k in range(1, len(t)):  # int_0^t e^{-sigma1 (t - s)} ||xi(s)|| ds (trapezoid)
        dtk = t[k] - t[k - 1]
        decay = math.exp(-sigma1 * dtk)
        conv[k] = decay * conv[k - 1] + 0.5 * dtk * (decay * xi_norm[k - 1] + xi_norm[k])
    bound = alpha1 * (np.exp(-sigma1 * t) * math.sqrt(1 + h) * hist_norm + nb * conv)
    held = bool(np.all(nn <= bound * (1 + 1e-9)))
    tail = t >= t_final - 10
    print(f"\nNoisy measurements (6.47), xi_i = {NOISE_AMPLITUDE} sin^2 t, tau1 = {tau1}, "
          f"tau2 = {tau2}, mu = {mu}:")
    print(f"  (6.51) with sigma_1 = {sigma1:.4g} (0.9 |Re s_max|), alpha_1 = {alpha1:.4g} "
          f"(fitted), ||B_xi|| = {nb:.4g}: bound held along the simulation: {held}")
    print(f"  ||eta~|| on the last 10 s: max {float(np.max(nn[tail])):.4g} (noise-free "
          f"{float(np.max(nf[tail])):.4g}); ISS level alpha_1 ||B_xi|| sup||xi|| / sigma_1 = "
          f"{alpha1 * nb * NOISE_AMPLITUDE * math.sqrt(p_tot) / sigma1:.4g}")
    p = _plot(out / "fig6_noisy_observation_error.png", t, [nn, nf],
              ["||eta~|| with noise (6.47)", "||eta~|| noise-free"], "||eta~(t)|| (problem units)",
              f"Noisy measurements xi_i = {NOISE_AMPLITUDE} sin^2 t and the bound (6.51)",
              extra=[(bound, "(6.51) estimate", "k--")])
    p2 = _plot(out / "fig6_noisy_tracking_errors.png", t, e_n.T,
               [f"e_{i + 1}" for i in range(ex.corp.N)], _E_LABEL,
               "Tracking errors with noisy measurements (6.47)")
    print(f"  plots {p.name}, {p2.name}")
    return bool(np.all(np.isfinite(zn)))


# ---------------------------------------------------------------------------
# Chapter 7
# ---------------------------------------------------------------------------


def _designed_ch7(out: Path, ex, mu: float, common, prog) -> bool:
    """Issue 14: the observer designed for the delay (``lc.delay.design``: a phase-advance
    coupling ``exp(S theta)`` on the delayed terms, the thesis's ``G_i`` and ``mu``) beside the
    thesis's gains, for a common constant delay; certificates saved and verified."""
    from .spectrum import exact_delay_margin
    from .synthesis import design_delay_observer

    thesis_h = exact_delay_margin(common)
    print(f"\nDesigned for the delay (mu = {mu}, thesis G_i, coupling exp(S theta) on the delayed "
          f"terms; common constant delay; thesis gains: exact margin {thesis_h:.6g})")
    ok = True
    for label, rng, stem, kw in (("[0, 0.85]", (0.0, 0.85), "designed_ch7_0_0p85",
                                  {"thetas": (0.0, 0.2, 0.4, 0.6)}),
                                 ("[0.6, 1.6]", (0.6, 1.6), "designed_ch7_0p6_1p6", {})):
        prog.step(f"design for the delay range {label}")
        d = design_delay_observer(lambda m: ex.observer_error(m, delays="common"), ex.S,
                                  ex.corp.N, rng, mu=mu, **kw)
        rep = d.verify("auto")
        ok &= bool(rep.ok)
        path = d.certificate.save(out / f"{stem}.json")
        what = (f"h = {d.certified_h:.6g} (a constant-delay LK certificate at that h)"
                if rng[0] == 0.0 else f"every constant h in [{rng[0]:g}, {rng[1]:g}]")
        print(f"  range {label}: theta = {d.theta:.6g}, exact window ({d.exact_window[0]:.6g}, "
              f"{d.exact_window[1]:.6g}); certified {what} ({d.certificate.kind}, {path.name}: "
              f"{'VERIFIED' if rep.ok else 'FAILED'})")
    return ok and _designed_corp_ch7(out, ex, mu, prog)


def _g(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def _designed_corp_ch7(out: Path, ex, mu: float, prog) -> bool:
    """Issue 14: the whole CORP for the range [0, 0.85] (``lc.delay.design_corp_for_delay``:
    the observer above, ``K1_i`` by an LMI at the observer's certified rate, ``K2_i`` from the
    regulator equations) beside the thesis's ``K1``; its certificate saved and verified, and
    the closed loop simulated against the certified envelope of the observer error."""
    from .corp_design import design_corp_for_delay
    from .network import DelayNetwork

    prog.step("the whole CORP designed for the delay range [0, 0.85]")
    net = DelayNetwork(ex.corp, ex.gains, mu, 1.0, name="ch7")
    d = design_corp_for_delay(net, (0.0, 0.85), mu=mu, thesis={"mu": mu, "K1_first": [[-8, -4]]})
    from ..certificate import Certificate

    path = d.certificate.save(out / "designed_ch7_corp_0_0p85.json")
    rep = Certificate.load(path).verify(mode="auto")
    prog.step("closed loop simulated against the envelope")
    chk = d.check_envelope(dt=0.05)
    K1 = np.asarray(d.gains["K1"][0]).round(4).tolist()
    K2 = np.asarray(d.gains["K2"][0]).round(4).tolist()
    print(f"  whole CORP for [0, 0.85] ({d.certificate.kind}, {path.name}: "
          f"{'VERIFIED' if rep.ok else 'FAILED'}): K1_1 = {K1} (thesis [[-8, -4]]), K2_1 = {K2}; "
          f"certified rate of the cascade {_g(d.rate)} for every constant delay of the "
          f"range; envelope kappa up to {_g(d.kappa)} (at the LK points); "
          f"simulated worst ratio to it {_g(chk.worst_ratio)} "
          f"({'inside' if chk.inside else 'OUTSIDE'})")
    return bool(rep.ok and chk.inside) and _designed_corp_ch7_fast(out, ex, mu, prog)


def _designed_corp_ch7_fast(out: Path, ex, mu: float, prog) -> bool:
    """Issue 14: the whole CORP for fast-varying delays in [0, 0.6] (one delay function on
    every link): stability certified beyond the range, a decay rate for *every* delay function
    of the range (Wirtinger on ``z = e^{alpha t} x`` at the coefficient vertices) and its
    envelope, against switching delays in the simulation."""
    from ..certificate import Certificate
    from .corp_design import design_corp_for_delay
    from .network import DelayNetwork, network_links

    prog.step("the whole CORP designed for fast-varying delays in [0, 0.6]")
    groups = {lk: "all" for lk in network_links(ex.corp)}
    net = DelayNetwork(ex.corp, ex.gains, mu, 1.0, name="ch7 fast", variation="fast",
                       groups=groups)
    d = design_corp_for_delay(net, (0.0, 0.6), mu=mu, method="wirtinger")
    path = d.certificate.save(out / "designed_ch7_corp_fast_0_0p6.json")
    rep = Certificate.load(path).verify(mode="auto")
    chk = d.check_envelope(dt=0.05)
    print(f"  fast-varying delays in [0, 0.6] ({d.certificate.kind}, {path.name}: "
          f"{'VERIFIED' if rep.ok else 'FAILED'}): theta = {d.theta:.4g}, stable for every "
          f"delay function in [0, {_g(d.certified_h)}]; certified rate {_g(d.rate)} for every "
          f"delay function of the range (constant-delay exact rates >= "
          f"{_g(d.info['varying_decay']['exact_constant_upper'])}); envelope kappa "
          f"{_g(d.kappa)}; switching delays: worst ratio {_g(chk.worst_ratio)} "
          f"({'inside' if chk.inside else 'OUTSIDE'})")
    return bool(rep.ok and chk.inside and d.rate is not None)


def run_ch7_example(out_dir: Path, *, t_final: float = 300.0) -> bool:
    """Example 7.4: largest certified delay of the observer (7.3) at ``mu = 0.06``.

    Table: the thesis bound (7.11) ``D_bar = 0.0106`` and the certified ``h`` of
    each LK method -- constant delay common to all links (Jensen, Wirtinger,
    Bessel-Legendre N=2), one fast-varying delay (Jensen / Wirtinger + RCC), and
    the thesis's four heterogeneous fast-varying delay functions (Jensen + RCC) --
    against the exact constant-delay margin.  Plots: observation errors
    ``||eta~_i||`` (Fig. 7.1) and tracking errors (Fig. 7.2) with the thesis's
    delay functions, and the same delay functions scaled up to the certified
    fast-varying bound.  Returns True when every certificate verifies and lies
    below the exact margin and every simulation stays finite.
    """
    from .closed_forms import thesis_bounds_ch7, thesis_example_ch6
    from .search import certify_max_delay
    from .simulate import simulate_delay
    from .spectrum import exact_delay_margin

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ex = thesis_example_ch6()
    mu = ex.printed["ch7"]["mu"]
    prog = Progress("ch7")
    _A, _B, K1, K2 = followers_ch6(ex)
    print("== Example 7.4 (thesis ch. 7): three observers (7.3), time-varying delays ==")
    print(f"followers: double integrators, K1 = {K1.ravel().tolist()}, K2 = U - K1 X = "
          f"{np.round(K2.ravel(), 10).tolist()} (thesis: {K2_THESIS.ravel().tolist()})")
    ok = bool(np.allclose(K2, K2_THESIS, atol=1e-8))
    tb = thesis_bounds_ch7(ex, mu=mu)
    common = ex.observer_error(mu, delays="common")
    hetero = ex.observer_error(mu)
    t0 = time.perf_counter()
    prog.step("exact constant-delay margin")
    exact = exact_delay_margin(hetero)
    t_exact = time.perf_counter() - t0
    runs = [
        ("constant, common: Jensen", common, dict(method="jensen")),
        ("constant, common: Wirtinger", common, dict(method="wirtinger")),
        ("constant, common: Bessel-Legendre N=2", common,
         dict(method="bessel-legendre", order=2)),
        ("fast, common: Jensen + RCC", common, dict(variation="fast", method="jensen")),
        ("fast, common: Wirtinger + RCC", common, dict(variation="fast", method="wirtinger")),
        ("fast, 4 delay functions: Jensen + RCC", hetero,
         dict(variation="fast", method="jensen")),
    ]
    rows = []
    for label, s, kw in runs:
        prog.step(f"largest delay certified by LK, {label}")
        rows.append((label, certify_max_delay(s, rtol=1e-3, **kw)))
    _table(f"Observer error (7.4), mu = {mu}: largest certified delay (exact constant-delay "
           f"margin {exact:.6f}, {t_exact:.2f} s)",
           [("thesis (7.11), fast, 4 delays: D_bar", tb["D_bar_711"])], rows, exact, "h")
    print(f"  alpha/mu = {tb['alpha_per_mu']:.6f}, mu* (7.23) = {tb['mu_star_723']:.6f} "
          f"(thesis 0.0731), D_bar = {tb['D_bar_711']:.6f} (thesis 0.0106)")
    ok &= _save_certificates(out, "ch7", rows, exact)
    ok &= _two_sided(out, "ch7_common", lambda x: (common, x, None), exact, rows[:3], "h")
    ok &= _designed_ch7(out, ex, mu, common, prog)
    b_fast = rows[-1][1]

    loop, keys = closed_loop_ch7(ex, mu, K1=K1, K2=K2)
    funcs = [ex.delay_functions[k] for k in keys]
    dmax = ex.printed["ch7"]["D"]
    sims = [("fig7_1", funcs, f"thesis delays (D = {dmax})")]
    if b_fast.certified:
        s = 0.98 * b_fast.value / dmax
        sims.append(("fig7_scaled", [(lambda t, f=f: s * f(t)) for f in funcs],
                     f"delays scaled x{s:.1f} (D = {s * dmax:.3g} < certified {b_fast.value:.4g})"))
    for stem, delays, what in sims:
        prog.step(f"simulation ({t_final:g} s), {what}")
        t, z = simulate_delay(loop, delays=delays, history=_history(ex, loop.n),
                              t_final=t_final, dt=0.005)
        eta, e = _errors(ex, t, z)
        dn = np.linalg.norm(eta, axis=2)
        ok &= bool(np.all(np.isfinite(z)))
        print(f"  simulation, {what}: max ||eta~_i|| on [0, 10] = "
              f"{_window_peak(t, dn, 0, 10):.3g}, on the last 10 s = "
              f"{_window_peak(t, dn, t_final - 10, t_final):.3g}; max |e_i| on the last 10 s = "
              f"{_window_peak(t, e, t_final - 10, t_final):.3g}")
        p = _plot(out / f"{stem}_observation_errors.png", t, dn.T,
                  [f"||eta~_{i + 1}||" for i in range(ex.corp.N)], "||eta~_i(t)|| (problem units)",
                  f"Observation errors (7.3), mu = {mu}, {what}")
        fig2 = "fig7_2" if stem == "fig7_1" else f"{stem}"
        p2 = _plot(out / f"{fig2}_tracking_errors.png", t, e.T,
                   [f"e_{i + 1}" for i in range(ex.corp.N)], _E_LABEL,
                   f"Tracking errors (7.27), {what}")
        print(f"  plots {p.name}, {p2.name}")
    return ok
