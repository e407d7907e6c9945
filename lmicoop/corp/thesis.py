"""End-to-end runs of the thesis examples (used by ``lmicoop example``): all the I/O lives here."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["run_ch2_example", "ch2_reproduction"]


def ch2_reproduction() -> dict:
    """Numbers of Section 2.6 recomputed: ``K2``, eigenvalues of R (printed and corrected)."""
    from ..examples import ch2_problem, ch2_thesis_gains
    from .observer import averaged_matrix, thesis_averaged_matrix
    from .regulator import feedforward_gain, solve_regulator

    prob = ch2_problem()
    tg = ch2_thesis_gains()
    K1 = np.array(tg["K1"], dtype=float)
    G = [np.zeros((4, 0)) if g is None else np.array(g, dtype=float) for g in tg["G"]]
    K2 = [feedforward_gain(solve_regulator(a, prob.S), K1) for a in prob.agents]
    return {
        "K2": K2,
        "eig_R_printed": np.linalg.eigvals(thesis_averaged_matrix(prob, G, 1.0)),
        "eig_R_corrected": np.linalg.eigvals(averaged_matrix(prob, G, 1.0)),
    }


def _fmt_eigs(ev) -> str:
    ev = sorted(ev, key=lambda z: (round(z.real, 9), z.imag))
    return ", ".join(f"{z.real:+.4f}{z.imag:+.4f}j" for z in ev)


def run_ch2_example(out: Path, *, t_final: float = 40.0) -> bool:
    """Design -> certificate -> verify -> simulate -> plots for Example 2.6. Returns overall ok."""
    from ..examples import ch2_problem, ch2_thesis_gains
    from ..plots import save_all
    from ..progress import Progress
    from ..verify import verify_file
    from .checks import check
    from .design import design_corp
    from .simulate import simulate

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    prog = Progress("ch2")
    prob = ch2_problem()
    print("== Example 2.6 (thesis ch. 2): 4 double integrators, dual-frequency leader ==")
    print(f"active agents {prob.active}, passive {prob.passive}, zeta = {np.round(prob.zeta, 6)}")
    print(check(prob, feedback="output"))

    rep = ch2_reproduction()
    print("\n-- thesis numbers recomputed --")
    print(f"K2_i for K1 = [-8,-4]: {np.round(rep['K2'][0], 10).tolist()} (thesis: [-5,-7,-9,-4])")
    print(f"eig R as printed (l S - mu sum zeta G Cw): {_fmt_eigs(rep['eig_R_printed'])}")
    print(f"eig R corrected  (S - mu sum zeta G Cw):   {_fmt_eigs(rep['eig_R_corrected'])}")

    ok = True
    print("\n-- the thesis's own gains and P = 1.5 I, checked --")
    prog.step("the thesis's gains: certificate and exact verification")
    tg = ch2_thesis_gains()
    th = design_corp(prob, feedback="state", mu=1.0,
                     gains={k: tg[k] for k in ("K1", "G", "P")})
    rep = verify_file(th.certificate.save(out / "ch2_thesis_state.json"), mode="exact")
    print(rep.summary())
    ok = ok and rep.ok

    results = {}
    for fb in ("state", "output"):
        print(f"\n-- designed {fb} feedback --")
        prog.step(f"designed {fb} feedback: design, certificate, verify, simulate")
        d = design_corp(prob, feedback=fb, mu=1.0)
        path = d.certificate.save(out / f"ch2_{fb}.json")
        for i, g in enumerate(d.gains, start=1):
            extra = f", H={np.round(g['H'].ravel(), 3).tolist()}" if g.get("H") is not None \
                else ""
            print(f"agent {i}: K1={np.round(g['K1'].ravel(), 3).tolist()}, "
                  f"K2={np.round(g['K2'].ravel(), 3).tolist()}{extra}")
        exact = verify_file(path, mode="exact")  # what `lmicoop verify` accepts: the file
        print(exact.summary())
        fast = verify_file(path, mode="fast")
        print(f"fast (rigorous floating-point) re-check: {'VERIFIED' if fast.ok else 'FAILED'}")
        traj = simulate(d, t_final=t_final)
        figs = save_all(traj, out, prefix=f"ch2_{fb}_")
        print(f"simulation {t_final:g} s: {traj.check}")
        print(f"certificate: {path}; plots: {', '.join(str(f) for f in figs)}")
        results[fb] = exact.ok and fast.ok and traj.check.ok
        ok = ok and results[fb]
    for fb, r in results.items():
        print(f"{fb} feedback: design, certificate, verify, simulate {'OK' if r else 'FAILED'}")
    return ok


def write_ch2_certificates(folder) -> list:
    """Write the three ch. 2 certificates (designed state/output, thesis gains) into ``folder``."""
    from ..examples import ch2_problem, ch2_thesis_gains
    from .design import design_corp

    folder = Path(folder)
    prob = ch2_problem()
    tg = ch2_thesis_gains()
    out = [design_corp(prob, feedback=fb).certificate.save(folder / f"ch2_{fb}.json")
           for fb in ("state", "output")]
    th = design_corp(prob, feedback="state", gains={k: tg[k] for k in ("K1", "G", "P")})
    out.append(th.certificate.save(folder / "ch2_thesis_state.json"))
    return out


if __name__ == "__main__":  # pragma: no cover - `python -m lmicoop.corp.thesis`
    for p in write_ch2_certificates(Path(__file__).resolve().parents[2] / "certificates"):
        print(f"wrote {p}")
