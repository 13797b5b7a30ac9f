"""Faults outside the process: a scheduler that dies, a cluster without workers, Ctrl-C, signals.

Each runs ``vfcert`` as a separate process, as a user's shell would.
"""

import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from vfcert.dataset import Dataset

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")



def _sigint_default():
    """In the child: Ctrl-C's default action, even when the test runs where SIGINT is ignored (a background job)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)

def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _scheduler(tmp_path):
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                             "--port", str(port), "--no-dashboard"], stdout=open(tmp_path / "s.log", "w"),
                            stderr=subprocess.STDOUT)
    deadline = time.time() + 30
    while time.time() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return proc, f"tcp://127.0.0.1:{port}"
        time.sleep(0.2)
    proc.kill()
    pytest.fail("the scheduler did not come up")


def _worker(address, tmp_path, *extra):
    return subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                             "--no-dashboard", *extra], stdout=open(tmp_path / "w.log", "w"), stderr=subprocess.STDOUT)


def _sweep(out, *extra):
    return [sys.executable, "-m", "vfcert", "sweep", "--x", "-0.4", "0.4", "20", "--y", "-0.2", "0.2", "10",
            "--z", "0.6", "1.6", "10", "--kc-max", "24", "--ke-max", "2.4", "--chunk-size", "50", "--quiet",
            "--out", str(out), *extra]


@pytest.mark.slow
def test_a_scheduler_killed_mid_sweep_ends_in_one_line_and_the_dataset_resumes(tmp_path):
    sched, address = _scheduler(tmp_path)
    worker = _worker(address, tmp_path)
    try:
        run = subprocess.Popen(_sweep(tmp_path / "d", "--scheduler", address, "--cluster-timeout", "5"),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 60
        while time.time() < deadline and not (tmp_path / "d" / "chunk-000001.parquet").exists():
            time.sleep(0.2)
        sched.kill()
        t0 = time.time()
        out, err = run.communicate(timeout=60)
        assert time.time() - t0 < 60
        lines = err.strip().splitlines()
        assert run.returncode == 3, err
        assert len(lines) == 1 and "scheduler does not answer" in lines[0] and "resume" in lines[0], err
    finally:
        for p in (sched, worker):
            p.kill()
    done = Dataset.open(tmp_path / "d").done_chunks()
    assert 0 < len(done) < 40
    assert subprocess.run(_sweep(tmp_path / "d", "--workers", "1"), capture_output=True).returncode == 0
    ds = Dataset.open(tmp_path / "d")
    assert ds.complete and ds.n_rows == 2000


@pytest.mark.slow
def test_a_scheduler_without_workers_ends_in_one_line(tmp_path):
    sched, address = _scheduler(tmp_path)
    try:
        t0 = time.time()
        proc = subprocess.run(_sweep(tmp_path / "d", "--scheduler", address, "--cluster-timeout", "3"),
                              capture_output=True, text=True, timeout=60)
        assert time.time() - t0 < 30
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 3 and len(lines) == 1 and "no workers" in lines[0], proc.stderr
    finally:
        sched.kill()


_PROBE = """
import signal
from multiprocessing import forkserver, resource_tracker
from vfcert.execute import _processes_ignoring_interrupts
_processes_ignoring_interrupts(["vfcert._worker_signals"])
def blocked(pid):
    line = [l for l in open(f"/proc/{pid}/status") if l.startswith("SigBlk")][0]
    return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))
print(blocked(forkserver._forkserver._forkserver_pid), blocked(resource_tracker._resource_tracker._pid),
      signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, set()))
"""


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads signal masks from /proc")
def test_the_fork_server_starts_with_ctrl_c_blocked():
    # the resource tracker's own start unblocks SIGINT once it is spawned: the fork server, started
    # after it, must still get a blocked mask (else a Ctrl-C in its first second prints a traceback)
    proc = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["True", "True", "False"], proc.stdout


@pytest.mark.slow
def test_ctrl_c_of_a_two_worker_sweep_is_one_line(tmp_path):
    proc = subprocess.Popen(_sweep(tmp_path / "d", "--workers", "2"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_sigint_default)
    deadline = time.time() + 90
    while time.time() < deadline and not (tmp_path / "d" / "chunk-000000.parquet").exists():
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the whole process group
    out, err = proc.communicate(timeout=90)
    lines = [line for line in err.strip().splitlines() if line]
    assert proc.returncode == 130, err
    assert len(lines) == 1 and "interrupted" in lines[0] and "resume" in lines[0], err


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.8, 1.6, 2.4, 3.2])
def test_ctrl_c_while_the_local_cluster_starts_is_honoured(tmp_path, delay):
    # the local cluster takes seconds to start; Ctrl-C at any moment of it ends the run in one line, exit 130,
    # and leaves no process of the group behind (workers, fork server, resource tracker)
    proc = subprocess.Popen(_sweep(tmp_path / "d", "--workers", "2"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_sigint_default)
    time.sleep(delay)
    os.killpg(proc.pid, signal.SIGINT)
    t0 = time.time()
    out, err = proc.communicate(timeout=60)
    assert time.time() - t0 < 10
    lines = [line for line in err.strip().splitlines() if line and "dashboard" not in line]
    assert proc.returncode == 130, err
    assert len(lines) == 1 and "interrupted" in lines[0], err
    deadline = time.time() + 5
    while time.time() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.2)
    else:
        pytest.fail("processes of the run's group are still alive 5 s after it ended")


@pytest.mark.parametrize("command", [
    ["simulate", "--kc", "24", "--ke", "2.4", "--duration", "4000", "--quiet"],
    ["report", "--out", "REPORT", "--quiet"],
])
@pytest.mark.slow
def test_ctrl_c_of_simulate_and_report_is_one_line(tmp_path, command):
    command = [str(tmp_path / "r") if c == "REPORT" else c for c in command]
    proc = subprocess.Popen([sys.executable, "-m", "vfcert", *command], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_sigint_default)
    time.sleep(6)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    lines = [line for line in err.strip().splitlines() if line]
    assert proc.returncode == 130, err
    assert len(lines) == 1 and lines[0].startswith(f"vfcert {command[0]}: interrupted"), err
    assert not (tmp_path / "r").exists() or not any(n.startswith(".vfcert") for n in os.listdir(tmp_path))


@pytest.mark.slow
@pytest.mark.parametrize("stop", ["worker", "scheduler"])
def test_a_stopped_worker_or_scheduler_ends_within_the_timeout(tmp_path, stop):
    # SIGSTOP: the process is there, its socket open, and it never answers again
    sched, address = _scheduler(tmp_path)
    worker = _worker(address, tmp_path, "--no-nanny")  # the worker itself is the process stopped
    try:
        run = subprocess.Popen(_sweep(tmp_path / "d", "--scheduler", address, "--cluster-timeout", "8"),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 60
        while time.time() < deadline and not (tmp_path / "d" / "chunk-000001.parquet").exists():
            time.sleep(0.2)
        (worker if stop == "worker" else sched).send_signal(signal.SIGSTOP)
        t0 = time.time()
        out, err = run.communicate(timeout=120)
        assert time.time() - t0 < 8 + 10, err  # the timeout, plus 10 s (it stops the timeout after the trouble began)
        lines = err.strip().splitlines()
        assert run.returncode == 3 and len(lines) == 1, err
        # the message names the peer that stopped, whichever path (watchdog or a result fetch) saw it first
        assert ("heartbeat" in lines[0] or "no workers" in lines[0] or "worker holding it" in lines[0]) \
            if stop == "worker" else "scheduler does not answer" in lines[0], err
    finally:
        for p in (sched, worker):
            p.send_signal(signal.SIGCONT)
            p.kill()


@pytest.mark.parametrize("stopped", ["worker", "scheduler"])
def test_a_finished_chunk_whose_result_never_arrives_ends_within_the_timeout(monkeypatch, stopped):
    # a chunk's result lives on its worker: fetching it from a stopped worker waited for ever;
    # the message names the peer that stopped (CI once saw a stopped scheduler blamed on nobody)
    import threading
    import dask.distributed
    from vfcert import execute
    never = threading.Event()

    class Future:
        status = "finished"

        def done(self):
            return True

        def result(self):
            never.wait()

        def release(self):
            pass

    class Client:
        status = "running"

        def submit(self, *args, **kwargs):
            return Future()

        def scheduler_info(self):
            if stopped == "scheduler":
                never.wait()
            return {"workers": {"tcp://w": {"last_seen": time.time()}}}

        def close(self, timeout=None):
            pass
    monkeypatch.setattr(execute, "_client", lambda *a: (Client(), None, 1, "scheduler x"))
    monkeypatch.setattr(dask.distributed, "wait", lambda fs, timeout=None, return_when=None: (set(fs), set()))

    def hung(signum, frame):  # the bug: a failure after 20 s, not a suite that never ends
        raise AssertionError("still waiting for the result 20 s later")
    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(20)
    t0 = time.time()
    try:
        with pytest.raises(execute.ClusterStopped, match="result did not arrive within 1.5 s") as stop:
            execute._on_dask(None, [0], lambda *a, **k: None, None, "x", False, 0, 1.5)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        never.set()
    assert time.time() - t0 < 1.5 + 2 + (2 if stopped == "scheduler" else 0)  # + the 2 s question to the scheduler
    assert str(stop.value).startswith("the Dask scheduler does not answer" if stopped == "scheduler"
                                      else "a worker holding it does not answer"), stop.value


@pytest.mark.slow
@pytest.mark.parametrize("peer", ["silent", "http"])
def test_a_scheduler_address_that_is_not_dask_is_one_line(tmp_path, peer):
    import threading
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    port = srv.getsockname()[1]
    conns = []

    def serve():  # accept and say nothing, or answer like a web server
        srv.settimeout(60)
        try:
            while True:
                c, _ = srv.accept()
                conns.append(c)
                if peer == "http":
                    c.recv(4096)
                    c.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 11\r\n\r\nbad request" * 50)
        except OSError:
            pass
    threading.Thread(target=serve, daemon=True).start()
    try:
        t0 = time.time()
        proc = subprocess.run(_sweep(tmp_path / "d", "--scheduler", f"tcp://127.0.0.1:{port}", "--cluster-timeout",
                                     "5"), capture_output=True, text=True, timeout=120)
        assert time.time() - t0 < 5 + 20
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode in (2, 3) and len(lines) == 1 and "internal error" not in lines[0], proc.stderr
    finally:
        srv.close()
        for c in conns:
            c.close()
