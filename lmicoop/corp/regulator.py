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
    p = C.shape[0]
    # power-of-two balancing of x, u, e and w: the linear system below is then well
    # scaled whatever the units (an entry 1e8 in A no longer drowns the others)
    from .numerics import balance_exponents

    ix, iu, ie, iw = (np.arange(n), n + np.arange(m), n + m + np.arange(p),
                      n + m + p + np.arange(q))
    sc = balance_exponents([(A - np.diag(np.diag(A)), ix, ix), (B, ix, iu), (C, ie, ix),
                            (D, ie, iu), (E, ix, iw), (F, ie, iw),
                            (S - np.diag(np.diag(S)), iw, iw)], n + m + p + q)
    dx, du, de, dw = sc[ix], sc[iu], sc[ie], sc[iw]

    def scl(M, r, c):
        return np.ldexp(np.asarray(M, float), c[None, :] - r[:, None])

    As, Bs, Cs, Ds = scl(A, dx, dx), scl(B, dx, du), scl(C, de, dx), scl(D, de, du)
    Es, Fs, Ss = scl(E, dx, dw), scl(F, de, dw), scl(S, dw, dw)
    Iq = np.eye(q)
    top = np.hstack([np.kron(Ss.T, np.eye(n)) - np.kron(Iq, As), -np.kron(Iq, Bs)])
    bot = np.hstack([np.kron(Iq, Cs), np.kron(Iq, Ds)])
    M = np.vstack([top, bot])
    rhs = np.concatenate([Es.flatten(order="F"), -Fs.flatten(order="F")])
    sol, _, rank, _ = np.linalg.lstsq(M, rhs, rcond=None)
    Xs = sol[: n * q].reshape((n, q), order="F")
    Us = sol[n * q:].reshape((m, q), order="F")
    # relative residual in the balanced coordinates decides solvability
    r1 = Xs @ Ss - As @ Xs - Bs @ Us - Es
    r2 = Cs @ Xs + Ds @ Us + Fs
    res_s = float(np.sqrt(np.sum(r1**2) + np.sum(r2**2)))
    scale = max(float(np.linalg.norm(rhs)), float(np.linalg.norm(M, 2)) *
                float(np.linalg.norm(sol)), 1e-300)
    # back to the original coordinates: X = Tx Xs Tw^{-1}, U = Tu Us Tw^{-1}
    X = np.ldexp(Xs, dx[:, None] - dw[None, :])
    U = np.ldexp(Us, du[:, None] - dw[None, :])
    res = regulator_residual(agent, S, X, U)
    if not res_s <= tol * scale:
        raise AssumptionError(
            f"{who}: the regulator equations (2.3) have no solution (relative residual "
            f"{res_s / scale:.3g}); check Assumption 2.3.3 (a transmission zero at an "
            "eigenvalue of S)"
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
