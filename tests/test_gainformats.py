"""Every gain-set format: round trip, forged values, duplicates, extras, malformed and special files.

Each forged file keeps a valid embedded certificate (and hash); what changes is a value
beside it that a robot controller or another tool would read.  Each must be refused in
one line, by the library and by ``vfcert check`` (exit 2).
"""

import io
import json
import os
import zipfile

import numpy as np
import pytest

from vfcert.certify import Limits, design
from vfcert.certify.files.gainset import load_gainset, save_gainset
from vfcert.certify.files.formats import EXTENSIONS, GAIN_FORMATS, format_help
from vfcert.commands import main
from vfcert.errors import GainFileError
from conftest import PAPER_PD


@pytest.fixture(scope="module")
def designed():
    return design(PAPER_PD, "diagonal", Limits(kc_max=24, ke_max=2.4), certificate="tight")


@pytest.fixture
def files(tmp_path, designed):
    return {ext: save_gainset(tmp_path / f"g{ext}", designed) for ext in (".json", ".yaml", ".mat", ".npz", ".csv")}


def _refused(path, capsys, match=None):
    with pytest.raises(GainFileError, match=match):
        load_gainset(path)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("vfcert: error: ") and "Traceback" not in err


@pytest.mark.parametrize("ext", [".json", ".yaml", ".yml", ".mat", ".npz", ".csv"])
def test_every_format_round_trips_and_re_verifies(tmp_path, designed, ext, capsys):
    path = save_gainset(tmp_path / f"g{ext}", designed)
    content, cert = load_gainset(path)
    np.testing.assert_array_equal(cert.K_c, designed.certificate.K_c)
    assert cert.gamma_tight == designed.certificate.gamma_tight
    assert main(["check", path]) == 0
    capsys.readouterr()


def test_the_help_text_and_the_extensions_come_from_the_table():
    assert EXTENSIONS == tuple(GAIN_FORMATS)
    for ext in (".json", ".yaml", ".mat", ".npz", ".csv"):
        assert ext in format_help()


def _edit_text(path, old, new, count=1):
    text = open(path, encoding="utf-8").read()
    assert old in text, old
    open(path, "w", encoding="utf-8").write(text.replace(old, new, count))
    return path


def _gamma_line(path, kind):
    return next(line for line in open(path, encoding="utf-8") if line.strip().startswith(f"gamma_{kind}:"))


def test_yaml_forgeries_are_refused(files, capsys):
    p = files[".yaml"]
    original = open(p, encoding="utf-8").read()
    forgeries = [
        lambda: _edit_text(p, _gamma_line(p, "theorem2"), "      gamma_theorem2: 0.05\n"),
        lambda: _edit_text(p, "      p_d: [", "      K_c: [500.0, 0.0]\n      p_d: ["),  # duplicate key
        lambda: open(p, "a").write("/visual_servo:\n  ros__parameters:\n    vfcert:\n      K_c: [500.0]\n"),
        lambda: _edit_text(p, "      alpha: [", "      alpha: [9.0, "),
        lambda: _edit_text(p, "structure: \"diagonal\"", "structure: \"scalar\""),
        lambda: _edit_text(p, "      sha256: \"", "      sha256: \"0"),
        lambda: _edit_text(p, "      R_d: [1.0", "      R_d: [-1.0"),
        lambda: _edit_text(p, "      alpha:", "      extra: 1.0\n      alpha:"),
        lambda: _edit_text(p, "      K_c: [", "      K_c: !!python/tuple ["),
    ]
    for forge in forgeries:
        open(p, "w", encoding="utf-8").write(original)
        forge()
        _refused(p, capsys)


def test_yaml_malformed(files, capsys):
    p = files[".yaml"]
    for text in ("/**: [unclosed\n", "!!python/object/apply:os.system ['true']\n", "- a\n- b\n", "", "\x00\x01"):
        open(p, "w", encoding="utf-8").write(text)
        _refused(p, capsys)


def test_json_duplicate_keys_and_constants_are_refused(files, capsys):
    p = files[".json"]
    text = open(p, encoding="utf-8").read()
    open(p, "w").write(text.replace('  "K_c": [', '  "K_c": [[500]], "K_c": [', 1))
    _refused(p, capsys, "duplicate key")
    open(p, "w").write(text.replace('"verified": true', '"verified": NaN', 1))
    _refused(p, capsys)
    open(p, "w").write(text[: len(text) // 2])
    _refused(p, capsys, "not valid JSON")


def _npz_rewrite(path, change):
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    open(path, "wb").write(buf.getvalue())
    return path


def test_npz_forgeries_are_refused(files, capsys):
    p = files[".npz"]
    original = open(p, "rb").read()
    forgeries = [
        lambda a: a.__setitem__("gamma", a["gamma"] * 0.5),
        lambda a: a.__setitem__("alpha", a["alpha"] + 1),
        lambda a: a.__setitem__("R_d", -a["R_d"]),
        lambda a: a.__setitem__("K_c", a["K_c"] * 2),
        lambda a: a.__setitem__("extra", np.zeros(3)),
        lambda a: a.pop("alpha"),
        lambda a: a.__setitem__("gamma_kinds", np.array(["tight", "theorem2", "linear"])),
    ]
    for forge in forgeries:
        open(p, "wb").write(original)
        _npz_rewrite(p, forge)
        _refused(p, capsys)
    # a duplicate member: the zip holds K_c.npy twice (the second would win)
    open(p, "wb").write(original)
    with zipfile.ZipFile(p, "a") as z, pytest.warns(UserWarning, match="Duplicate"):
        z.writestr("K_c.npy", z.read("K_c.npy"))
    _refused(p, capsys, "duplicate")
    open(p, "wb").write(original[: len(original) // 2])  # truncated
    _refused(p, capsys)


def test_mat_forgeries_are_refused(files, capsys):
    from scipy.io import loadmat, savemat
    p = files[".mat"]
    original = open(p, "rb").read()
    m = {k: v for k, v in loadmat(p).items() if not k.startswith("__")}
    forgeries = [
        lambda a: a.__setitem__("gamma_tight", a["gamma_tight"] * 0.5),
        lambda a: a.__setitem__("alpha", a["alpha"] * 2),
        lambda a: a.__setitem__("sha256", "0" * 64),
        lambda a: a.__setitem__("R_d", -a["R_d"]),
        lambda a: a.__setitem__("extra", np.ones(2)),
    ]
    for forge in forgeries:
        a = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in m.items()}
        forge(a)
        savemat(p, a)
        _refused(p, capsys)
    open(p, "wb").write(original[:200])
    _refused(p, capsys)


def test_csv_is_checked_like_the_others(files, capsys):
    p = files[".csv"]
    original = open(p, encoding="utf-8").read()
    lines = original.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("gamma_theorem2"))
    open(p, "w").write("\n".join(lines[:k] + ["gamma_theorem2,1,0.05,,,,,"] + lines[k + 1:]) + "\n")
    _refused(p, capsys, "line")
    open(p, "w").write(original.replace("K_c,1,", "K_c,1,9", 1))
    _refused(p, capsys)


def test_special_files_are_refused_without_reading(tmp_path, capsys):
    if os.path.exists("/dev/zero"):
        os.symlink("/dev/zero", tmp_path / "z.json")
        _refused(tmp_path / "z.json", capsys, "not a regular file")
    os.mkfifo(tmp_path / "f.json")  # would block an open() for reading
    _refused(tmp_path / "f.json", capsys, "not a regular file")
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:
        fh.truncate(65 * 2 ** 20)
    _refused(big, capsys, "larger than")
    (tmp_path / "d.json").mkdir()
    _refused(tmp_path / "d.json", capsys, "folder")
