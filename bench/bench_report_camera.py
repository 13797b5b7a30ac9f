"""Benchmark of the report's camera column (issue 30): what the proven region on the study's camera costs.

Run: ``python bench/bench_report_camera.py`` (``--quick``: the camera proof alone, not the studies).

1. The camera proof of the set designed for 30 Hz, d = 1 (the only one of the study's four sets above F_min
   there), from its continuous region: the full search (``roa --frame-rate``'s, the frame level to 2 %, every
   storage LMI at up to four tolerances) against the report's (``COARSE_SEARCH``: to 12 %, one tolerance), in
   this run, one thread, with the levels each proves (both re-checked by the solver-free re-derivation).
2. ``run_study()`` on the default processes with the camera column and with it replaced by a stub that costs
   nothing, alternated, wall and CPU time: the column's added time.

Timings on a shared machine vary with its load; the ratios of one run are what to compare.
"""

import os
import sys
import time

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ.setdefault(_k, "1")


def _cpu():
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def camera_proofs():
    import numpy as np
    from vfcert.certify import Limits, design
    from vfcert.certify.realloop.camera.proof import COARSE_SEARCH
    from vfcert.certify.realloop.camera.record import verify_camera_storage
    from vfcert.certify.sampled.bracket import Camera
    from vfcert.sim.roa.analysis import region_of_attraction
    from vfcert.sim.roa.camera import camera_region
    p_d = np.array([0.0, 0.0, 1.0])
    c = design(p_d, "diagonal", Limits(kc_max=100, ke_max=100), certificate="tight", camera=Camera(30, 1)).certificate
    cont = region_of_attraction(c.K_c, c.K_e, p_d, samples=1500)
    out = {}
    for name, search in (("full", None), ("report (COARSE_SEARCH)", COARSE_SEARCH)):
        t = time.perf_counter()
        res = camera_region(cont, 30.0, 1, starts=0, search=search)
        dt = time.perf_counter() - t
        lvl = verify_camera_storage(res.storage_camera, c.K_c, c.K_e, p_d, np.eye(3), cont.camera["features"])
        assert abs(lvl - res.level_proven) <= 1e-12 * lvl
        out[name] = dt
        print(f"camera proof, {name}: {dt:.1f} s, {len(res.storage_camera['tried'])} levels tried, "
              f"proven V <= {res.level_proven:.4g} (re-derived without a solver), continuous {cont.level_proven:.4g}")
    print(f"  the report's search is {out['full'] / out['report (COARSE_SEARCH)']:.2f}x faster")


def _stub(cont, camera, R_d=None):
    """The camera column's task at no cost (module level: a helper gets it by name)."""
    return {"reason": "stub (benchmark)"}


def studies(rounds=2):
    import vfcert.reports.camera_study as cs
    import vfcert.reports.study as st
    real = st.real_loop_camera_record
    stub = _stub
    walls = {"with": [], "without": []}
    cpus = {"with": [], "without": []}
    for _ in range(rounds):
        for which in ("without", "with"):
            st.real_loop_camera_record = real if which == "with" else stub
            t, c = time.perf_counter(), _cpu()
            st.run_study(progress=False)
            walls[which].append(time.perf_counter() - t)
            cpus[which].append(_cpu() - c)
    st.real_loop_camera_record = real
    assert cs.real_loop_camera_record is real
    for which in ("without", "with"):
        print(f"run_study() {which} the camera column: wall " + ", ".join(f"{w:.1f}" for w in walls[which])
              + " s; CPU (this process and its helpers) " + ", ".join(f"{c:.1f}" for c in cpus[which]) + " s")
    dw = min(walls["with"]) - min(walls["without"])
    dc = min(cpus["with"]) - min(cpus["without"])
    print(f"  the camera column adds {dw:.1f} s wall ({dw / min(walls['without']) * 100:.0f} %), {dc:.1f} s CPU "
          "(best of each)")


if __name__ == "__main__":
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    camera_proofs()
    if "--quick" not in sys.argv:
        studies()
