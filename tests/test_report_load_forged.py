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
        "is not what its gains give"),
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
}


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
