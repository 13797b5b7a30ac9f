"""The command line as a newcomer meets it: units in every help, values that cannot be meant refused."""

import argparse
import math

import numpy as np
import pytest

import vfcert
from vfcert.commands import COMMANDS, build_parser
from vfcert.commands import main as _main
from vfcert.errors import InvalidInputError


def main(argv):
    """The exit code of ``vfcert ARGV``, argparse's refusals (SystemExit) included."""
    try:
        return _main(argv)
    except SystemExit as exc:
        return exc.code

# options whose values carry a physical unit: their help says it, in brackets
UNIT_OPTIONS = {"focal_length", "image_size", "pd", "min_depth", "frame_rate", "jitter", "step", "duration", "eps",
                "noise", "kc_max", "ke_max", "kc_min", "ke_min", "rate_max", "budget", "delay", "max_memory",
                "segment_duration", "cluster_timeout", "region", "waypoint", "init_position", "init_rotation",
                "init_camera", "layout_tolerance", "twist_max", "x", "y", "z", "kc", "ke"}


def _subparsers():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def test_every_option_with_a_unit_says_it_in_its_help():
    seen, missing = set(), []
    for name, p in _subparsers().items():
        for a in p._actions:
            if a.dest in UNIT_OPTIONS:
                seen.add(a.dest)
                if "[" not in (a.help or ""):
                    missing.append(f"{name} {a.option_strings[-1]}")
    assert missing == []
    assert {"focal_length", "image_size", "frame_rate", "kc_max", "delay", "pd"} <= seen  # the check sees them
    assert set(_subparsers()) == set(COMMANDS)


@pytest.mark.parametrize("command", ["roa", "simulate"])
@pytest.mark.parametrize("value,says", [("8e-3", "reads as metres"), ("8", "the focal length is in pixels"),
                                        ("0.5", "reads as metres"), ("1e308", "beyond any camera")])
def test_a_focal_length_that_cannot_be_meant_is_refused_naming_the_unit(command, value, says, capsys):
    assert main([command, "--kc", "24", "--ke", "2.4", "--focal-length", value]
                + (["--quiet"] if command == "simulate" else [])) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and "px" in err, err


@pytest.mark.parametrize("command", ["roa", "simulate"])
@pytest.mark.parametrize("size,says", [(("64", "48"), "does not fit a 64 x 48 px image"),
                                       (("1e308", "1e308"), "from 1 to"), (("0.5", "480"), "from 1 to")])
def test_an_image_size_that_cannot_be_meant_is_refused(command, size, says, capsys):
    assert main([command, "--kc", "24", "--ke", "2.4", "--image-size", *size]
                + (["--quiet"] if command == "simulate" else [])) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and ("pixels" in err or "px" in err), err


def test_the_library_refuses_the_same_values():
    with pytest.raises(InvalidInputError, match="reads as metres"):
        vfcert.LoopConfig(focal_length=8e-3)
    with pytest.raises(InvalidInputError, match="target spans 1.6 px"):
        vfcert.simulate(24, 2.4, [0, 0, 1], config=vfcert.LoopConfig(focal_length=8.0))
    with pytest.raises(InvalidInputError, match="reads as metres"):
        vfcert.region_of_attraction(24, 2.4, focal_length=8e-3)
    with pytest.raises(InvalidInputError, match="target spans"):
        vfcert.region_of_attraction(24, 2.4, focal_length=40.0)  # 8 px at 1 m: a 0.2 m target is 8 px


def test_the_boundary_of_the_target_size_check():
    from vfcert.camera import MIN_TARGET_PX, check_camera, grid_features
    po = grid_features()  # 0.2 m across at 1 m: lam * 0.2 px
    lam = MIN_TARGET_PX / 0.2
    assert check_camera(lam * (1 + 1e-9), None, po, np.array([0, 0, 1.0]))[0] == pytest.approx(lam)
    with pytest.raises(InvalidInputError, match="target spans"):
        check_camera(lam * (1 - 1e-9), None, po, np.array([0, 0, 1.0]))
    assert check_camera(800.0, (640, 480), po, np.array([0, 0, 1.0])) == (800.0, (640.0, 480.0))


def _json(capsys):
    import json
    return json.loads(capsys.readouterr().out)


def test_numbers_take_spaces_or_commas_in_every_option(capsys):
    ref = vfcert.certify_gains(np.diag([24, 24, 24, 20, 20, 20.0]), 2.4, [0, 0, 2]).gamma_theorem2
    for argv in (["--pd", "0", "0", "2", "--kc", "24", "24", "24", "20", "20", "20"],
                 ["--pd", "0,0,2", "--kc", "24,24,24,20,20,20"],
                 ["--pd=0,0,2", "--kc", "24,24,24", "20", "20,20"],
                 ["--pd", "0,", "0,", "2", "--kc", "24 24 24 20 20 20"]):
        assert main(["gamma", *argv, "--ke", "2.4", "--json"]) == 0, argv
        assert _json(capsys)["gamma_theorem2"] == pytest.approx(ref, rel=1e-12), argv
    assert main(["gamma", "--pd", "0,0", "--kc", "24", "--ke", "2.4"]) == 2  # still three numbers
    assert "expected 3 arguments" in capsys.readouterr().err
    assert main(["sweep", "--x", "-0.1,0.1,2", "--z", "0.5,2,2", "--kc-max", "24", "--ke-max", "2.4", "--out",
                 "/dev/null/x.csv", "--quiet"]) == 2  # parsed (six numbers), then refused for the path only
    assert "cannot write" in capsys.readouterr().err


def test_one_default_p_d_in_every_command(capsys):
    assert main(["gamma", "--kc", "24", "--ke", "2.4", "--json"]) == 0
    assert _json(capsys)["p_d"] == [0.0, 0.0, 1.0]
    for name, p in _subparsers().items():
        for a in p._actions:
            if a.dest == "pd":
                assert "default 0 0 1" in a.help, name


def test_a_gain_file_beside_pd_kc_or_ke_is_refused_in_every_command(tmp_path, capsys):
    g = vfcert.GainSet.from_certificate(vfcert.certify_gains(24, 2.4, [0, 0, 1])).save(tmp_path / "g.json")
    takes_gains = [n for n, p in _subparsers().items() if any(a.dest == "gains" for a in p._actions)
                   and any(a.dest == "pd" for a in p._actions)]
    assert {"gamma", "simulate", "calibration", "roa"} <= set(takes_gains)
    for name in takes_gains:
        for extra in (["--pd", "0", "0", "2"], ["--kc", "30"], ["--ke", "3"]):
            assert main([name, "--gains", str(g), *extra]) == 2, (name, extra)
            err = capsys.readouterr().err
            assert err.count("\n") == 1, (name, err)
            if name == "report":  # its --gains are the study's gain sets, certified at the study's --pd
                assert "is certified at p_d" in err or "unrecognized arguments" in err, err
            else:
                assert "not both" in err and extra[0] in err, (name, err)


def test_certify_and_check_take_the_file_as_gains_too(tmp_path, capsys):
    np.savez(tmp_path / "bare.npz", K_c=24 * np.eye(6), K_e=2.4 * np.eye(6), p_d=[0, 0, 1.0])
    assert main(["certify", "--gains", str(tmp_path / "bare.npz"), "--out", str(tmp_path / "g.json")]) == 0
    assert main(["check", "--gains", str(tmp_path / "g.json")]) == 0
    capsys.readouterr()
    assert main(["check", str(tmp_path / "g.json"), "--gains", str(tmp_path / "g.json")]) == 2
    assert "not both" in capsys.readouterr().err
    assert main(["check"]) == 2
    assert "give the file" in capsys.readouterr().err
    # a bare file given to check: the one line names the command that certifies it
    assert main(["check", str(tmp_path / "bare.npz")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "vfcert certify" in err and "bare gains" in err


@pytest.mark.parametrize("typed,meant", [("--p-d", "--pd"), ("--Kc", "--kc"), ("--frame_rate", "--frame-rate"),
                                         ("--framerate", "--frame-rate"), ("--kcmax", "--kc-max")])
def test_a_mistyped_option_is_answered_with_the_nearest_one(typed, meant, capsys):
    argv = ["design", "--ke-max", "2.4"] if typed == "--kcmax" else ["gamma", "--kc", "24", "--ke", "2.4"]
    assert main([*argv, typed, "24"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"did you mean {meant}?" in err, err


def test_an_option_nowhere_near_gets_no_guess(capsys):
    assert main(["gamma", "--frobnicate", "3", "--kc", "24", "--ke", "2.4"]) == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments: --frobnicate" in err and "did you mean" not in err


def _table(capsys):
    rows = {}
    for line in capsys.readouterr().out.splitlines()[2:]:
        key, _, value = line.partition("  ")
        rows[key.strip()] = value.strip()
    return rows


def test_the_simulate_table_leads_with_its_verdicts_and_gives_units(capsys):
    assert main(["simulate", "--kc", "24", "--ke", "2.4", "--duration", "1", "--quiet"]) == 0
    rows = _table(capsys)
    assert list(rows)[:4] == ["status", "scenario", "loop", "certificates cover this run"]
    assert rows["certificates cover this run"].startswith("yes")
    held = [k for k in rows if k.startswith("(52) with")]
    assert held and all(rows[k].startswith("held: min slack") for k in held)
    assert rows["int |e|^2 dt"].endswith("(m^2 + rad^2) s") and rows["final |e|"].endswith(" m, rad")
    assert rows["empirical gain sqrt(int|e|^2 / int|V_wo|^2)"].endswith(" s")
    assert len(rows) <= 24  # was 38 rows of keys; every number stays in --json


def test_a_run_the_certificate_does_not_cover_says_so(capsys):
    # the README's case: gains certified in continuous time, run on a 30 Hz camera, stopped
    assert main(["simulate", "--kc", "100", "--ke", "100", "--frame-rate", "30", "--quiet"]) == 3
    rows = _table(capsys)
    assert rows["status"].startswith("STOPPED: feature")
    assert rows["certificates cover this run"].startswith("NO:") and "30 Hz camera" in rows["certificates cover this run"]
    assert any(v.startswith("FAILED: min slack -") for k, v in rows.items() if k.startswith("(52) with"))
    assert main(["simulate", "--kc", "100", "--ke", "100", "--frame-rate", "30", "--quiet", "--json"]) == 3
    out = _json(capsys)
    assert out["covered_by_certificate"] is False and out["l2_held_tight"] is False and out["l2_min_slack_tight"] < 0


@pytest.mark.parametrize("header", [b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(512, b" ") + b"\x89HDF\r\n\x1a\n",
                                    b"\x89HDF\r\n\x1a\n"], ids=["matlab-v7.3", "octave-hdf5"])
@pytest.mark.parametrize("command", ["check", "certify", "gamma"])
def test_an_hdf5_mat_file_is_refused_saying_how_to_save_it(header, command, tmp_path, capsys):
    f = tmp_path / "gains.mat"
    f.write_bytes(header + bytes(256))
    argv = {"check": ["check", str(f)], "certify": ["certify", str(f), "--out", str(tmp_path / "g.json")],
            "gamma": ["gamma", "--gains", str(f)]}[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "v7.3 (HDF5)" in err and "-v7" in err, err
    assert not (tmp_path / "g.json").exists()


def test_design_over_a_region_prints_the_box_not_a_dict(capsys):
    assert main(["design", "--region", "-0.1", "0.1", "-0.1", "0.1", "0.8", "1.2", "--kc-max", "100",
                 "--ke-max", "100"]) == 0
    rows = _table(capsys)
    assert rows["region"] == "x -0.1 .. 0.1, y -0.1 .. 0.1, z 0.8 .. 1.2 m (box)"
    assert not any("{" in v for v in rows.values())


def test_a_plot_without_axes_never_draws_over_another(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.close("all")
    run = vfcert.simulate(24, 2.4, [0, 0, 1], "static", vfcert.LoopConfig(step=8e-3), progress=False)
    a = run.plot()
    b = vfcert.certify_gains(24, 2.4, [0, 0, 1]).plot_sigma()
    assert a.figure is not b.figure and len(a.lines) == 1  # the guide's promise: the second is not drawn on the first
    fig, ax = plt.subplots()  # an empty current axes is the pyplot user's: drawn there
    assert run.plot() is ax
    plt.close("all")


def _sample_argv(action):
    """A value of the right shape for an option (refused or used: never its default)."""
    if action.nargs == 0:
        return [action.option_strings[-1]]
    n = action.nargs if isinstance(action.nargs, int) else 1
    if action.choices:
        value = next(str(c) for c in action.choices if c != action.default)
    elif isinstance(action.default, (int, float)) and not isinstance(action.default, bool):
        value = str(type(action.default)(action.default + 1))
    else:
        value = "1"
    return [action.option_strings[-1]] + [value] * n


@pytest.mark.parametrize("command", ["roa", "report"])
def test_load_refuses_every_option_it_does_not_use(command, tmp_path, capsys):
    # every option of the command, beside --load: honoured (the mode's list) or refused in one line, never ignored
    import importlib
    honoured = importlib.import_module(f"vfcert.commands.{command}").LOAD_OPTIONS
    parser = _subparsers()[command]
    saved = tmp_path / "saved.json"
    saved.write_text("{}")  # never read: a refusal comes first
    checked = 0
    for a in parser._actions:
        if not a.option_strings or a.dest in ("help", "load") or a.dest in honoured:
            continue
        argv = [command, "--load", str(saved), *_sample_argv(a)]
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"--load does not use {a.option_strings[-1]}" in err, (argv, err)
        checked += 1
    assert checked >= (12 if command == "roa" else 4)


@pytest.mark.parametrize("option", ["--features", "--layout-error"])
@pytest.mark.parametrize("text", ["1," + "2" * 200_000 + ",3\n", "0,0\n1,2,3\n", "a,b,c\n"],
                         ids=["field-beyond-the-csv-limit", "ragged", "words"])
def test_a_points_file_that_is_not_rows_of_three_numbers_is_one_line(option, text, tmp_path, capsys):
    f = tmp_path / "points.csv"
    f.write_text(text)
    command = "roa" if option == "--features" else "simulate"
    assert main([command, "--kc", "24", "--ke", "2.4", option, str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "every row must be three numbers" in err, err


@pytest.mark.parametrize("argv,says", [
    (["simulate", "--kc", "24", "--ke", "2.4", "--waypoint", "0", "0", "1.1"], "--waypoint and --segment-duration"),
    (["simulate", "--kc", "24", "--ke", "2.4", "--segment-duration", "2"], "--waypoint and --segment-duration"),
    (["simulate", "--kc", "24", "--ke", "2.4", "--eps", "0.03"], "--eps is the worst-case twist size"),
    (["gamma", "--region", "-0.1", "0.1", "-0.1", "0.1", "0.9", "1.1", "--kc", "24", "--ke", "2.4",
      "--frame-rate", "60"], "not a verdict at one frame rate"),
    (["sweep", "--kc-max", "24", "--ke-max", "2.4", "--out", "g.csv", "--chunk-size", "3"], "--chunk-size write a"),
    (["sweep", "--kc-max", "24", "--ke-max", "2.4", "--out", "g.csv", "--cluster-timeout", "3"], "--cluster-timeout"),
], ids=["waypoint-alone", "segment-duration-alone", "eps-not-worst-case", "region-frame-rate", "csv-chunk-size",
        "csv-cluster-timeout"])
def test_an_option_the_mode_does_not_use_is_refused(argv, says, tmp_path, monkeypatch, capsys):
    # found by the pairs test (test_option_pairs): these were dropped without a word
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err, err
    assert not list(tmp_path.iterdir())  # nothing written


def test_the_options_beside_a_trajectory_are_refused_and_it_runs_alone(tmp_path, capsys):
    traj = tmp_path / "t.csv"
    traj.write_text("t,x,y,z,rx,ry,rz\n0,0,0,1,0,0,0\n0.05,0.001,0,1,0,0,0\n")
    base = ["simulate", "--kc", "24", "--ke", "2.4", "--trajectory", str(traj)]
    for extra in (["--duration", "1"], ["--scenario", "static"], ["--eps", "0.1"]):
        assert main(base + extra) == 2
        assert "--trajectory is the target's motion and its length" in capsys.readouterr().err
    assert main(base + ["--json"]) == 0
    capsys.readouterr()
    assert main(["simulate", "--kc", "24", "--ke", "2.4", "--scenario", "worst-case", "--eps", "0.03",
                 "--duration", "0.05", "--json"]) == 0  # the other side: --eps with its scenario is used


@pytest.mark.parametrize("argv,says", [
    (["simulate", "--kc", "24", "--ke", "2.4", "--seed", "3"], "--seed seeds the pixel noise and the frame jitter"),
    (["roa", "--kc", "24", "--ke", "2.4", "--no-image", "--focal-length", "8"],
     "with --no-image the focal length changes nothing"),
    (["calibration", "--kc", "24", "--ke", "2.4", "--image-size", "640", "480"],
     "--image-size checks the features of a given calibration error"),
    (["calibration", "--kc", "24", "--ke", "2.4", "--focal-error", "0.01", "--image-size", "0.64", "0.48"],
     "image size must be two numbers of pixels"),
    (["roa", "--kc", "24", "--ke", "2.4", "--pd", "0", "0", "1000"], "p_d's depth of 1000 m reads as millimetres"),
    (["simulate", "--kc", "24", "--ke", "2.4", "--focal-length", "1e6", "--image-size", "640", "480"],
     "a focal length of 1e+06 px magnifies it"),
    (["gmma", "--kc", "24"], "no command 'gmma': did you mean gamma?"),
], ids=["seed-without-draws", "focal-length-without-image", "image-size-without-error", "image-size-in-metres",
        "depth-in-millimetres", "focal-length-too-long", "mistyped-command"])
def test_what_changes_nothing_or_cannot_be_meant_is_refused_naming_it(argv, says, capsys):
    # an independent audit found these read but without effect, or blamed on an input that was not given
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err, err


def test_the_other_side_each_runs(capsys):
    # the same options where they do something: not refused
    assert main(["simulate", "--kc", "24", "--ke", "2.4", "--frame-rate", "60", "--noise", "0.5", "--seed", "3",
                 "--duration", "0.05", "--json"]) == 0
    assert main(["roa", "--kc", "24", "--ke", "2.4", "--no-image", "--samples", "100", "--json"]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("pd", [["0 0 2"], ["0,0,2"], ["0,", "0,", "2"], ["0", "0", "2"]],
                         ids=["quoted", "commas", "comma-space", "spaces"])
def test_a_fixed_count_of_numbers_in_any_spelling(pd, capsys):
    assert main(["gamma", "--kc", "24", "--ke", "2.4", "--pd", *pd, "--json"]) == 0
    import json
    assert json.loads(capsys.readouterr().out)["gamma_theorem2"] == pytest.approx(0.7282289977, rel=1e-9)


@pytest.mark.parametrize("argv,says", [
    (["--duration", "1e300"], "--duration must be a number of seconds above 0 and at most 86400"),
    (["--twist-max", "1e300"], "--twist-max 1e+300 is above 100"),
    (["--init-rotation", "4"], "--init-rotation 4 is above 3.14159 rad"),
    (["--init-position", "1e300"], "--init-position 1e+300 is above 10 m"),
    (["--init-camera", "11"], "--init-camera 11 is above 10 m"),
    (["--layout-error", "1"], "--layout-error 1 is above 0.05 m"),
])
def test_montecarlo_ranges_beyond_anything_physical_are_one_line_refusals(argv, says, tmp_path, capsys):
    # they used to reach the draws and print numpy's overflow warnings (or a 300-digit memory figure) first
    import warnings
    from vfcert.commands import main
    gains = tmp_path / "g.json"
    assert main(["design", "--kc-max", "24", "--ke-max", "2.4", "--out", str(gains), "--quiet"]) == 0
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["montecarlo", "--gains", str(gains), "--runs", "2", "--out", str(tmp_path / "mc"), "--quiet",
                     *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err, err
    assert not (tmp_path / "mc").exists()
    # the largest values allowed are honest specs
    from vfcert.sim.montecarlo import montecarlo_spec
    spec = montecarlo_spec({"sha256": "0" * 64, "K_c": [], "K_e": [], "p_d": [0, 0, 1]}, 1, init_rotation=math.pi,
                           init_position=10.0, twist_max=100.0, duration=86_400.0)
    assert spec["init_rotation"] == math.pi and spec["duration"] == 86_400.0


@pytest.mark.parametrize("value", ["0.5", "-0.5", "1e300"])
def test_calibration_focal_error_beyond_half_is_refused_in_one_line(value, capsys):
    from vfcert.commands import main
    assert main(["calibration", "--kc", "24", "--ke", "2.4", "--focal-error", value]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "must be between -0.5 and 0.5" in err, err
