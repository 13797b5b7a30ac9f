"""Gain-set files (round trip, tamper detection) and every CLI error path."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from vfcert.certify import Limits, design
from vfcert.errors import GainFileError
from vfcert.certify.files.gainset import gainset_content, load_gainset, save_gainset, canonical_sha256
from vfcert.commands import main
from conftest import PAPER_PD


@pytest.fixture(scope="module")
def designed():
    return design(PAPER_PD, "block", Limits(kc_max=72, ke_max=24, rate_max=80), certificate="tight")


@pytest.mark.parametrize("ext", ["json", "npz"])
def test_round_trip(tmp_path, designed, ext):
    content = gainset_content(designed.certificate, "block", designed.limits, designed.solver)
    path = save_gainset(tmp_path / f"g.{ext}", content)
    back, cert = load_gainset(path)
    assert back["sha256"] == content["sha256"]
    np.testing.assert_array_equal(np.array(back["K_c"]), designed.certificate.K_c)
    assert cert.gamma_theorem2 == designed.certificate.gamma_theorem2
    assert back["bounds"]["tight"]["gamma"] == designed.certificate.gamma_tight


def test_csv_export(tmp_path, designed):
    content = gainset_content(designed.certificate, "block", designed.limits)
    save_gainset(tmp_path / "g.csv", content)
    rows = (tmp_path / "g.csv").read_text().splitlines()
    assert rows[0].startswith("quantity,row")
    kc = np.array([[float(v) for v in r.split(",")[2:]] for r in rows[1:7]])
    np.testing.assert_array_equal(kc, designed.certificate.K_c)


def _tamper(tmp_path, designed, edit, rehash):
    content = gainset_content(designed.certificate, "block", designed.limits)
    edit(content)
    if rehash:
        content["sha256"] = canonical_sha256(content)
    p = tmp_path / "t.json"
    p.write_text(json.dumps(content))
    return p


@pytest.mark.parametrize("edit,rehash,msg", [
    (lambda c: c["K_c"][0].__setitem__(0, c["K_c"][0][0] * 1.01), False, "SHA-256"),
    (lambda c: c["bounds"]["theorem2"].__setitem__("gamma", c["bounds"]["theorem2"]["gamma"] * 0.99), True,
     "bounds.theorem2: gamma = .* does not verify"),
    (lambda c: c["bounds"]["tight"].__setitem__("gamma", c["bounds"]["tight"]["gamma"] * 0.99), True,
     "bounds.tight: gamma = .* does not verify"),
    (lambda c: c["bounds"]["theorem2"].__setitem__("gamma", c["bounds"]["theorem2"]["gamma"] * 1.01), True,
     "margin .* disagrees"),
    (lambda c: c["bounds"]["linear"].__setitem__("gamma", c["bounds"]["linear"]["gamma"] * 0.99), True,
     "bounds.linear: gamma = .* does not verify"),
    (lambda c: c["bounds"]["tight"].__setitem__("margin", 1.0), True, "margin"),
    (lambda c: c["bounds"].__setitem__("mystery", c["bounds"]["tight"]), True, "unknown certificate kind"),
    (lambda c: c["bounds"].pop("linear"), True, "linear"),
    (lambda c: c.__setitem__("structure", "scalar"), True, "structure"),
    (lambda c: c["limits"].__setitem__("rate_max", 10.0), True, "limits"),
    (lambda c: c.__setitem__("schema", "other/1"), True, "schema"),
])
def test_tamper_detected(tmp_path, designed, edit, rehash, msg):
    with pytest.raises(GainFileError, match=msg):
        load_gainset(_tamper(tmp_path, designed, edit, rehash))


def test_check_command(tmp_path, designed, capsys):
    p = save_gainset(tmp_path / "g.json", gainset_content(designed.certificate, "block", designed.limits))
    assert main(["check", str(p), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["verified"] is True and out["gamma_theorem2"] == designed.certificate.gamma_theorem2
    bad = _tamper(tmp_path, designed, lambda c: c["bounds"]["linear"].__setitem__("gamma", 0.01), False)
    assert main(["check", str(bad)]) == 2
    assert "SHA-256" in capsys.readouterr().err


def test_gamma_command_json_keys(capsys):
    assert main(["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("gamma_theorem2", "gamma_tight", "gamma_linear", "verified"):
        assert key in out
    assert out["gamma_theorem2"] == pytest.approx(0.6020290852, rel=1e-9)


def test_design_command_writes_verified_file(tmp_path, capsys):
    out = tmp_path / "d.json"
    assert main(["design", "--pd", "0", "0", "1", "--structure", "diagonal", "--kc-max", "72",
                 "--ke-max", "24", "--rate-max", "90", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    content, cert = load_gainset(out)
    assert cert.gamma_theorem2 == summary["gamma_theorem2"] and summary["rate"] <= 90 * (1 + 1e-6)


def test_sweep_command(tmp_path, capsys):
    out = tmp_path / "s.csv"
    assert main(["sweep", "--x", "-0.2", "0.2", "2", "--z", "0.5", "1.5", "2", "--kc-max", "24",
                 "--ke-max", "2.4", "--out", str(out), "--quiet", "--json"]) == 0
    import csv
    rows = list(csv.DictReader(open(out, newline="")))
    assert len(rows) == 4 and all(r["status"] == "certified" for r in rows)
    from vfcert.certify import gamma_theorem2
    x, y, z = (float(rows[0][c]) for c in "xyz")
    assert float(rows[0]["gamma_theorem2"]) == pytest.approx(gamma_theorem2(24 * np.eye(6), 2.4 * np.eye(6), [x, y, z]),
                                                          rel=1e-6)
    assert np.array(json.loads(rows[0]["K_c"])).shape == (6, 6)


@pytest.mark.parametrize("argv,msg", [
    (["gamma", "--pd", "0", "0", "nan", "--kc", "24", "--ke", "2.4"], "finite"),
    (["gamma", "--pd", "0", "0", "--kc", "24", "--ke", "2.4"], "expected 3"),
    (["gamma", "--pd", "0", "0", "1", "--kc", "-24", "--ke", "2.4"], "positive definite"),
    (["gamma", "--pd", "0", "0", "1", "--kc", "24,24,24,-1,24,24", "--ke", "2.4"], "positive definite"),
    (["gamma", "--pd", "0", "0", "1", "--kc", "1,2", "--ke", "2.4"], "six"),
    (["gamma", "--pd", "0", "0", "0", "--kc", "24", "--ke", "2.4"], "z > 0"),
    (["gamma", "--gains", "/nonexistent/g.json"], "no such file"),
    (["design", "--pd", "0", "0", "1", "--structure", "banded", "--kc-max", "1", "--ke-max", "1", "--out", "x.json"], "invalid choice"),
    (["design", "--pd", "0", "0", "1", "--kc-max", "0.3", "--ke-max", "10", "--out", "OUT"], "kc_max"),
    (["check", "UNREADABLE"], "unreadable"),
])
def test_cli_errors_one_line_exit_2(tmp_path, argv, msg):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    argv = [str(tmp_path / "o.json") if a == "OUT" else str(bad) if a == "UNREADABLE" else a for a in argv]
    proc = subprocess.run([sys.executable, "-m", "vfcert", *argv], capture_output=True, text=True,
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and msg in err[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "o.json").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.json"]  # no partial or temporary file
