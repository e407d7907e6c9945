"""Progress lines of the delay searches, printed through the kernel's :mod:`lmicoop.progress`.

One line per step with the elapsed time on stderr (never stdout, which carries results):
``lmicoop <label> [elapsed s] <message>``.  A delay function's ``progress=`` is ``None``
(default: on, unless silenced), ``True`` / ``False``, a caller's
:class:`lmicoop.progress.Progress` (the CLI passes one; its lines carry this label), or a
calling delay function's :class:`Progress` (its setting and its line).
``lmicoop --quiet`` / ``LMICOOP_QUIET=1`` (the test suite sets it) silence every line.
Unlike the kernel's design functions, the delay searches speak by default: they are the ones
that run for minutes (issue 13: "a default must ... show progress").
"""

from __future__ import annotations

from ..progress import Progress as KernelProgress
from ..progress import quiet

__all__ = ["Progress", "progress_enabled"]


def progress_enabled(flag=None) -> bool:
    """Whether lines are printed: ``flag`` when a bool, on for a kernel Progress, a delay
    :class:`Progress`'s own setting, else the kernel's default (on unless ``--quiet`` /
    ``LMICOOP_QUIET``)."""
    if isinstance(flag, KernelProgress):
        return not quiet()
    if isinstance(flag, Progress):
        return flag.enabled and not quiet()
    if flag is not None:
        return bool(flag) and not quiet()
    return not quiet()


class Progress:
    """``progress(message)`` prints one kernel progress line (when enabled)."""

    def __init__(self, label: str, enabled=None):
        self.label = label
        self.enabled = progress_enabled(enabled)
        if isinstance(enabled, KernelProgress):
            self._out, self._prefix = enabled, f"{label}: "
        elif isinstance(enabled, Progress):  # a caller's delay progress: its line, its label
            self._out, self._prefix = enabled._out, f"{enabled._prefix}{label}: "
        else:
            self._out, self._prefix = KernelProgress(label), ""

    @property
    def elapsed(self) -> float:
        """Seconds since the task started."""
        return self._out.elapsed

    def __call__(self, message: str) -> None:
        if self.enabled:
            self._out.step(self._prefix + message)
