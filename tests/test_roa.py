"""The real loop's region of attraction: the exact n, the two S-procedure conditions, every proven bound attacked.

Pinned values are re-derived here by independent code (a dense multiplier grid on the Schur
complement form, the closed form of Theorem 2), never copied from the module under test.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from vfcert.certify.closed_forms import gamma_theorem2
from vfcert.certify.model import E0, K
from vfcert.certify.noise import E_n
from vfcert.lie import exp, hat
from vfcert.camera import grid_features, image_jacobian
from vfcert.sim.roa.analysis import level_radii, paper_start_error, region_of_attraction
from vfcert.certify.realloop.proof import n_ratio_bound, visibility_level
from vfcert.sim.roa.sampled import linearisation_error, sample_level_set, sampled_n_ratio, storage
from vfcert.certify.realloop.lmi import decay_matrix, local_gain_matrix, local_gamma, rho_max

PD = np.array([0.0, 0.0, 1.0])
PO = grid_features()
PAPER = ((24.0, 2.4), (72.0, 24.0))


def _Kmat(kc, ke):
    return K(kc * np.eye(6), ke * np.eye(6), PD), E_n(ke * np.eye(6))


def _n_closed_form(p_ec, w_ec, p_ee, w_ee):
    """``n = J^+ col_i(D_i [R_bar (sym R_ee - I) p_oi - (d_zi / z_i) d_i]) `` written out by hand."""
    Rb = exp(w_ec)
    pb = PD + p_ec
    Ree = exp(w_ee)
    J = image_jacobian(pb[None], Rb[None], PO, 1.0)[0]
    S = 0.5 * (Ree + Ree.T) - np.eye(3)
    r = []
    for p in PO:
        q = pb + Rb @ p
        D = np.array([[1 / q[2], 0, -q[0] / q[2] ** 2], [0, 1 / q[2], -q[1] / q[2] ** 2]])
        d = p_ee + Rb @ (Ree - np.eye(3)) @ p
        z = q[2] + d[2]
        r.append(D @ (Rb @ S @ p - d[2] / z * d))
    return np.linalg.pinv(J) @ np.concatenate(r)


def test_n_is_the_exact_closed_form_of_the_linearisation_error():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = [rng.normal(size=3) * s for s in (0.05, 0.1, 0.05, 0.2)]
        n, _ = linearisation_error(*(x[None] for x in a), PD, np.eye(3), PO)
        assert np.allclose(n[0], _n_closed_form(*a), rtol=0, atol=1e-12)
    # second order: halving the estimation error quarters n
    a = [np.zeros(3), np.zeros(3), np.array([0.01, -0.02, 0.01]), np.array([0.02, 0.01, -0.03])]
    n1 = np.linalg.norm(_n_closed_form(*a))
    n2 = np.linalg.norm(_n_closed_form(a[0], a[1], a[2] / 2, a[3] / 2))
    assert n1 / n2 == pytest.approx(4, rel=0.02)


def test_n_is_the_path_integral_of_the_jacobian_change():
    # n = int_0^1 (J^+(g_bar) J(gamma(t)) - I) dt xi + (xi - e_e) along gamma(t) = (p_bar + t p_ee, R_bar exp(t w_ee)),
    # xi = (p_ee, w_ee): the route a structured bound of n would take (docs/theory.rst, The real loop)
    rng = np.random.default_rng(5)
    t, wt = np.polynomial.legendre.leggauss(40)
    t, wt = (t + 1) / 2, wt / 2
    for _ in range(10):
        p_ec, w_ec, p_ee, w_ee = (rng.normal(size=3) * 0.05 for _ in range(4))
        n, e_e = linearisation_error(p_ec[None], w_ec[None], p_ee[None], w_ee[None], PD, np.eye(3), PO)
        pb, Rb = PD + p_ec, exp(w_ec)
        Jp = np.linalg.pinv(image_jacobian(pb[None], Rb[None], PO, 1.0)[0])
        path = image_jacobian(pb + t[:, None] * p_ee, Rb @ exp(t[:, None] * w_ee), PO, 1.0)
        M = np.tensordot(wt, Jp @ path, 1) - np.eye(6)
        xi = np.concatenate([p_ee, w_ee])
        assert np.allclose(n[0], M @ xi + (xi - e_e[0]), rtol=0, atol=1e-12)


def _rho_by_dense_grid(Km, En, rho_hi=2.0):
    """Independent: bisection on rho, each rho tried on a dense tau grid of the Schur complement form."""
    Pi = np.diag([0] * 6 + [1] * 6)
    taus = np.logspace(-4, 4, 4001)

    def ok(rho):
        return any(np.linalg.eigvalsh(Km - t * rho ** 2 * Pi - En @ En.T / (4 * t))[0] > 0 for t in taus)
    lo, hi = 0.0, rho_hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


@pytest.mark.parametrize("kc,ke,rho_expected,rho_fg_expected", [(24, 2.4, 0.9419, 0.7001), (72, 24, 0.8444, 0.8136)])
def test_rho_star_and_the_finite_gain_rho_match_an_independent_grid(kc, ke, rho_expected, rho_fg_expected):
    Km, En = _Kmat(kc, ke)
    rho, tau = rho_max(Km, En)
    rho_fg, _ = rho_max(Km - 0.5 * np.eye(12), En)
    assert rho == pytest.approx(rho_expected, abs=1e-4)
    assert rho_fg == pytest.approx(rho_fg_expected, abs=1e-4)
    assert rho == pytest.approx(_rho_by_dense_grid(Km, En), abs=1e-4)
    assert rho_fg == pytest.approx(_rho_by_dense_grid(Km - 0.5 * np.eye(12), En), abs=1e-4)
    # both sides: the multiplier verifies at rho, and no multiplier of a wide grid works 0.1 % above
    assert np.linalg.eigvalsh(decay_matrix(Km, En, rho, tau))[0] > 0
    assert max(np.linalg.eigvalsh(decay_matrix(Km, En, rho * 1.001, t))[0] for t in np.logspace(-6, 6, 2001)) < 0


@pytest.mark.parametrize("kc,ke", PAPER)
def test_local_gain_at_rho_zero_is_theorem_2s_gamma(kc, ke):
    Km, En = _Kmat(kc, ke)
    g, tau = local_gamma(Km, E0(), En, 0.0)
    assert g == pytest.approx(gamma_theorem2(kc * np.eye(6), ke * np.eye(6), PD), rel=1e-6)


@pytest.mark.parametrize("kc,ke,rho,expected", [(24, 2.4, 0.3535, 0.8458), (72, 24, 0.3535, 0.2606)])
def test_local_gain_both_sides_of_its_boundary(kc, ke, rho, expected):
    Km, En = _Kmat(kc, ke)
    g, tau = local_gamma(Km, E0(), En, rho)
    assert g == pytest.approx(expected, abs=2e-4)
    assert np.linalg.eigvalsh(local_gain_matrix(Km, E0(), En, rho, tau, g))[0] >= 0
    below = g * (1 - 1e-3)
    assert max(np.linalg.eigvalsh(local_gain_matrix(Km, E0(), En, rho, t, below))[0]
               for t in np.logspace(-4, 6, 3001)) < 0
    # past the finite-gain rho no multiplier gives a gain
    rho_fg, _ = rho_max(Km - 0.5 * np.eye(12), En)
    assert local_gamma(Km, E0(), En, rho_fg * 1.01) == (None, None)


def test_storage_is_the_four_lengths_squared():
    rng = np.random.default_rng(0)
    pts = sample_level_set(0.01, 500, rng)
    V = storage(pts[0], exp(pts[1]), pts[2], exp(pts[3]))
    assert V.max() <= 0.01 * (1 + 1e-12)
    th = np.linalg.norm(pts[1], axis=1)
    assert np.allclose(1 - np.cos(th), 0.5 * (2 * np.sin(th / 2)) ** 2, atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(c=st.floats(1e-7, 3e-4), seed=st.integers(0, 10 ** 6))
def test_the_proven_n_bound_holds_at_random_points_of_the_level(c, seed):
    b = n_ratio_bound(c, PD, np.eye(3), PO)
    rng = np.random.default_rng(seed)
    pts = sample_level_set(c, 300, rng)
    n, e = linearisation_error(*pts, PD, np.eye(3), PO)
    ratio = np.linalg.norm(n, axis=1) / np.linalg.norm(e, axis=1)
    assert ratio.max() <= b.ratio
    assert b.e_bound < 1


def test_the_proven_n_bound_holds_against_a_climbing_search_and_grows_with_the_level():
    levels = [1e-6, 1e-5, 5e-5]
    bounds = [n_ratio_bound(c, PD, np.eye(3), PO).ratio for c in levels]
    assert bounds == sorted(bounds)
    for c, b in zip(levels, bounds):
        found, _ = sampled_n_ratio(c, PD, np.eye(3), PO, samples=3000, seed=1)
        assert 0 < found <= b


def test_the_rank_bound_is_a_bound():
    # |J0^+ (J(g_bar) - J0)| over random estimates of the level never exceeds the proven e_bound
    c = 5e-4
    b = n_ratio_bound(c, PD, np.eye(3), PO)
    J0 = image_jacobian(PD[None], np.eye(3)[None], PO, 1.0)[0]
    P = np.linalg.pinv(J0)
    rng = np.random.default_rng(2)
    p_ec, w_ec, _, _ = sample_level_set(c, 400, rng)
    J = image_jacobian(PD + p_ec, exp(w_ec), PO, 1.0)
    worst = max(np.linalg.norm(P @ (Ji - J0), 2) for Ji in J)
    assert worst <= b.e_bound


def test_visibility_level_both_sides():
    c, binding = visibility_level(PD, np.eye(3), PO, 0.1, 800.0, (640, 480))
    assert binding == "image"
    rng = np.random.default_rng(4)
    pts = sample_level_set(c, 4000, rng)
    Rb, pb = exp(pts[1]), PD + pts[0]
    for p, R in ((pb, Rb), (pb + pts[2], Rb @ exp(pts[3]))):
        q = p[:, None, :] + np.einsum("nij,kj->nki", R, PO)
        assert np.all(np.abs(800 * q[..., 1] / q[..., 2]) <= 240) and np.all(np.abs(800 * q[..., 0] / q[..., 2]) <= 320)
    # 5 % above: both translations along the corner's outward normal put a true point outside
    t = 0.3
    normal = np.array([0.0, 1.0, -t]) / math.hypot(1, t)
    s = math.sqrt(1.05 * c)
    p = PD + 2 * s * normal  # p_ec = p_ee = s * normal: V = 1.05 c
    q = p + PO
    assert storage(s * normal[None], np.eye(3)[None], s * normal[None], np.eye(3)[None])[0] == pytest.approx(1.05 * c)
    assert np.max(800 * q[:, 1] / q[:, 2]) > 240


def test_paper_start_is_the_storage_of_its_initial_error():
    err = paper_start_error()
    V = storage(err[0][None], exp(err[1])[None], err[2][None], exp(err[3])[None])[0]
    assert V == pytest.approx(1 - math.cos(math.pi / 8 * math.sqrt(2)), abs=1e-12)
    assert level_radii(0.02) == pytest.approx((200.0, math.degrees(math.acos(0.98))))


@pytest.fixture(scope="module")
def paper_region():
    return region_of_attraction(24, 2.4, samples=1500)


def test_region_certificate_is_rechecked_and_its_level_is_the_boundary(paper_region):
    r = paper_region
    assert r.reason is None and 0 < r.level_proven < r.level_sampled
    assert r.binding == "n"
    b = r.proof["n_bound"]
    assert b["ratio"] <= r.rho_star
    Km, En = _Kmat(24, 2.4)
    assert np.linalg.eigvalsh(decay_matrix(Km, En, b["ratio"], r.proof["tau"]))[0] > 0
    # just above the proven level the proven bound passes rho*: the bisection's other side
    assert n_ratio_bound(r.level_proven * (1 + 1e-6), PD, np.eye(3), PO).ratio > r.rho_star
    assert r.proof["sampled_ratio_at_level"] < b["ratio"]
    assert r.radius_translation_mm == pytest.approx(1000 * math.sqrt(2 * r.level_proven))
    assert r.paper_scenario_inside is False and r.paper_scenario_V0 == pytest.approx(0.1503, abs=1e-4)
    assert r.gamma_theorem2 == pytest.approx(0.602, abs=1e-3)
    # no finite local gain at the proven level (its bound is above 0.7001): the largest level below with one
    assert r.local_gamma is None and "0.7001" in r.local_gamma_reason
    assert r.local_gamma_at_level is not None and r.local_gamma_level < r.level_proven
    assert r.disturbance_energy == pytest.approx(2 * r.local_gamma_level / r.local_gamma_at_level ** 2)
    curve = [p["gamma"] for p in r.local_gamma_curve if p["gamma"] is not None]
    assert curve == sorted(curve) and curve[0] >= r.gamma_theorem2 * (1 - 1e-9)


def test_region_saves_loads_and_its_json_has_the_keys(paper_region, tmp_path):
    from vfcert.sim.roa.analysis import RegionOfAttraction
    d = paper_region.to_dict()
    for k in ("rho_star", "rho_finite_gain", "level_proven", "level_sampled", "binding", "radius_translation_mm",
              "radius_rotation_deg", "local_gamma", "local_gamma_reason", "local_gamma_curve",
              "disturbance_energy", "paper_scenario_inside"):
        assert k in d
    path = paper_region.save(tmp_path / "r.json")
    assert RegionOfAttraction.load(path).to_dict() == d
    (tmp_path / "bad.json").write_text(json.dumps({**d, "extra": 1}))
    with pytest.raises(ValueError, match="unexpected"):
        RegionOfAttraction.load(tmp_path / "bad.json")


@pytest.mark.slow
def test_runs_from_the_proven_boundary_converge_and_never_leave_it(paper_region):
    from vfcert.sim.roa.boundary import simulate_boundary
    s = simulate_boundary(paper_region, N=6, directions=2)
    assert s["converged"] == 6 and s["decreasing"] == 6
    assert s["max_V"] <= paper_region.level_proven * (1 + 1e-6)
    assert all(f >= 1 for f in s["factors"])
    assert all(s["slices"]["proven"]["converged"])


def _cli(*args, cwd=None):
    """``vfcert ARGS`` out of process: the console script, its imports and exit code."""
    return subprocess.run([sys.executable, "-m", "vfcert", *args], capture_output=True, text=True, cwd=cwd)


def _main(*args):
    """``vfcert ARGS`` in this process: the same ``main()`` the console script runs, its output captured, with the
    per-pose proof cache warm (out of process, each call re-proves the reference pose from scratch)."""
    import contextlib
    import io
    from types import SimpleNamespace
    from vfcert.commands import main
    import warnings
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse's refusal of an option's value: the console script's exit code
            code = exc.code
    # a warning is a line on the console's stderr: counted here as the console would show it
    shown = "".join(warnings.formatwarning(w.message, w.category, w.filename, w.lineno) for w in caught)
    return SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue() + shown)


def test_cli_roa_bad_input_is_one_line_exit_2(tmp_path):
    (tmp_path / "f.csv").write_text("0,0,0\n0.1,0,0\n")
    (tmp_path / "init.json").write_text('{"p_ec": [1, 2]}')
    for args in (["--image-size", "0", "480"], ["--image-size", "nan", "480"], ["--focal-length", "-800"],
                 ["--min-depth", "inf"], ["--pd", "0.5", "0", "0.5"], ["--features", str(tmp_path / "f.csv")],
                 ["--init", str(tmp_path / "init.json")], ["--samples", "3"]):
        r = _main("roa", "--kc", "24", "--ke", "2.4", *args)
        assert r.returncode == 2, (args, r.stderr)
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, (args, r.stderr)


def test_cli_roa_json_and_reload(tmp_path):
    (tmp_path / "init.json").write_text('{"p_ee": [0.001, 0, 0]}')
    r = _cli("roa", "--kc", "72", "--ke", "24", "--samples", "500", "--json", "--out", str(tmp_path / "r.json"),
             "--init", str(tmp_path / "init.json"))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["rho_star"] == pytest.approx(0.8444, abs=1e-4)
    assert d["init"]["inside"] is True and d["init"]["V0"] == pytest.approx(5e-7)
    assert d["frame"] is None and d["continuous"] is None  # a camera's region: tests/test_roa_camera.py
    again = _cli("roa", "--load", str(tmp_path / "r.json"), "--json")
    assert json.loads(again.stdout) == d
    table = _cli("roa", "--load", str(tmp_path / "r.json"))
    assert "sampled, not proven" in table.stdout and "proven level c" in table.stdout


@pytest.fixture(scope="module")
def roa_gain_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("roa") / "g.json"
    r = _main("roa", "--kc", "24", "--ke", "2.4", "--samples", "300", "--write-gains", str(out))
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.parametrize("ext", ["json", "yaml", "csv", "npz", "mat"])
def test_a_gain_file_carries_the_record_in_every_format(roa_gain_file, tmp_path, ext):
    from vfcert.certify.files.gainset import GainSet
    gs = GainSet.load(roa_gain_file)
    assert gs.real_loop["level"] > 0
    path = gs.save(tmp_path / f"g.{ext}")
    r = _main("check", path)
    assert r.returncode == 0 and "region of attraction" in r.stdout and "re-verified" in r.stdout, r.stderr
    assert GainSet.load(path).real_loop == gs.real_loop


def _forge(content, edit):
    import copy
    from vfcert.certify.files.gainset import canonical_sha256
    c = copy.deepcopy(content)
    edit(c["real_loop"])
    c["sha256"] = canonical_sha256(c)
    return c


FORGERIES = {
    "level doubled": lambda r: r.update(level=2 * r["level"]),
    "level halved (not the proven one)": lambda r: r.update(level=r["level"] / 2),
    "rho below the bound": lambda r: r.update(rho=0.5 * r["rho"]),
    "rho* raised": lambda r: r.update(rho_star=1.5 * r["rho_star"]),
    "tau that fails": lambda r: r.update(tau=1e-6),
    "larger image": lambda r: r["camera"].update(image_size=[1280, 960]),
    "other features": lambda r: r["camera"]["features"][0].__setitem__(0, -0.2),
    "status": lambda r: r.update(status="proven for every camera"),
    "binding": lambda r: r.update(binding="image"),
    "extra key": lambda r: r.update(note="trust me"),
    "n_bound edited": lambda r: r["n_bound"].update(pinv_norm=1.0),
    "a string": lambda r: r.update(level="0.1"),
}


def test_a_forged_record_is_refused_out_of_process_with_a_cold_cache(roa_gain_file, tmp_path):
    # the console script, re-proving the pose from scratch (in process the per-pose cache is warm)
    content = json.loads(roa_gain_file.read_text())
    (tmp_path / "f.json").write_text(json.dumps(_forge(content, FORGERIES["level doubled"])))
    r = _cli("check", str(tmp_path / "f.json"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert _cli("check", str(roa_gain_file)).returncode == 0


@pytest.mark.parametrize("name", list(FORGERIES))
def test_a_forged_record_is_refused(roa_gain_file, tmp_path, name):
    from vfcert.errors import GainFileError
    from vfcert.certify.files.gainset import GainSet
    content = json.loads(roa_gain_file.read_text())
    forged = _forge(content, FORGERIES[name])
    with pytest.raises(GainFileError):
        GainSet.from_dict(forged, "forged")
    (tmp_path / "f.json").write_text(json.dumps(forged))
    r = _main("check", str(tmp_path / "f.json"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1, (name, r.stderr)
