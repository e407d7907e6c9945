"""Example 6.5 of the thesis: predictor observers under communication and measurement delays.

Thesis bounds vs certified Lyapunov-Krasovskii bounds vs the exact limit, certificates,
and the plots of Figs. 6.2-6.4 plus the noisy measurements (6.47).
Run:  .venv/bin/python examples/ch6_delay_observers.py [OUT_DIR] [T_FINAL]
(the same as ``lmicoop example ch6``).
"""

import sys
from pathlib import Path

from lmicoop.delay.thesis import run_ch6_example

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/ch6")
t_final = float(sys.argv[2]) if len(sys.argv) > 2 else 300.0
ok = run_ch6_example(out, t_final=t_final)
print("\nall certificates verified" if ok else "\nSOMETHING FAILED")
sys.exit(0 if ok else 1)
