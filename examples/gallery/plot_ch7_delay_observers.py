"""
Ch. 7: Example 7.4, time-varying communication delays
=====================================================

The largest certified delay of the observer (7.3) at ``mu = 0.06``: the thesis's bound
(7.11) ``D_bar = 0.0106``, Lyapunov-Krasovskii certificates for a constant delay common to
all links (Jensen, Wirtinger, Bessel-Legendre N=2), a fast-varying one (reciprocally convex
combination) and the thesis's four heterogeneous delay functions, against the exact
constant-delay margin.  Simulations with the thesis's delays and with the delays scaled up
to the certified fast-varying bound.

``lmicoop example ch7`` runs the same code (:func:`lmicoop.delay.thesis.run_ch7_example`);
the simulated horizon here is 60 s instead of 300 s.
"""

# %%
# The run
# -------
from pathlib import Path

from lmicoop.delay.thesis import run_ch7_example
from lmicoop.results import SummaryTable

OUT = Path("out", "gallery", "ch7")
ok = run_ch7_example(OUT, t_final=60.0)
print("overall:", "OK" if ok else "FAILED")

# %%
# Certificates of the run, re-checked from their files
# ----------------------------------------------------
SummaryTable.from_certificates(sorted(OUT.glob("*.json")), mode="fast")
