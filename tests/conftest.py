import numpy as np
import pytest

import lmicoop as lc

S_CH2 = np.array([[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 0, -2], [0, 0, 2, 0]], dtype=float)
A2 = np.array([[0, 1], [0, 0]], dtype=float)
B2 = np.array([[0], [1]], dtype=float)
C2 = np.array([[1, 0]], dtype=float)
E2 = np.array([[0, 0, 0, 0], [1, 0, 1, 0]], dtype=float)
F2 = np.array([[0, 1, 0, 1]], dtype=float)
CW1 = np.hstack([np.eye(2), np.zeros((2, 2))])
CW2 = np.hstack([np.zeros((2, 2)), np.eye(2)])
L_CH2 = np.array([[0, 0, 0, 0, 0], [-1, 2, -1, 0, 0], [-1, 0, 2, -1, 0], [0, -1, 0, 1, 0],
                  [0, 0, 0, -1, 1]], dtype=float)


def make_agent(Cw=None, **kw):
    args = dict(A=A2, B=B2, C=C2, D=0, E=E2, F=F2, Cw=Cw, Cx=[[1, 0]])
    args.update(kw)
    return lc.Agent(**args)


def ch2_agents():
    return [make_agent(CW1), make_agent(CW2), make_agent(None), make_agent(None)]


@pytest.fixture
def ch2():
    return lc.examples.ch2_problem()


@pytest.fixture(scope="session")
def ch2_state_design():
    return lc.design_corp(lc.examples.ch2_problem(), feedback="state")


@pytest.fixture(scope="session")
def ch2_output_design():
    return lc.design_corp(lc.examples.ch2_problem(), feedback="output")
