"""Numbers the Markdown docs state are checked against a fresh computation (issue 16, item 5).

The gallery pages of the documentation site generate their tables at build time; the tables
kept in ``docs/*.md`` (readable without building the site) are checked here: each cell's
first number must equal the freshly computed value to the digits it shows.
"""

import math
import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
_NUM = re.compile(r"(?<![\w.])(\d+(?:\.\d+)?)")


def _table(md: str, heading: str) -> list[list[str]]:
    """Rows (cells) of the first pipe table after ``heading``."""
    part = md.split(heading, 1)[1]
    rows = []
    for line in part.splitlines():
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows:
            break
    return [r for r in rows[2:]]  # drop the header and the --- line


def shows(cell: str, value: float) -> bool:
    """True when the first number of ``cell`` is ``value`` rounded to the digits shown."""
    m = _NUM.search(cell.replace("**", ""))
    assert m, f"no number in {cell!r}"
    txt = m.group(1)
    digits = len(txt.split(".")[1]) if "." in txt else 0
    return abs(float(txt) - value) <= 0.5 * 10.0 ** -digits * (1 + 1e-9)


def test_shows_reads_the_digits_shown():
    assert shows("**2.473** (LK Jensen)", 2.4734)
    assert not shows("**2.455** (LK Jensen)", 2.4734)
    assert shows("0.11526 ((8.58), beta0 = 2)", 0.115261)
    assert shows("**pi = 3.1416** (roots)", math.pi)
    assert not shows("10.75 (LK Jensen)", 10.7)
    with pytest.raises(AssertionError):
        shows("any delay", 1.0)


@pytest.mark.slow
def test_microgrid_bounds_table_matches_a_fresh_run():
    from lmicoop.microgrid.thesis import MU_THESIS, TAU_BAR, bounds_table

    res = bounds_table(verbose=False)
    rows = _table((DOCS / "microgrid.md").read_text(), "## Bounds table")
    assert len(rows) == 5
    tb = res["thesis"]
    checks = [
        (rows[0][2], tb.mu_bar_843), (rows[0][3], res["lk_known"].value),
        (rows[0][4], res["yorke"]),
        (rows[1][3], res["lk_known_const"].value), (rows[1][4].split("=")[1], res["exact_known"]),
        (rows[2][2], res["thesis_tau_843"]), (rows[2][3], res["lk_known_tau"].value),
        (rows[2][4], 1.5 / MU_THESIS), (rows[2][4].split("constant:")[1], res["exact_known_tau"]),
        (rows[3][2], tb.mu_bar_858), (rows[3][3], res["lk_unknown"].value),
        (rows[4][2], res["thesis_tau_858"]),
    ]
    bad = [(cell, value) for cell, value in checks if not shows(cell, value)]
    assert not bad, f"docs/microgrid.md states {bad} (cell, fresh value)"
    assert res["positive"] is not None and TAU_BAR == 0.5
