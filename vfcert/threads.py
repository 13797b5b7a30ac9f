"""One thread of linear algebra per process: vfcert's matrices are small, its parallelism is processes.

numpy's and scipy's OpenBLAS (and the OpenMP runtime some solvers load) start a thread per core
by default. On vfcert's matrices (at most about 100 x 100) those threads cost more than they
give: a schedule of depth 2 on one worker took 8.5 s wall and 13.2 s CPU with them, 7.7 s and
7.7 s without. With several worker processes they oversubscribe the cores: on two cores a
depth-3 schedule ran 1.13x faster on two Dask workers than on one with the threads, 1.63x
without them (``bench/bench_region.py``).

So the command line, and the fork server that vfcert's local Dask workers start from, run with
one such thread, unless the user's environment already says how many (it is never overridden).
These variables are read once, when a library loads: they must be set before numpy is imported.
"""

import contextlib
import os

__all__ = ["ONE_THREAD", "limit_threads", "one_thread_environment"]

ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The variables that set the thread pools of OpenMP, OpenBLAS and MKL, each at one thread."""


def limit_threads(environ=None):
    """Set :data:`ONE_THREAD` in ``environ`` (``os.environ``) where the user has not set it; returns what it set."""
    environ = os.environ if environ is None else environ
    added = {k: v for k, v in ONE_THREAD.items() if k not in environ}
    environ.update(added)
    return added


@contextlib.contextmanager
def one_thread_environment():
    """:func:`limit_threads` for the processes started inside the block (this process's own pools are loaded)."""
    added = limit_threads()
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)
