"""Bring your own gains: K_c, K_e and p_d from MATLAB/Octave, NumPy, ROS 2, JSON or CSV, certified here."""

import json

import numpy as np
import pytest
import scipy.io as sio
import yaml

from vfcert.certify import certify_gains
from vfcert.certify.files.bare import read_bare_gains
from vfcert.commands import main
from vfcert.errors import GainFileError

KC = np.diag([24.0, 24.0, 24.0, 20.0, 20.0, 20.0])
KE = 2.4 * np.eye(6)
PD = np.array([0.0, 0.0, 1.0])
GAMMA = certify_gains(KC, KE, PD).gamma_theorem2


def _files(tmp_path):
    f = {}
    f["octave.mat"] = tmp_path / "octave.mat"
    sio.savemat(f["octave.mat"], {"Kc": KC, "Ke": KE, "pd": PD.reshape(3, 1)})  # v5, p_d a column as Octave saves
    f["v4.mat"] = tmp_path / "v4.mat"
    sio.savemat(f["v4.mat"], {"K_c": KC, "K_e": KE, "p_d": PD.reshape(1, 3)}, format="4")
    f["arrays.npz"] = tmp_path / "arrays.npz"
    np.savez(f["arrays.npz"], K_c=KC, K_e=KE, p_d=PD)
    f["plain.json"] = tmp_path / "plain.json"
    f["plain.json"].write_text(json.dumps({"K_c": KC.tolist(), "K_e": np.diag(KE).tolist(), "p_d": PD.tolist()}))
    f["ros.yaml"] = tmp_path / "ros.yaml"
    f["ros.yaml"].write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "vfcert.K_c": KC.ravel().tolist(), "vfcert.K_e": KE.ravel().tolist(), "vfcert.p_d": PD.tolist()}}}))
    f["node.yaml"] = tmp_path / "node.yaml"
    f["node.yaml"].write_text(yaml.safe_dump({"servo": {"ros__parameters": {
        "K_c": KC.ravel().tolist(), "K_e": KE.ravel().tolist(), "p_d": PD.tolist()}}}))
    f["rows.csv"] = tmp_path / "rows.csv"
    f["rows.csv"].write_text("\n".join(["# K_c row by row, K_e as k, p_d"] + ["K_c," + ",".join(str(float(x)) for x in r) for r in KC]
                                       + ["K_e,2.4", "p_d,0,0,1"]) + "\n")
    return f


def test_every_bare_format_gives_the_gamma_of_the_same_gains(tmp_path, capsys):
    for name, path in _files(tmp_path).items():
        K_c, K_e, p_d, _ = read_bare_gains(path)
        assert np.array_equal(K_c, KC) and np.array_equal(K_e, KE) and np.array_equal(p_d, PD), name
        assert main(["gamma", "--gains", str(path), "--json"]) == 0, name
        assert json.loads(capsys.readouterr().out)["gamma_theorem2"] == pytest.approx(GAMMA, rel=1e-12), name
    # 36 numbers on the command line, row-major
    assert main(["gamma", "--pd", "0", "0", "1", "--kc", ",".join(str(float(x)) for x in KC.ravel()), "--ke", "2.4", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gamma_theorem2"] == pytest.approx(GAMMA, rel=1e-12)


def test_certify_writes_a_verified_gain_set_and_simulate_and_calibration_read_bare_files(tmp_path, capsys):
    f = _files(tmp_path)
    out = tmp_path / "g.json"
    assert main(["certify", str(f["octave.mat"]), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["check", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gamma_theorem2"] == pytest.approx(GAMMA, rel=1e-12)
    assert main(["calibration", "--gains", str(f["arrays.npz"]), "--focal-tolerance", "0", "--layout-tolerance", "0",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verdict"] == "proven_stable"
    assert main(["simulate", "--gains", str(f["ros.yaml"]), "--duration", "1", "--quiet", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gamma_theorem2"] == pytest.approx(GAMMA, rel=1e-12)


@pytest.mark.parametrize("arrays,msg", [({"K_c": np.eye(5), "K_e": KE, "p_d": PD}, "K_c must be 6x6"),
                                        ({"K_c": KC, "K_e": KE}, "no p_d"),
                                        ({"K_c": KC, "K_e": KE, "p_d": [0, 1]}, "p_d must be three numbers"),
                                        ({"K_c": KC, "Kc": KC, "K_e": KE, "p_d": PD}, "given twice"),
                                        ({"K_c": KC * np.nan, "K_e": KE, "p_d": PD}, "not finite")])
def test_missing_or_ill_shaped_arrays_are_one_line(tmp_path, capsys, arrays, msg):
    path = tmp_path / "bad.npz"
    np.savez(path, **{k: np.asarray(v) for k, v in arrays.items()})
    with pytest.raises(GainFileError, match=msg):
        read_bare_gains(path)
    assert main(["gamma", "--gains", str(path)]) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1


def test_an_edited_vfcert_gain_set_is_never_read_as_bare(tmp_path, capsys):
    import vfcert
    path = vfcert.GainSet.from_certificate(certify_gains(24, 2.4, PD)).save(tmp_path / "g.npz")
    data = dict(np.load(path, allow_pickle=False))
    data["K_c"] = 500 * np.eye(6)
    np.savez(tmp_path / "edited.npz", **data)
    assert main(["gamma", "--gains", str(tmp_path / "edited.npz")]) == 2
    assert "edited" in capsys.readouterr().err
    with pytest.raises(GainFileError, match="a vfcert gain set, not a bare file"):
        read_bare_gains(tmp_path / "edited.npz")


def test_the_same_gains_certified_twice_or_from_any_format_hash_the_same(tmp_path, capsys):
    # the hash covers the certified content only: no solver timings, no provenance (which file, when, versions)
    hashes = {}
    for i, (name, path) in enumerate(list(_files(tmp_path).items()) * 2):
        out = tmp_path / f"g{i}.json"
        assert main(["certify", str(path), "--out", str(out), "--json"]) == 0, name
        capsys.readouterr()
        content = json.loads(out.read_text())
        hashes.setdefault(content["sha256"], []).append(name)
    assert len(hashes) == 1, hashes
    # the hash still sees the gains: an edited K_c is refused, an edited timing or provenance is not the hash's
    content = json.loads((tmp_path / "g0.json").read_text())
    content["bounds"]["tight"]["solver"]["wall_time"] = 99.0
    content["design"] = {"certified_from": "elsewhere.mat"}
    (tmp_path / "timing.json").write_text(json.dumps(content))
    assert main(["check", str(tmp_path / "timing.json")]) == 0
    content["K_c"][0][0] = 12.0
    (tmp_path / "edited.json").write_text(json.dumps(content))
    assert main(["check", str(tmp_path / "edited.json")]) == 2
    assert "SHA-256 mismatch" in capsys.readouterr().err


def test_files_hashed_by_the_earlier_rules_still_verify(tmp_path, capsys):
    from vfcert.certify.files.gainset import canonical_sha256
    out = tmp_path / "g.json"
    assert main(["certify", str(_files(tmp_path)["plain.json"]), "--out", str(out)]) == 0
    content = json.loads(out.read_text())
    for rule in ("without created and versions", "everything"):
        content["sha256"] = canonical_sha256(content, rule=rule)
        assert content["sha256"] != canonical_sha256(content)  # the rules differ: this checks the old one
        (tmp_path / "old.json").write_text(json.dumps(content))
        assert main(["check", str(tmp_path / "old.json")]) == 0, rule
