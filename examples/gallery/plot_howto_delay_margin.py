"""
How-to: the delay margin of your own system
===========================================

For ``x'(t) = A0 x(t) + sum_k A_k x(t - r_k h)`` from a delay file: the exact delay margin
(spectral collocation and a frequency sweep), the stability windows, and a
Lyapunov-Krasovskii certificate of the largest ``h`` (bisection over verified points only).
The same with the command line::

    lmicoop delay-margin my_delay.yaml
    lmicoop certify-delay my_delay.yaml --out delay.json
    lmicoop verify delay.json
"""

# %%
# Your system, as a delay file
# ----------------------------
# Benchmark Ex1 of the time-delay literature (Fridman & Shaked 2002): exact margin 6.1726.
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import lmicoop as lc
from lmicoop.delay.cli import load_delay_file
from lmicoop.results import SummaryTable

OUT = Path("out", "gallery", "delay_margin")
OUT.mkdir(parents=True, exist_ok=True)
(OUT / "my_delay.yaml").write_text("""\
name: Ex1
A0: [[-2, 0], [0, -0.9]]
Ad:
  - [[-1, 0], [-1, -1]]
""")
system, _ = load_delay_file(OUT / "my_delay.yaml")
h_exact = lc.delay.exact_delay_margin(system)
print(f"exact delay margin h* = {h_exact:.6f}")
print("stable windows on [0, 10]:", lc.delay.stability_windows(system, 10.0))

# %%
# Certified bounds (Lyapunov-Krasovskii), each re-checked from its file
# ---------------------------------------------------------------------
rows = []
for method, order in (("jensen", None), ("wirtinger", None), ("bessel-legendre", 2)):
    b = lc.delay.certify_max_delay(system, variation="constant", method=method, order=order)
    p = b.certificate.save(OUT / f"delay_{method}.json")
    ok = lc.Certificate.load(p).verify(mode="auto").ok
    label = method + (f" N={order}" if order else "")
    rows.append((f"h, constant delay, LK {label}", None, b.value, h_exact,
                 "-" if ok else "certificate FAILS"))
    print(b.summary())
SummaryTable("Ex1: certified h vs the exact margin (computed at build)", tuple(rows))

# %%
# The rightmost characteristic root against h
# -------------------------------------------
hs = np.linspace(0.0, 8.0, 81)
sa = [lc.delay.spectral_abscissa(system, h) for h in hs]
fig, ax = plt.subplots(figsize=(7, 3.6))
ax.plot(hs, sa, color="k", lw=1.4, label="max Re s (rightmost root)")
ax.axhline(0.0, color="0.5", lw=0.8)
ax.axvline(h_exact, color="tab:red", ls="--", lw=1.2, label=f"exact margin {h_exact:.4f}")
ax.axvline(rows[-1][2], color="tab:blue", ls=":", lw=1.6,
           label=f"certified (Bessel-Legendre N=2) {rows[-1][2]:.4f}")
ax.set_xlabel("delay h [s]")
ax.set_ylabel("max Re s [1/s]")
ax.set_title("Ex1: spectral abscissa of x' = A0 x + A1 x(t - h)")
ax.grid(True, alpha=0.3)
ax.legend(fontsize=8)
fig.tight_layout()
