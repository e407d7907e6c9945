"""Regulator equations (2.3) and the feedforward gain (2.9)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import AssumptionError
from ..model.systems import Agent

__all__ = ["RegulatorSolution", "solve_regulator", "feedforward_gain"]


@dataclass(frozen=True)
class RegulatorSolution:
    """Solution ``(X, U)`` of ``X S = A X + B U + E``, ``0 = C X + D U + F`` (eq. (2.3)).

    Attributes
    ----------
    X, U : ndarray
    residual : float
        Frobenius norm of the stacked residual of both equations.
    unique : bool
        True when the solution is unique (square, full-rank linear system).
    """

    X: np.ndarray
    U: np.ndarray
    residual: float
    unique: bool


def solve_regulator(agent: Agent, S: np.ndarray, *, tol: float = 1e-8, who: str = "agent"
                    ) -> RegulatorSolution:
    """Solve the regulator equations (2.3) for one agent.

    The equations are vectorised, ``(S^T kron I - I kron A) vec X - (I kron B) vec U = vec E``
    and ``(I kron C) vec X + (I kron D) vec U = -vec F``, and solved by least squares.
    By Remark 2.3.2 the solution exists and is unique for every ``E, F`` iff the rank
    condition of Assumption 2.3.3 holds; here solvability is decided by the residual.

    Raises
    ------
    AssumptionError
        When no solution exists (relative residual above ``tol``): typically a
        transmission zero of ``(A, B, C, D)`` at an eigenvalue of ``S``.
    """
    A, B, C, D, E, F = agent.A, agent.B, agent.C, agent.D, agent.E, agent.F
    n, m, q = agent.n, agent.m, S.shape[0]
    Iq = np.eye(q)
    top = np.hstack([np.kron(S.T, np.eye(n)) - np.kron(Iq, A), -np.kron(Iq, B)])
    bot = np.hstack([np.kron(Iq, C), np.kron(Iq, D)])
    M = np.vstack([top, bot])
    rhs = np.concatenate([E.flatten(order="F"), -F.flatten(order="F")])
    sol, _, rank, _ = np.linalg.lstsq(M, rhs, rcond=None)
    X = sol[: n * q].reshape((n, q), order="F")
    U = sol[n * q:].reshape((m, q), order="F")
    res = regulator_residual(agent, S, X, U)
    scale = max(1.0, float(np.linalg.norm(rhs)))
    if res > tol * scale:
        raise AssumptionError(
            f"{who}: the regulator equations (2.3) have no solution (residual {res:.3g}); "
            "check Assumption 2.3.3 (a transmission zero at an eigenvalue of S)"
        )
    return RegulatorSolution(X, U, res, unique=(rank == M.shape[1] == M.shape[0]))


def regulator_residual(agent: Agent, S, X, U) -> float:
    """Frobenius norm of the residual of (2.3)."""
    r1 = X @ S - agent.A @ X - agent.B @ U - agent.E
    r2 = agent.C @ X + agent.D @ U + agent.F
    return float(np.sqrt(np.sum(r1**2) + np.sum(r2**2)))


def feedforward_gain(sol: RegulatorSolution, K1: np.ndarray) -> np.ndarray:
    """``K2 = U - K1 X`` (eq. (2.9))."""
    return sol.U - K1 @ sol.X
