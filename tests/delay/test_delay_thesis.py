"""Closed-form bounds of Chapters 6 and 7, implemented literally, on Examples 6.5 / 7.4.

Pinned values are *our* computation of the printed formulas; where the thesis
prints another number the test says so (see docs/delay.md, "Thesis numbers").
"""

import math

import numpy as np
import pytest

from lmicoop.delay import closed_forms as T
from lmicoop.errors import InputValueError

ALPHA = (5 - math.sqrt(17)) / 4  # 0.21922..., exact value of alpha/mu for this example


def test_ingredients(thesis):
    assert T.sigma_L(thesis.L) == pytest.approx(3.0)
    assert T.sigma_G(thesis.GC) == pytest.approx(1.0)
    assert T.gamma_star(thesis.S) == 0.0  # skew S: the infimum is 0 (Remark 6.2.2)
    assert T.omega_prop1(4) == 3
    assert T.c0_711(thesis.L) == 5.0
    assert T.eps_d(thesis.S, 1.2, omega=3, gamma=0.0) == pytest.approx(1.0)
    S = np.array([[1.0, 0.0], [0.0, -1.0]])
    assert T.gamma_star(S) == pytest.approx(2.0)


def test_alpha_is_0_2192_mu(thesis):
    """Largest alpha with M^T(Sigma(x)P)+(Sigma(x)P)M <= -alpha mu I: 0.2192 (printed 0.2)."""
    for mu in (0.014, 0.022, 0.06):
        a = T.alpha_lmi(thesis.M(mu), thesis.zeta, thesis.P) / mu
        assert a == pytest.approx(ALPHA, rel=1e-12)
    assert ALPHA == pytest.approx(0.2192, abs=1e-4)


def test_ch7_bounds_reproduce_thesis(thesis):
    b = T.thesis_bounds_ch7(thesis, mu=0.06)
    assert b["mu_star_723"] == pytest.approx(0.0731, abs=5e-5)  # printed 0.0731
    assert b["D_bar_711"] == pytest.approx(0.0106, abs=5e-5)  # printed 0.0106
    assert b["D_bar_711"] == pytest.approx(0.0105566, rel=1e-4)  # ours
    assert b["sigma_M"] == pytest.approx(4.2235583, rel=1e-6)
    # with the printed (rounded) alpha = 0.2 the formula gives less
    assert b["D_bar_711_printed_alpha"] == pytest.approx(0.0075382, rel=1e-4)


def test_ch7_formula_guards():
    with pytest.raises(InputValueError):  # mu above mu* = alpha/(2 + sigma_G)
        T.D_bar_711(alpha=0.2, mu=0.1, sigma_G=1, c0=5, zeta_max=1 / 3, lambda_max_P=1.5,
                    sigma_M=4)
    with pytest.raises(InputValueError):
        T.mu_star_723(alpha=-1, sigma_G=1)


def test_ch6_case1_tau_1_2(thesis):
    """tau1 = tau2 = 1.2, mu = 0.014: printed bound 0.0147."""
    b = T.thesis_bounds_ch6(thesis, tau1=1.2, tau2=1.2, mu=0.014)
    # literal (6.23) with alpha computed at mu = 0.014
    assert b["mu_bar_623"] == pytest.approx(0.0150667, rel=1e-5)
    # (6.33) with alpha = a mu: a/(lambda zeta (4 + tau^2 (sigma_L + sigma_G)^2))
    assert b["mu_bar_633"] == pytest.approx(ALPHA / (0.5 * (4 + 16 * 1.44)), rel=1e-10)
    assert b["mu_bar_633"] == pytest.approx(0.0162148, rel=1e-5)
    # the printed 0.0147 = 0.1/(1 + 4 tau^2) is (6.33) with the rounded a = 0.2
    assert b["mu_bar_633_printed_alpha"] == pytest.approx(0.1 / (1 + 4 * 1.44), rel=1e-12)
    assert b["mu_bar_633_printed_alpha"] == pytest.approx(0.0147, abs=1e-4)
    # (6.43) reduces to (6.23) when tau1 = tau2 (stated after (6.45))
    assert b["mu_bar_643"] == pytest.approx(b["mu_bar_623"], rel=1e-12)


def test_ch6_case2_disagrees_with_printed_0_029(thesis):
    """tau1 = 0.8, tau2 = 1.2: printed (6.59) 0.1/(1 + 1.5 tau1^2 + tau2^2) = 0.029.

    (6.45)/(6.46) give 4 + (sigma_L + sigma_G)(tau1^2 sigma_L + tau2^2 sigma_G)
    = 4 + 4 (3 tau1^2 + tau2^2), i.e. 0.1/(1 + 3 tau1^2 + tau2^2) with a = 0.2:
    the printed coefficient 1.5 of tau1^2 should be 3.
    """
    b = T.thesis_bounds_ch6(thesis, tau1=0.8, tau2=1.2, mu=0.022)
    printed = 0.1 / (1 + 1.5 * 0.64 + 1.44)
    assert printed == pytest.approx(0.029, abs=5e-4)
    assert b["mu_bar_645_printed_alpha"] == pytest.approx(0.1 / (1 + 3 * 0.64 + 1.44), rel=1e-12)
    assert b["mu_bar_645_printed_alpha"] == pytest.approx(0.0229358, rel=1e-5)
    assert b["mu_bar_645"] == pytest.approx(0.0251403, rel=1e-5)
    assert b["mu_bar_643"] == pytest.approx(0.0235178, rel=1e-5)  # literal (6.43) at mu = 0.022
    assert b["mu_bar_646"] == pytest.approx(b["mu_bar_643"], rel=1e-12)  # gamma* = 0
    assert b["mu_bar_645_printed_alpha"] < printed
    # the thesis's mu = 0.022 is below every formula value
    assert 0.022 < min(b["mu_bar_643"], b["mu_bar_645"], b["mu_bar_645_printed_alpha"])


def test_formulas_literal_values():
    assert T.mu_bar_623(alpha=1, lambda_max_P=1, zeta_max=1, eps_d=1, tau=0, sigma_L=0,
                        sigma_G=0, omega=0, gamma_star=0) == pytest.approx(0.5)
    assert T.mu_bar_646(alpha=4, lambda_max_P=1, zeta_max=1, tau1=0, tau2=0, sigma_L=1,
                        sigma_G=1) == pytest.approx(1.0)
    assert T.mu_bar_643(alpha=4, lambda_max_P=1, zeta_max=1, eps_d=1, tau1=1, tau2=1,
                        sigma_L=1, sigma_G=0, omega=0, gamma_star=0) == pytest.approx(
        math.sqrt(4 / 5))
    with pytest.raises(InputValueError):
        T.mu_bar_623(alpha=0, lambda_max_P=1, zeta_max=1, eps_d=1, tau=1, sigma_L=1,
                     sigma_G=1, omega=0, gamma_star=0)
