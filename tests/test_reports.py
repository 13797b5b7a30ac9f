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


def _text_pages(reader):
    """The PDF's pages before its first figure (the figures follow them, one a page, then the provenance)."""
    texts = [p.extract_text() for p in reader.pages]
    first = next(i for i, t in enumerate(texts) if "Figure 1. " in t)
    return texts[:first], texts[first:first + N_FIGURES], texts[first + N_FIGURES:]


def test_pdf_pages_and_text(built):
    from pypdf import PdfReader
    from vfcert.reports.fmt import REPORT_TITLE
    study, out, _, pdf_path = built
    reader = PdfReader(pdf_path)
    text_pages, figure_pages, last = _text_pages(reader)
    # the verdicts, the summary, the cards and the tables flow onto three pages; a figure a page; the provenance
    assert len(text_pages) == 3 and len(last) == 1 and len(reader.pages) == 3 + N_FIGURES + 1
    assert [re.findall(r"Figure (\d+)\. ", t) for t in figure_pages] == [[str(i)] for i in range(1, N_FIGURES + 1)]
    text = reader.pages[0].extract_text()
    assert text.lstrip().startswith(REPORT_TITLE)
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
    from vfcert.reports.fmt import REAL_LOOP_TITLE
    text = " ".join(_text_pages(PdfReader(pdf_path))[0])
    assert "Calibration errors" in text and REAL_LOOP_TITLE in text
    after = text[text.index("Calibration errors"):]
    assert all(c.split()[0] in after for c in rows[-1])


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
    import pdfplumber  # the test extra installs it: a missing one fails, it does not skip
    from layout_checks import outside_page, overlapping_glyphs
    with pdfplumber.open(tmp_path / "r" / "report.pdf") as pdf:  # its figure's ticks and caption too
        assert all(outside_page(p) == [] and overlapping_glyphs(p) == [] for p in pdf.pages)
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
    import pdfplumber  # the test extra installs it: a missing one fails, it does not skip
    from layout_checks import outside_page, overlapping_glyphs, text_across_cells
    with pdfplumber.open(tmp_path / "r" / "report.pdf") as pdf:  # its table flows on, inside its cells
        assert all(outside_page(p) == [] and overlapping_glyphs(p) == [] and text_across_cells(p) == []
                   for p in pdf.pages)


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


@pytest.mark.parametrize("width", [1280, 1920])
def test_the_report_uses_the_window_and_every_card_opens_with_its_verdict_line(built, tmp_path, width):
    # Chromium as a reader sees it: nothing overflows its box or the window, the content takes the window's width
    # (no narrow column at 1920 px), and each card's first line is its verdict line, the four verdicts in one row
    from conftest import browser_probe
    from vfcert.reports.fmt import verdict_headline
    study = built[0]
    got = browser_probe(built[2], tmp_path, width)
    assert got["body"] <= got["window"] and got["wide"] == [] and got["overflow"] == [], got
    assert got["content"] >= 0.9 * got["window"], got["content"]
    assert len(got["cards"]) == len(study.rows)
    for card, row in zip(got["cards"], study.rows):
        assert card["first"] == "verdict-line" and card["above"] and card["chips"] == 4, card
        assert card["rows"] == 1, card  # one line: the verdicts side by side
        assert card["text"].startswith(row["name"])
        for label, words, _ in verdict_headline(row):
            assert f"{label}: {words}" in card["text"], (label, words, card["text"])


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
    # results.json renamed in, then the process dies before report.html and the index: never a mixed folder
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
    # the old set went before the new one landed: no report.html of the other run beside the new results.json
    assert not (folder / "report.html").exists() and old_html
    assert sorted(p.name for p in folder.iterdir()) == ["results.json"]
    assert json.loads((folder / "results.json").read_text())["rows"][0]["name"] == "another study's gain set"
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
    # until it is staging, or mid-drawing (the HTML and the PDF are drawn before the set is staged, which takes
    # seconds): the signal comes while it works, not after it finished
    deadline = time.time() + 4
    while time.time() < deadline and proc.poll() is None and not (
            folder.exists() and any(p.name.endswith(".tmp") for p in folder.iterdir())):
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode in (143, 0), err  # 0: it finished before the signal came
    if proc.returncode == 143:
        assert err.strip() == "vfcert report: terminated; nothing half-written is left"
    assert not folder.exists() or not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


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
    # refused either by the re-derivation of the certified numbers or by a renderer that lacks what it reads:
    # one line naming the file, and no report written
    assert err.count("\n") == 1 and str(tmp_path / "r.json") in err, err
    assert ("malformed study" in err or "results do not hold what the report renders" in err), err
    assert not (tmp_path / "rep").exists() or not list((tmp_path / "rep").iterdir())


# -- reading at a glance: the verdict line, the words, the PDF's geometry, the figures ---------------------------------


def _cards(html):
    """Each card's markup (section.verdict), in order."""
    return re.findall(r'<section class="verdict">(.*?)</section>', html, re.S)


def test_every_card_opens_with_the_studys_four_verdicts(built):
    from vfcert.reports.fmt import VERDICT_MARKS, verdict_headline
    study, _, html_path, _ = built
    html = open(html_path, encoding="utf-8").read()
    cards = _cards(html)
    assert len(cards) == len(study.rows)
    states = {}
    for card, row in zip(cards, study.rows):
        line = re.match(r'\s*<p class="verdict-line"><span class="name">(.*?)</span>(.*?)</p>', card, re.S)
        assert line, card[:200]  # the verdict line is the card's first element, the gain set's name its start
        assert line.group(1) == escape(row["name"])
        chips = re.findall(r'<span class="v (\w+)">(.) <b>(.*?):</b> <span class="w">(.*?)</span></span>', line.group(2))
        head = verdict_headline(row)
        assert [(c[0], c[1], c[2], c[3]) for c in chips] == [
            ("na" if st == "n/a" else st, VERDICT_MARKS[st], escape(label), escape(words)) for label, words, st in head]
        labels = [label for label, _, _ in head]
        assert labels[0] == "model" and "camera" in labels[1] and labels[2].startswith("calibration") \
            and labels[3] == "proven region of attraction"
        # the study's own verdicts: the certificate, the camera row, the calibration record, the region's record
        (_, model, m), (_, cam, c), (_, cal, k), (_, roa, r) = head
        assert m == ("pass" if row["certificate"]["verified"] else "fail")
        assert (c, cam) == (("pass", "stable") if row["camera"]["verdict"]["stable_at_frame_rate"]
                            else ("fail", "NOT stable"))
        assert (k, cal) == {"unstable": ("fail", "NOT stable"), "proven_stable": ("pass", "stable (proven)"),
                            "not_found": ("open", "no instability found (not proven)")}[row["calibration"]["verdict"]]
        assert r == ("fail" if row["real_loop"]["reason"] else "pass")
        assert fmt(row["real_loop"]["radius_translation_mm"], 3) in roa and fmt(row["certificate"]["gamma_tight"]) in model
        states[row["name"]] = (c, k)
    # the default study as the issue reads it: three of four sets NOT stable on the 30 Hz camera, all four NOT stable
    # over the calibration box, every model certified and every region proven
    assert sorted(c for c, _ in states.values()) == ["fail", "fail", "fail", "pass"]
    assert {k for _, k in states.values()} == {"fail"}
    for card in cards:
        for cls, words in re.findall(r'<span class="v (\w+)">.*?</b> <span class="w">(.*?)</span>', card):
            assert ("NOT" in words) == (cls == "fail")  # the words say what the colour says


def test_simulated_and_proven_never_share_a_word(built):
    # "real loop" named both the simulations and the proven region: neither is called so any more
    from pypdf import PdfReader
    from vfcert.reports.fmt import verdict_lines
    study, _, html_path, pdf_path = built
    html = open(html_path, encoding="utf-8").read()
    pdf = " ".join(p.extract_text() for p in PdfReader(pdf_path).pages)
    for text in (html, pdf, " ".join(" ".join(x for line in verdict_lines(r) for x in line) for r in study.rows)):
        assert "real loop" not in text.lower().replace("\n", " ")
    for row in study.rows:
        labels = [k for k, _ in verdict_lines(row)]
        assert "simulated (nonlinear loop)" in labels and "proven region of attraction" in labels
    assert "Simulated (nonlinear loop)" in html and "Proven region of attraction" in html


def test_one_title_for_the_html_and_the_pdf(built):
    from pypdf import PdfReader
    from vfcert.reports.fmt import REPORT_TITLE
    _, _, html_path, pdf_path = built
    html = open(html_path, encoding="utf-8").read()
    reader = PdfReader(pdf_path)
    assert re.search(r"<title>(.*?)</title>", html).group(1) == escape(REPORT_TITLE)
    assert re.search(r"<h1>(.*?)</h1>", html).group(1) == escape(REPORT_TITLE)
    assert reader.metadata.title == REPORT_TITLE
    assert reader.pages[0].extract_text().strip().splitlines()[0] == REPORT_TITLE


def _geometry(page):
    from layout_checks import largest_blank_band, outside_page, overlapping_glyphs, text_across_cells
    return {"outside": outside_page(page), "overlap": overlapping_glyphs(page), "cells": text_across_cells(page),
            "blank": largest_blank_band(page)}


def test_every_pdf_page_holds_its_text_inside_and_is_not_half_empty(built):
    # the text boxes of every page lie inside the page and inside their table cells, none lies over another,
    # and no page has a band of a third of its height without ink
    import pdfplumber  # the test extra installs it: a missing one fails, it does not skip
    with pdfplumber.open(built[3]) as pdf:
        assert len(pdf.pages) == 3 + N_FIGURES + 1
        for i, page in enumerate(pdf.pages, 1):
            g = _geometry(page)
            assert g["outside"] == [] and g["overlap"] == [] and g["cells"] == [], (i, g)
            assert g["blank"] < 0.3, (i, g["blank"])
            assert len(page.chars) > 100, i


def test_the_pdf_checks_catch_a_bad_page(tmp_path):
    # the checks above on a page made to fail: a cell's text over its border, two labels on each other,
    # a title off the page, and the lower half empty
    import pdfplumber  # the test extra installs it: a missing one fails, it does not skip
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle
    fig = Figure(figsize=(11.69, 8.27))
    fig.add_artist(Rectangle((0.1, 0.8), 0.05, 0.05, transform=fig.transFigure, facecolor="none", edgecolor="k"))
    fig.text(0.11, 0.82, "a cell's text far wider than its cell", fontsize=9)
    fig.text(0.5, 0.7, "camera 30 Hz", fontsize=9)
    fig.text(0.505, 0.7, "gamma sampled", fontsize=9)
    fig.text(0.9, 0.95, "a title cut at the page's edge", fontsize=11)
    fig.savefig(tmp_path / "bad.pdf")
    with pdfplumber.open(tmp_path / "bad.pdf") as pdf:
        g = _geometry(pdf.pages[0])
    assert g["cells"] and g["overlap"] and g["outside"] and g["blank"] > 0.5, g


def test_figures_name_their_units_and_no_legend_or_label_lies_on_another(built):
    # every axis that shows numbers names its unit; no legend has more than six entries told apart by colour alone;
    # no legend or label of an axes lies on a curve; and drawn (HTML size, and the PDF's), no text lies on another
    # or leaves its figure
    import io
    import pdfplumber  # the test extra installs it: a missing one fails, it does not skip
    from layout_checks import axes_without_units, colour_only_legends, covered_lines, legends, outside_page, \
        overlapping_glyphs
    from vfcert.reports.figures import LEGEND_LIMIT, all_figures
    study = built[0]
    assert LEGEND_LIMIT == 6
    for size, font in ((None, 9.0), ((11.69, 8.27), 13)):
        for key, _, fig in all_figures(study, font_size=font):
            if size:
                fig.set_size_inches(*size)
            assert axes_without_units(fig) == [], (key, axes_without_units(fig))
            assert colour_only_legends(fig) == [], key
            assert all(len(leg.legend_handles) <= LEGEND_LIMIT for leg in legends(fig)), key
            assert covered_lines(fig) == [], (key, covered_lines(fig))
            buf = io.BytesIO()
            fig.savefig(buf, format="pdf")
            with pdfplumber.open(io.BytesIO(buf.getvalue())) as pdf:
                page = pdf.pages[0]
                assert outside_page(page) == [] and overlapping_glyphs(page) == [], (key, font)


def test_the_figure_checks_catch_a_bad_figure():
    # the checks above on figures made to fail: 12 entries told apart by colour alone, a legend on a curve,
    # a label on a curve, an axis without its unit
    from matplotlib.figure import Figure
    from layout_checks import axes_without_units, colour_only_legends, covered_lines
    fig = Figure(figsize=(7.5, 3.4))
    ax = fig.subplots()
    t = np.linspace(0, 8, 200)
    for i in range(12):
        ax.plot(t, np.full_like(t, 0.5) + 0.02 * i, label=f"set {i}")
    ax.legend(loc="center")
    ax.text(4, 0.6, "camera 30 Hz")
    ax.set_xlabel("t [s]"), ax.set_ylabel("‖e‖")
    assert colour_only_legends(fig) and axes_without_units(fig) == [("", "y", "‖e‖")]
    assert {what for _, what, _ in covered_lines(fig)} == {"legend", "text 'camera 30 Hz'"}
    for line, ls in zip(ax.get_lines(), ["-", "--", ":", "-."] * 3):
        line.set_linestyle(ls)
        line.set_marker("osD"[ax.get_lines().index(line) // 4])
    ax.legend(loc="center")
    assert colour_only_legends(fig) == []  # twelve entries, each its own line style and marker
