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


def _design_fixture(name: str, feedback: str, uncertainty, thesis_gains: bool):
    """A session fixture ``name``: the design of ``prob3`` with ``uncertainty(prob3)`` and the
    thesis's gains (``thesis_gains``) or designed ones."""
    @pytest.fixture(scope="session", name=name)
    def design(prob3):
        gains = {"gains": ch3_thesis_gains(feedback)} if thesis_gains else {}
        return design_robust_corp(prob3, feedback, uncertainty(prob3), **gains)

    return design


def _symmetric_uncertainty(prob):
    return ch3_uncertainty(prob, symmetric=True)


thesis_state = _design_fixture("thesis_state", "state", ch3_uncertainty, True)
thesis_state_sym = _design_fixture("thesis_state_sym", "state", _symmetric_uncertainty, True)
thesis_output = _design_fixture("thesis_output", "output", ch3_uncertainty, True)
thesis_output_cdf = _design_fixture("thesis_output_cdf", "output", ch3_cdf_uncertainty, True)
designed_state = _design_fixture("designed_state", "state", ch3_uncertainty, False)
designed_output = _design_fixture("designed_output", "output", ch3_uncertainty, False)
