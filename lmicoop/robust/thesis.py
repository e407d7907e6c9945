"""Example 3.6 of the thesis end to end (used by ``lmicoop example ch3``): all the I/O lives here.

Data: the nominal agents, leader and digraph of Example 2.6, the perturbations (3.27),
the gains printed in Section 3.6 and the uncertain ``C, D, F`` given after Fig. 3.2
with the claimed residual norms.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..plots import _finish, _plt, agent_color, agent_style

__all__ = [
    "THESIS_RESIDUALS",
    "CH3_FIXED",
    "ch3_problem",
    "ch3_thesis_gains",
    "ch3_perturbation",
    "ch3_uncertainty",
    "ch3_cdf_uncertainty",
    "residual_table",
    "best_norm",
    "plot_errors",
    "plot_residual",
    "plot_margins",
    "run_ch3_example",
    "ch3_problem_mapping",
]

#: ``||e_i||`` printed after Fig. 3.2 for agents 1..4.
THESIS_RESIDUALS = (0.789, 1.4, 1.913, 2.367)

#: Structural entries of the double integrators that (3.27) leaves alone: the first row of
#: ``A``, ``B`` and ``E`` (``x1' = x2``).
CH3_FIXED = {"A": [(0, 0), (0, 1)], "B": [(0, 0)], "E": [(0, 0), (0, 1), (0, 2), (0, 3)]}


def ch3_problem():
    """Example 3.6: the nominal data of Example 2.6 (same agents, leader and digraph)."""
    from ..examples import ch2_problem

    return ch2_problem()


def ch3_thesis_gains(feedback: str = "state") -> dict:
    """Gains printed in Section 3.6 (``K1``, ``K2``; ``J`` for output feedback) plus the
    ch. 2 observer gains ``G`` (transposed to ``q x p_i``) and ``P = 1.5 I``."""
    from ..examples import ch2_thesis_gains

    tg = ch2_thesis_gains()
    out = {"K1": np.array([[-40.0, -13.0]]), "K2": np.array([[-14.0, -39.0, -27.0, -36.0]]),
           "G": [None if g is None else np.array(g, dtype=float) for g in tg["G"]],
           "P": np.array(tg["P"], dtype=float)}
    if feedback == "output":
        out["J"] = np.array([[-8.0], [-4.0]])
    return out


def ch3_perturbation(i: int, *, cdf: bool = False) -> dict:
    """The perturbation (3.27) of agent ``i`` (and, with ``cdf``, the dC, dD, dF of Section 3.6)."""
    d = {"A": np.array([[0.0, 0.0], [0.1 * i, 0.2 * i]]),
         "B": np.array([[0.0], [0.2 * i]]),
         "E": np.array([[0.0, 0.0, 0.0, 0.0], [0.2 * i, 0.0, 0.2 * i, 0.0]])}
    if cdf:
        d.update({"C": np.array([[0.1 * i, 0.0]]), "D": np.array([[0.1 * i]]),
                  "F": np.array([[0.0, 0.1 * i, 0.0, 0.1 * i]])})
    return d


def ch3_uncertainty(problem=None, *, symmetric: bool = False):
    """The direction (3.27), ``theta in [0, 1]`` (``eps = 1`` is (3.27) itself)."""
    from .uncertainty import Uncertainty

    problem = problem or ch3_problem()
    return Uncertainty.along(problem, {i: ch3_perturbation(i) for i in range(1, problem.N + 1)},
                             symmetric=symmetric, fixed=CH3_FIXED, name="(3.27)")


def ch3_cdf_uncertainty(problem=None):
    """(3.27) together with the uncertain ``C, D, F`` of Section 3.6, one direction."""
    from .uncertainty import Uncertainty

    problem = problem or ch3_problem()
    return Uncertainty.along(problem, {i: ch3_perturbation(i, cdf=True)
                                       for i in range(1, problem.N + 1)},
                             fixed=CH3_FIXED, name="(3.27) + dC, dD, dF")


def ch3_problem_mapping(*, cdf: bool = False) -> dict:
    """The problem file of Example 3.6 (``examples/ch3.yaml``; ``cdf``: ``examples/ch3_cdf.yaml``)
    from the data above: Example 2.6's agents, the direction (3.27) (with ``cdf`` the uncertain
    ``C, D, F`` of Section 3.6, output feedback), the fixed entries and the printed gains."""
    from ..examples import builtin_problem_file
    from ..model.io import plain

    raw = builtin_problem_file("ch2").raw
    N = len(raw["agents"])
    tg = ch3_thesis_gains("output")
    return {
        "kind": "robust",
        "name": "thesis-ch3-cdf" if cdf else "thesis-ch3",
        "description": ("Example 3.6 (Section 3.6): Example 2.6's agents, perturbation (3.27)"
                        + (" with the uncertain C, D, F given after Fig. 3.2" if cdf else "")),
        **{k: raw[k] for k in ("leader", "defaults", "agents", "graph")},
        "uncertainty": {
            "name": "(3.27) + dC, dD, dF" if cdf else "(3.27)",
            "direction": [plain(ch3_perturbation(i, cdf=cdf)) for i in range(1, N + 1)],
            "fixed": {k: [list(e) for e in v] for k, v in CH3_FIXED.items()},
        },
        "thesis_gains": plain({k: tg[k] for k in ("K1", "K2", "J", "G", "P")}),
        "design": {"feedback": "output" if cdf else "state", "mu": 1.0},
    }


def residual_table(design, *, w0=None) -> list:
    """Per agent: the residual map ``R_i`` and its candidate norms (see
    :meth:`~lmicoop.robust.residual.ResidualError.norms`), next to the thesis value."""
    rows = []
    for k, res in enumerate(design.residuals):
        if res is None:
            rows.append({"agent": k + 1, "R": None, "norms": None})
            continue
        rows.append({"agent": k + 1, "R": res.R, "norms": res.norms(w0),
                     "thesis": THESIS_RESIDUALS[k] if k < len(THESIS_RESIDUALS) else None})
    return rows


def best_norm(rows) -> tuple[str, float]:
    """The candidate norm closest to the thesis values (largest relative error over agents)."""
    best, err = "", float("inf")
    names = rows[0]["norms"].keys()
    for nm in names:
        e = max(abs(r["norms"][nm] / r["thesis"] - 1) for r in rows)
        if e < err:
            best, err = nm, e
    return best, err


def plot_errors(traj, path, *, title: str):
    """``e_i(t)`` of every agent (cf. Figs. 3.1-3.2)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.8))
    n = traj.e.shape[1]
    for i in range(n):
        ax.plot(traj.t, traj.e[:, i, 0], label=f"e_{i + 1}", **agent_style(i, n))
    return _finish(fig, ax, path, ylabel="e_i(t) (problem units)", title=title,
                   legend={"ncol": 4, "fontsize": 8})


def plot_residual(match, design, path):
    """Last periods of ``e_i(t)`` (simulated) over the computed ``R_i w(t)`` (3.26)."""
    plt = _plt()
    tr = match.trajectory
    T = design.residuals[0].period
    m = tr.t >= tr.t[-1] - 2 * T

    fig, ax = plt.subplots(figsize=(7, 3.8))
    for k, res in enumerate(design.residuals):
        ax.plot(tr.t[m], tr.e[m, k, 0], lw=2.6, alpha=0.45, color=agent_color(k),
                label=f"e_{k + 1} simulated")
        ax.plot(tr.t[m], tr.w[m] @ res.R[0], "--", color=agent_color(k), lw=1.1,
                label=f"R_{k + 1} w(t)")
    return _finish(fig, ax, path, ylabel="residual e_i(t) (problem units)",
                   title="Residual error (3.26) with uncertain C, D, F: simulation vs R_i w(t)",
                   legend={"ncol": 4, "fontsize": 7})


def plot_margins(design, path, *, title: str):
    """Spectral abscissa along the vertex rays, certified eps and exact limit per agent."""
    plt = _plt()

    fig, ax = plt.subplots(figsize=(7, 3.8))
    for r in design.robustness:
        c = agent_color(r.agent - 1)
        for v, lim in enumerate(r.vertex_limits):
            ax.plot(lim.t, lim.abscissa, lw=1.2, color=c,
                    label=f"agent {r.agent}" if v == 0 else None)
            if r.eps_certified is not None and np.isfinite(r.eps_certified):
                ax.axvline(r.eps_certified, color=c, ls="--", lw=0.8)
            if lim.found:
                ax.plot([lim.t_star], [0.0], "o", color=c)
    ax.axhline(0.0, color="k", lw=0.8)
    return _finish(fig, ax, path, xlabel="eps (scale of the perturbation direction)",
                   ylabel="max Re lambda(A_c) [1/s]", title=title, legend={"fontsize": 7})


def _f(x, nd=4) -> str:
    if x is None:
        return "-"
    if not np.isfinite(x):
        return "inf"
    return f"{x:.{nd}g}"


def _margin_table(design) -> str:
    lines = ["  agent | given abscissa | eps certified | exact limit (ray)       | cert/exact"
             " | guardian: certified <= exact <= refuted (gap)"]
    for r in design.robustness:
        lim = min(r.vertex_limits, key=lambda L: L.t_star) if r.vertex_limits else None
        ex = r.eps_exact
        note = "" if r.exact else " (upper bound)"
        if lim is not None and lim.found:
            ex_s = f"{_f(ex, 6)} at w={_f(lim.omega, 4)}{note}"
        else:
            bound = lim.t_max if lim is not None else float("nan")
            ex_s = f"> {_f(bound)} (searched up to {_f(bound)})"
        ratio = (r.eps_certified / ex) if (r.eps_certified is not None and np.isfinite(ex)
                                           and ex > 0) else None
        seg = r.segment
        if seg is None:
            two = "-" if r.exact else "- (several parameters: not decided exactly)"
        elif seg.refuted is None:
            two = f"{_f(seg.certified, 10)} <= exact (nothing refuted up to {_f(seg.eps_max)})"
        else:
            two = (f"{_f(seg.certified, 10)} <= exact <= {_f(seg.refuted, 10)} "
                   f"({100 * seg.gap:.1g} %)")
        lines.append(f"  {r.agent:5d} | {_f(r.given_abscissa, 5):>14} | "
                     f"{_f(r.eps_certified, 6):>13} | {ex_s:<23} | {_f(ratio, 3):>10} | {two}")
    return "\n".join(lines)


def run_ch3_example(out_dir: Path, *, t_final: float = 40.0) -> bool:
    """Example 3.6: internal model, gains, certificates (exact and fast), margins, residuals,
    simulations and plots.  Prints a report; returns overall success."""
    from ..progress import Progress
    from ..verify import verify_file
    from .design import design_robust_corp
    from .residual import robust_closed_loop
    from .simulate import residual_match, simulate_robust

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prob = ch3_problem()
    ok = True
    prog = Progress("ch3")
    print("== Example 3.6 (thesis ch. 3): robust CORP with a p-copy internal model ==")

    cases = [
        ("thesis_state", "state", ch3_uncertainty(prob), ch3_thesis_gains("state"),
         "thesis gains, state feedback (3.4), direction (3.27), theta in [0, 1]"),
        ("thesis_state_sym", "state", ch3_uncertainty(prob, symmetric=True),
         ch3_thesis_gains("state"), "thesis gains, state feedback, (3.27) with theta in [-1, 1]"),
        ("thesis_output", "output", ch3_uncertainty(prob), ch3_thesis_gains("output"),
         "thesis gains, output feedback (3.19), direction (3.27)"),
        ("thesis_output_cdf", "output", ch3_cdf_uncertainty(prob), ch3_thesis_gains("output"),
         "thesis gains, output feedback, (3.27) + uncertain C, D, F"),
        ("designed_state", "state", ch3_uncertainty(prob), None,
         "designed gains (LMI, decay 0.5), state feedback, (3.27)"),
        ("designed_output", "output", ch3_uncertainty(prob), None,
         "designed gains (LMI, decay 0.5; J decay 2), output feedback, (3.27)"),
    ]
    designs = {}
    for key, fb, unc, gains, label in cases:
        opts = {"gains": gains} if gains is not None else {}
        prog.step(label)
        d = design_robust_corp(prob, fb, unc, **opts)
        designs[key] = d
        if key == "thesis_state":
            im = d.internal_model
            print("\n-- internal model (3.5) --")
            print(f"minimal polynomial of S: {im.polynomial} = "
                  + " * ".join(f"({f})" + (f"^{k}" if k > 1 else "") for f, k in im.factors)
                  + "  (thesis (3.28): companion form of s^4 + 5 s^2 + 4)")
            print(f"T1 = gamma =\n{np.array2string(im.gamma, precision=3)}\nT2 = beta^T = "
                  f"{im.beta.ravel().tolist()}  (p = {im.p} copy)")
            print(d.report)
            ag, g = prob.agent(1), d.gains[0]
            ev = np.linalg.eigvals(robust_closed_loop(ag, g, im, "state"))
            print(f"\nthesis K1 = {g['K1'].ravel().tolist()}, K2 = {g['K2'].ravel().tolist()}: "
                  "eig A_nc (3.8) = " + ", ".join(f"{z.real:.4f}{z.imag:+.4f}j" for z in
                                                  sorted(ev, key=lambda z: -z.real)))
        print(f"\n-- {label} --")
        if gains is None:
            g = d.gains[0]
            txt = f"K1 = {np.round(g['K1'], 4).ravel().tolist()}, " \
                  f"K2 = {np.round(g['K2'], 4).ravel().tolist()}"
            if "J" in g:
                txt += f", J = {np.round(g['J'], 4).ravel().tolist()}"
            print(f"designed (all agents): {txt}")
        path = d.certificate.save(out / f"ch3_{key}.json")
        exact, fast = (verify_file(path, mode=m) for m in ("exact", "fast"))  # the file
        failed = [c.name for c in exact.claims if not c.holds]
        print(f"certificate {path.name}: {len(d.certificate.claims)} claims, exact "
              f"{'VERIFIED' if exact.ok else 'FAILED'}, fast "
              f"{'VERIFIED' if fast.ok else 'FAILED'}" + (f"; not holding: {failed}"
                                                          if failed else ""))
        print(_margin_table(d))
        bad = [r.agent for r in d.robustness if r.given_hurwitz is False]
        if bad:
            print(f"  the given perturbation DESTABILIZES agent(s) {bad} (no Hurwitz claim "
                  "for them; reported, not hidden)")
        for r in d.robustness:
            if r.eps_certified is not None and r.eps_certified > r.eps_exact * (1 + 1e-9):
                print(f"  ERROR: agent {r.agent}: certified eps above the exact limit")
                ok = False
        ok = ok and exact.ok and fast.ok

    prog.step("residual error (3.26) and its simulation")
    print("\n-- residual error (3.26): output feedback, thesis gains, (3.27) + dC, dD, dF --")
    dcdf = designs["thesis_output_cdf"]
    rows = residual_table(dcdf)
    print("  e_i(t) -> R_i w(t); norms for w(0) = (1, 1, 1, 1) where they depend on w(0)")
    print("  agent | R_i                                  | peak   | rms    | L2/period | "
          "||R||_inf | ||R||_F | thesis")
    for r in rows:
        n = r["norms"]
        print(f"  {r['agent']:5d} | {np.array2string(r['R'].ravel(), precision=4):36} | "
              f"{n['peak']:.4f} | {n['rms']:.4f} | {n['l2_period']:9.4f} | "
              f"{n['coef_inf']:9.4f} | {n['coef_fro']:.4f}  | {r['thesis']}")
    nm, err = best_norm(rows)
    print(f"  closest to the thesis: '{nm}' (max relative deviation {100 * err:.1f} %); no "
          "candidate reproduces all four printed values")
    m = residual_match(dcdf)
    print(f"  simulation ({m.t_final:.0f} s, last period): amplitudes "
          f"{[round(v, 4) for v in m.simulated]} vs computed {[round(v, 4) for v in m.computed]}"
          f", max relative error {100 * max(m.relative_error):.2e} % -> "
          f"{'OK' if m.ok else 'MISMATCH'} (tolerance 1 %)")
    ok = ok and m.ok

    print("\n-- simulations and plots --")
    prog.step("simulations and plots")
    figs = []
    for key, fig, title in (
            ("thesis_state", "fig3_1_state_feedback.png",
             "Regulated errors, state feedback (3.4), perturbation (3.27) (cf. Fig. 3.1)"),
            ("thesis_output", "fig3_2_output_feedback.png",
             "Regulated errors, output feedback (3.19), perturbation (3.27) (cf. Fig. 3.2)")):
        tr = simulate_robust(designs[key], perturbation="given", t_final=t_final)
        figs.append(plot_errors(tr, out / fig, title=title))
        peak = float(np.max(np.abs(tr.e)))
        print(f"{key}: |e| peak {peak:.3g}, |e(T)| max {np.max(np.abs(tr.e[-1])):.3g} at "
              f"T = {t_final:g} s (slow loop: nominal abscissa "
              f"{designs[key].nominal_abscissa[0]:.4f})")
    figs.append(plot_residual(m, dcdf, out / "fig3_residual_cdf.png"))
    figs.append(plot_margins(designs["thesis_output"], out / "fig3_margins_output.png",
                             title="Output feedback, thesis gains: abscissa along (3.27); "
                                   "dashed = certified eps"))
    figs.append(plot_margins(designs["thesis_state_sym"], out / "fig3_margins_state_sym.png",
                             title="State feedback, thesis gains: abscissa along (3.27), "
                                   "theta in [-1, 1]"))
    print("plots: " + ", ".join(f.name for f in figs))
    return ok
