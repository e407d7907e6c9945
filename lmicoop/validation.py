"""Input validation with messages in the user's words.

One place for turning user input into float arrays, in the spirit of
scikit-learn's ``check_array`` and python-control's ``_ssmatrix``.
"""

from __future__ import annotations

from collections.abc import Iterable
from numbers import Real

import numpy as np

from .errors import DimensionError, InputValueError

__all__ = ["check_matrix", "check_scalar", "check_options"]


def check_matrix(
    M,
    *,
    name: str,
    shape: tuple[int | None, int | None] | None = None,
    square: bool = False,
    symmetric: bool = False,
    allow_empty: bool = True,
) -> np.ndarray:
    """Return ``M`` as a finite 2-D float array or raise a specific error.

    Parameters
    ----------
    M : array_like
        Scalar, 1-D (read as a row) or 2-D data.
    name : str
        Name used in messages, e.g. ``"agent 2: B"``.
    shape : tuple of (int or None), optional
        Expected ``(rows, cols)``; ``None`` leaves that dimension free.
    square, symmetric : bool
        Extra structural requirements.
    allow_empty : bool
        Whether a dimension may be zero.

    Raises
    ------
    DimensionError
        Wrong number of dimensions, rows or columns.
    InputValueError
        Non-numeric, complex, NaN or infinite entries.
    """
    if M is None:
        raise InputValueError(f"matrix {name} is missing")
    try:
        arr = np.array(M, dtype=complex if np.iscomplexobj(M) else float)
    except (TypeError, ValueError) as exc:
        raise InputValueError(f"matrix {name} is not numeric ({exc})") from None
    if np.iscomplexobj(arr):
        if np.any(arr.imag != 0):
            raise InputValueError(f"matrix {name} has complex entries; lmicoop needs real data")
        arr = arr.real.astype(float)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(1, -1)
    elif arr.ndim != 2:
        raise DimensionError(f"matrix {name} must be 2-D, got {arr.ndim}-D data")
    if not np.all(np.isfinite(arr)):
        bad = "NaN" if np.any(np.isnan(arr)) else "infinite"
        i, j = np.argwhere(~np.isfinite(arr))[0]
        raise InputValueError(f"matrix {name} has a {bad} entry at ({i}, {j})")
    r, c = arr.shape
    if shape is not None:
        er, ec = shape
        if er is not None and r != er:
            raise DimensionError(
                f"matrix {name} has the wrong number of rows; expected {er} instead of {r}"
            )
        if ec is not None and c != ec:
            raise DimensionError(
                f"matrix {name} has the wrong number of columns; expected {ec} instead of {c}"
            )
    if not allow_empty and (r == 0 or c == 0):
        raise DimensionError(f"matrix {name} is empty (shape {r}x{c})")
    if (square or symmetric) and r != c:
        raise DimensionError(f"matrix {name} must be square, got shape {r}x{c}")
    if symmetric and not np.allclose(arr, arr.T, rtol=1e-12, atol=1e-12):
        raise InputValueError(f"matrix {name} must be symmetric")
    arr.setflags(write=False)
    return arr


def check_scalar(
    x,
    *,
    name: str,
    low: float | None = None,
    high: float | None = None,
    strict_low: bool = False,
) -> float:
    """Return ``x`` as a finite float inside the given bounds or raise ``InputValueError``."""
    if isinstance(x, bool) or not isinstance(x, Real | np.floating | np.integer):
        raise InputValueError(f"{name} must be a real number, got {x!r}")
    x = float(x)
    if not np.isfinite(x):
        raise InputValueError(f"{name} must be finite, got {x}")
    if low is not None and (x < low or (strict_low and x == low)):
        rel = ">" if strict_low else ">="
        raise InputValueError(f"{name} must be {rel} {low}, got {x}")
    if high is not None and x > high:
        raise InputValueError(f"{name} must be <= {high}, got {x}")
    return x


def check_options(given: dict, allowed: Iterable[str], *, where: str) -> None:
    """Reject unknown keyword options with the list of the known ones."""
    allowed = set(allowed)
    unknown = sorted(set(given) - allowed)
    if unknown:
        raise InputValueError(
            f"{where}: unknown option(s) {', '.join(unknown)}; known: {', '.join(sorted(allowed))}"
        )
