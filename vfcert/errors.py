"""Exceptions raised by vfcert, and the exit-code policy of the command line.

Every exception subclasses a built-in so that callers can catch it without
importing vfcert, and carries a one-line message that says what is wrong and
what to do.

The command line maps them to exit codes once (:func:`vfcert.commands.main`):

* **2, a user error**: any :class:`VfcertError` or ``OSError`` (bad input, a
  limit that admits no gains, a file that does not re-verify, a path that cannot
  be written).  One line on stderr naming the input and the accepted range.
* **3, a stopped run**: a simulation that stopped (a feature behind the camera,
  J losing rank, divergence); the diagnosis is printed with the results.
* **1, a bug**: anything else.  One line asking to report it; the traceback
  only with ``--debug``.
* **130, interrupted** (Ctrl-C): one line saying what was interrupted and how
  to resume, where there is something to resume.
* **141, the reader went away** (a broken pipe, e.g. ``vfcert check g.json | head -1``):
  no message, the code a tool killed by SIGPIPE exits with.

A foreign exception from a dependency is translated where the dependency is
called, with what was being computed, into one of these classes.
"""

__all__ = [
    "EXIT_USER_ERROR",
    "EXIT_STOPPED",
    "EXIT_INTERRUPTED",
    "EXIT_BROKEN_PIPE",
    "VfcertError",
    "InvalidInputError",
    "NotCertifiableError",
    "SolverError",
    "InfeasibleLimitsError",
    "GainFileError",
    "MissingDependencyError",
    "StoppedError",
]

EXIT_USER_ERROR = 2
EXIT_STOPPED = 3
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE


class VfcertError(Exception):
    """Base class of every error vfcert raises on purpose."""


class InvalidInputError(VfcertError, ValueError):
    """A pose, gain matrix or option is malformed (shape, finiteness, symmetry, sign)."""


class NotCertifiableError(VfcertError, ValueError):
    """The gains are valid but no finite gamma can be certified for them."""


class SolverError(VfcertError, RuntimeError):
    """The SDP solver returned anything but an OPTIMAL status.

    Parameters
    ----------
    message : str
        One line: what failed and what to do.
    status : str | None
        The solver's status.
    """

    def __init__(self, message, status=None):
        super().__init__(message)
        self.status = status


class InfeasibleLimitsError(SolverError):
    """The engineering limits admit no gain set (or none with a finite gamma)."""


class GainFileError(VfcertError, ValueError):
    """A gain-set file is unreadable, inconsistent, edited or does not re-verify."""


class StoppedError(VfcertError, RuntimeError):
    """A run stopped before its end for a reason outside the input (a cluster gone); exit 3."""


class MissingDependencyError(VfcertError, ImportError):
    """An optional dependency that this feature needs is not installed.

    Parameters
    ----------
    package : str
        The missing distribution.
    feature : str
        What needs it.
    extra : str | None
        The vfcert extra that installs it.
    """

    def __init__(self, package, feature, extra=None):
        hint = f"pip install 'vfcert[{extra}]'" if extra else f"pip install {package}"
        super().__init__(f"{feature} needs the package {package!r}, which is not installed ({hint})")
        self.package = package

