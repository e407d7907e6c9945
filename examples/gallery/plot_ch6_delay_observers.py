"""
Ch. 6: Example 6.5, predictor observers with communication delays
=================================================================

The largest certified low gain ``mu`` of the predictor observer (6.3) on a directed cycle,
for equal and unequal delays: the thesis's closed-form bounds (6.23)/(6.33), (6.43)/(6.45),
Lyapunov-Krasovskii certificates (Jensen, Wirtinger, Bessel-Legendre N=2) and the exact
largest stable ``mu`` (characteristic roots).  Then simulations at the thesis's gains, and
noisy measurements (6.47) against the estimate (6.51).

``lmicoop example ch6`` runs the same code (:func:`lmicoop.delay.thesis.run_ch6_example`);
the simulated horizon here is 60 s instead of 300 s (the certificates are the same).
The tables below are printed by the run: bound, certified value, time, exact value, ratio.
"""

# %%
# The run
# -------
from pathlib import Path

from lmicoop.delay.thesis import run_ch6_example
from lmicoop.results import SummaryTable

OUT = Path("out", "gallery", "ch6")
ok = run_ch6_example(OUT, t_final=60.0)
print("overall:", "OK" if ok else "FAILED")

# %%
# Certificates of the run, re-checked from their files
# ----------------------------------------------------
SummaryTable.from_certificates(sorted(OUT.glob("*.json")), mode="fast")
