"""What a user meets at the edges of the API and the command line, each as the issue states it."""

import json
import logging
import time

import numpy as np
import pytest

import vfcert
from vfcert.commands import main


def test_the_same_gains_saved_twice_have_the_same_content_hash(tmp_path):
    cert = vfcert.certify_gains(24, 2.4, [0, 0, 1])
    a = json.loads(open(vfcert.GainSet.from_certificate(cert).save(tmp_path / "a.json")).read())
    time.sleep(1.1)  # the provenance's timestamp moves on (seconds)
    b = json.loads(open(vfcert.GainSet.from_certificate(cert).save(tmp_path / "b.json")).read())
    assert a["created"] != b["created"] and a["sha256"] == b["sha256"]
    other = json.loads(open(vfcert.GainSet.from_certificate(vfcert.certify_gains(25, 2.4, [0, 0, 1]))
                            .save(tmp_path / "c.json")).read())
    assert other["sha256"] != a["sha256"]
    # a file hashed with its provenance, as earlier versions wrote them, still verifies
    from vfcert.certify.files.gainset import canonical_sha256
    a["sha256"] = canonical_sha256(a, provenance=True)
    (tmp_path / "old.json").write_text(json.dumps(a))
    assert main(["check", str(tmp_path / "old.json")]) == 0


def test_require_stable_exits_3_on_a_negative_camera_verdict(capsys):
    base = ["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4", "--require-stable"]
    assert main(base + ["--frame-rate", "30", "--delay", "1"]) == 3
    assert "camera" in capsys.readouterr().out  # the table is printed before the exit
    assert main(base + ["--frame-rate", "100", "--delay", "1"]) == 0
    assert main(base) == 2  # nothing to require without a camera


def test_design_without_out_prints_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["design", "--pd", "0", "0", "1", "--kc-max", "24", "--ke-max", "2.4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["file"] is None and out["gamma_theorem2"] == pytest.approx(0.6020290852, abs=1e-9)
    assert list(tmp_path.iterdir()) == []


def test_design_region_leads_with_the_regions_numbers(capsys):
    assert main(["design", "--region", "-0.5", "0.5", "-0.5", "0.5", "0.5", "2", "--structure", "diagonal",
                 "--kc-max", "100", "--ke-max", "100", "--frame-rate", "30", "--delay", "1"]) == 0
    lines = [l.split("  ")[0] for l in capsys.readouterr().out.splitlines()[2:]]
    first_gamma = next(l for l in lines if "gamma" in l)
    assert first_gamma == "gamma_theorem2 over the region"
    assert lines.index("F_min over the region, d = 1 [Hz]") < lines.index("at the box's centre: gamma_theorem2")


@pytest.mark.parametrize("args", [(24, 2.4, [0, 0, 1]), ([24] * 6, 2.4, np.array([0, 0, 1.0])),
                                  (24 * np.eye(6), [2.4] * 6, (0, 0, 1))])
def test_top_level_functions_take_what_certify_gains_takes(args):
    cert = vfcert.certify_gains(*args)
    assert vfcert.gamma_theorem2(*args) == pytest.approx(cert.gamma_theorem2_exact, rel=1e-12)
    assert vfcert.gamma_linear(*args) == pytest.approx(cert.gamma_linear, rel=1e-12)


def test_top_level_functions_refuse_bad_input_in_one_line():
    with pytest.raises(vfcert.InvalidInputError, match="in front of the camera"):
        vfcert.gamma_theorem2(24, 2.4, [0, 0, -1])
    with pytest.raises(vfcert.InvalidInputError, match="12 x 12"):
        vfcert.gamma_linear(np.eye(3))


def test_the_sigma_plot_draws_each_channels_own_gains():
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    from vfcert.certify.kinds import KINDS
    cert = vfcert.certify_gains(24, 2.4, [0, 0, 1])
    fig = Figure()
    aw, an = fig.subplots(1, 2)
    cert.plot_sigma(aw)
    cert.plot_sigma(an, channel="n")
    labels = {ax: {l.get_label(): l.get_linestyle() for l in ax.get_lines() if not l.get_label().startswith("_")}
              for ax in (aw, an)}
    w_kinds = {KINDS[k].label for k in cert.bounds if KINDS[k].channel == "w" and cert.bounds[k].available}
    n_kinds = {KINDS[k].label for k in cert.bounds if KINDS[k].channel == "n" and cert.bounds[k].available}
    assert set(labels[aw]) == {"σ_max from w"} | w_kinds and set(labels[an]) == {"σ_max from n"} | n_kinds
    styles = [v for k, v in labels[aw].items() if k in w_kinds]
    assert len(styles) == len(set(styles))  # one line style per kind


def test_state_space_signals_are_named():
    s = vfcert.certify_gains(24, 2.4, [0, 0, 1]).to_statespace()
    assert s.input_labels[0] == "V_wo[vx]" and s.output_labels[6] == "e_e[px]" and len(set(s.state_labels)) == 12


def test_the_compile_message_only_when_compiling(monkeypatch, caplog):
    import vfcert.sim.api as api
    import vfcert.sim.kernel as kernel
    monkeypatch.setattr(api, "_compile_announced", False)
    monkeypatch.setattr(api, "progress_bar", lambda **kw: None)
    caplog.set_level(logging.INFO, logger="vfcert")
    monkeypatch.setattr(kernel, "needs_compiling", lambda: False)
    api._bar(True, "x", True)
    assert "preparing the compiled" not in caplog.text
    monkeypatch.setattr(kernel, "needs_compiling", lambda: True)
    api._bar(True, "x", True)
    assert "preparing the compiled" in caplog.text


def test_read_dataset_gives_the_gains_as_6x6_float_arrays(tmp_path):
    pytest.importorskip("pyarrow")
    pytest.importorskip("pandas")
    assert main(["sweep", "--x", "-0.2", "0.2", "3", "--z", "0.8", "1.2", "2", "--kc-max", "24", "--ke-max", "2.4",
                 "--out", str(tmp_path / "grid"), "--workers", "1", "--quiet"]) == 0
    df = vfcert.read_dataset(tmp_path / "grid")
    assert len(df) == 6 and list(df["row"]) == list(range(6))
    for col in ("K_c", "K_e"):
        assert all(isinstance(v, np.ndarray) and v.shape == (6, 6) and v.dtype == float for v in df[col])
    assert np.allclose(df["K_c"][0], 24 * np.eye(6))


@pytest.mark.parametrize("rate,delay,compiled", [(100.0, 1, True), (150.0, 2, True), (100.0, 1, False)])
def test_a_run_split_in_two_continues_the_camera_pipeline(rate, delay, compiled):
    # the same gains across a waypoint: the split run is the unsplit one (held inputs, frames in flight, clock)
    from vfcert.sim.schedule_run import ShiftedScenario
    from vfcert.sim.scenarios import make_scenario
    cfg = vfcert.LoopConfig(frame_rate=rate, delay=delay, step=2.5e-3, compiled=compiled)  # stable: F > F_min(d)
    base = make_scenario("paper", duration=4.0)
    whole = vfcert.simulate(24, 2.4, [0, 0, 1], base, cfg)
    assert whole.ok
    first = vfcert.simulate(24, 2.4, [0, 0, 1], ShiftedScenario(base, 0.0, 2.0), cfg)
    state = {k: np.array(v) for k, v in first.summary["final_state"].items()}
    assert {"held", "queue", "n_queued"} <= set(state)
    second = vfcert.simulate(24, 2.4, [0, 0, 1], ShiftedScenario(base, 2.0, 2.0), cfg, init=state)
    split = first.series["integrals"][-1, 0] + second.series["integrals"][-1, 0]
    assert split == pytest.approx(whole.series["integrals"][-1, 0], rel=1e-9)
    assert np.allclose(second.series["e_r"][-1], whole.series["e_r"][-1], atol=1e-9)


@pytest.mark.parametrize("after", [0.1, 0.2, 0.35])  # (the first ~20 ms are Python starting: its own)
def test_ctrl_c_while_the_command_line_imports_is_one_line(after):
    import subprocess
    import sys
    code = ("import os, signal, sys\n"
            "def stop(*a):\n    os.kill(os.getpid(), signal.SIGINT)  # a real Ctrl-C, wherever the import is\n"
            "signal.signal(signal.SIGALRM, stop)\n"
            f"signal.setitimer(signal.ITIMER_REAL, {after})  # while main() imports the subcommands (about 1 s)\n"
            # roa runs for about 2 s after its imports: a late alarm still lands in the command
            "sys.argv = ['vfcert', 'roa', '--kc', '24', '--ke', '2.4']\n"
            "from vfcert._entry import run\nrun()\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    # while it imports: "vfcert: ..."; on a fast machine the imports may be over, and the command says it
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip() in ("vfcert: interrupted; nothing was written",
                                   "vfcert roa: interrupted; nothing was written"), proc.stderr


def test_a_ctrl_c_that_unwinds_through_exec_still_exits_130(tmp_path):
    # a KeyboardInterrupt that passes through exec() (every import does) sets CPython's "unhandled
    # Ctrl-C" flag; caught or not, `python -m vfcert` then ended itself by SIGINT (status -2, not 130)
    import subprocess
    import sys
    (tmp_path / "cut_off_cli.py").write_text(
        "import sys\nfrom vfcert import commands as cli\n"
        "cli.build_parser = lambda: exec('raise KeyboardInterrupt')  # as if Ctrl-C came inside an import\n"
        "sys.argv = ['vfcert', 'gamma']\ncli.run()\n")
    proc = subprocess.run([sys.executable, "-m", "cut_off_cli"], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert proc.returncode == 130, (proc.returncode, proc.stderr)
    assert proc.stderr.strip() == "vfcert: interrupted; nothing was written"


def test_a_ctrl_c_swallowed_by_an_optional_import_is_still_honoured(monkeypatch, capsys):
    # numpy turns a Ctrl-C inside its C import into an ImportError, which an optional import's
    # `except ImportError` may swallow: the command ran on as if nothing happened (exit 0)
    import signal
    from vfcert import commands as cli
    real = cli.build_parser

    def swallowing():
        try:
            signal.raise_signal(signal.SIGINT)  # main()'s handler raises KeyboardInterrupt here
        except KeyboardInterrupt:
            pass
        return real()
    monkeypatch.setattr(cli, "build_parser", swallowing)
    assert main(["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4"]) == 130
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip() == "vfcert: interrupted; nothing was written"


def test_negative_numbers_in_exponent_form_parse(capsys):
    assert main(["gamma", "--region", "-1e-3", "0.5", "-0.5", "0.5", "0.5", "2", "--kc", "24", "--ke", "2.4",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["region"]["box"][0] == -0.001
    assert main(["gamma", "--pd", "-1E-2", "0", "1", "--kc", "24", "--ke", "2.4"]) == 0


def test_a_schedule_whose_leaves_do_not_tile_its_region_is_refused():
    from vfcert.certify.region.schedule import verify_tiling
    box = [-0.2, 0.2, -0.2, 0.2, 0.8, 1.2]

    def leaf(row, b, depth):
        return dict(zip(("xmin", "xmax", "ymin", "ymax", "zmin", "zmax"), b), row=row, depth=depth)
    halves = [leaf(0, [-0.2, 0.0, -0.2, 0.2, 0.8, 1.2], 1), leaf(1, [0.0, 0.2, -0.2, 0.2, 0.8, 1.2], 1)]
    octants = [leaf(i, [x, x + 0.2, y, y + 0.2, z, z + 0.2], 1) for i, (x, y, z) in
               enumerate((x, y, z) for x in (-0.2, 0.0) for y in (-0.2, 0.0) for z in (0.8, 1.0))]
    verify_tiling(octants, box, "s")  # the octree's own leaves pass
    hole = octants[:-1] + [leaf(7, [0.0, 0.1, 0.0, 0.2, 1.0, 1.2], 2)]  # a leaf's box halved
    with pytest.raises(vfcert.InvalidInputError, match="do not tile"):
        verify_tiling(hole, box, "s")
    with pytest.raises(vfcert.InvalidInputError, match="overlap"):
        verify_tiling(octants[:-1] + [leaf(7, [0.0, 0.2, 0.0, 0.2, 0.8, 1.0], 1)], box, "s")  # a duplicate, a hole
    with pytest.raises(vfcert.InvalidInputError, match="not a cell"):
        verify_tiling([leaf(0, [-0.2, 0.05, -0.2, 0.2, 0.8, 1.2], 1)] + halves[1:], box, "s")
    with pytest.raises(vfcert.InvalidInputError, match="outside"):
        verify_tiling([leaf(0, [-0.4, 0.0, -0.2, 0.2, 0.8, 1.2], 1)] + halves[1:], box, "s")


def test_a_crlf_ros2_file_reads_as_the_same_gain_set(tmp_path):
    cert = vfcert.certify_gains(24, 2.4, [0, 0, 1])
    path = vfcert.GainSet.from_certificate(cert).save(tmp_path / "g.yaml")
    text = open(path, encoding="utf-8").read()
    (tmp_path / "crlf.yaml").write_bytes(text.replace("\n", "\r\n").encode())
    assert vfcert.GainSet.load(tmp_path / "crlf.yaml").certificate.gamma_theorem2 == cert.gamma_theorem2
    edited = text.replace("2.4", "2.5", 1).replace("\n", "\r\n")
    (tmp_path / "edited.yaml").write_bytes(edited.encode())
    with pytest.raises(vfcert.GainFileError, match="edited"):
        vfcert.GainSet.load(tmp_path / "edited.yaml")


def test_refusals_leave_the_users_folder_as_it_was(tmp_path, capsys):
    pytest.importorskip("pyarrow")
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    args = ["sweep", "--x", "-0.2", "0.2", "3", "--z", "0.8", "1.2", "2", "--kc-max", "24", "--ke-max", "2.4",
            "--workers", "1", "--quiet", "--out"]
    assert main(args + [str(folder)]) == 2
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt"]  # no .vfcert.lock left behind
    assert "not empty and not a vfcert dataset" in capsys.readouterr().err


def test_a_conflict_between_limits_names_them(capsys):
    assert main(["design", "--pd", "0", "0", "1", "--kc-min", "50", "--kc-max", "100", "--ke-max", "100",
                 "--frame-rate", "30", "--delay", "1", "--certificate", "tight"]) == 2
    err = capsys.readouterr().err
    assert "kc_min = 50" in err and "rate_max = 24" in err and "positive definite" not in err


def test_a_montecarlo_whose_every_run_failed_exits_3_naming_an_option_it_has(tmp_path, capsys):
    pytest.importorskip("pyarrow")
    g = vfcert.GainSet.from_certificate(vfcert.certify_gains(24, 2.4, [0, 0, 1])).save(tmp_path / "g.json")
    assert main(["montecarlo", "--gains", str(g), "--runs", "2", "--out", str(tmp_path / "mc"), "--workers", "1",
                 "--max-memory", "0.0001", "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "every run stopped" in err and "--max-memory" in err and err.count("\n") == 1


_BEFORE_THE_WORK = {  # command -> (module, the function that does its expensive work)
    "simulate": ("vfcert.commands.simulate", "simulate"),
    "calibration": ("vfcert.commands.calibration", "calibration_analysis"),
    "roa": ("vfcert.commands.roa", "region_of_attraction"),
    "design": ("vfcert.commands.design", "design"),
    "sweep": ("vfcert.commands.sweep", "sweep"),
}


@pytest.mark.parametrize("argv", [
    ["simulate", "--kc", "24", "--ke", "2.4", "--out", "{missing}/run"],
    ["simulate", "--kc", "24", "--ke", "2.4", "--out", "{afile}/run"],
    ["simulate", "--kc", "24", "--ke", "2.4", "--out", "{folder}"],
    ["calibration", "--kc", "24", "--ke", "2.4", "--focal-error", "0.01", "--out", "{missing}/w.csv"],
    ["roa", "--kc", "24", "--ke", "2.4", "--out", "{missing}/r.json"],
    ["roa", "--kc", "24", "--ke", "2.4", "--plot", "{afile}/r.png"],
    ["roa", "--kc", "24", "--ke", "2.4", "--write-gains", "{missing}/g.json"],
    ["design", "--kc-max", "100", "--ke-max", "100", "--out", "{missing}/g.json"],
    ["sweep", "--kc-max", "10", "--ke-max", "10", "--out", "{folder}"],
], ids=lambda a: f"{a[0]}-{a[-2]}-{a[-1].split('}')[0][1:]}")
def test_an_output_it_cannot_write_is_refused_before_the_work(argv, tmp_path, capsys, monkeypatch):
    import importlib
    module, name = _BEFORE_THE_WORK[argv[0]]

    def work(*args, **kwargs):
        raise AssertionError(f"{name} ran before the output path was checked")
    monkeypatch.setattr(importlib.import_module(module), name, work)
    (tmp_path / "afile").write_text("x")
    (tmp_path / "folder.csv").mkdir()
    paths = {"missing": str(tmp_path / "missing"), "afile": str(tmp_path / "afile"),
             "folder": str(tmp_path / ("folder.csv" if argv[0] == "sweep" else ""))}
    argv = [a.format(**paths) for a in argv] + (["--quiet"] if argv[0] in ("simulate", "sweep") else [])
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("vfcert: error: cannot write"), err
    assert any(s in err for s in ("does not exist", "is a file, not a folder", "is a folder")), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "folder.csv"]  # nothing written beside


@pytest.mark.parametrize("argv", [
    ["simulate", "--kc", "24", "--ke", "2.4", "--trajectory", "{fifo}"],
    ["report", "--load", "{fifo}", "--out", "{out}"],
    ["roa", "--kc", "24", "--ke", "2.4", "--init", "{fifo}"],
    ["roa", "--load", "{fifo}"],
    ["roa", "--kc", "24", "--ke", "2.4", "--features", "{fifo}"],
    ["design", "--kc-max", "10", "--ke-max", "10", "--region-file", "{fifo}"],
], ids=lambda a: f"{a[0]}-{a[-1] if a[0] != 'report' else '--load'}")
def test_every_input_file_that_is_a_pipe_is_refused_not_waited_on(argv, tmp_path, capsys):
    import os
    import threading
    fifo = tmp_path / "input.csv"
    os.mkfifo(fifo)
    argv = [a.format(fifo=fifo, out=tmp_path / "out") for a in argv]
    done = []
    thread = threading.Thread(target=lambda: done.append(main(argv)), daemon=True)
    thread.start()
    thread.join(30)
    if thread.is_alive():  # unblock the reader so that the test process can end
        with open(fifo, "w"):
            pass
        pytest.fail(f"{argv[0]} waited on a named pipe")
    assert done == [2]
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a regular file (a device, pipe or socket)" in err, err
    assert "(" + str(fifo) not in err  # said once, not wrapped in another file's message


def test_check_of_a_folder_that_is_no_dataset_says_so(tmp_path, capsys):
    for extra in ([], ["--row", "1"]):
        assert main(["check", str(tmp_path), *extra]) == 2
        err = capsys.readouterr().err
        assert "is not a vfcert dataset (no _manifest.json)" in err and "--row" not in err, err
