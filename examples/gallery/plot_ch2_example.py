"""
Ch. 2: Example 2.6, design -> certificate -> verify -> simulate
================================================================

Four double integrators follow a dual-frequency leader ``w' = S w``; no agent can
reconstruct ``w`` alone (Example 2.6 of the thesis).  We check the assumptions, check the
thesis's own gains, design state and output feedback, write each certificate, re-check it
without any solver (exact rational arithmetic and rigorous floating point) and simulate the
closed loop under the certified envelope ``kappa |C_c| exp(-alpha t) |x_e(0)|``.

``lmicoop example ch2`` runs the same steps (:func:`lmicoop.corp.run_ch2_example`).
"""

# %%
# The problem and its assumptions
# -------------------------------
from pathlib import Path

import lmicoop as lc
from lmicoop.plots import save_all
from lmicoop.results import SummaryTable

OUT = Path("out", "gallery", "ch2")
OUT.mkdir(parents=True, exist_ok=True)
problem = lc.examples.ch2_problem()
print(lc.check(problem, feedback="output"))

# %%
# The thesis's gains, checked
# ---------------------------
# The gains printed in Section 2.6 with ``P = 1.5 I``: ``design_corp`` with ``gains=`` does not
# design, it certifies what it is given (or names the claim that fails).
tg = lc.examples.ch2_thesis_gains()
thesis = lc.design_corp(problem, feedback="state", mu=1.0,
                        gains={k: tg[k] for k in ("K1", "G", "P")})
print(thesis.verify("exact").summary())

# %%
# Designed state and output feedback, certified and re-checked from the file
# --------------------------------------------------------------------------
designs = {}
for fb in ("state", "output"):
    d = lc.design_corp(problem, feedback=fb, mu=1.0)
    path = d.certificate.save(OUT / f"ch2_{fb}.json")
    exact = lc.Certificate.load(path).verify(mode="exact")
    fast = lc.Certificate.load(path).verify(mode="fast")
    print(f"{fb}: exact {'VERIFIED' if exact.ok else 'FAILED'}, "
          f"fast {'VERIFIED' if fast.ok else 'FAILED'}")
    assert exact.ok and fast.ok, f"the {fb} certificate does not verify"
    designs[fb] = d

# %%
# Certificate summary
# -------------------
# From the result objects (``.summary()`` / ``.to_dict()``); the thesis prints no decay rate
# for Example 2.6, so the thesis column holds what it does print: its gains' verdict.
table = SummaryTable.from_results([thesis, *designs.values()],
                                  labels=["thesis gains", "designed state", "designed output"],
                                  title="Example 2.6: certified numbers (computed at build)")
table

# %%
# The thesis's printed numbers, recomputed
# ----------------------------------------
# ``K2 = U - K1 X`` from the regulator equations (2.3), and the averaged observer matrix
# ``R`` of Lemma 2.4.3 as printed and as corrected (see the thesis corrections page).
import numpy as np  # noqa: E402

from lmicoop.corp.thesis import ch2_reproduction  # noqa: E402

rep = ch2_reproduction()
printed = float(np.max(rep["eig_R_printed"].real))
corrected = float(np.max(rep["eig_R_corrected"].real))
SummaryTable("Section 2.6 recomputed", (
    ("K2 for K1 = [-8, -4]", "[-5, -7, -9, -4]", str(np.round(rep["K2"][0], 10).ravel().tolist()),
     None, "-"),
    ("max Re eig R, R as printed", None, printed, None,
     "not Hurwitz" if printed >= 0 else "-"),
    ("max Re eig R, R corrected", None, corrected, None,
     "not Hurwitz" if corrected >= 0 else "-"),
), ("quantity", "thesis", "recomputed", "exact", "refuted"))

# %%
# Simulations
# -----------
# Regulated errors ``e_i`` (cf. Fig. 2.2), the observers' estimates of the leader
# (cf. Fig. 2.3) and ``|e(t)|`` under the certified envelope (log scale).
for fb, d in designs.items():
    traj = lc.simulate(d, t_final=30.0)
    print(f"{fb}: {traj.check}")
    save_all(traj, OUT, prefix=f"ch2_{fb}_")
