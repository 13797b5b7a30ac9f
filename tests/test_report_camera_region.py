"""The report's camera column: the proven region of the real loop on the study's camera, per gain set.

The record is ``vfcert roa --frame-rate F --delay D`` from the set's continuous region with the report's
cheaper level search (:data:`vfcert.certify.realloop.camera.proof.COARSE_SEARCH`); below F_min it is the
verdict "not stable at this frame rate" at no cost. Every proven number is re-derived here without a solver
(:func:`vfcert.certify.realloop.camera.record.verify_camera_storage`).
"""

import time

import numpy as np
import pytest
from vfcert.certify.realloop.camera.proof import COARSE_SEARCH, UNSTABLE
from vfcert.certify.realloop.camera.record import verify_camera_storage
from vfcert.certify.sampled.bracket import Camera
from vfcert.reports.camera_study import real_loop_camera_record
from vfcert.reports.fmt import camera_region_cell
from vfcert.sim.roa.analysis import region_of_attraction

KC, KE = 24.0 * np.eye(6), 2.4 * np.eye(6)  # the paper's first set (Section 6)
P_D = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def cont():
    """The continuous region of 24/2.4 as the study computes it (1500 samples a level)."""
    return region_of_attraction(KC, KE, P_D, samples=1500)


def test_below_f_min_the_cell_says_not_stable_and_costs_nothing(cont):
    # 24/2.4 at d = 1: F_min (lambda_max(K) / delay_constant(1)) is above 30 Hz
    t0 = time.perf_counter()
    rec = real_loop_camera_record(cont, Camera(30.0, 1))
    took = time.perf_counter() - t0
    assert rec["level_proven"] == 0 and rec["reason"] == UNSTABLE and rec["binding"] == "unstable"
    assert rec["storage_camera"] is None and rec["proof"]["f_min"] > 30.0
    assert took < 2.0, took  # no SDP, no reference forms: a generous bound on a busy machine
    cell = camera_region_cell(rec, cont.to_dict())
    assert cell.startswith(UNSTABLE) and "F_min" in cell


def test_above_f_min_the_level_is_proven_and_re_derives_without_a_solver(cont):
    # (c) of issue 30: 24/2.4 at 200 Hz, d = 0 (the cheapest camera proof: 0.6 s)
    rec = real_loop_camera_record(cont, Camera(200.0, 0))
    assert rec["level_proven"] > 0 and rec["reason"] is None
    assert rec["camera"]["frame_rate"] == 200.0 and rec["camera"]["delay"] == 0
    assert rec["proof"]["search"] == {k: list(v) if isinstance(v, tuple) else v for k, v in COARSE_SEARCH.items()}
    assert rec["sampled"]["starts"] == 0 and "sampled, not proven" in rec["sampled"]["label"]
    # the level is what the stored storage proves, every bound recomputed from the gains
    lvl = verify_camera_storage(rec["storage_camera"], KC, KE, P_D, np.eye(3), cont.camera["features"])
    assert lvl == pytest.approx(rec["level_proven"], rel=1e-12)
    assert rec["level_proven"] <= rec["continuous"]["level_proven"] * (1 + 1e-12)
    cell = camera_region_cell(rec, cont.to_dict())
    assert cell.startswith("proven V ≤") and "mm" in cell and "°" in cell and "12 %" in cell
    # a forged storage does not re-derive (the check can fail)
    forged = dict(rec["storage_camera"], tau_n=rec["storage_camera"]["tau_n"] * 0.5)
    from vfcert.errors import GainFileError
    with pytest.raises(GainFileError):
        verify_camera_storage(forged, KC, KE, P_D, np.eye(3), cont.camera["features"])


def test_no_continuous_region_gives_a_reason_not_a_level():
    rec = real_loop_camera_record({"reason": "rho* = 0"}, Camera(30.0, 1))
    assert set(rec) == {"reason"} and "rho* = 0" in rec["reason"]
    assert camera_region_cell(rec).startswith("n/a (")
    assert camera_region_cell(None) == "n/a"


@pytest.mark.slow
def test_the_coarse_search_of_the_30_hz_design_is_proven_and_near_the_full_one():
    """The study's camera set (a): the report's search proves a level the solver-free check re-derives, at most
    12 % (one bracket) below the full search's 2.152e-3 (report-cam30, bench_roa), in three solves."""
    from vfcert.certify import Limits, design
    dc = design(P_D, "diagonal", Limits(kc_max=100, ke_max=100), certificate="tight", camera=Camera(30, 1))
    c = dc.certificate
    cont = region_of_attraction(c.K_c, c.K_e, P_D, samples=1500)
    rec = real_loop_camera_record(cont, Camera(30.0, 1))
    lvl = verify_camera_storage(rec["storage_camera"], c.K_c, c.K_e, P_D, np.eye(3), cont.camera["features"])
    assert lvl == pytest.approx(rec["level_proven"], rel=1e-12)
    assert 2.152e-3 / 1.12 <= rec["level_proven"] <= cont.level_proven
    assert len(rec["storage_camera"]["tried"]) <= 4
