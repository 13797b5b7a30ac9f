"""Every benchmark runs to its end: each is started on a small size (``--quick``)."""

import os
import subprocess
import sys

import pytest

BENCH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bench")


@pytest.mark.slow
@pytest.mark.parametrize("script,args", [
    ("bench_certify.py", ["--poses", "20", "--calls", "3"]),
    ("bench_sim.py", ["--quick"]),
    ("bench_sampled.py", ["--quick"]),
    ("bench_scale.py", ["--quick"]),
    ("bench_report.py", ["--quick"]),
    ("bench_region.py", ["--quick"]),
    ("bench_noise.py", ["--quick", "--runs", "4"]),
    ("bench_roa.py", ["--quick"]),
    ("bench_design_realloop.py", ["--quick"]),
    ("bench_calibration.py", ["--quick"]),
    ("fuzz.py", ["--cases", "40", "--seed", "3", "--quiet"]),
])
def test_benchmark_runs_to_its_end(script, args):
    pytest.importorskip("pyarrow")
    proc = subprocess.run([sys.executable, os.path.join(BENCH, script), *args], capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, (proc.stdout[-1500:], proc.stderr[-1500:])
    assert "Traceback" not in proc.stderr and proc.stdout.strip()
