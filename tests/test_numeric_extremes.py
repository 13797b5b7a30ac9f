"""Every numeric option of every command at the edges of floating point: a one-line refusal or an honest run.

Each number an option takes (its value in :mod:`test_option_pairs`'s tables) is replaced, one option at a
time, by 1e300, 1e-300, inf, nan, -0 and 10**400, beside the command's minimal arguments. A run passes when it
refused in one line (exit 2), stopped with its diagnosis (exit 3) or ran (exit 0); it fails on exit 1 (an
internal error), a traceback or a refusal of more than one line. A run still going after ``_LIMIT`` seconds
is stopped and counted as running (an honest run of a huge count is refused by the count bounds, not here).
"""

import itertools
import signal

import pytest

from test_option_pairs import (  # noqa: F401 (files, saved_study: the session fixtures the options read)
    COMMAND_VALUES, FILE_OPTIONS, VALUES, _argv, _fast_report, _options, _quiet_main, files, saved_study)
from vfcert.commands import COMMANDS

pytestmark = pytest.mark.slow

EXTREMES = ["1e300", "1e-300", "inf", "nan", "-0", "1" + "0" * 400]
_LIMIT = 60


def _numeric(command):
    """The options of ``command`` whose values are numbers, with those values."""
    out = []
    for a in _options(command):
        value = COMMAND_VALUES.get((command, a.dest), VALUES.get(a.dest))
        if a.dest in FILE_OPTIONS or not value:
            continue
        try:
            [float(v) for v in value]
        except ValueError:
            continue
        out.append(a)
    return out


def _cases():
    for command in COMMANDS:
        for a in _numeric(command):
            yield command, a.dest


class _Long(BaseException):
    pass


def _alarm(*_):
    raise _Long


@pytest.mark.parametrize("command,dest", list(_cases()))
def test_an_extreme_number_is_refused_in_one_line_or_run(command, dest, files, request,  # noqa: F811
                                                         monkeypatch, capsys, tmp_path):
    paths, _ = files
    paths = dict(paths)
    if command == "report":
        paths["load:report"] = request.getfixturevalue("saved_study")
        _fast_report(monkeypatch, paths["load:report"])
    monkeypatch.chdir(tmp_path)
    a = next(o for o in _options(command) if o.dest == dest)
    value = COMMAND_VALUES.get((command, dest), VALUES.get(dest))
    bad = []
    counter = itertools.count()
    for extreme in EXTREMES:
        for i in range(len(value)):  # one number of the option at a time
            argv = _argv(command, (a,), paths, tmp_path, counter)
            at = argv.index(a.option_strings[-1]) + 1 + i
            argv[at] = extreme
            old = signal.signal(signal.SIGALRM, _alarm)
            signal.alarm(_LIMIT)
            try:
                code, out = _quiet_main(argv, capsys)
            except _Long:
                capsys.readouterr()
                continue  # running: not a crash
            finally:
                signal.alarm(0)
                signal.signal(signal.SIGALRM, old)
            err = out.err.strip()
            if code not in (0, 2, 3) or "Traceback" in err or "internal error" in err or (
                    code == 2 and len([ln for ln in err.splitlines() if ln.strip()]) != 1):
                bad.append(f"{' '.join(argv)} -> exit {code}: {err[-300:]}")
            if len(value) > 1 and extreme != EXTREMES[0]:
                break  # the other numbers of a tuple at the first extreme only
    assert not bad, "\n".join(bad)
