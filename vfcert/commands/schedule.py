"""The ``schedule`` subcommand (thin over :mod:`vfcert.certify.region.schedule`)."""

import argparse
import sys

from vfcert.commands.options import (add_camera_options, add_limits_options, add_workers_options, emit, finite,
                                     incomplete_exit, limits_from_args, positive)
from vfcert.errors import InvalidInputError
from vfcert.certify.region.schedule import MAX_DEPTH, run_schedule, schedule_spec

__all__ = ["add_parser", "run"]


def run(args):
    if args.jitter is not None:
        raise InvalidInputError("--jitter: a schedule is certified for periodic frames; give --frame-rate and --delay")
    spec = schedule_spec(args.region, args.target_gamma, args.structure, limits_from_args(args), args.frame_rate,
                         args.delay or 0, 0.8 if args.stability_margin is None else args.stability_margin,
                         args.max_depth)
    ds, summary = run_schedule(args.out, spec, args.chunk_size, args.workers, args.scheduler,
                               progress=not args.quiet, cluster_timeout=args.cluster_timeout)
    if ds is None:
        sys.stderr.write(f"vfcert: schedule incomplete: level {summary['levels'] - 1} has chunks missing; "
                         "run the same command again to resume\n")
        return 3
    out = {"dataset": args.out, **summary}
    rows = [("dataset", args.out), ("levels", summary["levels"]), ("boxes designed", summary["boxes"]),
            ("leaves", summary["leaves"]), ("certified leaves", summary["certified"]),
            ("uncertifiable leaves", summary["uncertifiable"])]
    rows += [(f"  row {u['row']}", f"{u['box']}: {u['status']}") for u in summary["uncertifiable_rows"][:20]]
    if summary["uncertifiable"] > 20:
        rows.append(("  ...", f"{summary['uncertifiable'] - 20} more (--json lists them all)"))
    emit(out, args.json, rows)
    return incomplete_exit(ds, "schedule")


def add_parser(sub):
    """Register ``schedule``."""
    help_ = ("a certified gain schedule: an octree of boxes of reference positions, one gain set certified by "
             "Theorem 2 over each leaf's box with gamma <= G, to a dataset folder")
    p = sub.add_parser("schedule", help=help_, description=help_ + ".",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  vfcert schedule --region -0.5 0.5 -0.5 0.5 0.5 2 --target-gamma 1 "
                              "--structure diagonal --kc-max 100 --ke-max 100 --frame-rate 30 --delay 1 --out sched/\n"
                              "leaves that no gains within the limits can certify are rows too (certified = false, "
                              "with the reason); exit 3: incomplete, the same command resumes")
    p.add_argument("--region", nargs=6, type=finite, required=True,
                   metavar=("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX"), help="the box of reference positions [m], z > 0")
    p.add_argument("--target-gamma", type=finite, required=True, metavar="G",
                   help="every leaf's gains certify Theorem 2's gamma <= G over its box")
    p.add_argument("--max-depth", type=int, default=4, metavar="N",
                   help=f"octree depth limit, 0 to {MAX_DEPTH} (default 4: up to 4,096 boxes at the last level)")
    add_limits_options(p)
    add_camera_options(p)
    p.add_argument("--stability-margin", type=positive, metavar="MU",
                   help="with --frame-rate: lambda_max(K) <= MU c_d F at every vertex of every leaf (default 0.8)")
    p.add_argument("--out", required=True, metavar="DIR", help="the schedule dataset folder (resumable)")
    add_workers_options(p, 2, "boxes")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)
