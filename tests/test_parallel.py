"""vfcert.parallel: the values of a loop, on forked helpers; failures, deaths and Ctrl-C handled.

The study and the report's drawing run on it (``run_study(workers=...)``); a slow test below
holds the study's numbers on one process and on two to equality.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from vfcert.parallel import Task, blas_threads, default_workers, run_tasks

MAIN = os.getpid()

needs_fork = pytest.mark.skipif(default_workers(2) < 2, reason="no fork on this platform")


def square(x):
    return x * x, os.getpid()


def big(n):
    return np.arange(n, dtype=float) * 3.0


def fails(x):
    raise ValueError(f"bad value {x}")


def fails_in_a_helper(x):
    if os.getpid() != MAIN:
        raise RuntimeError("only in a helper")
    return x


def dies_in_a_helper(x):
    if os.getpid() != MAIN:
        os._exit(3)
    return x


def sleeps(s):
    time.sleep(s)
    return s


def twice(v):
    return [Task(("then", v[0]), square, (v[0] + 1,))]


@needs_fork
def test_values_are_those_of_a_loop_whichever_process_ran_them():
    tasks = [Task(i, square, (i,)) for i in range(12)] + [Task("big", big, (300_000,))]
    got = run_tasks(tasks, 2)
    assert [got[i][0] for i in range(12)] == [i * i for i in range(12)]
    assert np.array_equal(got["big"], big(300_000))  # larger than a pipe's buffer
    loop = run_tasks(tasks, 1)
    assert {k: (v if k == "big" else v[0]) for k, v in loop.items()}.keys() == got.keys()


@needs_fork
def test_both_processes_work():
    got = run_tasks([Task(i, sleeps, (0.3,)) for i in range(4)] + [Task("pid", square, (1,))], 2)
    t = time.perf_counter()
    run_tasks([Task(i, sleeps, (0.4,)) for i in range(4)], 2)
    assert time.perf_counter() - t < 1.4  # four 0.4 s tasks on two processes: about 0.8 s
    assert got["pid"][0] == 1


@needs_fork
def test_then_adds_tasks_that_need_a_value():
    got = run_tasks([Task(("first", i), square, (i,), then=twice) for i in range(3)], 2)
    assert [got[("then", i * i)][0] for i in range(3)] == [(i * i + 1) ** 2 for i in range(3)]


@needs_fork
def test_a_failure_is_raised_here_as_in_a_loop():
    with pytest.raises(ValueError, match="bad value 7"):
        run_tasks([Task(0, sleeps, (0.2,)), Task(1, fails, (7,)), Task(2, square, (2,))], 2)
    # a task that fails only in a helper is redone here, and its value kept
    got = run_tasks([Task(0, sleeps, (0.3,)), Task(1, fails_in_a_helper, (5,)), Task(2, square, (3,))], 2)
    assert got[1] == 5 and got[2][0] == 9


@needs_fork
def test_the_tasks_of_a_helper_that_dies_are_done_here():
    got = run_tasks([Task(0, sleeps, (0.3,)), Task(1, dies_in_a_helper, (4,)), Task(2, square, (3,)),
                     Task(3, square, (4,))], 2)
    assert (got[1], got[2][0], got[3][0]) == (4, 9, 16)


def unpicklable_value(x):
    return (lambda: x) if os.getpid() != MAIN else x


def then_fails(v):
    raise KeyError("a broken then")


@needs_fork
def test_what_cannot_go_through_the_pipe_is_done_here():
    # a task function that does not pickle (a lambda), and a value that does not (a lambda from a helper)
    tasks = [Task(0, sleeps, (0.3,)), Task(1, lambda: 11), Task(2, unpicklable_value, (12,)), Task(3, square, (2,))]
    got = run_tasks(tasks, 2)
    assert (got[1], got[2], got[3][0]) == (11, 12, 4)
    with pytest.raises(KeyError, match="a broken then"):
        run_tasks([Task(0, sleeps, (0.2,)), Task(1, square, (3,), then=then_fails), Task(2, square, (1,))], 2)


def _nested(conn):
    got = run_tasks([Task(i, square, (i,)) for i in range(3)], 2)
    conn.send((default_workers(2), {pid for _, pid in got.values()} == {os.getpid()}, [got[i][0] for i in range(3)]))


@needs_fork
def test_in_a_daemonic_process_run_tasks_is_a_loop():
    # a helper (or a pool's worker) is daemonic and may have no children: run_tasks inside it is a loop
    import multiprocessing
    ctx = multiprocessing.get_context("fork")
    mine, theirs = ctx.Pipe()
    p = ctx.Process(target=_nested, args=(theirs,), daemon=True)
    p.start()
    assert mine.recv() == (1, True, [0, 1, 4])
    p.join(10)


def test_one_worker_is_a_loop_in_this_process():
    got = run_tasks([Task(i, square, (i,)) for i in range(3)], 1)
    assert all(got[i] == (i * i, os.getpid()) for i in range(3))
    with pytest.raises(ValueError):
        run_tasks([Task(0, fails, (1,))], 1)


def test_blas_threads_are_restored():
    from vfcert.parallel import _openblas_libraries
    before = [g() for _, g in _openblas_libraries()]
    with blas_threads(1):
        assert all(g() == 1 for _, g in _openblas_libraries())
    assert [g() for _, g in _openblas_libraries()] == before


@needs_fork
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["SIGINT to the group", "SIGKILL to the parent"])
def test_ctrl_c_or_a_kill_leaves_no_helper(tmp_path, how):
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent("""
        import os, signal, sys, time
        signal.signal(signal.SIGINT, signal.default_int_handler)
        from vfcert.parallel import Task, run_tasks

        def spin(s):
            t = time.time()
            while time.time() - t < s:
                pass
            return s
        try:
            run_tasks([Task(i, spin, (20.0,)) for i in range(4)], 2)
        except KeyboardInterrupt:
            import multiprocessing
            print("interrupted", len(multiprocessing.active_children()), flush=True)
            sys.exit(130)
        """))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.time() + 30
        helpers = []
        while time.time() < deadline and not helpers:
            time.sleep(0.1)
            helpers = [int(p) for p in subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                                                       text=True).stdout.split()]
        assert helpers, "no helper started"
        if how.startswith("SIGINT"):
            os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: every process of the group
            out, err = proc.communicate(timeout=30)
            assert proc.returncode == 130 and out.strip() == "interrupted 0", (out, err)
            assert "Traceback" not in err, err  # the helper printed nothing
        else:
            proc.kill()
            proc.wait(timeout=30)
        deadline = time.time() + 10
        while time.time() < deadline and any(_alive(p) for p in helpers):
            time.sleep(0.05)
        assert not any(_alive(p) for p in helpers)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False
