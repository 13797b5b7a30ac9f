"""Scale-out: sweeps and Monte-Carlo studies as resumable datasets, in process and on Dask."""

import json
import os
import shutil
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import vfcert
from vfcert.certify.region.sweep import SWEEP_COLUMNS
from vfcert.certify.region.sweep_dataset import run_sweep, sweep_spec
from vfcert.commands import main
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
    import csv
    with open(tmp_path / "g.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        csv_rows = list(reader)
    assert tuple(reader.fieldnames) == SWEEP_COLUMNS and set(rows[0]) == set(SWEEP_COLUMNS)  # one schema
    assert len(csv_rows) == len(rows)
    for r, c in zip(rows, csv_rows):
        assert (r["x"], r["y"], r["z"]) == (float(c["x"]), float(c["y"]), float(c["z"]))
        assert r["gamma_theorem2"] == float(c["gamma_theorem2"])  # the same per-pose function, bit for bit
        assert r["K_c"] == json.loads(c["K_c"]) and r["status"] == c["status"]
    capsys.readouterr()
    assert main(["check", str(tmp_path / "d"), "--row", "7", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verified"] is True
    assert main(["export", str(tmp_path / "d"), "--row", "7", "--out", str(tmp_path / "r7.json")]) == 0
    g = vfcert.GainSet.load(tmp_path / "r7.json")
    assert np.array_equal(g.certificate.K_c, np.array(rows[7]["K_c"]))  # stored 6x6


def test_chunk_size_does_not_change_the_rows(tmp_path):
    run_sweep(str(tmp_path / "a"), SPEC, chunk_size=5, workers=1, progress=False)
    run_sweep(str(tmp_path / "b"), SPEC, chunk_size=12, workers=1, progress=False)
    assert _rows(tmp_path / "a") == _rows(tmp_path / "b")


def test_resume_skips_finished_chunks_and_redoes_a_corrupted_one(tmp_path):
    folder = str(tmp_path / "d")
    run_sweep(folder, SPEC, chunk_size=5, workers=1, progress=False)
    reference = _rows(folder)
    m = json.loads((tmp_path / "d" / "_manifest.json").read_text())
    # a kill: chunk 0's file was finished after the manifest's last write (adopted), chunk 1's
    # file is corrupted (redone), chunk 2 was in flight (no file: redone)
    del m["chunks"]["0"]
    (tmp_path / "d" / m["chunks"]["1"]["file"]).write_bytes(b"garbage")
    (tmp_path / "d" / m["chunks"].pop("2")["file"]).unlink()
    (tmp_path / "d" / "_manifest.json").write_text(json.dumps(m))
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
        run_sweep(str(tmp_path / "f"), SPEC, chunk_size=5, scheduler="tcp://127.0.0.1:9", progress=False,
                  cluster_timeout=2)
    assert not (tmp_path / "f").exists()  # the folder it made for a run that never started is gone
    assert not (tmp_path / "e").exists()


@pytest.mark.parametrize("address", ["garbage", "", "http://host:80", "tcp://127.0.0.1:99999", "tcp://host"])
def test_a_scheduler_that_is_no_address_is_refused_before_anything_is_made(address, tmp_path):
    from vfcert.certify.region.schedule import run_schedule, schedule_spec
    with pytest.raises(InvalidInputError, match="is not a scheduler address: give tcp://HOST:PORT"):
        run_sweep(str(tmp_path / "s"), SPEC, chunk_size=5, scheduler=address, progress=False)
    spec = schedule_spec([-0.1, 0.1, -0.1, 0.1, 0.9, 1.1], 1.0, limits=vfcert.Limits(kc_max=100, ke_max=100))
    with pytest.raises(InvalidInputError, match="is not a scheduler address"):
        run_schedule(str(tmp_path / "sc"), spec, scheduler=address, progress=False)
    assert list(tmp_path.iterdir()) == []


def test_a_schedule_whose_scheduler_never_answers_leaves_no_folder(tmp_path):
    from vfcert.certify.region.schedule import run_schedule, schedule_spec
    spec = schedule_spec([-0.1, 0.1, -0.1, 0.1, 0.9, 1.1], 1.0, limits=vfcert.Limits(kc_max=100, ke_max=100))
    with pytest.raises(InvalidInputError, match="no Dask scheduler answered"):
        run_schedule(str(tmp_path / "sc"), spec, scheduler="tcp://127.0.0.1:9", progress=False, cluster_timeout=2)
    assert list(tmp_path.iterdir()) == []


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
    assert json.loads((tmp_path / "mc" / "_summary.json").read_text())["runs"] == 8
    assert main(["montecarlo", "--gains", str(tmp_path / "g.json"), "--runs", "0", "--out", str(tmp_path / "m0")]) == 2


def _sweep_argv(out, kc_max=24):
    return ["sweep", "--x", "-0.3", "0.3", "4", "--z", "0.6", "1.5", "5", "--ke-max", "2.4", "--workers", "1",
            "--chunk-size", "4", "--quiet", "--kc-max", str(kc_max), "--out", str(out)]


def test_resume_never_adopts_a_foreign_or_damaged_chunk(tmp_path, capsys):
    # the reproducer: a chunk file the manifest does not list yet, taken from another spec, another
    # index, with a flipped bit, or empty: each is set aside and the chunk is done again
    A, B = tmp_path / "A", tmp_path / "B"
    assert main(_sweep_argv(A)) == 0 and main(_sweep_argv(B, kc_max=30)) == 0
    reference = _rows(A)
    damages = {
        "another spec": lambda: shutil.copy(B / "chunk-000003.parquet", A / "chunk-000003.parquet"),
        "another index": lambda: shutil.copy(A / "chunk-000001.parquet", A / "chunk-000003.parquet"),
        "a flipped bit": lambda: _flip(A / "chunk-000003.parquet"),
        "empty": lambda: (A / "chunk-000003.parquet").write_bytes(b""),
    }
    for what, damage in damages.items():
        m = json.loads((A / "_manifest.json").read_text())
        del m["chunks"]["3"]
        (A / "_manifest.json").write_text(json.dumps(m))
        damage()
        assert main(_sweep_argv(A)) == 0, what
        assert _rows(A) == reference, what
        assert main(["check", str(A), "--row", "13"]) == 0, what
    capsys.readouterr()


def _flip(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x10
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("edit", [
    lambda m: m["chunks"].__setitem__("40", dict(m["chunks"]["0"])),        # a key out of range
    lambda m: m.__setitem__("chunks", []),
    lambda m: m["chunks"]["0"].__setitem__("rows", "many"),
    # (an edited n_items or n_chunks is repaired from the spec instead: tests/test_dataset_repair.py)
    lambda m: m.pop("spec"),
    lambda m: m["chunks"]["0"].__setitem__("file", "../../etc/passwd"),
])
def test_malformed_manifests_are_refused_in_one_line(tmp_path, capsys, edit):
    A = tmp_path / "A"
    assert main(_sweep_argv(A)) == 0
    m = json.loads((A / "_manifest.json").read_text())
    edit(m)
    (A / "_manifest.json").write_text(json.dumps(m))
    capsys.readouterr()
    assert main(_sweep_argv(A)) == 2
    assert main(["check", str(A), "--row", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "Traceback" not in err


def test_one_writer_at_a_time(tmp_path, capsys):
    import fcntl
    A = tmp_path / "A"
    A.mkdir()
    fd = os.open(A / ".vfcert.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.write(fd, b"12345")
    try:
        assert main(_sweep_argv(A)) == 2
        assert "another vfcert run is writing this dataset (pid 12345)" in capsys.readouterr().err
        assert os.listdir(A) == [".vfcert.lock"]  # nothing written
    finally:
        os.close(fd)
    assert main(_sweep_argv(A)) == 0


def test_concurrent_sweeps_into_one_folder(tmp_path):
    # two processes started at the same moment: at most one succeeds, and the folder is consistent
    A = tmp_path / "A"
    procs = [subprocess.Popen([sys.executable, "-m", "vfcert", *_sweep_argv(A, kc_max=kc)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for kc in (24, 30)]
    codes = [p.wait(timeout=300) for p in procs]
    assert sorted(codes) == [0, 2], codes  # the other is refused: locked, or a different spec
    ds = Dataset.open(A)
    assert ds.complete and len(_rows(A)) == 20
    spec_kc = ds.manifest["spec"]["limits"]["kc_max"]
    assert all(r["K_c"][0][0] <= spec_kc * (1 + 1e-9) for r in _rows(A) if r["K_c"])


def test_pandas_and_pyarrow_read_the_folder_as_it_is(tmp_path):
    pd = pytest.importorskip("pandas")
    import pyarrow.dataset
    A = tmp_path / "A"
    assert main(_sweep_argv(A)) == 0
    df = pd.read_parquet(A)
    assert len(df) == 20 and sorted(df["row"]) == list(range(20))
    assert np.array(df["K_c"].iloc[0].tolist()).shape == (6, 6)
    assert pyarrow.dataset.dataset(A).count_rows() == 20


def test_a_run_with_missing_rows_exits_3_and_says_how_to_resume(tmp_path, capsys, monkeypatch):
    import vfcert.certify.region.sweep_dataset as sd
    real = sd.sweep_chunk

    def flaky(chunk):
        if chunk["index"] == 2:
            from vfcert.errors import SolverError
            raise SolverError("the chunk failed for good")
        return real(chunk)
    monkeypatch.setattr(sd, "sweep_chunk", flaky)
    A = tmp_path / "A"
    assert main(_sweep_argv(A)) == 3
    assert "run the same command again to resume" in capsys.readouterr().err
    monkeypatch.setattr(sd, "sweep_chunk", real)
    assert main(_sweep_argv(A)) == 0 and Dataset.open(A).complete
