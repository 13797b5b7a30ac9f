"""The calibration analysis against closed forms, the certificates' own matrices and the simulator."""

import json
import subprocess
import sys

import numpy as np
import pytest

import vfcert
from vfcert.certify.sampled.hybrid import spectral_radius
from vfcert.certify.model import K
from vfcert.commands import main
from vfcert.errors import InvalidInputError
from vfcert.lie import e_R
from vfcert.sim.calibration.equilibrium import biased_equilibrium, closed_loop_jacobian, pixel_noise_rms, stability
from vfcert.sim.calibration.box import calibration_analysis
from vfcert.camera import grid_features
from vfcert.sim.loop import LoopConfig

PO = grid_features()
PD = np.array([0.0, 0.0, 1.0])
VERTEX_4MM = np.random.default_rng(0).choice([-1.0, 1.0], size=PO.shape) * 0.004


@pytest.mark.parametrize("kc,ke,pd", [(24, 2.4, [0, 0, 1]), (72, 24, [0, 0, 1]), (10, 30, [0.1, -0.2, 1.5])])
def test_exact_calibration_gives_the_certificates_matrix(kc, ke, pd):
    # at exact calibration the equilibrium is the reference and the Jacobian is similar to -K (47)
    eq = biased_equilibrium(pd)
    assert eq.translation_error_mm == 0 and eq.rotation_error_deg == 0
    A, _, _ = closed_loop_jacobian(kc * np.eye(6), ke * np.eye(6), eq)
    Km = K(kc * np.eye(6), ke * np.eye(6), pd)
    lam = np.sort(np.linalg.eigvals(A).real)
    assert np.allclose(lam, np.sort(-np.linalg.eigvalsh(Km)), rtol=1e-8, atol=1e-8)
    assert np.abs(np.linalg.eigvals(A).imag).max() < 1e-6
    for F, d in ((3 * np.linalg.eigvalsh(Km)[-1], 0), (2 * np.linalg.eigvalsh(Km)[-1], 1)):
        assert stability(A, F, d)["spectral_radius"] == pytest.approx(spectral_radius(Km, F, d), abs=1e-8)


@pytest.mark.parametrize("eps,z", [(0.02, 1.0), (-0.02, 1.0), (0.05, 1.5)])
def test_a_focal_error_is_a_depth_error_of_eps_over_one_plus_eps(eps, z):
    # fronto-parallel planar target: n_ss = eps / (1 + eps) z_d e_z exactly (not to first order), and e_r = -n_ss
    eq = biased_equilibrium([0, 0, z], focal_error=eps)
    assert eq.p - [0, 0, z] == pytest.approx([0, 0, -eps / (1 + eps) * z], abs=1e-12)
    assert eq.translation_error_mm == pytest.approx(1e3 * abs(eps) / (1 + eps) * z, rel=1e-9)
    assert eq.rotation_error_deg < 1e-9 and eq.residual < 1e-12


def test_the_equilibrium_is_where_the_simulator_comes_to_rest():
    d = np.random.default_rng(3).normal(scale=0.002, size=PO.shape)
    eq = biased_equilibrium(PD, focal_error=0.02, layout_error=d)
    cfg = LoopConfig(model_features=PO + d, model_focal_length=800 * 1.02)
    run = vfcert.simulate(24, 2.4, PD, vfcert.StaticScenario(duration=20.0), cfg)
    assert run.ok
    assert run.series["e_r"][-1] == pytest.approx(np.concatenate([eq.p - PD, e_R(eq.R)]), abs=1e-7)


def test_instability_of_the_equilibrium_is_what_the_simulator_shows():
    # the same 4 mm layout error: unstable with 72/24 (the run never rests there), stable with 24/2.4
    eq = biased_equilibrium(PD, layout_error=VERTEX_4MM)
    star = np.concatenate([eq.p - PD, e_R(eq.R)])
    cfg = LoopConfig(model_features=PO + VERTEX_4MM)
    for (kc, ke), stable in (((72, 24), False), ((24, 2.4), True)):
        A, _, _ = closed_loop_jacobian(kc * np.eye(6), ke * np.eye(6), eq, layout_error=VERTEX_4MM)
        assert stability(A)["stable_continuous"] is stable
        run = vfcert.simulate(kc, ke, PD, vfcert.StaticScenario(duration=20.0), cfg)
        gap = np.abs(run.series["e_r"][-2000:] - star).max()
        assert (gap < 1e-6) if stable else (gap > 1e-2)


def test_pixel_noise_rms_matches_a_long_noisy_run():
    pr = pixel_noise_rms(24 * np.eye(6), 2.4 * np.eye(6), PD, 0.5, 40.0, 0)
    sc = vfcert.ConstantTwistScenario(np.zeros(6), duration=60.0, p0=PD)
    cfg = LoopConfig(frame_rate=40.0, noise_px=0.5, seed=1, step=1 / 160)
    init = {"p_bar": PD.copy(), "R_bar": np.eye(3), "p_wc": np.zeros(3), "R_wc": np.eye(3)}
    run = vfcert.simulate(24, 2.4, PD, sc, cfg, init=init)
    late = run.t > 5
    e = np.concatenate([run.series["e_c"], run.series["e_e"]], axis=1)[late]
    assert np.sqrt(np.mean(np.sum(e ** 2, 1))) == pytest.approx(pr["rms_e"], rel=0.1)  # 55 s of one draw
    er = run.series["e_r"][late]
    assert 1e3 * np.sqrt(np.mean(np.sum(er[:, :3] ** 2, 1))) == pytest.approx(pr["rms_translation_mm"], rel=0.1)
    with pytest.raises(vfcert.NotCertifiableError, match="unstable"):
        pixel_noise_rms(24 * np.eye(6), 2.4 * np.eye(6), PD, 0.5, 60.0, 1)  # below F_min(1) = 65.3 Hz


@pytest.mark.slow
def test_tolerance_box_worst_final_error_is_gain_independent():
    a = calibration_analysis(72 * np.eye(6), 24 * np.eye(6), PD, 0.02, 0.002, frame_rate=300, delay=1, starts=0)
    # the worst final error covers the focal error alone
    assert a.worst["translation_error_mm"] >= 1e3 * 0.02 / 1.02
    # the first-order directions' final errors do not depend on the gains
    first = [calibration_analysis(k * np.eye(6), k / 10 * np.eye(6), PD, 0.02, 0.002, starts=0, max_scale=1).worst
             for k in (24, 72)]
    assert first[0]["translation_error_mm"] == pytest.approx(first[1]["translation_error_mm"], rel=1e-12)
    assert a.verdict == "unstable"


@pytest.mark.slow
def test_calibration_command(tmp_path, capsys):
    assert main(["calibration", "--kc", "24", "--ke", "2.4", "--samples", "0", "--frame-rate", "100", "--delay", "1",
                 "--noise", "0.5", "--focal-error", "0.02", "--focal-tolerance", "0.0002", "--layout-tolerance", "2e-5",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["nominal"]["translation_error_mm"] == pytest.approx(1e3 * 0.02 / 1.02, rel=1e-9)
    assert out["nominal"]["stable_sampled"] is True and out["noise"]["rms_e_bound_52prime"] >= out["noise"]["rms_n"]
    assert "gains" in out["gain_independence"] and out["verdict"] == "proven_stable" and out["witness"] is None
    assert out["proof"]["proven"] and out["scale_proven"] >= 1
    bad = tmp_path / "layout.csv"
    bad.write_text("0,0\n")
    proc = subprocess.run([sys.executable, "-m", "vfcert", "calibration", "--kc", "24", "--ke", "2.4",
                           "--layout-error", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and "9 rows" in proc.stderr


@pytest.mark.slow
def test_montecarlo_final_pose_is_the_predicted_equilibrium(tmp_path):
    # 2 % focal and 2 mm layout draws: every settled run ends within 1 % of its biased equilibrium
    pytest.importorskip("pyarrow")
    from vfcert.sim.montecarlo import montecarlo_spec, run_montecarlo, summarise_montecarlo
    d = vfcert.design(PD, "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
    content = json.loads(open(d.save(tmp_path / "g.json")).read())
    ds, _ = run_montecarlo(str(tmp_path / "mc"), montecarlo_spec(content, 4, duration=16.0), 4, workers=1,
                           progress=False)
    s = summarise_montecarlo(ds)
    assert s["final_pose_prediction"]["runs"] == 4 and s["final_pose_prediction"]["max_relative_error"] < 0.01
    assert s["two_channel_held"] == 4 and s["two_channel_failed_runs"] == []


def test_a_noisy_run_settles_into_its_noise_band():
    # per-frame pixel noise keeps e moving; the band is widened by the RMS the linearised loop predicts
    cfg = LoopConfig(frame_rate=100.0, delay=1, noise_px=0.5, seed=2, step=2.5e-3)
    run = vfcert.simulate(24, 2.4, PD, "paper", cfg)
    assert run.ok and run.summary["settled"] is True
    rms = pixel_noise_rms(24 * np.eye(6), 2.4 * np.eye(6), PD, 0.5, 100.0, 1)["rms_e"]
    assert run.summary["settling_band_noise"] == pytest.approx(rms, rel=1e-12)
    quiet = vfcert.simulate(24, 2.4, PD, "paper", LoopConfig(frame_rate=100.0, delay=1, step=2.5e-3))
    assert quiet.summary["settling_band_noise"] is None and quiet.summary["settled"] is True


def test_an_equilibrium_outside_the_image_or_behind_the_camera_is_refused():
    with pytest.raises(InvalidInputError, match="out of the 100 x 100 px image"):
        biased_equilibrium(PD, focal_error=0.02, image_size=(100, 100))
    assert biased_equilibrium(PD, focal_error=0.02, image_size=(1000, 1000)).residual < 1e-12
    with pytest.raises(InvalidInputError, match="behind the camera"):
        biased_equilibrium([0, 0, 0.02], layout_error=np.tile([0.0, 0.0, -0.03], (9, 1)))
