"""
Ch. 3: Example 3.6, robust CORP with a p-copy internal model
=============================================================

The agents of Example 2.6 under the perturbation (3.27), with the internal model (3.5) of
the leader's minimal polynomial.  For the thesis's gains (state feedback (3.4), output
feedback (3.19)) and for designed ones, the run certifies the robustness margin ``eps``
(one common Lyapunov matrix over the vertices of the scaled perturbation polytope), computes
the exact stability limit along each vertex ray on ``eps <= 10``, and compares the residual
error (3.26) under uncertain ``C, D, F`` with the values printed after Fig. 3.2.

``lmicoop example ch3`` runs the same code (:func:`lmicoop.robust.run_ch3_example`).
"""

# %%
# The run (report as printed by ``lmicoop example ch3``)
# ------------------------------------------------------
from pathlib import Path

import lmicoop as lc
from lmicoop.results import SummaryTable
from lmicoop.robust.thesis import (
    THESIS_RESIDUALS,
    best_norm,
    ch3_cdf_uncertainty,
    ch3_problem,
    ch3_thesis_gains,
    residual_table,
)

OUT = Path("out", "gallery", "ch3")
ok = lc.robust.run_ch3_example(OUT, t_final=40.0)
print("overall:", "OK" if ok else "FAILED")
assert ok, "the example's own checks failed (see the report above)"

# %%
# Robustness margins, from the certificates written above
# -------------------------------------------------------
# Each certificate records per agent the certified ``eps`` and the exact limit along the
# vertex rays; a limit beyond the searched range is recorded as ``"> 10 (searched up to
# 10)"``, not as a number.  The thesis prints no margin for Example 3.6.
cases = {"thesis_state": "thesis gains, state fb., (3.27)",
         "thesis_state_sym": "thesis gains, state fb., theta in [-1, 1]",
         "thesis_output": "thesis gains, output fb., (3.27)",
         "thesis_output_cdf": "thesis gains, output fb., (3.27) + dC, dD, dF",
         "designed_state": "designed gains, state fb., (3.27)",
         "designed_output": "designed gains, output fb., (3.27)"}
rows = []
for key, label in cases.items():
    cert = lc.Certificate.load(OUT / f"ch3_{key}.json")
    for r in cert.to_dict()["problem"]["robustness"]:
        exact = r["eps_exact_along_vertex_rays"]
        refuted = "destabilized by (3.27)" if r["given_destabilizes"] else "-"
        rows.append((f"{label}: eps, agent {r['agent']}", None, r["eps_certified"],
                     exact if r["exact"] or isinstance(exact, str) else f"<= {exact:.6g}",
                     refuted))
SummaryTable("Example 3.6: certified eps vs exact limit (computed at build)", tuple(rows))

# %%
# Residual error (3.26): the thesis's printed norms beside the computed residual map
# ----------------------------------------------------------------------------------
prob = ch3_problem()
dcdf = lc.robust.design_robust_corp(prob, "output", ch3_cdf_uncertainty(prob),
                                    gains=ch3_thesis_gains("output"))
print(dcdf.summary())
res = residual_table(dcdf)
norm, err = best_norm(res)
SummaryTable(f"||e_i|| after Fig. 3.2: thesis vs the closest candidate norm ('{norm}', "
             f"max deviation {100 * err:.1f} %)",
             tuple((f"agent {r['agent']}", THESIS_RESIDUALS[r["agent"] - 1], r["norms"][norm],
                    None, None) for r in res),
             ("quantity", "thesis", "computed", "exact", "refuted"))
