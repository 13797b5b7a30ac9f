"""Gain schedules: the leaves tile the region, each leaf verifies independently, nothing is hidden."""

import itertools
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import vfcert
from vfcert.certify import gamma_theorem2
from vfcert.certify.design.gains import design
from vfcert.certify.model import K
from vfcert.certify.sampled.bracket import Camera
from vfcert.certify.region.schedule import Schedule, run_schedule, schedule_spec, split_box
from vfcert.commands import main
from vfcert.errors import InvalidInputError, NotCertifiableError

pytest.importorskip("pyarrow")

BOX = [-0.5, 0.5, -0.5, 0.5, 0.5, 2.0]
LIMITS = vfcert.Limits(kc_max=100, ke_max=100)
SPEC = schedule_spec(BOX, 1.0, "diagonal", LIMITS, 30.0, 1, max_depth=1)
RATE_BOUND = 0.8 * 1.0 * 30.0  # mu c_1 F


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sched") / "s"
    ds, summary = run_schedule(str(folder), SPEC, workers=1, progress=False)
    return str(folder), ds, summary, sorted(ds.all_rows(), key=lambda r: r["row"])


def _box(r):
    return [r[k] for k in ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")]


def _volume(b):
    return max(b[1] - b[0], 0) * max(b[3] - b[2], 0) * max(b[5] - b[4], 0)


def test_the_leaves_tile_the_region(built):
    _, _, summary, rows = built
    assert summary["leaves"] == len(rows) == 8 and summary["boxes"] == 9  # the root failed and split once
    boxes = [_box(r) for r in rows]
    assert sum(_volume(b) for b in boxes) == pytest.approx(_volume(BOX), rel=1e-12)
    for a, b in itertools.combinations(boxes, 2):  # no overlap: they share at most a face
        inter = [max(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), min(a[3], b[3]), max(a[4], b[4]), min(a[5], b[5])]
        assert _volume(inter) == 0
    for b in boxes:
        assert all(BOX[2 * i] <= b[2 * i] < b[2 * i + 1] <= BOX[2 * i + 1] for i in range(3))


def test_every_certified_leaf_verifies_at_its_vertices_independently(built):
    _, _, summary, rows = built
    certified = [r for r in rows if r["certified"]]
    assert 0 < len(certified) < len(rows)  # the target splits the region: no single set meets it
    for r in certified:
        Kc, Ke = np.array(r["K_c"]), np.array(r["K_e"])
        b = _box(r)
        gammas = [gamma_theorem2(Kc, Ke, np.array(v)) for v in itertools.product(b[0:2], b[2:4], b[4:6])]
        assert max(gammas) <= 1.0 and max(gammas) == pytest.approx(r["gamma_theorem2_region"], rel=1e-9)
        for v in itertools.product(b[0:2], b[2:4], b[4:6]):
            assert np.linalg.eigvalsh(K(Kc, Ke, np.array(v)))[-1] <= RATE_BOUND * (1 + 1e-6)
        # and at random interior points (the vertex theorem): no larger gamma inside
        rng = np.random.default_rng(r["row"])
        for p in rng.uniform([b[0], b[2], b[4]], [b[1], b[3], b[5]], size=(50, 3)):
            assert gamma_theorem2(Kc, Ke, p) <= r["gamma_theorem2_region"] * (1 + 1e-12)


def test_uncertifiable_leaves_are_rows_with_a_reason_that_holds(built):
    _, _, summary, rows = built
    bad = [r for r in rows if not r["certified"]]
    assert summary["uncertifiable"] == len(bad) and [u["row"] for u in summary["uncertifiable_rows"]] == \
        [r["row"] for r in bad]
    for r in bad:
        assert "proven" in r["status"] or "not proven" in r["status"]
        if "proven for this box" in r["status"]:  # the named vertex: the best point design is above G
            g = design(r["gamma_vertex"], "diagonal", LIMITS, camera=Camera(30, 1)).gamma
            assert g > 1.0


def test_check_export_and_gains_at(built, tmp_path, capsys):
    folder, _, _, rows = built
    good = next(r["row"] for r in rows if r["certified"])
    bad = next(r["row"] for r in rows if not r["certified"])
    assert main(["check", folder, "--row", str(good), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["region"] == {"box": _box(rows[good])} and out["gamma_theorem2_region"] <= 1.0
    assert main(["export", folder, "--row", str(good), "--out", str(tmp_path / "g.yaml")]) == 0
    g = vfcert.GainSet.load(tmp_path / "g.yaml")
    assert g.region.region.box == tuple(_box(rows[good])) and g.camera["frame_rate"] == 30.0
    assert main(["check", folder, "--row", str(bad)]) == 2
    assert "not a certified leaf" in capsys.readouterr().err
    centre = [(rows[good]["xmin"] + rows[good]["xmax"]) / 2, (rows[good]["ymin"] + rows[good]["ymax"]) / 2,
              (rows[good]["zmin"] + rows[good]["zmax"]) / 2]
    sg = vfcert.schedule.gains_at(centre, folder)
    assert sg.row == good and np.array_equal(sg.K_c, np.array(rows[good]["K_c"]))
    with pytest.raises(NotCertifiableError, match="lies in leaf"):
        Schedule(folder).gains_at([(rows[bad]["xmin"] + rows[bad]["xmax"]) / 2, (rows[bad]["ymin"] + rows[bad]["ymax"]) / 2,
                                   (rows[bad]["zmin"] + rows[bad]["zmax"]) / 2])
    with pytest.raises(InvalidInputError, match="outside"):
        vfcert.schedule.gains_at([0, 0, 3.0], folder)


def test_resume_and_a_different_spec(built):
    folder, ds, summary, rows = built
    again, s2 = run_schedule(folder, SPEC, workers=1, progress=False)
    assert s2["leaves"] == summary["leaves"] and sorted(again.all_rows(), key=lambda r: r["row"]) == rows
    with pytest.raises(InvalidInputError, match="different"):
        run_schedule(folder, schedule_spec(BOX, 1.1, "diagonal", LIMITS, 30.0, 1, max_depth=1), progress=False)


def test_a_degenerate_axis_is_not_split():
    assert len(split_box([0, 1, 0, 0, 1, 2])) == 4
    assert split_box([0, 1, 0, 0, 1, 2])[0] == [0, 0.5, 0, 0, 1, 1.5]


@pytest.mark.parametrize("argv,msg", [
    (["--region", "0.5", "-0.5", "0", "0", "1", "2", "--target-gamma", "1"], "inverted"),
    (["--region", "0", "0", "0", "0", "0", "2", "--target-gamma", "1"], "zmin"),
    (["--region", "0", "0", "0", "0", "1", "2", "--target-gamma", "0"], "target-gamma"),
    (["--region", "0", "0", "0", "0", "1", "2", "--target-gamma", "1", "--max-depth", "7"], "hours"),
    (["--region", "0", "0", "0", "0", "1", "nan", "--target-gamma", "1"], "finite"),
])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, argv, msg):
    proc = subprocess.run([sys.executable, "-m", "vfcert", "schedule", *argv, "--kc-max", "100", "--ke-max", "100",
                           "--out", str(tmp_path / "s")], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and msg in proc.stderr and "Traceback" not in proc.stderr
    assert not os.path.exists(tmp_path / "s")


@pytest.mark.slow
def test_two_workers_give_the_same_schedule(built, tmp_path):
    _, _, _, rows = built
    ds, _ = run_schedule(str(tmp_path / "s2"), SPEC, workers=2, progress=False)
    assert sorted(ds.all_rows(), key=lambda r: r["row"]) == rows


def test_a_reference_moving_across_leaves(built):
    from vfcert.sim.schedule_run import simulate_schedule
    folder, _, _, rows = built
    centres = [[(r["xmin"] + r["xmax"]) / 2, (r["ymin"] + r["ymax"]) / 2, (r["zmin"] + r["zmax"]) / 2]
               for r in rows if r["certified"]][:3]
    res = simulate_schedule(folder, centres, segment_duration=2.0, scenario="paper")
    assert res.holds and len(res.segments) == len(centres) and all(s["status"] == "ok" for s in res.segments)
    assert all(s["gamma_theorem2_at_p_d"] <= s["gamma_leaf"] <= 1.0 for s in res.segments)
    for a, b, (p0, p1) in zip(res.runs, res.runs[1:], zip(centres, centres[1:])):
        # the state carries over: e_e is continuous, e_c jumps by the change of reference
        assert b.series["e_e"][0] == pytest.approx(a.series["e_e"][-1], abs=1e-12)
        assert b.series["e_c"][0][:3] - a.series["e_c"][-1][:3] == pytest.approx(np.subtract(p0, p1), abs=1e-12)


def test_a_killed_schedule_resumes_from_its_levels(built, tmp_path):
    import shutil
    folder, _, _, rows = built
    copy = tmp_path / "s"
    shutil.copytree(folder, copy)
    # a kill after the levels, before the leaves were written: the final dataset is missing
    for f in os.listdir(copy):
        if f != "_work":
            os.remove(copy / f)
    # and one chunk of the last level was lost with it
    level = copy / "_work" / "level-1"
    os.remove(level / sorted(f for f in os.listdir(level) if f.startswith("chunk-"))[0])
    ds, summary = run_schedule(str(copy), SPEC, workers=1, progress=False)
    assert summary["complete"] and sorted(ds.all_rows(), key=lambda r: r["row"]) == rows
    import pandas as pd
    assert len(pd.read_parquet(copy)) == len(rows)  # the levels under _work/ are not read as rows
