"""Benchmark: the calibration verdicts' scales, the proof with the blocks scaled against the one-norm proof.

Prints, measured in this run, for the issue's three cases (24/2.4 at 100 Hz, d = 1; the set the
report designs for 30 Hz, d = 1, at 30 Hz; 72/24 continuous), on the default box (+-2 %, +-2 mm):

* ``scale_proven`` with the D-scaled small gain (today's proof: the one-norm small gain only),
  ``scale_unstable`` (where the equilibrium continued from the reference turns unstable) and the
  ratio of the two;
* the proof of one box at ``scale_proven``: its time, against the one-norm proof of the same box
  (which fails there when the scaling is what closes it: its time still counts), same run.

Timings are on whatever machine runs it (a shared one, busy, gives wider spreads).
Run: ``python bench/bench_calibration.py [--quick]``
"""

import argparse
import time

import numpy as np
from vfcert.certify import Limits, design
from vfcert.certify.realloop import calibration as proof
from vfcert.certify.sampled.bracket import Camera
from vfcert.sim.calibration.box import calibration_analysis

from vfcert.camera import grid_features

PD = np.array([0.0, 0.0, 1.0])
PO = grid_features()


def _one_norm_only(K_c, K_e, t, fr, d):
    """Today's proof: the small gain with one norm only (the scaled fallback switched off)."""
    saved_c, saved_d = proof._scaled_check, proof._scaled_brl
    proof._scaled_check = lambda *a, **k: {"verified": False, "reason": "off"}
    proof._scaled_brl = lambda *a, **k: {"verified": False, "reason": "off"}
    try:
        return proof.prove_box(K_c, K_e, PD, np.eye(3), PO, 0.02 * t, 0.002 * t, fr, d)
    finally:
        proof._scaled_check, proof._scaled_brl = saved_c, saved_d


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the first case only")
    args = ap.parse_args()
    I6 = np.eye(6)
    d30 = design(PD, "diagonal", Limits(kc_max=100.0, ke_max=100.0), certificate="tight",
                 camera=Camera(30.0, 1)).certificate
    cases = [("24/2.4, 100 Hz, d = 1", 24 * I6, 2.4 * I6, 100.0, 1),
             ("designed for 30 Hz, at 30 Hz, d = 1", d30.K_c, d30.K_e, 30.0, 1),
             ("72/24, continuous", 72 * I6, 24 * I6, None, 0)]
    for name, Kc, Ke, fr, d in cases[:1] if args.quick else cases:
        t0 = time.perf_counter()
        a = calibration_analysis(Kc, Ke, PD, 0.02, 0.002, frame_rate=fr, delay=d, starts=0)
        t_all = time.perf_counter() - t0
        s = a.scale_proven
        t0 = time.perf_counter()
        p = proof.prove_box(Kc, Ke, PD, np.eye(3), PO, 0.02 * s, 0.002 * s, fr, d)
        t_scaled = time.perf_counter() - t0
        t0 = time.perf_counter()
        q = _one_norm_only(Kc, Ke, s, fr, d)
        t_norm = time.perf_counter() - t0
        print(f"{name}: scale_proven x{s:.4g} ({p['proven']}), scale_unstable "
              f"{'none' if a.scale_unstable is None else f'x{a.scale_unstable:.3g}'}"
              f"{'' if a.scale_unstable is None else f' ({a.scale_unstable / s:.0f}x apart)'}; "
              f"proof of that box {t_scaled:.2f} s (one norm alone {t_norm:.2f} s, proven: {q['proven']}; "
              f"ratio {t_scaled / t_norm:.1f}); whole analysis {t_all:.1f} s")


if __name__ == "__main__":
    main()
