import pytest

import lmicoop as lc


@pytest.fixture
def ch2():
    return lc.examples.ch2_problem()


@pytest.fixture(scope="session")
def ch2_state_design():
    return lc.design_corp(lc.examples.ch2_problem(), feedback="state")


@pytest.fixture(scope="session")
def ch2_output_design():
    return lc.design_corp(lc.examples.ch2_problem(), feedback="output")
