"""What the benchmarks share: the best of a few timed calls."""

import time


def best_time(f, repeat=5):
    """The shortest of ``repeat`` wall-clock timings of ``f()`` [s]."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)
