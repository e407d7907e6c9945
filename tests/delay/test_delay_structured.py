"""Agent-block-diagonal LK certificates (issue 13, item 2) and the memory guard."""

import numpy as np
import pytest
from scipy.linalg import block_diag

import lmicoop.delay as dl
from lmicoop.delay import solve
from lmicoop.delay.lk import delay_lmi_program
from lmicoop.delay.structured import certify_max_delay_structured
from lmicoop.errors import DimensionError, InputValueError, SolverError

S = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]], dtype=float)


@pytest.fixture(scope="module")
def hetero3():
    """Thesis ch. 7 measurement split on the directed 3-ring, one common delay."""
    L = np.array([[1, 0, -1], [-1, 1, 0], [0, -1, 1]], dtype=float)
    P = [np.diag([1.0, 1, 0, 0]), np.diag([0.0, 0, 1, 1]), np.zeros((4, 4))]
    A1 = -0.06 * (np.kron(L, np.eye(4)) + block_diag(*P))
    return dl.DelaySystem(np.kron(np.eye(3), S), [A1], name="hetero ring 3")


def test_block_diagonal_certificate_verifies(hetero3):
    b = certify_max_delay_structured(hetero3, 4, solver="CLARABEL", rtol=5e-2)
    assert b.certified and b.value < dl.exact_delay_margin(hetero3)
    cert = b.certificate
    assert cert.kind == "delay-max-h" and cert.verify(mode="exact").ok
    P = cert.matrix("P")
    for i in range(3):  # only agent-diagonal blocks are nonzero
        for j in range(3):
            if i != j:
                assert not P[4 * i:4 * i + 4, 4 * j:4 * j + 4].any()
    assert "agent-block-diagonal" in cert.problem["search"]["structure"]
    full = dl.certify_max_delay(hetero3, method="jensen", rtol=5e-2)
    assert b.value <= full.value * (1 + 5e-2)


def test_structured_bad_input(hetero3):
    with pytest.raises(DimensionError):
        certify_max_delay_structured(hetero3, 5)
    with pytest.raises(InputValueError, match="solver"):
        certify_max_delay_structured(hetero3, 4, solver="MOSEK")
    with pytest.raises(InputValueError, match="h_maxx"):  # a search keyword misspelt
        certify_max_delay_structured(hetero3, 4, h_maxx=1.0)


def test_memory_guard_refuses_with_a_message(hetero3, monkeypatch):
    prog = delay_lmi_program(hetero3, 0.1, method="bessel-legendre", order=2)
    need = solve.ipm_memory_estimate(prog)
    assert need > 0
    monkeypatch.setattr(solve, "MEMORY_LIMIT", need / 2)
    with pytest.raises(SolverError, match="refused"):
        solve._PartSolver(prog)
