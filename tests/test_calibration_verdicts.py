"""Calibration verdicts: a witness that reproduces, a proof that survives attack, and neither confused.

The witness of the paper's 24/2.4 set at 100 Hz, d = 1 is the one an adversarial search found on
vfcert's own public functions (max Re lambda = +0.548, spectral radius 1.0073, 22.6 deg of tilt at
the vertex eps = -2 %, layout +-2 mm); the proof's bounds are attacked at random points of the box
and along the search, and must hold at every one.
"""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from vfcert.commands import main
from vfcert.errors import InvalidInputError
from vfcert.lie import hat, log
from vfcert.sim.calibration.equilibrium import _image, biased_equilibrium, closed_loop_jacobian, stability
from vfcert.sim.calibration.box import calibration_analysis
from vfcert.certify.realloop.calibration import _blocks, nominal_jacobian, perturbation_bound, prove_box
from vfcert.sim.calibration.search import growth_rate, search_box
from vfcert.camera import grid_features, image_jacobian

PO = grid_features()
PD = np.array([0.0, 0.0, 1.0])
I6, I3 = np.eye(6), np.eye(3)
PAPER = {"24/2.4": (24 * I6, 2.4 * I6), "72/24": (72 * I6, 24 * I6)}


@pytest.fixture(scope="module")
def paper_100hz():
    return calibration_analysis(24 * I6, 2.4 * I6, PD, 0.02, 0.002, frame_rate=100, delay=1)


@pytest.mark.parametrize("name", PAPER)
def test_nominal_jacobian_is_the_simulators_at_exact_calibration(name):
    Kc, Ke = PAPER[name]
    A0, _, _ = nominal_jacobian(Kc, Ke, PD, I3)
    A, _, _ = closed_loop_jacobian(Kc, Ke, biased_equilibrium(PD))  # central differences of the controller
    assert np.abs(A - A0).max() <= 1e-7 * np.abs(A0).max()


def _blocks_at(Kc, Ke, eps, delta):
    """The three perturbation blocks of A - A_0 at one calibration error, from their definitions."""
    lam = 800.0
    J0 = image_jacobian(PD[None], I3[None], PO, lam)[0]
    _, S, Vt = np.linalg.svd(J0, full_matrices=False)
    W = np.diag(S) @ Vt
    pm, lm = PO + delta, lam * (1 + eps)
    eq = biased_equilibrium(PD, None, PO, eps, delta)
    Jm = image_jacobian(PD[None], I3[None], pm, lm)[0]
    Jt = image_jacobian(eq.p[None], eq.R[None], PO, lam)[0]
    r = _image(eq.p, eq.R, PO, lam) - _image(PD, I3, pm, lm)
    H = np.zeros((6, 6))
    for j in range(6):  # H xi = (dJ_m[xi])^T r, by central differences of J_m
        x = np.zeros(6)
        x[j] = 1e-6
        from vfcert.lie import exp
        Jp = image_jacobian((PD + x[:3])[None], exp(x[3:])[None], pm, lm)[0]
        Jn = image_jacobian((PD - x[:3])[None], exp(-x[3:])[None], pm, lm)[0]
        H[:, j] = ((Jp - Jn) / 2e-6).T @ r
    Jp_inv = np.linalg.pinv(Jm)
    y = np.concatenate([eq.p - PD, log(eq.R)])
    return eq, {"estimate": W @ Jp_inv @ Jp_inv.T @ H, "true_pose": W @ Jp_inv @ (Jt - Jm),
                "rates": np.vstack([hat(eq.p - PD), -(eq.R.T - I3)])}, np.linalg.norm(W @ y), np.linalg.norm(r)


def test_the_jacobians_decomposition_is_exact():
    # A(theta) = A_0 + sum_k E_k Delta_k F_k, to the finite differences' error
    Kc, Ke = PAPER["24/2.4"]
    eps, delta = 0.004, np.random.default_rng(3).uniform(-4e-4, 4e-4, PO.shape)
    A0, G0, L0 = nominal_jacobian(Kc, Ke, PD, I3)
    pb = perturbation_bound(Ke, PD, I3, PO, 1e-6, 1e-7)  # for W^-1 only
    eq, D, _, _ = _blocks_at(Kc, Ke, eps, delta)
    blocks = _blocks(Ke, G0, L0, pb["W_inv"])
    A = A0 + sum(blocks[k][0] @ D[k] @ blocks[k][1] for k in blocks)
    A_fd, _, _ = closed_loop_jacobian(Kc, Ke, eq, PO, eps, delta)
    assert np.abs(A - A_fd).max() < 1e-6 * np.abs(A0).max()
    assert np.abs(A_fd - A0).max() > 1e-3  # the decomposition is tested where A has moved


@pytest.mark.parametrize("scale", [0.003, 0.01])
def test_every_bound_of_the_proof_holds_at_attacked_points(scale):
    # random vertices and interior points, and the search's worst point: each bound >= its true value
    Kc, Ke = PAPER["24/2.4"]
    E, D = 0.02 * scale, 0.002 * scale
    pb = perturbation_bound(Ke, PD, I3, PO, E, D)
    assert pb["ok"]
    rng = np.random.default_rng(int(1e4 * scale))
    points = [(E * rng.choice([-1, 1]), D * rng.choice([-1.0, 1.0], size=PO.shape)) for _ in range(12)]
    points += [(E * rng.uniform(-1, 1), D * rng.uniform(-1, 1, size=PO.shape)) for _ in range(6)]
    s = search_box(Kc, Ke, PD, I3, PO, E, D, starts=0, passes=1, local_iterations=0)
    points.append((s["focal_error"], s["layout_error"]))
    for eps, delta in points:
        _, blocks, wy, r = _blocks_at(Kc, Ke, eps, delta)
        assert wy <= pb["radius"] and r <= pb["image_residual_px"]
        for k, Dk in blocks.items():
            assert np.linalg.norm(Dk, 2) <= pb["blocks"][k], k


def test_paper_set_at_100_hz_is_unstable_with_the_witness_an_independent_evaluation_confirms(paper_100hz, tmp_path):
    a = paper_100hz
    assert a.verdict == "unstable" and a.proof is None
    w = a.witness
    assert abs(w["focal_error"]) <= 0.02 + 1e-15 and np.abs(w["layout_error"]).max() <= 0.002 + 1e-15
    # independently: Newton's equilibrium, the controller's Jacobian, eigenvalues and the frame map
    eq = biased_equilibrium(PD, None, PO, w["focal_error"], np.array(w["layout_error"]))
    A, _, _ = closed_loop_jacobian(24 * I6, 2.4 * I6, eq, PO, w["focal_error"], np.array(w["layout_error"]))
    st = stability(A, 100.0, 1)
    assert eq.residual < 1e-12 and st["max_real_eigenvalue"] > 0.4 and st["spectral_radius"] > 1.005
    assert w["max_real_eigenvalue"] == pytest.approx(st["max_real_eigenvalue"], rel=1e-9)
    # the search reaches at least what the independent search found
    assert w["max_real_eigenvalue"] >= 0.5479 and w["spectral_radius"] >= 1.00730
    assert a.scale_unstable is not None and a.scale_unstable <= 1.0
    assert 0 < a.scale_proven <= a.scale_unstable
    # the command line writes the witness and reproduces it
    f = tmp_path / "witness.csv"
    f.write_text(a.witness_layout_csv)
    out = tmp_path / "o.json"
    assert main(["calibration", "--kc", "24", "--ke", "2.4", "--frame-rate", "100", "--delay", "1",
                 "--focal-error", repr(w["focal_error"]), "--layout-error", str(f), "--focal-tolerance", "0",
                 "--layout-tolerance", "0", "--json"]) == 0


def test_the_witness_file_reproduces_from_the_command_line(tmp_path, capsys):
    f = tmp_path / "w.csv"
    assert main(["calibration", "--kc", "24", "--ke", "2.4", "--out", str(f), "--starts", "0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["verdict"] == "unstable" and out["witness_file"] == str(f)
    assert main(["calibration", "--kc", "24", "--ke", "2.4", "--focal-error", repr(out["witness"]["focal_error"]),
                 "--layout-error", str(f), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["nominal"]["stable_continuous"] is False
    assert again["nominal"]["max_real_eigenvalue"] == pytest.approx(out["witness"]["max_real_eigenvalue"], rel=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["24/2.4", "72/24"])
def test_the_proven_box_is_proven_again_and_survives_a_search(name):
    Kc, Ke = PAPER[name]
    a = calibration_analysis(Kc, Ke, PD, 0.02, 0.002, starts=0)
    assert a.verdict == "unstable" and a.scale_proven > 0
    box = a.proven_box
    assert box["focal"] > 0 and box["layout"] > 0
    assert box["focal"] <= a.scale_proven * 0.02 and box["layout"] <= a.scale_proven * 0.002
    again = calibration_analysis(Kc, Ke, PD, box["focal"], box["layout"])
    assert again.verdict == "proven_stable" and again.proof["proven"]
    # an attack inside the proven box: vertex flips from every start and L-BFGS-B inside
    s = search_box(Kc, Ke, PD, I3, PO, box["focal"], box["layout"], starts=4, seed=7)
    assert s["growth_rate"] < 0
    # the other side: the witness at the smallest unstable scale is unstable, and inside that scale's box
    w = a.search["scale_unstable_witness"]
    rec = growth_rate(Kc, Ke, PD, I3, PO, w["focal_error"], np.array(w["layout_error"]))
    assert rec["max_real_eigenvalue"] > 0
    assert abs(w["focal_error"]) <= 0.02 * a.scale_unstable * (1 + 1e-12)
    assert np.abs(w["layout_error"]).max() <= 0.002 * a.scale_unstable * (1 + 1e-12)


def test_a_proof_that_never_closes_on_a_rounded_box_still_ends_with_a_proven_box(monkeypatch):
    # the proof need not be monotone in the box: where no rounded-down box is proven, the printed
    # box is the one the scale was proven at (the loop that shrank by 1 % ran on for ever, fuzz seed 7)
    import signal
    from vfcert.sim.calibration import box as calibration_box
    real = calibration_box.prove_box

    def not_on_round_boxes(K_c, K_e, p_d, R_d, po, focal, layout, *rest):
        t = focal / 0.02 * 2 ** 20  # the scale search tries dyadic scales; rounded-down boxes are not
        if abs(t - round(t)) > 1e-9 * max(1.0, t):  # dyadic to rounding (a rounded box can land within 1e-6)
            return {"proven": False, "reason": "a rounded box (this test's non-monotone proof)"}
        return real(K_c, K_e, p_d, R_d, po, focal, layout, *rest)
    monkeypatch.setattr(calibration_box, "prove_box", not_on_round_boxes)

    def hung(signum, frame):
        raise AssertionError("the proven box is still being looked for 120 s later")
    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(120)
    try:
        a = calibration_analysis(24 * I6, 2.4 * I6, PD, 0.02, 0.002, starts=0)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    box = a.proven_box
    assert a.scale_proven > 0 and box == {"focal": a.scale_proven * 0.02, "layout": a.scale_proven * 0.002}
    assert real(24 * I6, 2.4 * I6, PD, I3, PO, box["focal"], box["layout"])["proven"]


@pytest.mark.slow
def test_a_box_neither_witnessed_nor_proven_says_so():
    # between the proven scale and the witnessed one a short search finds nothing: no claim either way
    a = calibration_analysis(24 * I6, 2.4 * I6, PD, 0.002, 0.0002, starts=0)
    assert a.verdict == "not_found" and a.witness is None and a.proof is None
    assert a.search["evaluations"] > 0 and a.search["growth_rate"] < 0
    rows = dict(a.table())
    assert rows["verdict"] == "no instability found by search (not proven)"
    assert a.scale_proven < 1 and (a.scale_unstable is None or a.scale_unstable > 1)


def test_a_loop_unstable_at_exact_calibration_has_the_zero_witness():
    a = calibration_analysis(72 * I6, 24 * I6, PD, 0.02, 0.002, frame_rate=100, delay=1)
    assert a.verdict == "unstable" and a.scale_unstable == 0 and a.scale_proven == 0
    assert a.witness["focal_error"] == 0 and not np.any(a.witness["layout_error"])
    assert a.witness["spectral_radius"] > 1 and a.witness["unstable_in"] == ["camera"]
    assert a.proven_box == {"focal": 0.0, "layout": 0.0}


def test_the_proof_refuses_what_it_cannot_bound():
    Kc, Ke = PAPER["24/2.4"]
    big = prove_box(Kc, Ke, PD, I3, PO, 0.02, 0.002)
    assert big["proven"] is False and big["reason"]
    assert prove_box(72 * I6, 24 * I6, PD, I3, PO, 1e-6, 1e-7, 100.0, 1)["reason"].startswith("unstable on the camera")


def test_growth_rate_is_the_eigenvalue_or_the_frame_rate_times_log_rho():
    Kc, Ke = PAPER["24/2.4"]
    rec = growth_rate(Kc, Ke, PD, I3, PO, 0.01, np.zeros(PO.shape), 100.0, 1)
    assert rec["growth_rate"] == pytest.approx(max(rec["max_real_eigenvalue"], 100 * math.log(rec["spectral_radius"])),
                                               rel=1e-12)


@pytest.mark.parametrize("kwargs,msg", [({"focal_tolerance": 0.6}, "below 0.5"), ({"layout_tolerance": -1}, ">= 0"),
                                        ({"starts": 1.5}, "whole number"), ({"noise_px": 0.5}, "frame rate"),
                                        ({"focal_tolerance": float("nan")}, "finite")])
def test_bad_input(kwargs, msg):
    with pytest.raises(InvalidInputError, match=msg):
        calibration_analysis(24 * I6, 2.4 * I6, PD, **kwargs)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=1e-300, max_value=1e300, allow_nan=False, allow_infinity=False), st.integers(1, 6))
def test_a_proven_extent_is_printed_rounded_down_to_its_digits(x, digits):
    # 0.0171 was printed (and re-proven from) as 1.7e6: the rounding divided where it should multiply
    from vfcert.certify.checks import ceil_significant, floor_significant
    lo, hi = floor_significant(x, digits), ceil_significant(x, digits)
    assert lo <= x <= hi
    assert x - lo <= 10 ** (math.floor(math.log10(x)) - digits + 1) * (1 + 1e-9)
    assert len(f"{lo:.{digits + 3}e}".split("e")[0].rstrip("0").replace(".", "").lstrip("0")) <= digits + 1


@settings(max_examples=300, deadline=None)
@given(st.integers(100, 999), st.integers(-8, 2))
def test_calibration_needed_prints_the_proven_box_decimals(mantissa, exponent):
    # the printed box is stored as the printed decimals: printing it again must not round it down once more
    # (a box proven at +-0.0332 % was followed by "calibration needed +-0.0331 %")
    from vfcert.sim.calibration.box import _proven_extent, extent_text
    x = mantissa * 10.0 ** (exponent - 2)
    printed, proven = _proven_extent(x)
    assert extent_text(100 * (printed / 100)) == f"{printed:.3g}" and float(f"{printed:.3g}") <= x
    assert extent_text(1e3 * (printed / 1e3)) == f"{printed:.3g}"
    assert printed <= proven <= printed * (1 + 2e-12)


def test_a_pose_error_below_the_solves_rounding_prints_as_zero():
    from vfcert.sim.calibration.box import POSE_ROUNDING, pose_text
    assert pose_text(20.41, 8.831e-17) == "20.41 mm, 0 deg"
    assert pose_text(0.0, 0.0) == "0 mm, 0 deg"
    assert pose_text(3 * POSE_ROUNDING, 22.6) == "3e-09 mm, 22.6 deg"  # the other side of the boundary


def test_a_focal_error_alone_prints_no_rotation_and_the_needed_calibration_is_the_proven_box(capsys):
    # eps alone moves the rest pose along the optical axis only: its rotation is 0 to rounding
    assert main(["calibration", "--kc", "24", "--ke", "2.4", "--focal-tolerance", "0.0002",
                 "--layout-tolerance", "0.00002", "--focal-error", "0.02", "--starts", "0"]) == 0
    rows = capsys.readouterr().out
    line = next(r for r in rows.splitlines() if "given error: final pose error" in r)
    assert line.rstrip().endswith("mm, 0 deg") and "e-1" not in line
    assert main(["calibration", "--kc", "24", "--ke", "2.4", "--focal-tolerance", "0.0002",
                 "--layout-tolerance", "0.00002", "--starts", "0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    box = out["proven_box"]
    assert main(["calibration", "--kc", "24", "--ke", "2.4", "--focal-tolerance", "0.0002",
                 "--layout-tolerance", "0.00002", "--starts", "0"]) == 0
    needed = next(r for r in capsys.readouterr().out.splitlines() if "calibration needed" in r)
    assert f"±{100 * box['focal']:.3g} % focal and ±{1e3 * box['layout']:.3g} mm" in needed


def _one_norm_only(monkeypatch):
    from vfcert.certify.realloop import calibration as proof
    monkeypatch.setattr(proof, "_scaled_check", lambda *a, **k: {"verified": False, "reason": "off"})
    monkeypatch.setattr(proof, "_scaled_brl", lambda *a, **k: {"verified": False, "reason": "off"})


@pytest.mark.parametrize("name,frame_rate", [("72/24", None), ("24/2.4", 100.0)])
def test_the_blocks_scaled_against_each_other_prove_what_one_norm_cannot(name, frame_rate, monkeypatch):
    # the same three proven block bounds; the small gain with one scaling per block closes at x0.02 of the
    # default box where the one-norm small gain does not (72/24: x0.0042 proven by one norm)
    Kc, Ke = PAPER[name]
    p = prove_box(Kc, Ke, PD, I3, PO, 0.02 * 0.02, 0.002 * 0.02, frame_rate, 1)
    assert p["proven"]
    for v in p["small_gain"].values():
        assert v["verified"] and v["lmi_max_eigenvalue"] < 0 and v["p_min_eigenvalue"] > 0
    assert any(v["method"].startswith("D-scaled") for v in p["small_gain"].values())
    cam = p["small_gain"].get("camera")
    if cam is not None and "scalings" in cam:  # re-derive the camera's certificate from the printed scalings
        from vfcert.certify.realloop.calibration import _blocks, _brl_check, _frame_data, nominal_jacobian
        A0, G0, L0 = nominal_jacobian(Kc, Ke, PD, I3)
        blocks = _blocks(Ke, G0, L0, perturbation_bound(Ke, PD, I3, PO, 0.0004, 0.00004)["W_inv"])
        d = cam["scalings"]
        Es = [p["bounds"][k] * blocks[k][0] / dk for k, dk in zip(blocks, d)]
        Fs = [blocks[k][1] * dk for k, dk in zip(blocks, d)]
        Md, Ed, Fd = _frame_data(A0, np.hstack(Es), np.vstack(Fs), frame_rate, 1)
        assert _brl_check(Md, Ed, Fd, True)["verified"]
    # the other side: one norm alone does not close there, and nothing closes where the contraction fails
    _one_norm_only(monkeypatch)
    assert not prove_box(Kc, Ke, PD, I3, PO, 0.02 * 0.02, 0.002 * 0.02, frame_rate, 1)["proven"]
    monkeypatch.undo()
    assert not prove_box(Kc, Ke, PD, I3, PO, 0.02 * 0.05, 0.002 * 0.05, frame_rate, 1)["proven"]


@pytest.mark.slow
def test_the_scaled_proof_of_72_24_survives_an_attack_and_stays_below_the_witness():
    a = calibration_analysis(*PAPER["72/24"], PD, 0.02, 0.002, starts=0)
    assert a.scale_proven >= 0.02 and a.scale_unstable is not None and a.scale_proven < a.scale_unstable
    box = a.proven_box
    s = search_box(*PAPER["72/24"], PD, I3, PO, box["focal"], box["layout"], starts=4, seed=11)
    assert s["growth_rate"] < 0
