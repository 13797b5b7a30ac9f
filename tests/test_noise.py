"""The measurement channel: gamma_n at gamma_w for both storages and the joint floor, (52') along runs.

Reference values: an independent computation of the two-channel LMI at p_d = [0, 0, 1] (the
tables below, to the digits printed there), for the paper's gain sets.
"""

import json

import numpy as np
import pytest

import vfcert
from vfcert.certify import K
from vfcert.certify.model import E0
from vfcert.certify.noise import E_n, frontier, noise_floor, noise_gains, two_channel_lmi
from vfcert.errors import NotCertifiableError

PD = [0.0, 0.0, 1.0]
I6 = np.eye(6)
# gamma_w: (paper storage, weighted storage, joint floor); None where no finite gamma_n
TABLE_24 = {0.56: (None, 3.454, 3.454), 0.65: (3.044, 1.749, 1.749), 0.8: (1.792, 1.336, 1.336),
            1.0: (1.506, 1.178, 1.178), 1.5: (1.337, 1.068, 1.068), 3.0: (1.263, 1.020, 1.016)}
TABLE_72 = {0.09: (None, 3.136, 3.136), 0.15: (None, 1.189, 1.185), 0.25: (4.984, 1.093, 1.054),
            0.5: (3.682, 1.066, 1.013)}


@pytest.mark.parametrize("kc,ke,table", [(24, 2.4, TABLE_24), (72, 24, TABLE_72)])
def test_reference_tables(kc, ke, table):
    for gw, (t2, ti, lin) in table.items():
        g = noise_gains(kc, ke, PD, gw)
        for got, want in ((g.theorem2, t2), (g.tight, ti), (g.linear, lin)):
            assert (got is None) == (want is None), (gw, got, want)
            if want is not None:
                assert got == pytest.approx(want, abs=6e-4), (gw, got, want)


def test_identities():
    rng = np.random.default_rng(0)
    for _ in range(20):
        Kc = np.diag(rng.uniform(1, 100, 6))
        Ke = np.diag(np.r_[rng.uniform(1, 50, 3), np.full(3, rng.uniform(1, 50))])
        Km = K(Kc, Ke, [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(0.3, 2)])
        assert np.abs(np.linalg.solve(Km, E_n(Ke)) + E0()).max() <= 1e-12      # K^-1 E_n = -E0
        assert np.abs(E_n(Ke).T @ np.linalg.solve(Km, E_n(Ke)) - Ke).max() <= 1e-12 * np.abs(Ke).max()


@pytest.mark.parametrize("seed", range(5))
def test_both_sides_and_the_order_of_the_bounds(seed):
    rng = np.random.default_rng(seed)
    kc, ke = float(rng.uniform(5, 80)), float(rng.uniform(1, 30))
    pd = [rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(0.5, 1.8)]
    cert = vfcert.certify_gains(kc, ke, pd)
    gw = 1.5 * cert.gamma_tight
    g = noise_gains(kc, ke, pd, gw)
    Km = K(kc * I6, ke * I6, pd)
    assert g.linear <= g.tight * (1 + 1e-9) and (g.theorem2 is None or g.tight <= g.theorem2 * (1 + 1e-9))
    assert g.linear >= 1.0 - 1e-12  # no gain set gets gamma_n < 1
    for alpha, gn in ((np.ones(4), g.theorem2), (np.array(g.alpha), g.tight)):
        if gn is None:
            continue
        assert np.linalg.eigvalsh(two_channel_lmi(Km, ke * I6, alpha, gw, gn))[0] >= 0
        assert np.linalg.eigvalsh(two_channel_lmi(Km, ke * I6, alpha, gw, gn * (1 - 1e-6)))[0] < 0
    # the floor is a floor: just below it no storage's LMI can hold, at the weighted storage's alpha either
    assert np.linalg.eigvalsh(two_channel_lmi(Km, ke * I6, np.array(g.alpha), gw, g.linear * (1 - 1e-6)))[0] < 0


def test_floor_below_gamma_linear_is_infinite_and_a_coupled_or_anisotropic_ke_is_refused():
    Km = K(24 * I6, 2.4 * I6, PD)
    assert noise_floor(Km, 2.4 * I6, vfcert.gamma_linear(Km) * 0.999) == float("inf")
    with pytest.raises(NotCertifiableError, match="anisotropic"):
        noise_gains(24, np.diag([2, 2, 2, 1, 2, 3.0]), PD, 1.0)


def test_frontier_and_the_cli(capsys):
    from vfcert.commands import main
    points = frontier(24, 2.4, PD)
    assert len(points) == 10 and all(p.tight is not None for p in points)
    gn = [p.tight for p in points]
    assert all(a >= b * (1 - 1e-9) for a, b in zip(gn, gn[1:]))  # gamma_n falls as gamma_w grows
    assert main(["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4", "--gamma-w", "1", "--frontier",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["gamma_n_theorem2"] == pytest.approx(1.506, abs=6e-4) and len(out["frontier"]) == 10
    for key in ("gamma_n_theorem2", "gamma_n_tight", "gamma_n_linear"):
        assert key in out


@pytest.mark.slow
def test_two_channel_bound_holds_along_miscalibrated_runs():
    from vfcert.camera import grid_features
    from vfcert.sim.result import check_l2, check_l2_two_channel
    rng = np.random.default_rng(3)
    f = grid_features()
    for kc, ke in ((24, 2.4), (72, 24)):
        cert = vfcert.certify_gains(kc, ke, PD)
        for _ in range(2):
            cfg = vfcert.LoopConfig(model_features=f + rng.normal(scale=0.003, size=f.shape),
                                    model_focal_length=800 * (1 + rng.uniform(-0.05, 0.05)), step=2e-3)
            run = vfcert.simulate(kc, ke, PD, "static", cfg)
            for kind in ("theorem2", "tight"):
                two = check_l2_two_channel(run, cert, 2 * cert.gamma(kind), kind)
                # (52) spends its budget on the bias; (52') has an input for it
                assert two.holds and two.max_budget_used < check_l2(run, cert, kind).max_budget_used


def test_settling_is_measured_from_the_final_value():
    from vfcert.camera import grid_features
    f = grid_features()
    cfg = vfcert.LoopConfig(model_focal_length=800 * 1.02, model_features=f)
    run = vfcert.simulate(24, 2.4, PD, "paper", cfg)
    assert run.summary["final_error"] > 0.01  # a biased equilibrium, not zero
    assert run.summary["settled"] is True and run.summary["settling_time"] is not None


def test_noise_aware_design_reproduces_the_reference_and_the_weighted_storage_is_never_worse(tmp_path):
    from vfcert.certify.design.noise import noise_design
    limits = vfcert.Limits(kc_max=100, ke_max=100, rate_max=60)
    # reference (diagonal gains <= 100, lambda_max(K) <= 60, paper storage): G -> gamma_w
    for G, gw in ((3.0, 0.455), (2.0, 0.663), (1.5, 0.995), (1.1, 2.690)):
        d = noise_design(PD, G, "diagonal", limits)
        assert d.noise["gamma_w"] == pytest.approx(gw, abs=6e-4) and d.noise["gamma_n"] <= G
        Km = K(d.certificate.K_c, d.certificate.K_e, PD)
        alpha = np.ones(4)
        assert np.linalg.eigvalsh(two_channel_lmi(Km, d.certificate.K_e, alpha, d.noise["gamma_w"], G))[0] >= 0
        assert np.linalg.eigvalsh(two_channel_lmi(Km, d.certificate.K_e, alpha, d.noise["gamma_w"] * (1 - 1e-6),
                                                  G))[0] < 0
    paper = noise_design(PD, 1.5, "diagonal", limits)
    tight = noise_design(PD, 1.5, "diagonal", limits, certificate="tight")
    assert tight.noise["gamma_w"] <= paper.noise["gamma_w"] and tight.noise["gamma_w"] < 0.35
    path = tight.save(tmp_path / "g.json")
    vfcert.GainSet.load(path)
    from vfcert.certify.files.gainset import canonical_sha256
    content = json.loads(open(path).read())
    for key, factor in (("gamma_w", 0.9), ("gamma_n", 1.5)):
        bad = json.loads(json.dumps(content))
        bad["design"]["noise"][key] *= factor
        bad["sha256"] = canonical_sha256(bad)
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(vfcert.GainFileError, match="noise"):
            vfcert.GainSet.load(tmp_path / "bad.json")


def test_a_noise_gain_below_one_is_refused(capsys, tmp_path):
    from vfcert.commands import main
    out = tmp_path / "g.json"
    assert main(["design", "--pd", "0", "0", "1", "--kc-max", "100", "--ke-max", "100", "--noise-gain-max", "0.9",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no gain set gets gamma_n < 1" in err and err.count("\n") == 1 and not out.exists()


def test_noise_design_edges(capsys, tmp_path):
    from vfcert.commands import main
    from vfcert.certify.design.noise import G_CAP, noise_design
    limits = vfcert.Limits(kc_max=100, ke_max=100, rate_max=60)
    # the paper's storage certifies nothing at G = 1.01; the weighted one does (K_c = 22 I, K_e = 2.2 I is one witness)
    with pytest.raises(vfcert.InfeasibleLimitsError, match="--certificate tight also searches"):
        noise_design(PD, 1.01, "diagonal", limits)
    d = noise_design(PD, 1.01, "diagonal", limits, certificate="tight")
    assert d.noise["gamma_n"] <= 1.01 and d.noise["storage"] == "tight" and d.solver["status"] == "optimal"
    Km = K(d.certificate.K_c, d.certificate.K_e, PD)
    assert np.linalg.eigvalsh(two_channel_lmi(Km, d.certificate.K_e, np.array(d.noise["alpha"]), d.noise["gamma_w"],
                                              d.noise["gamma_n"]))[0] >= 0
    # a large G is no constraint: the one-channel design's gamma_w, and gamma_n <= G
    big = [noise_design(PD, G, "diagonal", limits) for G in (1e8, 1e308)]
    assert big[0].noise["gamma_w"] == pytest.approx(0.333, abs=1e-3) and big[0].noise["gamma_n"] <= G_CAP
    assert big[1].noise["gamma_w"] == big[0].noise["gamma_w"] and big[1].noise["noise_gain_max"] == 1e308
    for argv in (["gamma", "--pd", "0", "0", "1", "--kc", "24", "--ke", "2.4", "--gamma-w", "1e-300"],
                 ["gamma", "--region", "-0.5", "0.5", "-0.5", "0.5", "0.5", "2", "--kc", "24", "--ke", "2.4",
                  "--gamma-w", "1"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "internal error" not in err
    assert main(["design", "--pd", "0", "0", "1", "--kc-max", "100", "--ke-max", "100", "--noise-gain-max", "1e308",
                 "--out", str(tmp_path / "g.json")]) == 0
    capsys.readouterr()
    assert main(["check", str(tmp_path / "g.json")]) == 0
