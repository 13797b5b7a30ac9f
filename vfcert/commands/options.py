"""What every command shares: argument types, option groups, tables, JSON and exit codes.

The bottom of the command line: the parser (:mod:`vfcert.commands`) and every command module
import from here and never from each other.  The library is imported inside the functions that
need it, so that building the parser stays cheap.
"""

import argparse
import json
import math
import sys

import numpy as np

from vfcert.errors import EXIT_STOPPED, InvalidInputError
from vfcert.table import format_table

__all__ = ["ReadOptions", "refuse_beside", "refuse_pd_with_gains", "finite", "positive", "whole_frames", "parse_gain_spec", "format_table", "emit",
           "add_gain_options", "add_camera_options", "add_workers_options", "incomplete_exit", "CLUSTER_TIMEOUT",
           "add_command", "add_limits_options", "add_region_options", "limits_from_args", "region_from_args",
           "camera_from_args", "camera_rows", "gains_from_args", "dataset_row", "PD_HELP", "GAIN_HELP", "PD_DEFAULT",
           "add_file_argument", "file_from_args"]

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
    return v + 0.0  # -0 is 0: a signed zero reached numpy's ranges as an empty interval (high - low < 0)


def positive(text):
    """argparse type: a finite number > 0."""
    v = finite(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


MAX_NOISE_PX = 1e4
"""The largest pixel noise sigma an option takes [px]: larger than any image (1e300 overflowed its RMS)."""


def noise_pixels(text):
    """argparse type: a pixel noise sigma [px], finite and at most :data:`MAX_NOISE_PX` (its sign is the
    command's to check)."""
    v = finite(text)
    if abs(v) > MAX_NOISE_PX:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_NOISE_PX:g} px (larger than any image), got {text!r}")
    return v


def positive_noise_pixels(text):
    """argparse type: :func:`noise_pixels` and > 0."""
    v = noise_pixels(text)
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
    """``"24"`` -> 24 I6; ``"1,2,3,4,5,6"`` or ``["1", "2", ...]`` -> diag(1..6); 36 numbers -> the matrix, row-major.

    Numbers may be separated by commas, by spaces (several arguments), or both.
    """
    what = "one number, six numbers (the diagonal) or 36 (the matrix, row-major), separated by spaces or commas"
    if isinstance(spec, (list, tuple)):
        spec = ",".join(str(v) for v in spec)
    spec = ",".join(v for v in str(spec).replace(";", ",").replace(" ", ",").split(",") if v != "")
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


def emit(obj, as_json, table_rows):
    """Print ``obj`` as strict JSON, or ``table_rows`` as a table."""
    if as_json:
        print(json.dumps(obj, indent=2, sort_keys=True, allow_nan=False))
    else:
        print(format_table(table_rows))


def add_gain_options(p):
    """``--gains FILE`` or ``--kc/--ke SPEC``, and ``--pd``: the gain set of ``simulate``, ``calibration`` and ``roa``."""
    p.add_argument("--gains", metavar="FILE", help="gain-set file (instead of --kc/--ke/--pd: it carries its p_d)")
    p.add_argument("--kc", nargs="+", metavar="SPEC", help=GAIN_HELP.format("K_c"))
    p.add_argument("--ke", nargs="+", metavar="SPEC", help=GAIN_HELP.format("K_e"))
    p.add_argument("--pd", nargs=3, type=finite, metavar=("X", "Y", "Z"),
                   help="reference position p_d [m] (default 0 0 1)")


def add_camera_options(p, title="camera (the sampled loop a real camera runs)"):
    """``--frame-rate``, ``--delay``, ``--jitter``: one declaration for every subcommand."""
    g = p.add_argument_group(title)
    g.add_argument("--frame-rate", type=positive, metavar="HZ", help="camera frame rate F [Hz]")
    g.add_argument("--delay", type=whole_frames, metavar="D",
                   help="latency [frames] (needs --frame-rate; default 0): frame k's inputs use the "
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
                   help=f"give up (exit 3, resumable) after S [s] without an answering scheduler or "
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


def limits_from_args(args):
    """The :class:`~vfcert.certify.limits.Limits` of :func:`add_limits_options`."""
    from vfcert.certify.limits import Limits
    return Limits(kc_min=args.kc_min, kc_max=args.kc_max, ke_min=args.ke_min,
                  ke_max=args.ke_max, rate_max=args.rate_max, budget=args.budget)


def region_from_args(args):
    """The region of --region / --region-file, or None."""
    from vfcert.certify.region.polytope import box_region, load_region
    if args.region is not None and args.region_file is not None:
        raise InvalidInputError("give --region (a box) or --region-file (a polytope), not both")
    if args.region is not None:
        return box_region(args.region)
    if args.region_file is not None:
        return load_region(args.region_file)
    return None


def camera_from_args(args):
    """The :class:`~vfcert.certify.sampled.bracket.Camera` of ``--frame-rate``, ``--delay``, ``--jitter``."""
    from vfcert.certify.sampled.bracket import Camera
    if args.delay is not None and args.delay < 0:
        raise InvalidInputError(f"--delay must be a whole number of frames >= 0, got {args.delay}")
    return Camera(args.frame_rate, args.delay or 0, args.jitter)


def camera_rows(v):
    """The table rows of a camera verdict (:func:`~vfcert.certify.sampled.bracket.camera_verdict`)."""
    # the camera, F_min at its delay and the bracket are the sampled kind's own rows
    rows = [("F_min (d = 0 / d = 1) [Hz]", f"{v['min_frame_rate_d0']:.6g} / {v['min_frame_rate_d1']:.6g}"),
            ("stable at this frame rate", "yes" if v["stable_at_frame_rate"] else "NO"),
            ("verdict", v["verdict"])]
    if "jitter_note" in v:
        rows.append(("jitter", v["jitter_note"]))
    return rows


def dataset_row(args):
    """``(dataset, row, certificate, region, camera record)`` of a sweep or schedule row, re-verified."""
    from vfcert.dataset import Dataset
    from vfcert.certify.region.sweep_dataset import row_certificate
    ds = Dataset.open(args.file)  # a folder that is no dataset is said to be none
    kind = ds.manifest.get("kind")
    if kind not in ("sweep", "schedule"):
        raise InvalidInputError(f"{args.file} is a {kind} dataset; its rows are not gain sets")
    if args.row is None:
        raise InvalidInputError(f"{args.file} is a {kind} dataset folder: give --row I")
    row = ds.row(args.row)
    where = f"{args.file} row {args.row}"
    if kind == "sweep":
        return ds, row, row_certificate(row, where), None, None
    from vfcert.certify.region.schedule import leaf_certificate, verify_tiling
    verify_tiling(sorted(ds.all_rows(), key=lambda r: r["row"]), ds.manifest["spec"]["box"], args.file)
    return (ds, row, *leaf_certificate(row, ds.manifest["spec"], where))


PD_HELP = "reference position p_d of the object in the camera frame [m], z > 0 (default 0 0 1)"
GAIN_HELP = ("{}: one number k (k I6), six numbers (the diagonal) or 36 (the matrix, row-major), separated by "
             "spaces or commas [1/s]")
PD_DEFAULT = (0.0, 0.0, 1.0)
"""The reference position every command takes when none is given: the paper's [m]."""


def add_limits_options(p, required=True):
    """The limits option group and ``--structure`` of ``design``, ``sweep`` and ``schedule``."""
    from vfcert.certify.design.gains import STRUCTURES
    g = p.add_argument_group("limits (eigenvalue bounds on the gains, in 1/s)")
    g.add_argument("--kc-max", type=positive, required=required, metavar="K",
                   help="upper bound on K_c's eigenvalues [1/s]")
    g.add_argument("--ke-max", type=positive, required=required, metavar="K",
                   help="upper bound on K_e's eigenvalues [1/s]")
    g.add_argument("--kc-min", type=positive, metavar="K", help="lower bound on K_c's eigenvalues [1/s]")
    g.add_argument("--ke-min", type=positive, metavar="K", help="lower bound on K_e's eigenvalues [1/s]")
    g.add_argument("--rate-max", type=positive, metavar="R",
                   help="closed-loop rate limit lambda_max(K) [1/s]")
    g.add_argument("--budget", type=positive, metavar="B",
                   help="effort budget tr(K_c) + tr(K_e) [1/s]")
    p.add_argument("--structure", choices=STRUCTURES, default="scalar",
                   help="gain structure: scalar (k I6), diagonal, block (3x3 blocks) or full "
                        "(K_c any SPD); K_e's rotation block is always k I3 (default scalar)")


def add_region_options(p):
    """``--region`` and ``--region-file`` of ``gamma`` and ``design``."""
    g = p.add_argument_group("region (instead of --pd: every reference position of a box or a polytope)")
    g.add_argument("--region", nargs=6, type=finite, metavar=("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX"),
                   help="a box of reference positions [m], z > 0: Theorem 2's gamma over it (exact: the worst "
                        "vertex) and F_min at its worst vertex")
    g.add_argument("--region-file", metavar="FILE",
                   help='a convex polytope of reference positions: JSON {"vertices": [[x, y, z], ...]}')


def add_command(sub, name, help_, example):
    """A subcommand's parser, with its one-line help, description and example."""
    return sub.add_parser(name, help=help_, description=help_ + ".",
                          epilog="example:\n  " + example,
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def gains_from_args(args):
    """``(K_c, K_e, p_d, R_d)`` of :func:`add_gain_options`: a file's (re-verified or bare) or ``--kc/--ke/--pd``."""
    from vfcert.validate import as_gain, as_pose_position
    if args.gains:
        refuse_pd_with_gains(args)
        from vfcert.certify.files.bare import gains_from_file
        K_c, K_e, p_d, R_d, _, _ = gains_from_file(args.gains)  # a gain set re-verified, or a bare file
        return K_c, K_e, p_d, R_d
    if args.kc is None or args.ke is None:
        raise InvalidInputError("give --gains FILE or --kc SPEC --ke SPEC")
    return (as_gain(parse_gain_spec(args.kc, "--kc"), "--kc"), as_gain(parse_gain_spec(args.ke, "--ke"), "--ke"),
            as_pose_position(args.pd if args.pd else PD_DEFAULT, "--pd"), np.eye(3))


def refuse_pd_with_gains(args):
    """``--gains FILE`` carries its gains and its p_d: ``--kc``, ``--ke`` or ``--pd`` beside it is refused."""
    given = [o for o, v in (("--kc", args.kc), ("--ke", args.ke), ("--pd", getattr(args, "pd", None))) if v]
    if given:
        raise InvalidInputError(f"give either --gains FILE or --kc/--ke/--pd, not both: {' and '.join(given)} would "
                                "be ignored (a gain file carries its gains and its p_d)")


def add_file_argument(p, help_, metavar="FILE"):
    """The file a command reads, as a positional or as ``--gains FILE`` (one spelling in every command)."""
    p.add_argument("file", nargs="?", metavar=metavar, help=help_)
    p.add_argument("--gains", dest="gains_file", metavar=metavar, help="the same file, spelled as in the other commands")


def file_from_args(args):
    """The file of :func:`add_file_argument`: exactly one of the positional and ``--gains``."""
    if args.file is not None and args.gains_file is not None:
        raise InvalidInputError("give the file once: as the argument or as --gains FILE, not both")
    if args.file is None and args.gains_file is None:
        raise InvalidInputError("give the file: as the argument or as --gains FILE")
    args.file = args.file if args.file is not None else args.gains_file
    return args.file


class ReadOptions(argparse.Namespace):
    """The parsed command line, noting which options the command read.

    An option that was given but never read was ignored: that is a defect of the command (an option is honoured
    or refused, never dropped). :func:`vfcert.commands.main` checks it after every completed run when
    ``VFCERT_CHECK_OPTIONS`` is set (the test of every pair of options in every command sets it).
    """

    def __init__(self, **values):
        super().__init__(**values)
        object.__setattr__(self, "_read", set())

    def __getattribute__(self, name):
        if name[:1] != "_":
            object.__getattribute__(self, "_read").add(name)
        return object.__getattribute__(self, name)

    def ignored(self):
        """The options given (``_given``) that the command never read, as the user spelled them."""
        return sorted(opt for dest, opt in self._given.items() if dest not in self._read)


def refuse_beside(args, mode, honoured):
    """A mode that uses only some options (``--load`` re-renders a saved result) refuses the others given.

    Parameters
    ----------
    args : argparse.Namespace
        As :func:`vfcert.commands.main` parsed it (``args._given``: the options given, by dest).
    mode : str
        The option that selects the mode, as the user writes it (``"--load"``).
    honoured : iterable of str
        The dests the mode uses.
    """
    given = getattr(args, "_given", {})
    ignored = [opt for dest, opt in given.items() if dest not in set(honoured) and opt != mode]
    if ignored:
        raise InvalidInputError(f"{mode} does not use {', '.join(sorted(ignored))}: they would be ignored; drop them "
                                f"(or drop {mode} to compute anew)")
