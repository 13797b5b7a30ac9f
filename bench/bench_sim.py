"""Benchmarks of the simulator (issue 3, section 5).

Run: ``python bench/bench_sim.py``.  Ratios are measured in this run.

1. One paper-scenario run (K_c = 72 I, K_e = 24 I, the stiffer paper gain set)
   against ``bench/straightforward.py`` (solve_ivp RK45 on flattened rotation
   matrices), each tuned to the coarsest setting whose int |e|^2 is within 1e-6
   (relative) of a tight-tolerance reference.
2. A batch of 256 runs against 256 single runs (compiled path), and the same
   for the numpy reference path on a shorter scenario.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import straightforward  # noqa: E402

from vfcert.certify.model import K  # noqa: E402
from vfcert.sim import LoopConfig, PaperScenario, simulate, simulate_batch  # noqa: E402
from vfcert.camera import grid_features  # noqa: E402
from vfcert.sim.loop import simulate_arrays  # noqa: E402

I6 = np.eye(6)
TARGET = 1e-6


def _timed(fn, repeat=1):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return out, best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a small size (CI starts every benchmark this way)")
    args = ap.parse_args()
    Kc, Ke, pd = 72 * I6, 24 * I6, np.array([0, 0, 1.0])
    sc = PaperScenario()
    simulate(Kc, Ke, pd, PaperScenario(duration=0.05), LoopConfig(step=4e-3))  # load the compiled kernel
    ref = simulate(Kc, Ke, pd, sc, LoopConfig(step=2.5e-4)).summary["int_e2"]
    e2_dop, _, _ = straightforward.run(Kc, Ke, pd, grid_features(), 1e-10, 1e-12, method="DOP853")
    print(f"reference int|e|^2 = {ref:.12g} (RKMK4, h = 2.5e-4); DOP853 at rtol 1e-10 differs by "
          f"{abs(e2_dop / ref - 1):.1e}")

    lam = float(np.linalg.eigvalsh(K(Kc, Ke, pd))[-1])
    # steps beyond the integrator's stability limit are refused by the simulator: start below it
    for h in [h for h in (1.6e-2, 8e-3, 4e-3, 2e-3, 1e-3) if h * lam <= 2.5]:
        r, t_ours = _timed(lambda: simulate(Kc, Ke, pd, sc, LoopConfig(step=h)), repeat=3)
        err_ours = abs(r.summary["int_e2"] / ref - 1) if r.ok else np.inf
        if err_ours <= TARGET:
            break
    for rtol in (1e-6,) if args.quick else (1e-5, 1e-6, 1e-7, 1e-8):
        (e2, _, nfev), t_ivp = _timed(lambda: straightforward.run(Kc, Ke, pd, grid_features(), rtol, rtol * 1e-2))
        err_ivp = abs(e2 / ref - 1)
        if err_ivp <= TARGET:
            break
    print(f"single paper run: RKMK4 compiled (h = {h:g}) {t_ours * 1e3:.0f} ms, error {err_ours:.1e}; "
          f"solve_ivp RK45 (rtol = {rtol:g}, {nfev} evaluations) {t_ivp * 1e3:.0f} ms, error {err_ivp:.1e}; "
          f"ratio {t_ivp / t_ours:.1f}x (target >= 5x)")

    n = 16 if args.quick else 256
    rng = np.random.default_rng(0)
    kc = rng.uniform(20, 80, n)
    ke = rng.uniform(2, 30, n)
    Kcs, Kes = kc[:, None, None] * I6, ke[:, None, None] * I6
    cfg = LoopConfig(step=h)
    _, t_batch = _timed(lambda: simulate_batch(Kcs, Kes, pd, sc, cfg))
    _, t_single = _timed(lambda: [simulate(Kcs[i], Kes[i], pd, sc, cfg) for i in range(n)])
    print(f"{n} runs, compiled: batch {t_batch / n * 1e3:.1f} ms/run, single runs {t_single / n * 1e3:.1f} ms/run, "
          f"ratio {t_single / t_batch:.2f}x (target >= 20x)")

    short = PaperScenario(duration=1.0)
    m, m_single = (8, 2) if args.quick else (64, 4)
    _, t_nb = _timed(lambda: simulate_arrays(Kcs[:m], Kes[:m], pd, short, cfg, compiled=False))
    _, t_ns = _timed(lambda: [simulate_arrays(Kcs[i:i + 1], Kes[i:i + 1], pd, short, cfg, compiled=False)
                              for i in range(m_single)])
    print(f"numpy reference path (1 s scenario): batch of {m} {t_nb / m * 1e3:.0f} ms/run, single "
          f"{t_ns / m_single * 1e3:.0f} ms/run, ratio {t_ns / m_single / (t_nb / m):.1f}x")


if __name__ == "__main__":
    main()
