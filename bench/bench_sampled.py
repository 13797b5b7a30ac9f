"""Benchmark: the sampled-loop gain and the design for a camera, against the straightforward ways.

Prints, measured in this run:
* gamma_sampled per gain set (target <= 50 ms) and its ratio against the fast-sampling
  lower bound at N = 64 (the lifted system swept over frequency);
* the bracket's width and time close to F_min (1.001 and 1.0001 F_min, d = 0 and 1);
* the design at a frame rate against the continuous design (target <= 1.5x its time).

Run: ``python bench/bench_sampled.py``
"""

import argparse
import time

import numpy as np

import vfcert
from vfcert.certify import K
from vfcert.certify.sampled.bracket import Camera, gamma_fast_sampling_lower, gamma_sampled, min_frame_rate


def _best(f, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a small size (CI starts every benchmark this way)")
    args = ap.parse_args()
    n_oracle = 8 if args.quick else 64
    pd = [0.0, 0.0, 1.0]
    cases = [("paper 24/2.4, 60 Hz d=0", 24, 2.4, 60, 0), ("paper 72/24, 230 Hz d=1", 72, 24, 230, 1)]
    for name, kc, ke, F, d in cases:
        Km = K(kc * np.eye(6), ke * np.eye(6), pd)
        t_s, g = _best(lambda: gamma_sampled(Km, F, d))
        t_f, lb = _best(lambda: gamma_fast_sampling_lower(Km, F, d, N=n_oracle), repeat=1)
        print(f"gamma_sampled {name}: [{g.lower:.8g}, {g.upper:.8g}] in {1e3 * t_s:.0f} ms "
              f"(target <= 50 ms); fast sampling N={n_oracle}: {lb:.8g} in {1e3 * t_f:.0f} ms: {t_f / t_s:.2g}x")
    for kc, ke in ((24, 2.4),) if args.quick else ((24, 2.4), (72, 24)):
        Km = K(kc * np.eye(6), ke * np.eye(6), pd)
        for d in (0,) if args.quick else (0, 1):
            for rel in (1e-3, 1e-4):
                F = min_frame_rate(Km, d) * (1 + rel)
                t_s, g = _best(lambda: gamma_sampled(Km, F, d), repeat=1)
                width = "none (no upper end)" if g.upper is None else f"{g.upper / g.lower - 1:.2g}"
                print(f"near F_min {kc}/{ke} d={d} F = F_min (1 + {rel:g}): [{g.lower:.8g}, {g.upper if g.upper is None else f'{g.upper:.8g}'}] "
                      f"width {width} in {1e3 * t_s:.0f} ms ({g.tests} storage tests)")
    limits = vfcert.Limits(kc_max=100, ke_max=100)
    vfcert.design(pd, "diagonal", limits)  # compile once
    t_c, _ = _best(lambda: vfcert.design(pd, "diagonal", limits))
    cam = Camera(30, 1)
    t_cam, d = _best(lambda: vfcert.design(pd, "diagonal", limits, camera=cam))
    rate_only = vfcert.Limits(kc_max=100, ke_max=100, rate_max=d.camera["rate_bound"])
    vfcert.design(pd, "diagonal", rate_only)  # compile once
    t_sdp, _ = _best(lambda: vfcert.design(pd, "diagonal", rate_only))
    print(f"design diagonal: continuous {1e3 * t_c:.0f} ms, for a 30 Hz d=1 camera {1e3 * t_cam:.0f} ms: "
          f"{t_cam / t_c:.2g}x (target <= 1.5x); of which the SDP with the camera's rate bound "
          f"{1e3 * t_sdp:.0f} ms ({t_sdp / t_c:.2g}x) and gamma_sampled of the result the rest")


if __name__ == "__main__":
    main()
