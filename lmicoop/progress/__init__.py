"""Progress lines for anything that runs over a few seconds (examples, long designs).

One line per step, with the elapsed time, on standard error, so that standard output keeps
only the report and its one summary line::

    from lmicoop.progress import Progress
    prog = Progress("ch6")
    prog.step("exact gain margin, case 1")     # lmicoop ch6 [   0.0 s] exact gain margin, case 1

Silenced by ``lmicoop --quiet`` (:func:`set_quiet`) or the environment variable
``LMICOOP_QUIET=1`` (the test suite sets it). Design functions stay silent unless a caller
passes them a :class:`Progress` (they never print on their own).

A package rather than a root module to keep the package root small (``tests/test_layout.py``).
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["Progress", "set_quiet", "quiet"]

_QUIET: bool | None = None


def set_quiet(value: bool | None) -> None:
    """Force progress off (True) or on (False); None: follow ``LMICOOP_QUIET``."""
    global _QUIET
    _QUIET = value


def quiet() -> bool:
    """Whether progress lines are silenced now."""
    if _QUIET is not None:
        return _QUIET
    return os.environ.get("LMICOOP_QUIET", "").strip() not in ("", "0", "false", "no")


class Progress:
    """Elapsed-time progress lines of one task, to standard error.

    Parameters
    ----------
    title : str
        Shown in every line (e.g. ``"ch6"`` or ``"design ch3.yaml"``).
    stream : file, optional
        Default ``sys.stderr`` (looked up at each line, so pytest's capture works).
    """

    def __init__(self, title: str, *, stream=None):
        self.title = title
        self.stream = stream
        self.t0 = time.perf_counter()
        self.lines = 0

    @property
    def elapsed(self) -> float:
        """Seconds since the task started."""
        return time.perf_counter() - self.t0

    def step(self, message: str) -> None:
        """Print ``lmicoop TITLE [elapsed] message`` (unless silenced)."""
        if quiet():
            return
        out = self.stream or sys.stderr
        print(f"lmicoop {self.title} [{self.elapsed:7.1f} s] {message}", file=out, flush=True)
        self.lines += 1


def null() -> Progress:
    """A progress that never prints (the default of functions that accept one)."""
    p = Progress("")
    p.step = lambda message: None  # type: ignore[method-assign]
    return p
