"""The package as a Python user meets it: namespace, notebook API, exports, schemas, the wheel."""

import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

import vfcert
from vfcert.errors import GainFileError, InvalidInputError

PD = [0.0, 0.0, 1.0]


def test_top_level_api_and_version():
    # the paper's gain set given as the command line gives it: scalars
    c = vfcert.certify_gains(24, 2.4, PD)
    assert c.gamma_theorem2 == pytest.approx(0.6020290852, abs=5e-11)
    assert vfcert.__version__.count(".") == 2
    for name in ("certify_gains", "design", "Limits", "GainSet", "simulate", "SCENARIOS",
                 "run_study", "render_html", "render_pdf"):
        assert name in dir(vfcert) and getattr(vfcert, name) is not None
    with pytest.raises(AttributeError):
        vfcert.no_such_name


def test_gain_forms_agree():
    a = vfcert.certify_gains(24, 2.4, PD, tight=False)
    b = vfcert.certify_gains([24] * 6, [2.4] * 6, PD, tight=False)
    c = vfcert.certify_gains(24 * np.eye(6), 2.4 * np.eye(6), PD, tight=False)
    assert a.gamma_theorem2 == b.gamma_theorem2 == c.gamma_theorem2


@pytest.mark.parametrize("bad,msg", [(np.eye(6) * (24 + 1j), "complex"), ("24", "real numbers"),
                                     ([1, 2, 3], r"shape \(6, 6\)")])
def test_gains_refused(bad, msg):
    with pytest.raises(InvalidInputError, match=msg):
        vfcert.certify_gains(bad, 2.4, PD)


def test_limits_accept_numpy_scalars_and_refuse_unknown_fields():
    lim = vfcert.Limits(kc_max=np.float64(100), ke_max=np.int64(100))
    assert lim.kc_max == 100.0 and type(lim.kc_max) is float
    with pytest.raises(InvalidInputError, match="unknown limit"):
        vfcert.Limits.from_dict({"kc_max": 1, "bogus": 2})


def test_short_reprs():
    c = vfcert.certify_gains(24, 2.4, PD)
    assert "\n" not in repr(c) and "0.6020290852" in repr(c) and "<table>" in c._repr_html_()
    d = vfcert.design(PD, "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
    assert "gamma_theorem2=0.60202908" in repr(d) and len(repr(d)) < 250


def test_design_save_and_load_every_format(tmp_path):
    yaml = pytest.importorskip("yaml")
    from scipy.io import loadmat
    d = vfcert.design(PD, "diagonal", vfcert.Limits(kc_max=100, ke_max=100, rate_max=60))
    for ext in (".json", ".yaml", ".mat", ".npz", ".csv"):
        d.save(tmp_path / f"g{ext}")
    js = json.loads((tmp_path / "g.json").read_text())
    for name in ("K_c", "K_e"):
        ref = np.array(js[name])
        params = yaml.safe_load((tmp_path / "g.yaml").read_text())["/**"]["ros__parameters"]["vfcert"]
        assert np.abs(np.array(params[name]).reshape(6, 6) - ref).max() <= 1e-15 * np.abs(ref).max()
        assert np.abs(loadmat(tmp_path / "g.mat")[name] - ref).max() <= 1e-15 * np.abs(ref).max()
    for ext in (".json", ".yaml", ".mat", ".npz", ".csv"):
        g = vfcert.GainSet.load(tmp_path / f"g{ext}")
        assert g.certificate.gamma_tight == js["bounds"]["tight"]["gamma"]
    import csv
    rows = list(csv.reader(open(tmp_path / "g.csv", newline="")))
    assert len({len(r) for r in rows}) == 1  # rectangular
    # save_gainset takes a design, a certificate or a gain set
    vfcert.save_gainset(tmp_path / "c.json", d.certificate)
    vfcert.save_gainset(tmp_path / "d.json", d)
    with pytest.raises(InvalidInputError, match="unknown file type"):
        d.save(tmp_path / "g.txt")


def test_yaml_floats_keep_their_type(tmp_path):
    yaml = pytest.importorskip("yaml")
    from vfcert.certify.files.formats import _yaml_float
    for x in (1e-05, 24.0, 1e300, -3.5e-7, 0.1, 100.0):
        assert yaml.safe_load(_yaml_float(x)) == x


def test_edited_embedded_certificate_is_refused(tmp_path):
    d = vfcert.design(PD, "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
    d.save(tmp_path / "g.yaml")
    lines = (tmp_path / "g.yaml").read_text().splitlines()
    i = next(i for i, line in enumerate(lines) if line.strip().startswith("K_c:"))
    lines[i] = lines[i].replace("[", "[1", 1)  # the controller's matrix, not the embedded JSON
    (tmp_path / "g.yaml").write_text("\n".join(lines) + "\n")
    pytest.importorskip("yaml")
    with pytest.raises(GainFileError, match="not what the embedded certificate gives"):
        vfcert.GainSet.load(tmp_path / "g.yaml")


def test_gainset_and_study_files_match_their_schemas(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    from vfcert.io import schema
    d = vfcert.design(PD, "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
    d.save(tmp_path / "g.json")
    content = json.loads((tmp_path / "g.json").read_text())
    jsonschema.validate(content, schema("gainset"))
    bad = json.loads(json.dumps(content))
    bad["bounds"]["theorem2"]["gamma"] = "0.6"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema("gainset"))
    # a re-hashed file with a mistyped or null gamma is refused naming the field, not with a TypeError
    from vfcert.certify.files.gainset import canonical_sha256
    for value, msg in (("0.6", "bounds/theorem2/gamma"), (None, "bounds.theorem2: status 'verified' without")):
        bad["bounds"]["theorem2"]["gamma"] = value
        bad["sha256"] = canonical_sha256(bad)
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(GainFileError, match=msg):
            vfcert.GainSet.load(tmp_path / "bad.json")


def test_lie_log_against_scipy_near_pi_and_zero():
    from scipy.spatial.transform import Rotation
    from vfcert.lie import exp, log
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([np.pi - np.logspace(-9, -1, 100), np.logspace(-10, -1, 100)])
    w = axes * angles[:, None]
    R = Rotation.from_rotvec(w).as_matrix()
    assert np.abs(exp(w) - R).max() < 1e-12
    ours = log(R)
    ref = Rotation.from_matrix(R).as_rotvec()
    # near pi, w and -w describe almost the same rotation: compare the rotations too
    assert np.abs(exp(ours) - R).max() < 1e-9
    assert np.abs(ours - ref).max() < 1e-6
    with pytest.raises(InvalidInputError, match=r"\(\.\.\., 3, 3\)"):
        log(np.eye(4))


def test_gamma_linear_closed_form_matches_python_control():
    pytest.importorskip("slycot")
    import control
    from vfcert.certify.certificate import gamma_linear, linearised_system
    rng = np.random.default_rng(0)
    for _ in range(5):
        kc, ke = rng.uniform(1, 50, 6), rng.uniform(1, 50, 3)
        Kc, Ke = np.diag(kc), np.diag(np.r_[ke, [ke[0]] * 3])
        from vfcert.certify import K
        Km = K(Kc, Ke, [0.1, -0.2, 1.3])
        assert gamma_linear(Km) == pytest.approx(float(control.norm(linearised_system(Km), "inf")), rel=1e-6)


def test_simulate_defaults_pandas_and_plot_keep_the_backend():
    import matplotlib
    backend = matplotlib.get_backend()
    run = vfcert.simulate(24, 2.4, config=vfcert.LoopConfig(step=8e-3))  # paper scenario by default
    assert run.ok and run.params["scenario"]["name"] == "paper"
    ax = run.plot()
    assert ax.figure is not None and ax.get_ylabel() == "‖e‖ [m, rad]"
    ax2 = vfcert.certify_gains(24, 2.4, PD).plot_sigma()
    assert ax2.figure is not ax.figure and len(ax.lines) == 1  # new axes: the run's figure is left as it was
    assert matplotlib.get_backend() == backend
    pd = pytest.importorskip("pandas")
    df = run.to_pandas()
    assert isinstance(df, pd.DataFrame) and df.index.name == "t"
    for col, unit in (("e_c_x", "m"), ("e_e_wz", "rad"), ("u_c_x", "m/s"), ("V_wo_wy", "rad/s"),
                      ("int_e2", "(m^2 + rad^2) s"), ("storage_phi_ee", "1"), ("f9_y", "px"), ("cond", "1")):
        assert col in df.columns and df.attrs["units"][col] == unit, col
    assert set(df.attrs["units"]) == set(df.columns) | {"t"} and not any(c.endswith("_px") for c in df.columns)
    back = vfcert.SimResult.from_dict(json.loads(json.dumps(run.to_dict(), allow_nan=False)))
    assert np.array_equal(back.t, run.t) and back.summary == run.to_dict()["summary"]


def test_cli_version_and_module_help():
    out = subprocess.run([sys.executable, "-m", "vfcert", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == f"vfcert {vfcert.__version__}"
    for sub in ("gamma", "design", "check", "sweep", "simulate", "report"):
        h = subprocess.run([sys.executable, "-m", "vfcert", sub, "--help"], capture_output=True, text=True)
        assert h.returncode == 0 and "example" in h.stdout
    # every option has a help text
    from vfcert.commands import build_parser
    parser = build_parser()
    for action in parser._subparsers._group_actions[0].choices.values():
        for opt in action._actions:
            assert opt.help, f"{action.prog} {opt.option_strings} has no help"


def test_design_refuses_an_unknown_extension_before_solving(tmp_path, capsys):
    from vfcert.commands import main
    assert main(["design", "--pd", "0", "0", "1", "--kc-max", "24", "--ke-max", "2.4",
                 "--out", str(tmp_path / "g.txt")]) == 2
    assert "unknown file type" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_built_wheel_installs_one_namespace(tmp_path):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, "-m", "build", "--wheel", "--sdist", "--outdir", str(tmp_path), root],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    wheel = next(tmp_path.glob("*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert "vfcert" in tops and not tops & {"certify", "sim", "reports", "tests"}
    # every package of the source tree is in the wheel (a subpackage missing from the list
    # installs fine in editable mode and fails only from the wheel)
    root_dirs = {"vfcert": "vfcert", "certify": "vfcert/certify", "sim": "vfcert/sim", "reports": "vfcert/reports"}
    for src, dst in root_dirs.items():
        for folder, _, files in os.walk(os.path.join(root, src)):
            for f in files:
                if f.endswith((".py", ".json", ".html")):
                    rel = os.path.relpath(os.path.join(folder, f), os.path.join(root, src))
                    assert f"{dst}/{rel}" in names, f"{dst}/{rel} is not in the wheel"
    assert "vfcert/py.typed" in names
    entry = [n for n in names if n.endswith("entry_points.txt")][0]
    assert "vfcert = vfcert._entry:run" in zipfile.ZipFile(wheel).read(entry).decode()
    internal_note = "DESIGN" + " §"  # the team's notes are never cited by what ships
    with zipfile.ZipFile(wheel) as z:
        for n in names:
            if n.endswith((".py", ".html", ".json")):
                assert internal_note not in z.read(n).decode("utf-8"), n
    import tarfile
    sdist = next(tmp_path.glob("*.tar.gz"))
    members = tarfile.open(sdist).getnames()
    assert any(m.endswith("tests/conftest.py") for m in members)
    assert any(m.endswith("docs/theory.rst") for m in members)


@pytest.mark.slow
def test_example_notebook_runs(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    nb = nbformat.read(os.path.join(root, "docs", "examples", "quickstart.ipynb"), as_version=4)
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
