import os

import pytest

import lmicoop as lc

# progress lines (lmicoop.progress) go to stderr; the CLI tests count stderr lines
os.environ.setdefault("LMICOOP_QUIET", "1")


@pytest.fixture
def ch2():
    return lc.examples.ch2_problem()


@pytest.fixture(scope="session")
def ch2_state_design():
    return lc.design_corp(lc.examples.ch2_problem(), feedback="state")


@pytest.fixture(scope="session")
def ch2_output_design():
    return lc.design_corp(lc.examples.ch2_problem(), feedback="output")


# ---------------------------------------------------------------- slow tests
def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", default=False,
                     help="also run tests marked slow (minutes each; LMICOOP_RUN_SLOW=1)")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: minutes-long end-to-end test, skipped unless "
                                       "--run-slow or LMICOOP_RUN_SLOW=1")


def pytest_collection_modifyitems(config, items):
    import os

    if config.getoption("--run-slow") or os.environ.get("LMICOOP_RUN_SLOW") == "1":
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow or LMICOOP_RUN_SLOW=1")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)

