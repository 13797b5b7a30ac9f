"""``report --load`` renders a saved study only when its gains give every certified number of it again."""

import copy
import json
import os

import pytest

from vfcert.commands import main


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    import vfcert
    from vfcert.io import atomic_write
    path = tmp_path_factory.mktemp("study") / "results.json"
    atomic_write(path, json.dumps(vfcert.run_study(progress=False).to_dict()))
    return json.loads(path.read_text())


FORGERIES = {
    "K_c = 72 I beside the 24/2.4 runs": (
        lambda d: d["rows"][0]["certificate"].update(K_c=[[72.0 * (i == j) for j in range(6)] for i in range(6)]),
        "run_from.K_c"),  # caught before anything runs: the runs were made from other gains
    "real-loop level x100": (lambda d: d["rows"][0]["real_loop"].update(
        level_proven=d["rows"][0]["real_loop"]["level_proven"] * 100), "real_loop.level_proven"),
    "camera level x2 (the set designed for the camera)": (lambda d: d["rows"][-1]["real_loop_camera"].update(
        level_proven=d["rows"][-1]["real_loop_camera"]["level_proven"] * 2), "real_loop_camera.level_proven"),
    "camera storage multiplier halved": (lambda d: d["rows"][-1]["real_loop_camera"]["storage_camera"].update(
        tau_n=d["rows"][-1]["real_loop_camera"]["storage_camera"]["tau_n"] / 2), "real_loop_camera.storage_camera"),
    "'not stable on the camera' copied onto the stable set": (lambda d: d["rows"][-1].update(
        real_loop_camera=d["rows"][0]["real_loop_camera"]), "real_loop_camera."),
    "a run of other gains": (lambda d: d["rows"][1].update(paper=d["rows"][0]["paper"]), "a simulation of other"),
    "sweep gamma": (lambda d: d["sweep"]["gamma"].__setitem__(0, 0.01), "sweep.gamma[0]"),
    "a measured gain, consistently": (lambda d: _scale_gain(d["rows"][0], 0.5), "paper.summary.int_e2"),
}


def _scale_gain(row, f):
    """A forger's consistent edit of a measured run: the empirical gain and the integral it comes from."""
    s = row["paper"]["summary"]
    s["empirical_gain"] *= f
    s["int_e2"] *= f * f


@pytest.mark.slow
def test_a_forged_study_is_refused_and_the_honest_one_renders(study, tmp_path, capsys):
    honest = tmp_path / "honest.json"
    honest.write_text(json.dumps(study))
    assert main(["report", "--load", str(honest), "--format", "html", "--out", str(tmp_path / "ok"), "--quiet"]) == 0
    for name, (edit, phrase) in FORGERIES.items():
        d = copy.deepcopy(study)
        edit(d)
        path = tmp_path / "forged.json"
        path.write_text(json.dumps(d))
        out = tmp_path / name.replace(" ", "_").replace("/", "-")
        capsys.readouterr()
        assert main(["report", "--load", str(path), "--format", "html", "--out", str(out), "--quiet"]) == 2, name
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and phrase in err, (name, err)
        assert not os.path.exists(out / "report.html"), name


@pytest.fixture(scope="module")
def fresh(study):
    """Each row's measured part made again (once: the forgeries below compare against it)."""
    from vfcert.reports.verify_runs import measured_again
    return measured_again(study, "results.json")


def _nudge(path, factor):
    def edit(d):
        *keys, last = path
        cur = d
        for k in keys:
            cur = cur[k]
        cur[last] = cur[last] * factor
    return edit


MEASURED = {  # (where in the study, the key the refusal names)
    "paper empirical gain": (("rows", 0, "paper", "summary", "empirical_gain"), "paper.summary.empirical_gain"),
    "worst ratio": (("rows", 1, "worst", "ratio_final"), "worst.ratio_final"),
    "a (52) slack": (("rows", 2, "paper", "l2", "theorem2", "min_slack"), "paper.l2.theorem2.min_slack"),
    "a camera point": (("rows", 0, "camera", "points", "ratio", 1), "camera.points.ratio[1]"),
    "the camera's paper run": (("rows", 3, "camera", "paper", "summary", "int_e2"), "camera.paper.summary.int_e2"),
    "a drawn series point": (("rows", 0, "series", "e_norm", 100), "series.e_norm[100]"),
    "a singular value": (("rows", 1, "series", "sigma", 5, 0), "series.sigma[5][0]"),
    "the camera verdict's bound": (("rows", 0, "camera", "curve", "upper", 2), "camera.curve.upper[2]"),
}


@pytest.mark.slow
def test_every_measured_number_is_run_again_and_a_forged_one_is_refused(study, fresh):
    from vfcert.reports.verify_runs import compare_measured

    from vfcert.errors import InvalidInputError
    compare_measured(study, fresh, "results.json")  # the honest file: the re-run is the same, bit for bit
    assert len(fresh) == len(study["rows"]) == 4
    for name, (path, key) in MEASURED.items():
        for factor, refused in ((1 + 1e-12, False), (1 + 1e-6, True), (0.5, True)):
            d = copy.deepcopy(study)
            _nudge(path, factor)(d)
            if not refused:  # within the comparison's 1e-9: the same number, re-run on another machine
                compare_measured(d, fresh, "results.json")
                continue
            with pytest.raises(InvalidInputError) as exc:
                compare_measured(d, fresh, "results.json")
            msg = str(exc.value)
            assert key in msg and "\n" not in msg and "re-run" in msg, (name, msg)
    d = copy.deepcopy(study)
    d["rows"][0]["paper"]["summary"]["empirical_gain"] = 0.001
    with pytest.raises(InvalidInputError, match=r"\(0\.001 in the file, [0-9.]+ re-run\)"):
        compare_measured(d, fresh, "results.json")


RUN_FROM = {
    "eps": lambda r: r.update(eps=0.04),
    "duration": lambda r: r.update(duration=4.0),
    "K_c": lambda r: r["K_c"][0].__setitem__(0, 50.0),
    "config.step": lambda r: r["config"].update(step=2e-3),
    "camera.frame_rate": lambda r: r["camera"].update(frame_rate=60.0),
    "sha256": lambda r: r.update(sha256="0" * 64),
}


@pytest.mark.slow
def test_the_run_records_say_what_each_row_was_run_from(study, tmp_path):
    """Each row records its gains, p_d, scenario, eps, duration, loop and camera with their hash: an edited one
    is refused before anything runs."""
    import hashlib
    import time

    from vfcert.reports.verify_runs import measured_again

    from vfcert.errors import InvalidInputError
    for row in study["rows"]:
        rec = row["run_from"]
        assert rec["K_c"] == row["certificate"]["K_c"] and rec["p_d"] == study["params"]["p_d"]
        assert rec["config"] == study["params"]["config"] and rec["eps"] == study["params"]["eps"]
        rest = {k: v for k, v in rec.items() if k != "sha256"}
        assert rec["sha256"] == hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()
    assert len({r["run_from"]["sha256"] for r in study["rows"]}) == 4  # four gain sets, four hashes
    for key, edit in RUN_FROM.items():
        d = copy.deepcopy(study)
        edit(d["rows"][1]["run_from"])
        t0 = time.perf_counter()
        with pytest.raises(InvalidInputError, match="run_from." + key.replace(".", r"\.")):
            measured_again(d, "results.json", workers=1)
        assert time.perf_counter() - t0 < 5, key  # refused before any proof or run


@pytest.mark.slow
def test_saved_datasets_are_refused_unless_their_folder_is_given_again(study):
    from vfcert.reports.verify_runs import verify_report

    from vfcert.errors import InvalidInputError
    for key, option in (("montecarlo", "--montecarlo"), ("schedule", "--schedule")):
        d = copy.deepcopy(study)
        d["params"][key] = {"name": "m", "summary": {}}
        with pytest.raises(InvalidInputError, match=f"give its folder again with {option} DIR"):
            verify_report(d, "results.json", workers=1)


@pytest.mark.slow
def test_the_loop_configuration_round_trips_and_an_unknown_one_is_refused(study):
    from vfcert.reports.verify_runs import loop_config

    from vfcert.errors import InvalidInputError
    params = study["params"]["config"]
    assert loop_config(params, "r").params() == params
    for edit, phrase in ((lambda p: p.update(integrator="Euler"), "params.config.integrator"),
                         (lambda p: p.pop("step"), "params.config is not a loop configuration"),
                         (lambda p: p.update(step=-1.0), "params.config is not a loop configuration"),
                         (lambda p: p.update(extra=1), "params.config")):
        p = copy.deepcopy(params)
        edit(p)
        with pytest.raises(InvalidInputError, match=phrase):
            loop_config(p, "r")
