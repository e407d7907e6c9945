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

import lmicoop as lc
from lmicoop.delay.thesis import run_ch7_example
from lmicoop.results import SummaryTable

OUT = Path("out", "gallery", "ch7")
ok = run_ch7_example(OUT, t_final=60.0)
print("overall:", "OK" if ok else "FAILED")
assert ok, "the example's own checks failed (see the report above)"

# %%
# Certificates of the run, re-checked from their files
# ----------------------------------------------------
SummaryTable.from_certificates(sorted(OUT.glob("*.json")), mode="fast")

# %%
# Thesis, certified and exact, from the certificates
# --------------------------------------------------
# The certified ``h`` is read from each certificate's claim (a binary float), the thesis's
# value is the one it prints, (7.11) ``D_bar = 0.0106`` (fast-varying heterogeneous delays),
# and the exact column is the constant-delay margin from the characteristic roots (for
# time-varying delays the true limit is at most that).
ex = lc.delay.thesis_example_ch6()
mu = ex.printed["ch7"]["mu"]
exact = lc.delay.exact_delay_margin(ex.observer_error(mu))
rows = []
for path in sorted(OUT.glob("ch7_*.json")):
    cert = lc.Certificate.load(path).to_dict()
    prob = cert["problem"]
    if cert["kind"] != "delay-max-h":  # the refuted side and the designed gains: above
        continue
    h = float.fromhex(cert["claims"][0]["values"]["h"])
    method = prob["method"] + (f" N={prob['order']}" if prob["method"] == "bessel-legendre" else "")
    hetero = "4_delay_functions" in path.stem
    thesis = ex.printed["ch7"]["D_bar"] if hetero and prob["variation"] == "fast" else None
    rows.append((f"h, {prob['variation']} delay{'s (4 functions)' if hetero else ''}, LK {method}",
                 thesis, h, exact if prob["variation"] == "constant" else f"<= {exact:.6g}",
                 "-"))
SummaryTable(f"Example 7.4, mu = {mu}: largest delay (computed at build)", tuple(rows))
