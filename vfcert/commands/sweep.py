"""The ``sweep`` command: the best Theorem 2 gamma over a grid of reference positions, to a CSV or a dataset."""

import sys

import numpy as np

from vfcert.commands.options import (add_command, add_limits_options, add_workers_options, emit, finite,
                                     incomplete_exit, limits_from_args)
from vfcert.errors import InvalidInputError
from vfcert.certify.region.sweep import MAX_POINTS, check_grid_size, grid_axis, sweep

__all__ = ["add_parser", "run"]


def _sweep_dataset(args):
    from vfcert.certify.region.sweep_dataset import run_sweep, sweep_spec
    spec = sweep_spec(args.x, args.y, args.z, args.structure, limits_from_args(args))
    ds, summary = run_sweep(args.out, spec, args.chunk_size, args.workers, args.scheduler,
                            progress=not args.quiet, max_points=args.max_points,
                            cluster_timeout=args.cluster_timeout)
    if not args.quiet:
        sys.stderr.write(summary.line() + "\n")
    out = {"dataset": args.out, "chunks": summary.chunks, "skipped": summary.skipped,
           "failed": summary.failed, "rows": summary.rows, "seconds": summary.seconds,
           "workers": summary.workers, "complete": ds.complete, "rows_in_dataset": ds.n_rows}
    emit(out, args.json, list(out.items()))
    return incomplete_exit(ds, "sweep")


def run(args):
    if not args.out.lower().endswith(".csv"):
        return _sweep_dataset(args)
    given = getattr(args, "_given", {})
    dataset_only = [opt for dest, opt in given.items() if dest in ("workers", "scheduler", "chunk_size",
                                                                   "cluster_timeout")]
    if dataset_only:
        raise InvalidInputError(f"{', '.join(sorted(dataset_only))} write a dataset folder: give --out DIR/, "
                                "not a CSV")
    from vfcert.io import check_output_file
    check_output_file(args.out)  # refused now, not after the sweep
    max_points = MAX_POINTS if args.max_points is None else args.max_points
    check_grid_size(int(min(args.x[2], 1e18)) * int(min(args.y[2], 1e18)) * int(min(args.z[2], 1e18))
                    if all(a[2] >= 1 for a in (args.x, args.y, args.z)) else 0, max_points)
    xs = grid_axis(*args.x, "--x", max_points=max_points)
    ys = grid_axis(*args.y, "--y", max_points=max_points)
    zs = grid_axis(*args.z, "--z", max_points=max_points)
    res = sweep(xs, ys, zs, args.structure, limits_from_args(args), progress=not args.quiet,
                max_points=max_points)
    res.save_csv(args.out)
    finite = res.gamma_theorem2[np.isfinite(res.gamma_theorem2)]
    summary = {"points": len(res.status), "certified": int(finite.size),
               "gamma_min": float(finite.min()) if finite.size else None,
               "gamma_max": float(finite.max()) if finite.size else None, "file": args.out}
    emit(summary, args.json, [(k, v) for k, v in summary.items()])
    return 0


def add_parser(sub):
    """Register ``sweep``."""
    p = add_command(sub, "sweep", "best Theorem 2 gamma over a grid of reference positions, to CSV",
             "vfcert sweep --x -0.5 0.5 5 --z 0.5 2 4 --kc-max 24 --ke-max 2.4 --out grid.csv")
    for axis, default in (("x", [0.0, 0.0, 1]), ("y", [0.0, 0.0, 1]), ("z", [0.5, 2.0, 4])):
        p.add_argument(f"--{axis}", nargs=3, type=finite, default=default, metavar=("LO", "HI", "N"),
                       help=f"grid of {axis}_d [m]: N values from LO to HI (default "
                            f"{default[0]:g} {default[1]:g} {default[2]:g})")
    add_limits_options(p)
    p.add_argument("--max-points", type=int, default=None, metavar="N",
                   help=f"refuse grids of more than N points (default {MAX_POINTS:,} for a CSV, "
                        "1e8 for a dataset)")
    p.add_argument("--out", required=True, metavar="FILE.csv|DIR",
                   help="a CSV file (small grids, in memory), or a dataset folder: one Parquet file a "
                        "chunk and a manifest, every row a certified gain set, resumable")
    add_workers_options(p, 1000, "dataset: poses")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)
