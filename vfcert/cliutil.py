"""What every subcommand shares: argument types, option groups, tables, JSON and exit codes.

The bottom of the command line: :mod:`vfcert.cli` and the subcommands of
``certify``, ``sim`` and ``reports`` import from here and never from each other.
"""

import argparse
import json
import math
import sys

import numpy as np

from vfcert.errors import EXIT_STOPPED, InvalidInputError

__all__ = ["finite", "positive", "whole_frames", "parse_gain_spec", "format_table", "emit",
           "add_gain_options", "add_camera_options", "add_workers_options", "incomplete_exit", "CLUSTER_TIMEOUT"]

CLUSTER_TIMEOUT = 30.0
"""Default seconds without a scheduler or without workers before a run gives up (exit 3)."""


def finite(text):
    """argparse type: a finite real number."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def positive(text):
    """argparse type: a finite number > 0."""
    v = finite(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def whole_frames(text):
    """argparse type: a latency of 0 to 10 whole frames."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number of frames, got {text!r}") from None
    if v < 0 or v > 10:
        raise argparse.ArgumentTypeError(f"must be from 0 to 10 frames, got {text!r}")
    return v


def parse_gain_spec(spec, name):
    """``"24"`` -> 24 I6; ``"1,2,3,4,5,6"`` -> diag(1..6); 36 numbers -> the matrix, row-major."""
    what = "one number, six comma-separated numbers (the diagonal) or 36 (the matrix, row-major)"
    try:
        values = [float(v) for v in str(spec).replace(";", ",").split(",")]
    except ValueError:
        raise InvalidInputError(f"{name} must be {what}, got {spec!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise InvalidInputError(f"{name} must be finite, got {spec!r}")
    if len(values) == 1:
        values = values * 6
    if len(values) == 36:
        return np.array(values).reshape(6, 6)
    if len(values) != 6:
        raise InvalidInputError(f"{name} must be {what}, got {len(values)}")
    return np.diag(values)


def format_table(rows, headers=("quantity", "value")):
    """Plain aligned text table (no trailing spaces)."""
    rows = [[str(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    line = "  ".join(h.ljust(w) for h, w in zip(headers, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(line.rstrip() for line in out)


def emit(obj, as_json, table_rows):
    """Print ``obj`` as strict JSON, or ``table_rows`` as a table."""
    if as_json:
        print(json.dumps(obj, indent=2, sort_keys=True, allow_nan=False))
    else:
        print(format_table(table_rows))


def add_gain_options(p):
    """``--gains FILE`` or ``--kc/--ke SPEC``, and ``--pd``: the gain set of ``simulate``, ``calibration`` and ``roa``."""
    p.add_argument("--gains", metavar="FILE", help="gain-set file (instead of --kc/--ke)")
    p.add_argument("--kc", metavar="SPEC", help="K_c: one number (k I6), six diagonal entries or 36 (row-major) [1/s]")
    p.add_argument("--ke", metavar="SPEC", help="K_e: one number (k I6), six diagonal entries or 36 (row-major) [1/s]")
    p.add_argument("--pd", nargs=3, type=finite, metavar=("X", "Y", "Z"),
                   help="reference position p_d [m] (default 0 0 1)")


def add_camera_options(p, title="camera (the sampled loop a real camera runs)"):
    """``--frame-rate``, ``--delay``, ``--jitter``: one declaration for every subcommand."""
    g = p.add_argument_group(title)
    g.add_argument("--frame-rate", type=positive, metavar="HZ", help="camera frame rate F [Hz]")
    g.add_argument("--delay", type=whole_frames, metavar="D",
                   help="latency in whole frames (needs --frame-rate; default 0): frame k's inputs use the "
                        "image of frame k - D")
    g.add_argument("--jitter", type=positive, metavar="H_MAX",
                   help="aperiodic frames (needs --frame-rate): the largest frame interval h_max [s] (>= 1/F)")
    return g


def add_workers_options(p, chunk_size, unit):
    """``--workers``, ``--scheduler``, ``--chunk-size``, ``--cluster-timeout`` of the dataset commands."""
    g = p.add_argument_group("execution (datasets: in process, a local Dask cluster or a scheduler)")
    g.add_argument("--workers", type=int, metavar="N",
                   help="N worker processes on a local Dask cluster (1: in this process; default: the "
                        "machine's cores)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (tcp://host:port)")
    g.add_argument("--chunk-size", type=int, default=chunk_size, metavar="N",
                   help=f"{unit} a chunk (default {chunk_size})")
    g.add_argument("--cluster-timeout", type=positive, default=CLUSTER_TIMEOUT, metavar="S",
                   help=f"give up (exit 3, resumable) after S seconds without an answering scheduler or "
                        f"without workers; also the time to connect (default {CLUSTER_TIMEOUT:g})")
    return g


def incomplete_exit(ds, what):
    """0 for a complete dataset; else one line saying what is missing and how to resume, and 3."""
    if ds.complete:
        return 0
    missing = ds.manifest["n_chunks"] - len(ds.manifest["chunks"])
    sys.stderr.write(f"vfcert: {what} incomplete: {missing} of {ds.manifest['n_chunks']} chunks missing "
                     f"({ds.manifest['n_items'] - ds.n_rows} rows); run the same command again to resume\n")
    return EXIT_STOPPED
