"""Simulator: SE(3) helpers, convergence order, Theorem 1, (52) on the paper scenario, worst case."""

import json

import numpy as np
import pytest
from scipy.linalg import expm, logm

from vfcert.certify import certify_gains, K
from vfcert.errors import InvalidInputError
from vfcert.sim import (LoopConfig, PaperScenario, StaticScenario, check_l2, simulate, simulate_batch,
                 worst_case, load_trajectory_csv)
from vfcert.lie import exp, log, hat, right_jacobian, dexp_inv, left_jacobian, se3_exp, se3_log
from conftest import PAPER_PD

I6 = np.eye(6)
ANGLES = [0.0, 1e-9, 1e-5, 0.3, 2.0, np.pi - 1e-7, np.pi]


@pytest.mark.parametrize("theta", ANGLES)
def test_exp_log_against_scipy(theta):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    w = theta * axis
    R = exp(w)
    np.testing.assert_allclose(R, expm(hat(w)), atol=1e-14)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    back = log(R)
    if theta < np.pi:
        np.testing.assert_allclose(back, w, atol=1e-9)
    else:  # at pi, w and -w are the same rotation
        np.testing.assert_allclose(exp(back), R, atol=1e-12)
    if 0 < theta < 3:
        np.testing.assert_allclose(hat(back), logm(R).real, atol=1e-9)


def test_jacobians_by_finite_differences(rng):
    for w in rng.normal(size=(4, 3)):
        xi_dot, h = rng.normal(size=3), 1e-6
        R = exp(w)
        Rdot = (exp(w + h * xi_dot) - exp(w - h * xi_dot)) / (2 * h)
        body = R.T @ Rdot
        np.testing.assert_allclose(np.array([body[2, 1], body[0, 2], body[1, 0]]), right_jacobian(w) @ xi_dot, atol=1e-8)
        np.testing.assert_allclose(dexp_inv(w, left_jacobian(w) @ xi_dot), xi_dot, atol=1e-12)
    xi = rng.normal(size=(3, 6))
    np.testing.assert_allclose(se3_log(*se3_exp(xi)), xi, atol=1e-12)


def test_shape_errors_name_the_shape():
    with pytest.raises(InvalidInputError, match=r"\(\.\.\., 3, 3\)"):
        log(np.eye(4))


@pytest.fixture(scope="module")
def paper_runs():
    Kc = np.stack([24 * I6, 72 * I6])
    Ke = np.stack([2.4 * I6, 24 * I6])
    return simulate_batch(Kc, Ke, PAPER_PD, PaperScenario(), LoopConfig(step=4e-3))


def test_paper_scenario_satisfies_52_for_both_gain_sets(paper_runs):
    for r, (kc, ke) in zip(paper_runs, [(24, 2.4), (72, 24)]):
        assert r.ok
        c = certify_gains(kc * I6, ke * I6, PAPER_PD)
        for kind in ("theorem2", "tight"):
            chk = check_l2(r, c, kind)
            assert chk.holds and chk.min_slack > 0
        # V(0) = phi(R_ee(0)) with R_ee(0) = R_wo(0) (docs/theory.rst *The Section 6 scenario*)
        assert r.summary["V0"] == pytest.approx(0.5 * (3 - np.trace(exp(np.pi / 8 * np.array([0, 1, 1.0])))), rel=1e-12)
        assert r.summary["int_w2"] == pytest.approx(paper_runs[0].summary["int_w2"], rel=1e-12)
    # the higher gains track better (Fig. 7)
    assert paper_runs[1].summary["int_e2"] < paper_runs[0].summary["int_e2"]


def test_rotations_stay_orthogonal_and_runs_converge_at_fourth_order():
    sc = PaperScenario(duration=2.0)
    vals = [simulate(72 * I6, 24 * I6, PAPER_PD, sc, LoopConfig(step=h)).summary["int_e2"] for h in (8e-3, 4e-3, 2e-3)]
    ratio = (vals[0] - vals[1]) / (vals[1] - vals[2])
    assert 10 < ratio < 22  # 2^4 = 16 for a fourth-order method


def test_batch_equals_single_runs(paper_runs):
    single = simulate(72 * I6, 24 * I6, PAPER_PD, PaperScenario(), LoopConfig(step=4e-3))
    assert single.summary["int_e2"] == pytest.approx(paper_runs[1].summary["int_e2"], rel=1e-12)


def test_theorem1_static_target_converges():
    r = simulate(24 * I6, 2.4 * I6, PAPER_PD, StaticScenario(), LoopConfig(step=4e-3))
    assert r.ok and r.summary["int_w2"] == 0
    assert r.summary["final_error"] < 1e-5


@pytest.mark.parametrize("kc,ke,rel", [(24, 2.4, 0.06), (72, 24, 0.015)])
def test_worst_case_approaches_gamma_linear_from_below(kc, ke, rel):
    # the constant twist eps v1 drives e towards K^-1 E0 w (docs/theory.rst *The linear floor*): the running ratio
    # rises towards gamma_linear and stays below the certificate
    Kc, Ke = kc * I6, ke * I6
    c = certify_gains(Kc, Ke, PAPER_PD)
    r = simulate(Kc, Ke, PAPER_PD, worst_case(K(Kc, Ke, PAPER_PD), eps=0.02, duration=8), LoopConfig(step=4e-3))
    I = r.series["integrals"]
    ratio = np.sqrt(I[1:, 0] / I[1:, 1])
    assert ratio[-1] <= c.gamma_tight and ratio[-1] == pytest.approx(c.gamma_linear, rel=rel)
    assert ratio[len(ratio) // 2] < ratio[-1]  # still rising with T


def test_sampled_large_gains_low_frame_rate_reported_unstable():
    r = simulate(100 * I6, 100 * I6, PAPER_PD, PaperScenario(), LoopConfig(step=2e-3, frame_rate=30))
    assert not r.ok and "t =" in r.status
    assert np.all(np.isfinite(r.series["integrals"]))


def test_trajectory_csv_rejects_malformed(tmp_path):
    bad = tmp_path / "t.csv"
    for text, msg in [("t,x,y,z,rx,ry,rz\n0,0,0,1,0,0,0\n", "two"),
                      ("0,0,0,1,0,0,0\n1,0,0,1,0,0\n", "columns"),
                      ("0,0,0,1,0,0,0\n0,0,0,1,0,0,0\n", "increase"),
                      ("0,0,0,1,0,0,0\n1,0,0,x,0,0,0\n", "not a number"),
                      ("0,0,0,1,2,0,0,0\n1,0,0,1,1,0,0,0\n", "unit norm")]:
        bad.write_text(text)
        with pytest.raises(InvalidInputError, match=msg):
            load_trajectory_csv(bad)
    good = tmp_path / "g.csv"
    good.write_text("t,x,y,z,rx,ry,rz\n0,0,0,1,0,0,0\n1,0.05,0,1,0,0,0.1\n2,0,0,1,0,0,0\n")
    r = simulate(24 * I6, 2.4 * I6, PAPER_PD, load_trajectory_csv(good), LoopConfig(step=4e-3))
    assert r.ok and r.summary["int_w2"] == pytest.approx(2 * (0.05 ** 2 + 0.1 ** 2), rel=1e-3)


def test_result_round_trip(tmp_path, paper_runs):
    path = paper_runs[0].save(tmp_path / "run.npz")
    from vfcert.sim import SimResult
    back = SimResult.load(path)
    assert back.summary == paper_runs[0].summary
    np.testing.assert_array_equal(back.series["e_c"], paper_runs[0].series["e_c"])


def test_a_save_cut_short_never_leaves_another_run_s_summary(tmp_path, paper_runs, monkeypatch):
    import vfcert.sim.result as result
    path = tmp_path / "run.npz"
    paper_runs[0].save(path)
    real = result.atomic_write

    def cut(target, data, mode="w"):  # the npz is written, then the process dies before the summary
        if str(target).endswith(".json"):
            raise KeyboardInterrupt
        return real(target, data, mode=mode)
    monkeypatch.setattr(result, "atomic_write", cut)
    with pytest.raises(KeyboardInterrupt):
        paper_runs[1].save(path)
    assert not (tmp_path / "run.json").exists()
    from vfcert.sim import SimResult
    assert SimResult.load(path).summary == paper_runs[1].summary


def test_compiled_kernel_matches_numpy_reference():
    from vfcert.sim.loop import simulate_arrays
    Kc = np.stack([24 * I6, np.diag([30, 40, 50, 20, 25, 35.0])])
    Ke = np.stack([2.4 * I6, np.diag([5, 6, 7, 8, 8, 8.0])])
    args = (Kc, Ke, [0.05, 0.0, 0.9], PaperScenario(duration=1.0), LoopConfig(step=4e-3))
    t1, rec1, int1, stop1 = simulate_arrays(*args, init=None)
    t2, rec2, int2, stop2 = simulate_arrays(*args, init=None, compiled=False)
    np.testing.assert_array_equal(t1, t2)
    assert stop1 == stop2 == [None, None]
    np.testing.assert_allclose(int1, int2, rtol=1e-12, atol=1e-15)
    for name in ("e_c", "e_e", "e_e_meas", "e_r", "u_c", "u_e", "V_wo", "storage", "f"):
        np.testing.assert_allclose(rec1[name], rec2[name], rtol=1e-10, atol=1e-12, err_msg=name)


def _rkmk4_reference(k, t, S0, Sm, S1, state, fixed, rec, integ):
    """The continuous kernel's RKMK4, written with the kernel's readable parts (_evaluate, _exp, _mm, _dexp_inv)."""
    Rc, pc, Rb, pb, q_all = state
    KcB, Ke, pd, Rd, po, lam, pm, lam_m = fixed
    N = Rc.shape[0]
    quiet, empty = np.zeros(2 * po.shape[0]), np.zeros(0)
    for j in range(len(t) - 1):
        for i in range(N):
            Rci, pci, Rbi, pbi, q = Rc[i].copy(), pc[i].copy(), Rb[i].copy(), pb[i].copy(), q_all[i].copy()
            k1 = k._evaluate(S0[0][j, i], S0[1][j, i], S0[2][j, i], Rci, pci, Rbi, pbi, KcB[i], Ke[i], pd[i], Rd[i],
                             po, lam, pm, lam_m, quiet, rec[i, j])
            integ[i, j] = q
            h = t[j + 1] - t[j]
            ks = [k1]
            for s in range(3):
                c = 0.5 if s < 2 else 1.0
                prev = ks[s]
                uc, ub = c * h * prev[1], c * h * prev[3]
                Rcs, Rbs = k._mm(k._exp(uc), Rci), k._mm(k._exp(ub), Rbi)
                pcs, pbs = pci + c * h * prev[0], pbi + c * h * prev[2]
                S = Sm if s < 2 else S1
                ev = k._evaluate(S[0][j, i], S[1][j, i], S[2][j, i], Rcs, pcs, Rbs, pbs, KcB[i], Ke[i], pd[i], Rd[i],
                                 po, lam, pm, lam_m, quiet, empty)
                ks.append((ev[0], k._dexp_inv(uc, ev[1]), ev[2], k._dexp_inv(ub, ev[3]), ev[4]))
            w6 = h / 6.0
            comb = [w6 * (ks[0][m] + 2 * ks[1][m] + 2 * ks[2][m] + ks[3][m]) for m in range(5)]
            Rc[i], Rb[i] = k._mm(k._exp(comb[1]), Rci), k._mm(k._exp(comb[3]), Rbi)
            pc[i], pb[i], q_all[i] = pci + comb[0], pbi + comb[2], q + comb[4]


def test_the_allocation_free_kernel_is_the_readable_one_bit_for_bit():
    """run_rkmk4 evaluates the loop into preallocated arrays: the same numbers, to the last bit, as _evaluate's."""
    from vfcert.sim import kernel as k
    from vfcert.sim.loop import _Loop
    rng = np.random.default_rng(11)
    N, T = 3, 25
    Kc = np.stack([24 * I6, np.diag([30, 40, 50, 20, 25, 35.0]), 72 * I6])
    Ke = np.stack([2.4 * I6, np.diag([5, 6, 7, 8, 8, 8.0]), 24 * I6])
    cfg = LoopConfig(step=4e-3)
    sc = PaperScenario(duration=(T - 1) * 4e-3)
    pd = np.broadcast_to([0.05, 0.0, 0.9], (N, 3)).copy()
    loop = _Loop(Kc, Ke, pd, np.broadcast_to(np.eye(3), (N, 3, 3)).copy(), sc, cfg)
    t = np.arange(T) * 4e-3
    full = lambda a: np.array(np.broadcast_to(a, a.shape[:1] + (N,) + a.shape[2:]), dtype=float, order="C")  # noqa: E731
    S0 = [full(a) for a in sc.states(t, left=False)]
    Sm = [full(a) for a in sc.states(0.5 * (t[:-1] + t[1:]), left=False)]
    S1 = [full(a) for a in sc.states(t[1:], left=True)]
    Rc = np.stack([exp(rng.normal(size=3) * 0.05) for _ in range(N)])
    Rb = np.stack([exp(rng.normal(size=3) * 0.05) for _ in range(N)])
    pc = rng.normal(size=(N, 3)) * 0.02
    pb = pd + rng.normal(size=(N, 3)) * 0.02
    fixed = [np.ascontiguousarray(loop.KcB), np.ascontiguousarray(Ke), pd, np.ascontiguousarray(loop.Rd),
             np.ascontiguousarray(loop.po), float(cfg.focal_length), np.ascontiguousarray(loop.pm),
             float(cfg.observer_focal_length)]
    n = loop.po.shape[0]
    runs = []
    for kernel in ("new", "reference"):
        state = [Rc.copy(), pc.copy(), Rb.copy(), pb.copy(), np.zeros((N, 2))]
        rec, integ = np.zeros((N, T, k.N_REC + 2 * n)), np.zeros((N, T, 2))
        if kernel == "new":
            stop, code = np.full(N, -1, dtype=np.int64), np.zeros(N, dtype=np.int64)
            k.run_rkmk4(t, 0, T - 1, *S0, *Sm, *S1, *state, *fixed, 1e8, 1e3, rec, integ, stop, code)
            assert list(stop) == [-1] * N
        else:
            _rkmk4_reference(k, t, S0, Sm, S1, state, fixed, rec, integ)
        runs.append((state, rec[:, :T - 1], integ[:, :T - 1]))
    (s1, r1, i1), (s2, r2, i2) = runs
    assert all(np.array_equal(a, b) for a, b in zip(s1, s2))
    assert np.array_equal(r1, r2) and np.array_equal(i1, i2)


def test_compiled_and_reference_agree_on_a_stop():
    from vfcert.sim.loop import simulate_arrays
    from vfcert.sim import ConstantTwistScenario
    # the target runs into the camera faster than weak gains can back off: a feature goes behind
    sc = ConstantTwistScenario(np.array([0.0, 0.0, -0.9, 0.0, 0.0, 0.0]), duration=2.0)
    args = (np.stack([0.6 * I6]), np.stack([0.6 * I6]), PAPER_PD, sc, LoopConfig(step=4e-3))
    s1 = simulate_arrays(*args)[3][0]
    s2 = simulate_arrays(*args, compiled=False)[3][0]
    assert s1 is not None and s1 == s2 and "behind the camera" in s1[1]


def test_a_step_too_coarse_for_the_gains_is_refused_before_running():
    # RK4 diverges beyond lambda_max(K) h ~ 2.8: that would be the integrator's failure, not the loop's
    with pytest.raises(InvalidInputError, match=r"too coarse .* needs step <= 0.00\d+ s"):
        simulate(400 * I6, 400 * I6, PAPER_PD, PaperScenario(duration=1.0), LoopConfig(step=2e-2))


def test_l2_check_detects_a_violation(paper_runs):
    # a gamma below the one certified must fail (52) somewhere on the paper scenario
    from dataclasses import replace
    c = certify_gains(24 * I6, 2.4 * I6, PAPER_PD)
    too_small = replace(c, bounds={**c.bounds, "theorem2": replace(c.bounds["theorem2"], gamma=0.05)})
    chk = check_l2(paper_runs[0], too_small, "theorem2")
    assert not chk.holds and chk.min_slack < 0 and chk.max_budget_used > 1
    ok = check_l2(paper_runs[0], c, "theorem2")
    assert ok.holds and 0 < ok.max_budget_used < 1


def test_rotations_stay_on_SO3(paper_runs):
    for r in paper_runs:
        assert r.summary["max_orthogonality_error"] <= 1e-10


def test_world_frame_integration_agrees_with_relative_model_11():
    """(p, R) from the camera and target poses (3)-(4) against integrating (11) directly.

    The run integrates the camera pose in the world frame; here the relative pose obeys
    p' = -v_c + hat(p) w_c + R v_wo, R' = -hat(w_c) R + R hat(w_wo) with the run's own
    recorded inputs (linear in t between samples, so the agreement is O(h^2)).
    """
    from vfcert.lie import exp as so3_exp, e_R
    h = 1e-3
    r = simulate(24 * I6, 2.4 * I6, PAPER_PD, PaperScenario(duration=1.0), LoopConfig(step=h))
    uc, V, er = r.series["u_c"], r.series["V_wo"], r.series["e_r"]
    p = PAPER_PD + er[0, :3]
    R = so3_exp(np.pi / 8 * np.array([0.0, 1.0, 1.0]))  # R(0) = R_wo(0), camera at identity

    def rates(p, R, u, w):
        dp = -u[:3] + np.cross(p, u[3:]) + R @ w[:3]
        Om = -u[3:] + R @ w[3:]  # R' = hat(Om) R
        return dp, Om

    worst = 0.0
    for k in range(len(r.t) - 1):
        um, wm = 0.5 * (uc[k] + uc[k + 1]), 0.5 * (V[k] + V[k + 1])
        k1 = rates(p, R, uc[k], V[k])
        k2 = rates(p + 0.5 * h * k1[0], so3_exp(0.5 * h * k1[1]) @ R, um, wm)
        k3 = rates(p + 0.5 * h * k2[0], so3_exp(0.5 * h * k2[1]) @ R, um, wm)
        k4 = rates(p + h * k3[0], so3_exp(h * k3[1]) @ R, uc[k + 1], V[k + 1])
        p = p + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        R = so3_exp(h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])) @ R
        worst = max(worst, np.abs(p - PAPER_PD - er[k + 1, :3]).max(), np.abs(e_R(R) - er[k + 1, 3:]).max())
    assert worst < 2e-4


def test_sampled_data_at_60_hz_with_noise_tracks():
    cfg = LoopConfig(step=2e-3, frame_rate=60, noise_px=0.5, focal_length=800.0)
    r = simulate(24 * I6, 2.4 * I6, PAPER_PD, PaperScenario(), cfg)
    cont = simulate(24 * I6, 2.4 * I6, PAPER_PD, PaperScenario(), LoopConfig(step=2e-3))
    # 0.5 px at lambda = 800 px and 1 m is ~6e-4 m per feature: a noise floor, not drift
    assert r.ok and r.summary["final_error"] < 2e-2
    assert r.summary["int_e2"] == pytest.approx(cont.summary["int_e2"], rel=0.1)
    assert r.summary["max_orthogonality_error"] <= 1e-10
    quiet = simulate(24 * I6, 2.4 * I6, PAPER_PD, PaperScenario(), LoopConfig(step=2e-3, frame_rate=60))
    assert quiet.ok and quiet.summary["final_error"] < 1e-3


@pytest.mark.parametrize("compiled", [True, False])
def test_feature_leaving_a_finite_image_stops_the_run(compiled):
    # at lambda = 800 px the 0.25 m swing of the paper's target leaves a 300 px image
    cfg = LoopConfig(step=4e-3, image_size=(300, 300), compiled=compiled)
    r = simulate(24 * I6, 2.4 * I6, PAPER_PD, PaperScenario(duration=2.0), cfg)
    assert not r.ok and "left the image" in r.status
    assert np.abs(r.series["f"][-1]).max() > 150 and np.abs(r.series["f"][:-1]).max() <= 150


def test_simulate_cli_json_and_errors(tmp_path, capsys):
    import json
    from vfcert.commands import main
    assert main(["simulate", "--kc", "24", "--ke", "2.4", "--duration", "1", "--step", "4e-3",
                 "--quiet", "--json", "--out", str(tmp_path / "run.npz")]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("int_e2", "int_w2", "V0", "empirical_gain", "final_error", "l2_min_slack"):
        assert key in out
    assert (tmp_path / "run.npz").exists() and (tmp_path / "run.json").exists()
    assert main(["simulate", "--kc", "24", "--ke", "2.4", "--noise", "1", "--quiet"]) == 2
    assert "frame rate" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:  # refused by the parser, before any work
        main(["simulate", "--kc", "24", "--ke", "2.4", "--image-size", "0", "10", "--quiet"])
    assert exit_.value.code == 2


@pytest.mark.slow
def test_memory_estimate_is_measured(tmp_path):
    # the peak resident memory of a real run stays within the estimate printed before it, and a
    # run whose estimate is above --max-memory is refused before anything is allocated
    import resource
    import subprocess
    import sys
    from vfcert.sim.loop import LoopConfig, check_run_size
    code = ("import resource; from vfcert.sim.api import simulate; "
            "from vfcert.sim.scenarios import make_scenario; "
            "from vfcert.certify.model import K; import numpy as np; "
            "sc = make_scenario('paper', K(24 * np.eye(6), 2.4 * np.eye(6), [0, 0, 1]), 400.0); "
            "simulate(24, 2.4, [0, 0, 1], sc, progress=False); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    peak_gb = int(out.stdout.split()[-1]) * 1024 / 1e9
    _, estimate_gb = check_run_size(1, 400.0, LoopConfig(), 9)
    assert peak_gb <= estimate_gb, (peak_gb, estimate_gb)
    from vfcert.commands import main
    assert main(["simulate", "--kc", "24", "--ke", "2.4", "--duration", "9990", "--quiet"]) == 2


def test_simulate_takes_calibration_errors_and_checks_52_prime(tmp_path, capsys):
    from vfcert.commands import main
    f = tmp_path / "layout.csv"
    f.write_text("\n".join(",".join(["0.002", "-0.002", "0.001"]) for _ in range(9)) + "\n")
    assert main(["simulate", "--kc", "24", "--ke", "2.4", "--focal-error", "0.02", "--layout-error", str(f),
                 "--duration", "2", "--quiet", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["two_channel_held"] is True and 0 < out["two_channel_budget_used"] <= 1
    assert out["two_channel_gamma_w"] == pytest.approx(2 * out["gamma_theorem2"]) and out["int_n2"] > 0
    assert out["final_error"] > 0.01  # the biased equilibrium: a calibration error took effect
    assert main(["simulate", "--kc", "24", "--ke", "2.4", "--focal-error", "0.9", "--quiet"]) == 2
    assert "between -0.5 and 0.5" in capsys.readouterr().err
