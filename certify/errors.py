"""Exceptions raised by vfcert.

Every exception subclasses a built-in so that callers can catch it without
importing vfcert, and carries a one-line message that says what is wrong and
what to do.
"""

__all__ = [
    "VfcertError",
    "InvalidInputError",
    "NotCertifiableError",
    "SolverError",
    "InfeasibleLimitsError",
    "GainFileError",
]


class VfcertError(Exception):
    """Base class of every error vfcert raises on purpose."""


class InvalidInputError(VfcertError, ValueError):
    """A pose, gain matrix or option is malformed (shape, finiteness, symmetry, sign)."""


class NotCertifiableError(VfcertError, ValueError):
    """The gains are valid but no finite gamma can be certified for them."""


class SolverError(VfcertError, RuntimeError):
    """The SDP solver returned anything but an OPTIMAL status."""

    def __init__(self, message, status=None):
        super().__init__(message)
        self.status = status


class InfeasibleLimitsError(SolverError):
    """The engineering limits admit no gain set (or none with a finite gamma)."""


class GainFileError(VfcertError, ValueError):
    """A gain-set file is unreadable, inconsistent, edited or does not re-verify."""
