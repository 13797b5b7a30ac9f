"""SIGTERM and SIGINT at every moment of a command, from the interpreter's first instructions on (out of process).

Each case starts ``python -m vfcert`` and signals it after a delay, early ones while numpy and the solvers
load: the answer is one line and exit 143 (SIGTERM) or 130 (SIGINT), or the finished command's own exit;
never a silent death by the signal (status -15), a traceback, a lock or a temporary file left behind.
"""

import os
import signal
import subprocess
import sys
import time

import pytest

# from 0.5 s: before vfcert's first instruction the interpreter starts itself (site and the editable install's
# finder: 0.13 s idle, more on a busy machine), and a SIGTERM there ends it as it ends any program
DELAYS = (0.5, 0.8, 1.2, 1.7, 2.3, 3.0, 4.0, 6.0)


def _signalled(argv, delay, sig, cwd):
    proc = subprocess.Popen([sys.executable, "-m", "vfcert", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=cwd)
    time.sleep(delay)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    return proc.returncode, err


def _litter(folder):
    return [os.path.join(d, f) for d, _, files in os.walk(folder) for f in files
            if f == ".vfcert.lock" or f.startswith(".vfcert-tmp-")]


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_at_any_moment_of_a_montecarlo_run_is_one_line_and_leaves_nothing(tmp_path, sig, code):
    import vfcert
    from vfcert.certify import certify_gains
    gains = vfcert.GainSet.from_certificate(certify_gains(24, 2.4, [0.0, 0.0, 1.0])).save(tmp_path / "g.json")
    for delay in DELAYS:
        out = tmp_path / f"mc{delay}"
        rc, err = _signalled(["montecarlo", "--gains", str(gains), "--runs", "400", "--out", str(out), "--quiet"],
                             delay, sig, tmp_path)
        assert rc in (code, 0), (delay, rc, err)
        lines = [line for line in err.splitlines() if line.strip()]
        if rc == code:
            assert len(lines) == 1 and ("terminated" if code == 143 else "interrupted") in lines[0], (delay, err)
            assert "Traceback" not in err
        assert not _litter(tmp_path), (delay, _litter(tmp_path))


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_as_the_command_ends_is_its_exit_or_one_line_never_a_silent_death(sig, code, tmp_path):
    """The signal comes as the answer is printed, in the instants of the interpreter's exit: on main 8 of 10
    SIGTERMs there ended the process with status -15 and no line (the shutdown puts SIGTERM's default back)."""
    seen = []
    for i in range(8):
        proc = subprocess.Popen([sys.executable, "-m", "vfcert", "gamma", "--kc", "24", "--ke", "2.4", "--json"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        proc.stdout.readline()  # the command is printing its answer: it is at its end
        time.sleep(0.005 * (i % 4))
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        seen.append(proc.returncode)
        assert proc.returncode in (0, code), (proc.returncode, err)
        if proc.returncode == code:
            assert len(err.strip().splitlines()) == 1, err
    assert seen.count(0) >= 1, seen  # some signals came after the work: the command's own exit
