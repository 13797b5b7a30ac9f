"""Every console example of the README and the user guide runs, and prints the rows it shows.

A block is a Markdown ```console fence or an RST ``.. code-block:: console``; its commands
(``$ ...``, continued by a trailing backslash) run in order in one temporary folder, so a
file one writes the next reads. The lines under a command are what it must print:

- each line matches one printed line, whitespace runs of two or more counted as one column gap;
- ``...`` inside a line matches anything, a line of just ``...`` skips any number of lines
  (without it the lines must follow each other);
- ``(exit N)`` at the end of a line is the command's exit code (0 otherwise).

A block preceded by ``<!-- examples: not run -->`` (Markdown) or ``.. examples: not run`` (RST)
is skipped: the ones that need minutes or a cluster.
"""

import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SKIP = "examples: not run"


def _blocks(path):
    """``[(first line number, [(command, expected lines, exit code)])]`` of a Markdown or RST file."""
    lines = open(path, encoding="utf-8").read().splitlines()
    out, i = [], 0
    rst = path.endswith(".rst")
    while i < len(lines):
        start = lines[i].strip() == "```console" if not rst else lines[i].strip() == ".. code-block:: console"
        if not start:
            i += 1
            continue
        prev = next((lines[j] for j in range(i - 1, -1, -1) if lines[j].strip()), "")
        skipped = SKIP in prev
        i += 1
        body = []
        while i < len(lines):
            line = lines[i]
            if (not rst and line.strip() == "```") or (rst and line.strip() and not line.startswith(" ")):
                break
            body.append(line[3:] if rst and line.startswith("   ") else line)
            i += 1
        if not skipped:
            out.append((i, _commands(body)))
    return out


def _commands(body):
    cmds, k = [], 0
    body = [b for b in body if b.strip() or False]
    while k < len(body):
        if not body[k].startswith("$ "):
            k += 1
            continue
        cmd = body[k][2:]
        while cmd.rstrip().endswith("\\") and k + 1 < len(body):
            k += 1
            cmd = cmd.rstrip()[:-1] + " " + body[k].strip()
        k += 1
        expected, code = [], 0
        while k < len(body) and not body[k].startswith("$ "):
            m = re.search(r"\s+\(exit (\d+)\)\s*$", body[k])
            if m:
                code = int(m.group(1))
                expected.append(body[k][:m.start()])
            else:
                expected.append(body[k])
            k += 1
        cmds.append((cmd, expected, code))
    return cmds


def _norm(line):
    return re.sub(r"\s{2,}", "  ", line.strip())


def _matches(pattern, line):
    if set(pattern.strip()) <= set("- ") and pattern.strip():  # a table's rule: its widths follow the rows
        return bool(line.strip()) and set(line.strip()) <= set("- ")
    parts = [re.escape(_norm(p)) for p in pattern.split("...")]
    return re.fullmatch(r".*".join(parts), _norm(line)) is not None


def _check_output(expected, printed):
    """Expected lines in order; consecutive unless a '...' line lets any number pass between."""
    lines = printed.splitlines()
    pos, free = 0, True  # free: the next expected line may be anywhere after pos
    for exp in expected:
        if exp.strip() == "...":
            free = True
            continue
        if free:
            hit = next((j for j in range(pos, len(lines)) if _matches(exp, lines[j])), None)
        else:
            hit = pos if pos < len(lines) and _matches(exp, lines[pos]) else None
        if hit is None:
            near = "\n".join(lines[max(0, pos - 2):pos + 3])
            return f"no printed line matches {exp!r} (after line {pos}; near:\n{near})"
        pos, free = hit + 1, False
    return None


def _cases():
    for name in ("README.md", os.path.join("docs", "guide.rst")):
        for line, cmds in _blocks(os.path.join(ROOT, name)):
            if cmds:
                yield pytest.param(name, cmds, id=f"{name}:{line}")


@pytest.mark.slow
@pytest.mark.parametrize("name,cmds", list(_cases()))
def test_console_examples_print_what_they_show(name, cmds, tmp_path):
    env = {**os.environ, "PATH": os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""),
           "COLUMNS": "200", "MPLBACKEND": "Agg"}
    for cmd, expected, code in cmds:
        proc = subprocess.run(["bash", "-c", cmd], cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=600, stdin=subprocess.DEVNULL)
        printed = proc.stdout + proc.stderr
        assert proc.returncode == code, f"{name}: {cmd!r} exited {proc.returncode}, not {code}:\n{printed[-2000:]}"
        problem = _check_output(expected, printed)
        assert problem is None, f"{name}: {cmd!r}: {problem}"


def test_the_harness_reads_the_blocks_and_matches_as_documented():
    assert _matches("a  b ... c", "a      b xx yy c") and not _matches("a  b", "a  b c")
    assert _check_output(["x", "y"], "x\ny\n") is None and _check_output(["x", "y"], "x\nz\ny\n") is not None
    assert _check_output(["x", "...", "y"], "x\nz\ny\n") is None
    cmds = _commands(["$ vfcert a \\", "    --b 1", "row  1", "err  (exit 3)", "$ vfcert c"])
    assert cmds == [("vfcert a  --b 1", ["row  1", "err"], 3), ("vfcert c", [], 0)]
    assert sum(len(c) for _, c in _blocks(os.path.join(ROOT, "README.md"))) >= 10
