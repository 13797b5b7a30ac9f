"""Every option is honoured or refused, never ignored: every pair of options of every command.

The pairs are not a list: they are every two options each subcommand's parser has. Each pair runs (in this
process, on small sizes) with ``VFCERT_CHECK_OPTIONS`` set, under which :func:`vfcert.commands.main` fails a
completed run that never read an option it was given (:class:`vfcert.commands.options.ReadOptions`). So a pair
passes when the command refused it in one line (exit 2), stopped with its diagnosis (exit 3), or ran and read
both options; it fails on a crash, a traceback, a refusal of more than one line, or an option dropped.

Reading is what this can see of honouring: the tests of each command check what the value does.
"""

import itertools
import json

import pytest

from vfcert.commands import COMMANDS, build_parser
from vfcert.commands import main as _main

pytestmark = pytest.mark.slow

# a value for every option: valid, and never the default (a default is not "given")
VALUES = {
    "pd": ["0", "0", "1.2"], "kc": ["30"], "ke": ["3"], "gamma_w": ["1.0"], "region": ["-0.05", "0.05", "-0.05",
    "0.05", "0.9", "1.1"], "frame_rate": ["100"], "delay": ["1"], "jitter": ["0.012"], "kc_max": ["90"],
    "ke_max": ["90"], "kc_min": ["1"], "ke_min": ["0.5"], "rate_max": ["60"], "budget": ["500"],
    "structure": ["diagonal"], "target_gamma": ["1.5"], "certificate": ["tight"], "noise_gain_max": ["5"],
    "stability_margin": ["0.5"], "row": ["0"], "x": ["-0.05", "0.05", "2"], "y": ["-0.05", "0.05", "2"],
    "z": ["1", "1.2", "2"], "max_points": ["1000"], "workers": ["1"], "scheduler": ["tcp://127.0.0.1:9"],
    "chunk_size": ["3"], "cluster_timeout": ["0.5"], "scenario": ["static"], "seed": ["1"], "noise": ["0.5"],
    "focal_error": ["0.01"], "duration": ["0.04"], "eps": ["0.03"], "focal_length": ["900"],
    "image_size": ["800", "600"], "step": ["0.001"], "max_steps": ["100000"], "max_memory": ["4"],
    "waypoint": ["0", "0", "1.1"], "segment_duration": ["0.04"], "runs": ["2"], "init_position": ["0.01"],
    "init_rotation": ["0.02"], "init_camera": ["0.01"], "twist_max": ["0.05"], "focal_tolerance": ["0.01"],
    "layout_tolerance": ["0.001"], "starts": ["2"], "min_depth": ["0.2"], "simulate": ["2"],
    "format": ["html"], "max_depth": ["1"], "real_loop": [], "level": ["0.002"], "radius": ["50", "2"],
    "curve_structure": ["scalar"],
}
# the same option, another meaning in one command
COMMAND_VALUES = {
    ("roa", "samples"): ["150"], ("montecarlo", "layout_error"): ["0.001"], ("report", "frame_rate"): ["60"],
    ("report", "delay"): ["0"], ("schedule", "target_gamma"): ["1.5"], ("report", "workers"): ["1"],
}
# the options that are files: made once (see the fixture), the key names the file
FILE_OPTIONS = {"gains": "gains", "gains_file": "gains", "region_file": "region_file", "trajectory": "trajectory",
                "layout_error": "layout", "features": "features", "init": "init", "schedule": "schedule",
                "montecarlo": "montecarlo", "load": "load"}
OUTPUT_SUFFIX = {"design": ".json", "certify": ".json", "export": ".json", "sweep": ".csv", "schedule": "",
                 "simulate": "", "montecarlo": "", "calibration": ".csv", "roa": ".json", "report": ""}

# what each command needs to run at all (left out where the pair gives the option itself)
BASE = {
    "gamma": {"kc": ["24"], "ke": ["2.4"]},
    "design": {"kc_max": ["100"], "ke_max": ["100"]},
    "sweep": {"kc_max": ["100"], "ke_max": ["100"], "z": ["1", "1.1", "2"], "out": None},
    "schedule": {"region": ["-0.05", "0.05", "-0.05", "0.05", "0.95", "1.05"], "target_gamma": ["1.5"],
                 "kc_max": ["100"], "ke_max": ["100"], "out": None, "max_depth": ["0"], "workers": ["1"]},
    "simulate": {"kc": ["24"], "ke": ["2.4"], "duration": ["0.02"]},
    "montecarlo": {"gains": None, "runs": ["2"], "out": None, "duration": ["0.04"], "workers": ["1"]},
    "calibration": {"kc": ["24"], "ke": ["2.4"], "starts": ["1"]},
    "roa": {"kc": ["24"], "ke": ["2.4"], "samples": ["100"]},
    "report": {"out": None, "format": ["html"], "workers": ["1"]},
    "certify": {"out": None},
    "export": {"row": ["0"], "out": None},
}
# an option that goes with another (refused alone, tested as such in the command's tests)
NEEDS = {"delay": ("frame_rate", None), "jitter": ("frame_rate", None), "noise": ("frame_rate", None),
         "stability_margin": ("frame_rate", None), "require_stable": ("frame_rate", None),
         "eps": ("scenario", ["worst-case"]), "level": ("real_loop", None), "radius": ("real_loop", None),
         "real_loop": ("level", None), "curve_structure": ("curve", None)}
# options of the base that a pair's option replaces (the trajectory is the run's length)
REPLACES = {"trajectory": {"duration"}}
POSITIONAL = {"check": "gains", "certify": "bare", "export": "sweep"}
# where the gains come from: given --gains, the base's --kc and --ke are left out
GAIN_SOURCES = {"kc", "ke"}


def _parsers():
    import argparse
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def _options(command):
    return [a for a in _parsers()[command]._actions if a.option_strings and a.dest != "help"]


def _quiet_main(argv, capsys):
    try:
        code = _main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr()


@pytest.fixture(scope="session")
def files(tmp_path_factory):
    """The files the options read: a gain set, a bare file, datasets, a saved region and a saved study."""
    import numpy as np
    d = tmp_path_factory.mktemp("option-pairs")
    out = {}
    out["gains"] = str(d / "g.json")
    assert _main(["design", "--kc-max", "100", "--ke-max", "100", "--out", out["gains"], "--quiet"]) == 0
    out["bare"] = str(d / "bare.json")
    (d / "bare.json").write_text(json.dumps({"K_c": 24.0, "K_e": 2.4, "p_d": [0, 0, 1]}))
    out["region_file"] = str(d / "region.json")
    (d / "region.json").write_text(json.dumps({"vertices": [[-0.05, -0.05, 0.9], [0.05, -0.05, 0.9],
                                                            [0.0, 0.05, 0.9], [0.0, 0.0, 1.1]]}))
    out["trajectory"] = str(d / "trajectory.csv")
    (d / "trajectory.csv").write_text("t,x,y,z,rx,ry,rz\n0,0,0,1,0,0,0\n1,0.01,0,1,0,0,0\n")
    out["layout"] = str(d / "layout.csv")
    np.savetxt(out["layout"], np.full((9, 3), 1e-4), delimiter=",")
    out["features"] = str(d / "features.csv")
    grid = [[x, y, 0.0] for x in (-0.1, 0.0, 0.1) for y in (-0.1, 0.0, 0.1)]
    np.savetxt(out["features"], np.array(grid), delimiter=",")
    out["init"] = str(d / "init.json")
    (d / "init.json").write_text(json.dumps({"p_ec": [0.01, 0, 0]}))
    out["sweep"] = str(d / "sweep")
    assert _main(["sweep", "--kc-max", "100", "--ke-max", "100", "--z", "1", "1.1", "2", "--out", out["sweep"],
                  "--workers", "1", "--quiet"]) == 0
    out["schedule"] = str(d / "schedule")
    base = [t for k, v in BASE["schedule"].items() if v is not None for t in (f"--{k.replace('_', '-')}", *v)]
    assert _main(["schedule", *base, "--out", out["schedule"], "--quiet"]) == 0
    out["montecarlo"] = str(d / "mc")
    assert _main(["montecarlo", "--gains", out["gains"], "--runs", "2", "--duration", "0.04", "--workers", "1",
                  "--out", out["montecarlo"], "--quiet"]) == 0
    out["load:roa"] = str(d / "roa.json")
    assert _main(["roa", "--kc", "24", "--ke", "2.4", "--samples", "100", "--out", out["load:roa"]]) == 0
    return out, d


@pytest.fixture(scope="session")
def saved_study(files):
    """One study, computed once: the report's pairs render it (the study itself is tested in test_reports)."""
    from vfcert.reports.study import run_study
    _, d = files
    path = d / "results.json"
    run_study(progress=False, workers=1).save(str(path))
    return str(path)


def _value(command, action, files, d, counter):
    dest = action.dest
    if action.nargs == 0:
        return []
    if dest == "out":
        return [str(d / f"out-{command}-{next(counter)}{OUTPUT_SUFFIX.get(command, '')}")]
    if dest in ("write_gains", "plot", "curve"):
        return [str(d / f"{dest}-{next(counter)}{'.json' if dest == 'write_gains' else '.png'}")]
    if dest == "load":
        return [files[f"load:{command}"]]
    if (command, dest) in COMMAND_VALUES:
        return COMMAND_VALUES[command, dest]
    if dest in FILE_OPTIONS:
        return [files[FILE_OPTIONS[dest]]]
    return VALUES[dest]


def _argv(command, pair, files, d, counter):
    by_dest = {a.dest: a for a in _options(command)}
    given = {a.dest for a in pair}
    argv = [command]
    positional = POSITIONAL.get(command)
    if positional and "gains_file" not in given:
        argv.append(files[positional])
    for a in pair:
        argv += [a.option_strings[-1], *_value(command, a, files, d, counter)]
    replaced = set().union(*(REPLACES.get(g, set()) for g in given))
    for dest, value in BASE.get(command, {}).items():
        if dest in given | replaced or "load" in given or ("gains" in given and dest in GAIN_SOURCES):
            continue
        a = by_dest[dest]
        argv += [a.option_strings[-1], *(value if value is not None else _value(command, a, files, d, counter))]
    for dest in given & set(NEEDS):  # an option that goes with another gets it, as a user would write it
        other, value = NEEDS[dest]
        if other not in given and other in by_dest:
            argv += [by_dest[other].option_strings[-1], *(value or _value(command, by_dest[other], files, d, counter))]
    if "scheduler" in given and "cluster_timeout" not in given:  # an unreachable scheduler: give up at once
        argv += ["--cluster-timeout", "0.5"]
    return argv


def _cases():
    for command in COMMANDS:
        names = [a.dest for a in _options(command)]
        for first in names[:-1]:
            yield command, first


@pytest.mark.parametrize("command,first", list(_cases()))
def test_every_pair_of_options_is_honoured_or_refused(command, first, files, request, monkeypatch, capsys, tmp_path):
    paths, _ = files
    paths = dict(paths)
    if command == "report":
        paths["load:report"] = request.getfixturevalue("saved_study")
        _fast_report(monkeypatch, paths["load:report"])
    if command == "roa":  # the curve's designs at two radii, not all (what is tested is the options, not the curve)
        import functools

        from vfcert.sim.roa import curve
        monkeypatch.setattr(curve, "gamma_curve", functools.partial(curve.gamma_curve, points=2))
    monkeypatch.setenv("VFCERT_CHECK_OPTIONS", "1")
    options = _options(command)
    names = [a.dest for a in options]
    a = options[names.index(first)]
    counter = itertools.count()
    alone, _ = _quiet_main(_argv(command, (a,), paths, tmp_path, counter), capsys)
    bad, outcomes = [], {}
    for b in options[names.index(first) + 1:]:
        argv = _argv(command, (a, b), paths, tmp_path, counter)  # outputs: this test's own
        code, out = _quiet_main(argv, capsys)
        err = out.err.strip()
        lines = [ln for ln in err.splitlines() if ln.startswith("vfcert") and ("error" in ln or "stopped" in ln)]
        ok = ((code == 0 and "internal error" not in err) or (code == 2 and len(lines) == 1)
              or (code == 3 and len(lines) <= 1 and (lines or out.out)))  # 3: stopped, its diagnosis printed
        outcomes[code] = outcomes.get(code, 0) + 1
        if not ok or "Traceback" in err:
            bad.append(f"{' '.join(argv)} -> exit {code}: {err[-300:]}")
    assert not bad, "\n".join(bad)
    if alone == 0 and len(options) - names.index(first) - 1 >= 6:  # an option that runs alone runs in some pair:
        assert outcomes.get(0, 0) >= 1, outcomes  # a column of refusals only would test nothing


def _fast_report(monkeypatch, saved):
    """The report's pairs: the study is the saved one and the drawing a stand-in (the options are what is tested)."""
    from vfcert.reports.study import Study

    from vfcert.commands import report

    def study(gains=(), p_d=None, progress=True, camera=None, workers=None):
        return Study.load(saved)

    def drawn(study, formats, workers=None):
        return {"html": "<title>vfcert report</title>", "pdf": b"%PDF-1.4 vfcert report"}
    monkeypatch.setattr(report, "run_study", study)
    monkeypatch.setattr(report, "render_both", drawn)


def test_an_option_given_and_never_read_fails_the_run(monkeypatch, capsys):
    # the detector itself, both sides: a run that reads what it was given passes, one that drops --gamma-w fails
    from vfcert.commands import gamma
    monkeypatch.setenv("VFCERT_CHECK_OPTIONS", "1")
    code, _ = _quiet_main(["gamma", "--kc", "24", "--ke", "2.4", "--gamma-w", "1"], capsys)
    assert code == 0
    monkeypatch.setattr(gamma, "run", lambda args: 0)  # reads nothing it was given
    code, out = _quiet_main(["gamma", "--kc", "24", "--ke", "2.4", "--gamma-w", "1"], capsys)
    assert code == 1 and "given but never used: --gamma-w, --kc, --ke" in out.err and out.err.count("\n") == 1
    monkeypatch.delenv("VFCERT_CHECK_OPTIONS")
    assert _quiet_main(["gamma", "--kc", "24", "--ke", "2.4", "--gamma-w", "1"], capsys)[0] == 0


def test_read_options_names_what_was_never_read():
    from vfcert.commands.options import ReadOptions
    args = ReadOptions(kc=["24"], quiet=True, json=False, _given={"kc": "--kc", "quiet": "--quiet"})
    assert args.ignored() == ["--kc", "--quiet"]
    assert args.kc == ["24"] and args.ignored() == ["--quiet"]
    getattr(args, "quiet", None)
    assert args.ignored() == []
