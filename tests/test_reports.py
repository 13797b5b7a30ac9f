"""Reports, tested as a reader would: numbers against the library, figures, PDF text, Chromium."""

import json
import os
import re
import shutil
import subprocess

import numpy as np
from markupsafe import escape
import pytest

from vfcert.certify import certify_gains
from vfcert.reports.fmt import fmt, summary_table
from vfcert.reports.render import render_html, render_pdf
from vfcert.reports.study import Study, run_study
from conftest import PAPER_PD

N_FIGURES = 11


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    study = run_study(progress=False)
    study.save(out / "results.json")
    return study, out, render_html(study, out / "report.html"), render_pdf(study, out / "report.pdf")


def test_numbers_come_from_the_library(built):
    study = built[0]
    for row, (kc, ke) in zip(study.rows[:2], [(24, 2.4), (72, 24)]):
        c = certify_gains(kc * np.eye(6), ke * np.eye(6), PAPER_PD)
        assert row["certificate"]["gamma_theorem2"] == c.gamma_theorem2
        assert row["certificate"]["gamma_tight"] == pytest.approx(c.gamma_tight, rel=1e-6)
        assert row["certificate"]["gamma_linear"] == c.gamma_linear
        assert row["paper"]["l2"]["theorem2"]["holds"]
        assert row["worst"]["ratio_final"] <= c.gamma_tight
    from vfcert.sim.roa.analysis import region_of_attraction
    rl = study.rows[0]["real_loop"]
    assert rl["level_proven"] == region_of_attraction(24, 2.4, samples=1500).level_proven
    assert rl["simulation"]["converged"] == rl["simulation"]["runs"] == 4
    assert rl["simulation"]["max_V"] <= rl["level_proven"] * (1 + 1e-6)
    headers, rows = summary_table(study)
    assert rows[0][1] == fmt(certify_gains(24 * np.eye(6), 2.4 * np.eye(6), PAPER_PD).gamma_theorem2)


@pytest.mark.slow
def test_the_study_is_the_same_on_one_process_and_on_two(built):
    """run_study splits its work over forked helpers (vfcert.parallel): every number as on one process."""
    from vfcert.parallel import default_workers
    one = run_study(progress=False, workers=1).to_dict()
    two = (built[0] if default_workers() == 2 else run_study(progress=False, workers=2)).to_dict()

    def results(d):  # a solver's wall time and the provenance are the run's, not results
        if isinstance(d, dict):
            return {k: results(v) for k, v in d.items() if k != "provenance" and "time" not in k}
        return [results(v) for v in d] if isinstance(d, list) else d
    assert json.dumps(results(one), sort_keys=True) == json.dumps(results(two), sort_keys=True)  # floats by repr


def test_html_is_self_contained_with_every_figure_and_the_table(built):
    study, out, html_path, _ = built
    html = open(html_path, encoding="utf-8").read()
    assert len(re.findall(r'<figure id="fig-[a-z0-9-]+"><svg', html)) == N_FIGURES
    # nothing is fetched: no external src/href/url() (xmlns namespace names are not fetches)
    assert not re.search(r"""(src|href)\s*=\s*["'](https?:|//)|url\(\s*["']?https?:|@import""", html)
    assert "<table" in html and "<script" not in html
    for row in summary_table(study)[1]:
        for cell in row:
            assert f"<td>{escape(cell)}</td>" in html


def test_pdf_pages_and_text(built):
    from pypdf import PdfReader
    study, out, _, pdf_path = built
    reader = PdfReader(pdf_path)
    assert len(reader.pages) == 4 + N_FIGURES + 1  # summary, verdicts, calibration, real loop, figures, provenance
    text = reader.pages[0].extract_text()
    for row in summary_table(study)[1]:
        for cell in row[1:6]:
            assert cell in text, cell
    assert "Provenance" in reader.pages[-1].extract_text()


def test_calibration_table_comes_from_the_analysis(built):
    from vfcert.reports.fmt import calibration_table
    from vfcert.sim.calibration.box import calibration_analysis
    study, out, html_path, pdf_path = built
    headers, rows = calibration_table(study)
    assert len(rows) == len(study.rows) and "verdict over the box (30 Hz, d = 1)" in headers
    last = study.rows[-1]  # the set designed for the study's camera: stable at exact calibration
    a = calibration_analysis(last["certificate"]["K_c"], last["certificate"]["K_e"], PAPER_PD, frame_rate=30, delay=1)
    assert last["calibration"]["verdict"] == a.verdict and last["calibration"]["proven_box"] == a.proven_box
    assert last["calibration"]["worst"] == a.to_dict()["worst"]
    # the paper sets are not stable on a 30 Hz camera even at exact calibration: the zero witness
    assert rows[0][1] == "NOT stable" and rows[0][2].startswith("witness: zero error")
    assert a.verdict in ("unstable", "not_found") and rows[-1][4] != "none"  # a positive box is proven
    html = open(html_path, encoding="utf-8").read()
    assert 'id="calibration-table"' in html and all(f"<td>{escape(c)}</td>" in html for c in rows[-1])
    from pypdf import PdfReader
    assert "Calibration errors" in PdfReader(pdf_path).pages[2].extract_text()
    assert "The real loop" in PdfReader(pdf_path).pages[3].extract_text()


def test_a_schedule_adds_its_figure(built, tmp_path):
    pytest.importorskip("pyarrow")
    import vfcert
    from vfcert.certify.region.schedule import run_schedule, schedule_spec
    from vfcert.commands import main
    study, out, _, _ = built
    spec = schedule_spec([-0.2, 0.2, 0.0, 0.0, 0.8, 1.2], 1.0, "scalar", vfcert.Limits(kc_max=24, ke_max=2.4),
                         max_depth=1)
    run_schedule(str(tmp_path / "s"), spec, workers=1, progress=False)
    assert main(["report", "--load", str(out / "results.json"), "--schedule", str(tmp_path / "s"),
                 "--out", str(tmp_path / "r"), "--quiet"]) == 0
    html = (tmp_path / "r" / "report.html").read_text(encoding="utf-8")
    assert 'id="fig-schedule"' in html and len(re.findall(r'<figure id="fig-', html)) == N_FIGURES + 1
    from pypdf import PdfReader
    text = " ".join(p.extract_text() for p in PdfReader(tmp_path / "r" / "report.pdf").pages)
    assert "schedule" in text.lower()
    again = Study.load(tmp_path / "r" / "results.json")
    assert len(again.params["schedule"]["leaves"]) >= 1


@pytest.mark.slow
def test_a_montecarlo_study_adds_its_table_and_figure_in_html_and_pdf(built, tmp_path):
    # on the installed matplotlib (>= 3.10 refuses a None colour): the figure renders, the table leads with (52')
    pytest.importorskip("pyarrow")
    import vfcert
    from vfcert.commands import main
    from vfcert.sim.montecarlo import montecarlo_spec, run_montecarlo
    from vfcert.reports.fmt import montecarlo_table
    from pypdf import PdfReader
    study, out, _, _ = built
    d = vfcert.design(PAPER_PD, "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
    content = json.loads(open(d.save(tmp_path / "g.json")).read())
    run_montecarlo(str(tmp_path / "mc"), montecarlo_spec(content, 3, duration=2.0), 3, workers=1, progress=False)
    assert main(["report", "--load", str(out / "results.json"), "--montecarlo", str(tmp_path / "mc"),
                 "--out", str(tmp_path / "r"), "--quiet"]) == 0
    html = (tmp_path / "r" / "report.html").read_text(encoding="utf-8")
    assert 'id="fig-montecarlo"' in html and 'id="montecarlo-table"' in html
    again = Study.load(tmp_path / "r" / "results.json")
    headers, rows = montecarlo_table(again)
    names = [r[0] for r in rows]
    assert names.index("(52') held: the certificate's check") < names.index("empirical gain q05 / median / q95 / max")
    assert "did not settle" in names and any("run-length dependent" in n for n in names)
    assert rows[names.index("(52') held: the certificate's check")][1].startswith("3/3")
    text = " ".join(p.extract_text() for p in PdfReader(tmp_path / "r" / "report.pdf").pages)
    assert "Monte-Carlo study mc" in text and "(52') held" in text


@pytest.mark.slow
def test_a_report_of_gain_files_renders_every_figure(tmp_path):
    # --gains: the study of the user's own gain sets, HTML and PDF, every figure
    import vfcert
    from vfcert.commands import main
    from pypdf import PdfReader
    g = vfcert.GainSet.from_certificate(vfcert.certify_gains(30, 3, PAPER_PD)).save(tmp_path / "mine.yaml")
    assert main(["report", "--gains", str(g), "--out", str(tmp_path / "r"), "--quiet"]) == 0
    html = (tmp_path / "r" / "report.html").read_text(encoding="utf-8")
    assert "mine" in html and len(re.findall(r'<figure id="fig-', html)) >= N_FIGURES - 1
    assert len(PdfReader(tmp_path / "r" / "report.pdf").pages) >= 5


def test_the_readmes_table_is_the_default_reports(built):
    # the README shows the default study's summary as docs/make_readme_assets.py prints it
    import sys
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs"))
    from make_readme_assets import markdown_table
    readme = open(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "README.md"),
                  encoding="utf-8").read()
    assert markdown_table(built[0]) in readme


def test_load_rerenders_the_same_table(built, tmp_path):
    study, out, _, _ = built
    again = Study.load(out / "results.json")
    assert summary_table(again) == summary_table(study)
    from vfcert.commands import main
    assert main(["report", "--load", str(out / "results.json"), "--out", str(tmp_path), "--format", "html", "--quiet"]) == 0
    assert (tmp_path / "report.html").exists() and not (tmp_path / "report.pdf").exists()


def test_an_output_that_is_a_file_is_blamed_not_the_input(built, tmp_path, capsys):
    from vfcert.commands import main
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(["report", "--load", str(built[1] / "results.json"), "--out", str(afile), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "it is a file, not a folder" in err and "results.json" not in err


def test_an_output_it_cannot_write_is_refused_before_the_study_runs(tmp_path, capsys, monkeypatch):
    from vfcert.commands import main
    import vfcert.commands.report as report_cli

    def no_study(*args, **kwargs):
        raise AssertionError("the study ran before the output folder was checked")
    monkeypatch.setattr(report_cli, "run_study", no_study)
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out, says in ((tmp_path / "missing" / "r", "does not exist"), (afile, "it is a file, not a folder")):
        assert main(["report", "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert says in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "missing").exists() and afile.read_text() == "x"


def test_report_errors(tmp_path, capsys):
    from vfcert.commands import main
    bad = tmp_path / "r.json"
    bad.write_text("{}")
    assert main(["report", "--load", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "not a vfcert study" in capsys.readouterr().err
    assert main(["report", "--format", "docx", "--out", str(tmp_path / "o")]) == 2


def test_the_report_fits_a_1280_px_page(built, tmp_path):
    from conftest import browser_probe
    got = browser_probe(built[2], tmp_path, 1280)
    assert got["body"] <= got["window"] and got["wide"] == [], got


@pytest.mark.parametrize("width,height", [(1280, 2400), (390, 2400)])  # desktop and phone
def test_html_in_headless_chromium(built, tmp_path, width, height):
    import matplotlib.image as mpimg
    from conftest import chromium
    browser = chromium()
    shot = tmp_path / "shot.png"
    proc = subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={tmp_path / 'profile'}", "--enable-logging=stderr", "--v=0",
         f"--window-size={width},{height}", f"--screenshot={shot}", f"file://{built[2]}"],
        capture_output=True, text=True, timeout=120)
    assert shot.exists(), proc.stderr[-2000:]
    console = [l for l in proc.stderr.splitlines() if "CONSOLE" in l or "Uncaught" in l]
    assert not console, console
    img = mpimg.imread(shot)[..., :3]
    ink = (img.mean(axis=2) < 0.9).mean()
    assert ink > 0.03, f"page looks blank ({ink:.3%} non-white pixels)"


def test_report_folder_is_replaced_as_one_set(built, tmp_path):
    # a re-render replaces the set in one exchange: other files survive, stale members go
    from vfcert.commands import main
    study, out, _, _ = built
    folder = tmp_path / "rep"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    shutil.copy(built[3], folder / "report.pdf")  # a stale PDF of an older vfcert set: it goes
    assert main(["report", "--load", str(out / "results.json"), "--out", str(folder), "--format", "html",
                 "--quiet"]) == 0
    names = sorted(p.name for p in folder.iterdir())
    assert names == [".vfcert-set.json", "notes.txt", "report.html", "results.json"]
    assert (folder / "notes.txt").read_text() == "mine"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".vfcert-")]
    # the user's own report.pdf (not vfcert's) stays on an html-only run
    (folder / "report.pdf").write_text("my own PDF")
    assert main(["report", "--load", str(out / "results.json"), "--out", str(folder), "--format", "html",
                 "--quiet"]) == 0
    assert (folder / "report.pdf").read_text() == "my own PDF"


def test_killed_writer_leaves_the_old_set(built, tmp_path, monkeypatch):
    import vfcert.io as vio
    study, out, _, _ = built
    folder = tmp_path / "rep"
    folder.mkdir()
    (folder / "results.json").write_text("old")

    def dies(path):
        open(path, "w").write("half")
        raise KeyboardInterrupt  # as a kill would, mid-set
    with pytest.raises(KeyboardInterrupt):
        vio.write_set(str(folder), {"results.json": study.save, "report.html": dies})
    assert sorted(p.name for p in folder.iterdir()) == ["results.json"]
    assert (folder / "results.json").read_text() == "old"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".vfcert-")]


def test_the_report_folder_belongs_to_the_user(tmp_path):
    import vfcert.io as vio
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)

    def writes_and_user_meddles(path):
        (target / "mine.txt").write_text("written while vfcert renders")
        open(path, "w").write("new")
    old = os.umask(0o022)
    try:
        vio.write_set(str(link), {"report.html": writes_and_user_meddles, "results.json": lambda p: open(p, "w").write("{}")})
        fresh = tmp_path / "fresh"
        vio.write_set(str(fresh), {"report.html": lambda p: open(p, "w").write("x")})
    finally:
        os.umask(old)
    assert link.is_symlink() and (target / "report.html").read_text() == "new"  # through the link
    assert (target / "mine.txt").read_text() == "written while vfcert renders"
    assert oct(fresh.stat().st_mode & 0o777) == "0o755" and oct((fresh / "report.html").stat().st_mode & 0o777) == "0o644"
    # a killed run's staged files (its random token, old) are cleaned up by a later run; the user's files are not,
    # whatever their names look like, nor a folder beside the report's
    litter = target / f".vfcert-staged-{'ab' * 16}-report.html.tmp"
    litter.write_text("litter")
    os.utime(litter, (0, 0))
    (target / ".vfcert-99999-notes.txt").write_text("mine too")
    (tmp_path / ".vfcert-set-myproject").mkdir()
    (tmp_path / ".vfcert-set-myproject" / "data.txt").write_text("mine")
    os.utime(tmp_path / ".vfcert-set-myproject", (0, 0))
    vio.write_set(str(link), {"report.html": lambda p: open(p, "w").write("again")})
    assert sorted(p.name for p in target.iterdir()) == [".vfcert-99999-notes.txt", ".vfcert-set.json", "mine.txt",
                                                        "report.html", "results.json"]
    assert (tmp_path / ".vfcert-set-myproject" / "data.txt").read_text() == "mine"


def test_a_kill_between_the_renames_is_seen_and_repaired(built, tmp_path, monkeypatch):
    # results.json renamed in, then the process dies before report.html and the index: never taken for a set
    import vfcert.io as vio
    from vfcert.commands import main
    study, out, _, _ = built
    folder = tmp_path / "rep"
    assert main(["report", "--load", str(out / "results.json"), "--out", str(folder), "--format", "html",
                 "--quiet"]) == 0
    old_html = (folder / "report.html").read_bytes()
    other = json.loads((out / "results.json").read_text())
    other["rows"][0]["name"] = "another study's gain set"
    (out / "edited.json").write_text(json.dumps(other))
    real = os.replace
    calls = []

    def dies_after_one(a, b):
        real(a, b)
        if not str(b).endswith(".tmp"):  # a rename of the set into place (staging writes .tmp files)
            calls.append(b)
            if len(calls) == 1:
                raise KeyboardInterrupt  # a kill between two renames
    monkeypatch.setattr(vio.os, "replace", dies_after_one)
    with pytest.raises(KeyboardInterrupt):
        vio.write_set(str(folder), {"results.json": Study.load(out / "edited.json").save,
                                    "report.html": lambda p: render_html(Study.load(out / "edited.json"), p)})
    monkeypatch.setattr(vio.os, "replace", real)
    assert (folder / "report.html").read_bytes() == old_html  # the old file is still there...
    with pytest.raises(vio.InvalidInputError, match="not the file of the set"):
        Study.load(folder / "results.json")  # ...and the new results.json is not taken for the folder's set
    assert main(["report", "--load", str(out / "results.json"), "--out", str(folder), "--format", "html",
                 "--quiet"]) == 0  # the next run writes the whole set again
    Study.load(folder / "results.json")


def test_sigterm_cleans_up_like_ctrl_c(built, tmp_path):
    import signal
    import sys
    import time
    folder = tmp_path / "rep"
    proc = subprocess.Popen([sys.executable, "-m", "vfcert", "report", "--load", str(built[1] / "results.json"),
                             "--out", str(folder), "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not (folder.exists() and any(p.name.endswith(".tmp") for p in folder.iterdir())):
        time.sleep(0.02)  # until it is staging
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode in (143, 0), err  # 0: it finished before the signal came
    if proc.returncode == 143:
        assert err.strip() == "vfcert report: terminated; what it was writing was removed"
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("key,value", [("region", [1, 2]), ("noise", {"a": 1}), ("region", {"region": []})])
def test_a_results_file_whose_new_sections_are_malformed_is_refused(built, tmp_path, capsys, key, value):
    from vfcert.commands import main
    _, out, _, _ = built
    d = json.loads((out / "results.json").read_text())
    d["rows"][0][key] = value
    (tmp_path / "r.json").write_text(json.dumps(d))
    assert main(["report", "--load", str(tmp_path / "r.json"), "--out", str(tmp_path / "rep"), "--format", "html",
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "results do not hold what the report renders" in err
