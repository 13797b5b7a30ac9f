"""Benchmark: the real loop's region of attraction (vfcert roa), proven against sampled, in one run.

Prints, measured in this run:
* the proof of the bound of |n|/|e_e| on one level set (closed forms), from scratch (with the
  reference pose's forms, lifts and SDP certificates, computed once a pose and cached) and per
  further level, against one
  sampled estimate of the same supremum (seeded samples and a local climb), at the proven level;
* the whole ``region_of_attraction`` of each paper gain set (target <= 60 s on one core);
* the proven level against the sampled one, per paper gain set;
* on a camera (``roa --frame-rate F --delay D``), for (a) the set the study designs for its 30 Hz,
  d = 1 camera, (b) 24/2.4 at 100 Hz, d = 1, (c) 24/2.4 at 200 Hz, d = 0 (``--quick``: (c) only):
  the camera proof's time (target <= 60 s on one core), the camera basin's simulations, and the
  proven camera level against the continuous one and against the sampled camera basin.

BLAS and Clarabel run on one thread (set below before numpy loads): the target is for one core.

The proof has no grid: every bound is a closed form over the whole level set (and the lifts are
eigenvalues of small Gram matrices), so there is no work to spread over workers, and "2 workers
against 1" does not apply (printed as such).

Run: ``python bench/bench_roa.py [--quick]`` (``--quick``: fewer samples and repeats).
"""

import argparse
import os
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one core: the target's terms (a shared machine's threads fight otherwise)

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
    _camera_cases(args.quick)


def _camera_cases(quick):
    """The camera proof of the three judged cases: its time and its level against the continuous and the sampled one."""
    from vfcert.certify.design import design
    from vfcert.certify.limits import Limits
    from vfcert.certify.sampled.bracket import Camera
    cases = []
    if not quick:
        c30 = design(np.array([0.0, 0.0, 1.0]), "diagonal", Limits(kc_max=100.0, ke_max=100.0), certificate="tight",
                     camera=Camera(30.0, 1)).certificate
        cases += [("(a) the 30 Hz design, d = 1", c30.K_c, c30.K_e, 30.0, 1),
                  ("(b) 24/2.4 at 100 Hz, d = 1", 24.0, 2.4, 100.0, 1)]
    cases.append(("(c) 24/2.4 at 200 Hz, d = 0", 24.0, 2.4, 200.0, 0))
    for name, kc, ke, F, d in cases:
        t0 = time.perf_counter()
        cont = region_of_attraction(kc, ke, samples=500)
        t_cont = time.perf_counter() - t0
        t0 = time.perf_counter()
        r = region_of_attraction(kc, ke, samples=500, frame_rate=F, delay=d)
        t_all = time.perf_counter() - t0
        t_proof = r.proof["seconds"]
        c, cc = r.level_proven, cont.level_proven
        print(f"camera {name}: the camera proof {t_proof:.1f} s (target <= 60 s on one core; "
              f"{'met' if t_proof <= 60 else 'NOT met'}), the camera basin's runs {t_all - t_proof - t_cont:.1f} s "
              f"({r.sampled['starts']} starts a level, {len(r.sampled['levels_tried'])} levels)")
        print(f"  proven {c:.4g} ({r.radius_translation_mm:.3g} mm, {r.radius_rotation_deg:.3g} deg; binds {r.binding}; "
              f"theta {r.proof.get('theta', 0):.3g}) against continuous {cc:.4g}: {c / cc:.2f}x (target >= 0.5x"
              f"{'' if c >= 0.5 * cc else ', NOT met'}); camera basin {r.level_sampled:.4g} (sampled, not proven; "
              f"first failure {_g(r.sampled['first_failure'])}, {r.sampled['failure']}): proven is "
              f"{c / r.level_sampled:.2f} of it")


def _g(x):
    return "none" if x is None else f"{x:.4g}"


if __name__ == "__main__":
    main()
