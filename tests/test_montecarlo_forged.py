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


def test_the_report_says_how_many_runs_it_ran_again(study, tmp_path, monkeypatch):
    """report --montecarlo runs one run of every chunk again: the table says "k of n", and a forged run is refused
    when it is the one picked and shown under that label when it is not (check --full is the exact check)."""
    import secrets

    from vfcert.reports.fmt import re_run_note

    from vfcert.commands.report import montecarlo_record
    from vfcert.errors import InvalidInputError
    gains, out = study
    rec = montecarlo_record(str(out))  # chunks of one run: every run is run again
    assert rec["runs_re_run"] == 2 and re_run_note(rec).startswith("all 2: every number below re-measured")
    two = tmp_path / "two"
    assert main(["montecarlo", "--gains", str(gains), "--runs", "2", "--chunk-size", "2", "--workers", "1",
                 "--duration", "0.5", "--out", str(two), "--quiet", "--json"]) == 0
    rec = montecarlo_record(str(two))
    assert rec["runs_re_run"] == 1 and re_run_note(rec).startswith("1 of 2 (one of every chunk")
    assert "check DIR --full" in re_run_note(rec)
    forged = _forge(two, tmp_path / "forged", 123.456)  # run 0 of the one chunk
    monkeypatch.setattr(secrets.SystemRandom, "sample", lambda self, pop, k: list(pop)[:k])  # run 0 picked
    with pytest.raises(InvalidInputError, match="empirical_gain = 123.456 is not what the seeded run gives"):
        montecarlo_record(str(forged))
    monkeypatch.setattr(secrets.SystemRandom, "sample", lambda self, pop, k: list(pop)[-k:])  # run 1 picked
    rec = montecarlo_record(str(forged))
    assert 123.456 in rec["empirical_gain"] and rec["runs_re_run"] == 1  # shown, labelled 1 of 2 re-run
    assert main(["check", str(forged), "--full"]) == 2  # the exact check


def test_a_record_without_the_count_says_none_was_run_again():
    from vfcert.reports.fmt import re_run_note
    assert re_run_note({"summary": {"runs": 5}}).startswith("none of 5")
    assert re_run_note({"summary": {"runs": 5}, "runs_re_run": 5}).startswith("all 5")
    assert re_run_note({"summary": {"runs": 5}, "runs_re_run": 4}).startswith("4 of 5")
