"""Benchmark of the default report (issue 4, section 5).

Run: ``python bench/bench_report.py``.  Times ``vfcert report`` with no arguments
in a fresh process (the compiled kernel loaded from its cache), split into the
study and the rendering, and compares the study against the same study with
the numpy reference simulator, measured in this run.
"""

import os
import subprocess
import sys
import tempfile
import time


def main():
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the command alone, HTML only (CI starts every benchmark)")
    args = ap.parse_args()
    if args.quick:
        with tempfile.TemporaryDirectory() as out:
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "vfcert", "report", "--out", out, "--quiet", "--format", "html"],
                           check=True, stdout=subprocess.DEVNULL)
            print(f"vfcert report --format html (fresh process): {time.perf_counter() - t:.1f} s")
        return
    from vfcert.reports.render import render_html, render_pdf
    from vfcert.reports.study import run_study
    from vfcert.sim import LoopConfig

    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "vfcert", "report", "--out", out, "--quiet"],
                       check=True, stdout=subprocess.DEVNULL)
        t_cli = time.perf_counter() - t
        t = time.perf_counter()
        study = run_study(progress=False)
        t_study = time.perf_counter() - t
        t = time.perf_counter()
        render_html(study, os.path.join(out, "r.html"))
        t_html = time.perf_counter() - t
        t = time.perf_counter()
        render_pdf(study, os.path.join(out, "r.pdf"))
        t_pdf = time.perf_counter() - t
        t = time.perf_counter()
        run_study(progress=False, config=LoopConfig(step=4e-3, compiled=False))
        t_numpy = time.perf_counter() - t
    print(f"vfcert report (fresh process, no arguments): {t_cli:.1f} s (target: well under 120 s on 2 cores)")
    print(f"  study {t_study:.1f} s, HTML {t_html:.1f} s, PDF {t_pdf:.1f} s")
    print(f"  study with the numpy reference simulator {t_numpy:.1f} s: ratio {t_numpy / t_study:.1f}x")
    print("  (the first run on a new install also compiles the simulation kernel once, about 15 s)")


if __name__ == "__main__":
    main()
