"""Fuzz harness: random valid and invalid inputs through the command line and the Python API.

Run: ``python bench/fuzz.py --cases N --seed S [--quiet]``.  Every case runs in this
process (``vfcert.commands.main(argv)`` with stdout and stderr captured, or a call of the
Python API) inside a scratch folder, and is judged by the project's policy:

* exit code 0, 2 or 3 (1 is an internal error: counted with the tracebacks), and a
  user error is exactly one line on stderr;
* no numerical warning reaches the user (a RuntimeWarning means a number left its range);
* with ``--json``, stdout is strict JSON (no NaN, no Infinity);
* every certificate printed or written verifies: ``P(gamma_theorem2) >= 0`` and the
  weighted LMI at ``gamma_tight`` by eigenvalues, floors below certificates;
* no temporary file is left behind, and a failed command writes no output file;
* the API raises only vfcert's errors (``VfcertError``) on bad input;
* a gain file in any format whose carried values were edited is refused (``forged_accepted``);
  special files (a FIFO, a link to /dev/zero, a folder, a 65 MiB sparse file), behind any option that
  reads a file, are refused
  within 10 s (``hangs``);
* within 1e-9 to 1e-3 of F_min the sampled bracket is ordered, its ends proven where given
  and the command exits 0 (``bracket_errors``);
* container tricks (a forged member beside the genuine one, an archive prepended or junk around
  it, a comment, a reshaped matrix) and oversized files (an archive that expands to 1 GiB, a 5 MB
  YAML, 10**400 in a field, JSON nested 10^5 deep) are refused, each within 2 s
  (``slow_refusals``) and with at most 200 MB of resident memory above what the process held
  before it (``heavy_refusals``; the peak is Linux's VmHWM, reset before each such case);
* a finished sweep with swapped chunks, a forged chunk (gains x2) or a halved ``n_items``, every
  hash recomputed: the same command repairs it to the genuine rows or refuses (``forged_accepted``);
* ``bare``: a bare gain file of every format with one fault of the reader discipline (a gain named twice
  in any spelling or place, a duplicate YAML key, a member or variable twice, a prepended archive, a
  local-header-only encryption flag, a bool, a string, a date, a YAML 1.1 form, a tag, a complex or logical
  array, nesting 10^5 deep, an anchor, UTF-16, a 200,000-character field, a .npy header of 10^12 elements,
  a member of zeros that expands past the cap) is refused in one line within 2 s and 200 MB, an honest one
  certifies, and a vfcert gain set in disguise (a compressed .mat, an escaped YAML key; gains edited) is never
  certified afresh (``forged_accepted``);
* ``roa_load``: a saved ``roa --out`` result with one number edited, a key missing or added, or a bool for a
  gain is refused by ``roa --load`` (``forged_accepted``);
* ``roa``: random gains, poses and cameras; a printed region is re-checked (the proven bound at
  its level below rho*, the decay condition's eigenvalues at its multiplier), and a gain file's
  region-of-attraction record edited in any field is refused;
* out of process (``process_failures``): SIGTERM of a sweep, a Monte-Carlo study or a simulation at a random
  moment from 0.5 s on is one line and exit 143 (or the finished command's 0), with no lock, no temporary file
  and no process of its group left; Ctrl-C of a running command, and of a sweep while its
  local Dask cluster starts, is one line and exit 130 with no process of its group left; a report
  killed while it re-renders over an earlier one leaves one whole set (old or new), or files of one
  run without an index when the kill cut the swap, never a mix;
  two sweeps started into one folder leave at most one success and a consistent folder, a
  scheduler without workers ends a sweep in one line with exit 3, and so does a worker or a
  scheduler SIGSTOPped mid-sweep (the line names which), within ``--cluster-timeout`` plus
  10 s; a listener that accepts and never answers, or answers like a web server, is one line
  with exit 2 or 3 in that time.

Prints the counts per category and overall, and exits 1 when any count of a
failure is not zero.
"""

import argparse
import contextlib
import io
import json
import math
import os
import re
import shutil
import sys
import tempfile
import time
import traceback

import numpy as np

FAILURES = ("tracebacks", "wrong_exit_codes", "multi_line_errors", "stray_warnings", "invalid_json",
            "unverified_certificates", "files_left_behind", "foreign_exceptions", "forged_accepted", "hangs",
            "bracket_errors", "process_failures", "slow_refusals", "heavy_refusals")
REFUSAL_SECONDS = 2.0  # a forged or oversized file is refused within this (the target)
REFUSAL_MB = 200.0  # ... and with at most this much more resident memory than before it
CLUSTER_GRACE = 10.0  # a stopped peer ends a run within --cluster-timeout plus this


def _number(rng, kind=None):
    kind = kind or rng.choice(["normal", "positive", "log", "zero", "negative", "special", "text", "int"],
                              p=[0.25, 0.25, 0.2, 0.05, 0.08, 0.07, 0.05, 0.05])
    if kind == "normal":
        return repr(float(rng.normal(0, 2)))
    if kind == "positive":
        return repr(float(rng.uniform(0.1, 100)))
    if kind == "log":
        return repr(float(10 ** rng.uniform(-320, 308)))
    if kind == "zero":
        return rng.choice(["0", "-0", "0.0"])
    if kind == "negative":
        return repr(-float(10 ** rng.uniform(-5, 5)))
    if kind == "special":
        return rng.choice(["nan", "inf", "-inf", "NaN", "1e309", "-1e309"])
    if kind == "int":
        return str(int(rng.integers(-10, 10 ** 6)))
    return rng.choice(["abc", "", "1e", "--", "1,2", "0x10", "1_000", "\u00b5"])


def _pose(rng):
    if rng.random() < 0.7:
        return [repr(float(rng.uniform(-0.5, 0.5))), repr(float(rng.uniform(-0.5, 0.5))),
                repr(float(rng.uniform(0.3, 3.0)))]
    return [_number(rng) for _ in range(int(rng.choice([3, 3, 3, 2, 4])))]


def _gain(rng):
    r = rng.random()
    if r < 0.45:
        return repr(float(10 ** rng.uniform(-1, 2.5)))
    if r < 0.75:
        return ",".join(repr(float(10 ** rng.uniform(-1, 2.5))) for _ in range(6))
    if r < 0.85:
        return ",".join(_number(rng) for _ in range(int(rng.choice([1, 5, 6, 7]))))
    return _number(rng)


def _camera(rng, p=0.4):
    out = []
    if rng.random() < p:
        out += ["--frame-rate", _number(rng, "positive") if rng.random() < 0.8 else _number(rng)]
        if rng.random() < 0.5:
            out += ["--delay", str(int(rng.integers(-1, 4))) if rng.random() < 0.9 else _number(rng)]
        if rng.random() < 0.2:
            out += ["--jitter", _number(rng, "positive") if rng.random() < 0.5 else repr(float(rng.uniform(0.001, 0.2)))]
    return out


def case_gamma(rng, ctx):
    argv = ["gamma", "--pd", *_pose(rng), "--kc", _gain(rng), "--ke", _gain(rng)]
    if rng.random() < 0.1:
        argv = ["gamma", "--gains", rng.choice(ctx["gainfiles"])]
    return argv + _camera(rng) + (["--json"] if rng.random() < 0.7 else []), None


def case_design(rng, ctx):
    ext = rng.choice([".json", ".yaml", ".mat", ".npz", ".csv", ".txt", "", "/"], p=[0.4, 0.15, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05])
    out = "d" + str(rng.integers(1e9)) + ext if ext != "/" else "."
    argv = ["design", "--pd", *_pose(rng), "--kc-max", _number(rng, "positive") if rng.random() < 0.8 else _number(rng),
            "--ke-max", _number(rng, "positive") if rng.random() < 0.8 else _number(rng), "--out", out]
    for flag in ("--rate-max", "--budget", "--kc-min", "--ke-min"):
        if rng.random() < 0.15:
            argv += [flag, _number(rng, "positive") if rng.random() < 0.7 else _number(rng)]
    if rng.random() < 0.6:
        argv += ["--structure", rng.choice(["scalar", "diagonal", "block", "full", "banded"], p=[0.3, 0.3, 0.15, 0.2, 0.05])]
    if rng.random() < 0.2:
        argv += ["--certificate", rng.choice(["theorem2", "tight", "other"], p=[0.3, 0.6, 0.1])]
    if rng.random() < 0.1:
        argv += ["--target-gamma", _number(rng, "positive")]
    argv += _camera(rng, 0.15)
    return argv + (["--json"] if rng.random() < 0.7 else []), out


def _mutate(rng, content):
    c = json.loads(json.dumps(content))
    targets = [("",), ("bounds", "theorem2"), ("bounds", "tight"), ("bounds", "linear"), ("limits",), ("camera",)]
    path = targets[int(rng.integers(len(targets)))]
    obj = c
    for key in path:
        if key and isinstance(obj, dict) and isinstance(obj.get(key), dict):
            obj = obj[key]
    keys = list(obj) if isinstance(obj, dict) else []
    values = [None, "x", [], {}, [1, 2], 1e308, -1.0, 0, True, [[[[1]]]], {"bogus": 1}, "NaN", 1.0000001]
    action = rng.choice(["set", "delete", "add"])
    if keys and action == "delete":
        obj.pop(keys[int(rng.integers(len(keys)))])
    elif keys and action == "set":
        key = keys[int(rng.integers(len(keys)))]
        v = obj[key]
        if isinstance(v, (int, float)) and not isinstance(v, bool) and rng.random() < 0.5:
            obj[key] = v * (1 + rng.choice([-1e-3, 1e-3, -0.1, 10.0]))
        else:
            obj[key] = values[int(rng.integers(len(values)))]
    elif isinstance(obj, dict):
        obj["extra_" + str(rng.integers(100))] = values[int(rng.integers(len(values)))]
    if rng.random() < 0.6:
        from vfcert.certify.files.gainset import canonical_sha256
        try:
            c["sha256"] = canonical_sha256(c)
        except (TypeError, ValueError):
            pass
    return c


def case_check(rng, ctx):
    name = "c" + str(rng.integers(1e9)) + ".json"
    r = rng.random()
    if r < 0.6:
        text = json.dumps(_mutate(rng, ctx["content"]))
    elif r < 0.7:
        text = "[" * int(rng.integers(100, 100000)) + "]" * int(rng.integers(0, 10))
    elif r < 0.8:
        text = json.dumps(ctx["content"])[: int(rng.integers(1, 2000))]
    elif r < 0.9:
        text = bytes(rng.integers(0, 256, int(rng.integers(1, 500))).astype(np.uint8)).decode("latin-1")
    else:
        return ["check", rng.choice(ctx["gainfiles"])] + (["--json"] if rng.random() < 0.5 else []), None
    with open(name, "w", encoding="utf-8", errors="surrogatepass") as fh:
        fh.write(text)
    return ["check", name] + (["--json"] if rng.random() < 0.5 else []), None


def case_simulate(rng, ctx):
    if rng.random() < 0.15:
        argv = ["simulate", "--gains", rng.choice(ctx["gainfiles"])]
    else:
        argv = ["simulate", "--kc", _gain(rng), "--ke", _gain(rng)]
        if rng.random() < 0.3:
            argv += ["--pd", *_pose(rng)]
    argv += ["--duration", repr(float(rng.uniform(0.02, 0.3))) if rng.random() < 0.9 else _number(rng)]
    if rng.random() < 0.2:
        argv += ["--step", repr(float(10 ** rng.uniform(-9, 0)))]
    if rng.random() < 0.3:
        argv += ["--scenario", rng.choice(["paper", "worst-case", "sinusoid", "static", "none"])]
    if rng.random() < 0.15:
        argv += ["--eps", _number(rng)]
    if rng.random() < 0.3:
        argv += ["--frame-rate", repr(float(rng.uniform(1, 400)))]
        if rng.random() < 0.3:
            argv += ["--delay", str(int(rng.integers(0, 3)))]
        if rng.random() < 0.2:
            argv += ["--noise", repr(float(rng.uniform(0, 2)))]
        if rng.random() < 0.1:
            argv += ["--jitter", repr(float(rng.uniform(0.001, 0.1)))]
    if rng.random() < 0.1:
        argv += ["--image-size", _number(rng), _number(rng)]
    # long runs are refused past --max-steps: keep the harness's runs short, and fuzz the limit too
    argv += ["--max-steps", str(int(rng.integers(-5, 100))) if rng.random() < 0.05 else "20000"]
    return argv + ["--quiet"] + (["--json"] if rng.random() < 0.7 else []), None


def case_sweep(rng, ctx):
    out = "s" + str(rng.integers(1e9)) + rng.choice([".csv", ".csv", "/"])
    argv = ["sweep", "--out", out, "--kc-max", _number(rng, "positive"), "--ke-max", _number(rng, "positive"), "--quiet"]
    if out.endswith("/"):  # a dataset: in process (a local cluster per case would dominate the run)
        argv += ["--workers", "1" if rng.random() < 0.9 else str(int(rng.integers(-2, 1))),
                 "--chunk-size", str(int(rng.integers(1, 5))), "--max-points", "64"]
    for axis in ("--x", "--y", "--z"):
        if rng.random() < 0.5:
            lo = float(rng.uniform(-1, 1)) if axis != "--z" else float(rng.uniform(0.2, 2))
            n = str(int(rng.integers(1, 3))) if rng.random() < 0.9 else _number(rng)
            argv += [axis, repr(lo), repr(lo + float(rng.uniform(0, 1))), n]
    return argv + (["--json"] if rng.random() < 0.5 else []), out


def case_report(rng, ctx):
    name = "r" + str(rng.integers(1e9)) + ".json"
    study = json.loads(json.dumps(ctx["study"]))
    row = study["rows"][int(rng.integers(len(study["rows"])))]
    section = rng.choice(["row", "certificate", "paper", "sweep", "params", "top"])
    obj = {"row": row, "certificate": row["certificate"], "paper": row["paper"]["summary"],
           "sweep": study["sweep"], "params": study["params"], "top": study}[section]
    keys = list(obj)
    key = keys[int(rng.integers(len(keys)))]
    obj[key] = [None, "garbage", [], {}, -1.0, [[1]]][int(rng.integers(6))] if rng.random() < 0.8 else obj.pop(key)
    with open(name, "w") as fh:
        json.dump(study, fh)
    return ["report", "--load", name, "--out", "rep" + str(rng.integers(1e9)), "--format",
            rng.choice(["html", "pdf", "html,pdf", "svg"], p=[0.45, 0.1, 0.05, 0.4]), "--quiet"], None


def case_misc(rng, ctx):
    options = [["--version"], ["frobnicate"], [], ["gamma", "--help"], ["gamma", "--pd"],
               ["design", "--pd", "0", "0", "1"], ["--debug"]]
    return list(options[int(rng.integers(len(options)))]), None


def _edit_text(rng, data):
    """Change a text gain file's bytes: a number, a duplicated line, a second node block, a tag."""
    text = data.decode("utf-8")
    lines = text.splitlines(keepends=True)
    action = rng.choice(["number", "duplicate", "node", "tag", "append"])
    i = int(rng.integers(len(lines)))
    if action == "number":
        import re
        spans = [m.span() for m in re.finditer(r"\d", lines[i])]
        if spans:
            a, b = spans[int(rng.integers(len(spans)))]
            digit = lines[i][a]
            lines[i] = lines[i][:a] + str((int(digit) + 1 + int(rng.integers(8))) % 10) + lines[i][b:]
        else:
            lines[i] = lines[i].rstrip("\n") + " 1\n"
    elif action == "duplicate":
        lines.insert(i, lines[i])
    elif action == "node":
        lines.append("/visual_servo:\n  ros__parameters:\n    vfcert:\n      K_c: [500.0]\n")
    elif action == "tag":
        lines[i] = lines[i].replace(": ", ": !!python/tuple ", 1) if ": " in lines[i] else "!!str " + lines[i]
    else:
        lines.append("extra,1,2,3,,,,\n")
    return "".join(lines).encode("utf-8")


def _edit_npz(rng, data):
    z = np.load(io.BytesIO(data), allow_pickle=False)
    arrays = {k: z[k] for k in z.files}
    key = rng.choice([k for k in arrays if arrays[k].dtype.kind == "f"] + ["extra", "drop"])
    if key == "extra":
        arrays["extra"] = np.zeros(3)
    elif key == "drop":
        arrays.pop(rng.choice(sorted(arrays)))
    else:
        flat = arrays[key].astype(float).ravel()
        j = int(rng.integers(flat.size))
        flat[j] = flat[j] * (1 + 1e-6) + 1e-9 if np.isfinite(flat[j]) else 1.0
        arrays[key] = flat.reshape(arrays[key].shape)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _edit_mat(rng, data):
    from scipy.io import loadmat, savemat
    m = {k: v for k, v in loadmat(io.BytesIO(data)).items() if not k.startswith("__")}
    key = rng.choice([k for k in m if getattr(m[k], "dtype", None) is not None and m[k].dtype.kind == "f"] + ["extra"])
    if key == "extra":
        m["extra"] = np.ones(2)
    else:
        m[key] = m[key] * (1 + 1e-6) + 1e-9
    buf = io.BytesIO()
    savemat(buf, m)
    return buf.getvalue()


def case_formats(rng, ctx):
    """A gain file in any format with a value beside the certificate edited: it must be refused."""
    ext = rng.choice([".yaml", ".csv", ".npz", ".mat"])
    with open(ctx["formats"][ext], "rb") as fh:
        data = fh.read()
    if rng.random() < 0.1:
        data = data[: int(rng.integers(1, len(data)))]  # truncated
    else:
        data = {".yaml": _edit_text, ".csv": _edit_text, ".npz": _edit_npz, ".mat": _edit_mat}[ext](rng, data)
    name = "f" + str(rng.integers(1e9)) + ext
    with open(name, "wb") as fh:
        fh.write(data)
    return ["check", name], None, {"forged": True}


_READERS = [  # every option that reads a file: (argv before the name, argv after it, the name's ending)
    (["check"], [], None), (["certify"], ["--out", "out.json"], None), (["simulate", "--gains"], ["--quiet"], None),
    (["simulate", "--kc", "24", "--ke", "2.4", "--trajectory"], ["--quiet"], ".csv"),
    (["simulate", "--kc", "24", "--ke", "2.4", "--layout-error"], ["--quiet"], ".csv"),
    (["report", "--load"], ["--out", "rep"], ".json"), (["roa", "--load"], [], ".json"),
    (["roa", "--kc", "24", "--ke", "2.4", "--init"], [], ".json"),
    (["roa", "--kc", "24", "--ke", "2.4", "--features"], [], ".csv"),
    (["design", "--kc-max", "10", "--ke-max", "10", "--region-file"], [], ".json"),
]


def case_special(rng, ctx):
    """Special files behind the name any reading option is given: refused at once, never read without bound."""
    before, after, ending = _READERS[int(rng.integers(len(_READERS)))]
    name = "x" + str(rng.integers(1e9)) + (ending or rng.choice([".json", ".yaml", ".npz", ".mat", ".csv"]))
    kind = rng.choice(["fifo", "zero", "folder", "sparse", "loop"])
    if kind == "fifo":
        os.mkfifo(name)
    elif kind == "zero":
        os.symlink("/dev/zero", name)
    elif kind == "folder":
        os.mkdir(name)
    elif kind == "sparse":
        with open(name, "wb") as fh:
            fh.truncate(65 * 2 ** 20)
    else:
        os.symlink(name, name)
    return [*before, name, *after], None, {"refuse": True}


def case_near_fmin(rng, ctx):
    """Frame rates within 1e-9 to 1e-3 of F_min: a bracket with proven ends, or the reason, exit 0."""
    from vfcert.certify.model import K
    from vfcert.certify.sampled.bracket import min_frame_rate
    kc = [float(10 ** rng.uniform(0, 2)) for _ in range(6)]
    ke = [float(10 ** rng.uniform(0, 1.5)) for _ in range(3)] + [float(10 ** rng.uniform(0, 1.5))] * 3
    pd = [float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3)), float(rng.uniform(0.5, 2.0))]
    d = int(rng.integers(0, 3))
    F = min_frame_rate(K(np.diag(kc), np.diag(ke), pd), d) * (1 + 10 ** rng.uniform(-9, -3))
    argv = ["gamma", "--pd", *map(repr, pd), "--kc", ",".join(map(repr, kc)), "--ke", ",".join(map(repr, ke)),
            "--frame-rate", repr(F), "--delay", str(d), "--json"]
    return argv, None, {"bracket": True}


def case_calibration(rng, ctx):
    argv = ["calibration", "--kc", _gain(rng), "--ke", _gain(rng), "--samples", str(int(rng.integers(0, 3)))]
    if rng.random() < 0.5:
        argv += ["--pd", *_pose(rng)]
    for opt, kind in (("--focal-tolerance", None), ("--layout-tolerance", None), ("--focal-error", None),
                      ("--noise", "positive")):
        if rng.random() < 0.3:
            argv += [opt, _number(rng, kind)]
    return argv + _camera(rng) + (["--json"] if rng.random() < 0.7 else []), None


def case_schedule(rng, ctx):
    out = "sch" + str(rng.integers(1e9)) + "/"
    lo = [float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3)), float(rng.uniform(0.4, 1.5))]
    box = [repr(v) for c in lo for v in (c, c + float(rng.uniform(-0.05, 0.3)))]
    if rng.random() < 0.2:
        box[int(rng.integers(6))] = _number(rng)
    argv = ["schedule", "--region", *box, "--target-gamma", _number(rng) if rng.random() < 0.2 else
            repr(float(rng.uniform(0.3, 3))), "--kc-max", _number(rng, "positive"), "--ke-max",
            _number(rng, "positive"), "--max-depth", str(int(rng.integers(0, 2))) if rng.random() < 0.9 else
            str(int(rng.integers(-1, 9))), "--workers", "1", "--quiet", "--out", out]
    return argv + _camera(rng, p=0.3) + (["--json"] if rng.random() < 0.5 else []), out


def _zip_rewrite(data, edit):
    import zipfile
    src = zipfile.ZipFile(io.BytesIO(data))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        edit(src, dst)
    return out.getvalue()


def case_container(rng, ctx):
    """Archive tricks on a genuine .npz or .mat (the issue's catalogue): refused, each within 2 s."""
    ext = rng.choice([".npz", ".mat"])
    with open(ctx["formats"][ext], "rb") as fh:
        data = fh.read()
    trick = rng.choice(["beside", "prepend", "junk_before", "junk_after", "comment", "reshape"]
                       if ext == ".npz" else ["junk_after", "reshape", "truncate"])
    if trick == "beside":  # K_c.npy beside the genuine K_c: numpy reads one, unzip the other
        forged = io.BytesIO()
        np.save(forged, 500 * np.eye(6))

        def edit(src, dst):
            for i in src.infolist():
                dst.writestr(i, src.read(i.filename))
            dst.writestr("K_c.npy", forged.getvalue())
        data = _zip_rewrite(data, edit)
    elif trick == "prepend":
        data = data + data
    elif trick == "junk_before":
        data = bytes(rng.integers(0, 256, 64).astype(np.uint8)) + data
    elif trick == "junk_after":
        data = data + bytes(rng.integers(0, 256, 64).astype(np.uint8))
    elif trick == "comment":
        def edit(src, dst):
            dst.comment = b"forged"
            for i in src.infolist():
                dst.writestr(i, src.read(i.filename))
        data = _zip_rewrite(data, edit)
    elif trick == "truncate":
        data = data[: len(data) // 2]
    elif ext == ".npz":
        z = np.load(io.BytesIO(data), allow_pickle=False)
        arrays = {k: z[k] for k in z.files}
        arrays["K_c"] = arrays["K_c"].reshape(rng.choice(["36", "4x9"]) == "36" and (36,) or (4, 9))
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        data = buf.getvalue()
    else:
        from scipy.io import loadmat, savemat
        m = {k: v for k, v in loadmat(io.BytesIO(data)).items() if not k.startswith("__")}
        m["K_c"] = m["K_c"].reshape(36, 1)
        buf = io.BytesIO()
        savemat(buf, m)
        data = buf.getvalue()
    name = "t" + str(rng.integers(1e9)) + ext
    with open(name, "wb") as fh:
        fh.write(data)
    return ["check", name], None, {"forged": True, "fast": True}


def case_oversized(rng, ctx):
    """Files that are small but expand, or large, deep or with huge integers: refused within 2 s."""
    kind = rng.choice(["npz_bomb", "yaml_5mb", "huge_int", "deep_json", "long_json"])
    ext = {"npz_bomb": ".npz", "yaml_5mb": ".yaml"}.get(kind, ".json")
    name = "o" + str(rng.integers(1e9)) + ext
    if kind == "npz_bomb":  # a member of zeros: 1 GiB uncompressed, about 1 MB on disk (made once)
        shutil.copyfile(ctx["npz_bomb"], name)
    elif kind == "yaml_5mb":
        with open(ctx["formats"][".yaml"], "rb") as fh:
            head = fh.read()
        with open(name, "wb") as fh:
            fh.write(head + b"#" + b"x" * (5 * 2 ** 20) + b"\n")
    elif kind == "huge_int":
        c = json.loads(json.dumps(ctx["content"]))
        where = rng.choice(["limits", "K_c", "camera"])
        if where == "K_c":
            c["K_c"][0][0] = 10 ** 400
        elif where == "limits":
            c["limits"] = dict(c.get("limits") or {}, kc_max=10 ** 400)
        else:
            c["camera"] = {"frame_rate": 10 ** 400, "delay": 0, "jitter": None}
        with open(name, "w") as fh:
            fh.write(json.dumps(c))
    elif kind == "deep_json":
        with open(name, "w") as fh:
            fh.write('{"design": ' + "[" * 100000 + "]" * 100000 + "}")
    else:
        c = json.loads(json.dumps(ctx["content"]))
        c["design"] = {"levels": list(range(10 ** 6))}
        with open(name, "w") as fh:
            fh.write(json.dumps(c))
    return ["check", name], None, {"refuse": True, "fast": True}


def case_roa(rng, ctx):
    """vfcert roa with random gains, poses and cameras (small samples); a printed region is re-checked."""
    argv = ["roa", "--kc", _gain(rng), "--ke", str(float(10 ** rng.uniform(-0.5, 1.5))), "--samples",
            str(int(rng.integers(100, 400))) if rng.random() < 0.9 else _number(rng)]
    if rng.random() < 0.5:
        argv += ["--pd", *_pose(rng)]
    if rng.random() < 0.4:
        argv += ["--image-size", _number(rng, "positive") if rng.random() < 0.2 else str(int(rng.integers(100, 3000))),
                 str(int(rng.integers(100, 3000)))]
    for opt in ("--focal-length", "--min-depth"):
        if rng.random() < 0.3:
            argv += [opt, _number(rng, "positive") if rng.random() < 0.5 else _number(rng)]
    return argv + (["--json"] if rng.random() < 0.8 else []), None


def case_roa_record(rng, ctx):
    """A gain file's region-of-attraction record with one field edited (hash recomputed): refused."""
    from vfcert.certify.files.gainset import canonical_sha256
    c = json.loads(json.dumps(ctx["roa_content"]))
    rec = c["real_loop"]
    field = rng.choice(["level", "rho", "rho_star", "tau", "visibility_level", "binding", "status", "extra",
                        "image_size", "features", "n_bound", "focal_length", "min_depth"])
    if field in ("level", "rho", "rho_star", "visibility_level"):
        rec[field] = rec[field] * float(rng.choice([0.5, 0.999, 1.001, 2.0]))
    elif field == "tau":
        rec["tau"] = float(rng.choice([1e-9, 1e9, -1.0]))
    elif field == "binding":
        rec["binding"] = rng.choice(["image", "depth", "rank", "none"])
    elif field == "status":
        rec["status"] = "proven for every camera"
    elif field == "extra":
        rec["note"] = 1
    elif field == "image_size":
        rec["camera"]["image_size"] = [float(rng.integers(100, 3000)), float(rng.integers(100, 3000))]
    elif field == "features":
        rec["camera"]["features"][int(rng.integers(9))][int(rng.integers(3))] += float(rng.choice([-0.01, 0.01]))
    elif field == "n_bound":
        k = rng.choice(sorted(rec["n_bound"]))
        rec["n_bound"][k] = rec["n_bound"][k] * 1.01
    elif field == "min_depth":  # deep enough that depth binds (a shallower limit is still proven: not a forgery)
        rec["camera"]["min_depth"] = rec["camera"]["min_depth"] * float(rng.choice([9.0, 9.5]))
    else:
        rec["camera"][field] = rec["camera"][field] * float(rng.choice([0.9, 1.1]))
    c["sha256"] = canonical_sha256(c)
    name = "r" + str(rng.integers(1e9)) + ".json"
    with open(name, "w") as fh:
        fh.write(json.dumps(c))
    return ["check", name], None, {"forged": True}


def case_dataset_edit(rng, ctx):
    """A finished sweep whose manifest or chunk was edited, every hash recomputed: the same command repairs or refuses."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from vfcert.dataset import MANIFEST, values_hash
    from vfcert.io import file_sha256
    from vfcert.commands import main
    out = "d" + str(rng.integers(1e9))
    argv = ["sweep", "--x", "-0.2", "0.2", "3", "--z", "0.8", "1.2", "3", "--kc-max", "24", "--ke-max", "2.4",
            "--chunk-size", "3", "--workers", "1", "--quiet", "--out", out]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        main(argv)
    mpath = os.path.join(out, MANIFEST)
    with open(mpath) as fh:
        m = json.load(fh)
    genuine = {k: v["values_sha256"] for k, v in m["chunks"].items()}
    edit = rng.choice(["swap", "forge", "n_items"])
    if edit == "swap":
        a, b = m["chunks"]["0"], m["chunks"]["1"]
        pa_, pb_ = os.path.join(out, a["file"]), os.path.join(out, b["file"])
        os.replace(pa_, pa_ + ".t")
        os.replace(pb_, pa_)
        os.replace(pa_ + ".t", pb_)
        for key in ("sha256", "values_sha256"):
            a[key], b[key] = b[key], a[key]
    elif edit == "forge":
        rec = m["chunks"][str(int(rng.integers(3)))]
        path = os.path.join(out, rec["file"])
        table = pq.read_table(path)
        rows = table.to_pylist()
        for r in rows:
            r["K_c"] = (2 * np.array(r["K_c"])).tolist()  # gains x2, gamma kept
        new = pa.Table.from_pylist(rows)
        digest = values_hash(new.to_pylist())
        meta = {k.decode(): v.decode() for k, v in table.schema.metadata.items()}
        meta["vfcert.values_sha256"] = digest
        pq.write_table(new.replace_schema_metadata(meta), path)
        rec["sha256"], rec["values_sha256"] = file_sha256(path), digest
    else:
        m["n_items"] = max(1, int(m.get("n_items", 9)) // 2)
    with open(mpath, "w") as fh:
        fh.write(json.dumps(m, sort_keys=True) + "\n")
    return argv, None, {"dataset": (out, genuine)}



_BARE_FAULTS = ("honest", "case_twin", "prefixed_and_nested", "yaml_duplicate", "bool", "string", "yaml11",
                "yaml_tag", "date", "complex", "deep", "anchor", "utf16", "long_field", "npy_header", "zeros_member",
                "member_twice", "with_and_without_npy", "prepended", "local_encryption", "mat_twice", "mat_logical",
                "disguised_gain_set")


def _bare_bytes(rng, ext, K_c, K_e, p_d, fault):
    """The bytes of a bare gain file of ``ext`` with one fault of the reader discipline (or none)."""
    import zipfile

    from scipy.io import savemat

    def npy(a):
        buf = io.BytesIO()
        np.save(buf, np.asarray(a), allow_pickle=False)
        return buf.getvalue()

    def zipped(members):
        import warnings
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as z, warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # a member twice is the point of the case
            for name, data in members:
                z.writestr(name, data)
        return buf.getvalue()

    def mat(fields, compress=True):
        buf = io.BytesIO()
        savemat(buf, fields, do_compression=compress)
        return buf.getvalue()

    twin = rng.choice(["k_c", "Kc", "KC", "vfcert.K_c"])
    if ext == ".npz":
        members = [("K_c.npy", npy(K_c)), ("K_e.npy", npy(K_e)), ("p_d.npy", npy(p_d))]
        extra = {"case_twin": [(twin + ".npy", npy(3 * K_c))], "bool": [("K_e.npy", None)],
                 "member_twice": [("K_c.npy", npy(5 * K_c))], "with_and_without_npy": [("K_c", npy(5 * K_c))],
                 "npy_header": [("z.npy", b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', 'fortran_order': False, "
                                          b"'shape': (1000000000000,), }" + b" " * 52 + b"\n")],
                 "zeros_member": [("z.npy", npy(np.zeros(int(rng.integers(3, 9)) << 20)))]}.get(fault, [])
        if fault == "bool":
            members[1] = ("K_e.npy", npy(np.ones(6, bool)))
            extra = []
        if fault == "complex":
            members[0] = ("K_c.npy", npy(K_c + 1j))
        data = zipped(members + extra)
        if fault == "prepended":
            data = zipped([("x.npy", npy(1.0))]) + data
        if fault == "local_encryption":
            data = bytearray(data)
            data[6] |= 1
            data = bytes(data)
        return data
    if ext == ".mat":
        fields = {"K_c": K_c, "K_e": K_e, "p_d": p_d}
        if fault == "case_twin":
            fields["k_c" if "." in twin else twin] = 3 * K_c  # a MAT name holds no '.': vfcert.K_c is no MAT name
        elif fault == "complex":
            fields["K_c"] = K_c + 1j
        elif fault == "mat_logical":
            fields["K_e"] = np.ones((6, 6), bool)
        elif fault == "string":
            fields["K_e"] = "24"
        elif fault == "zeros_member":
            fields["z"] = np.zeros(int(rng.integers(3, 9)) << 20)
        if fault == "mat_twice":
            return mat(fields, compress=False) + mat({"K_c": 3 * K_c}, compress=False)[128:]
        return mat(fields, compress=bool(rng.random() < 0.7))
    flat = {"K_c": np.diag(K_c).tolist() if rng.random() < 0.5 else K_c.ravel().tolist(),
            "K_e": float(K_e[0, 0]), "p_d": p_d.tolist()}
    if ext == ".json":
        obj = dict(flat)
        if fault == "case_twin":
            obj[twin] = 72.0
        elif fault == "bool":
            obj["K_e"] = True
        elif fault == "string":
            obj["K_e"] = repr(float(K_e[0, 0]))
        elif fault == "deep":
            return b'{"K_c": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
        text = json.dumps(obj)
        return text.encode("utf-16") if fault == "utf16" else text.encode()
    if ext == ".csv":
        rows = [f"K_c,{','.join(map(repr, flat['K_c']))}", f"K_e,{flat['K_e']!r}", "p_d," + ",".join(map(repr, flat["p_d"]))]
        if fault == "case_twin":
            rows.append(f"{twin},72")
        elif fault == "string":
            rows[1] = "K_e," + rng.choice(["\u0662\u0664", "\uff12\uff14", "2_4", "yes"])
        elif fault == "long_field":
            rows[1] = "K_e," + "2" * 200_000
        text = "\n".join(rows) + "\n"
        return text.encode("utf-16") if fault == "utf16" else text.encode()
    params = {"K_c": "[" + ", ".join(map(repr, flat["K_c"])) + "]", "K_e": repr(flat["K_e"]),
              "p_d": "[" + ", ".join(map(repr, flat["p_d"])) + "]"}
    extra = ""
    if fault == "case_twin":
        params[twin] = "72.0"
    elif fault == "prefixed_and_nested":
        params["vfcert.K_c"] = params.pop("K_c")
        params["vfcert"] = "{K_c: 72.0}"
    elif fault == "yaml_duplicate":
        extra = "    K_c: 72.0\n"
    elif fault == "bool":
        params["K_e"] = "true"
    elif fault == "string":
        params["K_e"] = "'24'"
    elif fault == "yaml11":
        params["K_e"] = rng.choice(["yes", "on", "030", "2_4", "1:20", "0b11"])
    elif fault == "yaml_tag":
        params["K_e"] = "!!binary MjQ="
    elif fault == "date":
        params["K_e"] = "2024-01-01"
    elif fault == "deep":
        params["K_e"] = "[" * 100_000 + "]" * 100_000
    elif fault == "anchor":
        params["K_e"] = "&a 2.4"
        params["x"] = "*a"
    text = "/**:\n  ros__parameters:\n" + "".join(f"    {k}: {v}\n" for k, v in params.items()) + extra
    return text.encode("utf-16") if fault == "utf16" else text.encode()


def case_bare(rng, ctx):
    """A bare gain file of any format, honest or with one fault of the reader discipline (the issue's catalogue):
    an honest one certifies, a faulty one is refused in one line within 2 s and 200 MB, and a vfcert gain set in
    disguise (a compressed .mat or an escaped YAML key, its gains edited) is never certified afresh."""
    ext = str(rng.choice([".json", ".yaml", ".csv", ".npz", ".mat"]))
    fault = str(rng.choice(_BARE_FAULTS))
    name = "b" + str(rng.integers(1e9)) + ext
    if fault == "disguised_gain_set":
        ext = str(rng.choice([".mat", ".yaml"]))
        name = name.rsplit(".", 1)[0] + ext
        with open(ctx["formats"][ext], "rb") as fh:
            data = fh.read()
        if ext == ".mat":
            from scipy.io import loadmat, savemat
            m = {k: v for k, v in loadmat(io.BytesIO(data)).items() if not k.startswith("__")}
            m["K_c"] = m["K_c"] * float(rng.choice([0.5, 2.0]))
            buf = io.BytesIO()
            savemat(buf, m, do_compression=True)
            data = buf.getvalue()
        else:
            text = data.decode().replace("      certificate_json:", '      "certificate\\x5fjson":')
            data = re.sub(r"K_c: \[([0-9.]+)", lambda mm: f"K_c: [{float(mm.group(1)) / 2!r}", text, count=1).encode()
        with open(name, "wb") as fh:
            fh.write(data)
        return ["gamma", "--gains", name, "--json"], None, {"forged": True, "fast": True}
    k = float(10 ** rng.uniform(0.5, 2))
    K_c, K_e, p_d = np.diag(rng.uniform(0.5, 2, 6) * k), k * 0.1 * np.eye(6), np.array([0.0, 0.0, 1.0])
    if ext in (".json", ".yaml", ".csv"):
        K_c = np.diag(np.round(np.diag(K_c), 6))
        K_e = round(float(K_e[0, 0]), 6) * np.eye(6)
    applies = {".npz": ("honest", "case_twin", "bool", "complex", "member_twice", "with_and_without_npy",
                        "npy_header", "zeros_member", "prepended", "local_encryption"),
               ".mat": ("honest", "case_twin", "complex", "mat_logical", "string", "zeros_member", "mat_twice"),
               ".json": ("honest", "case_twin", "bool", "string", "deep", "utf16"),
               ".csv": ("honest", "case_twin", "string", "long_field", "utf16"),
               ".yaml": ("honest", "case_twin", "prefixed_and_nested", "yaml_duplicate", "bool", "string", "yaml11",
                         "yaml_tag", "date", "deep", "anchor", "utf16")}[ext]
    if fault not in applies:
        fault = str(rng.choice(applies))
    with open(name, "wb") as fh:
        fh.write(_bare_bytes(rng, ext, K_c, K_e, p_d, fault))
    if fault == "honest":
        return ["gamma", "--gains", name, "--json"], None, {"fast": False}
    return ["gamma", "--gains", name], None, {"refuse": True, "forged": True, "fast": True}


def case_roa_load(rng, ctx):
    """A saved ``roa --out`` result with one number edited: ``roa --load`` refuses it (never shown as proven)."""
    d = json.loads(json.dumps(ctx["roa_saved"]))
    field = str(rng.choice(["level_proven", "rho_star", "radius_translation_mm", "level_sampled", "gamma_theorem2",
                            "local_gamma", "K_c", "missing", "extra", "bool"]))
    if field == "K_c":
        d["K_c"] = [[float(i == j) for j in range(6)] for i in range(6)]
    elif field == "missing":
        d.pop(str(rng.choice(sorted(d))))
    elif field == "extra":
        d["note"] = 1
    elif field == "bool":
        d["K_c"][0][0] = True
    elif d.get(field) is None:
        d[field] = 1.0
    else:
        d[field] = d[field] * float(rng.choice([0.5, 1.001, 100.0]))
    name = "l" + str(rng.integers(1e9)) + ".json"
    with open(name, "w") as fh:
        fh.write(json.dumps(d))
    return ["roa", "--load", name, "--json"], None, {"forged": True, "refuse": True}


CASES = {"gamma": (case_gamma, 0.28), "design": (case_design, 0.14), "check": (case_check, 0.18),
         "simulate": (case_simulate, 0.11), "sweep": (case_sweep, 0.07), "report": (case_report, 0.01),
         "misc": (case_misc, 0.02), "api": (None, 0.10), "formats": (case_formats, 0.05),
         "special": (case_special, 0.02), "near_fmin": (case_near_fmin, 0.015), "process": (None, 0.003),
         "calibration": (case_calibration, 0.02), "schedule": (case_schedule, 0.01),
         "container": (case_container, 0.02), "oversized": (case_oversized, 0.01), "roa": (case_roa, 0.01),
         "roa_record": (case_roa_record, 0.01), "dataset_edit": (case_dataset_edit, 0.01),
         "bare": (case_bare, 0.05), "roa_load": (case_roa_load, 0.01)}


ctx_study_holder = {}  # the fuzz run's study (for the report-kill case), set by fuzz()


def run_process(rng, work):
    """One out-of-process case: Ctrl-C, two writers into one folder, or a cluster without workers."""
    import signal
    import subprocess
    found = {k: 0 for k in FAILURES}
    vf = [sys.executable, "-m", "vfcert"]
    sweep = ["sweep", "--x", "-0.3", "0.3", "6", "--z", "0.6", "1.5", "6", "--ke-max", "2.4", "--quiet",
             "--chunk-size", "4", "--workers", "1"]
    which = rng.choice(["sigint", "concurrent", "no-workers", "sigint-cluster-start", "report-kill",
                        "stopped-peer", "foreign-peer", "sigterm"])
    detail = which
    try:
        if which in ("stopped-peer", "foreign-peer"):
            ok, detail = _cluster_fault(rng, work, vf, sweep, which)
        elif which == "sigterm":  # SIGTERM at any moment from 0.5 s (vfcert's first instruction) on: 143 or done
            cmd = rng.choice(["sweep", "montecarlo", "simulate"])
            out = os.path.join(work, f"t{rng.integers(1e9)}")
            argv = {"sweep": sweep + ["--kc-max", "24", "--out", out + "/", "--x", "-0.3", "0.3", "30"],
                    "montecarlo": ["montecarlo", "--gains", ctx_study_holder["gains"], "--runs", "200", "--out", out,
                                   "--quiet", "--workers", "1"],
                    "simulate": ["simulate", "--kc", "24", "--ke", "2.4", "--duration", "3000", "--quiet"]}[cmd]
            p = subprocess.Popen(vf + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                 start_new_session=True, cwd=work)
            time.sleep(float(rng.uniform(0.5, 6.0)))
            p.send_signal(signal.SIGTERM)
            _, err = p.communicate(timeout=60)
            lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("preparing")]
            left = []
            for _ in range(25):
                try:
                    os.killpg(p.pid, 0)
                    time.sleep(0.2)
                except ProcessLookupError:
                    break
            else:
                left = ["process group"]
            for d, _, files in os.walk(work):
                left += [f for f in files if f == ".vfcert.lock" or f.startswith(".vfcert-tmp-")]
            ok = ((p.returncode == 143 and len(lines) == 1 and "terminated" in lines[0]) or
                  (p.returncode == 0)) and not left
            detail = f"sigterm {cmd}: exit {p.returncode}, left {left}, {err[-300:]}"
        elif which == "sigint":
            cmd = rng.choice(["simulate", "sweep"])
            argv = (["simulate", "--kc", "24", "--ke", "2.4", "--duration", "3000", "--quiet"] if cmd == "simulate"
                    else sweep + ["--kc-max", "24", "--out", f"p{rng.integers(1e9)}/", "--x", "-0.3", "0.3", "60"])
            p = subprocess.Popen(vf + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                 start_new_session=True, cwd=work,
                                 preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
            time.sleep(float(rng.uniform(1.5, 4.0)))
            os.killpg(p.pid, signal.SIGINT)
            _, err = p.communicate(timeout=60)
            lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("preparing")]
            ok = (p.returncode == 130 and len(lines) == 1) or (p.returncode == 0 and not lines)
            detail = f"sigint {cmd}: exit {p.returncode}, {err[-300:]}"
        elif which == "sigint-cluster-start":  # Ctrl-C while the local Dask cluster starts (or just after)
            p = subprocess.Popen(vf + sweep[:-2] + ["--kc-max", "24", "--out", f"k{rng.integers(1e9)}/", "--workers",
                                                    "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True, start_new_session=True, cwd=work,
                                 preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
            time.sleep(float(rng.uniform(0.3, 4.0)))
            os.killpg(p.pid, signal.SIGINT)
            t_int = time.time()
            _, err = p.communicate(timeout=60)
            lines = [ln for ln in err.splitlines() if ln.strip() and "dashboard" not in ln
                     and not ln.startswith(("preparing", "1 chunks", "9 chunks"))]
            alive = True
            for _ in range(25):
                try:
                    os.killpg(p.pid, 0)
                except ProcessLookupError:
                    alive = False
                    break
                time.sleep(0.2)
            ok = (p.returncode in (0, 130) and len(lines) <= 1 and not alive and time.time() - t_int < 15)
            detail = f"sigint at cluster start: exit {p.returncode}, group alive {alive}, {err[-300:]}"
        elif which == "report-kill":  # SIGKILL while a report re-renders over an existing one: old or new set
            from vfcert.io import SET_INDEX, check_set
            out = os.path.join(work, f"rep{rng.integers(1e9)}")
            study = os.path.join(work, "study-for-kill.json")
            if not os.path.exists(study):
                with open(study, "w") as fh:
                    json.dump(ctx_study_holder["study"], fh)
            base = vf + ["report", "--load", study, "--out", out, "--quiet"]
            first = subprocess.run(base, capture_output=True, text=True, timeout=300)
            p = subprocess.Popen(base, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            time.sleep(float(rng.uniform(0.0, 12.0)))
            p.kill()
            p.wait()
            names = set(os.listdir(out))
            mixed = False
            for n in names - {SET_INDEX}:
                try:
                    check_set(os.path.join(out, n))
                except Exception:  # noqa: BLE001 - a file the index does not name: a mixed set
                    mixed = True
            litter = [n for n in names if n.startswith(".vfcert") and n != SET_INDEX]
            # a whole set (the old or the new), or a swap cut short: some files of one run and no index
            ok = first.returncode == 0 and not mixed and ({"results.json", "report.html", "report.pdf"} <= names
                                                          or SET_INDEX not in names)
            detail = f"report kill: first exit {first.returncode}, mixed {mixed}, litter {litter}, files {sorted(names)}"
        elif which == "concurrent":
            out = f"c{rng.integers(1e9)}/"
            ps = [subprocess.Popen(vf + sweep + ["--kc-max", kc, "--out", out], stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True, cwd=work) for kc in ("24", "30")]
            codes = [p.wait(timeout=120) for p in ps]
            from vfcert.dataset import Dataset
            ds = Dataset.open(os.path.join(work, out))
            ok = sorted(codes) == [0, 2] and ds.complete
            detail = f"concurrent: exits {' and '.join(map(str, sorted(codes)))}"
        else:
            sched, address = _start_scheduler()
            try:
                p = subprocess.run(vf + sweep[:-2] + ["--kc-max", "24", "--out", f"n{rng.integers(1e9)}/",
                                                      "--scheduler", address, "--cluster-timeout", "2"],
                                   capture_output=True, text=True, timeout=60, cwd=work)
            finally:
                sched.kill()
                sched.wait()
            lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
            ok = p.returncode == 3 and len(lines) == 1
            detail = f"no workers: exit {p.returncode}, {p.stderr[-300:]}"
    except subprocess.TimeoutExpired:
        found["hangs"] += 1
        return found, detail, None
    if not ok:
        found["process_failures"] += 1
    return found, detail, re.split(r",| after", detail, maxsplit=1)[0]  # the outcome, tallied in the summary


def _start_scheduler():
    """A ``dask scheduler`` on a free local port, once it listens: ``(process, address)``."""
    import socket
    import subprocess
    with socket.socket() as s_:
        s_.bind(("127.0.0.1", 0))
        port = s_.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                             "--port", str(port), "--no-dashboard"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 30
    while time.time() < deadline:
        with socket.socket() as s_:
            if s_.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.2)
    return proc, f"tcp://127.0.0.1:{port}"


def _cluster_fault(rng, work, vf, sweep, which):
    """A worker or scheduler SIGSTOPped mid-sweep, or a peer that is not Dask: one line, in time."""
    import signal
    import socket
    import subprocess
    import threading
    timeout = float(rng.uniform(3.0, 8.0))
    out = os.path.join(work, f"f{rng.integers(1e9)}")
    run_argv = vf + sweep[:-2] + ["--kc-max", "24", "--out", out, "--x", "-0.3", "0.3", "40",
                                  "--cluster-timeout", f"{timeout:.1f}"]
    procs, conns = [], []
    try:
        if which == "foreign-peer":
            srv = socket.socket()
            srv.bind(("127.0.0.1", 0))
            srv.listen(4)
            http = bool(rng.random() < 0.5)

            def serve():  # accept and say nothing, or answer like a web server
                srv.settimeout(60)
                try:
                    while True:
                        c, _ = srv.accept()
                        conns.append(c)
                        if http:
                            c.recv(4096)
                            c.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 11\r\n\r\nbad request" * 50)
                except OSError:
                    pass
            threading.Thread(target=serve, daemon=True).start()
            conns.append(srv)
            t0 = time.time()
            p = subprocess.run(run_argv + ["--scheduler", f"tcp://127.0.0.1:{srv.getsockname()[1]}"],
                               capture_output=True, text=True, timeout=timeout + 60, cwd=work)
            took = time.time() - t0
            lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
            ok = (p.returncode in (2, 3) and len(lines) == 1 and "internal error" not in lines[0]
                  and took < timeout + CLUSTER_GRACE)
            return ok, f"{'http' if http else 'silent'} peer: exit {p.returncode} after {took:.1f} s, {p.stderr[-300:]}"
        sched, address = _start_scheduler()
        procs.append(sched)
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                       "--nthreads", "1", "--no-dashboard", "--no-nanny"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        p = subprocess.Popen(run_argv + ["--scheduler", address], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=work)
        first_chunk = os.path.join(out, "chunk-000001.parquet")
        deadline = time.time() + 60  # mid-sweep: after its first chunk, or a moment later
        while time.time() < deadline and p.poll() is None and not os.path.exists(first_chunk):
            time.sleep(0.1)
        started = os.path.exists(first_chunk)
        time.sleep(float(rng.uniform(0.0, 1.0)))
        stopped = "worker" if rng.random() < 0.5 else "scheduler"
        procs[1 if stopped == "worker" else 0].send_signal(signal.SIGSTOP)
        t0 = time.time()
        try:
            _, err = p.communicate(timeout=timeout + 60)
        except subprocess.TimeoutExpired:
            p.kill()
            _, err = p.communicate()
            return False, (f"stopped {stopped} ({'after' if started else 'before'} the first chunk): still running "
                           f"{timeout + 60:.0f} s after, {err[-300:]}")
        took = time.time() - t0
        lines = [ln for ln in err.splitlines() if ln.strip()]
        # the sweep may finish in the moment before the stop: exit 0 and silent is right then;
        # otherwise the one line names the peer that stopped
        named = bool(lines) and ("scheduler does not answer" in lines[0] if stopped == "scheduler"
                                 else "worker" in lines[0] and "scheduler does not answer" not in lines[0])
        ok = ((p.returncode == 3 and len(lines) == 1 and named and took < timeout + CLUSTER_GRACE)
              or (p.returncode == 0 and not lines))
        return ok, f"stopped {stopped}: exit {p.returncode} after {took:.1f} s (timeout {timeout:.1f}), {err[-300:]}"
    finally:
        for q in procs:
            q.send_signal(signal.SIGCONT)
            q.kill()
            q.wait()
        for c in conns:
            c.close()


def _strict_json(text):
    def bad(constant):
        raise ValueError(f"non-standard JSON constant {constant}")
    return json.loads(text, parse_constant=bad)


def _verify_region(obj):
    """A printed region of attraction, re-checked: its proven bound at its level, rho*, the decay condition."""
    from vfcert.certify.model import K
    from vfcert.certify.noise import E_n
    from vfcert.certify.realloop.lmi import decay_matrix
    from vfcert.certify.realloop.proof import n_ratio_bound, visibility_level
    Kc, Ke, pd = np.array(obj["K_c"]), np.array(obj["K_e"]), np.array(obj["p_d"])
    cam = obj["camera"]
    po = np.array(cam["features"])
    b = n_ratio_bound(obj["level_proven"], pd, np.eye(3), po)
    c_vis, _ = visibility_level(pd, np.eye(3), po, cam["min_depth"], cam["focal_length"],
                                tuple(cam["image_size"]) if cam["image_size"] else None)
    tau = obj["proof"]["tau"]
    return (b.ratio <= obj["rho_star"] * (1 + 1e-12) and b.e_bound < 1 and obj["level_proven"] <= c_vis
            and np.linalg.eigvalsh(decay_matrix(K(Kc, Ke, pd), E_n(Ke), b.ratio, tau))[0] > 0)


def _verify_output(obj):
    """Independent eigenvalue checks of a certificate printed as JSON; True when it holds."""
    from vfcert.certify.checks import classify_invariance
    from vfcert.certify.kinds.tight import tight_lmi
    from vfcert.certify.model import K, P
    if isinstance(obj, dict) and obj.get("kind") == "vfcert-roa" and obj.get("level_proven"):
        if not _verify_region(obj):
            return False
    if not isinstance(obj, dict) or "K_c" not in obj or obj.get("gamma_theorem2") is None:
        return True
    Kc, Ke, pd = np.array(obj["K_c"]), np.array(obj["K_e"]), np.array(obj["p_d"])
    _, Ke_cert = classify_invariance(Ke)
    if np.linalg.eigvalsh(P(Kc, Ke_cert, pd, obj["gamma_theorem2"]))[0] < 0:
        return False
    if obj.get("gamma_tight") is not None:
        if np.linalg.eigvalsh(tight_lmi(K(Kc, Ke_cert, pd), np.array(obj["alpha"]), obj["gamma_tight"]))[0] < 0:
            return False
    lin = obj.get("gamma_linear")
    return lin is None or all(lin <= g * (1 + 1e-9) for g in (obj["gamma_theorem2"], obj.get("gamma_tight") or math.inf))


PEAK_REFUSAL_MB = [0.0]  # the largest memory a refusal added in this run, for the summary


def _memory_kb(field):
    """A field of /proc/self/status in kB (``VmRSS``, ``VmHWM``); 0 where there is none (not Linux)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return float(line.split()[1])
    except OSError:
        pass
    return 0.0


def _reset_peak_memory():
    """Reset the process's peak resident memory (Linux: clear_refs 5) and return the resident memory now, kB."""
    import gc
    gc.collect()
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass
    return _memory_kb("VmRSS")


class _Hang(BaseException):
    pass


def _alarm(signum, frame):
    raise _Hang


def run_cli(argv, out_file, expect=None):
    import signal
    from vfcert.commands import main
    expect = expect or {}
    stdout, stderr = io.StringIO(), io.StringIO()
    before = out_file is not None and os.path.exists(out_file)
    escaped = None
    import warnings
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        hung = False
        previous = signal.signal(signal.SIGALRM, _alarm)
        signal.alarm(60 if expect.get("bracket") else 10 if expect.get("refuse") else 600)
        rss_before = _reset_peak_memory() if expect.get("fast") else None
        t_main = time.perf_counter()
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 2
        except _Hang:
            hung, rc = True, None
        except BaseException:  # noqa: B036 - anything escaping main is a traceback
            escaped = traceback.format_exc()
            rc = None
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous)
    found = {k: 0 for k in FAILURES}
    if rss_before is not None:
        extra_mb = (_memory_kb("VmHWM") - rss_before) / 1024
        PEAK_REFUSAL_MB[0] = max(PEAK_REFUSAL_MB[0], extra_mb)
        if extra_mb > REFUSAL_MB:
            found["heavy_refusals"] += 1
    if expect.get("fast") and not hung and time.perf_counter() - t_main > REFUSAL_SECONDS:
        found["slow_refusals"] += 1
        found["hangs"] += 1
        return found, "hung", None
    if expect.get("forged") and rc == 0:
        found["forged_accepted"] += 1
    if expect.get("dataset") and rc == 0:  # kept only if every chunk holds its genuine rows again
        from vfcert.dataset import MANIFEST
        folder, genuine = expect["dataset"]
        with open(os.path.join(folder, MANIFEST)) as fh:
            now = {k: v["values_sha256"] for k, v in json.load(fh)["chunks"].items()}
        try:
            import vfcert
            vfcert.read_dataset(folder)
            readable = True
        except Exception:  # noqa: BLE001 - a reader refusing what the resume kept
            readable = False
        if now != genuine or not readable:
            found["forged_accepted"] += 1
    if expect.get("refuse") and rc != 2:
        found["wrong_exit_codes"] += 1
    if expect.get("bracket"):
        try:
            obj = _strict_json(stdout.getvalue())
            lo, up = obj.get("gamma_sampled_lower"), obj.get("gamma_sampled_upper")
            if rc != 0 or (obj.get("stable_at_frame_rate") and (lo is None or (up is not None and up < lo)
                                                                 or (up is None and "gamma_sampled_reason" not in obj))):
                found["bracket_errors"] += 1
        except (ValueError, AttributeError):
            found["bracket_errors"] += 1
    err = stderr.getvalue()
    err_lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("preparing the compiled")]
    if escaped or rc == 1 or "Traceback" in err:
        found["tracebacks"] += 1
    elif rc not in (0, 2, 3):
        found["wrong_exit_codes"] += 1
    usage = rc == 2 and bool(err_lines) and err_lines[0].startswith("usage:")  # bare `vfcert`: its usage
    if rc == 2 and len(err_lines) != 1 and not usage:
        found["multi_line_errors"] += 1
    if any(issubclass(w.category, RuntimeWarning) for w in caught):
        found["stray_warnings"] += 1
        err += " | " + "; ".join(f"{w.filename}:{w.lineno}: {w.message}" for w in caught)
    if "--json" in argv and rc in (0, 3) and "--help" not in argv:
        try:
            obj = _strict_json(stdout.getvalue())
            if not _verify_output(obj):
                found["unverified_certificates"] += 1
        except ValueError:
            found["invalid_json"] += 1
    if out_file is not None and rc != 0 and not before and os.path.isfile(out_file):
        found["files_left_behind"] += 1
    return found, (escaped or err)[-500:], rc


def run_api(rng):
    """A random Python API call: success, or one of vfcert's errors."""
    import vfcert
    from vfcert.errors import VfcertError
    found = {k: 0 for k in FAILURES}
    values = [24, 2.4, -1, 0, np.nan, np.inf, "24", None, [1, 2], [24] * 6, np.eye(6) * (1 + 1j),
              np.eye(6) * 24, np.float32(3), np.int64(5), {"a": 1}, [[1] * 6] * 6, 1e300, True]
    pick = lambda: values[int(rng.integers(len(values)))]  # noqa: E731
    pose = [[0, 0, 1], [0, 0, -1], [np.nan, 0, 1], "pose", None, [0, 0], [0.1, 0.2, 1.5], [1e300, 0, 1]]
    which = rng.choice(["certify", "limits", "design", "simulate", "camera", "gainset"])
    try:
        if which == "certify":
            c = vfcert.certify_gains(pick(), pick(), pose[int(rng.integers(len(pose)))])
            if not c.verified or not _verify_output(c.to_dict()):
                found["unverified_certificates"] += 1
        elif which == "limits":
            vfcert.Limits(kc_max=pick(), ke_max=pick(), rate_max=pick() if rng.random() < 0.3 else None)
        elif which == "design":
            vfcert.design(pose[int(rng.integers(len(pose)))], rng.choice(["scalar", "diagonal", "x"]),
                          vfcert.Limits(kc_max=float(rng.uniform(1, 100)), ke_max=float(rng.uniform(0.1, 100))),
                          target_gamma=pick() if rng.random() < 0.2 else None,
                          objective="effort" if rng.random() < 0.2 else "gamma")
        elif which == "simulate":
            vfcert.simulate(pick(), pick(), pose[int(rng.integers(len(pose)))],
                            config=vfcert.LoopConfig(step=0.01, frame_rate=None if rng.random() < 0.5 else pick()))
        elif which == "camera":
            from vfcert.certify.sampled.bracket import Camera
            Camera(pick(), pick() if rng.random() < 0.5 else 0, pick() if rng.random() < 0.3 else None)
        else:
            vfcert.GainSet.load(str(pick()))
    except VfcertError:
        pass
    except Exception:
        found["foreign_exceptions"] += 1
        return found, traceback.format_exc()[-500:], None
    return found, "", 0


def _setup(ctx_dir):
    """Valid gain files and a study results file to mutate."""
    import vfcert
    from vfcert.io import atomic_write
    files = []
    for i, (structure, limits) in enumerate([("scalar", vfcert.Limits(kc_max=24, ke_max=2.4)),
                                              ("diagonal", vfcert.Limits(kc_max=100, ke_max=100, rate_max=60))]):
        path = os.path.join(ctx_dir, f"g{i}.json")
        vfcert.design([0, 0, 1], structure, limits).save(path)
        files.append(path)
    with open(files[1]) as fh:
        content = json.load(fh)
    formats = {}
    for ext in (".yaml", ".csv", ".npz", ".mat"):
        formats[ext] = os.path.join(ctx_dir, f"g1{ext}")
        vfcert.GainSet.load(files[1]).save(formats[ext])
    study_path = os.path.join(ctx_dir, "study.json")
    if not os.path.exists(study_path):
        study = vfcert.run_study(progress=False)
        atomic_write(study_path, json.dumps(study.to_dict()))
    with open(study_path) as fh:
        study = json.load(fh)
    bomb = os.path.join(ctx_dir, "bomb.npz")
    if not os.path.exists(bomb):
        import zipfile
        with zipfile.ZipFile(bomb + ".tmp", "w", zipfile.ZIP_DEFLATED) as z:
            with z.open("K_c.npy", "w", force_zip64=True) as fh:
                fh.write(b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', 'fortran_order': False, 'shape': (134217728,), }"
                         .ljust(128 - 1) + b"\n")
                block = bytes(2 ** 24)
                for _ in range(64):
                    fh.write(block)
        os.replace(bomb + ".tmp", bomb)
    from vfcert.certify.realloop.proof import roa_record
    from vfcert.sim.roa.analysis import region_of_attraction
    import dataclasses
    gs = vfcert.GainSet.load(files[1])
    c = gs.certificate
    roa = region_of_attraction(c.K_c, c.K_e, c.p_d, samples=300)
    roa_content = dataclasses.replace(gs, real_loop=roa_record(roa)).content()
    roa_saved = roa.to_dict()
    return {"roa_saved": roa_saved, "gainfiles": files, "content": content, "study": study, "formats": formats, "roa_content": roa_content,
            "npz_bomb": bomb}


def fuzz(cases, seed, quiet=False, cache=None, only=None):
    rng = np.random.default_rng(seed)
    cache = cache or tempfile.mkdtemp(prefix="vfcert-fuzz-cache-")
    ctx = _setup(cache)
    ctx_study_holder["study"] = ctx["study"]
    ctx_study_holder["gains"] = ctx["gainfiles"][0]
    work = tempfile.mkdtemp(prefix="vfcert-fuzz-")
    names = list(CASES) if only is None else [only]
    probs = np.array([CASES[n][1] for n in names])
    totals = {k: 0 for k in FAILURES}
    per_kind = {n: {"cases": 0, "exit": {}, "seconds": 0.0} for n in names}
    examples = []
    cwd = os.getcwd()
    t0 = time.perf_counter()
    os.chdir(work)
    try:
        for i in range(cases):
            kind = names[int(rng.choice(len(names), p=probs / probs.sum()))]
            t_case = time.perf_counter()
            if kind == "api":
                found, detail, rc = run_api(rng)
                argv = ["<api>"]
            elif kind == "process":
                found, detail, rc = run_process(rng, work)
                argv = ["<process>"]
            else:
                made = CASES[kind][0](rng, ctx)
                argv, out, expect = made if len(made) == 3 else (*made, None)
                found, detail, rc = run_cli(argv, out, expect)
            leftovers = [f for f in os.listdir(work) if f.startswith(".vfcert-")]
            if leftovers:
                found["files_left_behind"] += 1
                for f in leftovers:
                    shutil.rmtree(os.path.join(work, f), ignore_errors=True) if os.path.isdir(f) else os.unlink(f)
            per_kind[kind]["cases"] += 1
            per_kind[kind]["seconds"] += time.perf_counter() - t_case
            per_kind[kind]["exit"][rc] = per_kind[kind]["exit"].get(rc, 0) + 1
            for k, v in found.items():
                totals[k] += v
            what = {k: v for k, v in found.items() if v}
            if what and len(examples) < 20 and sum(1 for e in examples if e[2].keys() == what.keys()) < 3:
                examples.append((kind, argv, what, detail))
            if not quiet and (i + 1) % 500 == 0:
                sys.stderr.write(f"  {i + 1}/{cases} cases, {time.perf_counter() - t0:.0f} s\n")
    finally:
        os.chdir(cwd)
        shutil.rmtree(work, ignore_errors=True)
    return totals, per_kind, examples, time.perf_counter() - t0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cache", help="folder for the gain files and the study the cases mutate")
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument("--only", choices=list(CASES), help="one kind of case only")
    args = parser.parse_args(argv)
    totals, per_kind, examples, seconds = fuzz(args.cases, args.seed, args.quiet, args.cache, args.only)
    print(f"fuzz: {args.cases} cases, seed {args.seed}, {seconds:.0f} s")
    for kind, d in per_kind.items():
        codes = ", ".join(f"{k}: {v}" for k, v in sorted(d["exit"].items(), key=lambda kv: str(kv[0])))
        if kind == "process":  # which faults were drawn, and how each ended
            codes = "; ".join(f"{k} ({v}x)" for k, v in sorted(d["exit"].items(), key=lambda kv: str(kv[0])))
            print(f"  {kind:9s} {d['cases']:6d} cases in {d['seconds']:6.1f} s; outcomes {codes}")
            continue
        print(f"  {kind:9s} {d['cases']:6d} cases in {d['seconds']:6.1f} s; exit codes {codes}")
    for k in FAILURES:
        print(f"  {k:24s} {totals[k]}")
    print(f"  largest memory a refusal added: {PEAK_REFUSAL_MB[0]:.0f} MB (limit {REFUSAL_MB:.0f} MB)")
    for kind, argv, found, detail in examples:
        print(f"EXAMPLE {kind} {found}: {' '.join(map(str, argv))}\n    {detail.strip()[-300:]}")
    return 1 if any(totals.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
