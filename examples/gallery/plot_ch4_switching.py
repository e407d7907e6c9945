"""
Ch. 4: Example 4.5, switching topologies
========================================

Three double integrators, six switching graphs.  The thesis's gains (4.31) are certified
*exactly* (a periodic piecewise-linear-in-time Lyapunov function and a monodromy certificate
with the transition matrix enclosed rigorously); averaged designs of Lemma 4.3.2 are
certified the same way; the sequence {1, 2, 4, 6} gets an exact non-convergence
certificate; two counter-examples show where averaging misleads; dwell-time certificates.

``lmicoop example ch4`` runs the same code (:func:`lmicoop.switching.run_ch4_example`); the
simulated horizon here is 60 s instead of 120 s.
"""

# %%
# The run
# -------
from pathlib import Path

import lmicoop as lc
from lmicoop.results import SummaryTable

OUT = Path("out", "gallery", "ch4")
ok = lc.switching.run_ch4_example(OUT, t_final=60.0)
print("overall:", "OK" if ok else "FAILED")
assert ok, "the example's own checks failed (see the report above)"

# %%
# The thesis's gains, certified: the result objects
# -------------------------------------------------
from lmicoop.switching.thesis import ch4_signal, ch4_thesis_gains, ch4_topology  # noqa: E402

top, sig = ch4_topology(), ch4_signal()
designs = [lc.switching.design_switching(
    top, sig, fb, mu=1.5, gains={k: v for k, v in ch4_thesis_gains(fb).items()
                                 if k in ("K1", "G", "H")}) for fb in ("state", "output")]
SummaryTable.from_results(designs, labels=["thesis gains, state", "thesis gains, output"],
                          title="Example 4.5: certified rates (computed at build)")

# %%
# Every certificate of the run, re-checked from its file
# ------------------------------------------------------
# The non-convergence certificate holds exact equalities: the fast mode cannot decide them
# (``undecided``), the exact mode does.
SummaryTable.from_certificates(sorted(OUT.glob("*.json")), mode="auto")
