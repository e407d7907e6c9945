"""Synthesis pieces against the numbers of Section 2.6 (and where the thesis is wrong)."""

import numpy as np
import pytest
from corp_data import A2, B2

import lmicoop as lc
from lmicoop import sdp
from lmicoop.corp.observer import (
    averaged_matrix,
    design_observer,
    observer_error_matrix,
    thesis_averaged_matrix,
)
from lmicoop.corp.regulator import feedforward_gain, solve_regulator
from lmicoop.corp.stabilize import observer_gain, spectral_abscissa, state_feedback_gain
from lmicoop.corp.thesis import ch2_reproduction


def _sorted(ev):
    return sorted(np.round(ev, 9), key=lambda z: (z.real, z.imag))


def test_K2_reproduces_thesis(ch2):
    rep = ch2_reproduction()
    for K2 in rep["K2"]:
        np.testing.assert_allclose(K2, [[-5, -7, -9, -4]], atol=1e-10)


def test_eigenvalues_of_R_as_printed_and_corrected():
    rep = ch2_reproduction()
    # thesis: "eigenvalues of R placed at -0.33 +- 3j, -0.33 +- 6j" -- reproduced with R = l S - ...
    want = [-1 / 3 + 3j, -1 / 3 - 3j, -1 / 3 + 6j, -1 / 3 - 6j]
    np.testing.assert_allclose(_sorted(rep["eig_R_printed"]), _sorted(want), atol=1e-9)
    # the consensus-subspace argument of Lemma 2.4.3 gives R = S - ... (sum zeta_i = 1):
    corrected = [-1 / 3 + 1j, -1 / 3 - 1j, -1 / 3 + 2j, -1 / 3 - 2j]
    np.testing.assert_allclose(_sorted(rep["eig_R_corrected"]), _sorted(corrected), atol=1e-9)


def test_corrected_R_is_the_consensus_restriction(ch2):
    """v^T (Sigma kron P) M (1 kron v) restricted to consensus equals P R: why l S is a misprint."""
    G = [np.array([[1, 0], [0, 1], [1, 0], [0, 0]]), np.array([[0, 0], [0, 0], [1, 0], [0, 1]]),
         np.zeros((4, 0)), np.zeros((4, 0))]
    M = observer_error_matrix(ch2, G, 1.0)[:12, :12]  # active block
    one = np.kron(np.ones((3, 1)), np.eye(4))
    Sig = np.kron(np.diag(ch2.zeta), np.eye(4))
    restricted = one.T @ Sig @ M @ one
    np.testing.assert_allclose(restricted, averaged_matrix(ch2, G, 1.0), atol=1e-12)
    assert not np.allclose(restricted, thesis_averaged_matrix(ch2, G, 1.0))


def test_thesis_P_fails_lemma_for_agent_1(ch2):
    """With P = 1.5 I, P rho_1 + rho_1^T P has a positive eigenvalue 1.5 (sqrt 2 - 1)."""
    G1 = np.array([[1, 0], [0, 1], [1, 0], [0, 0]], dtype=float)
    rho = ch2.S - G1 @ ch2.agent(1).Cw
    F = 1.5 * (rho + rho.T)
    assert np.max(np.linalg.eigvalsh(F)) == pytest.approx(1.5 * (np.sqrt(2) - 1), rel=1e-12)


def test_state_feedback_and_observer_gains_with_decay():
    K = state_feedback_gain(A2, B2, decay=1.0)
    assert spectral_abscissa(A2 + B2 @ K) <= -1.0 + 1e-6
    H = observer_gain(A2, np.array([[1.0, 0]]), decay=2.0)
    assert H.shape == (2, 1) and spectral_abscissa(A2 + H @ np.array([[1.0, 0]])) <= -2 + 1e-6


def test_infeasible_state_feedback_lmi_is_reported():
    A = np.array([[1.0, 0], [0, 0]])
    with pytest.raises(lc.InfeasibleError, match="infeasible"):
        state_feedback_gain(A, B2, decay=1.0)


def test_solver_failure_is_reported(monkeypatch):
    def broken(*a, **k):
        return sdp.SolveResult("error", {}, None, "CLARABEL",
                               [{"solver": "CLARABEL", "status": "solver error: boom"}])

    monkeypatch.setattr(sdp, "solve", broken)
    with pytest.raises(lc.SolverError, match="no solver returned an optimal solution"):
        state_feedback_gain(A2, B2)


def test_regulator_solution_and_missing_solution(ch2):
    sol = solve_regulator(ch2.agent(1), ch2.S)
    assert sol.unique and sol.residual < 1e-12
    np.testing.assert_allclose(feedforward_gain(sol, np.array([[-8.0, -4]])), [[-5, -7, -9, -4]],
                               atol=1e-12)
    # transmission zero at s = +-j (an eigenvalue of S): no solution
    A = np.array([[0, 1, 0], [0, 0, 1], [0, 0, 0]], dtype=float)
    ag = lc.Agent(A=A, B=[[0], [0], [1]], C=[[1, 0, 1]], D=0, E=np.zeros((3, 4)),
                  F=[[1, 0, 0, 0]])
    with pytest.raises(lc.AssumptionError, match="regulator equations"):
        solve_regulator(ag, ch2.S)


def test_designed_observer_makes_network_error_hurwitz(ch2):
    od = design_observer(ch2, mu=1.0)
    R = averaged_matrix(ch2, od.G, 1.0)
    assert spectral_abscissa(R) < 0
    assert spectral_abscissa(observer_error_matrix(ch2, od.G, 1.0)) < 0
    assert np.min(np.linalg.eigvalsh(od.P)) >= 1 - 1e-6


def test_bisect_treats_unknown_as_not_verified():
    calls = []

    def test(x):
        calls.append(x)
        if x <= 1.0:
            return True, x
        return (None if x < 2 else False), None

    res = sdp.bisect(test, 0.0, 4.0, rtol=1e-3)
    assert res.best <= 1.0 and res.best > 0.99
    assert all(s["verdict"] is not True or s["x"] <= 1.0 for s in res.steps)
