"""vfcert roa --curve: the proven local gamma against the radius, of the given gains and of the real-loop design."""

import json
import math

import numpy as np
import pytest

from vfcert.camera import grid_features
from vfcert.certify.model import E0, K
from vfcert.certify.noise import E_n
from vfcert.certify.realloop.lmi import local_gain_matrix
from vfcert.certify.realloop.proof import n_ratio_bound
from vfcert.commands import main
from vfcert.sim.roa.curve import gamma_curve, rate_limits

PD = np.array([0.0, 0.0, 1.0])
CAMERA = {"focal_length": 800.0, "image_size": [640.0, 480.0], "min_depth": 0.1, "features": grid_features().tolist()}


@pytest.fixture(scope="module")
def curve():
    Kc, Ke = 24 * np.eye(6), 2.4 * np.eye(6)
    return Kc, Ke, gamma_curve(Kc, Ke, PD, np.eye(3), CAMERA, points=6)


def test_each_point_is_proven_and_the_design_is_never_worse_than_gains_within_its_limits(curve):
    Kc, Ke, cur = curve
    assert rate_limits(Kc, Ke, PD).rate_max == pytest.approx(np.linalg.eigvalsh(K(Kc, Ke, PD))[-1], rel=1e-8)
    Km, En = K(Kc, Ke, PD), E_n(Ke)
    finite = 0
    for p in cur["points"]:
        assert p["rho"] == n_ratio_bound(p["level"], PD, np.eye(3), grid_features()).ratio
        assert p["radius_mm"] == pytest.approx(1000 * math.sqrt(2 * p["level"]), rel=1e-12)
        if p["gamma_gains"] is not None:
            finite += 1
            # 24/2.4 is within the design's limits (gains <= 100, its own rate): the optimum is no worse
            assert p["gamma_design"] is not None and p["gamma_design"] <= p["gamma_gains"] * (1 + 1e-6)
            # the gains' gamma passes the eigenvalue check at its multiplier, and no multiplier passes a hair below it
            t = p["gamma_gains_tau"]
            assert np.linalg.eigvalsh(local_gain_matrix(Km, E0(), En, p["rho"], t, p["gamma_gains"]))[0] >= 0
            taus = np.logspace(-6, 6, 2001)
            below = [np.linalg.eigvalsh(local_gain_matrix(Km, E0(), En, p["rho"], t, p["gamma_gains"] * 0.99))[0]
                     >= 0 for t in taus]
            assert not any(below)
    assert 0 < finite < len(cur["points"])  # finite near the reference, not up to the image
    assert cur["points"][-1]["gamma_design"] is None  # today's bound: no gains have one near the image


@pytest.mark.slow
def test_cli_curve_json_png_and_load(tmp_path, capsys):
    png, saved = tmp_path / "c.png", tmp_path / "r.json"
    assert main(["roa", "--kc", "24", "--ke", "2.4", "--samples", "200", "--curve", str(png), "--out", str(saved),
                 "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["curve"]["points"]) == 12 and png.read_bytes()[:4] == b"\x89PNG"
    png.unlink()
    assert main(["roa", "--load", str(saved), "--curve", str(png)]) == 0
    table = capsys.readouterr().out
    assert png.exists() and "proven local gamma against the radius" in table
    plain = tmp_path / "plain.json"
    d = json.loads(saved.read_text())
    d["curve"] = None  # a result computed without --curve
    plain.write_text(json.dumps(d))
    assert main(["roa", "--load", str(plain), "--curve", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no curve" in err and not (tmp_path / "x.png").exists()


def test_the_curve_is_refused_on_a_camera_it_does_not_cover(tmp_path, capsys):
    # the curve is of the continuous loop: beside --frame-rate it would be read as the camera loop's
    from vfcert.commands import main
    code = main(["roa", "--kc", "24", "--ke", "2.4", "--frame-rate", "200", "--curve", str(tmp_path / "c.png")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--curve is the continuous loop's" in err
    assert not list(tmp_path.iterdir())
