"""Gain files carry the camera record (``roa --frame-rate F --write-gains``), and ``check`` re-derives it.

The record holds the camera, the level and the storage's numbers; on load every bound is recomputed from the
gains and the storage's LMI is checked by its eigenvalues
(:func:`vfcert.certify.realloop.camera.record.verify_camera_roa_record`). A forged record whose hash was made
again (as anyone can) is refused in one line, exit 2.
"""

import copy
import json

import numpy as np
import pytest
from vfcert.certify.files.gainset import GainSet, canonical_sha256
from vfcert.certify.realloop.camera.record import (
    CAMERA_RECORD_STATUS,
    camera_roa_record,
    verify_camera_roa_record,
)

from vfcert.commands import main
from vfcert.errors import GainFileError

KC, KE, P_D = 24.0 * np.eye(6), 2.4 * np.eye(6), np.array([0.0, 0.0, 1.0])  # the paper's first set


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """``vfcert roa --kc 24 --ke 2.4 --frame-rate 200 --delay 0 --write-gains``: (c) of issue 30, a cheap proof."""
    path = tmp_path_factory.mktemp("camera-gains") / "g200.json"
    assert main(["roa", "--kc", "24", "--ke", "2.4", "--frame-rate", "200", "--delay", "0", "--samples", "500",
                 "--quiet", "--write-gains", str(path)]) == 0
    return path, json.loads(path.read_text())


def _rehashed(content, path):
    content = copy.deepcopy(content)
    content["sha256"] = canonical_sha256(content)
    path.write_text(json.dumps(content))
    return path


def test_the_written_file_carries_both_records_and_check_re_derives_them(written, capsys):
    path, content = written
    rec = content["real_loop_camera"]
    assert rec["status"] == CAMERA_RECORD_STATUS
    assert rec["camera"]["frame_rate"] == 200.0 and rec["camera"]["delay"] == 0
    # 3.995e-3 at 200 Hz, d = 0 against the continuous 4.083e-3 (report-cam30's bench_roa, case (c))
    assert rec["level"] == pytest.approx(3.995e-3, rel=2e-3)
    assert content["real_loop"]["level"] == pytest.approx(4.083e-3, rel=2e-3)
    gs = GainSet.load(path)
    assert gs.real_loop_camera == rec
    lvl = verify_camera_roa_record(rec, KC, KE, P_D, np.eye(3), "test")
    assert lvl == pytest.approx(rec["level"], rel=1e-12)
    capsys.readouterr()
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "region on the camera" in out and "200 Hz" in out and "re-verified" in out


FORGERIES = {
    "level x1.5": (lambda r: r.update(level=r["level"] * 1.5), "is not the level its storage proves"),
    "tau_n halved": (lambda r: r["storage"].update(tau_n=r["storage"]["tau_n"] / 2), "fails its eigenvalue check"),
    # (halving one kappa alone may leave a valid certificate: at d = 0 the LMI is solved for feasibility only)
    "every kappa zero": (lambda r: r["storage"].update(kappa=[0.0, 0.0, 0.0]), "fails its eigenvalue check"),
    "frame level x2": (lambda r: r["storage"].update(frame_level=r["storage"]["frame_level"] * 2), "storage"),
    "another frame rate": (lambda r: (r["camera"].update(frame_rate=100.0), r["storage"].update(frame_rate=100.0)),
                           "real_loop_camera"),
    "camera and storage disagree": (lambda r: r["camera"].update(delay=1), "are not the storage's"),
    "an extra key": (lambda r: r.update(binding="n"), "real_loop_camera"),
    "another status": (lambda r: r.update(status="proven"), "is not the one vfcert writes"),
    "a smaller image": (lambda r: r["camera"].update(image_size=[64.0, 48.0]), "real_loop_camera"),
}


@pytest.mark.parametrize("name", list(FORGERIES))
def test_a_forged_camera_record_is_refused_in_one_line(written, tmp_path, capsys, name):
    _, content = written
    edit, phrase = FORGERIES[name]
    forged = copy.deepcopy(content)
    edit(forged["real_loop_camera"])
    path = _rehashed(forged, tmp_path / "forged.json")
    capsys.readouterr()
    assert main(["check", str(path)]) == 2, name
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and phrase in err and "Traceback" not in err, (name, err)
    with pytest.raises(GainFileError):
        GainSet.load(path)


def test_the_honest_record_rehashed_still_loads(written, tmp_path):
    """The refusals above are the edits', not the re-hashing's."""
    _, content = written
    assert GainSet.load(_rehashed(content, tmp_path / "same.json")).real_loop_camera == content["real_loop_camera"]


def test_below_f_min_nothing_is_written(tmp_path, capsys):
    path = tmp_path / "g30.json"
    capsys.readouterr()
    assert main(["roa", "--kc", "24", "--ke", "2.4", "--frame-rate", "30", "--delay", "1", "--samples", "500",
                 "--quiet", "--write-gains", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not stable at this frame rate" in err and "nothing to write" in err
    assert not path.exists()


def test_a_result_without_a_camera_level_has_no_record():
    class NoLevel:
        level_proven, storage_camera = 0.0, None
    with pytest.raises(ValueError):
        camera_roa_record(NoLevel())


@pytest.mark.slow
def test_a_delayed_camera_record_with_its_queue_storage_re_derives(tmp_path):
    """d = 1 (P is the 24 x 24 storage of the queue): 24/2.4 at 100 Hz, (b) of issue 30, with the report's search."""
    import dataclasses

    from vfcert.certify.realloop.camera.proof import COARSE_SEARCH
    from vfcert.sim.roa.analysis import region_of_attraction
    from vfcert.sim.roa.camera import camera_region
    cont = region_of_attraction(KC, KE, P_D, samples=500)
    res = camera_region(cont, 100.0, 1, starts=0, search=COARSE_SEARCH)
    assert res.level_proven > 0
    rec = camera_roa_record(res)
    assert np.asarray(rec["storage"]["P"]).shape == (24, 24)
    from vfcert.certify.certificate import certify_gains
    gs = dataclasses.replace(GainSet.from_certificate(certify_gains(KC, KE, P_D)), real_loop_camera=rec)
    path = tmp_path / "g100.json"
    gs.save(path)
    assert GainSet.load(path).real_loop_camera["level"] == pytest.approx(res.level_proven, rel=1e-12)
    forged = json.loads(path.read_text())
    forged["real_loop_camera"]["storage"]["P"][12][12] *= 0.5  # the queue's own block
    with pytest.raises(GainFileError, match="eigenvalue check"):
        GainSet.load(_rehashed(forged, tmp_path / "forged.json"))
