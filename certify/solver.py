"""One way to call Clarabel through cvxpy, with the status policy of vfcert.

Only an OPTIMAL status is ever used.  Clarabel's default tolerances come first;
the LMIs here lose strict complementarity at their optimum (eigenvalues of K and
P coalesce), where the duality gap can stall just above 1e-8 (status
OPTIMAL_INACCURATE).  Only then is the same problem re-solved with looser gap and
feasibility tolerances, and the tolerance that gave OPTIMAL is recorded.  It
bounds how far a design is from the best one, never a certificate: every gamma
vfcert reports is re-derived from the gains and checked by eigenvalues.
"""

import time
import warnings

from vfcert.errors import InfeasibleLimitsError, SolverError

__all__ = ["CLARABEL_SETTINGS", "LARGE_LMI_SETTINGS", "SOLVER_TOLERANCES", "solve_clarabel", "status_error", "is_solver_panic"]

SOLVER_TOLERANCES = (1e-8, 1e-7, 1e-6, 1e-5)


def is_solver_panic(exc):
    """Clarabel's Rust panics reach Python as pyo3's PanicException (a BaseException)."""
    return type(exc).__name__ == "PanicException"


CLARABEL_SETTINGS = {"direct_solve_method": "qdldl"}
"""Clarabel's single-threaded factorisation for vfcert's small LMIs (Theorem 2's, the designs', the bounds').
Clarabel's default ("auto", threads unbounded) picks the multi-threaded faer solver for larger KKT systems,
whose thread pool does not survive a fork: a process forked after such a solve (the report's drawing and study
workers) waited for it forever. One thread is vfcert's rule (:mod:`vfcert.threads`)."""


def _large_lmi_factorisation():
    """faer's supernodal factorisation on one thread where this Clarabel has the setting, else qdldl."""
    try:
        import clarabel
        if hasattr(clarabel.DefaultSettings(), "max_threads"):
            return {"direct_solve_method": "faer", "max_threads": 1}
    except Exception:  # noqa: BLE001 - no Clarabel here: cvxpy says so at the first solve
        pass
    return dict(CLARABEL_SETTINGS)


LARGE_LMI_SETTINGS = _large_lmi_factorisation()
"""The factorisation of the real loop's larger LMIs (the camera proof's lifted storage, the proof's
sum-of-squares bounds): faer's supernodal LDL on one thread (``max_threads = 1``, Clarabel 0.10 on), else
qdldl. With one thread faer starts no thread pool, so forked processes solve after it (tested: a solve, then
forked children solving); on the camera proof's 51 x 51 storage LMI it is 4.5x qdldl (1.2 against 5.4 CPU s
a solve, the same level to 3e-9). Kept off the small LMIs: their pinned digits and edge cases were checked
with qdldl, and there it gains little."""


def solve_clarabel(prob, what, tolerances=SOLVER_TOLERANCES, settings=None):
    """Solve ``prob`` with Clarabel; return a solver-info dict (status may be non-optimal).

    ``tolerances`` are tried in turn while the status is OPTIMAL_INACCURATE or Clarabel breaks
    down (default ``SOLVER_TOLERANCES``); a search that treats any failure as "no solution
    here" may pass one, so that a failing problem is solved once instead of four times.
    ``settings`` are Clarabel's factorisation (default :data:`CLARABEL_SETTINGS`; the real loop's larger
    LMIs pass :data:`LARGE_LMI_SETTINGS`).

    Raises
    ------
    SolverError
        When Clarabel itself fails (not for a non-optimal status: see
        :func:`status_error`).
    """
    import cvxpy as cp
    t0 = time.perf_counter()
    solve_time, failure = 0.0, None
    settings = CLARABEL_SETTINGS if settings is None else settings
    for tol in tolerances:
        try:
            with warnings.catch_warnings():  # the status says it; handled below
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, **settings)
        except cp.error.SolverError as exc:  # a numerical breakdown: same policy as inaccurate
            failure = exc
            continue
        except BaseException as exc:  # noqa: B036 - a Rust panic is a BaseException
            if not is_solver_panic(exc):
                raise
            raise SolverError(f"{what}: Clarabel stopped with an internal error ({exc}); "
                              "the problem data are probably outside its numerical range") from None
        failure = None
        solve_time += float(prob.solver_stats.solve_time or 0.0)
        if prob.status != cp.OPTIMAL_INACCURATE:
            break
    if failure is not None:
        raise SolverError(f"{what}: Clarabel failed at every tolerance ({failure})") from None
    return {"name": "CLARABEL", "status": prob.status, "tolerance": tol,
            "solve_time": solve_time, "wall_time": time.perf_counter() - t0,
            "iterations": prob.solver_stats.num_iters}


def status_error(status, what):
    """The exception for a non-optimal status, saying what happened."""
    import cvxpy as cp
    if status in (cp.UNBOUNDED, cp.UNBOUNDED_INACCURATE):
        return SolverError(f"{what}: unbounded, gamma can be made arbitrarily small; "
                           "bound the gains (kc_max, ke_max), the rate or the budget",
                           status=status)
    if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return InfeasibleLimitsError(f"{what}: the limits admit no gain set", status=status)
    return SolverError(f"{what}: solver status {status}, not optimal; nothing certified",
                       status=status)
