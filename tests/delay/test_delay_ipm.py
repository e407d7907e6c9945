"""The structured interior-point backend (:mod:`lmicoop.delay.ipm`) and the solver choice."""

from __future__ import annotations

import numpy as np
import pytest

from lmicoop.delay import ipm, solve
from lmicoop.delay.lk import _program_for, _spec
from lmicoop.delay.search import certify_max_delay
from lmicoop.delay.systems import DelaySystem
from lmicoop.errors import InputValueError, SolverError

pytest.importorskip("cvxopt")  # the optional extra lmicoop[ipm]


@pytest.fixture(scope="module")
def two_delays():
    """Two delays (ratios 1, 1/2), h_min = 0.2 for the time-varying programs (Ex1 is the
    session fixture of conftest)."""
    A1, A2 = [[-0.5, 0.0], [0.2, -0.3]], [[-0.4, 0.1], [0.0, -0.2]]
    return DelaySystem([[-2.0, 0.5], [0.0, -1.0]], [A1, A2], ratios=[1.0, 0.5], h_min=0.2)


PROGRAMS = [("constant", None, "jensen", 0.8), ("constant", None, "wirtinger", 0.8),
            ("constant", None, "bessel-legendre", 0.8), ("fast", None, "jensen", 0.6),
            ("rate", 0.3, "wirtinger", 0.6)]


@pytest.mark.parametrize("variation, rate, method, h", PROGRAMS)
def test_same_margin_as_clarabel(two_delays, variation, rate, method, h):
    """Both solvers reach the same optimal margin t (symmetric, full and he terms, both
    senses), and the structured backend's point passes the rigorous check."""
    prog = _program_for(two_delays, h, _spec(variation, rate, method, None))
    ref = solve._PartSolver(prog)
    r0, _v0, t0 = ref.solve(prog.g)
    new = ipm.CvxoptKktSolver(prog)
    r1, v1, t1 = new.solve(prog.g)
    assert r0.status == r1.status == "optimal"
    assert r1.solver == ipm.NAME and r1.attempts[0]["iterations"] > 0
    assert abs(t1 - t0) <= 1e-5 * max(1.0, abs(t0))
    assert t1 > 10 * solve._margin_for(two_delays, None)
    ok, slack = solve._check_point(prog, v1, solve._margin_for(two_delays, None))
    assert ok and min(slack.values()) > 0
    if ref.slope is not None:  # dt/d(g^k) from the duals: same envelope derivative
        assert new.slope == pytest.approx(ref.slope, rel=2e-3, abs=1e-6)


@pytest.mark.parametrize("variation, method, h_max", [("constant", "jensen", 5.0),
                                                      ("constant", "wirtinger", 6.0),
                                                      ("fast", "jensen", 3.0)])
def test_same_verified_bound_as_clarabel(ex1, variation, method, h_max):
    """The whole search with either backend: bounds within rtol, certificates verify."""
    rtol = 1e-3
    out = {}
    for solver in ("clarabel", "ipm"):
        b = certify_max_delay(ex1, variation=variation, method=method, h_max=h_max, rtol=rtol,
                              solver=solver, progress=False)
        assert b.certificate is not None and b.certificate.verify(mode="fast").ok
        assert b.info["solver_choice"]["chosen"] == solver
        out[solver] = b
    a, c = out["clarabel"].value, out["ipm"].value
    assert abs(a - c) <= 2 * rtol * max(a, c)
    assert {s["solver"] for s in out["ipm"].steps if s.get("status") != "lifted"} == {ipm.NAME}


def test_auto_choice_by_size(ex1, monkeypatch):
    small = _program_for(ex1, 1.0, _spec("constant", None, "jensen", None))
    assert solve.choose_solver(small)[0] == "clarabel"
    big = DelaySystem(-np.eye(12), [0.1 * np.eye(12)] * 3, ratios=[1.0, 0.6, 0.3])
    prog = _program_for(big, 1.0, _spec("constant", None, "jensen", None))
    assert max(lmi.size for lmi in prog.lmis) >= solve.AUTO_IPM_ROWS
    chosen, why = solve.choose_solver(prog)
    assert chosen == "ipm" and "rows" in why
    # a 24-row LMI: Clarabel's dense scaling over the limit, the normal matrix within it
    mid = DelaySystem(-np.eye(8), [0.1 * np.eye(8)] * 2, ratios=[1.0, 0.5])
    prog = _program_for(mid, 1.0, _spec("constant", None, "jensen", None))
    assert max(lmi.size for lmi in prog.lmis) < solve.AUTO_IPM_ROWS
    assert solve.choose_solver(prog)[0] == "clarabel"
    limit = 0.5 * (ipm.memory_estimate(prog) + solve.ipm_memory_estimate(prog))
    assert ipm.memory_estimate(prog) < limit < solve.ipm_memory_estimate(prog)
    monkeypatch.setattr(solve, "MEMORY_LIMIT", limit)
    assert solve.choose_solver(prog) == ("ipm", "Clarabel's dense scaling exceeds the "
                                         "memory limit")
    assert solve.choose_solver(prog, "clarabel") == ("clarabel", "given")
    monkeypatch.setattr(solve, "MEMORY_LIMIT", 0.5 * ipm.memory_estimate(prog))
    assert solve.choose_solver(prog)[0] == "clarabel"  # neither fits: Clarabel's guard says so


def test_memory_estimate_counts_normal_matrix_not_d4():
    """Jensen on 12 states, 3 delays (48-row LMI): Clarabel's estimate grows like d^4, this
    one like m^2 (m unknowns) plus the Kronecker blocks of the largest decision matrix."""
    big = DelaySystem(-np.eye(12), [0.1 * np.eye(12)] * 3, ratios=[1.0, 0.6, 0.3])
    prog = _program_for(big, 1.0, _spec("constant", None, "jensen", None))
    m = 1 + sum(r * (r + 1) // 2 if s else r * c for r, c, s in prog.variables.values())
    need = ipm.memory_estimate(prog)
    assert 8.0 * m * m < need < 0.2 * solve.ipm_memory_estimate(prog)


def test_memory_guard_refuses_with_one_line(ex1, monkeypatch):
    monkeypatch.setattr(solve, "MEMORY_LIMIT", 1e3)
    prog = _program_for(ex1, 1.0, _spec("constant", None, "jensen", None))
    with pytest.raises(SolverError, match=r"CVXOPT-KKT .* would need about .* GB .*refused"):
        ipm.CvxoptKktSolver(prog)
    with pytest.raises(SolverError, match="refused"):
        certify_max_delay(ex1, method="jensen", h_max=5.0, solver="ipm", progress=False)


def test_bad_solver_name(ex1):
    with pytest.raises(InputValueError, match="solver must be one of auto, clarabel, ipm"):
        certify_max_delay(ex1, method="jensen", h_max=5.0, solver="mosek", progress=False)


@pytest.mark.parametrize("method", ["jensen", "bessel-legendre"])
def test_gathered_blocks_equal_kronecker_blocks(two_delays, method, monkeypatch):
    """The entrywise (large-matrix) path of the normal matrix gives the same solve."""
    prog = _program_for(two_delays, 0.8, _spec("constant", None, method, None))
    r0, _v0, t0 = ipm.CvxoptKktSolver(prog).solve(prog.g)
    monkeypatch.setattr(ipm, "KRON_MAX", 0)
    monkeypatch.setattr(ipm, "CHUNK", 7)  # several row chunks
    r1, _v1, t1 = ipm.CvxoptKktSolver(prog).solve(prog.g)
    assert r0.status == r1.status == "optimal"
    assert r0.attempts[0]["iterations"] == r1.attempts[0]["iterations"]
    assert t1 == pytest.approx(t0, rel=1e-7)


def test_ipm_without_cvxopt_is_one_line(ex1, monkeypatch):
    monkeypatch.setattr(ipm, "available", lambda: False)
    prog = _program_for(ex1, 1.0, _spec("constant", None, "jensen", None))
    with pytest.raises(InputValueError, match=r"needs CVXOPT: pip install 'lmicoop\[ipm\]'"):
        solve.choose_solver(prog, "ipm")
    assert solve.choose_solver(prog)[0] == "clarabel"


def test_default_on_small_systems_is_clarabel_and_unrecorded(ex1, capsys):
    """``"auto"`` keeps Clarabel below the threshold; the result is as before (no
    ``solver_choice`` in ``info``), the progress line says what was chosen."""
    from lmicoop import progress

    progress.set_quiet(False)
    try:
        b = certify_max_delay(ex1, method="jensen", h_max=5.0, progress=True)
    finally:
        progress.set_quiet(None)
    assert "solver_choice" not in b.info
    assert {s["solver"] for s in b.steps if s.get("status") != "lifted"} == {"CLARABEL"}
    assert "solver auto -> clarabel (largest LMI 4 rows < 36)" in capsys.readouterr().err
