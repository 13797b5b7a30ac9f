"""One execution layer for sweeps and Monte-Carlo studies: chunks, in process or on Dask.

Work is a list of chunks (small dicts); a task is a module-level function
``task(chunk) -> list of rows``.  ``workers=1`` runs the chunks in this process, no
Dask needed; ``workers=N`` starts a local Dask cluster of N single-threaded worker
processes; ``scheduler=ADDRESS`` runs on an existing cluster.  Each worker process
keeps its compiled problems between tasks (the design's ``PoseSolver`` and the
simulator's kernel are cached per process), so they are built once per worker.

The client keeps at most ``2 x workers`` chunks in flight and hands each finished
chunk to ``on_result`` at once (the dataset writes it), so its memory does not grow
with the number of chunks.  A task that raises is retried (Dask's retries, for a
worker that died) and then recorded by the caller's ``on_error``; the run goes on.
"""

import contextlib
from dataclasses import dataclass
import os
import re
import time

from vfcert.errors import InvalidInputError, MissingDependencyError, StoppedError, VfcertError

__all__ = ["ExecutionSummary", "Interrupted", "ClusterStopped", "run_chunks", "shared_cluster", "SCHEDULER_TIMEOUT"]


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a run: the cluster is stopped, finished chunks are kept."""


class ClusterStopped(StoppedError):
    """The cluster went away (no scheduler, no workers) for longer than the timeout."""


#: Seconds to wait for a scheduler, or for workers, before giving up (``--cluster-timeout``).
SCHEDULER_TIMEOUT = 30.0
_POLL = 1.0  # seconds between looks at the cluster


@dataclass(frozen=True)
class ExecutionSummary:
    """What a run did: chunks done, failed and skipped, time, throughput, where it ran."""

    chunks: int
    failed: int
    skipped: int
    rows: int
    seconds: float
    workers: int
    where: str

    def line(self):
        rate = self.rows / self.seconds if self.seconds > 0 else float("inf")
        return (f"{self.chunks} chunks ({self.skipped} already done, {self.failed} failed), {self.rows} rows "
                f"in {self.seconds:.1f} s on {self.workers} worker(s) ({self.where}): {rate:.1f} rows/s, "
                f"{rate / max(self.workers, 1):.1f} rows/s per worker")


MAX_WORKERS = 256
"""The most local worker processes of ``--workers``."""


def _check(workers, scheduler):
    """The workers to run on: checked, and the machine's cores when neither is given."""
    if scheduler is not None and workers is not None:
        raise InvalidInputError("give --workers N (a local cluster) or --scheduler ADDRESS, not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InvalidInputError(f"--workers must be a whole number >= 1, got {workers!r}")
    if workers is not None and workers > MAX_WORKERS:
        raise InvalidInputError(f"--workers {workers} is above the limit of {MAX_WORKERS} local processes (each "
                                "loads numpy and the solvers); for more, run a Dask cluster and give --scheduler")
    if scheduler is not None:
        _check_address(scheduler)
    if workers is None and scheduler is None:
        return os.cpu_count() or 1
    return workers


_ADDRESS = re.compile(r"(?:(tcp|tls|ws|wss|ucx)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):([0-9]{1,5})")


def _check_address(scheduler):
    """Refuse a --scheduler that is no address (before anything is created or connected to)."""
    m = _ADDRESS.fullmatch(scheduler.strip()) if isinstance(scheduler, str) else None
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise InvalidInputError(f"--scheduler {scheduler!r} is not a scheduler address: give tcp://HOST:PORT "
                                "(or tls://HOST:PORT), as the scheduler prints it, with a port of 1 to 65535")


def _quiet_dask(debug):
    """Dask's own logging stays out of the user's terminal unless --debug."""
    import logging
    level = logging.WARNING if debug else logging.CRITICAL
    for name in list(logging.root.manager.loggerDict):
        if name.split(".")[0] in ("distributed", "tornado", "bokeh"):
            logging.getLogger(name).setLevel(level)
    for name in ("distributed", "tornado", "bokeh"):
        logging.getLogger(name).setLevel(level)


def _debugging():
    import logging
    return logging.getLogger("vfcert").isEnabledFor(logging.DEBUG)


def _processes_ignoring_interrupts(preload):
    """Start multiprocessing's resource tracker and fork server with SIGINT ignored, for the workers.

    A terminal's Ctrl-C reaches every process of its group. The workers are forked from the fork
    server, which imports ``preload`` (it ignores SIGINT) before it serves: they ignore Ctrl-C
    from their first instruction, with no start-up window, while this process keeps its handler.
    SIGINT is blocked here while the servers are forked: the mask is inherited through their
    exec (they never see Ctrl-C), and a Ctrl-C in that window waits for this process's handler
    instead of being lost, as it was under SIG_IGN.
    """
    import signal
    import sys
    from multiprocessing import forkserver, resource_tracker
    from distributed import utils as dask_utils
    dask_utils.get_mp_context()  # Dask's own fork-server preload, then ours instead (no numpy in the server)
    forkserver.set_forkserver_preload(list(preload))
    # the tracker's "leaked semaphore" notes after an interrupted start are about workers this process stopped
    quiet = "ignore::UserWarning:multiprocessing.resource_tracker"
    sys.warnoptions.append(quiet)  # passed to the servers' command lines (-W)
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        resource_tracker.ensure_running()
        # the tracker's start unblocks SIGINT and SIGTERM when it is done (bpo-33613), whatever the
        # mask was before: block again, or the fork server starts with Ctrl-C live until its preload
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        from vfcert.threads import one_thread_environment
        with one_thread_environment():  # the workers inherit the server's environment, not Dask's pre-spawn one
            forkserver.ensure_running()
    finally:
        sys.warnoptions.remove(quiet)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # a Ctrl-C that came meanwhile is raised here


def _clusters():
    try:
        from distributed.deploy.spec import SpecCluster
        return set(SpecCluster._instances)
    except Exception:  # noqa: BLE001 - Dask internals moved
        return set()


def _stop_children(before=frozenset()):
    """Terminate the processes an interrupted cluster start left behind, and keep Dask's exit hook off it.

    The half-started cluster cannot close itself (its workers are still starting, and Dask's
    close asserts on that at interpreter exit): its worker processes are terminated here.
    """
    import logging
    import multiprocessing
    # the start's own tasks fail as their processes go ("Task exception was never retrieved" at exit)
    for name in ("asyncio", "distributed", "tornado"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    for c in _clusters() - set(before):  # the cluster this start made, not a notebook's others
        c.shutdown_on_close = False
        try:  # its event loop starts no more processes
            c._loop_runner.stop(timeout=2)
        except Exception:  # noqa: BLE001 - Dask internals moved: the processes are still stopped below
            pass
    for _ in range(2):  # twice: a process whose start was under way in the first pass
        children = multiprocessing.active_children()
        for p in children:
            p.terminate()
        for p in children:
            p.join(2.0)
            if p.is_alive():
                p.kill()


def _client(workers, scheduler, progress, timeout):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise MissingDependencyError("dask[distributed]", "running on several workers", extra="scale") from None
    debug = _debugging()
    _quiet_dask(debug)
    if scheduler is not None:
        asked = time.monotonic()
        try:  # a listener that never answers, or a peer that is not Dask (a web server), ends here in one line
            # (Dask's own timeout does not cover a peer that accepts and then says nothing: 1 s more, then ours)
            client = _within(timeout + 1.0, Client, scheduler, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise InvalidInputError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                                    f"{time.monotonic() - asked:.3g} s (--cluster-timeout {timeout:g}; "
                                    f"{type(exc).__name__})") from None
        except Exception as exc:  # e.g. MemoryError from reading an HTTP reply as Dask frames
            raise InvalidInputError(f"--scheduler {scheduler}: not a Dask scheduler (it answered, but not in Dask's "
                                    f"protocol: {type(exc).__name__})") from None
        n = max(1, len(client.scheduler_info()["workers"]))
        return client, None, n, f"scheduler {scheduler}"
    import dask
    # the workers ignore Ctrl-C (a terminal sends it to the whole process group): this process
    # stops them, and their tracebacks stay out of the terminal. This process keeps its own
    # handler, so a Ctrl-C while the cluster starts is honoured (the started processes are stopped)
    preload = ["vfcert._worker_signals"]
    before = _clusters()
    import signal
    noted = []  # a Ctrl-C that Dask's own callbacks swallow is still noted, and acted on after

    def note(signum, frame):
        noted.append(signum)
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGINT, note)
    try:
        with dask.config.set({"distributed.worker.preload": preload,
                              "distributed.worker.multiprocessing-method": "forkserver"}):
            _processes_ignoring_interrupts(preload)
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=30 if debug else 50)
        if noted:
            raise KeyboardInterrupt
        client = Client(cluster)
        if noted:
            client.close(timeout=5)
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        _stop_children(before)
        raise
    finally:
        signal.signal(signal.SIGINT, previous)
    if progress:
        from vfcert.progress import log
        log.info("local Dask cluster of %d workers; dashboard %s", workers, client.dashboard_link)
    return client, cluster, workers, "local Dask cluster"


@contextlib.contextmanager
def shared_cluster(workers=None, scheduler=None, progress=True, timeout=None, warmup=None):
    """One local Dask cluster for several :func:`run_chunks` calls (a schedule's levels).

    Yields the ``(workers, scheduler)`` to pass on: unchanged for one worker or an existing
    scheduler; else ``(None, address)`` of a local cluster started once and closed at the end.
    ``warmup``, a module-level function of no arguments, runs on every worker at once first
    (the solvers' one-off compilation, in parallel instead of in the first tasks).
    """
    workers = _check(workers, scheduler)
    if scheduler is not None or workers == 1:
        yield workers, scheduler
        return
    client, cluster, _, _ = _client(workers, None, progress, SCHEDULER_TIMEOUT if timeout is None else float(timeout))
    try:
        if warmup is not None:
            client.wait_for_workers(workers, timeout=SCHEDULER_TIMEOUT if timeout is None else float(timeout))
            client.run(warmup)
        yield None, cluster.scheduler_address
    finally:
        client.close()
        cluster.close()


def run_chunks(task, chunks, on_result, on_error, workers=None, scheduler=None, progress=True,
               skipped=0, retries=2, desc="chunks", total=None, timeout=None):
    """Run ``task`` on every chunk; ``on_result(chunk, rows)`` as each finishes.

    Parameters
    ----------
    task : callable
        A module-level function (it is pickled to the workers).
    chunks : iterable of dict
        The chunks still to do (a generator keeps the client's memory flat).
    on_result, on_error : callable
        ``on_result(chunk, rows)``; ``on_error(chunk, message)`` after the retries.
    workers : int | None
        1: in this process; N: a local Dask cluster; None: the machine's cores.
    scheduler : str | None
        Address of an existing Dask scheduler.
    skipped : int
        Chunks already done (for the summary).
    total : int | None
        How many chunks ``chunks`` yields (for the progress bar), when it is a generator.
    timeout : float | None
        Seconds to connect to a scheduler, and to wait for a lost scheduler or for
        workers, before giving up (default :data:`SCHEDULER_TIMEOUT`).

    Returns
    -------
    ExecutionSummary

    Raises
    ------
    Interrupted
        On Ctrl-C, after stopping the cluster; the chunks already handed to
        ``on_result`` are kept.
    ClusterStopped
        When the scheduler or every worker is gone for ``timeout`` seconds.
    """
    timeout = SCHEDULER_TIMEOUT if timeout is None else float(timeout)
    workers = _check(workers, scheduler)
    from vfcert.progress import progress_bar
    n_todo = len(chunks) if total is None and progress else (total or 0)
    bar = progress_bar(progress, total=n_todo + skipped, initial=skipped, desc=desc, unit="chunk")
    tally = {"rows": 0, "failed": 0, "done": 0}

    def finished(chunk, out=None, error=None):
        if error is None:
            on_result(chunk, out)
            tally["rows"] += len(out)
        else:
            on_error(chunk, error)
            tally["failed"] += 1
        tally["done"] += 1
        if bar is not None:
            bar.update(1)
    t0 = time.perf_counter()
    try:
        if scheduler is None and workers == 1:
            n, where = 1, "in process"
            for chunk in chunks:
                try:
                    out = task(chunk)
                except VfcertError as exc:
                    finished(chunk, error=str(exc))
                else:
                    finished(chunk, out)
        else:
            n, where = _on_dask(task, chunks, finished, workers, scheduler, progress, retries, timeout)
    except KeyboardInterrupt:
        raise Interrupted("interrupted; the finished chunks are kept: run the same command again to "
                          "resume") from None
    finally:
        if bar is not None:
            bar.close()
    return ExecutionSummary(tally["done"] + skipped, tally["failed"], skipped, tally["rows"],
                            time.perf_counter() - t0, n, where)


def _within(seconds, fn, *args, **kwargs):
    """``fn(*args)`` in a helper thread, given at most ``seconds``: its value, or TimeoutError (a stopped peer
    never answers, and a call into it would hang this process past any timeout)."""
    import threading
    box = {}

    def target():
        try:
            box["value"] = fn(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 (handed to the caller)
            box["error"] = exc
    t = threading.Thread(target=target, daemon=True, name="vfcert-watchdog")
    t.start()
    t.join(seconds)
    if t.is_alive():
        raise TimeoutError(f"no answer within {seconds:g} s")
    if "error" in box:
        raise box["error"]
    return box.get("value")


def _cluster_health(client, timeout, ask_within=None):
    """What is wrong with the cluster, in words, and since when (``time.monotonic()``); ``(None, None)`` if nothing.

    The start is what the problem is known to be as old as: the moment the unanswered question
    was asked, or the stale worker's last heartbeat, so the run stops ``timeout`` after the
    trouble began, not after it was first seen. ``ask_within`` bounds the wait for the
    scheduler's answer (default: ``timeout``, at most 10 s).
    """
    asked = time.monotonic()
    try:
        info = _within(min(10.0, timeout) if ask_within is None else ask_within, client.scheduler_info)
    except TimeoutError:
        return "the Dask scheduler does not answer (stopped?)", asked
    except Exception:  # a scheduler going away fails in many ways
        return "the Dask scheduler does not answer", asked
    workers = (info or {}).get("workers") or {}
    if not workers:
        return "the Dask cluster has no workers", asked
    now = time.time()
    stale = sorted((w["last_seen"], a) for a, w in workers.items() if isinstance(w, dict)
                   and isinstance(w.get("last_seen"), (int, float)) and now - w["last_seen"] > timeout)
    if stale:
        return (f"worker {stale[0][1]} has sent no heartbeat for more than {timeout:g} s (stopped?)",
                time.monotonic() - (now - stale[0][0]))
    return None, None


def _who_stopped(client, timeout):
    """Which peer a result that never came is stuck on, in words: the scheduler if it does not answer
    within 2 s (a live one answers in milliseconds), else the worker with stale heartbeats."""
    problem, _ = _cluster_health(client, timeout, ask_within=2.0)
    return problem or "a worker holding it does not answer (stopped?)"


def _workers_alive(client):
    try:
        return len(_within(10.0, client.scheduler_info)["workers"])
    except Exception:  # a scheduler going away fails in many ways; the status says which
        return None


def _on_dask(task, chunks, finished, workers, scheduler, progress, retries, timeout):
    """Submit the chunks to Dask, at most ``2 x workers`` in flight; returns (workers, where).

    Waits a second at a time and looks at the cluster in between: a scheduler that
    does not answer, or a cluster without workers, for ``timeout`` seconds ends the
    run with :class:`ClusterStopped` (the finished chunks are kept).
    """
    import signal
    from dask.distributed import wait
    client, cluster, n, where = _client(workers, scheduler, progress, timeout)
    # Ctrl-C raised inside Dask's callbacks is swallowed there ("Exception ignored"): note it and
    # stop at the next look at the cluster; a second Ctrl-C stops at once
    interrupted = []

    def on_sigint(signum, frame):
        interrupted.append(True)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        pending = iter(chunks)
        inflight = {}

        def submit(chunk, attempt=0):
            future = client.submit(task, chunk, retries=retries, pure=False)
            inflight[future] = (chunk, attempt)

        def submit_next():
            chunk = next(pending, None)
            if chunk is not None:
                submit(chunk)
        for _ in range(2 * n):
            submit_next()
        trouble_since, problem, since = None, None, None
        last_done = time.monotonic()
        next_check = 0.0
        while inflight:
            if interrupted:
                raise KeyboardInterrupt
            try:
                done, _ = wait(list(inflight), timeout=_POLL, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = ()
            except Exception:  # futures cancelled by a lost scheduler (FuturesCancelledError)
                done = [f for f in inflight if f.done()]
                time.sleep(min(_POLL, 0.2) if done else _POLL)
            running = client.status == "running"
            for future in done:
                if future.status == "cancelled":
                    if running:  # the scheduler came back without it: submit again, once
                        chunk, attempt = inflight.pop(future)
                        if attempt < 1:
                            submit(chunk, attempt + 1)
                        else:
                            finished(chunk, error="lost twice with the scheduler")
                    continue  # the scheduler is gone: wait for it, up to the timeout
                chunk, _ = inflight.pop(future)
                try:  # the result lives on its worker: a stopped one would keep this call waiting for ever
                    out = _within(timeout, future.result)
                except TimeoutError:
                    raise ClusterStopped(f"{_who_stopped(client, timeout)}: a finished chunk's result did not arrive "
                                         f"within {timeout:g} s (--cluster-timeout); the finished chunks are kept: "
                                         "run the same command again to resume") from None
                except Exception as exc:  # a task's error, or a worker lost beyond its retries
                    finished(chunk, error=f"{type(exc).__name__}: {exc}")
                else:
                    finished(chunk, out)
                last_done = time.monotonic()
                future.release()
                submit_next()
            if not running:
                problem, since = "the Dask scheduler does not answer", time.monotonic()
            elif time.monotonic() >= next_check:  # the watchdog: the scheduler's answer and the heartbeats
                next_check = time.monotonic() + max(_POLL, 1.0)
                problem, since = _cluster_health(client, timeout)
                if problem is not None and problem.startswith("worker "):
                    if time.monotonic() - last_done < timeout:
                        problem = None  # a silent worker matters once nothing has finished for the timeout either
                    else:
                        since = max(since, last_done)
            # else: between two checks the last verdict stands
            if problem is None:
                trouble_since = None
            elif trouble_since is None:
                trouble_since = since
            if trouble_since is not None and time.monotonic() - trouble_since >= timeout:
                raise ClusterStopped(f"{problem} (waited {timeout:g} s, --cluster-timeout); the finished "
                                     "chunks are kept: run the same command again to resume")
        if interrupted:  # the last chunk finished after the Ctrl-C: it is kept, and the stop is honoured
            raise KeyboardInterrupt
    finally:
        signal.signal(signal.SIGINT, previous)
        try:
            client.close(timeout=5)
        except Exception:  # closing a client whose scheduler is gone may itself fail
            pass
        if cluster is not None:
            cluster.close(timeout=10)
    return n, where
