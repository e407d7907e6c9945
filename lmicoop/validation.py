"""Input validation with messages in the user's words.

One place for turning user input into float arrays, in the spirit of
scikit-learn's ``check_array`` and python-control's ``_ssmatrix``.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from numbers import Real
from typing import Any

import numpy as np

from .errors import DimensionError, InputValueError

__all__ = ["check_matrix", "check_scalar", "check_options", "Option", "parse_options"]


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


@dataclass(frozen=True)
class Option:
    """One keyword option of a design or bound: its default and what it accepts.

    ``choices`` makes it an enumeration; otherwise a non-``None`` ``low``/``high`` makes it a
    bounded real number (:func:`check_scalar`); with neither the value passes unchecked
    (gains, tuples: the caller validates them).
    """

    default: Any
    low: float | None = None
    high: float | None = None
    strict_low: bool = False
    choices: tuple | None = None
    doc: str = ""

    def parse(self, value, name: str):
        if self.choices is not None:
            if value not in self.choices:
                alts = ", ".join(repr(c) for c in self.choices)
                raise InputValueError(f"{name} must be one of {alts}, got {value!r}")
            return value
        if self.low is not None or self.high is not None:
            return check_scalar(value, name=name, low=self.low, high=self.high,
                                strict_low=self.strict_low)
        return value


def parse_options(given: dict, spec: Mapping[str, Option], *, where: str,
                  renamed: Mapping[str, str] | None = None) -> dict:
    """Validate keyword ``given`` against ``spec`` and fill in the defaults.

    Unknown names are rejected with the list of known ones (:func:`check_options`); a name in
    ``renamed`` (old -> new) is accepted with a :class:`DeprecationWarning`.

    Returns
    -------
    dict
        Every option of ``spec``, parsed.
    """
    given = dict(given)
    for old, new in (renamed or {}).items():
        if old in given:
            warnings.warn(f"{where}: option {old!r} is now called {new!r}", DeprecationWarning,
                          stacklevel=3)
            given.setdefault(new, given.pop(old))
    check_options(given, spec, where=where)
    return {name: (opt.parse(given[name], name) if name in given else opt.default)
            for name, opt in spec.items()}
