"""Dask preload of vfcert's local workers: Ctrl-C is the parent's to handle.

A terminal sends Ctrl-C to its whole process group, the local cluster's nannies and workers
included. vfcert's own process stops the run and closes the cluster; a worker that took the
signal too would only print a traceback. Imported by every worker of a local
cluster's worker processes (``distributed.worker.preload``); it ignores SIGINT there. (A local
cluster's nannies live in vfcert's own process, which keeps its handler.) The fork server the
workers come from imports it too, so they ignore SIGINT from their first instruction, and a
worker whose start is cut off because vfcert stopped does not print the pickling error of
its half-sent start.
"""

import signal
import sys
import threading

__all__ = ["dask_setup"]

if threading.current_thread() is threading.main_thread():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _quiet_when_orphaned(kind, value, tb, _default=sys.excepthook):
    """A worker whose start is cut off by its parent's stop (the preparation data or a semaphore is gone) says nothing."""
    if isinstance(value, (EOFError, FileNotFoundError, ConnectionError)):
        return
    _default(kind, value, tb)


sys.excepthook = _quiet_when_orphaned  # in the fork server: its children fail their start through this hook only


def dask_setup(*args, **kwargs):
    """Dask's preload hook: nothing more to do (the import ignored SIGINT)."""
