"""The loop a real camera runs: F_min, the sampled-loop gain bracket, design for a camera."""

import json
import math

import numpy as np
import pytest

import vfcert
from vfcert.certify import K
from vfcert.certify.sampled.bracket import (Camera, delay_constant, gamma_fast_sampling_lower, gamma_sampled,
                                    min_frame_rate, spectral_radius)
from vfcert.certify.sampled.lifting import fast_sampling_gain_at, lifted_gain_at
from vfcert.certify.sampled.storage import StorageTest, prove_gain_below
from vfcert.errors import GainFileError, InvalidInputError

PD = [0.0, 0.0, 1.0]
PAPER = [(24.0, 2.4), (72.0, 24.0)]


def _K(kc, ke):
    return K(kc * np.eye(6), ke * np.eye(6), PD)


def test_delay_constants():
    # c_d = 2 sin(pi / (2 (2d + 1))): 2, 1, 2 sin(pi/10)
    assert delay_constant(0) == pytest.approx(2.0, abs=1e-15)
    assert delay_constant(1) == pytest.approx(1.0, abs=1e-15)
    assert delay_constant(2) == pytest.approx(0.6180339887498949, abs=1e-15)


@pytest.mark.parametrize("kc,ke", PAPER)
@pytest.mark.parametrize("d", [0, 1, 2])
def test_min_frame_rate_both_sides(kc, ke, d):
    Km = _K(kc, ke)
    F_min = min_frame_rate(Km, d)
    assert spectral_radius(Km, F_min * (1 + 1e-3), d) < 1.0
    assert spectral_radius(Km, F_min * (1 - 1e-3), d) > 1.0


def test_paper_min_frame_rates():
    # lambda_max(K) = 65.32 and 215.51 1/s at p_d = [0, 0, 1]
    assert min_frame_rate(_K(24, 2.4), 0) == pytest.approx(65.32435421413349 / 2, rel=1e-12)
    assert min_frame_rate(_K(72, 24), 1) == pytest.approx(215.506182977138, rel=1e-12)


@pytest.mark.parametrize("kc,ke,F,d", [(24, 2.4, 60, 0), (24, 2.4, 34, 0), (72, 24, 110, 0),
                                       (72, 24, 230, 1)])
def test_bracket_against_the_fast_sampling_oracle(kc, ke, F, d):
    Km = _K(kc, ke)
    g = gamma_sampled(Km, F, d)
    glin = vfcert.gamma_linear(Km)
    assert g.stable and glin <= g.lower <= g.upper and g.upper / g.lower - 1 <= 1e-4
    # the oracle (w piecewise constant, an independent construction of the lifting) at the lower
    # end's frequency rises as N doubles towards the lower end and never passes the upper one
    vals = [fast_sampling_gain_at(Km, F, d, g.lower_theta, N) for N in (2, 4, 8, 16)]
    assert all(a <= b * (1 + 1e-12) for a, b in zip(vals, vals[1:]))
    assert vals[-1] <= g.upper and vals[-1] <= g.lower * (1 + 1e-12)
    assert g.lower - vals[-1] <= 0.3 * (g.lower - vals[-2]) + 1e-12 * g.lower  # O(1/N^2) from below
    assert gamma_fast_sampling_lower(Km, F, d, 8, n_freq=100) <= g.upper


@pytest.mark.parametrize("kc,ke,rel,d", [(24, 2.4, 1e-3, 0), (72, 24, 1e-4, 1), (24, 2.4, 1e-4, 3),
                                         (72, 24, 2e-3, 2)])
def test_bracket_near_F_min_both_ends_proven(kc, ke, rel, d):
    Km = _K(kc, ke)
    F = min_frame_rate(Km, d) * (1 + rel)
    g = gamma_sampled(Km, F, d)
    assert g.stable and g.upper is not None and g.upper / g.lower - 1 <= 1e-4
    # the lower end is attained: the same value at its frequency, and more inputs cannot lower it
    assert lifted_gain_at(Km, F, d, g.lower_theta) == pytest.approx(g.lower, rel=1e-12)
    assert lifted_gain_at(Km, F, d, g.lower_theta, degree=6) >= g.lower * (1 - 1e-12)
    # the upper end passes the storage test; well below the lower end nothing can
    test = StorageTest(Km, 1 / F, d)
    assert test.passes(g.upper) is not None or prove_gain_below(test, g.upper)[0] == g.upper
    assert prove_gain_below(test, g.lower * (1 - 1e-3))[0] != g.lower * (1 - 1e-3)


def test_issue_reproducer_near_F_min_brackets_the_true_gain():
    # 72/24 at F = 215.5277336 Hz, d = 1: an independent bracket puts the gain in [6.082372, 6.082378]
    g = gamma_sampled(_K(72, 24), 215.5277336, 1)
    assert g.lower <= 6.082378 and g.upper >= 6.082372 and g.upper / g.lower - 1 <= 1e-4


def test_storage_test_is_not_monotone_and_the_search_does_not_assume_it():
    Km = _K(24, 2.4)
    F = min_frame_rate(Km, 0) * (1 + 1e-6)
    test = StorageTest(Km, 1 / F, 0)
    g = gamma_sampled(Km, F, 0)
    assert g.lower > 300 and (g.upper is None or g.lower <= g.upper)
    # continuation proves gammas that a cold start may miss: whatever passes, passes checked
    for gamma in (500.0, 570.0, 600.0):
        proved, _ = prove_gain_below(test, gamma)
        assert proved == gamma


def test_just_above_F_min_never_crashes():
    Km = _K(72, 24)
    g = gamma_sampled(Km, 107.75319924166048, 0)  # F_min (1 + 1e-6)
    assert g.stable and g.lower > 300
    assert (g.upper is None) == (g.reason is not None)
    assert g.upper is None or g.upper >= g.lower


def test_bracket_tends_to_the_linear_floor():
    Km = _K(24, 2.4)
    glin = vfcert.gamma_linear(Km)
    widths = [gamma_sampled(Km, F, 0).upper / glin - 1 for F in (40, 1000)]
    assert widths[1] <= 2e-4 and widths[1] <= widths[0] + 1e-12


def test_unstable_camera_gives_no_bracket():
    g = gamma_sampled(_K(24, 2.4), 30, 1)
    assert not g.stable and g.lower is None and g.upper is None


@pytest.mark.parametrize("kwargs,msg", [({"frame_rate": 0}, "frame rate"), ({"frame_rate": math.nan}, "frame rate"),
                                        ({"frame_rate": -30}, "frame rate"),
                                        ({"frame_rate": 30, "delay": -1}, "delay"),
                                        ({"frame_rate": 30, "delay": 1.5}, "delay"),
                                        ({"frame_rate": 30, "jitter": 0.01}, "jitter")])
def test_camera_bad_input(kwargs, msg):
    with pytest.raises(InvalidInputError, match=msg):
        Camera(**kwargs)


def test_gamma_cli_camera_keys(capsys):
    from vfcert.commands import main
    assert main(["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4", "--frame-rate", "30",
                 "--delay", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("frame_rate", "delay", "min_frame_rate", "stable_at_frame_rate", "gamma_sampled_lower",
                "gamma_sampled_upper"):
        assert key in out
    assert out["stable_at_frame_rate"] is False and out["gamma_sampled_upper"] is None
    assert out["min_frame_rate"] == pytest.approx(65.32435421413349, rel=1e-12)
    assert main(["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4", "--frame-rate", "60",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["stable_at_frame_rate"] is True and out["gamma_sampled_lower"] <= out["gamma_sampled_upper"]


@pytest.mark.parametrize("argv,msg", [(["--frame-rate", "0"], "must be > 0"), (["--frame-rate", "nan"], "finite"),
                                      (["--frame-rate", "30", "--delay", "-1"], "0 to 10"),
                                      (["--frame-rate", "30", "--delay", "1.5"], "whole number"),
                                      (["--frame-rate", "30", "--jitter", "0.001"], "jitter")])
def test_camera_options_refused(argv, msg, capsys):
    from vfcert.commands import main
    try:
        code = main(["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4", *argv])
    except SystemExit as exc:
        code = exc.code
    assert code == 2 and msg in capsys.readouterr().err


@pytest.mark.slow
def test_camera_design_runs_on_its_camera_and_rejects_edits(tmp_path):
    from vfcert.certify.files.gainset import canonical_sha256
    cam = Camera(30, 1)
    d = vfcert.design(PD, "diagonal", vfcert.Limits(kc_max=100, ke_max=100), certificate="tight",
                      camera=cam)
    sampled = d.certificate.bounds["sampled"]
    assert d.rate <= 0.8 * 1.0 * 30 * (1 + 1e-6) and sampled.data["stable"] and sampled.available
    d.save(tmp_path / "g.json")
    vfcert.GainSet.load(tmp_path / "g.json")
    run = vfcert.simulate(d.certificate.K_c, d.certificate.K_e, PD,
                          config=vfcert.LoopConfig(frame_rate=30, delay=1, step=1 / 60))
    assert run.ok, run.status
    content = json.loads((tmp_path / "g.json").read_text())
    edits = [lambda c: c["camera"].__setitem__("frame_rate", 20.0),
             lambda c: c["camera"].__setitem__("stability_margin", 0.5),
             lambda c: c["camera"].__setitem__("delay", 0),
             lambda c: c["bounds"]["sampled"]["data"].__setitem__("min_frame_rate", 1.0),
             lambda c: c["bounds"]["sampled"]["data"].__setitem__("lower", 0.1),
             lambda c: c["bounds"]["sampled"].__setitem__("gamma", 0.5)]
    for edit in edits:
        bad = json.loads(json.dumps(content))
        edit(bad)
        bad["sha256"] = canonical_sha256(bad)  # re-hashed: the content itself must be re-verified
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(GainFileError, match="camera|sampled"):
            vfcert.GainSet.load(tmp_path / "bad.json")


def _rehashed(content, edit, path):
    from vfcert.certify.files.gainset import canonical_sha256
    bad = json.loads(json.dumps(content))
    edit(bad)
    bad["sha256"] = canonical_sha256(bad)  # re-hashed: the content itself must be re-verified
    path.write_text(json.dumps(bad))
    return path


def _set(path, value):
    def edit(c):
        *head, last = path
        node = c
        for k in head:
            node = node[k]
        node[last] = value
    return edit


def test_edited_sampled_records_are_refused(tmp_path):
    # the edits a new user tried that an earlier check accepted: every number is re-derived
    d = vfcert.design(PD, "scalar", vfcert.Limits(kc_max=24, ke_max=2.4), camera=Camera(60, 0))
    d.save(tmp_path / "g.json")
    content = json.loads((tmp_path / "g.json").read_text())
    b = content["bounds"]["sampled"]
    lo, up, floor = b["data"]["lower"], b["gamma"], content["bounds"]["linear"]["gamma"]
    assert lo < up
    edits = {"zero-width bracket": _set(["bounds", "sampled", "data", "lower"], up),
             "lower end at the floor": _set(["bounds", "sampled", "data", "lower"], floor),
             "lower end at the midpoint": _set(["bounds", "sampled", "data", "lower"], 0.5 * (lo + up)),
             "status unstable with a gamma": _set(["bounds", "sampled", "status"], "unstable: x"),
             "status unavailable with a gamma": _set(["bounds", "sampled", "status"], "unavailable: x"),
             "lower end's frequency": _set(["bounds", "sampled", "data", "lower_theta"], 1.0),
             "sampled bound deleted": lambda c: c["bounds"].pop("sampled"),
             "camera record deleted": lambda c: c.pop("camera")}
    for what, edit in edits.items():
        path = _rehashed(content, edit, tmp_path / "bad.json")
        with pytest.raises(GainFileError, match="sampled|camera|status|lower"):
            vfcert.GainSet.load(path)
            pytest.fail(what)


@pytest.mark.slow
@pytest.mark.parametrize("kc,ke", PAPER)
@pytest.mark.parametrize("d", [0, 1])
def test_nonlinear_sampled_loop_on_both_sides_of_F_min(kc, ke, d):
    F_min = min_frame_rate(_K(kc, ke), d)
    runs = {}
    for factor in (1.25, 0.8):
        F = factor * F_min
        cfg = vfcert.LoopConfig(frame_rate=F, delay=d, step=1.0 / F)
        runs[factor] = vfcert.simulate(kc, ke, PD, config=cfg)
    assert runs[1.25].ok, runs[1.25].status
    assert not runs[0.8].ok or runs[0.8].summary["final_error"] > 1.0


@pytest.mark.slow
def test_worst_case_sampled_run_attains_the_bracket():
    Km = _K(24, 2.4)
    g = gamma_sampled(Km, 60, 0)
    run = vfcert.simulate(24, 2.4, PD, scenario="worst-case",
                          config=vfcert.LoopConfig(frame_rate=60, step=1 / 240),
                          init={"p_wc": np.zeros(3), "R_wc": np.eye(3), "p_bar": np.array(PD),
                                "R_bar": np.eye(3)})
    ratio = math.sqrt(run.summary["int_e2"] / run.summary["int_w2"])
    assert run.ok and 0.9 * g.lower <= ratio <= g.upper * 1.01


@pytest.mark.parametrize("F,d,jitter", [(80, 0, None), (80, 1, None), (90, 1, 1 / 75), (150, 2, None)])
def test_compiled_sampled_path_matches_numpy(F, d, jitter):
    runs = [vfcert.simulate(24, 2.4, PD, config=vfcert.LoopConfig(frame_rate=F, delay=d, jitter=jitter,
                                                                   step=4e-3, compiled=c)) for c in (False, True)]
    a, b = runs
    assert a.ok and b.ok and np.array_equal(a.t, b.t)
    for name, x in a.series.items():
        scale = max(1.0, np.abs(x).max())
        assert np.abs(x - b.series[name]).max() <= 1e-11 * scale, name


def test_jitter_frames_are_seeded_and_bounded():
    from vfcert.sim.loop import frame_grid
    cfg = vfcert.LoopConfig(frame_rate=30, jitter=0.05, step=0.01, seed=4)
    t, is_frame = frame_grid(2.0, cfg)
    intervals = np.diff(t[is_frame])
    assert intervals.min() >= 1 / 30 - 1e-12 and intervals.max() <= 0.05 + 1e-12 and intervals.std() > 0
    t2, f2 = frame_grid(2.0, cfg)
    assert np.array_equal(t, t2) and np.array_equal(is_frame, f2)
    with pytest.raises(InvalidInputError, match="jitter"):
        vfcert.LoopConfig(frame_rate=30, jitter=0.01)


def test_compiled_path_with_noise_and_calibration_errors_matches_numpy():
    from vfcert.camera import grid_features
    layout = grid_features() + np.random.default_rng(3).normal(scale=0.003, size=(9, 3))
    for cfg in (dict(frame_rate=90, delay=1, noise_px=0.8, seed=5),
                dict(model_focal_length=820.0, model_features=layout),
                dict(frame_rate=90, model_focal_length=790.0, model_features=layout, noise_px=0.3)):
        a, b = (vfcert.simulate(24, 2.4, PD, config=vfcert.LoopConfig(step=4e-3, compiled=c, **cfg))
                for c in (False, True))
        assert a.status == b.status and np.array_equal(a.t, b.t), cfg
        for name, x in a.series.items():
            assert np.abs(x - b.series[name]).max() <= 1e-10 * max(1.0, np.abs(x).max()), (cfg, name)


def test_jitter_certifies_stability_and_says_the_gain_is_periodic_only(capsys):
    from vfcert.commands import main
    argv = ["gamma", "--pd", "0", "0", "1", "--kc", "10", "--ke", "30", "--frame-rate", "40"]
    assert main([*argv, "--jitter", "0.02611", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["jitter_certified"] is True and out["gamma_certified_for"] == "periodic frames at F only"
    assert "gain certified for periodic frames at F only" in out["verdict"]
    # frames that all last h_max are allowed, and their periodic gain is above the bracket at F
    Km = K(10 * np.eye(6), 30 * np.eye(6), PD)
    at_h_max = gamma_sampled(Km, 1 / 0.02611, 0)
    assert at_h_max.lower > out["gamma_sampled_upper"]
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gamma_certified_for"] == "periodic frames at F"


def test_tiny_and_denormal_gains_are_refused_up_front(capsys):
    from vfcert.commands import main
    for ke in ("1e-320", "1e-7"):
        assert main(["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", ke]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "numerical range" in err


def test_a_reader_that_goes_away_ends_quietly(monkeypatch, capsys):
    import io
    import os
    from vfcert.commands import main

    class Closed(io.StringIO):
        def write(self, s):
            raise BrokenPipeError(32, "Broken pipe")

        def fileno(self):
            return os.open(os.devnull, os.O_WRONLY)
    monkeypatch.setattr("sys.stdout", Closed())
    assert main(["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4", "--json"]) == 141
    assert capsys.readouterr().err == ""


@pytest.mark.slow
@pytest.mark.parametrize("kc,ke,rel", [(24, 2.4, 1.5e-7), (72, 24, 1e-9)])
def test_the_attained_lower_end_is_never_above_a_40_digit_evaluation(kc, ke, rel):
    # near F_min the float resolvent is ill conditioned; the stored lower end must still be attained
    import mpmath as mp
    from vfcert.certify.sampled.hybrid import min_frame_rate as fmin
    from vfcert.certify.sampled.lifting import lifted_peak, lifted_system
    Km = K(kc * np.eye(6), ke * np.eye(6), np.array([0, 0, 1.0]))
    F = fmin(Km, 0) * (1 + rel)
    peak = lifted_peak(Km, F, 0)
    Ad, Bd, Cd, Dd = lifted_system(Km, F, 0)
    with mp.workdps(40):  # column by column, LU each time: another path than the one vfcert takes
        n = Ad.shape[0]
        M = mp.matrix(n, n)
        z = mp.expj(mp.mpf(peak.theta))
        for i in range(n):
            for j in range(n):
                M[i, j] = (z if i == j else 0) - mp.mpf(float(Ad[i, j]))
        X = mp.matrix(n, Bd.shape[1])
        for k in range(Bd.shape[1]):
            col = mp.lu_solve(M, mp.matrix([float(v) for v in Bd[:, k]]))
            for i in range(n):
                X[i, k] = col[i]
        G = mp.matrix(Cd.tolist()) * X + mp.matrix(Dd.tolist())
        exact = mp.sqrt(max(mp.eighe(G.transpose_conj() * G, eigvals_only=True)))
        assert mp.mpf(peak.gamma) <= exact and (exact - peak.gamma) / exact < 1e-6
