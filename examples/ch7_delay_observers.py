"""Example 7.4 of the thesis: observers under heterogeneous time-varying delays.

The thesis bound (7.11) D_bar = 0.0106 vs certified Lyapunov-Krasovskii bounds vs the
exact constant-delay margin, certificates, and the plots of Figs. 7.1-7.2.
Run:  .venv/bin/python examples/ch7_delay_observers.py [OUT_DIR] [T_FINAL]
(the same as ``lmicoop example ch7``).
"""

import sys
from pathlib import Path

from lmicoop.delay.thesis import run_ch7_example

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/ch7")
t_final = float(sys.argv[2]) if len(sys.argv) > 2 else 300.0
ok = run_ch7_example(out, t_final=t_final)
print("\nall certificates verified" if ok else "\nSOMETHING FAILED")
sys.exit(0 if ok else 1)
