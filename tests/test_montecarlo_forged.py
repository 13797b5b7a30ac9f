"""Monte-Carlo rows are re-derivable: a forged chunk with its hashes recomputed is caught where it is read."""

import json
import os

import pytest
from vfcert.certify import certify_gains

import vfcert
from vfcert.commands import main


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    base = tmp_path_factory.mktemp("mc")
    gains = vfcert.GainSet.from_certificate(certify_gains(24, 2.4, [0.0, 0.0, 1.0])).save(base / "g.json")
    out = base / "mc"
    assert main(["montecarlo", "--gains", str(gains), "--runs", "2", "--chunk-size", "1", "--workers", "1",
                 "--duration", "0.5", "--out", str(out), "--quiet", "--json"]) == 0
    return gains, out


def _forge(src, dst, value):
    """Copy the study with chunk 0's empirical_gain set to ``value``, the chunk's and manifest's hashes recomputed."""
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    from vfcert.dataset import values_hash
    from vfcert.io import file_sha256
    shutil.copytree(src, dst)
    m = json.loads((dst / "_manifest.json").read_text())
    rec = m["chunks"]["0"]
    path = dst / rec["file"]
    rows = pq.read_table(path).to_pylist()
    rows[0]["empirical_gain"] = value
    pq.write_table(pa.Table.from_pylist(rows), path)
    rec["sha256"] = file_sha256(path)
    if "values_sha256" in rec:
        rec["values_sha256"] = values_hash(rows)
    (dst / "_manifest.json").write_text(json.dumps(m, sort_keys=True) + "\n")
    return dst


def test_the_honest_study_reads_and_checks_in_full(study, capsys):
    _, out = study
    df = vfcert.read_dataset(out)
    assert len(df) == 2
    assert main(["check", str(out), "--full", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rows"] == 2


def test_a_forged_empirical_gain_is_refused_by_read_dataset_check_full_resume_and_report(study, tmp_path, capsys):
    gains, out = study
    forged = _forge(out, tmp_path / "forged", 123.456)
    with pytest.raises(ValueError, match="empirical_gain = 123.456 is not what the seeded run gives"):
        vfcert.read_dataset(forged)
    assert main(["check", str(forged), "--full"]) == 2
    assert "empirical_gain" in capsys.readouterr().err
    # resume: the forged chunk is not kept; it is run again and the study is the honest one
    assert main(["montecarlo", "--gains", str(gains), "--runs", "2", "--chunk-size", "1", "--workers", "1",
                 "--duration", "0.5", "--out", str(forged), "--quiet", "--json"]) == 0
    capsys.readouterr()
    assert 123.456 not in list(vfcert.read_dataset(forged)["empirical_gain"])
    forged2 = _forge(out, tmp_path / "forged2", 123.456)
    assert main(["report", "--gains", str(gains), "--montecarlo", str(forged2), "--format", "html", "--out",
                 str(tmp_path / "rep"), "--quiet"]) == 2
    assert "empirical_gain" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "rep" / "report.html")
