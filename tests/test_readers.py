"""One reader discipline: the reproducers of 'Trust, round 3' for bare gain files and the JSON/YAML readers.

Each case is a file a new user (or a forger) could hand vfcert; every one must be refused in one line
with exit 2, and a vfcert gain set in any disguise must go to the strict reader (and, edited, be refused
there), never be certified afresh.  Beside each refusal the honest twin is accepted (both sides of the
boundary).
"""

import io
import json
import os
import struct
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import scipy.io as sio
from vfcert.certify import certify_gains
from vfcert.certify.files.bare import read_bare_gains

from vfcert.commands import main
from vfcert.errors import GainFileError
from vfcert.readers import MAX_DEPTH, check_json_shape, load_yaml

KC = np.diag([24.0, 24.0, 24.0, 20.0, 20.0, 20.0])
KE = 2.4 * np.eye(6)
PD = np.array([0.0, 0.0, 1.0])


def _npy(a):
    buf = io.BytesIO()
    np.save(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def _zip(members):
    import warnings
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # a member twice is the point of that case
        for name, data in members:
            z.writestr(name, data)
    return buf.getvalue()


def _mat(fields, compress=True):
    buf = io.BytesIO()
    sio.savemat(buf, fields, do_compression=compress)
    return buf.getvalue()


def _yaml(params, extra=""):
    lines = ["/**:", "  ros__parameters:"] + [f"    {k}: {v}" for k, v in params.items()]
    return ("\n".join(lines) + "\n" + extra).encode()


GOOD_YAML = {"K_c": "[24.0, 24.0, 24.0, 20.0, 20.0, 20.0]", "K_e": "2.4", "p_d": "[0.0, 0.0, 1.0]"}
GOOD_JSON = {"K_c": np.diag(KC).tolist(), "K_e": 2.4, "p_d": PD.tolist()}
GOOD_CSV = "K_c,24,24,24,20,20,20\nK_e,2.4\np_d,0,0,1\n"


def _good_npz(**extra):
    return _zip([("K_c.npy", _npy(KC)), ("K_e.npy", _npy(KE)), ("p_d.npy", _npy(PD))]
                + [(k, v) for k, v in extra.items()])


# (file name, bytes, a phrase of the refusal)
CASES = {
    # two gains in one file: each refused, none certified
    "json_case_twin": ("g.json", json.dumps({**GOOD_JSON, "k_c": 72.0}).encode(), "K_c is given twice"),
    "csv_case_twin": ("g.csv", (GOOD_CSV + "k_c,72\n").encode(), "K_c is given twice"),
    "mat_case_twin": ("g.mat", _mat({"K_c": KC, "k_c": 3 * KC, "K_e": KE, "p_d": PD}), "K_c is given twice"),
    "npz_case_twin": ("g.npz", _good_npz(**{"k_c.npy": _npy(3 * KC)}), "K_c is given twice"),
    "yaml_duplicate_key": ("g.yaml", _yaml({**GOOD_YAML}, "    K_c: 72.0\n"), "given twice"),
    "yaml_prefixed_and_nested": ("g.yaml", _yaml({"vfcert.K_c": "24.0", "K_e": "2.4", "p_d": "[0, 0, 1]",
                                                  "vfcert": "{K_c: 72.0}"}), "given twice"),
    "npz_member_twice": ("g.npz", _good_npz(**{"K_c.npy": _npy(500 * np.eye(6))}), "twice"),
    "npz_with_and_without_npy": ("g.npz", _good_npz(K_c=_npy(500 * np.eye(6))), "given twice"),
    "npz_prepended": ("g.npz", _zip([("x.npy", _npy(1.0))]) + _good_npz(), "prepended"),
    # non-numbers read as numbers
    "json_true": ("g.json", json.dumps({**GOOD_JSON, "K_e": True}).encode(), "a boolean"),
    "json_string": ("g.json", json.dumps({**GOOD_JSON, "K_e": "24"}).encode(), "a string"),
    "npz_bool": ("g.npz", _zip([("K_c.npy", _npy(KC)), ("K_e.npy", _npy(np.ones(6, bool))), ("p_d.npy", _npy(PD))]),
                 "booleans"),
    "npz_complex": ("g.npz", _zip([("K_c.npy", _npy(KC + 1j)), ("K_e.npy", _npy(KE)), ("p_d.npy", _npy(PD))]),
                    "complex"),
    "mat_complex": ("g.mat", _mat({"K_c": KC + 1j, "K_e": KE, "p_d": PD}), "complex"),
    "mat_logical": ("g.mat", _mat({"K_c": KC, "K_e": np.ones((6, 6), bool), "p_d": PD}), "logical"),
    "mat_text": ("g.mat", _mat({"K_c": KC, "K_e": "24", "p_d": PD}), "text"),
    "yaml_yes": ("g.yaml", _yaml({**GOOD_YAML, "K_e": "yes"}), "YAML 1.1 boolean"),
    "yaml_binary": ("g.yaml", _yaml({**GOOD_YAML, "K_e": "!!binary MjQ="}), "YAML tag"),
    "yaml_octal": ("g.yaml", _yaml({**GOOD_YAML, "K_e": "030"}), "octal"),
    "yaml_underscore": ("g.yaml", _yaml({**GOOD_YAML, "K_e": "2_4"}), "'_'"),
    "yaml_date": ("g.yaml", _yaml({**GOOD_YAML, "K_e": "2024-01-01"}), "date"),
    "yaml_quoted": ("g.yaml", _yaml({**GOOD_YAML, "K_e": "'24'"}), "a string"),
    "csv_arabic": ("g.csv", "K_c,٢٤\nK_e,2.4\np_d,0,0,1\n".encode(), "ASCII digits"),
    "csv_fullwidth": ("g.csv", "K_c,２４\nK_e,2.4\np_d,0,0,1\n".encode(), "ASCII digits"),
    "csv_underscore": ("g.csv", b"K_c,2_4\nK_e,2.4\np_d,0,0,1\n", "ASCII digits"),
    "json_infinite": ("g.json", b'{"K_c": 1e999, "K_e": 2.4, "p_d": [0, 0, 1]}', "not finite"),
    # crashes that were
    "json_deep": ("g.json", b'{"K_c": ' + b"[" * 100_000 + b"]" * 100_000 + b"}", "nested deeper"),
    "yaml_deep": ("g.yaml", _yaml({**GOOD_YAML, "K_e": "[" * 100_000 + "]" * 100_000}), "nest"),
    "json_utf16": ("g.json", json.dumps(GOOD_JSON).encode("utf-16"), "UTF-16"),
    "yaml_latin1": ("g.yaml", _yaml(GOOD_YAML, "# caf\xe9\n".encode("latin-1").decode("latin-1")).replace(
        "é".encode(), b"\xe9"), "not UTF-8"),
    "csv_long_field": ("g.csv", ("K_c," + "2" * 200_000 + "\nK_e,2.4\np_d,0,0,1\n").encode(), "beyond any number"),
    "npz_huge_header": ("g.npz", _good_npz(**{"z.npy": _npy(np.zeros(1))[:0] + b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', "
                                              b"'fortran_order': False, 'shape': (1000000000000,), }" + b" " * 52 + b"\n"}),
                        "declares"),
    # small files, large costs
    "yaml_laughs": ("g.yaml", b'a: &a ["x","x"]\nb: &b [*a,*a]\nc: &c [*b,*b]\n', "anchor or alias"),
    "npz_zeros": ("g.npz", _good_npz(**{"z.npy": _npy(np.zeros(4 << 20))}), "expand"),
    "mat_zeros": ("g.mat", _mat({"K_c": KC, "K_e": KE, "p_d": PD, "z": np.zeros(4 << 20)}), "expand to more"),
}


def _mat_twice():
    """Two MAT records of one name: the second K_c appended after the first file's records."""
    first = _mat({"K_c": KC, "K_e": KE, "p_d": PD}, compress=False)
    second = _mat({"K_c": 3 * KC}, compress=False)
    return first + second[128:]


def _encrypted_local_only():
    data = bytearray(_good_npz())
    data[6] |= 0x01  # the first member's local header says encrypted, the central directory does not
    return bytes(data)


CASES["mat_variable_twice"] = ("g.mat", _mat_twice(), "twice")
CASES["npz_local_encryption"] = ("g.npz", _encrypted_local_only(), "local header")


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_reproducer_is_refused_in_one_line(tmp_path, capsys, case):
    name, data, phrase = CASES[case]
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(GainFileError, match=phrase):
        read_bare_gains(path)
    capsys.readouterr()
    assert main(["gamma", "--gains", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and phrase.strip("'") in err, err


@pytest.mark.parametrize("name,data", [("g.json", json.dumps(GOOD_JSON).encode()), ("g.csv", GOOD_CSV.encode()),
                                       ("g.yaml", _yaml(GOOD_YAML)), ("g.npz", _good_npz()),
                                       ("g.mat", _mat({"K_c": KC, "K_e": KE, "p_d": PD})),
                                       ("g.yaml", _yaml({**GOOD_YAML, "K_e": "2.4e0"})),
                                       ("g.yaml", _yaml({**GOOD_YAML, "K_e": "30"})),
                                       ("g.mat", _mat({"K_c": KC, "K_e": KE, "p_d": PD, "z": np.zeros(1000)}))])
def test_the_honest_twins_are_read(tmp_path, name, data):
    path = tmp_path / name
    path.write_bytes(data)
    K_c, K_e, p_d, _ = read_bare_gains(path)
    assert np.array_equal(K_c, KC) and np.array_equal(p_d, PD)
    assert K_e[0, 0] in (2.4, 30.0)


def test_yaml_030_reads_as_neither_24_nor_30():
    # YAML 1.1 (PyYAML) reads 030 as 24, YAML 1.2 (ROS 2) as 30: refused rather than guessed
    with pytest.raises(GainFileError, match="octal"):
        load_yaml("a: 030\n", "f", error=GainFileError)
    assert load_yaml("a: 30\nb: 0x1F\nc: .5\nd: true\ne: 1e3\n", "f") == {"a": 30, "b": 31, "c": 0.5, "d": True,
                                                                          "e": 1000.0}


def test_json_depth_is_bounded_both_sides():
    check_json_shape("[" * MAX_DEPTH + "]" * MAX_DEPTH, "f")
    with pytest.raises(ValueError, match="nested deeper"):
        check_json_shape("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1), "f")
    check_json_shape('["' + "[" * 1000 + '"]', "f")  # brackets inside a string do not count


def _gainset(tmp_path, ext):
    import pathlib

    import vfcert
    return pathlib.Path(vfcert.GainSet.from_certificate(certify_gains(24, 2.4, PD)).save(tmp_path / f"g{ext}"))


def test_an_edited_compressed_mat_gain_set_is_verified_as_one_not_certified_afresh(tmp_path, capsys):
    path = _gainset(tmp_path, ".mat")
    assert b"certificate_json" not in path.read_bytes()  # vfcert compresses: the name is not in the bytes
    m = {k: v for k, v in sio.loadmat(path).items() if not k.startswith("__")}
    m["K_c"] = m["K_c"] / 2
    edited = tmp_path / "edited.mat"
    sio.savemat(edited, m, do_compression=True)
    for argv in (["gamma", "--gains", str(edited)], ["certify", str(edited), "--out", str(tmp_path / "o.json")]):
        assert main(argv) == 2, argv
        assert "edited" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()
    assert main(["gamma", "--gains", str(path), "--json"]) == 0  # the unedited one is a verified gain set


def test_an_escaped_certificate_key_in_yaml_is_still_a_gain_set(tmp_path, capsys):
    path = _gainset(tmp_path, ".yaml")
    text = path.read_text().replace("      certificate_json:", '      "certificate\\x5fjson":')
    text = text.replace("K_c: [24.0", "K_c: [12.0", 1)
    edited = tmp_path / "edited.yaml"
    edited.write_text(text)
    assert main(["gamma", "--gains", str(edited)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "gain set" not in err.split(":")[0]


def test_strict_json_is_bounded_for_every_json_reader(tmp_path, capsys):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    for argv in (["roa", "--load", str(deep)], ["roa", "--init", str(deep), "--kc", "24", "--ke", "2.4", "--pd", "0", "0", "1"],
                 ["gamma", "--region-file", str(deep), "--kc", "24", "--ke", "2.4", "--pd", "0", "0", "1"]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "nested deeper" in err, (argv, err)


@pytest.mark.slow
def test_refusals_out_of_process_are_one_line_fast_and_small(tmp_path):
    """Out of process: exit 2, one line, no warning, under 2 s of the reader and 200 MB over the floor."""
    cases = {k: CASES[k] for k in ("yaml_laughs", "npz_zeros", "mat_zeros", "json_deep", "yaml_deep",
                                   "npz_huge_header", "json_infinite")}
    big = tmp_path / "list.yaml"  # a 0.9 MiB YAML list: 300,000 values, refused after counting 10,000
    big.write_bytes(_yaml({**GOOD_YAML, "x": "[" + ", ".join(["1"] * 300_000) + "]"}))
    (tmp_path / "long.yaml").write_bytes(_yaml({**GOOD_YAML, "x": "[" + ", ".join(["1"] * 2_000_000) + "]"}))
    bomb = tmp_path / "bomb.mat"
    bomb.write_bytes(_mat({"K_c": KC, "K_e": KE, "p_d": PD, "z": np.zeros(32 << 20)}))  # 256 MiB of zeros
    for case, (name, data, _) in cases.items():
        (tmp_path / f"{case}{os.path.splitext(name)[1]}").write_bytes(data)
    script = ("import resource, sys, time\nfrom vfcert.commands import main\n"
              "floor = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\nt = time.perf_counter()\n"
              "code = main(['gamma', '--gains', sys.argv[1]])\n"
              "print(code, time.perf_counter() - t, (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - floor) / 1024)")
    for f in sorted(tmp_path.iterdir()):
        r = subprocess.run([sys.executable, "-W", "default", "-c", script, str(f)], capture_output=True, text=True,
                           timeout=120, check=False)
        code, seconds, mb = r.stdout.split()
        assert code == "2" and r.stderr.count("\n") == 1 and "Warning" not in r.stderr, (f.name, r.stderr)
        assert float(seconds) < 2.0 and float(mb) < 200, (f.name, seconds, mb)


def test_mat_walk_counts_every_record():
    from vfcert.readers import mat_variables
    data = _mat({"K_c": KC, "K_e": KE, "p_d": PD})
    assert [v["name"] for v in mat_variables(data, "f")] == ["K_c", "K_e", "p_d"]
    with pytest.raises(ValueError, match="trailing"):
        mat_variables(data + b"\x00" * 4, "f")
    with pytest.raises(ValueError, match="past the end"):
        mat_variables(data[:-3], "f")
    assert struct.unpack("<I", data[128:132])[0] == 15  # compressed, as savemat(do_compression=True) writes


@pytest.mark.parametrize("argv,content,phrase", [
    (["roa", "--init", "{f}", "--kc", "24", "--ke", "2.4", "--pd", "0", "0", "1"], '{"p_ec": [true, 0, 0]}',
     "a boolean"),
    (["roa", "--init", "{f}", "--kc", "24", "--ke", "2.4", "--pd", "0", "0", "1"], '{"p_ec": ["0.01", 0, 0]}',
     "a string"),
    (["gamma", "--region-file", "{f}", "--kc", "24", "--ke", "2.4", "--pd", "0", "0", "1"],
     '{"vertices": [[true, 0, 1], [0.1, 0, 1], [0, 0.1, 1], [0, 0, 1.1]]}', "a boolean"),
])
def test_json_inputs_read_numbers_only(tmp_path, capsys, argv, content, phrase):
    f = tmp_path / "in.json"
    f.write_text(content)
    assert main([a.replace("{f}", str(f)) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and phrase in err, err


@pytest.mark.parametrize("text,phrase", [("0,0,0\n" * 8 + "٢,0,0\n", "ASCII digits"),
                                         ("0,0,0\n" * 8 + "0," + "1" * 200_000 + ",0\n", "beyond any number"),
                                         ("0,0,0\n" * 20_000, "rows"),
                                         ("0,0\n" * 9, "three numbers")])
def test_point_files_are_bounded_and_exact(tmp_path, text, phrase):
    from vfcert.camera import read_layout_error
    from vfcert.errors import InvalidInputError
    f = tmp_path / "layout.csv"
    f.write_text(text)
    with pytest.raises(InvalidInputError, match=phrase):
        read_layout_error(f)
    f.write_text("# dx,dy,dz\n" + "0.001,0,0\n" * 9)
    assert read_layout_error(f).shape == (9, 3)


def test_a_trajectory_is_bounded_in_rows_and_bytes(tmp_path):
    from vfcert.sim.scenarios import MAX_TRAJECTORY_ROWS, load_trajectory_csv

    from vfcert.errors import InvalidInputError
    f = tmp_path / "t.csv"
    f.write_text("t,x,y,z,rx,ry,rz\n" + "".join(f"{i * 0.01},0,0,1,0,0,0\n" for i in range(MAX_TRAJECTORY_ROWS + 1)))
    with pytest.raises(InvalidInputError, match="rows"):
        load_trajectory_csv(f)
    f.write_text("t,x,y,z,rx,ry,rz\n" + "".join(f"{i * 0.01},0,0,1,0,0,0\n" for i in range(MAX_TRAJECTORY_ROWS)))
    assert len(load_trajectory_csv(f).t) == MAX_TRAJECTORY_ROWS
