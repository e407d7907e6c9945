"""Exceptions of lmicoop.

Every exception raised on purpose by lmicoop derives from :class:`LmicoopError`
and, where it makes sense, also from the matching builtin (``ValueError``,
``RuntimeError``) so that generic handlers keep working.  The CLI turns each of
them into a one-line message and a specific exit code.
"""

from __future__ import annotations

__all__ = [
    "LmicoopError",
    "DimensionError",
    "InputValueError",
    "AssumptionError",
    "InfeasibleError",
    "SolverError",
    "CertificateError",
    "ClaimError",
    "CertificateFormatError",
    "VerificationError",
]


class LmicoopError(Exception):
    """Base class of every error lmicoop raises on purpose."""


class DimensionError(LmicoopError, ValueError):
    """A matrix has the wrong shape (wrong rows/columns, not square, ...)."""


class InputValueError(LmicoopError, ValueError):
    """A value is not acceptable: NaN/inf, negative weight, unknown option, ..."""


class AssumptionError(LmicoopError, ValueError):
    """A standing assumption of the thesis fails (detectability, connectivity, ...).

    ``report`` holds the :class:`lmicoop.corp.checks.CheckReport` when available.
    """

    def __init__(self, message: str, report=None):
        super().__init__(message)
        self.report = report


class InfeasibleError(LmicoopError, RuntimeError):
    """An SDP/LMI problem was proved or reported infeasible."""


class SolverError(LmicoopError, RuntimeError):
    """The numerical solver failed or returned an inaccurate/unknown status."""


class CertificateError(LmicoopError, RuntimeError):
    """A certificate could not be produced because its own claims do not verify."""


class ClaimError(CertificateError):
    """Data the user supplied (e.g. gains to check) make a claim fail; the message names
    the property that fails.  Not a design failure: the CLI exits 1, like a failing claim."""


class CertificateFormatError(LmicoopError, ValueError):
    """A certificate file is unreadable, malformed, tampered with or of unknown version."""


class VerificationError(LmicoopError, RuntimeError):
    """Verification could not be carried out (e.g. an exact check exceeded its guard)."""
