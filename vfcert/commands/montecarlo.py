"""The ``montecarlo`` command: perturbed runs of the real loop, to a dataset (:mod:`vfcert.sim.montecarlo`)."""

import argparse
import os

from vfcert.certify.files.gainset import load_gainset
from vfcert.commands.options import add_camera_options, add_workers_options, emit, finite, incomplete_exit, \
    noise_pixels, positive
from vfcert.errors import InvalidInputError
from vfcert.io import json_safe

__all__ = ["add_parser", "run"]


def run(args):
    import json
    import sys
    from vfcert.io import atomic_write
    from vfcert.sim.montecarlo import montecarlo_rows, montecarlo_spec, run_montecarlo, summarise_montecarlo
    content, _ = load_gainset(args.gains)
    spec = montecarlo_spec(content, args.runs, args.seed, duration=args.duration, frame_rate=args.frame_rate,
                           delay=args.delay, jitter=args.jitter, noise_px=args.noise,
                           init_position=args.init_position, init_rotation=args.init_rotation,
                           init_camera=args.init_camera, focal_error=args.focal_error,
                           layout_error=args.layout_error, twist_max=args.twist_max, max_memory=args.max_memory)
    if args.frame_rate is None and (args.delay or args.jitter is not None or args.noise):
        raise InvalidInputError("--delay, --jitter and --noise go with --frame-rate F")
    ds, summary = run_montecarlo(args.out, spec, args.chunk_size, args.workers, args.scheduler,
                                 progress=not args.quiet, cluster_timeout=args.cluster_timeout)
    if not args.quiet:
        sys.stderr.write(summary.line() + "\n")
    result = summarise_montecarlo(ds)
    atomic_write(os.path.join(args.out, "_summary.json"), json.dumps(result, indent=1, allow_nan=False) + "\n")
    rows = montecarlo_rows(result)
    rows.append(("dataset", args.out))
    if not ds.complete:
        rows.append(("WARNING", f"incomplete: {ds.n_rows} of {ds.manifest['n_items']} runs"))
    emit(json_safe({**result, "complete": ds.complete}), args.json, rows)
    if result["runs"] and result["stopped"]["count"] == result["runs"]:
        first = next((r.get("status") for r in ds.all_rows() if r.get("status") != "ok"), "")
        sys.stderr.write(f"vfcert montecarlo: every run stopped ({result['stopped']['reasons']}); the first: "
                         f"{' '.join(str(first).split())[:300]}\n")
        return 3
    return incomplete_exit(ds, "montecarlo")


def add_parser(sub):
    """Register ``montecarlo``."""
    help_ = "Monte-Carlo robustness of a gain set: perturbed runs of the real loop, to a dataset folder"
    p = sub.add_parser("montecarlo", help=help_, description=help_ + ".",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  vfcert montecarlo --gains gains.json --runs 1000 --out mc/ --workers 2")
    p.add_argument("--gains", required=True, metavar="FILE", help="the gain-set file to study")
    p.add_argument("--runs", type=int, required=True, metavar="N", help="number of runs (>= 1)")
    p.add_argument("--out", required=True, metavar="DIR", help="dataset folder (resumable)")
    p.add_argument("--seed", type=int, default=0, help="the one seed every run's draws derive from (default 0)")
    add_workers_options(p, 50, "runs")
    p.add_argument("--duration", type=positive, metavar="S", help="length of a run [s] (default 4; the target stops at half)")
    add_camera_options(p, "camera (default: continuous)")
    p.add_argument("--noise", type=noise_pixels, metavar="PX", help="pixel noise sigma [px] (needs --frame-rate)")
    p.add_argument("--init-position", type=finite, metavar="M", help="largest initial error of p_bar [m] (default 0.02)")
    p.add_argument("--init-rotation", type=finite, metavar="RAD", help="largest initial error of R_bar [rad] (default 0.05)")
    p.add_argument("--init-camera", type=finite, metavar="M", help="largest initial camera offset [m] (default 0.02)")
    p.add_argument("--focal-error", type=finite, metavar="REL", help="largest relative error of the observer's focal length (default 0.02)")
    p.add_argument("--layout-error", type=finite, metavar="M", help="sigma of the observer's feature layout error [m] (default 0.002)")
    p.add_argument("--twist-max", type=finite, metavar="V", help="largest target twist [m/s, rad/s] (default 0.1)")
    p.add_argument("--max-memory", type=positive, metavar="GB",
                   help="refuse runs estimated to need more memory than GB [GB] (default 8)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)
