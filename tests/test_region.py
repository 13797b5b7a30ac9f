"""A region of reference positions: Theorem 2 and F_min exactly from the vertices, region designs."""

import json

import numpy as np
import pytest

import vfcert
from vfcert.certify import K, gamma_theorem2
from vfcert.certify.region.polytope import box_region, certify_region, polytope_region
from vfcert.certify.design.region import region_design
from vfcert.certify.sampled.bracket import Camera, min_frame_rate
from vfcert.commands import main
from vfcert.errors import GainFileError, InvalidInputError, NotCertifiableError

I6 = np.eye(6)
BOX = [-0.5, 0.5, -0.5, 0.5, 0.5, 2.0]


def _interior(rng, box, n):
    return np.column_stack([rng.uniform(box[0], box[1], n), rng.uniform(box[2], box[3], n),
                            rng.uniform(box[4], box[5], n)])


@pytest.mark.parametrize("seed", range(6))
def test_region_gamma_is_the_largest_vertex_gamma_and_no_interior_point_exceeds_it(seed):
    rng = np.random.default_rng(seed)
    Kc = np.diag(rng.uniform(20, 100, 6))
    Ke = np.diag(np.r_[rng.uniform(2, 30, 3), np.full(3, rng.uniform(2, 30))])
    lo = np.r_[rng.uniform(-0.6, 0.2, 2), rng.uniform(0.4, 1.2)]
    box = [lo[0], lo[0] + rng.uniform(0, 0.5), lo[1], lo[1] + rng.uniform(0, 0.5), lo[2], lo[2] + rng.uniform(0, 1)]
    rc = certify_region(Kc, Ke, box_region(box))
    vertex_max = max(gamma_theorem2(Kc, Ke, v) for v in box_region(box).vertices)
    assert rc.exact == pytest.approx(vertex_max, rel=1e-12) and rc.gamma_theorem2 >= vertex_max
    assert rc.gamma_theorem2 <= vertex_max * (1 + 1e-9)
    inside = [gamma_theorem2(Kc, Ke, p) for p in _interior(rng, box, 300)]
    assert max(inside) <= rc.exact * (1 + 1e-12)
    # F_min: the worst vertex, and no interior point needs more
    fmin = rc.min_frame_rate[1]["F_min"]
    assert max(min_frame_rate(K(Kc, Ke, p), 1) for p in _interior(rng, box, 300)) <= fmin * (1 + 1e-12)
    # both sides: P >= 0 at every vertex at the printed gamma, and not just below it at the worst one
    from vfcert.certify.model import P
    assert all(np.linalg.eigvalsh(P(Kc, Ke, v, rc.gamma_theorem2))[0] >= 0 for v in box_region(box).vertices)
    assert np.linalg.eigvalsh(P(Kc, Ke, rc.vertex, rc.gamma_theorem2 * (1 - 1e-6)))[0] < 0


def test_a_region_design_holds_inside_and_at_its_vertices():
    rng = np.random.default_rng(1)
    region = box_region(BOX)
    limits = vfcert.Limits(kc_max=100, ke_max=100, rate_max=60)
    d = region_design(region, "diagonal", limits)
    Kc, Ke = d.certificate.K_c, d.certificate.K_e
    inside = max(gamma_theorem2(Kc, Ke, p) for p in _interior(rng, BOX, 1000))
    assert inside <= d.gamma * (1 + 1e-12)
    assert all(np.linalg.eigvalsh(K(Kc, Ke, v))[-1] <= 60 * (1 + 1e-6) for v in region.vertices)
    # with limits that do not depend on p_d (a budget), the design for the centre alone is feasible
    # for the region problem: better at the centre, never better over the region
    budget = vfcert.Limits(kc_max=100, ke_max=100, budget=300)
    d = region_design(region, "diagonal", budget)
    point = vfcert.design(region.center, "diagonal", budget)
    assert point.gamma <= gamma_theorem2(d.certificate.K_c, d.certificate.K_e, region.center) * (1 + 1e-6)
    assert certify_region(point.certificate.K_c, point.certificate.K_e, region).gamma_theorem2 >= d.gamma * (1 - 1e-6)


def test_region_gain_file_round_trips_and_edits_are_refused(tmp_path, capsys):
    from vfcert.certify.files.gainset import canonical_sha256
    out = tmp_path / "g.json"
    assert main(["design", "--region", *map(str, BOX), "--kc-max", "100", "--ke-max", "100", "--structure",
                 "diagonal", "--frame-rate", "30", "--delay", "1", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["region"] == {"box": BOX} and res["gamma_theorem2_region"] > 0
    assert main(["check", str(out)]) == 0
    capsys.readouterr()
    content = json.loads(out.read_text())
    for edit in (lambda c: c["region"].__setitem__("gamma_theorem2", c["region"]["gamma_theorem2"] * 0.9),
                 lambda c: c["region"].__setitem__("box", [-0.6, 0.6, -0.5, 0.5, 0.5, 2.0]),
                 lambda c: c["region"].__setitem__("vertex", [0.5, 0.5, 0.5]),
                 lambda c: c["region"]["min_frame_rate"].__setitem__("1", 1.0)):
        bad = json.loads(json.dumps(content))
        edit(bad)
        bad["sha256"] = canonical_sha256(bad)
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(GainFileError, match="region"):
            vfcert.GainSet.load(tmp_path / "bad.json")


@pytest.mark.parametrize("argv,msg", [
    (["--region", "0", "1", "0", "1", "-1", "2"], "reaches the camera"),
    (["--region", "1", "0", "0", "1", "1", "2"], "inverted"),
    (["--region", "0", "1", "0", "1", "1", "nan"], "finite"),
])
def test_bad_regions_are_refused_in_one_line(argv, msg, capsys):
    code = None
    try:
        code = main(["gamma", *argv, "--kc", "24", "--ke", "2.4"])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and msg in err and err.count("\n") == 1


def test_bad_polytopes_are_refused():
    with pytest.raises(InvalidInputError, match="degenerate"):
        polytope_region([[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]])
    with pytest.raises(InvalidInputError, match="not convex"):
        polytope_region([[0, 0, 1], [1, 0, 1], [0, 1, 1], [0, 0, 2], [0.1, 0.1, 1.1]])
    with pytest.raises(InvalidInputError, match="camera"):
        polytope_region([[0, 0, 1], [1, 0, 1], [0, 1, 1], [0, 0, -2]])
    tetra = polytope_region([[0, 0, 1], [0.5, 0, 1], [0, 0.5, 1], [0, 0, 1.5]])
    assert len(tetra.vertices) == 4


def test_a_vertex_without_a_finite_gamma_is_named():
    with pytest.raises(NotCertifiableError, match="vertex"):
        certify_region(0.6 * I6, 2.4 * I6, box_region([0, 0.1, 0, 0.1, 0.5, 3.0]))
