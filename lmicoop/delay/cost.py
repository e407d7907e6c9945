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

__all__ = ["estimate_cost", "estimate_decoupled_cost", "choose_spec", "TIME_BUDGET",
           "MEMORY_BUDGET"]

#: seconds per unknown^3 and per (cone size)^3 of one interior-point solve (see module doc)
C_UNKNOWNS = 1.6e-8
C_CONES = 4.8e-10
#: solves of a typical bracketing search at rtol 1e-3 (4-13 measured)
POINTS = 8
#: the decoupled path (:func:`estimate_decoupled_cost`): blocks searched, fraction of the
#: other blocks solved in the final pass, seconds per block exact margin and fixed, seconds per
#: row of the network LMIs in the fast-mode check (measured on the identical ring networks of
#: ``bench/bench_delay_scale.py``, N = 10-100, load ~8: 7.2 s for 560 rows, 31.6 s for 2800)
CRITICAL = 2
REUSE_SOLVES = 0.3
C_BLOCK_MARGIN = 0.05
MARGIN_FIXED = 0.5
C_CHECK_ROW = 0.012
#: Wirtinger + RCC (time-varying delays) solves measured above the size model: 6-8 s per
#: 8-state block of the identical ring networks at load ~10 where the model says 2.2 s
#: (Bessel-Legendre N=2 on the same blocks: 0.5 s measured, 0.9 s modelled)
WIRTINGER_RCC_FACTOR = 3.0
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
    solve_s, mem, unknowns, largest, nlmi, rows = 0.0, 0.0, 0, 0, 0, 0
    for _idx, part in parts:
        rows += sum(lmi.size for lmi in part.lmis)
        m = 1 + sum(r * (r + 1) // 2 if symm else r * c
                    for r, c, symm in part.variables.values())
        sizes = [lmi.size * (lmi.size + 1) // 2 for lmi in part.lmis]
        solve_s += C_UNKNOWNS * m**3 + C_CONES * sum(s**3 for s in sizes)
        mem = max(mem, 8.0 * MEMORY_FILL * sum(s * s for s in sizes))
        unknowns = max(unknowns, m)
        largest = max([largest] + [lmi.size for lmi in part.lmis])
        nlmi = max(nlmi, len(part.lmis))
    if spec["method"] == "wirtinger" and spec["variation"] != "constant":
        solve_s *= WIRTINGER_RCC_FACTOR
    return {"method": _label(spec), "parts": len(parts), "unknowns": unknowns,
            "largest_lmi": largest, "lmis": nlmi, "rows": rows, "solve_s": solve_s,
            "search_s": POINTS * solve_s, "memory_bytes": mem}


def estimate_decoupled_cost(system: DelaySystem, decoupling, spec: dict) -> dict:
    """Estimated cost of :func:`~lmicoop.delay.decouple.certify_max_delay_decoupled`.

    The blocks of ``decoupling`` (an :class:`~lmicoop.delay.decouple.AgentDecoupling`) are
    estimated by :func:`estimate_cost` (one per block size); the search solves the
    ``CRITICAL`` dearest blocks at ``POINTS`` points, the final pass solves a fraction
    ``REUSE_SOLVES`` of the other blocks once (the rest take a neighbour's matrices), the
    blocks' exact margins cost ``C_BLOCK_MARGIN`` each, and the certificate's fast-mode check
    of the network LMI ``C_CHECK_ROW`` per row (the network LMI has the blocks' rows).
    Same keys as :func:`estimate_cost` plus ``path="decoupled"``, ``blocks``, ``agents``.
    """
    sz = decoupling.transformed(system)
    blocks = decoupling.z_blocks()
    per_size: dict = {}
    for b in blocks:
        if len(b) not in per_size:
            per_size[len(b)] = estimate_cost(sz.subsystem(b), spec)
    ests = [per_size[len(b)] for b in blocks]
    solves = sorted((e["solve_s"] for e in ests), reverse=True)
    rows = sum(e["rows"] for e in ests)
    search = (POINTS * sum(solves[:CRITICAL]) + REUSE_SOLVES * sum(solves[CRITICAL:])
              + MARGIN_FIXED + C_BLOCK_MARGIN * len(blocks) + C_CHECK_ROW * rows)
    big = max(ests, key=lambda e: e["solve_s"])
    return {"method": _label(spec), "path": "decoupled", "agents": decoupling.N,
            "blocks": len(blocks), "parts": sum(e["parts"] for e in ests),
            "unknowns": big["unknowns"], "largest_lmi": big["largest_lmi"],
            "lmis": big["lmis"], "rows": rows, "solve_s": sum(solves),
            "search_s": search, "memory_bytes": big["memory_bytes"]}


def choose_spec(system: DelaySystem, variation, rate, *, time_budget: float = TIME_BUDGET,
                memory_budget: float = MEMORY_BUDGET,
                decoupling=None) -> tuple[dict, dict]:
    """``method="auto"``: the tightest LK method whose estimated search fits the budgets.

    With ``decoupling`` (an :class:`~lmicoop.delay.decouple.AgentDecoupling` of ``system``)
    every method is also estimated on the decoupled path (:func:`estimate_decoupled_cost`);
    for the tightest method that fits on either path the cheaper path is taken.  When
    nothing fits, the cheapest candidate (either path).  The methods are estimated
    cheapest first and a path is not estimated for a tighter method once a cheaper one
    does not fit on it (``candidates`` lists the estimated ones).

    Returns ``(spec, info)``; ``info`` = ``{"chosen", "path", "reason", "candidates":
    [estimates]}`` (``path``: ``"monolithic"`` or ``"decoupled"``; ``chosen`` names the
    decoupled path as ``"decoupled <method>"``).
    """
    kind = "constant" if _spec(variation, rate, "jensen", None)["variation"] == "constant" \
        else "varying"

    def fits(c):
        return c["search_s"] <= time_budget and c["memory_bytes"] <= memory_budget

    # cheapest method first: a path whose cheaper method does not fit is not built for the
    # tighter (larger) ones (building a program at hundreds of states takes seconds)
    cands, live = [], {"monolithic": True, "decoupled": decoupling is not None}
    for method, order in reversed(CANDIDATES[kind]):
        spec = _spec(variation, rate, method, order)
        opts = []
        if live["monolithic"]:
            opts.append((spec, {**estimate_cost(system, spec), "path": "monolithic"}))
        if live["decoupled"]:
            opts.append((spec, estimate_decoupled_cost(system, decoupling, spec)))
        for _s, c in opts:
            live[c["path"]] = fits(c)
        cands.insert(0, opts)

    fitting = [[sc for sc in opts if fits(sc[1])] for opts in cands if opts]
    first = next((f for f in fitting if f), None)
    if first:
        spec, est = min(first, key=lambda sc: sc[1]["search_s"])
        reason = (f"tightest method whose estimated search ({est['search_s']:.3g} s, "
                  f"{est['memory_bytes'] / 1e9:.2g} GB) fits the budget ({time_budget:g} s, "
                  f"{memory_budget / 1e9:g} GB)")
    else:
        spec, est = min((sc for opts in cands for sc in opts),
                        key=lambda sc: sc[1]["search_s"])
        reason = (f"no method fits the budget ({time_budget:g} s, {memory_budget / 1e9:g} GB); "
                  f"the cheapest is used (estimated {est['search_s']:.3g} s, "
                  f"{est['memory_bytes'] / 1e9:.2g} GB)")
    if est["path"] == "decoupled":
        reason += (f"; the network decouples exactly ({est['agents']} agents, "
                   f"{est['blocks']} blocks): lmicoop.delay.decouple")
    chosen = ("decoupled " if est["path"] == "decoupled" else "") + est["method"]
    info = {"chosen": chosen, "path": est["path"], "reason": reason,
            "candidates": [{k: (round(v, 4) if isinstance(v, float) else v)
                            for k, v in c.items()} for opts in cands for _s, c in opts]}
    return spec, info
