"""Independent pieces of one computation on this machine's cores: forked helpers, Ctrl-C safe.

:func:`run_tasks` runs a list of :class:`Task` (a module-level function and its arguments) and
returns their values, the same values a loop would: this process and ``workers - 1`` forked
helper processes take the next task from one queue that this process keeps, so the cores stay
busy whichever tasks are long; a task's ``then`` adds the tasks that need its value. A helper
inherits the loaded modules and their memos through the fork; a task's function and arguments
go to it, and its value comes back, pickled through a pipe. Each process keeps one BLAS thread
meanwhile (two processes of two BLAS threads each on two cores spend their time waiting on each
other; the numbers do not depend on it).

The helpers never take Ctrl-C (a terminal sends it to the whole process group): they start
with SIGINT blocked, then ignore it; this process takes it, kills the helpers, waits for them
and raises. A helper also dies with this process (Linux: ``PR_SET_PDEATHSIG``; elsewhere it
stops at its next task). A task that fails in a helper is run again here, so its exception is
raised as it would be in a loop; the tasks of a helper that dies are done here. Nothing is
written to disk.

Where ``fork`` is not available (Windows), or with ``workers=1``, the tasks run in a loop here.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
from dataclasses import dataclass
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import traceback
from typing import Any, Callable, Sequence

__all__ = ["Task", "default_workers", "run_tasks", "blas_threads"]


def default_workers(requested: int | None = None) -> int:
    """The processes :func:`run_tasks` uses: ``requested``, else 2 on a machine of 2 cores or more, else 1.

    1 where ``fork`` is not available, or in a daemonic process (a helper, a pool's worker: it may have
    no children), whatever was asked.
    """
    if "fork" not in multiprocessing.get_all_start_methods() or multiprocessing.current_process().daemon:
        return 1
    if requested is not None:
        return max(1, int(requested))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return 2 if cores >= 2 else 1


def _openblas_libraries():
    """``(set, get)`` pairs of the OpenBLAS thread controls of every OpenBLAS this process has loaded."""
    paths = []
    try:
        with open("/proc/self/maps") as fh:
            for line in fh:
                p = line.split()[-1] if "/" in line else ""
                if "openblas" in os.path.basename(p).lower() and p not in paths:
                    paths.append(p)
    except OSError:
        return []
    out = []
    for p in paths:
        try:
            lib = ctypes.CDLL(p)
        except OSError:
            continue
        for suffix in ("", "64_"):
            for prefix in ("openblas", "scipy_openblas"):
                s, g = f"{prefix}_set_num_threads{suffix}", f"{prefix}_get_num_threads{suffix}"
                if hasattr(lib, s) and hasattr(lib, g):
                    out.append((getattr(lib, s), getattr(lib, g)))
    return out


@contextlib.contextmanager
def blas_threads(n: int):
    """Within this block every loaded OpenBLAS uses ``n`` threads (restored afterwards; other BLAS: unchanged)."""
    libs = _openblas_libraries()
    before: list[int | None] = []
    for set_, get in libs:
        try:
            before.append(int(get()))
            set_(ctypes.c_int(int(n)))
        except Exception:  # noqa: BLE001 - an OpenBLAS without the call: left as it is
            before.append(None)
    try:
        yield
    finally:
        for (set_, _), b in zip(libs, before):
            if b is not None:
                set_(ctypes.c_int(b))


def _die_with_parent():
    """Linux: this process gets SIGKILL when the process that forked it exits."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


@dataclass
class Task:
    """One piece of work: ``fn(*args)``, its value stored under ``key``.

    ``fn`` is a module-level function and ``args`` and the value are picklable (a helper gets
    them through a pipe). ``then(value)``, run in this process as the value arrives, returns
    further tasks that need it (they go to the front of the queue); it must be quick.
    """

    key: Any
    fn: Callable
    args: tuple = ()
    then: Callable | None = None


def _helper(conn, parent, others):
    """A helper process: ask for a task, run it, send its value back; until there is none."""
    for other in others:  # the parent's ends of the pipes, inherited through the fork: so that the
        with contextlib.suppress(OSError):  # parent closing its end reaches this process as the end of the pipe
            other.close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the command's handler: a helper told to stop just stops
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    _die_with_parent()
    try:
        with blas_threads(1):
            while os.getppid() == parent:
                conn.send(("next",))
                job = conn.recv()
                if job is None:
                    break
                fn, args = job
                try:
                    value = fn(*args)
                    reply = pickle.dumps(("done", value), protocol=pickle.HIGHEST_PROTOCOL)
                except BaseException:  # noqa: BLE001 - run again by the parent, which raises it
                    conn.send(("failed", traceback.format_exc()))
                    continue
                conn.send_bytes(reply)
    except (EOFError, OSError):
        pass  # the parent stopped us
    finally:
        with contextlib.suppress(OSError):
            conn.close()


class _Queue:
    """The tasks to hand out (this process's own first-refusals, then the shared ones), and what is running."""

    def __init__(self, tasks):
        self.shared = collections.deque(tasks)
        self.local = collections.deque()  # only this process runs these: failures of a helper, or its leftovers
        self.running = 0
        self.results = {}
        self.stopping = False
        self.cond = threading.Condition()

    def take(self, here):
        with self.cond:
            while True:
                if self.stopping:
                    return None
                if here and self.local:
                    task = self.local.popleft()
                elif self.shared:
                    task = self.shared.popleft()
                elif self.running or (self.local and not here):
                    self.cond.wait()
                    continue
                else:
                    return None
                self.running += 1
                return task

    def finish(self, task, value):
        more = task.then(value) if task.then is not None else []
        with self.cond:
            self.results[task.key] = value
            self.shared.extendleft(reversed(list(more)))
            self.running -= 1
            self.cond.notify_all()

    def give_back(self, task):
        """A task a helper could not finish: this process runs it (and raises its error, if it has one)."""
        with self.cond:
            self.local.append(task)
            self.running -= 1
            self.cond.notify_all()

    def stop(self):
        with self.cond:
            self.stopping = True
            self.cond.notify_all()


def run_tasks(tasks: Sequence[Task], workers: int | None = None) -> dict:
    """Every task's value (and those of the tasks their ``then`` adds), on ``workers`` processes.

    Parameters
    ----------
    tasks : sequence of Task
        Put the longest first: the queue hands them out in this order.
    workers : int | None
        Processes in all, this one included (:func:`default_workers` when None).

    Returns
    -------
    dict
        ``{task.key: value}``: the same values as running the tasks one after the other here.
    """
    queue = _Queue(tasks)
    n = default_workers(workers)
    if n <= 1:
        with blas_threads(1):  # as the helpers run them: the same numbers on one process as on two
            while (task := queue.take(True)) is not None:
                queue.finish(task, task.fn(*task.args))
        return queue.results
    ctx = multiprocessing.get_context("fork")

    def serve(conn):
        """This process's side of one helper (a thread, so the helper never waits for this process's own task)."""
        task = None  # the task the helper has, until it is finished or handed back
        try:
            while True:
                msg = conn.recv()
                if msg[0] == "done":
                    queue.finish(task, msg[1])
                    task = None
                    continue
                if msg[0] == "failed":
                    failed, task = task, None
                    queue.give_back(failed)
                    continue
                task = queue.take(False)
                if task is None:
                    conn.send(None)
                    return
                conn.send((task.fn, task.args))
        except (EOFError, OSError):  # the helper is gone: this process does what it had
            if task is not None:
                queue.give_back(task)
        except BaseException:  # noqa: BLE001 - a task that does not pickle, a value that does not unpickle,
            if task is not None:  # a then that fails: this process does the task itself (and raises its error)
                queue.give_back(task)
            with contextlib.suppress(OSError):
                conn.close()  # the helper reads the end of the pipe and stops

    helpers: list = []
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()  # a helper must not write out this process's buffered text again
    try:
        # the helpers start with SIGINT blocked (inherited through the fork) and ignore it from then on;
        # a Ctrl-C meanwhile waits here, and is raised when this process unblocks it (the helpers are then stopped)
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            for _ in range(n - 1):
                mine, theirs = ctx.Pipe(duplex=True)
                others = [mine] + [h[1] for h in helpers]
                p = ctx.Process(target=_helper, args=(theirs, os.getpid(), others), daemon=True,
                                name="vfcert-helper")
                helpers.append([p, mine, None])
                p.start()
                theirs.close()
                t = threading.Thread(target=serve, args=(mine,), daemon=True, name="vfcert-helper-io")
                helpers[-1][2] = t
                t.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        with blas_threads(1):
            while (task := queue.take(True)) is not None:
                queue.finish(task, task.fn(*task.args))
        for p, _, t in helpers:
            t.join()
            p.join()
        while (task := queue.take(True)) is not None:  # what a helper handed back after this process's last look
            queue.finish(task, task.fn(*task.args))
    except BaseException:
        queue.stop()
        _stop(helpers)
        raise
    finally:
        for _, conn, _ in helpers:
            with contextlib.suppress(OSError):
                conn.close()
    return queue.results


def _stop(helpers):
    """Kill the helpers and wait for them (nothing of them is left)."""
    for p, conn, _ in helpers:
        with contextlib.suppress(Exception):
            conn.close()
        with contextlib.suppress(Exception):
            p.kill()
    for p, _, t in helpers:
        with contextlib.suppress(Exception):
            p.join(5)
        if t is not None:
            with contextlib.suppress(Exception):
                t.join(1)
