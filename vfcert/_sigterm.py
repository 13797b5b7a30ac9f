"""SIGTERM as an interrupt: the handler the command line installs from its first instruction, and its flag.

Kept free of imports, so that installing it costs nothing while the command line loads.
"""

__all__ = ["TERMINATED", "Terminated", "on_sigterm"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so that its clean-up runs as for Ctrl-C (exit 143, not 130)."""


TERMINATED: list[int] = []
"""Set (non-empty) once a SIGTERM came: an interrupt that unwinds after it is a termination."""


def on_sigterm(signum, frame):
    """The SIGTERM handler from the first instruction on: note it, and unwind like Ctrl-C."""
    TERMINATED.append(signum)
    raise Terminated()
