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


@pytest.fixture(autouse=True, scope="session")
def _quiet_progress():
    """Progress lines (stderr, lmicoop.delay.progress) are silenced in the tests."""
    import os

    old = os.environ.get("LMICOOP_PROGRESS")
    os.environ["LMICOOP_PROGRESS"] = "0"
    yield
    if old is None:
        os.environ.pop("LMICOOP_PROGRESS", None)
    else:
        os.environ["LMICOOP_PROGRESS"] = old
