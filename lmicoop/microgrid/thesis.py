"""Thesis ch. 8 example (``lmicoop example ch8``): microgrid secondary control under latency.

Runs, prints and writes into ``out_dir``:

1. the thesis's ingredients and bounds (8.43), (8.58) (``sigma_H``, ``c0``, ``c1``, ``P``);
2. the bounds table: thesis / ours (Lyapunov-Krasovskii certificates of the delay
   module, LP certificate of the positive delay system) / exact limits;
3. certificates (JSON) verified in exact and fast mode, and the positive-system
   certificate rejected for a graph where ``-H`` is not Metzler-Hurwitz;
4. the linearized simulations (8.20) with Table 8.1 delays (cf. Figs. 8.8-8.9);
5. the large-signal simulation (8.2)-(8.19) of the 4-DG microgrid from droop operation,
   with the delayed secondary control: ``V_odi -> 380 V``, ``f_i -> 60 Hz``, sharing (8.4).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

__all__ = ["run_ch8_example", "bounds_table", "T_CONVERGE", "ch8_problem_mapping"]

#: Simulated time the chain needs at mu = 0.1153 (DG 4 within 1 V of 380 V at ~56 s).
T_CONVERGE = 60.0
TAU_BAR = 0.5
MU_THESIS = 0.1153


def _f(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if math.isinf(x):
        return "any"
    return f"{x:.{nd}g}"


def bounds_table(graph=None, tau_bar: float = TAU_BAR, mu: float = MU_THESIS, *,
                 verbose: bool = True, progress=None) -> dict:
    """Compute every number of the bounds table; returns a dict (also the certified bounds).

    ``progress``: a :class:`lmicoop.progress.Progress` told about each certificate.
    """
    from . import (
        certify_mu,
        certify_tau,
        chain_graph,
        exact_mu_limit,
        exact_tau_limit,
        positive_certificate,
        thesis_bounds_ch8,
        yorke_mu_limit,
    )

    g = chain_graph() if graph is None else graph
    tb = thesis_bounds_ch8(g, tau_bar)
    t0 = time.perf_counter()
    jobs = {
        "lk_known": lambda: certify_mu(g, tau_bar, protocol="known", variation="fast",
                                       method="jensen"),
        "lk_known_const": lambda: certify_mu(g, tau_bar, protocol="known",
                                             variation="constant", method="bessel-legendre"),
        "lk_unknown": lambda: certify_mu(g, tau_bar, protocol="unknown", variation="fast",
                                         method="jensen"),
        "lk_known_tau": lambda: certify_tau(g, mu, protocol="known", variation="fast",
                                            method="jensen"),
        "exact_known": lambda: exact_mu_limit(g, tau_bar, protocol="known"),
        "exact_known_tau": lambda: exact_tau_limit(g, mu, protocol="known"),
        "exact_unknown_tau": lambda: exact_tau_limit(g, mu, protocol="unknown"),
        "yorke": lambda: yorke_mu_limit(g, tau_bar),
        "positive": lambda: positive_certificate(g, mu),
    }
    res = {"thesis": tb}
    for key, job in jobs.items():
        if progress is not None:
            progress.step(f"bounds table: {key}")
        res[key] = job()
    res["time_s"] = time.perf_counter() - t0
    # the thesis's bounds solved for the delay at the given mu (both are ~ 1/tau)
    res["thesis_tau_843"] = tb.mu_bar_843 * tau_bar / mu
    res["thesis_tau_858"] = tb.mu_bar_858 * tau_bar / mu
    return res


def ch8_problem_mapping(protocol: str = "unknown") -> dict:
    """The problem file of Section 8.4 (``examples/ch8.yaml``; ``protocol="known"``:
    ``examples/ch8_known.yaml``, the largest certified ``mu`` at ``tau_bar = 0.5``) from the
    data of :mod:`lmicoop.microgrid` (chain graph (8.60), Table 8.1, parameters (8.59))."""
    import dataclasses

    from ..model.io import edges_mapping, plain
    from .comm import chain_graph, table_8_1
    from .params import thesis_microgrid

    g, table, net = chain_graph(), table_8_1(), thesis_microgrid()
    m = {"kind": "microgrid",
         "name": f"thesis-ch8-{protocol}",
         "description": ("Section 8.4: 4 DGs, chain communication (8.60), Table 8.1 delays, "
                         + ("unknown-delay protocol (8.46) at the thesis's mu = 0.1153"
                            if protocol == "unknown" else
                            "known-delay protocol (8.23): the largest certified mu at "
                            "tau_bar = 0.5")),
         "graph": edges_mapping(g), "protocol": protocol, "tau_bar": TAU_BAR}
    if protocol == "unknown":
        m["mu"] = MU_THESIS
    m["delays"] = {"period": plain(table.period), "breaks": plain(list(table.breaks)),
                   "links": [{"link": list(k), "tau": plain(list(v))}
                             for k, v in table.values.items()]}
    m["network"] = {
        "V_ref": plain(net.V_ref), "f_ref": plain(net.f_ref),
        "dgs": [{f.name: plain(getattr(d, f.name)) for f in dataclasses.fields(d)
                 if f.name != "name"} for d in net.dgs],
        "lines": [plain([ln.a, ln.b, ln.R, ln.L]) for ln in net.lines],
        "loads": [plain([ld.bus, ld.R, ld.L]) for ld in net.loads]}
    if protocol == "known":
        m["design"] = {"variation": "fast", "method": "jensen"}
    return m


def _print_table(res, tau_bar, mu):
    tb = res["thesis"]
    y = res["yorke"]
    rows = [
        ("(8.23) known delays", f"mu, tau_ij(t) in [0, {tau_bar:g}] varying",
         f"{tb.mu_bar_843:.4f} (8.43), beta=6 best", f"{_f(res['lk_known'].value)} LK-Jensen",
         (f"{_f(y)} (3/2 rule, sharp)" if y is not None else "-")),
        ("(8.23) known delays", f"mu, constant tau = {tau_bar:g}", "-",
         f"{_f(res['lk_known_const'].value)} LK-BL2", f"{_f(res['exact_known'])} (roots)"),
        ("(8.23) known delays", f"tau_bar at mu = {mu:g}, varying",
         f"{res['thesis_tau_843']:.4f} (8.43)", f"{_f(res['lk_known_tau'].value)} LK-Jensen",
         (f"{_f(1.5 / mu)} (3/2 rule); const {_f(res['exact_known_tau'])}")),
        ("(8.46) unknown delays", f"mu, tau_ij(t) in [0, {tau_bar:g}] varying",
         f"{tb.mu_bar_858:.5f} (8.58), printed 0.1164", f"{_f(res['lk_unknown'].value)} "
         "LK-Jensen; any mu > 0 (LP)", "any mu > 0"),
        ("(8.46) unknown delays", f"tau_bar at mu = {mu:g}, varying",
         f"{res['thesis_tau_858']:.4f} (8.58)", "any delay (positive LP)",
         f"{_f(res['exact_unknown_tau'])} (const.)"),
    ]
    w = [22, 36, 30, 32, 30]
    head = ("protocol", "quantity", "thesis", "ours (certified)", "exact / true limit")
    print("  " + " | ".join(h.ljust(k) for h, k in zip(head, w)))
    print("  " + "-+-".join("-" * k for k in w))
    for r in rows:
        print("  " + " | ".join(str(c).ljust(k) for c, k in zip(r, w)))


def _brackets(g, res, out: Path) -> bool:
    """The bounds table's LK bounds with their refuted sides (``bracket_mu``, ``lower=``)."""
    from ..certificate import Certificate
    from .certify import bracket_mu

    ok = True
    for key, var, proto in (("lk_known", "fast", "known"),
                            ("lk_known_const", "constant", "known"),
                            ("lk_unknown", "fast", "unknown")):
        b = bracket_mu(g, TAU_BAR, protocol=proto, variation=var, lower=res[key])
        print(f"{proto}-delay protocol, {var} delays:")
        print(b.summary())
        if b.refutation is not None:
            path = b.refutation.save(out / f"ch8_refuted_{proto}_{var}.json")
            rep = Certificate.load(path).verify(mode="exact")
            print(f"  {path.name}: exact {'VERIFIED' if rep.ok else 'FAILED'}")
            ok = ok and rep.ok and b.certified <= b.refuted
        else:
            ok = ok and proto == "unknown"
    return ok


def _settle(tr, tol: float) -> float:
    """First time after which every DG stays within ``tol`` of the reference (inf: never)."""
    bad = np.max(np.abs(tr.y - tr.ref), axis=1) >= tol
    if not bad.any():
        return float(tr.t[0])
    k = int(np.nonzero(bad)[0][-1])
    return math.inf if k == tr.t.size - 1 else float(tr.t[k + 1])


def _designed_gain(g, table, out, lin, V0, V_ref, t_final, prog) -> bool:
    """Issue 14: ``mu`` designed for the fastest certified decay at the delay bound, beside
    the thesis's ``mu``; both certificates saved and verified; the linearized voltage loop
    under Table 8.1's (time-varying) delays at both gains."""
    from ..certificate import Certificate
    from . import plots as mplots
    from . import simulate_linear
    from .design import design_gain

    prog.step("design mu for the delay bound (certified decay rates on a grid of mu)")
    d = design_gain(g, TAU_BAR, thesis_mu=MU_THESIS)
    print(f"\n-- designed for the delay (issue 14): known-delay protocol (8.23), {d.time_s:.1f} s "
          "--")
    for line in d.lines():
        print(f"  {line}")
    ok = True
    for cert, stem in zip(d.certificates, ("ch8_designed_decay", "ch8_designed_time_varying")):
        path = cert.save(out / f"{stem}.json")
        rep = Certificate.load(path).verify(mode="auto")
        ok = ok and rep.ok
        print(f"  {path.name} ({cert.kind}): {'VERIFIED' if rep.ok else 'FAILED'}")
    tr = simulate_linear(g, d.mu, table, protocol="known", y0=V0, ref=V_ref, t_final=t_final,
                         dt=0.01)
    th = lin[("V", "known")]
    s_d, s_t = _settle(tr, 1.0), _settle(th, 1.0)
    print(f"  linearized (8.20), Table 8.1 delays: |V - 380| < 1 V for good after {s_d:.3g} s at "
          f"the designed mu, {s_t:.3g} s at the thesis's mu (t_final = {t_final:g} s)")
    mplots.plot_linear({f"(8.23), designed mu = {d.mu:.4g}": tr,
                        f"(8.23), thesis mu = {MU_THESIS}": th}, out / "ch8_designed_V.png",
                       ylabel="V_od [V]", title="Linearized voltage regulation: designed vs "
                                                "thesis gain")
    return bool(ok and np.all(np.isfinite(tr.y)) and d.certified_decay > d.thesis_exact_decay)


def run_ch8_example(out_dir: Path, *, t_final: float = 100.0) -> bool:
    """Section 8.4 end to end: bounds table, certificates (exact and fast), linearized and
    large-signal simulations with plots.  Prints a report; returns overall success.

    ``t_final`` is the horizon of the simulations; the convergence criteria of the
    large-signal run (|V_od - 380| < 1 V, |f - 60| < 0.01 Hz, P sharing within 5 %)
    are judged only when ``t_final >= T_CONVERGE`` (60 s), else reported.
    """
    from ..certificate import Certificate
    from ..errors import AssumptionError, CertificateFormatError
    from ..model import Digraph
    from ..progress import Progress
    from . import (
        MicrogridModel,
        SecondaryControl,
        certify_positive,
        chain_graph,
        error_system,
        lk_certificate_file,
        positive_certificate_file,
        simulate_linear,
        simulate_microgrid,
        table_8_1,
        thesis_microgrid,
    )
    from . import plots as mplots

    prog = Progress("ch8")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ok = True
    g, table = chain_graph(), table_8_1()
    print("== Section 8.4 (thesis ch. 8): 4 DGs, chain communication (8.60), Table 8.1 delays ==")
    print(f"graph: {g}; delay table: {table} (max delay {table.max_delay:g} <= bound "
          f"{table.bound:g})")

    # ---------------------------------------------------------------- thesis numbers
    res = bounds_table(g, TAU_BAR, MU_THESIS, progress=prog)
    tb = res["thesis"]
    print("\n-- thesis ingredients and bounds, tau_bar = 0.5 --")
    for name, val in tb.rows():
        print(f"  {name:38s} {val:.6g}")
    rep_sigma = abs(tb.sigma_H - 3.5321) < 5e-5
    rep_c1 = tb.c1 == 3.0
    print(f"  sigma_H = {tb.sigma_H:.4f} (thesis 3.5321: "
          f"{'reproduced' if rep_sigma else 'DIFFERS'}), c1 = {tb.c1:g} (thesis 3: "
          f"{'reproduced' if rep_c1 else 'DIFFERS'})")
    print(f"  (8.58) with beta0 = 2 gives {tb.mu_bar_858:.6f}, not the printed 0.1164; the chosen "
          f"mu = 0.1153 is {'ABOVE' if MU_THESIS > tb.mu_bar_858 else 'below'} this bound "
          f"(by {100 * (MU_THESIS / tb.mu_bar_858 - 1):.3f} %), so Theorem 8.3.2 does not "
          "strictly cover it")
    ok = ok and rep_sigma and rep_c1

    print(f"\n-- bounds table (certificates: {res['time_s']:.1f} s) --")
    _print_table(res, TAU_BAR, MU_THESIS)
    sound = True
    for key, lim in (("lk_known", res["yorke"]), ("lk_known", res["exact_known"]),
                     ("lk_known_const", res["exact_known"])):
        v = res[key].value
        if v is None or (lim is not None and v > lim * (1 + 1e-9)):
            print(f"  ERROR: {key} = {v} is not below the limit {lim}")
            sound = False
    ok = ok and sound

    print("\n-- both sides of the gain limit (issue 15): certified <= true <= refuted --")
    prog.step("two-sided gain limits (refutation: a characteristic root in Re s > 0)")
    ok = ok and _brackets(g, res, out)

    # ---------------------------------------------------------------- certificates
    print("\n-- certificates (verified without any solver, exact and fast mode) --")
    prog.step("certificates: write, re-load, verify (exact and fast)")
    certs = {}
    for key, proto, label in (("lk_known", "known", "known-delay protocol (8.23), LK Jensen, "
                                                    "time-varying delays in [0, 0.5]"),
                              ("lk_unknown", "unknown", "unknown-delay protocol (8.46), LK "
                                                        "Jensen, time-varying delays in [0, 0.5]")):
        b = res[key]
        sysb = error_system(g, b.value, protocol=proto)
        certs[f"ch8_{key}"] = lk_certificate_file(
            b, sysb, title=f"Ch. 8: {label}, mu = {b.value:.6g}",
            problem={"tau_bar": "1/2", "variation": b.variation})
    pos = res["positive"]
    certs["ch8_positive_unknown"] = positive_certificate_file(
        pos, title=f"Ch. 8: unknown-delay protocol (8.46), mu = {MU_THESIS}: positive delay "
                   "system, stable for every bounded delay",
        problem={"decay_rate_tau_0.5": f"{pos.decay_rate(TAU_BAR):.6g}"})
    for name, cert in certs.items():
        path = cert.save(out / f"{name}.json")
        loaded = Certificate.load(path)
        ex, fa = loaded.verify(mode="exact"), loaded.verify(mode="fast")
        print(f"  {path.name}: {len(cert.claims)} claims, exact "
              f"{'VERIFIED' if ex.ok else 'FAILED'}, fast {'VERIFIED' if fa.ok else 'FAILED'}")
        ok = ok and ex.ok and fa.ok
    print(f"  positive certificate: v = {np.round(pos.v, 4).tolist()}, w = "
          f"{np.round(pos.w, 4).tolist()}, decay rate for delays <= 0.5: "
          f"{pos.decay_rate(TAU_BAR):.4g} 1/s (mu = {MU_THESIS})")

    print("\n-- the positive-system certificate is rejected where -H is not Metzler-Hurwitz --")
    bad_g = Digraph.from_edges(4, [(0, 1), (1, 2), (3, 4), (4, 3)])  # DGs 3, 4 unreachable
    rejected = 0
    try:
        certify_positive(error_system(bad_g, MU_THESIS, protocol="unknown", check=False))
        print("  ERROR: no-spanning-tree graph accepted")
    except AssumptionError as exc:
        rejected += 1
        print(f"  graph {bad_g.edges()}: {exc}")
    try:
        certify_positive(error_system(g, MU_THESIS, protocol="known"))
        print("  ERROR: known-delay protocol accepted as positive")
    except AssumptionError as exc:
        rejected += 1
        print(f"  known-delay protocol (8.25): {exc}")
    # tampering: the stored graph replaced by the no-spanning-tree graph
    d = certs["ch8_positive_unknown"].to_dict()
    from ..verification.exact_matrix import encode_matrix

    d["matrices"]["Adj"] = encode_matrix(bad_g.adjacency)
    from ..certificate import canonical_hash

    d["sha256"] = canonical_hash(d)
    try:
        forged = Certificate.from_dict(d)
        rep = forged.verify(mode="exact")
        rejected += 0 if rep.ok else 1
        print(f"  certificate with the graph replaced (hash recomputed): "
              f"{'ACCEPTED (ERROR)' if rep.ok else 'REJECTED'}; failing: "
              f"{[c.name for c in rep.claims if not c.holds]}")
    except CertificateFormatError as exc:
        rejected += 1
        print(f"  forged certificate unreadable: {exc}")
    ok = ok and rejected == 3

    # ---------------------------------------------------------------- linearized simulation
    prog.step("droop steady state")
    params = thesis_microgrid()
    model = MicrogridModel(params)
    x0 = model.droop_steady_state()
    X0 = model.dg(x0)
    V0, f0 = X0[:, 9].copy(), model.omega(X0) / (2 * math.pi)
    print("\n-- droop operation after islanding (primary control only) --")
    print(f"  V_od = {np.round(V0, 3).tolist()} V, f = {np.round(f0, 4).tolist()} Hz")
    print(f"  P = {np.round(X0[:, 1], 1).tolist()} W, Q = {np.round(X0[:, 2], 1).tolist()} Var, "
          f"|V_bus| = {np.round(model.bus_voltages(x0), 1).tolist()} V")
    print(f"  mP P = {np.round(model.mP * X0[:, 1], 5).tolist()} (equal: droop sharing (8.4))")

    print(f"\n-- linearized (8.20), Table 8.1 delays, mu = {MU_THESIS}, t_final = {t_final:g} s --")
    lin = {}
    for proto in ("unknown", "known"):
        prog.step(f"linearized simulations (8.20), {proto}-delay protocol ({t_final:g} s)")
        lin[("V", proto)] = simulate_linear(g, MU_THESIS, table, protocol=proto, y0=V0,
                                            ref=params.V_ref, t_final=t_final, dt=0.01)
        lin[("f", proto)] = simulate_linear(g, MU_THESIS, table, protocol=proto, y0=f0,
                                            ref=params.f_ref, t_final=t_final, dt=0.01)
        print(f"  {proto:7s}: final |V - 380| = {lin[('V', proto)].final_error():.3g} V, "
              f"|f - 60| = {lin[('f', proto)].final_error():.3g} Hz")
    mplots.plot_linear({"(8.46), unknown delays": lin[("V", "unknown")],
                        "(8.23), known delays": lin[("V", "known")]}, out / "ch8_linear_V.png",
                       ylabel="V_od [V]", title="Linearized voltage regulation (cf. Fig. 8.8)")
    mplots.plot_linear({"(8.46), unknown delays": lin[("f", "unknown")],
                        "(8.23), known delays": lin[("f", "known")]}, out / "ch8_linear_f.png",
                       ylabel="f [Hz]", title="Linearized frequency regulation (cf. Fig. 8.9)")
    mplots.plot_delays(table, out / "ch8_delays.png")
    ok = _designed_gain(g, table, out, lin, V0, params.V_ref, t_final, prog) and ok

    # ---------------------------------------------------------------- nonlinear simulation
    print(f"\n-- large-signal model (8.2)-(8.19), t_final = {t_final:g} s --")
    runs = {
        "unknown/sharing": SecondaryControl(g, table, mu=MU_THESIS, protocol="unknown"),
        "known/sharing": SecondaryControl(g, table, mu=MU_THESIS, protocol="known"),
        "unknown/thesis (8.22)": SecondaryControl(g, table, mu=MU_THESIS, protocol="unknown",
                                                  frequency_law="thesis"),
    }
    trajs = {}
    for name, ctl in runs.items():
        prog.step(f"large-signal simulation {name} ({t_final:g} s)")
        tr = simulate_microgrid(params, ctl, t_final=t_final, x0=x0, record_dt=0.05)
        trajs[name] = tr
        print(f"  {name:22s} ({tr.info['time_s']:.1f} s, {tr.info['steps']} steps): "
              f"{tr.summary()}")
    main = trajs["unknown/sharing"]
    lin_V = lin[("V", "unknown")]
    k = np.searchsorted(lin_V.t, main.t)
    k = np.minimum(k, lin_V.t.size - 1)
    dev = float(np.max(np.abs(main.V_od - lin_V.y[k])))
    print(f"  max_t |V_od(nonlinear) - V_od(linearized)| = {dev:.3g} V (feedback linearization "
          "(8.20) holds up to the inner loops)")
    thesis_law = trajs["unknown/thesis (8.22)"]
    print(f"  (8.22) literally: P sharing error {100 * thesis_law.sharing_error('P'):.1f} %, final "
          f"angles delta = {np.round(thesis_law.delta[-1], 2).tolist()} rad (droop cancelled: "
          "the angles are set by the consensus transient)")
    for name, tr in trajs.items():
        mplots.plot_nonlinear(tr, out / f"ch8_nonlinear_{name.split()[0].replace('/', '_')}.png",
                              title=f"Large-signal microgrid, {name}, mu = {MU_THESIS}")
    mplots.plot_sharing_comparison(
        {"frequency law with power sharing (default)": main,
         "(8.22) literally": thesis_law}, out / "ch8_sharing.png")
    conv = {name: (tr.voltage_error() < 1.0 and tr.frequency_error() < 0.01
                   and tr.sharing_error("P") < 0.05) for name, tr in trajs.items()
            if "sharing" in name}
    if t_final >= T_CONVERGE:
        for name, c in conv.items():
            print(f"  {name}: |V_od - 380| < 1 V, |f - 60| < 0.01 Hz, P sharing within 5 %: "
                  f"{'PASS' if c else 'FAIL'}")
        ok = ok and all(conv.values())
    else:
        print(f"  NOTE: t_final = {t_final:g} s < {T_CONVERGE:g} s: the chain at mu = "
              f"{MU_THESIS} needs ~60 s; convergence reported, not judged")
    ok = ok and all(np.all(np.isfinite(tr.V_od)) for tr in trajs.values())
    print(f"\nplots and certificates written to {out}")
    return bool(ok)
