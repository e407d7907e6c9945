"""
How-to: your own problem file -> design -> certificate -> verify
=================================================================

Write your problem as a YAML file (format: :doc:`/problem-files`), check the thesis's
assumptions, design the gains, save the certificate, re-check *the file* without any solver
and simulate the closed loop under its certified envelope.  The same with the command line::

    lmicoop check my_problem.yaml --feedback output
    lmicoop design my_problem.yaml --feedback output --out cert.json
    lmicoop verify cert.json --exact
    lmicoop simulate cert.json --t-final 30 --plot out.png
"""

# %%
# A problem of your own
# ---------------------
# Three mass-spring-damper carts follow a harmonic oscillator (frequency 1 rad/s).  Only
# cart 1 measures the leader's first state, only cart 3 its second; carts pass their
# estimates along 1 -> 2 -> 3 -> 1.
from pathlib import Path

import lmicoop as lc
from lmicoop.plots import save_all
from lmicoop.results import SummaryTable

OUT = Path("out", "gallery", "own_problem")
OUT.mkdir(parents=True, exist_ok=True)
(OUT / "my_problem.yaml").write_text("""\
name: three-carts
leader:
  S: [[0, 1], [-1, 0]]
defaults:
  A: [[0, 1], [-2, -0.5]]
  B: [[0], [1]]
  C: [[1, 0]]
  D: 0
  E: [[0, 0], [0, 0]]
  F: [[-1, 0]]
  Cx: [[1, 0]]
agents:
  - {Cw: [[1, 0]]}
  - {}
  - {Cw: [[0, 1]]}
graph:
  edges: [[0, 1, 1.0], [0, 3, 1.0], [1, 2, 1.0], [2, 3, 1.0], [3, 1, 1.0]]
""")
pf = lc.load_problem_file(OUT / "my_problem.yaml")
report = lc.check(pf.problem, feedback="output")
print(report)

# %%
# Design, certificate, verification from the file
# -----------------------------------------------
design = lc.design_corp(pf.problem, feedback="output")
path = design.certificate.save(OUT / "cert.json")
exact = lc.Certificate.load(path).verify(mode="exact")
print(exact.summary())
assert exact.ok, "the certificate does not verify"
print(design.summary())

# %%
# The certificate's claims and the result's headline numbers
# ----------------------------------------------------------
SummaryTable.from_results([design], title="three-carts: certified (computed at build)")

# %%
SummaryTable(f"Claims of {path.name}, re-checked in exact arithmetic",
             tuple((c.name, None, "holds" if c.holds else "FAILS", None,
                    "-" if c.holds else "refuted") for c in exact.claims),
             ("claim", "thesis", "exact verdict", "exact", "refuted"))

# %%
# Simulation under the certified envelope
# ---------------------------------------
traj = lc.simulate(design, t_final=30.0)
print(traj.check)
save_all(traj, OUT, prefix="own_")
