"""Residual error (3.26) with uncertain C, D, F and the simulated closed loops."""

import numpy as np
import pytest

import lmicoop as lc
from lmicoop.corp.regulator import solve_regulator
from lmicoop.robust.simulate import residual_match, simulate_robust
from lmicoop.robust.thesis import THESIS_RESIDUALS, best_norm, ch3_perturbation, residual_table

# OUR values (w(0) = (1, 1, 1, 1)); the thesis prints 0.789, 1.4, 1.913, 2.367
PEAK = [0.806826, 1.408455, 1.893037, 2.306701]


def test_residual_coefficients_and_norms(thesis_output_cdf):
    d = thesis_output_cdf
    R = [r.R.ravel() for r in d.residuals]
    np.testing.assert_allclose(R[0], [-0.0848485, 0.1833333, -0.0696970, 0.4106061], atol=1e-6)
    np.testing.assert_allclose(R[1], [-0.152381, 0.342857, -0.104762, 0.7], atol=1e-6)
    rows = residual_table(d)
    np.testing.assert_allclose([r["norms"]["peak"] for r in rows], PEAK, rtol=2e-5)
    np.testing.assert_allclose([r["norms"]["coef_inf"] for r in rows],
                               [0.748485, 1.3, 1.748077, 2.139683], rtol=1e-5)
    nm, err = best_norm(rows)
    assert nm == "peak" and 0.02 < err < 0.03  # closest, yet not a reproduction
    assert [r["thesis"] for r in rows] == list(THESIS_RESIDUALS)
    for k in range(4):
        assert d.verification[f"regulator_{k + 1}"].holds


def test_residual_is_dD_U_plus_dF_of_the_perturbed_plant(thesis_output_cdf, prob3):
    # the internal model forces C* X + D U + F = 0 (nominal D, F: the controller's), so
    # R = dD U + dF with (X, U) solving the regulator equations of the perturbed plant
    for i, res in enumerate(thesis_output_cdf.residuals, start=1):
        a, dl = prob3.agent(i), ch3_perturbation(i, cdf=True)
        ag = lc.Agent(A=a.A + dl["A"], B=a.B + dl["B"], C=a.C + dl["C"], D=a.D,
                      E=a.E + dl["E"], F=a.F)
        sol = solve_regulator(ag, prob3.S)
        np.testing.assert_allclose(res.R, dl["D"] @ sol.U + dl["F"], atol=1e-10)


def test_residual_independent_of_gains(thesis_output_cdf, prob3):
    from lmicoop.robust.design import design_robust_corp
    from lmicoop.robust.thesis import ch3_cdf_uncertainty

    d = design_robust_corp(prob3, "output", ch3_cdf_uncertainty(prob3), eps_range=(0.0, 3.0))
    for k in (0, 1):  # designed gains keep agents 1, 2 stable under this perturbation
        np.testing.assert_allclose(d.residuals[k].R, thesis_output_cdf.residuals[k].R,
                                   atol=1e-9)


def test_simulated_residual_matches_within_1_percent(thesis_output_cdf):
    m = residual_match(thesis_output_cdf)
    assert m.ok and max(m.relative_error) < 1e-4 and max(m.deviation) < 1e-3
    np.testing.assert_allclose(m.computed, PEAK, rtol=1e-3)


def test_perturbed_loops_regulate_without_cdf(thesis_state, thesis_output):
    for d in (thesis_state, thesis_output):
        assert all(np.allclose(r.R, 0, atol=1e-12) for r in d.residuals)
        tr = simulate_robust(d, perturbation="given", t_final=600.0, dt=0.05)
        assert np.max(np.abs(tr.e[-1])) < 1e-3 * np.max(np.abs(tr.e))
        assert np.max(np.abs(tr.eta_error[-1])) < 1e-10


def test_simulate_rejects_bad_perturbation(thesis_output):
    with pytest.raises(lc.InputValueError):
        simulate_robust(thesis_output, perturbation="random")
    with pytest.raises(lc.InputValueError):
        simulate_robust(thesis_output, perturbation=[{"A": np.zeros((3, 3))}] * 4)
