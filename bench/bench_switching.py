"""Benchmark of the switching-topology part (thesis ch. 4-5; not a test).

Run ``python bench/bench_switching.py``; prints wall-clock times (one run each) of

* the full design flow ``design_switching`` for Example 4.5 (thesis gains, state and output
  feedback; designed gains) and the ch. 5 motors;
* the periodic certificates of the observer (4.5): clock-dependent (SDP + exact check) and
  monodromy (rigorous ``expm``), with exact and fast re-verification;
* the instability certificate of the "R Hurwitz but unstable" counter-example;
* the Geromel-Colaneri minimum dwell-time bisection;
* the simulators (exact piecewise ``expm``; fixed step with a 1 ms delay).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lmicoop.switching.design import design_switching
from lmicoop.switching.dwell import minimum_dwell_time
from lmicoop.switching.periodic import (
    monodromy_certificate,
    periodic_certificate,
    periodic_instability_certificate,
)
from lmicoop.switching.simulate import simulate_switched  # noqa: E402
from lmicoop.switching.systems import SwitchedSystem, observer_error_system
from lmicoop.switching.thesis import (  # noqa: E402
    averaging_counterexamples,
    ch4_signal,
    ch4_thesis_gains,
    ch4_topology,
    ch5_signal,
    ch5_thesis_gains,
    ch5_topology,
    ch5_tracking,
)


def timed(label, fn):
    t0 = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t0
    print(f"{label:62s} {dt:8.2f} s")
    return out


def main() -> None:
    top, sig = ch4_topology(), ch4_signal()
    G = ch4_thesis_gains()["G"]
    print("switching benchmarks (one run each)")
    d = timed("design_switching ch4, thesis gains, state feedback",
              lambda: design_switching(top, sig, "state", mu=1.5,
                                       gains=ch4_thesis_gains("state")))
    timed("  re-verify exact", lambda: d.certificate.verify(mode="exact"))
    timed("  re-verify fast", lambda: d.certificate.verify(mode="fast"))
    timed("design_switching ch4, thesis gains, output feedback",
          lambda: design_switching(top, sig, "output", mu=1.5,
                                   gains=ch4_thesis_gains("output")))
    timed("design_switching ch4, designed gains (averaged SDP)",
          lambda: design_switching(top, sig, "state", mu=1.5))
    obs = observer_error_system(top, G, 1.5)
    timed("periodic certificate, clock-dependent (n = 12)",
          lambda: periodic_certificate(obs, sig, method="clock"))
    pm = timed("periodic certificate, monodromy / rigorous expm (n = 12)",
               lambda: monodromy_certificate(obs, sig))
    timed("  re-verify exact (ball arithmetic)", lambda: pm.certificate.verify(mode="exact"))
    c = averaging_counterexamples()["R_hurwitz_unstable"]
    timed("instability certificate (R Hurwitz, switched unstable)",
          lambda: periodic_instability_certificate(observer_error_system(top, c["G"], c["mu"]),
                                                   c["signal"]))
    gc = SwitchedSystem.from_matrices({1: [[0, 1], [-10, -1]], 2: [[0, 1], [-0.1, -0.5]]})
    b = timed("minimum dwell time bisection (Geromel-Colaneri example)",
              lambda: minimum_dwell_time(gc, [1, 2], lo=0.05, hi=6.0))
    print(f"  -> certified dwell time {b.value:.4f} s")
    g5 = ch5_thesis_gains()
    timed("design_switching ch5 motors, mu = 50",
          lambda: design_switching(ch5_topology(), ch5_signal(), "state", mu=50.0,
                                   gains={"K1": g5["K1"], "G": g5["G"]}))
    timed("simulate ch4, 120 s, exact piecewise expm",
          lambda: simulate_switched(d, sig, t_final=120.0, dt=0.05))
    timed("ch5 tracking runs (20 s; one with 1 ms delay, dt = 0.1 ms)",
          lambda: ch5_tracking(20.0))


if __name__ == "__main__":
    main()
