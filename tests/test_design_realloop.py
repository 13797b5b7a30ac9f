"""Design for the real loop: optimal against an independent SDP, re-verified by eigenvalues, refusals in one line."""

import json
import math
import warnings

import numpy as np
import pytest

import vfcert
from vfcert.commands import main
from vfcert.camera import grid_features
from vfcert.certify.design.realloop.design import RealLoop, level_of_radius, level_radii
from vfcert.certify.limits import Limits
from vfcert.certify.model import M as M_of
from vfcert.certify.realloop.proof import n_ratio_bound, visibility_level
from vfcert.errors import InfeasibleLimitsError, InvalidInputError
from vfcert.sim.roa.sampled import sampled_n_ratio

PD = np.array([0.0, 0.0, 1.0])
PO = grid_features()
# the issue's limits: diagonal gains <= 100 with lambda_max(K) <= 60
LIM = Limits(kc_max=100, ke_max=100, rate_max=60)


def _independent_gamma(rho, p_d=PD, structure="diagonal", limits=LIM):
    """The least local gamma at rho written from the paper's matrices directly: K = M^T diag(K_c, K_e) M, no DPP."""
    import cvxpy as cp
    if structure == "diagonal":
        kc, kep, ker = cp.Variable(6), cp.Variable(3), cp.Variable()
        Kc, Ke = cp.diag(kc), cp.diag(cp.hstack([kep, ker, ker, ker]))
        box = [kc <= limits.kc_max, kep <= limits.ke_max, ker <= limits.ke_max]
    else:
        kc, ke = cp.Variable(), cp.Variable()
        Kc, Ke = kc * np.eye(6), ke * np.eye(6)
        box = [kc <= limits.kc_max, ke <= limits.ke_max]
    Mm = M_of(p_d)
    D = cp.bmat([[Kc, np.zeros((6, 6))], [np.zeros((6, 6)), Ke]])
    Km = Mm.T @ D @ Mm
    Km = 0.5 * (Km + Km.T)
    En = cp.vstack([Ke, -Ke])
    E0 = np.vstack([np.zeros((6, 6)), np.eye(6)])
    tau, g2 = cp.Variable(), cp.Variable()
    Pi = np.diag([0.0] * 6 + [1.0] * 6)
    L = cp.bmat([[Km - 0.5 * np.eye(12) - rho ** 2 * tau * Pi, -0.5 * E0, -0.5 * En],
                 [-0.5 * E0.T, 0.5 * g2 * np.eye(6), np.zeros((6, 6))],
                 [-0.5 * En.T, np.zeros((6, 6)), tau * np.eye(6)]])
    cons = [0.5 * (L + L.T) >> 0, tau >= 0] + box
    if limits.rate_max is not None:
        cons.append(limits.rate_max * np.eye(12) - Km >> 0)
    prob = cp.Problem(cp.Minimize(g2), cons)
    with warnings.catch_warnings():  # the status says an inaccurate solve: a value to compare, no more
        warnings.simplefilter("ignore", UserWarning)
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9)
    if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):  # a value to compare, not a certificate
        return math.sqrt(g2.value)
    assert prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE), prob.status
    return math.inf


def _check_by_eigenvalues(d, p_d=PD):
    """Both LMIs at the printed rho(c), built here from the gains: decay > 0, local gain >= 0."""
    r = d.real_loop
    c = d.certificate
    rho = n_ratio_bound(r["level"], p_d, np.eye(3), PO).ratio
    assert rho == pytest.approx(r["rho"], rel=1e-12)
    Mm = M_of(p_d)
    Km = Mm.T @ np.block([[c.K_c, np.zeros((6, 6))], [np.zeros((6, 6)), c.K_e]]) @ Mm
    En = np.vstack([c.K_e, -c.K_e])
    Pi = np.diag([0.0] * 6 + [1.0] * 6)
    t = r["decay_tau"]
    decay = np.block([[Km - t * rho ** 2 * Pi, -0.5 * En], [-0.5 * En.T, t * np.eye(6)]])
    assert np.linalg.eigvalsh(0.5 * (decay + decay.T))[0] > 0
    t, g = r["local_gamma_tau"], r["local_gamma"]
    E0 = np.vstack([np.zeros((6, 6)), np.eye(6)])
    L = np.block([[Km - 0.5 * np.eye(12) - t * rho ** 2 * Pi, -0.5 * E0, -0.5 * En],
                  [-0.5 * E0.T, 0.5 * g ** 2 * np.eye(6), np.zeros((6, 6))],
                  [-0.5 * En.T, np.zeros((6, 6)), t * np.eye(6)]])
    assert np.linalg.eigvalsh(0.5 * (L + L.T))[0] >= -1e-9
    # a hair below the printed gamma the LMI fails at every multiplier: the gamma is the gains' own, not the solver's
    return rho


@pytest.mark.parametrize("level,structure,p_d", [(0.001, "diagonal", PD), (0.003, "diagonal", PD),
                                                 (0.002, "scalar", PD), (0.002, "diagonal", np.array([0.1, 0.0, 1.0]))])
def test_the_design_is_optimal_against_an_independent_sdp_and_reverifies(level, structure, p_d):
    d = vfcert.design(p_d, structure, LIM, real_loop={"level": level})
    r = d.real_loop
    rho = _check_by_eigenvalues(d, p_d)
    assert r["local_gamma"] == pytest.approx(_independent_gamma(rho, p_d, structure), rel=1e-4)
    assert r["local_gamma"] == pytest.approx(r["solver_gamma"], rel=1e-6)
    assert r["rho"] <= r["rho_star"] and r["n_bound"]["e_bound"] < 1
    assert np.linalg.eigvalsh(vfcert.certify.model.K(d.certificate.K_c, d.certificate.K_e, p_d))[-1] <= 60 * (1 + 1e-6)
    assert np.all(np.diag(d.certificate.K_c) <= 100 * (1 + 1e-9))
    # the level is sound under a dense attack: no sampled ratio above the proven bound
    assert sampled_n_ratio(level, p_d, np.eye(3), PO, 20000, 3)[0] <= r["rho"]


def test_the_issue_prototype_values():
    # the issue's prototype SDP (diagonal <= 100, lambda_max(K) <= 60, p_d = [0, 0, 1]): about 0.60 at rho = 0.5,
    # 1.361 at rho = 0.7, none at rho >= 0.8
    from vfcert.certify.design.realloop.design import least_gamma
    assert least_gamma(PD, 0.5, "diagonal", LIM) == pytest.approx(0.60, abs=0.01)
    assert least_gamma(PD, 0.7, "diagonal", LIM) == pytest.approx(1.361, abs=1e-3)
    assert least_gamma(PD, 0.8, "diagonal", LIM) == math.inf
    assert _independent_gamma(0.8) == math.inf


@pytest.mark.slow
def test_target_gamma_finds_the_largest_level_and_no_larger_one_exists():
    G = 0.8
    d = vfcert.design(PD, "diagonal", LIM, real_loop=RealLoop(target_gamma=G))
    r = d.real_loop
    assert r["binding"] == "gamma" and r["local_gamma"] <= G
    _check_by_eigenvalues(d)
    c = r["level"]
    # an independent bisection from the same rho(c): 0.1 % above the printed level no gains reach G
    above = n_ratio_bound(c * 1.001, PD, np.eye(3), PO).ratio
    assert _independent_gamma(above) > G
    assert _independent_gamma(r["rho"]) <= G * (1 + 1e-6)
    assert sampled_n_ratio(c, PD, np.eye(3), PO, 20000, 5)[0] <= r["rho"]


@pytest.mark.slow
def test_target_gamma_below_reach_and_just_above_it():
    from vfcert.certify.design.realloop.design import least_gamma
    floor = least_gamma(PD, 0.0, "diagonal", LIM)
    with pytest.raises(InvalidInputError, match="below what any gains"):
        vfcert.design(PD, "diagonal", LIM, real_loop={"target_gamma": floor * (1 - 1e-3)})
    d = vfcert.design(PD, "diagonal", LIM, real_loop={"target_gamma": floor * 1.01})
    assert d.real_loop["local_gamma"] <= floor * 1.01 and d.real_loop["level"] > 0


@pytest.mark.slow
def test_both_sides_of_the_largest_feasible_level():
    with pytest.raises(InfeasibleLimitsError) as exc:
        vfcert.design(PD, "diagonal", LIM, real_loop={"level": 0.004})
    msg = str(exc.value)
    # today's bound rho(0.004) = 0.912 leaves no gains with a finite local gamma on the issue's level
    assert "0.9122" in msg and "largest level with one is" in msg
    top = float(msg.split("largest level with one is ")[1].split()[0])
    assert 0.0035 < top < 0.004
    assert vfcert.design(PD, "diagonal", LIM, real_loop={"level": top}).real_loop["local_gamma"] > 0
    with pytest.raises(InfeasibleLimitsError):
        vfcert.design(PD, "diagonal", LIM, real_loop={"level": top * 1.001})


def test_both_sides_of_the_image_limited_level():
    size = (280.0, 210.0)  # the 0.2 m target spans 160 px at 1 m: a small image binds before rho does
    c_vis, binding = visibility_level(PD, np.eye(3), PO, 0.1, 800.0, size)
    assert binding == "image" and math.isfinite(n_ratio_bound(c_vis, PD, np.eye(3), PO).ratio)
    d = vfcert.design(PD, "diagonal", LIM, real_loop={"level": c_vis, "image_size": size})
    assert d.real_loop["level"] == c_vis and d.real_loop["visibility_level"] == c_vis
    with pytest.raises(InvalidInputError, match="outside the image-limited level"):
        vfcert.design(PD, "diagonal", LIM, real_loop={"level": c_vis * (1 + 1e-6), "image_size": size})
    # a target the image bounds: the largest level is the image's
    t = vfcert.design(PD, "diagonal", LIM, real_loop={"target_gamma": 5.0, "image_size": size})
    assert t.real_loop["level"] == c_vis and t.real_loop["binding"] == "image"


def test_radius_is_the_least_level_holding_it():
    assert level_of_radius(1000 * math.sqrt(0.008), 0) == pytest.approx(0.004, rel=1e-12)
    assert level_of_radius(0, math.degrees(math.acos(1 - 0.004))) == pytest.approx(0.004, rel=1e-12)
    for c in (1e-4, 0.002, 0.3):
        mm, deg = level_radii(c)
        assert level_of_radius(mm, deg) == pytest.approx(c, rel=1e-12)
        assert level_of_radius(mm * 0.5, deg) == pytest.approx(c, rel=1e-12)
    d = vfcert.design(PD, "diagonal", LIM, real_loop={"radius": (60.0, 2.0)})
    assert d.real_loop["level"] == pytest.approx(0.0018, rel=1e-12)
    with pytest.raises(InvalidInputError):
        level_of_radius(0, 0)
    with pytest.raises(InvalidInputError):
        level_of_radius(10, 90)


def test_python_refusals():
    with pytest.raises(InvalidInputError, match="exactly one"):
        vfcert.design(PD, "diagonal", LIM, real_loop={"level": 0.001, "target_gamma": 1.0})
    with pytest.raises(InvalidInputError, match="unknown keys"):
        vfcert.design(PD, "diagonal", LIM, real_loop={"levle": 0.001})
    with pytest.raises(InvalidInputError, match="objective 'gamma'"):
        vfcert.design(PD, "diagonal", LIM, objective="effort", target_gamma=1.0, real_loop={"level": 0.001})
    with pytest.raises(InvalidInputError, match="level must be a number in"):
        vfcert.design(PD, "diagonal", LIM, real_loop={"level": 1.5})


def _cli(capsys, *argv):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning would be a second line on stderr
        rc = main(["design", "--structure", "diagonal", "--kc-max", "100", "--ke-max", "100", "--rate-max", "60",
                   *argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_design_and_its_json(capsys):
    rc, out, err = _cli(capsys, "--real-loop", "--level", "0.002", "--json")
    assert rc == 0, err
    rec = json.loads(out)["real_loop"]
    ref = vfcert.design(PD, "diagonal", LIM, real_loop={"level": 0.002}).real_loop
    assert rec["local_gamma"] == pytest.approx(ref["local_gamma"], rel=1e-9) and rec["mode"] == "level"
    rc, out, err = _cli(capsys, "--real-loop", "--radius", "60", "2")
    assert rc == 0 and "local gamma of the real loop" in out and "0.0018" in out


@pytest.mark.parametrize("argv,says", [
    (["--real-loop", "--level", "0.01"], "outside the image-limited level"),
    (["--real-loop", "--level", "0.004"], "no gains within the limits have a finite local gamma"),
    (["--real-loop", "--target-gamma", "0.2"], "below what any gains"),
    (["--level", "0.001"], "--level goes with --real-loop"),
    (["--real-loop", "--level", "0.001", "--target-gamma", "1"], "exactly one of"),
    (["--real-loop"], "exactly one of"),
    (["--real-loop", "--level", "0.001", "--certificate", "tight"], "drop --certificate tight"),
    (["--real-loop", "--radius", "10", "95"], "beyond every level"),
])
def test_cli_refusals_are_one_line_exit_2(capsys, argv, says, tmp_path):
    out_file = tmp_path / "g.json"
    rc, out, err = _cli(capsys, *argv, "--out", str(out_file))
    assert rc == 2 and err.count("\n") == 1 and says in err and "Traceback" not in err, err
    assert not out_file.exists()


@pytest.fixture(scope="module")
def real_loop_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rl") / "g.json"
    d = vfcert.design(PD, "diagonal", LIM, real_loop={"level": 0.002})
    d.save(path)
    return path, d


@pytest.mark.parametrize("ext", ["json", "yaml", "csv", "npz", "mat"])
def test_the_gain_file_carries_the_record_and_check_rederives_it(real_loop_file, tmp_path, ext, capsys):
    from vfcert.certify.files.gainset import GainSet
    src, d = real_loop_file
    gs = GainSet.load(src)
    assert gs.design["real_loop"]["local_gamma"] == d.real_loop["local_gamma"]
    assert "solver_gamma" not in gs.design["real_loop"]
    path = gs.save(tmp_path / f"g.{ext}")
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "designed for the real loop" in out and "re-verified from the gains" in out
    assert GainSet.load(path).design["real_loop"] == gs.design["real_loop"]


def _forge_design(content, edit):
    import copy
    from vfcert.certify.files.gainset import canonical_sha256
    c = copy.deepcopy(content)
    edit(c["design"]["real_loop"])
    c["sha256"] = canonical_sha256(c)
    return c


DESIGN_FORGERIES = {
    "gamma lowered": lambda r: r.update(local_gamma=0.9 * r["local_gamma"]),
    "rho lowered": lambda r: r.update(rho=0.5 * r["rho"]),
    "level doubled": lambda r: r.update(level=2 * r["level"]),
    "radius edited": lambda r: r.update(radius_translation_mm=2 * r["radius_translation_mm"]),
    "required level edited": lambda r: r["required"].update(level=0.001),
    "mode": lambda r: r.update(mode="target_gamma"),
    "binding": lambda r: r.update(binding="gamma"),
    "larger image": lambda r: r["camera"].update(image_size=[1280, 960]),
    "other features": lambda r: r["camera"]["features"][0].__setitem__(0, -0.2),
    "status": lambda r: r.update(status="proven for every camera"),
    "extra key": lambda r: r.update(solver_gamma=0.1),
    "tau that fails": lambda r: r.update(local_gamma_tau=1e-6),
    "n_bound edited": lambda r: r["n_bound"].update(e_bound=0.01),
}


@pytest.mark.parametrize("name", sorted(DESIGN_FORGERIES))
def test_a_forged_real_loop_record_is_refused(real_loop_file, tmp_path, name, capsys):
    src, _ = real_loop_file
    content = json.loads(src.read_text())
    forged = tmp_path / "forged.json"
    forged.write_text(json.dumps(_forge_design(content, DESIGN_FORGERIES[name])))
    assert main(["check", str(forged)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "design.real_loop" in err, (name, err)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_at_random_levels_the_design_matches_the_independent_sdp(seed):
    rng = np.random.default_rng(seed)
    level = float(np.exp(rng.uniform(np.log(1e-4), np.log(0.0035))))  # below the largest level with a finite gamma
    d = vfcert.design(PD, "diagonal", LIM, real_loop={"level": level})
    rho = _check_by_eigenvalues(d)
    assert d.real_loop["local_gamma"] == pytest.approx(_independent_gamma(rho), rel=1e-4)


def test_a_design_for_a_camera_keeps_its_rate_bound_and_its_real_loop_record():
    from vfcert.certify.sampled.bracket import Camera
    cam = Camera(60.0, 1)
    d = vfcert.design(PD, "diagonal", Limits(kc_max=100, ke_max=100), camera=cam, real_loop={"level": 0.002})
    assert d.camera["rate_bound"] == pytest.approx(48.0, rel=1e-9)
    assert d.rate <= 48.0 * (1 + 1e-6) and d.real_loop["level"] == 0.002
    # the rate bound is the only rate limit: the independent SDP with it gives the same gamma
    rho = _check_by_eigenvalues(d)
    assert d.real_loop["local_gamma"] == pytest.approx(
        _independent_gamma(rho, limits=Limits(kc_max=100, ke_max=100, rate_max=48.0)), rel=1e-4)
