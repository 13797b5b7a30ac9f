"""Regenerate what the README shows of the default report: its summary table and its screenshot.

Run: ``python docs/make_readme_assets.py [--load vfcert-report/results.json]``. It runs the paper's
study (or loads a saved one), prints the summary as the Markdown table the README carries
(``tests/test_reports.py`` checks that the README's table is this one), renders the HTML and
takes a screenshot of its top in headless Chromium (no network) into ``reports/report-screenshot.png``.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHOT = os.path.join(ROOT, "reports", "report-screenshot.png")


def markdown_table(study):
    """The README's table: the summary's headers and rows, as Markdown."""
    from vfcert.reports.fmt import summary_table
    headers, rows = summary_table(study)
    out = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--load", metavar="RESULTS", help="a saved study (results.json) instead of running it")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=1000)
    args = ap.parse_args()
    from vfcert.reports.render import render_html
    from vfcert.reports.study import Study, run_study
    study = Study.load(args.load) if args.load else run_study(progress=True)
    print(markdown_table(study))
    browser = next((shutil.which(b) for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)),
                   None)
    if browser is None:
        sys.exit("no Chromium: the table is above; install Debian's chromium for the screenshot")
    with tempfile.TemporaryDirectory() as tmp:
        html = render_html(study, os.path.join(tmp, "report.html"))
        subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                        "--disable-background-networking", "--disable-component-update", "--disable-sync",
                        "--proxy-server=127.0.0.1:9", f"--user-data-dir={os.path.join(tmp, 'profile')}",
                        f"--window-size={args.width},{args.height}", f"--screenshot={SHOT}", f"file://{html}"],
                       check=True, capture_output=True, timeout=120)
    print(f"wrote {SHOT}", file=sys.stderr)


if __name__ == "__main__":
    main()
