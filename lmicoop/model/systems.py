"""Leader (exosystem) and follower agents, eqs. (2.1)-(2.2) and (2.22)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DimensionError, InputValueError
from ..validation import check_matrix

__all__ = ["Exosystem", "Agent"]


@dataclass(frozen=True, eq=False)
class Exosystem:
    """Leader ``w' = S w`` (eq. (2.2)).

    Parameters
    ----------
    S : array_like, shape (q, q)
        Exosystem matrix.  Assumption 2.3.1 (spectrum on the imaginary axis) is
        checked by :func:`lmicoop.check`, not here.
    """

    S: np.ndarray

    def __post_init__(self):
        object.__setattr__(
            self, "S", check_matrix(self.S, name="S", square=True, allow_empty=False)
        )

    @property
    def q(self) -> int:
        """Dimension of the exosystem state ``w``."""
        return self.S.shape[0]


@dataclass(frozen=True, eq=False)
class Agent:
    """Follower agent of eq. (2.1), with optional measured output (2.22).

    ``x' = A x + B u + E w``, ``e = C x + D u + F w``, ``y_m = Cw w``, ``y = Cx x``.

    Parameters
    ----------
    A, B, C, D, E, F : array_like
        Shapes ``n x n``, ``n x m``, ``p x n``, ``p x m``, ``n x q``, ``p x q``.
        ``D`` may be given as the scalar 0.
    Cw : array_like or None
        Leader measurement ``p_i x q``; ``None`` or a zero matrix means the agent
        measures nothing of the leader (a passive agent or an active relay).
    Cx : array_like or None
        Measured output for output feedback (2.22); ``None`` means the state is
        not measured through ``Cx`` (state feedback only).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    E: np.ndarray
    F: np.ndarray
    Cw: np.ndarray | None = None
    Cx: np.ndarray | None = None
    name: str = "agent"

    def __post_init__(self):
        nm = self.name
        A = check_matrix(self.A, name=f"{nm}: A", square=True, allow_empty=False)
        n = A.shape[0]
        B = self.B
        if np.ndim(B) == 1:  # a 1-D B is a single input column
            B = np.reshape(B, (-1, 1))
        B = check_matrix(B, name=f"{nm}: B", shape=(n, None), allow_empty=False)
        m = B.shape[1]
        C = check_matrix(self.C, name=f"{nm}: C", shape=(None, n), allow_empty=False)
        p = C.shape[0]
        D = self.D
        if np.isscalar(D) and float(D) == 0.0:
            D = np.zeros((p, m))
        D = check_matrix(D, name=f"{nm}: D", shape=(p, m))
        E = check_matrix(self.E, name=f"{nm}: E", shape=(n, None), allow_empty=False)
        q = E.shape[1]
        F = check_matrix(self.F, name=f"{nm}: F", shape=(p, q))
        Cw = self.Cw
        if Cw is None or (np.isscalar(Cw) and float(Cw) == 0.0):
            Cw = np.zeros((0, q))
        Cw = check_matrix(Cw, name=f"{nm}: Cw", shape=(None, q))
        Cx = self.Cx
        if Cx is not None:
            Cx = check_matrix(Cx, name=f"{nm}: Cx", shape=(None, n), allow_empty=False)
        for key, val in dict(A=A, B=B, C=C, D=D, E=E, F=F, Cw=Cw, Cx=Cx).items():
            object.__setattr__(self, key, val)

    # dimensions -------------------------------------------------------------
    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Input dimension."""
        return self.B.shape[1]

    @property
    def p(self) -> int:
        """Regulated-output dimension."""
        return self.C.shape[0]

    @property
    def q(self) -> int:
        """Exosystem dimension seen by this agent."""
        return self.E.shape[1]

    @property
    def measures_leader(self) -> bool:
        """True when ``Cw`` is not identically zero."""
        return self.Cw.size > 0 and bool(np.any(self.Cw != 0))

    @classmethod
    def from_statespace(cls, sys, *, E, F, Cw=None, Cx=None, name: str = "agent") -> Agent:
        """Build an agent from a python-control ``StateSpace`` ``(A, B, C, D)``.

        The state-space output is taken as the regulated output ``e`` (without the
        ``F w`` term); ``E``, ``F``, ``Cw`` and ``Cx`` are given separately.
        """
        try:
            import control
        except ImportError as exc:  # pragma: no cover - control is a dependency
            raise InputValueError("python-control is needed for from_statespace") from exc
        if not isinstance(sys, control.StateSpace):
            raise InputValueError(
                f"from_statespace needs a control.StateSpace, got {type(sys).__name__}"
            )
        if sys.isdtime(strict=True):
            raise DimensionError("from_statespace needs a continuous-time system (dt = 0)")
        return cls(A=sys.A, B=sys.B, C=sys.C, D=sys.D, E=E, F=F, Cw=Cw, Cx=Cx, name=name)

    def to_statespace(self):
        """The agent's ``(A, B, C, D)`` as a python-control ``StateSpace``."""
        import control

        return control.ss(self.A, self.B, self.C, self.D)
