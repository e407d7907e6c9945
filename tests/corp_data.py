"""Shared ch. 2 data for the tests (Example 2.6)."""

import numpy as np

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

