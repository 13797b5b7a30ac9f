"""Scale-out: sweeps and Monte-Carlo studies as resumable datasets, in process and on Dask."""

import json
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import vfcert
from vfcert.certify.sweep_dataset import run_sweep, sweep_spec
from vfcert.cli import main
from vfcert.dataset import Dataset
from vfcert.errors import InvalidInputError

pytest.importorskip("pyarrow")

SPEC = sweep_spec((-0.3, 0.3, 3), (0.0, 0.0, 1), (0.5, 2.0, 4), "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))


def _rows(folder):
    return sorted(Dataset.open(folder).all_rows(), key=lambda r: r["row"])


def test_sweep_dataset_rows_are_certified_gain_sets_and_match_the_csv(tmp_path, capsys):
    ds, summary = run_sweep(str(tmp_path / "d"), SPEC, chunk_size=5, workers=1, progress=False)
    rows = _rows(tmp_path / "d")
    assert [r["row"] for r in rows] == list(range(12)) and summary.chunks == 3
    # the same poses and gammas as the in-memory sweep's CSV
    assert main(["sweep", "--x", "-0.3", "0.3", "3", "--z", "0.5", "2", "4", "--kc-max", "24", "--ke-max", "2.4",
                 "--out", str(tmp_path / "g.csv"), "--quiet"]) == 0
    csv = (tmp_path / "g.csv").read_text().splitlines()[1:]
    for r, line in zip(rows, csv):
        x, y, z, g = (float(v) for v in line.split(",")[:4])
        assert (r["x"], r["y"], r["z"]) == (x, y, z) and r["gamma_theorem2"] == pytest.approx(g, rel=1e-9)
    capsys.readouterr()
    assert main(["check", str(tmp_path / "d"), "--row", "7", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verified"] is True
    assert main(["export", str(tmp_path / "d"), "--row", "7", "--out", str(tmp_path / "r7.json")]) == 0
    g = vfcert.GainSet.load(tmp_path / "r7.json")
    assert np.array_equal(g.certificate.K_c.ravel(), np.array(rows[7]["K_c"]))


def test_chunk_size_does_not_change_the_rows(tmp_path):
    run_sweep(str(tmp_path / "a"), SPEC, chunk_size=5, workers=1, progress=False)
    run_sweep(str(tmp_path / "b"), SPEC, chunk_size=12, workers=1, progress=False)
    assert _rows(tmp_path / "a") == _rows(tmp_path / "b")


def test_resume_skips_finished_chunks_and_redoes_a_corrupted_one(tmp_path):
    folder = str(tmp_path / "d")
    run_sweep(folder, SPEC, chunk_size=5, workers=1, progress=False)
    reference = _rows(folder)
    m = json.loads((tmp_path / "d" / "manifest.json").read_text())
    # a kill: chunk 0's file was finished after the manifest's last write (adopted), chunk 1's
    # file is corrupted (redone), chunk 2 was in flight (no file: redone)
    del m["chunks"]["0"]
    (tmp_path / "d" / m["chunks"]["1"]["file"]).write_bytes(b"garbage")
    (tmp_path / "d" / m["chunks"].pop("2")["file"]).unlink()
    (tmp_path / "d" / "manifest.json").write_text(json.dumps(m))
    ds, summary = run_sweep(folder, SPEC, chunk_size=5, workers=1, progress=False)
    assert summary.skipped == 1 and summary.rows == 7  # chunks 1 and 2 redone, chunk 0 kept
    assert _rows(folder) == reference


def test_bad_dataset_inputs_are_refused(tmp_path):
    folder = str(tmp_path / "d")
    run_sweep(folder, SPEC, chunk_size=5, workers=1, progress=False)
    other = sweep_spec((-0.3, 0.3, 3), (0.0, 0.0, 1), (0.5, 2.0, 5), "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
    with pytest.raises(InvalidInputError, match=r"fields that differ: axes\.z"):
        run_sweep(folder, other, chunk_size=5, workers=1, progress=False)
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "notes.txt").write_text("mine")
    with pytest.raises(InvalidInputError, match="not a vfcert dataset"):
        run_sweep(str(tmp_path / "x"), SPEC, chunk_size=5, workers=1, progress=False)
    assert (tmp_path / "x" / "notes.txt").read_text() == "mine"
    for kwargs, msg in (({"workers": 0}, "--workers"), ({"workers": 2, "scheduler": "tcp://127.0.0.1:1"}, "not both")):
        with pytest.raises(InvalidInputError, match=msg):
            run_sweep(str(tmp_path / "e"), SPEC, chunk_size=5, progress=False, **kwargs)
    with pytest.raises(InvalidInputError, match="no Dask scheduler answered"):
        run_sweep(str(tmp_path / "f"), SPEC, chunk_size=5, scheduler="tcp://127.0.0.1:9", progress=False)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """A real `dask scheduler` and two `dask worker` processes on loopback."""
    pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path_factory.mktemp("dask")
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen(dask + ["--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=open(logs / "s.log", "w"), stderr=subprocess.STDOUT)]
    time.sleep(2)
    for i in range(2):
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                       "--nthreads", "1", "--no-dashboard", "--name", f"w{i}"],
                                      stdout=open(logs / f"w{i}.log", "w"), stderr=subprocess.STDOUT))
    from dask.distributed import Client
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            with Client(address, timeout=5) as c:
                if len(c.scheduler_info()["workers"]) == 2:
                    break
        except OSError:
            pass
        time.sleep(1)
    else:
        for p in procs:
            p.kill()
        pytest.fail("the Dask cluster did not come up: " + (logs / "s.log").read_text()[-500:])
    yield address
    for p in procs:
        p.terminate()
    for p in procs:
        p.wait(timeout=30)


@pytest.mark.slow
def test_sweep_and_montecarlo_on_a_real_scheduler_match_in_process(tmp_path, dask_cluster):
    run_sweep(str(tmp_path / "local"), SPEC, chunk_size=4, workers=1, progress=False)
    run_sweep(str(tmp_path / "dask"), SPEC, chunk_size=4, scheduler=dask_cluster, progress=False)
    assert _rows(tmp_path / "local") == _rows(tmp_path / "dask")
    d = vfcert.design([0, 0, 1], "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
    d.save(tmp_path / "g.json")
    for where in (["--workers", "1"], ["--scheduler", dask_cluster]):
        out = str(tmp_path / ("mc-" + where[0][2:]))
        assert main(["montecarlo", "--gains", str(tmp_path / "g.json"), "--runs", "6", "--chunk-size", "4",
                     "--duration", "1", "--out", out, "--quiet", *where]) == 0
    a = sorted(Dataset.open(tmp_path / "mc-workers").all_rows(), key=lambda r: r["run"])
    b = sorted(Dataset.open(tmp_path / "mc-scheduler").all_rows(), key=lambda r: r["run"])
    assert a == b and len(a) == 6


def test_montecarlo_summary_and_the_certificate_in_the_ideal_case(tmp_path, capsys):
    d = vfcert.design([0, 0, 1], "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
    d.save(tmp_path / "g.json")
    assert main(["montecarlo", "--gains", str(tmp_path / "g.json"), "--runs", "8", "--duration", "1",
                 "--focal-error", "0", "--layout-error", "0", "--out", str(tmp_path / "mc"), "--workers", "1",
                 "--quiet", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # without calibration errors or noise the continuous loop is what the certificate covers: (52) holds
    assert out["runs"] == 8 and out["l2_held_theorem2"]["count"] == 8
    lo, hi = out["l2_held_theorem2"]["ci95"]
    assert 0 < lo < 1 == pytest.approx(hi)
    assert json.loads((tmp_path / "mc" / "summary.json").read_text())["runs"] == 8
    assert main(["montecarlo", "--gains", str(tmp_path / "g.json"), "--runs", "0", "--out", str(tmp_path / "m0")]) == 2
