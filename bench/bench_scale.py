"""Benchmark: sweeps on Dask, measured in one run.

Prints:
* throughput (poses/s) with 1 worker (in process) and 2 workers (local Dask cluster),
  target: 2 workers >= 1.7x one on two cores;
* Dask's overhead against a plain ``multiprocessing.Pool`` of 2 processes on the same
  chunks (target <= 1.15x), with and without the cluster's start-up;
* the client's peak memory (its own RSS, the workers are other processes) for grids
  of growing size (target: flat in the grid size, well under 1 GB); ``--full`` adds
  the 10^6-pose grid (about 10 minutes on two cores).

Run: ``python bench/bench_scale.py [--full]``
"""

from vfcert.threads import limit_threads

limit_threads()  # as the command line runs (one BLAS thread a process), set before numpy loads

import argparse
import json
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time

import vfcert
from vfcert.certify.region.sweep_dataset import run_sweep, sweep_chunk, sweep_spec

LIMITS = vfcert.Limits(kc_max=24, ke_max=2.4)


def _spec(n):
    # n poses on an x-z grid in front of the camera
    side = int(round(n ** 0.5))
    return sweep_spec((-0.5, 0.5, side), (0.0, 0.0, 1), (0.5, 2.0, n // side), "scalar", LIMITS)


def _chunks(spec, chunk_size):
    ax = spec["axes"]
    n = ax["x"][2] * ax["y"][2] * ax["z"][2]
    return [{"index": k, "spec": spec, "start": a, "stop": min(n, a + chunk_size)}
            for k, a in enumerate(range(0, n, chunk_size))]


def _warm(_):
    sweep_chunk(_chunks(_spec(4), 4)[0])  # builds the worker's compiled problem once
    return 0


def throughput(workers, n, chunk_size=250):
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        _, s = run_sweep(os.path.join(d, "ds"), _spec(n), chunk_size, workers=workers, progress=False)
        return s.rows / (time.perf_counter() - t0), s


def pool_time(n, chunk_size=250):
    chunks = _chunks(_spec(n), chunk_size)
    t0 = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_warm, range(2))
        t_start = time.perf_counter() - t0
        rows = sum(len(r) for r in pool.imap_unordered(sweep_chunk, chunks))
    return time.perf_counter() - t0, t_start, rows


def dask_split(n, chunk_size=250):
    """``(start-up, run)`` of a 2-worker Dask sweep: the cluster started and warmed once, then the sweep on it."""
    from vfcert.execute import shared_cluster
    t0 = time.perf_counter()
    with shared_cluster(2, progress=False, warmup=_warm_worker) as (_, address), tempfile.TemporaryDirectory() as d:
        t_start = time.perf_counter() - t0
        t1 = time.perf_counter()
        run_sweep(os.path.join(d, "ds"), _spec(n), chunk_size, scheduler=address, progress=False)
        return t_start, time.perf_counter() - t1


def _warm_worker():
    return _warm(None)


def client_memory(n):
    """Peak RSS [MB] of a client process running an n-pose sweep on 2 workers."""
    code = (f"import resource, tempfile, os, sys; sys.path.insert(0, {os.path.dirname(__file__)!r}); "
            f"import bench_scale as b; d = tempfile.mkdtemp(); "
            f"b.run_sweep(os.path.join(d, 'ds'), b._spec({n}), 1000, workers=2, progress=False); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--full", action="store_true", help="add the 10^6-pose grid to the memory test")
    parser.add_argument("--quick", action="store_true", help="a small size (CI starts every benchmark this way)")
    args = parser.parse_args()
    scale = 10 if args.quick else 1
    vfcert.design([0, 0, 1], "scalar", LIMITS)  # compile in this process
    r1, s1 = throughput(1, 4000 // scale)
    r2, s2 = throughput(2, 16000 // scale)
    print(f"throughput: 1 worker {r1:.0f} poses/s, 2 workers {r2:.0f} poses/s (local Dask cluster, start-up "
          f"included): {r2 / r1:.2f}x (target >= 1.7x on two cores)")
    n = 16000 // scale
    t_pool, t_pool_start, _ = pool_time(n)
    t0 = time.perf_counter()
    _, s = throughput(2, n)
    t_dask = time.perf_counter() - t0
    t_dask_start, t_dask_run = dask_split(n)
    print(f"Dask against multiprocessing.Pool(2), {n} poses in chunks of 250: Dask {t_dask:.1f} s, Pool "
          f"{t_pool:.1f} s: {t_dask / t_pool:.2f}x (target <= 1.15x)")
    print(f"  profile: start-up (processes, imports, the solver's first compile) Dask {t_dask_start:.1f} s, Pool "
          f"{t_pool_start:.1f} s; the chunks alone Dask {t_dask_run:.1f} s, Pool {t_pool - t_pool_start:.1f} s: "
          f"{t_dask_run / (t_pool - t_pool_start):.2f}x")
    sizes = [2_000] if args.quick else [20_000, 100_000] + ([1_000_000] if args.full else [])
    mem = {m: client_memory(m) for m in sizes}
    print("client peak memory: " + ", ".join(f"{m:,} poses {mb:.0f} MB" for m, mb in mem.items())
          + " (target: flat in the grid size, well under 1 GB)")
    print(json.dumps({"throughput_1": r1, "throughput_2": r2, "dask_over_pool": t_dask / t_pool,
                      "dask_over_pool_without_start_up": t_dask_run / (t_pool - t_pool_start),
                      "client_peak_mb": mem}))


if __name__ == "__main__":
    main()
