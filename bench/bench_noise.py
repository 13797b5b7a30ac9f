"""Benchmark: the measurement channel, the calibration analysis and Monte-Carlo bookkeeping, in one run.

Prints, measured in this run:
* the gamma_w - gamma_n frontier (10 points, both storages and the floor) per paper gain set
  (target <= 100 ms), against one point of it (``noise_gains`` at one gamma_w);
* the calibration verdict over the default box (2 % focal, 2 mm layout) with a 100 Hz camera and
  one frame of latency (the search for a witness, the proven and the witnessed scales) per paper
  gain set and in continuous time (target <= 10 s), against one biased equilibrium and its
  Jacobian, and the proof of one box against the same;
* Monte-Carlo runs with calibration errors (``montecarlo_chunk``: the run, (52) and (52') for
  each storage, the predicted final pose) against the compiled kernel running the same runs
  with nothing else (``simulate`` on each run's draws): throughput ratio (target >= 50 %).

Run: ``python bench/bench_noise.py [--quick] [--runs N]``
"""

import argparse
import json
import os
import tempfile
import time

import numpy as np

import vfcert
from timing import best_time  # bench/: the script's own folder is on the path
from vfcert.certify.noise import frontier, noise_gains
from vfcert.sim.calibration.equilibrium import biased_equilibrium, closed_loop_jacobian
from vfcert.memo import clear_all
from vfcert.sim.calibration.box import calibration_analysis
from vfcert.certify.realloop.calibration import prove_box
from vfcert.camera import grid_features
from vfcert.sim.montecarlo import montecarlo_chunk, montecarlo_spec, run_inputs

PD = [0.0, 0.0, 1.0]
SETS = ((24.0, 2.4), (72.0, 24.0))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and 10 Monte-Carlo runs")
    ap.add_argument("--runs", type=int, default=None, help="Monte-Carlo runs (default 200; --quick 10)")
    args = ap.parse_args()
    repeat = 2 if args.quick else 5
    runs = args.runs or (10 if args.quick else 200)
    I6 = np.eye(6)
    print("measurement channel and calibration (best of", repeat, "repeats)")
    for kc, ke in SETS:
        t_front = best_time(lambda: frontier(kc * I6, ke * I6, PD), repeat)
        t_point = best_time(lambda: noise_gains(kc * I6, ke * I6, PD, 1.0), repeat)
        print(f"  {kc:g}/{ke:g}: frontier (10 points) {1e3 * t_front:.1f} ms (target <= 100 ms; "
              f"{t_front / t_point:.1f}x one point, {1e3 * t_point:.1f} ms)")

        def one():
            eq = biased_equilibrium(PD, focal_error=0.02)
            closed_loop_jacobian(kc * I6, ke * I6, eq, focal_error=0.02)
        t_one = best_time(one, repeat)
        cam = 100.0 if kc == 24 else 300.0  # 72/24 needs F >= 215.5 Hz at d = 1 even at exact calibration
        for F in (cam, None):
            res = []
            # from scratch: no equilibrium of an earlier analysis in this process's memos
            t_cal = best_time(lambda: (clear_all(), res.append(calibration_analysis(
                kc * I6, ke * I6, PD, frame_rate=F, delay=1 if F else 0))), 1)
            a = res[-1]
            where = f"at {F:g} Hz, d = 1" if F else "continuous"
            print(f"  {kc:g}/{ke:g}: calibration verdict of the default box {where}: {t_cal:.2f} s (target <= 10 s; "
                  f"{t_cal / t_one:.0f}x one equilibrium and its Jacobian, {1e3 * t_one:.1f} ms): {a.verdict}, "
                  f"{a.search.get('evaluations', 0)} evaluations, scale proven x{a.scale_proven:.3g} "
                  f"(±{100 * a.proven_box['focal']:.3g} %, ±{1e3 * a.proven_box['layout']:.3g} mm), witnessed "
                  + ("none" if a.scale_unstable is None else f"x{a.scale_unstable:.3g}"))
        t_proof = best_time(lambda: prove_box(kc * I6, ke * I6, PD, np.eye(3), grid_features(), 2e-5, 2e-6, cam, 1),
                            repeat)
        print(f"  {kc:g}/{ke:g}: the proof of one box (±0.002 %, ±0.002 mm, {cam:g} Hz, d = 1): {1e3 * t_proof:.0f} ms "
              f"({t_proof / t_one:.0f}x one equilibrium and its Jacobian)")

    with tempfile.TemporaryDirectory() as tmp:
        d = vfcert.design(PD, "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
        content = json.loads(open(d.save(os.path.join(tmp, "g.json"))).read())
    spec = montecarlo_spec(content, runs, seed=1)  # 2 % focal, 2 mm layout, 4 s runs (the defaults)
    cert = d.certificate
    vfcert.simulate(24, 2.4, PD, "static", vfcert.LoopConfig(step=4e-3))  # load the compiled kernel
    t0 = time.perf_counter()
    rows = montecarlo_chunk({"spec": spec, "start": 0, "stop": runs})
    t_mc = time.perf_counter() - t0
    t0 = time.perf_counter()
    for i in range(runs):
        p_d, sc, cfg, init, _ = run_inputs(spec, i)
        vfcert.simulate(cert.K_c, cert.K_e, p_d, sc, cfg, init=init)
    t_raw = time.perf_counter() - t0
    held = sum(1 for r in rows if r.get("two_channel_held_theorem2") and r.get("two_channel_held_tight"))
    print(f"Monte-Carlo, {runs} runs of 4 s with calibration errors (24/2.4): {runs / t_mc:.1f} runs/s with the "
          f"bookkeeping, {runs / t_raw:.1f} runs/s the bare runs: {t_raw / t_mc:.0%} of the compiled kernel's "
          f"throughput (target >= 50 %); (52') held in {held}/{runs}")


if __name__ == "__main__":
    main()
