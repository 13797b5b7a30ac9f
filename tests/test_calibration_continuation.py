"""Witnesses the loop reaches: the equilibrium continued from the reference along the ray of an error.

On a +-5 % / +-5 mm box Newton's method from the reference lands on an equilibrium about 0.9 m
and 110-170 deg away, which the loop never comes near (an independent audit followed the
equilibrium out from the reference: it turns unstable at about 0.6 of the ray and ceases to exist
at about 0.83). The printed witness must be the continued one, re-evaluate unstable with the
simulator's own Jacobian, and the smallest unstable scale must be where the continued equilibrium
turns unstable: stable just below it, unstable at it.
"""

import numpy as np
import pytest

from vfcert.camera import grid_features
from vfcert.sim.calibration.box import calibration_analysis
from vfcert.sim.calibration.continuation import continue_equilibrium, pose_distance
from vfcert.sim.calibration.equilibrium import biased_equilibrium, closed_loop_jacobian, stability
from vfcert.sim.calibration.search import search_box

PO = grid_features()
PD = np.array([0.0, 0.0, 1.0])
I3, I6 = np.eye(3), np.eye(6)
K = (24 * I6, 2.4 * I6)


def _growth_of(eq, eps, lay, frame_rate=None, delay=1):
    A = closed_loop_jacobian(*K, eq, PO, eps, lay)[0]
    return stability(A, frame_rate, delay)


def _check_witness_is_reached(a, frame_rate=None):
    w = a.witness
    assert w["equilibrium_kind"] == "continued"
    eps, lay = w["focal_error"], np.array(w["layout_error"])
    ray = continue_equilibrium(PD, I3, PO, eps, lay)
    assert ray.exists and ray.t_end == 1.0
    wq = w["equilibrium"]
    assert np.linalg.norm(ray.equilibrium.p - np.array(wq["p"])) < 1e-9
    assert np.linalg.norm(ray.equilibrium.R - np.array(wq["R"])) < 1e-9
    st = _growth_of(ray.equilibrium, eps, lay, frame_rate)
    assert (not st["stable_continuous"]) or (frame_rate is not None and not st["stable_sampled"])
    # both sides of the smallest unstable scale, along its ray: stable just below, unstable (or gone) at it
    sw = a.search["scale_unstable_witness"]
    e1, l1 = sw["focal_error"], np.array(sw["layout_error"])
    below = continue_equilibrium(PD, I3, PO, 0.99 * e1, 0.99 * l1)
    st = _growth_of(below.equilibrium, 0.99 * e1, 0.99 * l1, frame_rate)
    assert below.exists and st["stable_continuous"] and st.get("stable_sampled", True)
    at = continue_equilibrium(PD, I3, PO, e1, l1)
    if sw["kind"] == "unstable":
        st = _growth_of(at.equilibrium, e1, l1, frame_rate)
        assert at.exists and not (st["stable_continuous"] and st.get("stable_sampled", True))
    else:
        assert not continue_equilibrium(PD, I3, PO, 1.01 * e1, 1.01 * l1).exists


@pytest.mark.slow
def test_the_default_boxs_witness_at_100_hz_is_the_continued_equilibrium():
    a = calibration_analysis(*K, PD, 0.02, 0.002, frame_rate=100, delay=1, starts=0)
    assert a.verdict == "unstable"
    _check_witness_is_reached(a, 100)
    assert 0.9 < a.scale_unstable <= 1.0  # the camera's: x0.97 (the audit's table)


@pytest.mark.slow
def test_a_distant_newton_solution_is_not_printed_as_the_witness():
    a = calibration_analysis(*K, PD, 0.05, 0.005, starts=0)
    assert a.worst["translation_error_mm"] > 500  # the search met the distant solution...
    assert a.witness["translation_error_mm"] < 100  # ...but the witness is where the loop goes
    _check_witness_is_reached(a)
    assert 0.4 < a.scale_unstable < 0.83


def test_the_continued_equilibrium_ceases_to_exist_where_newton_jumps_away():
    s = search_box(*K, PD, I3, PO, 0.05, 0.005, None, 0, starts=0, passes=2, local_iterations=0)
    eps, lay = s["focal_error"], s["layout_error"]
    newton = biased_equilibrium(PD, I3, PO, eps, lay)
    ray = continue_equilibrium(PD, I3, PO, eps, lay)
    assert not ray.exists and 0.5 < ray.t_end < 0.95
    assert pose_distance(newton, ray.equilibrium)[0] > 500
    # the branch exists up to t_end: a Newton solve from it at t_end reproduces it
    again = biased_equilibrium(PD, I3, PO, ray.t_end * eps, ray.t_end * lay,
                               start=(ray.equilibrium.p, ray.equilibrium.R))
    assert max(pose_distance(again, ray.equilibrium)) < 1e-6


def test_a_small_error_continues_to_newtons_own_solution():
    lay = np.full(PO.shape, 0.001)
    ray = continue_equilibrium(PD, I3, PO, 0.01, lay)
    assert ray.exists and ray.t_end == 1.0
    assert max(pose_distance(ray.equilibrium, biased_equilibrium(PD, I3, PO, 0.01, lay))) < 1e-9
    # a focal error alone is a depth error of eps / (1 + eps) (the pinned closed form)
    only_focal = continue_equilibrium(PD, I3, PO, 0.02, None).equilibrium
    assert only_focal.p - PD == pytest.approx([0, 0, -0.02 / 1.02], abs=1e-12)


def test_a_given_error_past_the_fold_says_its_equilibrium_is_not_the_continued_one(tmp_path, capsys):
    from vfcert.commands import main
    s = search_box(*K, PD, I3, PO, 0.05, 0.005, None, 0, starts=0, passes=2, local_iterations=0)
    f = tmp_path / "layout.csv"
    f.write_text("\n".join(",".join(repr(float(v)) for v in row) for row in s["layout_error"]) + "\n")
    assert main(["calibration", "--kc", "24", "--ke", "2.4", "--focal-tolerance", "0", "--layout-tolerance", "0",
                 "--focal-error", repr(s["focal_error"]), "--layout-error", str(f)]) == 0
    line = next(r for r in capsys.readouterr().out.splitlines() if r.startswith("given error: equilibrium"))
    assert "ceases to exist at x0." in line
    # and a small error is analysed at its continued equilibrium, without that row
    assert main(["calibration", "--kc", "24", "--ke", "2.4", "--focal-tolerance", "0", "--layout-tolerance", "0",
                 "--focal-error", "0.01"]) == 0
    assert "given error: equilibrium" not in capsys.readouterr().out
