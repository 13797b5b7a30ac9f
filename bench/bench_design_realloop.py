"""Benchmark: one real-loop design (vfcert design --real-loop), in one run.

Prints, measured in this run (a shared machine: timings vary with its load):
* the bound's level-independent constants, once a pose (the cache every later design reuses);
* one real-loop design at a required level once they are cached (target <= 30 s on one core),
  against the straightforward way: the same SDP written from scratch (no compiled DPP problem)
  and the same re-verification;
* one ``--target-gamma`` design (a bisection over the level, an SDP and a re-verification a step).

Run: ``python bench/bench_design_realloop.py [--quick]`` (``--quick``: fewer repeats).
"""

import argparse
import math
import time
import warnings

import numpy as np

from timing import best_time  # bench/: the script's own folder is on the path
from vfcert.camera import grid_features
from vfcert.certify.design.realloop.design import RealLoop, realloop_design, verify_real_loop
from vfcert.certify.limits import Limits
from vfcert.certify.model import M
from vfcert.certify.realloop.proof import _REFERENCE_CACHE, _jacobian_derivatives, n_ratio_bound


def _straightforward(level, pd, po, lim):
    """The same design the obvious way: the SDP built afresh from K = M^T diag(K_c, K_e) M, then re-verified."""
    import cvxpy as cp
    rho = n_ratio_bound(level, pd, np.eye(3), po).ratio
    kc, kep, ker = cp.Variable(6), cp.Variable(3), cp.Variable()
    Kc, Ke = cp.diag(kc), cp.diag(cp.hstack([kep, ker, ker, ker]))
    Mm = M(pd)
    Km = Mm.T @ cp.bmat([[Kc, np.zeros((6, 6))], [np.zeros((6, 6)), Ke]]) @ Mm
    Km = 0.5 * (Km + Km.T)
    En, E0 = cp.vstack([Ke, -Ke]), np.vstack([np.zeros((6, 6)), np.eye(6)])
    tau, g2 = cp.Variable(), cp.Variable()
    Pi = np.diag([0.0] * 6 + [1.0] * 6)
    L = cp.bmat([[Km - 0.5 * np.eye(12) - rho ** 2 * tau * Pi, -0.5 * E0, -0.5 * En],
                 [-0.5 * E0.T, 0.5 * g2 * np.eye(6), np.zeros((6, 6))],
                 [-0.5 * En.T, np.zeros((6, 6)), tau * np.eye(6)]])
    cons = [0.5 * (L + L.T) >> 0, tau >= 0, kc <= lim.kc_max, kep <= lim.ke_max, ker <= lim.ke_max,
            lim.rate_max * np.eye(12) - Km >> 0]
    with warnings.catch_warnings():  # an inaccurate solve still gives gains to verify
        warnings.simplefilter("ignore", UserWarning)
        cp.Problem(cp.Minimize(g2), cons).solve(solver=cp.CLARABEL)
    cam = {"focal_length": 800.0, "image_size": [640.0, 480.0], "min_depth": 0.1, "features": po.tolist()}
    return verify_real_loop(np.diag(kc.value), np.diag(np.r_[kep.value, [ker.value] * 3]), pd, np.eye(3), cam, level)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    args = ap.parse_args()
    repeat = 2 if args.quick else 5
    pd, po = np.array([0.0, 0.0, 1.0]), grid_features()
    lim = Limits(kc_max=100, ke_max=100, rate_max=60)
    _REFERENCE_CACHE.clear()
    t0 = time.perf_counter()
    _jacobian_derivatives(pd, np.eye(3), po)
    t_forms = time.perf_counter() - t0
    level = 0.002
    realloop_design(pd, None, "diagonal", lim, RealLoop(level=level))  # compiles the DPP problem once
    t_design = best_time(lambda: realloop_design(pd, None, "diagonal", lim, RealLoop(level=level)), repeat)
    t_plain = best_time(lambda: _straightforward(level, pd, po, lim), repeat)
    d = realloop_design(pd, None, "diagonal", lim, RealLoop(level=level))
    ref = _straightforward(level, pd, po, lim)
    print(f"the bound's constants of the pose: {t_forms:.2f} s once (cached for every later design)")
    print(f"one real-loop design at level {level:g} (diagonal <= 100, lambda_max(K) <= 60): {t_design:.3f} s "
          f"(target <= 30 s on one core); the straightforward way {t_plain:.3f} s ({t_plain / t_design:.2g}x); "
          f"local gamma {d.real_loop['local_gamma']:.6g} against {ref['local_gamma']:.6g} "
          f"(relative difference {abs(d.real_loop['local_gamma'] / ref['local_gamma'] - 1):.1e})")
    t0 = time.perf_counter()
    g = realloop_design(pd, None, "diagonal", lim, RealLoop(target_gamma=0.8))
    t_target = time.perf_counter() - t0
    r = g.real_loop
    print(f"one --target-gamma 0.8 design: {t_target:.2f} s; the largest proven level {r['level']:.6g} "
          f"({r['radius_translation_mm']:.3g} mm or {r['radius_rotation_deg']:.3g} deg), local gamma "
          f"{r['local_gamma']:.6g}" + ("" if math.isfinite(r["local_gamma"]) else " (none)"))
    print("2 workers against 1: not applicable (one SDP, or a bisection whose steps depend on each other)")


if __name__ == "__main__":
    main()
