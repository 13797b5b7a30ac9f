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

from dataclasses import dataclass
import os
import sys
import time

from vfcert.errors import InvalidInputError, MissingDependencyError, VfcertError

__all__ = ["ExecutionSummary", "Interrupted", "run_chunks", "SCHEDULER_TIMEOUT"]


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a run: the cluster is stopped, finished chunks are kept."""

#: Seconds to wait for a scheduler that does not answer before giving up with an error.
SCHEDULER_TIMEOUT = 10.0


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


def _check(workers, scheduler):
    if scheduler is not None and workers is not None:
        raise InvalidInputError("give --workers N (a local cluster) or --scheduler ADDRESS, not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InvalidInputError(f"--workers must be a whole number >= 1, got {workers!r}")


def _client(workers, scheduler, progress):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise MissingDependencyError("dask[distributed]", "running on several workers") from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise InvalidInputError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                                    f"{SCHEDULER_TIMEOUT:g} s ({type(exc).__name__})") from None
        n = max(1, len(client.scheduler_info().get("workers", {})))
        return client, None, n, f"scheduler {scheduler}"
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=40)
    client = Client(cluster)
    if progress:
        sys.stderr.write(f"local Dask cluster of {workers} workers; dashboard {client.dashboard_link}\n")
    return client, cluster, workers, "local Dask cluster"


def run_chunks(task, chunks, on_result, on_error, workers=None, scheduler=None, progress=True,
               skipped=0, retries=2, desc="chunks", total=None):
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

    Returns
    -------
    ExecutionSummary

    Raises
    ------
    Interrupted
        On Ctrl-C, after stopping the cluster; the chunks already handed to
        ``on_result`` are kept.
    """
    _check(workers, scheduler)
    if workers is None and scheduler is None:
        workers = os.cpu_count() or 1
    bar = None
    if progress:
        from tqdm.auto import tqdm
        n_todo = len(chunks) if total is None else total
        bar = tqdm(total=n_todo + skipped, initial=skipped, desc=desc, unit="chunk")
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
            n, where = _on_dask(task, chunks, finished, workers, scheduler, progress, retries)
    except KeyboardInterrupt:
        raise Interrupted("interrupted; the finished chunks are kept: run the same command again to "
                          "resume") from None
    finally:
        if bar is not None:
            bar.close()
    return ExecutionSummary(tally["done"] + skipped, tally["failed"], skipped, tally["rows"],
                            time.perf_counter() - t0, n, where)


def _on_dask(task, chunks, finished, workers, scheduler, progress, retries):
    """Submit the chunks to Dask, at most ``2 x workers`` in flight; returns (workers, where)."""
    from dask.distributed import as_completed
    client, cluster, n, where = _client(workers, scheduler, progress)
    try:
        pending = iter(chunks)
        window = as_completed()
        keyed = {}

        def submit_next():
            chunk = next(pending, None)
            if chunk is not None:
                future = client.submit(task, chunk, retries=retries, pure=False)
                keyed[future.key] = chunk
                window.add(future)
        for _ in range(2 * n):
            submit_next()
        for future in window:
            chunk = keyed.pop(future.key)
            try:
                out = future.result()
            except Exception as exc:  # a task's error, or a worker lost beyond its retries
                finished(chunk, error=f"{type(exc).__name__}: {exc}")
            else:
                finished(chunk, out)
            future.release()
            submit_next()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return n, where
