"""What an LK program costs before it is solved, and the ``method="auto"`` choice built on it.

:func:`estimate_cost` builds the program of a method at one point (cheap: no solve) and
estimates the interior-point solve time of each exactly decoupled part from its size: ``m``
scalar unknowns and PSD cones of orders ``d_i`` (vectorised sizes ``s_i = d_i (d_i + 1)/2``),

    ``t_solve ~ C_UNKNOWNS m^3 + C_CONES sum_i s_i^3``  [s]

(Clarabel factors a KKT system with a dense ``s_i x s_i`` block per cone), and its memory
from ``8 * MEMORY_FILL * sum_i s_i^2`` bytes.  The constants were fitted on this 2-core machine
(busy) to three measured single solves: the ch. 7 observer parts (Jensen + RCC, 4 delay
functions, 6 states: 0.6 s), the PIETOOLS spring network (Bessel-Legendre N=2, 6 states,
3 delays: ~18 s) and a dense random 12-state 5-delay Jensen LMI (18.7 s).  It is an estimate
within a factor of a few, good enough to rank the methods and to avoid the ones that run for
an hour.

:func:`choose_spec` (``method="auto"``): the tightest method whose estimated search
(``POINTS`` solves) fits in the time budget and memory budget -- constant delays:
Bessel-Legendre N=2, Wirtinger (N=1), Jensen (N=0); time-varying delays: Wirtinger + RCC, then
Jensen + RCC -- or, when none fits, the cheapest one (and it says so).
"""

from __future__ import annotations

from .lk import _program_for, _spec
from .systems import DelaySystem

__all__ = ["estimate_cost", "choose_spec", "TIME_BUDGET", "MEMORY_BUDGET"]

#: seconds per unknown^3 and per (cone size)^3 of one interior-point solve (see module doc)
C_UNKNOWNS = 1.6e-8
C_CONES = 4.8e-10
#: solves of a typical bracketing search at rtol 1e-3 (4-13 measured)
POINTS = 8
#: bytes per KKT entry times fill (factor and copies)
MEMORY_FILL = 3.0
#: default budgets of the automatic choice: seconds of a whole search, bytes
TIME_BUDGET = 45.0
MEMORY_BUDGET = 2.0e9

#: candidates of ``method="auto"``, tightest first: (method, order)
CANDIDATES = {"constant": (("bessel-legendre", 2), ("wirtinger", None), ("jensen", None)),
              "varying": (("wirtinger", None), ("jensen", None))}


def _label(spec: dict) -> str:
    if spec["method"] == "bessel-legendre":
        return f"bessel-legendre N={spec['order']}"
    return spec["method"] + (" + RCC" if spec["variation"] != "constant" else "")


def estimate_cost(system: DelaySystem, spec: dict) -> dict:
    """Size and estimated cost of the LK program ``spec`` on ``system``.

    Returns ``{"method", "parts", "unknowns", "largest_lmi", "lmis", "solve_s",
    "search_s", "memory_bytes"}`` (``solve_s``: one point, all parts; ``memory_bytes``:
    the largest part, parts are solved one after the other).
    """
    h = system.h_min + 1.0 if spec["variation"] != "constant" else 1.0
    prog = _program_for(system, h, spec)
    parts = prog.parts or [(list(range(prog.n)), prog)]
    solve_s, mem, unknowns, largest, nlmi = 0.0, 0.0, 0, 0, 0
    for _idx, part in parts:
        m = 1 + sum(r * (r + 1) // 2 if symm else r * c
                    for r, c, symm in part.variables.values())
        sizes = [lmi.size * (lmi.size + 1) // 2 for lmi in part.lmis]
        solve_s += C_UNKNOWNS * m**3 + C_CONES * sum(s**3 for s in sizes)
        mem = max(mem, 8.0 * MEMORY_FILL * sum(s * s for s in sizes))
        unknowns = max(unknowns, m)
        largest = max([largest] + [lmi.size for lmi in part.lmis])
        nlmi = max(nlmi, len(part.lmis))
    return {"method": _label(spec), "parts": len(parts), "unknowns": unknowns,
            "largest_lmi": largest, "lmis": nlmi, "solve_s": solve_s,
            "search_s": POINTS * solve_s, "memory_bytes": mem}


def choose_spec(system: DelaySystem, variation, rate, *, time_budget: float = TIME_BUDGET,
                memory_budget: float = MEMORY_BUDGET) -> tuple[dict, dict]:
    """``method="auto"``: the tightest LK method whose estimated search fits the budgets.

    Returns ``(spec, info)``; ``info`` = ``{"chosen", "reason", "candidates": [estimates]}``.
    """
    kind = "constant" if _spec(variation, rate, "jensen", None)["variation"] == "constant" \
        else "varying"
    cands = []
    for method, order in CANDIDATES[kind]:
        spec = _spec(variation, rate, method, order)
        cands.append((spec, estimate_cost(system, spec)))
    fits = [(s, c) for s, c in cands
            if c["search_s"] <= time_budget and c["memory_bytes"] <= memory_budget]
    if fits:
        spec, est = fits[0]
        reason = (f"tightest method whose estimated search ({est['search_s']:.3g} s, "
                  f"{est['memory_bytes'] / 1e9:.2g} GB) fits the budget ({time_budget:g} s, "
                  f"{memory_budget / 1e9:g} GB)")
    else:
        spec, est = min(cands, key=lambda sc: sc[1]["search_s"])
        reason = (f"no method fits the budget ({time_budget:g} s, {memory_budget / 1e9:g} GB); "
                  f"the cheapest is used (estimated {est['search_s']:.3g} s, "
                  f"{est['memory_bytes'] / 1e9:.2g} GB)")
    info = {"chosen": est["method"], "reason": reason,
            "candidates": [{k: (round(v, 4) if isinstance(v, float) else v)
                            for k, v in c.items()} for _s, c in cands]}
    return spec, info
