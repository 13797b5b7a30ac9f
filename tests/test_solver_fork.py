"""Clarabel's factorisation survives fork: the report's workers are forked after solves in the parent.

With threads unbounded, Clarabel's faer factorisation starts a thread pool that a forked child inherits
without its threads, and the child's next solve waited forever (the report hung). vfcert's settings keep
it on one thread, which starts no pool: this solves in the parent, then in forked children, each within
a deadline, and counts the parent's threads before and after.
"""

import multiprocessing

import numpy as np
import pytest

from vfcert.certify.solver import LARGE_LMI_SETTINGS, solve_clarabel


def _lyapunov_problem(n=36, seed=0):
    import cvxpy as cp
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A = A - (np.abs(np.linalg.eigvals(A)).max() + 1.0) * np.eye(n)
    P = cp.Variable((n, n), symmetric=True)
    return cp.Problem(cp.Minimize(cp.trace(P)), [P >> np.eye(n), A.T @ P + P @ A << -np.eye(n)])


def _threads():
    with open("/proc/self/status") as f:
        return int(next(line for line in f if line.startswith("Threads")).split()[1])


def _child(queue):
    queue.put(solve_clarabel(_lyapunov_problem(seed=1), "child", settings=LARGE_LMI_SETTINGS)["status"])


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="fork only")
def test_a_solve_then_forked_children_that_solve_all_finish():
    import os
    if not os.path.exists("/proc/self/status"):
        pytest.skip("thread count from /proc")
    before = _threads()
    assert solve_clarabel(_lyapunov_problem(), "parent", settings=LARGE_LMI_SETTINGS)["status"] == "optimal"
    assert _threads() == before, f"a solve with {LARGE_LMI_SETTINGS} started threads"
    ctx = multiprocessing.get_context("fork")
    for _ in range(2):
        queue = ctx.Queue()
        child = ctx.Process(target=_child, args=(queue,))
        child.start()
        child.join(120)
        hung = child.is_alive()
        if hung:
            child.kill()
        assert not hung, f"a forked child's solve hung with {LARGE_LMI_SETTINGS}"
        assert queue.get(timeout=5) == "optimal"
