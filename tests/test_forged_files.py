"""Forged and oversized gain files: every byte accounted for, every carried number re-derived, refusals fast.

The cases are those an attacker and an unlucky user tried (zip tricks, numbers carried but never
verified, sizes); each must be refused in one line, or, for what the writer itself writes, accepted.
"""

import io
import json
import time
import zipfile

import numpy as np
import pytest

import vfcert
from vfcert.certify.files.gainset import canonical_sha256
from vfcert.certify.files.formats import GAIN_FORMATS
from vfcert.commands import main
from vfcert.errors import GainFileError

PD = [0.0, 0.0, 1.0]


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """A design for a 30 Hz camera (it carries a camera record and a design record), as JSON content."""
    d = vfcert.design(PD, "diagonal", vfcert.Limits(kc_max=100, ke_max=100),
                      camera=vfcert.certify.sampled.bracket.Camera(30.0, 1))
    path = d.save(tmp_path_factory.mktemp("g") / "g.json")
    return json.loads(open(path).read())


def _write(tmp_path, content, ext, name="forged"):
    content = json.loads(json.dumps(content))
    content["sha256"] = canonical_sha256(content)  # re-hashed: the hash proves nothing, the numbers must
    data = GAIN_FORMATS[ext].write(content)
    path = tmp_path / f"{name}{ext}"
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


def _refused(path, match):
    t = time.perf_counter()
    with pytest.raises(GainFileError, match=match):
        vfcert.GainSet.load(path)
    assert time.perf_counter() - t < 2.0  # a refusal is fast


@pytest.mark.parametrize("ext", [".json", ".yaml", ".mat", ".npz", ".csv"])
def test_the_writers_own_files_are_accepted(designed, tmp_path, ext):
    assert vfcert.GainSet.load(_write(tmp_path, designed, ext, "genuine")).certificate.verified


@pytest.mark.parametrize("ext", [".json", ".yaml", ".mat", ".npz", ".csv"])
@pytest.mark.parametrize("edit,match", [
    (lambda c: (c["camera"].pop("stability_margin"), c["camera"].update(rate_bound=1e6)), "both stability_margin"),
    (lambda c: c["camera"].update(lens="fisheye"), "does not write"),
    (lambda c: c["bounds"]["theorem2"].update(status="verified for every camera and every calibration error"),
     "status"),
    (lambda c: c["bounds"]["sampled"].update(margin=0.5), "margin"),
    (lambda c: c["design"].update(rate=60.0), "rate"),
    (lambda c: c["design"].update(effort=1.0), "effort"),
    (lambda c: c["design"].update(blob=[[[[[[[[[[1]]]]]]]]]]), "larger than any record"),
    (lambda c: c["design"].update(blob=list(range(20000))), "larger than"),
])
def test_numbers_carried_but_not_derived_are_refused_in_every_format(designed, tmp_path, ext, edit, match):
    c = json.loads(json.dumps(designed))
    edit(c)
    _refused(_write(tmp_path, c, ext), match)


def test_gains_scaled_with_every_gamma_recomputed_keep_no_old_design_record(designed, tmp_path):
    from vfcert.certify.files.gainset import gainset_content
    K_c, K_e = 1.1 * np.array(designed["K_c"]), 1.1 * np.array(designed["K_e"])
    cert = vfcert.certify_gains(K_c, K_e, PD, camera=vfcert.certify.sampled.bracket.Camera(30.0, 1))
    c = gainset_content(cert, structure="diagonal", design=designed["design"])
    _refused(_write(tmp_path, c, ".json"), "lambda_max")


def _npz_members(path):
    with zipfile.ZipFile(path) as z:
        return {n: z.read(n) for n in z.namelist()}


def _zip(members, comment=b""):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for n, data in members.items():
            z.writestr(n, data)
        z.comment = comment
    return buf.getvalue()


def test_npz_container_tricks_are_refused(designed, tmp_path):
    genuine = _write(tmp_path, designed, ".npz", "genuine")
    members = _npz_members(genuine)
    forged = io.BytesIO()
    np.save(forged, 500 * np.eye(6))
    cases = {
        "beside": _zip({**members, "K_c": forged.getvalue()}),           # a second K_c beside the genuine K_c.npy
        "prepended": _zip({"K_c.npy": forged.getvalue()}) + genuine.read_bytes(),
        "junk before": b"junk" + genuine.read_bytes(),
        "junk after": genuine.read_bytes() + b"junk",
        "comment": _zip(members, comment=b"hello"),
    }
    for name, data in cases.items():
        (tmp_path / "x.npz").write_bytes(data)
        with pytest.raises(GainFileError):
            vfcert.GainSet.load(tmp_path / "x.npz")
    flat = io.BytesIO()
    np.save(flat, np.array(designed["K_c"]).ravel())  # K_c as (36,): the same numbers, not the writer's shape
    (tmp_path / "x.npz").write_bytes(_zip({**members, "K_c.npy": flat.getvalue()}))
    _refused(tmp_path / "x.npz", "K_c")


def test_a_mat_file_with_another_shape_is_refused(designed, tmp_path):
    import scipy.io as sio
    genuine = _write(tmp_path, designed, ".mat", "genuine")
    m = {k: v for k, v in sio.loadmat(genuine).items() if not k.startswith("__")}
    m["K_c"] = np.array(designed["K_c"]).reshape(36, 1)
    sio.savemat(tmp_path / "x.mat", m)
    _refused(tmp_path / "x.mat", "K_c")


def test_archives_that_expand_are_refused_before_they_expand(designed, tmp_path):
    genuine = _write(tmp_path, designed, ".npz", "genuine")
    members = _npz_members(genuine)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for n, data in members.items():
            if n != "certificate_json.npy":
                z.writestr(n, data)
        with z.open("certificate_json.npy", "w") as f:  # 64 MiB of zeros, a few kB compressed
            for _ in range(64):
                f.write(bytes(1 << 20))
    (tmp_path / "bomb.npz").write_bytes(buf.getvalue())
    assert (tmp_path / "bomb.npz").stat().st_size < 1 << 20
    _refused(tmp_path / "bomb.npz", "expand")
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * (5 << 20) + "\n")
    _refused(big, "bytes")


def test_an_integer_beyond_float_range_is_one_line(designed, tmp_path, capsys):
    text = json.dumps({**designed, "limits": {**designed["limits"], "kc_max": 1}}).replace(
        '"kc_max": 1', '"kc_max": 1' + "0" * 400)
    (tmp_path / "huge.json").write_text(text)
    assert main(["check", str(tmp_path / "huge.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "digits" in err
