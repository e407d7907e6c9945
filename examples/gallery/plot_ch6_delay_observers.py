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

import lmicoop as lc
from lmicoop.delay.thesis import run_ch6_example
from lmicoop.results import SummaryTable

OUT = Path("out", "gallery", "ch6")
ok = run_ch6_example(OUT, t_final=60.0)
print("overall:", "OK" if ok else "FAILED")
assert ok, "the example's own checks failed (see the report above)"

# %%
# Certificates of the run, re-checked from their files
# ----------------------------------------------------
SummaryTable.from_certificates(sorted(OUT.glob("*.json")), mode="fast")

# %%
# Thesis, certified and exact, from the certificates
# --------------------------------------------------
# The certified gain is read from each certificate's claim (a binary float); the thesis's
# value is the bound it prints for the case; the exact largest stable ``mu`` comes from the
# characteristic roots (:func:`lmicoop.delay.exact_gain_margin`).
ex = lc.delay.thesis_example_ch6()
rows = []
for case in ("ch6_case1", "ch6_case2"):
    c = ex.printed[case]
    tau1, tau2 = c["tau1"], c["tau2"]

    def family(m, tau1=tau1, tau2=tau2):
        return ex.predictor_error(m, tau1=tau1, tau2=tau2)

    exact = lc.delay.exact_gain_margin(family, max(tau1, tau2), mu_min=0.01, mu_max=1.0,
                                       grid=25, rtol=1e-5)
    rows.append((f"mu, tau1 = {tau1}, tau2 = {tau2}: thesis bound", c["mu_bar"], None, exact,
                 "-"))
    for path in sorted(OUT.glob(f"ch6_tau1_{tau1:g}_tau2_{tau2:g}_*.json")):
        cert = lc.Certificate.load(path).to_dict()
        prob = cert["problem"]
        if cert["kind"] == "delay-instability":  # the refuted side: in the table above
            continue
        gain = float.fromhex(cert["claims"][0]["values"]["gain"])
        bl = prob["method"] == "bessel-legendre"
        method = prob["method"] + (f" N={prob['order']}" if bl else "")
        rows.append((f"mu, tau1 = {tau1}, tau2 = {tau2}: LK {method}", None, gain, exact, "-"))
SummaryTable("Example 6.5: largest low gain mu (computed at build)", tuple(rows))
