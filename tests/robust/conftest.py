"""Shared designs of Example 3.6 (built once per session: each takes ~1-2 s)."""

import pytest

from lmicoop.robust.design import design_robust_corp
from lmicoop.robust.thesis import (
    ch3_cdf_uncertainty,
    ch3_problem,
    ch3_thesis_gains,
    ch3_uncertainty,
)


@pytest.fixture(scope="session")
def prob3():
    return ch3_problem()


@pytest.fixture(scope="session")
def thesis_state(prob3):
    return design_robust_corp(prob3, "state", ch3_uncertainty(prob3),
                              gains=ch3_thesis_gains("state"))


@pytest.fixture(scope="session")
def thesis_state_sym(prob3):
    return design_robust_corp(prob3, "state", ch3_uncertainty(prob3, symmetric=True),
                              gains=ch3_thesis_gains("state"))


@pytest.fixture(scope="session")
def thesis_output(prob3):
    return design_robust_corp(prob3, "output", ch3_uncertainty(prob3),
                              gains=ch3_thesis_gains("output"))


@pytest.fixture(scope="session")
def thesis_output_cdf(prob3):
    return design_robust_corp(prob3, "output", ch3_cdf_uncertainty(prob3),
                              gains=ch3_thesis_gains("output"))


@pytest.fixture(scope="session")
def designed_state(prob3):
    return design_robust_corp(prob3, "state", ch3_uncertainty(prob3))


@pytest.fixture(scope="session")
def designed_output(prob3):
    return design_robust_corp(prob3, "output", ch3_uncertainty(prob3))
