"""
Ch. 8: islanded 4-DG microgrid, secondary control under latency
===============================================================

Section 8.4: the thesis's bounds (8.43) and (8.58), Lyapunov-Krasovskii certificates of the
largest low gain ``mu`` and delay, the exact limits, and a delay-independent certificate for
the unknown-delay protocol (8.46) (a positive delay system, linear program).  Then the
linearized loop (8.20) with the Table 8.1 delays and the large-signal simulation
(8.2)-(8.19) from droop operation.

``lmicoop example ch8`` runs the same code (:func:`lmicoop.microgrid.thesis.run_ch8_example`).
The convergence criteria of the large-signal run need ``t_final >= 60`` s; that is the
horizon here (100 s in ``lmicoop example ch8``).
"""

# %%
# The run: bounds table, certificates, simulations
# ------------------------------------------------
from pathlib import Path

from lmicoop.microgrid.thesis import run_ch8_example
from lmicoop.results import SummaryTable

OUT = Path("out", "gallery", "ch8")
ok = run_ch8_example(OUT, t_final=60.0)
print("overall:", "OK" if ok else "FAILED")
assert ok, "the example's own checks failed (see the report above)"

# %%
# Certificates of the run, re-checked from their files
# ----------------------------------------------------
SummaryTable.from_certificates(sorted(OUT.glob("*.json")), mode="fast")
