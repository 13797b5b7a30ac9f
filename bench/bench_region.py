"""Benchmark: region certificates and region designs against their point versions, in one run.

Prints, measured in this run:
* the region certificate of one box (Theorem 2 exact from its 8 vertices, F_min at the worst
  vertex) against one point certificate (``certify_gains``: Theorem 2, tight, linear floor)
  and against Theorem 2's closed form at one point (target <= 10x the point certificate);
* the region design of the box (8 vertex LMIs in one SDP) against the point design at its
  centre (target <= 5x).

* a gain schedule of the box x, y in [-0.5, 0.5], z in [0.5, 2] for a 30 Hz camera with one
  frame of latency, diagonal gains <= 100, at gamma <= 2 (no single gain set meets it over the
  box: the whole box certifies 3.304 at best), octree depth 3: its time, its leaf count, and 2
  workers against 1 (target >= 1.6x).

Run: ``python bench/bench_region.py [--quick]`` (``--quick``: depth 1).
"""

from vfcert.threads import limit_threads

limit_threads()  # as the command line runs (one BLAS thread a process), set before numpy loads

import argparse
import contextlib
import os
import tempfile
import time

import numpy as np

import vfcert
from timing import best_time  # bench/: the script's own folder is on the path
from vfcert.certify import gamma_theorem2
from vfcert.certify.region.polytope import box_region, certify_region
from vfcert.certify.design.region import region_design
from vfcert.certify.region.schedule import run_schedule, schedule_spec


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    args = ap.parse_args()
    repeat = 2 if args.quick else 7
    box = box_region([-0.5, 0.5, -0.5, 0.5, 0.5, 2.0])
    Kc, Ke = 24 * np.eye(6), 2.4 * np.eye(6)
    t_region = best_time(lambda: certify_region(Kc, Ke, box), repeat)
    t_point = best_time(lambda: vfcert.certify_gains(Kc, Ke, box.center), repeat)
    t_closed = best_time(lambda: gamma_theorem2(Kc, Ke, box.center), repeat)
    print(f"region certificate of a box: {1e3 * t_region:.2f} ms; point certificate {1e3 * t_point:.2f} ms: "
          f"{t_region / t_point:.2f}x (target <= 10x); Theorem 2's closed form at one point "
          f"{1e6 * t_closed:.0f} us ({t_region / t_closed:.0f}x)")
    limits = vfcert.Limits(kc_max=100, ke_max=100, rate_max=60)
    region_design(box, "diagonal", limits)
    vfcert.design(box.center, "diagonal", limits)  # both compiled once
    t_rd = best_time(lambda: region_design(box, "diagonal", limits), repeat)
    t_pd = best_time(lambda: vfcert.design(box.center, "diagonal", limits), repeat)
    print(f"region design (diagonal, 8 vertex LMIs): {1e3 * t_rd:.0f} ms; point design {1e3 * t_pd:.0f} ms: "
          f"{t_rd / t_pd:.2f}x (target <= 5x)")
    spec = schedule_spec([-0.5, 0.5, -0.5, 0.5, 0.5, 2.0], 2.0, "diagonal", vfcert.Limits(kc_max=100, ke_max=100),
                         30.0, 1, max_depth=1 if args.quick else 3)
    times, profiles = {}, {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp, _profiled() as profile:
            t0 = time.perf_counter()
            _, summary = run_schedule(os.path.join(tmp, "s"), spec, workers=workers, progress=False)
            times[workers] = time.perf_counter() - t0
        profiles[workers] = profile
    print(f"schedule (30 Hz, d = 1, gains <= 100, gamma <= 2, depth {spec['max_depth']}): {summary['boxes']} boxes "
          f"designed, {summary['leaves']} leaves ({summary['certified']} certified, {summary['uncertifiable']} "
          f"uncertifiable); 1 worker {times[1]:.1f} s, 2 workers {times[2]:.1f} s: {times[1] / times[2]:.2f}x "
          "(target >= 1.6x)")
    # where the time goes: the cluster's start, then each octree level (a level waits for the one before)
    p1, p2 = profiles[1], profiles[2]
    print(f"  profile: 2 workers start their cluster and compile in {p2['start']:.1f} s (1 worker: "
          f"{p1['start']:.1f} s); per level, boxes / 1 worker / 2 workers [s]: " + "; ".join(
              f"{b} / {t1:.1f} / {t2:.1f}" for (b, t1), (_, t2) in zip(p1["levels"], p2["levels"])))
    rest = times[2] - p2["start"] - sum(t for _, t in p2["levels"])
    print(f"  without the start-up: {sum(t for _, t in p1['levels']) / sum(t for _, t in p2['levels']):.2f}x; the "
          f"client's own work between levels (leaves, the final dataset) {max(rest, 0.0):.1f} s")


@contextlib.contextmanager
def _profiled():
    """Time the schedule's cluster start and each level's fill (the two things run_schedule waits on)."""
    import vfcert.certify.region.schedule as schedule
    profile = {"start": 0.0, "levels": []}
    fill, shared = schedule.fill, schedule.shared_cluster

    def timed_fill(folder, kind, spec, n, *args, **kwargs):
        t0 = time.perf_counter()
        out = fill(folder, kind, spec, n, *args, **kwargs)
        profile["levels"].append((n, time.perf_counter() - t0))
        return out

    @contextlib.contextmanager
    def timed_cluster(*args, **kwargs):
        t0 = time.perf_counter()
        with shared(*args, **kwargs) as got:
            profile["start"] = time.perf_counter() - t0
            yield got
    schedule.fill, schedule.shared_cluster = timed_fill, timed_cluster
    try:
        yield profile
    finally:
        schedule.fill, schedule.shared_cluster = fill, shared


if __name__ == "__main__":
    main()
