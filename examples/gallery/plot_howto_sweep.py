"""
How-to: a sweep over gains and random graphs (Dask or the local executor)
=========================================================================

A sweep spec names a problem family, the parameters and the tasks; every point is designed,
certified (structured certificate) and simulated, written at once (resumable) and collected
into a table.  With a Dask cluster pass its address (``--scheduler``); here a local in-process
Dask cluster when ``distributed`` is installed, else the local executor.  The same with the
command line::

    lmicoop sweep examples/sweep_mu.yaml --out out/sweep
    lmicoop sweep examples/sweep_mu.yaml --out out/sweep --scheduler tcp://HOST:8786
"""

# %%
# The spec and the run
# --------------------
import shutil
from pathlib import Path

from lmicoop.results import SummaryTable
from lmicoop.scale import run_sweep

OUT = Path("out", "gallery", "sweep")
shutil.rmtree(OUT, ignore_errors=True)
spec = {"name": "mu-and-graphs", "mode": "grid",
        "problem": {"N": 12, "passive_fraction": 0.25, "t_final": 5.0},
        "parameters": {"mu": [0.5, 1.0, 2.0], "seed": {"range": [0, 3]}},
        "tasks": ["design", "simulation"], "outputs": {"format": "csv", "plots": True}}
try:
    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                           dashboard_address=None)
    scheduler = cluster.scheduler_address
except ImportError:  # no Dask: the local executor
    cluster, scheduler = None, None
summary = run_sweep(spec, out=OUT, scheduler=scheduler, workers=1, progress=False)
if cluster is not None:
    cluster.close()
print(f"{summary['ok']}/{summary['points']} points ok on "
      f"{'Dask ' + scheduler if scheduler else 'the local executor'}; table {summary['table']}")

# %%
# The results table (from results.csv)
# ------------------------------------
import csv  # noqa: E402

with open(summary["table"], newline="") as fh:
    rows = list(csv.DictReader(fh))
cols = [c for c in ("id", "status", "mu", "seed", "decay_rate", "kappa", "verified")
        if c in rows[0]]
SummaryTable(f"{len(rows)} sweep points (computed at build)",
             tuple(tuple(r[c] for c in cols) for r in rows), tuple(cols))
