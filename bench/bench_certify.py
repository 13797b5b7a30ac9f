"""Benchmarks of the certify package (issue 2, section 5).

Run: ``python bench/bench_certify.py [--poses N]``.  Every ratio is measured in
this run against the straightforward way of doing the same thing.
"""

import argparse
import time
import warnings

import numpy as np


def _plain_sdp_gamma(Kc, Ke, p_d):
    """Straightforward: build and solve a cvxpy SDP for gamma on every call."""
    import cvxpy as cp
    from vfcert.certify.model import K
    s = cp.Variable()
    D = cp.hstack([np.zeros(6), 0.5 * s * np.ones(6)])
    Km = K(Kc, Ke, p_d) - 0.5 * np.diag(np.r_[np.ones(6), np.zeros(6)])
    prob = cp.Problem(cp.Maximize(s), [Km - cp.diag(D) >> 0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob.solve(solver=cp.CLARABEL)
    return 1 / np.sqrt(s.value - 1)


def _rebuilt_design(p_d, limits):
    """Straightforward: build the Theorem 2 design problem from scratch for each pose."""
    import cvxpy as cp
    from vfcert.certify.lmi import theorem2_lmi
    from vfcert.certify.model import B
    v, cons = theorem2_lmi(B(p_d), "scalar", limits)
    prob = cp.Problem(cp.Maximize(v["s"]), cons)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob.solve(solver=cp.CLARABEL)
    return prob


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=1000)
    ap.add_argument("--calls", type=int, default=50)
    args = ap.parse_args()
    from vfcert.certify import gamma_theorem2
    from vfcert.certify import Limits
    from vfcert.certify.design.theorem2 import compiled_theorem2_problem, solve_theorem2
    from vfcert.certify.model import B

    Kc, Ke, pd = 24 * np.eye(6), 2.4 * np.eye(6), np.array([0, 0, 1.0])
    _plain_sdp_gamma(Kc, Ke, pd)
    t = time.perf_counter()
    for _ in range(args.calls):
        g_sdp = _plain_sdp_gamma(Kc, Ke, pd)
    t_sdp = (time.perf_counter() - t) / args.calls
    n_cf = 2000
    t = time.perf_counter()
    for _ in range(n_cf):
        g_cf = gamma_theorem2(Kc, Ke, pd)
    t_cf = (time.perf_counter() - t) / n_cf
    print(f"gamma for a fixed gain set: closed form {t_cf * 1e6:.1f} us, per-call SDP "
          f"{t_sdp * 1e3:.2f} ms, ratio {t_sdp / t_cf:.0f}x (target >= 100x); "
          f"|difference| = {abs(g_sdp - g_cf):.1e}")

    rng = np.random.default_rng(0)
    poses = rng.uniform([-0.5, -0.5, 0.4], [0.5, 0.5, 2.0], size=(args.poses, 3))
    limits = Limits(kc_max=24, ke_max=2.4)
    prob, Bp, _, _ = compiled_theorem2_problem("scalar", limits, "gamma")
    solve_theorem2(poses[0], "scalar", limits)  # compile once, outside the timing
    n_rebuild = max(20, args.poses // 10)
    t = time.perf_counter()
    for p in poses[:n_rebuild]:
        _rebuilt_design(p, limits)
    t_rebuild = (time.perf_counter() - t) / n_rebuild
    # cvxpy's own DPP re-solve: set the parameter, call solve
    t = time.perf_counter()
    for p in poses[:n_rebuild]:
        Bp.value = B(p)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver="CLARABEL")
    t_cvxpy_dpp = (time.perf_counter() - t) / n_rebuild
    solver_time = 0.0
    t = time.perf_counter()
    for p in poses:
        _, _, _, info = solve_theorem2(p, "scalar", limits)
        solver_time += info["solve_time"]
    t_dpp = (time.perf_counter() - t) / args.poses
    t_clarabel = solver_time / args.poses
    print(f"design over {args.poses} poses: DPP data fed to Clarabel {t_dpp * 1e3:.2f} ms/pose; cvxpy DPP "
          f"re-solve {t_cvxpy_dpp * 1e3:.2f} ms/pose; rebuilt per pose {t_rebuild * 1e3:.2f} ms/pose "
          f"({n_rebuild} poses each); ratio rebuild/DPP {t_rebuild / t_dpp:.1f}x (target >= 4x)")
    print(f"per-pose time against Clarabel's own solve time: {t_dpp * 1e3:.2f} ms vs "
          f"{t_clarabel * 1e3:.2f} ms, ratio {t_dpp / t_clarabel:.2f}x (target <= 1.5x)")


if __name__ == "__main__":
    main()
