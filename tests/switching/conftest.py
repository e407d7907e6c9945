"""Shared fixtures of the switching-topology tests (thesis ch. 4-5)."""

from __future__ import annotations

import pytest

from lmicoop.switching.thesis import (
    averaging_counterexamples,
    ch4_signal,
    ch4_thesis_gains,
    ch4_topology,
)


@pytest.fixture(scope="session")
def top4():
    return ch4_topology()


@pytest.fixture(scope="session")
def sig4():
    return ch4_signal()


@pytest.fixture(scope="session")
def thesis_G():
    return ch4_thesis_gains()["G"]


@pytest.fixture(scope="session")
def counterexamples():
    return averaging_counterexamples()


@pytest.fixture(scope="session")
def state_design(top4, sig4):
    from lmicoop.switching.design import design_switching

    return design_switching(top4, sig4, "state", mu=1.5, gains=ch4_thesis_gains("state"))
