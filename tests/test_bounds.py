"""Every count a user can ask for has a limit checked before the work (and the limit itself is accepted)."""

import pytest
from vfcert.certify import certify_gains
from vfcert.sim.montecarlo import MAX_RUNS, montecarlo_spec

import vfcert
from vfcert.commands import main
from vfcert.dataset import MAX_CHUNK_SIZE
from vfcert.execute import MAX_WORKERS


@pytest.fixture(scope="module")
def gains(tmp_path_factory):
    return vfcert.GainSet.from_certificate(certify_gains(24, 2.4, [0.0, 0.0, 1.0])).save(
        tmp_path_factory.mktemp("g") / "g.json")


@pytest.mark.parametrize("extra,phrase", [(["--runs", str(10 ** 12)], "above the limit of 100,000"),
                                          (["--runs", "10", "--chunk-size", str(MAX_CHUNK_SIZE + 1)], "--chunk-size"),
                                          (["--runs", "10", "--workers", str(MAX_WORKERS + 1)], "--workers")])
def test_montecarlo_counts_past_their_limit_are_refused_before_any_folder(gains, tmp_path, capsys, extra, phrase):
    out = tmp_path / "mc"
    assert main(["montecarlo", "--gains", str(gains), "--out", str(out), "--quiet", *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and phrase in err, err
    assert not out.exists()


def test_the_limit_itself_is_a_valid_spec():
    import json
    content = json.loads(json.dumps({"sha256": "0" * 64, "K_c": [[0.0]], "K_e": [[0.0]], "p_d": [0, 0, 1]}))
    assert montecarlo_spec(content, MAX_RUNS)["runs"] == MAX_RUNS
    with pytest.raises(ValueError, match="limit"):
        montecarlo_spec(content, MAX_RUNS + 1)


@pytest.mark.parametrize("out", ["afile/", "afile/sub"])
def test_a_dataset_folder_that_is_a_file_is_one_line(gains, tmp_path, capsys, out):
    (tmp_path / "afile").write_text("mine")
    assert main(["montecarlo", "--gains", str(gains), "--runs", "2", "--out", str(tmp_path / out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Errno" not in err and "file" in err, err
    assert (tmp_path / "afile").read_text() == "mine"
