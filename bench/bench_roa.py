"""Benchmark: the real loop's region of attraction (vfcert roa), proven against sampled, in one run.

Prints, measured in this run:
* the proof of the bound of |n|/|e_e| on one level set (closed forms), from scratch (with the
  reference pose's forms, lifts and SDP certificates, computed once a pose and cached) and per
  further level, against one
  sampled estimate of the same supremum (seeded samples and a local climb), at the proven level;
* the whole ``region_of_attraction`` of each paper gain set (target <= 60 s on one core);
* the proven level against the sampled one, per paper gain set.

The proof has no grid: every bound is a closed form over the whole level set (and the lifts are
eigenvalues of small Gram matrices), so there is no work to spread over workers, and "2 workers
against 1" does not apply (printed as such).

Run: ``python bench/bench_roa.py [--quick]`` (``--quick``: fewer samples and repeats).
"""

import argparse
import time

import numpy as np

from timing import best_time  # bench/: the script's own folder is on the path
from vfcert.camera import grid_features
from vfcert.memo import clear_all
from vfcert.sim.roa.analysis import region_of_attraction
from vfcert.certify.realloop.proof import _REFERENCE_CACHE, _jacobian_derivatives, n_ratio_bound
from vfcert.sim.roa.sampled import sampled_n_ratio


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer samples and repeats")
    args = ap.parse_args()
    samples, repeat = (500, 2) if args.quick else (4000, 5)
    pd, Rd, po = np.array([0.0, 0.0, 1.0]), np.eye(3), grid_features()
    for kc, ke in ((24.0, 2.4), (72.0, 24.0)):
        t0 = time.perf_counter()
        r = region_of_attraction(kc, ke, samples=samples)
        t_all = time.perf_counter() - t0
        c = r.level_proven
        t_proof = best_time(lambda: (_REFERENCE_CACHE.clear(), n_ratio_bound(c, pd, Rd, po)), repeat)
        ref = _jacobian_derivatives(pd, Rd, po)
        t_level = best_time(lambda: n_ratio_bound(c, pd, Rd, po, ref), repeat)
        # each time from scratch (a process answers a repeated level from its memo)
        t_sample = best_time(lambda: (clear_all(), sampled_n_ratio(c, pd, Rd, po, samples=samples)), repeat)
        print(f"{kc:g}/{ke:g}: region_of_attraction {t_all:.2f} s (target <= 60 s); the proof at the proven level "
              f"{1e3 * t_proof:.1f} ms from scratch ({1e3 * t_level:.2f} ms a further level), one sampled estimate "
              f"({samples} samples) {1e3 * t_sample:.1f} ms: {t_sample / t_proof:.2g}x and {t_sample / t_level:.0f}x")
        print(f"  proven level {c:.4g} ({r.radius_translation_mm:.3g} mm, {r.radius_rotation_deg:.3g} deg; binds "
              f"{r.binding}) against sampled {r.level_sampled:.4g} ({r.radius_translation_mm_sampled:.3g} mm, "
              f"{r.radius_rotation_deg_sampled:.3g} deg; binds {r.binding_sampled}): "
              f"{c / r.level_sampled:.2f} of it (target >= 0.4{'' if c >= 0.4 * r.level_sampled else ', NOT met'}), "
              f"{r.radius_translation_mm_sampled / r.radius_translation_mm:.1f}x in distance; |n|/|e_e| at the proven level: bound {r.proof['n_bound']['ratio']:.4g}, sampled "
              f"{r.proof['sampled_ratio_at_level']:.3g} ({r.proof['n_bound']['ratio'] / r.proof['sampled_ratio_at_level']:.0f}x)")
    print("2 workers against 1: not applicable (the proof is a closed form over the level set, no grid to spread)")


if __name__ == "__main__":
    main()
