"""Benchmark of the default report (issue 4, section 5).

Run: ``python bench/bench_report.py``.  Times ``vfcert report`` with no arguments
in a fresh process (the compiled kernel loaded from its cache), split into the
study (on the default processes, and on one) and the rendering (HTML and PDF one after the
other, and side by side as the command draws them), and compares the study against the same
study with the numpy reference simulator, measured in this run.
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
    from vfcert.parallel import default_workers
    from vfcert.reports.render import render_both, render_html, render_pdf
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
        render_both(study)
        t_both = time.perf_counter() - t
        t = time.perf_counter()
        run_study(progress=False, workers=1)
        t_one = time.perf_counter() - t
        t = time.perf_counter()
        run_study(progress=False, config=LoopConfig(step=4e-3, compiled=False))
        t_numpy = time.perf_counter() - t
    n = default_workers()
    print(f"vfcert report (fresh process, no arguments): {t_cli:.1f} s (target: <= 20 s on a quiet 2-core machine)")
    print(f"  study {t_study:.1f} s on {n} process(es) ({t_one:.1f} s on one), HTML {t_html:.1f} s, PDF {t_pdf:.1f} s "
          f"(both side by side: {t_both:.1f} s)")
    print(f"  study with the numpy reference simulator {t_numpy:.1f} s: ratio {t_numpy / t_study:.1f}x")
    print("  (the first run on a new install also compiles the simulation kernel once, about 15 s)")


if __name__ == "__main__":
    main()
