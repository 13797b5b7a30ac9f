"""``roa --load`` shows a saved result only when its gains give every number of it again (forgeries refused)."""

import json

import pytest

from vfcert.commands import main
from vfcert.errors import InvalidInputError
from vfcert.sim.roa.analysis import RegionOfAttraction


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    path = tmp_path_factory.mktemp("roa") / "r.json"
    assert main(["roa", "--kc", "24", "--ke", "2.4", "--pd", "0", "0", "1", "--samples", "200", "--out", str(path),
                 "--quiet", "--json"]) == 0
    return path


def _forged(tmp_path, saved, edit):
    d = json.loads(saved.read_text())
    edit(d)
    path = tmp_path / "f.json"
    path.write_text(json.dumps(d))
    return path


FORGERIES = {
    "level x100": (lambda d: d.update(level_proven=d["level_proven"] * 100), "level_proven"),
    "radius": (lambda d: d.update(radius_translation_mm=904.0), "radius_translation_mm"),
    "rho* 5": (lambda d: d.update(rho_star=5.0), "rho_star"),
    "K_c = I": (lambda d: d.update(K_c=[[float(i == j) for j in range(6)] for i in range(6)]), "not what its gains"),
    "sampled level": (lambda d: d.update(level_sampled=d["level_sampled"] * 2), "level_sampled"),
    "missing key": (lambda d: d.pop("binding"), "missing keys"),
    "extra key": (lambda d: d.update(note=1), "unexpected keys"),
    "bool gain": (lambda d: d["K_c"][0].__setitem__(0, True), "a boolean"),
    "camera key": (lambda d: d["camera"].update(lens="x"), "camera is not what"),
    "camera missing": (lambda d: d["camera"].pop("features"), "camera must hold"),
}


@pytest.mark.parametrize("name", sorted(FORGERIES))
def test_a_forged_roa_file_is_refused_in_one_line(saved, tmp_path, capsys, name):
    edit, phrase = FORGERIES[name]
    path = _forged(tmp_path, saved, edit)
    with pytest.raises(InvalidInputError, match=phrase):
        RegionOfAttraction.load(path)
    capsys.readouterr()
    assert main(["roa", "--load", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "proven" not in err.split(":")[0], err


def test_the_saved_file_itself_is_shown_again(saved, capsys):
    d = json.loads(saved.read_text())
    assert main(["roa", "--load", str(saved), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == d


@pytest.mark.slow
def test_a_file_with_runs_init_and_focal_is_re_derived_and_a_forged_run_refused(tmp_path, capsys):
    init = tmp_path / "init.json"
    init.write_text('{"p_ec": [0.01, 0, 0]}')
    path = tmp_path / "r.json"
    assert main(["roa", "--kc", "24", "--ke", "2.4", "--samples", "200", "--simulate", "2", "--init", str(init),
                 "--focal-error", "0.01", "--out", str(path), "--quiet", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert main(["roa", "--load", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == d
    d["simulation"]["converged"] = 0  # a simulated number is measured only if the seeded runs give it again
    path.write_text(json.dumps(d))
    assert main(["roa", "--load", str(path)]) == 2
    assert "simulation.converged is not what" in capsys.readouterr().err


def test_a_gain_file_whose_roa_camera_no_camera_has_is_one_line(tmp_path, capsys):
    from vfcert.certify.files.gainset import canonical_sha256
    path = tmp_path / "g.json"
    assert main(["roa", "--kc", "24", "--ke", "2.4", "--samples", "200", "--write-gains", str(path), "--quiet"]) == 0
    assert main(["check", str(path)]) == 0
    c = json.loads(path.read_text())
    for size in ([1e308, 1e308], [1e7 + 1, 480.0]):
        c["real_loop"]["camera"]["image_size"] = size
        c["sha256"] = canonical_sha256(c)
        path.write_text(json.dumps(c))
        capsys.readouterr()
        assert main(["check", str(path)]) == 2  # was an OverflowError (exit 1) at 1e308
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "image size" in err, err


@pytest.mark.slow
def test_a_camera_result_is_re_derived_and_a_forged_level_refused(tmp_path, capsys):
    path = tmp_path / "r.json"
    assert main(["roa", "--kc", "24", "--ke", "2.4", "--samples", "200", "--frame-rate", "200", "--delay", "0",
                 "--out", str(path), "--quiet"]) == 0
    assert main(["roa", "--load", str(path)]) == 0
    d = json.loads(path.read_text())
    d["level_proven"] *= 2
    path.write_text(json.dumps(d))
    capsys.readouterr()
    assert main(["roa", "--load", str(path)]) == 2
    assert "level_proven is not what" in capsys.readouterr().err


def _rotation_z(angle):
    import math
    c, s = math.cos(angle), math.sin(angle)
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


@pytest.fixture(scope="module")
def rotated(tmp_path_factory):
    """A result at R_d = a rotation of 0.3 rad about the optical axis (vfcert roa --gains of such a gain set)."""
    import numpy as np

    from vfcert.sim.roa.analysis import region_of_attraction
    path = tmp_path_factory.mktemp("roa-rd") / "r.json"
    region_of_attraction(24 * np.eye(6), 2.4 * np.eye(6), (0.0, 0.0, 1.0), np.array(_rotation_z(0.3)),
                         samples=200).save(path)
    return path


def test_roa_load_re_derives_at_the_recorded_r_d(rotated, saved, tmp_path):
    import numpy as np
    d = json.loads(rotated.read_text())
    assert np.allclose(d["R_d"], _rotation_z(0.3))  # recorded
    assert RegionOfAttraction.load(rotated).R_d == d["R_d"]  # and re-derived with it (on main: refused)
    assert json.loads(saved.read_text())["R_d"] == np.eye(3).tolist()
    # another rotation: the numbers it gives are not the file's
    with pytest.raises(InvalidInputError, match="is not what its gains and camera give"):
        RegionOfAttraction.load(_forged(tmp_path, rotated, lambda d: d.update(R_d=_rotation_z(0.6))))
    with pytest.raises(InvalidInputError, match="R_d"):  # not a rotation
        RegionOfAttraction.load(_forged(tmp_path, rotated, lambda d: d.update(R_d=[[2.0, 0, 0], [0, 1, 0], [0, 0, 1]])))


def test_a_file_without_r_d_is_read_at_r_d_equal_to_i(rotated, saved, tmp_path):
    # written before R_d was recorded: read as I, so a result at I loads and one at another R_d is refused
    old = _forged(tmp_path, saved, lambda d: d.pop("R_d"))
    assert RegionOfAttraction.load(old).level_proven == json.loads(saved.read_text())["level_proven"]
    with pytest.raises(InvalidInputError, match="is not what its gains and camera give"):
        RegionOfAttraction.load(_forged(tmp_path, rotated, lambda d: d.pop("R_d")))
