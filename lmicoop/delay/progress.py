"""Progress lines for long delay computations: one line per step, with the elapsed time.

Lines go to stderr (never stdout, which carries results) as ``lmicoop: <label>: <message>
[<elapsed> s]``.  They are on by default; ``LMICOOP_PROGRESS=0`` in the environment, or
``progress=False`` where a function takes it, silences them (the test suite does).
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["Progress", "progress_enabled"]

#: environment variable: ``0`` / ``false`` / ``no`` / ``off`` silences progress lines
ENV = "LMICOOP_PROGRESS"


def progress_enabled(flag: bool | None = None) -> bool:
    """``flag`` when given, else the environment default (on unless ``LMICOOP_PROGRESS=0``)."""
    if flag is not None:
        return bool(flag)
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off", "")


class Progress:
    """Prints ``lmicoop: label: message [elapsed s]`` to stderr when enabled."""

    def __init__(self, label: str, enabled: bool | None = None):
        self.label = label
        self.enabled = progress_enabled(enabled)
        self.t0 = time.perf_counter()

    @property
    def elapsed(self) -> float:
        """Seconds since this object was made."""
        return time.perf_counter() - self.t0

    def __call__(self, message: str) -> None:
        if self.enabled:
            print(f"lmicoop: {self.label}: {message} [{self.elapsed:.1f} s]", file=sys.stderr,
                  flush=True)
