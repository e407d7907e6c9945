"""Thesis ch. 4 and 5 examples: data, reproduction, end-to-end runs (``lmicoop example ch4/ch5``).

The six graphs of Example 4.5 and the five of Section 5.3 are only drawn in the thesis
(Figs. 4.1, 4.2, 5.3, 5.5).  We use the following sets, consistent with every statement of the
text (documented in ``docs/switching.md``); an edge ``s -> t`` means *t listens to s*:

Example 4.5 (six modes, period T* = 1 s, (4.29))::

    G1: 0 -> 1           G4: 1 -> 3
    G2: 0 -> 2           G5: 3 -> 2
    G3: 2 -> 1           G6: 2 -> 1, 1 -> 3

The leader reaches agent 1 only in mode 1 and agent 2 only in mode 2 (4.30); the union of the
followers' edges is the cycle 1 -> 3 -> 2 -> 1 plus nothing else (strongly connected, Fig. 4.2);
in G1 u G2 u G4 u G6 agent 2 receives from no follower, so it is not strongly connected and
agent 2 never learns ``w_1, w_2`` (Fig. 4.6).

Section 5.3 (five modes, period 0.005 s, same union as Fig. 4.2)::

    G1: 0 -> 1, 2 -> 1   G3: 2 -> 1   G5: 3 -> 2, 1 -> 3
    G2: 0 -> 2, 3 -> 2   G4: 1 -> 3

In G1 u G2 u G4 (Fig. 5.5) the leader reaches every follower (the connectivity the prior
methods ask for) and the followers are strongly connected, but no agent ever detects ``w``
alone, which the prior methods [41], [49] need.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..plots import _finish, _plt, agent_style

__all__ = [
    "ch4_topology",
    "ch4_signal",
    "ch4_thesis_gains",
    "ch4_reproduction",
    "ch5_topology",
    "ch5_signal",
    "ch5_thesis_gains",
    "ch5_motor_parameters",
    "averaging_counterexamples",
    "ch5_tracking",
    "run_ch4_example",
    "run_ch5_example",
    "ch4_problem_mapping",
    "ch5_problem_mapping",
]

S1 = np.array([[0.0, -1.0], [1.0, 0.0]])

CH4_EDGES = {1: [(0, 1)], 2: [(0, 2)], 3: [(2, 1)], 4: [(1, 3)], 5: [(3, 2)],
             6: [(2, 1), (1, 3)]}
CH5_EDGES = {1: [(0, 1), (2, 1)], 2: [(0, 2), (3, 2)], 3: [(2, 1)], 4: [(1, 3)],
             5: [(3, 2), (1, 3)]}
CW1 = np.hstack([np.eye(2), np.zeros((2, 2))])
CW2 = np.hstack([np.zeros((2, 2)), np.eye(2)])


def _blk(*Ms):
    from scipy.linalg import block_diag

    return block_diag(*Ms)


def ch4_topology(*, output_feedback: bool = True):
    """Example 4.5: three double integrators, leader ``S = blkdiag(S1, 2 S1)``, six graphs."""
    from ..model import Agent, Digraph, Exosystem
    from .topology import SwitchingTopology

    S = _blk(S1, 2 * S1)
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    E1 = np.array([[0, 0, 0, 0], [1, 0, 0, 0]], dtype=float)
    E2 = np.array([[0, 0, 0, 0], [0, 0, 1, 0]], dtype=float)
    E3 = np.zeros((2, 4))
    F = np.array([[1.0, 0, 1, 0]])
    Cx = np.array([[0.0, 0.0], [0.5, 1.0]]) if output_feedback else None
    agents = [Agent(A=A, B=B, C=C, D=0, E=Ei, F=F, Cx=Cx, name=f"agent {i}")
              for i, Ei in enumerate((E1, E2, E3), start=1)]
    graphs = {k: Digraph.from_edges(3, e) for k, e in CH4_EDGES.items()}
    Cw = {1: {1: CW1, 2: np.zeros((2, 4)), 3: np.zeros((2, 4))}, 2: {2: CW2}}
    return SwitchingTopology(Exosystem(S), agents, graphs, Cw, name="Example 4.5")


def ch4_signal(sequence=(1, 2, 3, 4, 5, 6), period: float = 1.0):
    """Eq. (4.29): the sequence repeated uniformly over the period ``T* = 1 s``."""
    from .topology import PeriodicSignal

    return PeriodicSignal.uniform(sequence, period)


def ch4_thesis_gains(feedback: str = "state") -> dict:
    """(4.31) and Section 4.5: ``K1``, ``G_i`` (printed 2x4, used transposed), ``mu``, ``H``."""
    g = {"K1": np.array([[-8.0, -4.0]]), "G": [CW1.T.copy(), CW2.T.copy(), np.zeros((4, 2))]}
    if feedback == "output":
        g["H"] = np.array([[-8.0, 0.0], [0.0, -4.0]])
    return g


def ch4_reproduction() -> dict:
    """Thesis numbers of Example 4.5 recomputed (``K2_i``, ``R`` both ways, Floquet data)."""
    from ..corp.regulator import feedforward_gain, solve_regulator
    from .averaged import averaged_matrix, thesis_averaged_matrix
    from .systems import monodromy, observer_error_system

    top = ch4_topology()
    sig = ch4_signal()
    K1 = np.array([[-8.0, -4.0]])
    K2 = [feedforward_gain(solve_regulator(a, top.S), K1) for a in top.agents]
    G = ch4_thesis_gains()["G"]
    obs = observer_error_system(top, G, 1.5)
    Phi = monodromy(obs, sig)
    rho = float(np.max(np.abs(np.linalg.eigvals(Phi))))
    return {
        "K2": K2,
        "eig_R_corrected": np.linalg.eigvals(averaged_matrix(top, sig, G, 1.5)),
        "eig_R_printed": np.linalg.eigvals(thesis_averaged_matrix(top, sig, G, 1.5)),
        "rho": rho,
        "floquet_rate": -np.log(rho) / sig.period,
        "rho_1246": float(np.max(np.abs(np.linalg.eigvals(
            monodromy(obs, ch4_signal((1, 2, 4, 6))))))),
    }


# ---------------------------------------------------------------------------
# chapter 5
# ---------------------------------------------------------------------------

def ch5_motor_parameters() -> dict:
    """Table 5.1 and the identified model (5.1), with the first-principles values."""
    Rm, kt, km, Lm = 8.4, 0.042, 0.042, 1.16e-3
    mh, rh, Jm, Jh, md, rd = 0.0106, 0.0111, 4.0e-6, 0.6e-6, 0.053, 0.0248
    Jeq = Jm + Jh + 0.5 * md * rd**2
    return {
        "Rm": Rm, "kt": kt, "km": km, "Lm": Lm, "mh": mh, "rh": rh, "Jm": Jm, "Jh": Jh,
        "md": md, "rd": rd, "Jeq": Jeq,
        "Jh_from_mass": 0.5 * mh * rh**2,
        "physical_gain": 1.0 / km, "physical_tau": Rm * Jeq / (kt * km),
        "physical_A22": -kt * km / (Rm * Jeq), "physical_B": kt / (Rm * Jeq),
        "identified_gain": 23.0, "identified_tau": 0.13,
        "A22_printed": -7.6932, "B_printed": 176.9231,
        "A22_from_tau": -1 / 0.13, "B_from_tf": 23 / 0.13,
    }


def ch5_topology(*, A22: float = -7.6932, B2: float = 176.9231, output_feedback: bool = False,
                 scale=None):
    """Section 5.3: three Qube-Servo 2 motors (5.1), ``S = blkdiag(S1, 10 S1)``, five graphs.

    ``scale``: optional per-agent ``(a, b)`` factors on ``A22`` and ``B`` (parameter errors).
    """
    from ..model import Agent, Digraph, Exosystem
    from .topology import SwitchingTopology

    S = _blk(S1, 10 * S1)
    agents = []
    for i in range(1, 4):
        fa, fb = (1.0, 1.0) if scale is None else scale[i - 1]
        A = np.array([[0.0, 1.0], [0.0, A22 * fa]])
        B = np.array([[0.0], [B2 * fb]])
        E = B @ np.array([[0.0, 0.0, 1.0, 0.0]])
        Cx = np.array([[1.0, 0.0]]) if output_feedback else None
        agents.append(Agent(A=A, B=B, C=[[1.0, 0.0]], D=0, E=E, F=[[-1.0, 0, 0, 0]], Cx=Cx,
                            name=f"motor {i}"))
    graphs = {k: Digraph.from_edges(3, e) for k, e in CH5_EDGES.items()}
    Cw = {1: {1: CW1, 2: np.zeros((2, 4)), 3: np.zeros((2, 4))}, 2: {2: CW2}}
    return SwitchingTopology(Exosystem(S), agents, graphs, Cw, name="Section 5 motors")


def ch5_signal(sequence=(1, 2, 3, 4, 5), period: float = 0.005):
    from .topology import PeriodicSignal

    return PeriodicSignal.uniform(sequence, period)


def ch5_thesis_gains() -> dict:
    """Section 5.4: ``K1 = [-8, -4]``, the printed ``K2`` and the ``G_i`` of (4.31)."""
    return {"K1": np.array([[-8.0, -4.0]]), "K2_printed": np.array([[-7.994, 4.043, -1.0, 0.0]]),
            "G": [CW1.T.copy(), CW2.T.copy(), np.zeros((4, 2))]}


def ch4_problem_mapping() -> dict:
    """The problem file of Example 4.5 (``examples/ch4.yaml``) from the data above."""
    from ..model.io import plain
    from .problem_file import problem_mapping

    m = problem_mapping(ch4_topology(), ch4_signal(),
                        description=("Example 4.5: three double integrators, six switching "
                                     "graphs, the sequence (4.29) over T* = 1 s"))
    m["thesis_gains"] = plain(ch4_thesis_gains("output"))
    m["design"] = {"feedback": "state", "mu": 1.5}
    return m


def ch5_problem_mapping() -> dict:
    """The problem file of Section 5.3 (``examples/ch5.yaml``) from the data above (mu = 50
    as in ``lmicoop example ch5``: the thesis does not print mu for ch. 5)."""
    from ..model.io import plain
    from .problem_file import problem_mapping

    m = problem_mapping(ch5_topology(), ch5_signal(),
                        description=("Section 5.3: three Qube-Servo 2 motors (5.1), five "
                                     "switching graphs, period 0.005 s"))
    tg = ch5_thesis_gains()
    m["thesis_gains"] = plain({"K1": tg["K1"], "G": tg["G"]})
    m["design"] = {"feedback": "state", "mu": 50.0}
    return m


# ---------------------------------------------------------------------------
# where averaging misleads
# ---------------------------------------------------------------------------

def averaging_counterexamples() -> dict:
    """Two observer gain sets on the graphs of Example 4.5 where ``R`` misleads.

    ``"R_hurwitz_unstable"``: ``R`` Hurwitz, switched observer unstable.
    ``"R_unstable_converges"``: ``R`` not Hurwitz, switched observer exponentially stable.
    Each entry: ``G`` (list per agent), ``mu``, ``signal``.
    """
    Z = np.zeros((4, 2))
    return {
        "R_hurwitz_unstable": {
            "G": [np.array([[0.0, 0], [0, 2], [0, 0], [0, 0]]),
                  np.array([[0.0, -2], [0, -2], [0, -2], [0, 1]]), Z],
            "mu": 3.0, "signal": ch4_signal(period=2.0)},
        "R_unstable_converges": {
            "G": [np.array([[1.0, 0], [0, 0], [0, 0], [0, 0]]),
                  np.array([[-1.0, 0], [0, 0], [-1, 2], [-2, 0]]), Z],
            "mu": 3.0, "signal": ch4_signal(period=1.0)},
    }


# ---------------------------------------------------------------------------
# plots (matplotlib, no display)
# ---------------------------------------------------------------------------

def _plot_errors(traj, path, title, *, percent_of: float | None = None):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    e = traj.e
    for i in range(e.shape[1]):
        y = e[:, i, 0] * (100.0 / percent_of if percent_of else 1.0)
        ax.plot(traj.t, y, label=f"e_{i + 1}", **agent_style(i, e.shape[1]))
    return _finish(fig, ax, path, ylabel="e_i(t) [% of the reference amplitude]" if percent_of
                   else "e_i(t) (problem units)", title=title, legend={"fontsize": 8})


def _plot_V1(traj, path, title):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.semilogy(traj.t, np.maximum(traj.V1, 1e-300), color="k", lw=1.2)
    return _finish(fig, ax, path, ylabel="V1 = |eta~(t)|^2 (log scale)", title=title,
                   grid="both")


def _fmt_eigs(ev) -> str:
    ev = sorted(ev, key=lambda z: (round(z.real, 9), z.imag))
    return ", ".join(f"{z.real:+.4f}{z.imag:+.4f}j" for z in ev)


def _verdict(rep) -> str:
    return {"verified": "VERIFIED", "undecided": f"UNDECIDED {rep.undecided}",
            "tampered": "FAILED (hash)"}.get(rep.verdict, f"FAILED {rep.failed}")


def _verify_both(cert, name, out: Path, *, modes=("exact", "fast")) -> bool:
    """Save, then verify *the file* (as ``lmicoop verify`` does) in each mode."""
    from ..verify import verify_file

    path = cert.save(out / name)
    reps = {m: verify_file(path, mode=m) for m in ("exact", "fast")}
    print(f"  {path.name}: " + ", ".join(f"{m} {_verdict(r)}" for m, r in reps.items()))
    return all(reps[m].ok for m in modes)


def _thesis_loop_gains(top, feedback: str, thesis: dict) -> dict:
    return {k: thesis[k] for k in ("K1", "G", "H") if k in thesis}


def _save_bracket(b, stem: str, out: Path) -> bool:
    print(b.summary())
    ok = _verify_both(b.certificate, f"{stem}_stable.json", out)
    if b.refutation is not None:
        ok &= _verify_both(b.refutation, f"{stem}_unstable.json", out)
    return ok


def _brackets_ch4(top, sig, out: Path) -> bool:
    """Period / gain brackets of the observer error (4.5): thesis gains and the resonance."""
    from .bracket import bracket_period, bracket_switching_gain
    from .systems import observer_error_system
    from .topology import PeriodicSignal

    G = ch4_thesis_gains()["G"]
    obs = observer_error_system(top, G, 1.5)
    ok = _save_bracket(bracket_period(obs, sig, period_max=20.0), "ch4_period_thesis", out)
    ok &= _save_bracket(bracket_switching_gain(lambda m: observer_error_system(top, G, m), sig,
                                               1.5, mu_max=100.0), "ch4_gain_thesis", out)
    c = averaging_counterexamples()["R_hurwitz_unstable"]
    res = bracket_period(observer_error_system(top, c["G"], c["mu"]),
                         PeriodicSignal.uniform(c["signal"].sequence, 1.0))
    ok &= _save_bracket(res, "ch4_period_resonance", out) and res.refuted is not None
    return ok


def run_ch4_example(out_dir: Path, *, t_final: float = 120.0) -> bool:
    """Example 4.5: reproduce, design, certify (exact), verify, simulate, plot.  Returns ok."""
    from ..errors import AssumptionError
    from ..progress import Progress
    from .design import design_switching, nonconvergence_certificate
    from .dwell import dwell_time_certificate, minimum_dwell_time
    from .floquet import averaged_R_certificate, averaging_report, rigorous_floquet
    from .periodic import periodic_certificate, periodic_instability_certificate
    from .simulate import simulate_switched
    from .systems import SwitchedSystem, observer_error_system
    from .topology import DwellTimeClass, check_switching

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ok = True
    prog = Progress("ch4")
    top = ch4_topology()
    sig = ch4_signal()
    sig1246 = ch4_signal((1, 2, 4, 6))
    print("== Example 4.5 (thesis ch. 4): 3 double integrators, six switching graphs ==")
    for k, e in CH4_EDGES.items():
        print(f"  G{k}: " + ", ".join(f"{a} -> {b}" for a, b in e))
    print(f"signal: {sig}")
    print(check_switching(top, sig, feedback="output"))

    rep = ch4_reproduction()
    print("\n-- thesis numbers recomputed --")
    for i, K2 in enumerate(rep["K2"], start=1):
        print(f"K2_{i} = {np.round(K2.ravel(), 10).tolist()}")
    print(f"eig R corrected (T S - mu sum zeta G C*): {_fmt_eigs(rep['eig_R_corrected'])}")
    print(f"eig R as printed (N T S - ...):           {_fmt_eigs(rep['eig_R_printed'])}")
    print(f"monodromy of (4.5), thesis gains: rho = {rep['rho']:.6f}, Floquet rate "
          f"{rep['floquet_rate']:.5f} 1/s")
    lo, hi = rigorous_floquet(observer_error_system(top, ch4_thesis_gains()["G"], 1.5), sig)
    print(f"rigorous enclosure: {lo:.12f} <= rho(Phi) <= {hi:.12f}")

    print("\n-- the thesis gains (4.31), mu = 1.5: exact periodic certificates --")
    designs = {}
    for fb in ("state", "output"):
        prog.step(f"thesis gains, {fb} feedback: periodic certificates")
        d = design_switching(top, sig, fb, mu=1.5, gains=_thesis_loop_gains(top, fb,
                                                                            ch4_thesis_gains(fb)))
        designs[fb] = d
        print(f"{fb} feedback: observer decay {d.observer_rate:.5f}, closed loop decay "
              f"{d.decay_rate:.5f} (kappa {d.kappa:.4g}), monodromy rates "
              f"{ {k: round(v, 5) for k, v in d.info['monodromy_rates'].items()} }")
        ok &= _verify_both(d.certificate, f"ch4_thesis_{fb}.json", out)

    print("\n-- designed by the averaged LMIs of Lemma 4.3.2 (mu = 1.5), then certified --")
    prog.step("averaged design (Lemma 4.3.2) and its certificates")
    dd = design_switching(top, sig, "state", mu=1.5)
    print("G_i = " + "; ".join(np.round(g["G"], 4).tolist().__repr__() for g in dd.gains[:2]))
    print(f"averaged R decay {dd.info['observer']['decay_R']:.4f}; true rho(Phi) = "
          f"{dd.spectral_radius:.5f}, certified decay {dd.decay_rate:.5f}")
    ok &= _verify_both(dd.certificate, "ch4_designed_state.json", out)

    print("\n-- sequence {1, 2, 4, 6}: Assumption 4.2.1 fails --")
    prog.step("sequence {1, 2, 4, 6}: non-convergence certificate")
    rep1246 = check_switching(top, sig1246)
    print(rep1246.first_failure())
    cert, ver = nonconvergence_certificate(top, sig1246, ch4_thesis_gains()["G"], 1.5, agent=2)
    print("  non-convergence certificate (exact equalities: decided in exact mode only; "
          "fast mode cannot decide them):")
    ok &= _verify_both(cert, "ch4_1246_nonconvergence.json", out, modes=("exact",))
    ok &= ver.ok and not rep1246.ok

    print("\n-- where averaging misleads (graphs of Example 4.5) --")
    prog.step("where averaging misleads: R and periodic certificates")
    for name, c in averaging_counterexamples().items():
        ar = averaging_report(top, c["signal"], c["G"], c["mu"])
        rc, rv, hur = averaged_R_certificate(top, c["signal"], c["G"], c["mu"])
        obs = observer_error_system(top, c["G"], c["mu"])
        if ar["converges"]:
            pc = periodic_certificate(obs, c["signal"], method="monodromy")
        else:
            pc = periodic_instability_certificate(obs, c["signal"])
        print(f"{name}: mu = {c['mu']}, T = {c['signal'].period:g}: R abscissa/T = "
              f"{ar['R_abscissa']:+.4f} ({'Hurwitz' if hur else 'not Hurwitz'}, certified), "
              f"rho(Phi) = {ar['rho']:.5f} -> {'converges' if pc.stable else 'diverges'} "
              f"(certified, rate {pc.rate:.4f})")
        ok &= _verify_both(rc, f"ch4_{name}_R.json", out)
        ok &= _verify_both(pc.certificate, f"ch4_{name}_periodic.json", out)
        ok &= (hur != pc.stable)

    print("\n-- dwell-time classes --")
    prog.step("dwell-time classes")
    obs = observer_error_system(top, ch4_thesis_gains()["G"], 1.5)
    try:
        dwell_time_certificate(obs, DwellTimeClass(tuple(range(1, 7)), 1.0))
        ok = False
    except AssumptionError as exc:
        print(f"arbitrary switching among modes 1..6 with dwell >= 1 s: {exc}")
    gc = SwitchedSystem.from_matrices({1: [[0, 1], [-10, -1]], 2: [[0, 1], [-0.1, -0.5]]},
                                      description="Geromel-Colaneri example")
    b = minimum_dwell_time(gc, [1, 2], lo=0.05, hi=6.0, rtol=1e-3)
    print("Geromel & Colaneri's two-mode example, both sides (issue 15):")
    print(b.summary())
    ok &= b.certificate.verification.ok and b.refutation is not None
    ok &= _verify_both(b.certificate.certificate, "gc_dwell_time.json", out)
    if b.refutation is not None:
        ok &= _verify_both(b.refutation.certificate, "gc_dwell_time_refuted.json", out)

    print("\n-- two-sided period and gain brackets (monodromy certificates on both sides) --")
    prog.step("period and gain brackets")
    ok &= _brackets_ch4(top, sig, out)

    print(f"\n-- simulations ({t_final:g} s) --")
    prog.step(f"simulations ({t_final:g} s)")
    tr_s = simulate_switched(designs["state"], sig, t_final=t_final, dt=0.05)
    tr_o = simulate_switched(designs["output"], sig, t_final=t_final, dt=0.05)
    tr_f = simulate_switched(designs["state"], sig1246, t_final=t_final, dt=0.05)
    figs = [_plot_V1(tr_s, out / "ch4_fig4_3_V1.png", "V1 = |eta~|^2 (cf. Fig. 4.3)"),
            _plot_errors(tr_s, out / "ch4_fig4_4_state.png", "state feedback (cf. Fig. 4.4)"),
            _plot_errors(tr_o, out / "ch4_fig4_5_output.png", "output feedback (cf. Fig. 4.5)"),
            _plot_errors(tr_f, out / "ch4_fig4_6_1246.png",
                         "sequence {1,2,4,6}, state feedback (cf. Fig. 4.6)")]
    for nm, tr in (("state", tr_s), ("output", tr_o)):
        r = tr.final_ratio()
        shrink = tr.V1[-1] / tr.V1[0]
        print(f"{nm}: V1(T)/V1(0) = {shrink:.3g}, max|e| over the last 10% / overall max = "
              f"{r:.3g}")
        rate = designs["state"].observer_rate
        ok &= shrink < min(0.5, 4 * math.exp(-rate * t_final)) and r < 0.9
    e2 = np.linalg.norm(tr_f.eta_error[:, 1, :2], axis=1)
    const = float(np.max(np.abs(e2 - e2[0])) / e2[0])
    print(f"{{1,2,4,6}}: agent 2's error on (w1, w2) keeps its norm {e2[0]:.4f} (relative "
          f"change {const:.1e}); max|e| over the last 10% / overall max = "
          f"{tr_f.final_ratio():.3g} -> does not converge")
    ok &= const < 1e-6
    print("plots: " + ", ".join(str(f) for f in figs))
    return bool(ok)


def ch5_tracking(t_final: float = 20.0, *, delay: float = 1e-3, error: float = 0.1,
                 mu: float = 50.0, w0=(1.0, 0.0, 1.0, 0.0)) -> dict:
    """Tracking errors (percent of the reference amplitude) of Section 5.5, simulated.

    ``error``: motor parameters perturbed by ``+-error`` (``A22``, ``B``) per motor;
    ``delay``: communication delay of the observer data.  Returns tail maxima in percent.
    """
    from ..corp.regulator import feedforward_gain, solve_regulator
    from .simulate import SwitchedLoop, simulate_switched

    top = ch5_topology()
    K1 = ch5_thesis_gains()["K1"]
    G = ch5_thesis_gains()["G"]
    gains = tuple({"K1": K1, "K2": feedforward_gain(solve_regulator(a, top.S), K1), "G": G[i]}
                  for i, a in enumerate(top.agents))
    loop = SwitchedLoop(top, gains, mu, "state")
    amp = float(np.hypot(w0[0], w0[1]))
    e = error
    plant = ch5_topology(scale=[(1 + e, 1 - e), (1 - e, 1 + e), (1 + e, 1 + e)]).agents
    runs = {
        "ours_nominal": simulate_switched(loop, ch5_signal(), t_final=t_final, dt=1e-3, w0=w0),
        "ours_delay_param": simulate_switched(loop, ch5_signal(), t_final=t_final, dt=1e-4,
                                              w0=w0, delay=delay, plant=plant),
        "prior_124": simulate_switched(loop, ch5_signal((1, 2, 4)), t_final=t_final, dt=1e-3,
                                       w0=w0, observer="prior"),
        "ours_124": simulate_switched(loop, ch5_signal((1, 2, 4)), t_final=t_final, dt=1e-3,
                                      w0=w0),
    }
    return {"runs": runs, "amplitude": amp,
            "percent": {k: 100 * tr.tail_max() / amp for k, tr in runs.items()}}


def run_ch5_example(out_dir: Path, *, t_final: float = 20.0) -> bool:
    """Section 5: networked Qube-Servo 2 motors; certificates, prior method, tracking errors."""
    from ..corp.regulator import feedforward_gain, solve_regulator
    from ..progress import Progress
    from .design import design_switching
    from .systems import prior_method_applicable
    from .topology import check_switching

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ok = True
    prog = Progress("ch5")
    top = ch5_topology()
    sig = ch5_signal()
    sig124 = ch5_signal((1, 2, 4))
    print("== Section 5 (thesis ch. 5): three networked Qube-Servo 2 motors ==")
    p = ch5_motor_parameters()
    print(f"(5.1) as printed: A22 = {p['A22_printed']}, B = {p['B_printed']}; from "
          f"P(s) = 23/(s(0.13 s + 1)): A22 = {p['A22_from_tau']:.4f}, B = {p['B_from_tf']:.4f}")
    print(f"Table 5.1 first principles: J_eq = {p['Jeq']:.4e} kg m^2, gain 1/k_m = "
          f"{p['physical_gain']:.2f}, time constant {p['physical_tau']:.4f} s (identified: 23, "
          "0.13 s)")
    for k, e in CH5_EDGES.items():
        print(f"  G{k}: " + ", ".join(f"{a} -> {b}" for a, b in e))
    K1 = ch5_thesis_gains()["K1"]
    K2 = feedforward_gain(solve_regulator(top.agents[0], top.S), K1)
    print(f"K2 from (2.3), (4.4): {np.round(K2.ravel(), 4).tolist()}; printed "
          f"{ch5_thesis_gains()['K2_printed'].ravel().tolist()} (signs of the first two "
          "entries differ: the printed gain regulates e = theta + w1, i.e. F = [1, 0, 0, 0])")
    for s_, nm in ((sig, "{1,2,3,4,5}"), (sig124, "{1,2,4}")):
        rep = check_switching(top, s_)
        print(f"Assumption 4.2.1 and ch. 2 assumptions on {nm}: "
              f"{'all pass' if rep.ok else rep.first_failure()}")
        print(f"  {prior_method_applicable(top, s_)}")
    mu = 50.0
    print(f"\n-- certificates (state feedback (4.3), G_i of (4.31), mu = {mu:g}; the thesis "
          "does not print mu for ch. 5) --")
    for s_, nm in ((sig, "12345"), (sig124, "124")):
        prog.step(f"sequence {nm}: periodic certificates")
        d = design_switching(top, s_, "state", mu=mu,
                             gains={"K1": K1, "G": ch5_thesis_gains()["G"]})
        print(f"sequence {nm}: rho(Phi) = {d.spectral_radius:.6f}, observer decay "
              f"{d.observer_rate:.3f}, closed loop decay {d.decay_rate:.3f} 1/s")
        ok &= _verify_both(d.certificate, f"ch5_state_{nm}.json", out)
    print("\n-- two-sided period and gain brackets of the observer error (4.5) --")
    prog.step("period and gain brackets")
    from .bracket import bracket_period, bracket_switching_gain
    from .systems import observer_error_system

    G5 = ch5_thesis_gains()["G"]
    ok &= _save_bracket(bracket_period(observer_error_system(top, G5, mu), sig,
                                       period_max=2.0, samples=2000), "ch5_period", out)
    ok &= _save_bracket(bracket_switching_gain(lambda m: observer_error_system(top, G5, m),
                                               sig, mu, mu_max=5000.0), "ch5_gain", out)
    print(f"\n-- simulations ({t_final:g} s, w(0) = [1, 0, 1, 0]) --")
    prog.step(f"tracking simulations ({t_final:g} s, 1 ms delay, parameter errors, prior method)")
    res = ch5_tracking(t_final)
    pc = res["percent"]
    for k, v in pc.items():
        print(f"{k:18s} tail max |e_i| in % of the reference amplitude: "
              f"{np.round(v, 3).tolist()}")
    print(f"with a 1 ms delay and +-10 % motor parameter error: max "
          f"{float(np.max(pc['ours_delay_param'])):.2f} % (thesis hardware: 4.7 %)")
    ok &= float(np.max(pc["ours_nominal"])) < 0.1
    ok &= float(np.max(pc["ours_124"])) < 0.1
    ok &= float(pc["prior_124"][1]) > 10 * max(float(np.max(pc["ours_nominal"])), 0.1)
    ok &= float(np.max(pc["ours_delay_param"])) < 10
    runs = res["runs"]
    amp = res["amplitude"]
    figs = [_plot_errors(runs["ours_delay_param"], out / "ch5_fig5_4_tracking.png",
                         "ours, 1 ms delay, +-10 % parameters (cf. Fig. 5.4)", percent_of=amp),
            _plot_errors(runs["prior_124"], out / "ch5_fig5_6_prior.png",
                         "prior method [41, 49] on {1,2,4} (cf. Fig. 5.6)", percent_of=amp),
            _plot_errors(runs["ours_124"], out / "ch5_ours_124.png",
                         "ours on {1,2,4}", percent_of=amp)]
    print("plots: " + ", ".join(str(f) for f in figs))
    return bool(ok)
