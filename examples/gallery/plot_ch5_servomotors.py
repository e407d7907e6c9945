"""
Ch. 5: networked Qube-Servo 2 motors under switching graphs
===========================================================

Three DC servomotors (the model (5.1) recomputed from the identified transfer function),
the thesis's gains (4.31) and observer coupling ``mu = 50``; exact periodic certificates
for the sequences {1, 2, 3, 4, 5} and {1, 2, 4}, and the tracking errors in percent of the
reference amplitude: ours, with a 1 ms communication delay and +-10 % motor parameter
errors (cf. Fig. 5.4), against the prior method on {1, 2, 4} (cf. Fig. 5.6).

``lmicoop example ch5`` runs the same code (:func:`lmicoop.switching.run_ch5_example`); the
simulated horizon here is 10 s instead of 20 s.
"""

# %%
# The run
# -------
from pathlib import Path

import lmicoop as lc
from lmicoop.results import SummaryTable

OUT = Path("out", "gallery", "ch5")
ok = lc.switching.run_ch5_example(OUT, t_final=10.0)
print("overall:", "OK" if ok else "FAILED")
assert ok, "the example's own checks failed (see the report above)"

# %%
# Certificates of the run, re-checked from their files
# ----------------------------------------------------
SummaryTable.from_certificates(sorted(OUT.glob("*.json")), mode="fast")
