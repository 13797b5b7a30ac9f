"""The ``report`` subcommand: compute (or ``--load``) a study, then render HTML and PDF."""

import argparse
import os

from vfcert.certify.sampled.bracket import Camera
from vfcert.commands.options import finite, positive, refuse_beside, whole_frames
from vfcert.errors import InvalidInputError, VfcertError
from vfcert.io import atomic_write, check_set_folder, write_set
from vfcert.reports.render import render_both, render_terminal
from vfcert.reports.study import Study, run_study

__all__ = ["add_parser", "run", "REPORT_SET", "montecarlo_record", "schedule_record", "LOAD_OPTIONS"]

LOAD_OPTIONS = ("load", "out", "format", "montecarlo", "schedule", "quiet", "json", "workers")
"""What ``report --load`` uses; any other option beside it (the study's gains, p_d, camera) is refused."""


def montecarlo_record(folder):
    """What the report shows of a Monte-Carlo dataset: its summary and the per-run numbers.

    ``ROWS_RE_RUN`` runs of every chunk, chosen at random, are run again before anything is shown
    (a forged one is refused); ``runs_re_run`` says how many, and the report's table says so beside
    the numbers: the rest are shown as the dataset holds them (``vfcert check DIR --full`` runs
    every one again).
    """
    from vfcert.dataset import Dataset
    from vfcert.sim.montecarlo import summarise_montecarlo
    ds = Dataset.open(folder)
    if ds.manifest.get("kind") != "montecarlo":
        raise InvalidInputError(f"{folder} is a {ds.manifest.get('kind')} dataset, not a Monte-Carlo study")
    from vfcert.sim.montecarlo import ROWS_RE_RUN  # and its row verifier: a random run of every chunk run again
    rows, re_run = [], 0
    for index in sorted(ds.done_chunks()):  # as Dataset.verified_rows, counting the runs made again
        chunk = ds.rows_in(index)
        ds.verify_rows(index, chunk)
        rows += chunk
        re_run += min(ROWS_RE_RUN, len(chunk))
    rows.sort(key=lambda r: r["run"])
    complete = ds.complete
    if not complete:
        import logging
        logging.getLogger("vfcert").warning("%s: incomplete Monte-Carlo dataset (%d of %d runs); the report "
                                            "shows it with a warning", folder, ds.n_rows, ds.manifest["n_items"])
    return {"name": os.path.basename(os.path.normpath(folder)), "summary": summarise_montecarlo(ds, rows),
            "complete": complete, "runs_planned": ds.manifest["n_items"], "runs_re_run": re_run,
            "empirical_gain": [r.get("empirical_gain") for r in rows],
            "max_budget_used": [r.get("max_budget_used_theorem2") for r in rows],
            "two_channel_budget_used": [r.get("two_channel_budget_used_theorem2") for r in rows],
            "twist_size": [r.get("twist_size") or 0.0 for r in rows]}

def schedule_record(folder):
    """What the report shows of a schedule dataset: its box, target and every leaf (box, certified, gamma)."""
    from vfcert.certify.region.schedule import Schedule
    s = Schedule(folder)
    return {"name": os.path.basename(os.path.normpath(folder)), "box": s.spec["box"],
            "target_gamma": s.spec["target_gamma"], "camera": s.spec.get("camera"),
            "leaves": [{"box": [r[k] for k in ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")],
                        "certified": bool(r["certified"]), "gamma": r["gamma_theorem2_region"],
                        "status": r["status"]} for r in s.leaves]}


# the files of one report, written and replaced together
REPORT_SET = ("results.json", "report.html", "report.pdf")
# what marks a file of the set as vfcert's (only those are dropped when a run does not rewrite them)
_MARKS = {"results.json": b'"vfcert.study/', "report.html": b"<title>vfcert report", "report.pdf": b"vfcert report"}


def _ours(name, path):
    """Is the report-set file at ``path`` one vfcert wrote? (a user's own report.pdf stays)"""
    try:
        with open(path, "rb") as f:
            head = f.read(1 << 16)
            f.seek(max(0, os.path.getsize(path) - (1 << 16)))
            tail = f.read()
    except OSError:
        return False
    mark = _MARKS.get(name)
    return mark is not None and (mark in head or mark in tail)


def run(args):
    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    bad = [f for f in formats if f not in ("html", "pdf")]
    if bad or not formats:
        raise InvalidInputError(f"--format takes html, pdf or both, got {args.format!r}")
    check_set_folder(args.out)  # a folder it cannot write is refused now, not after the study's minute
    if args.load:  # a saved study, rendered again: nothing is computed, so the study's own options are not used
        refuse_beside(args, "--load", LOAD_OPTIONS)
        study = Study.load(args.load)
        from vfcert.reports.verify_runs import verify_report
        # every certified number it renders re-derived from the gains, every simulation run again
        verify_report(study.to_dict(), args.load, args.workers,
                      given=[k for k in ("montecarlo", "schedule") if getattr(args, k)])
    else:
        camera = Camera(args.frame_rate, args.delay)
        study = run_study(args.gains or (), p_d=args.pd or (0.0, 0.0, 1.0), progress=not args.quiet,
                          camera=camera, workers=args.workers)
    if args.montecarlo:
        study = Study(rows=study.rows, sweep=study.sweep, provenance=study.provenance,
                      params={**study.params, "montecarlo": montecarlo_record(args.montecarlo)})
    if args.schedule:
        study = Study(rows=study.rows, sweep=study.sweep, provenance=study.provenance,
                      params={**study.params, "schedule": schedule_record(args.schedule)})
    # the folder's files are written as one set: a kill leaves the old set or the new one
    writers = {"results.json": study.save}
    try:
        drawn = render_both(study, formats, args.workers)  # HTML and PDF drawn side by side
        if "html" in formats:
            writers["report.html"] = lambda p: atomic_write(p, drawn["html"])
        if "pdf" in formats:
            writers["report.pdf"] = lambda p: atomic_write(p, drawn["pdf"], mode="wb")
        written = write_set(args.out, writers, drop=REPORT_SET, owned=_ours)
    except VfcertError:  # the output folder's own refusal (a file in its place, no permission): not the input's
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        if not args.load:
            raise
        # the file passed its schema yet lacks what a renderer reads: say so, with the file
        raise InvalidInputError(f"{args.load}: results do not hold what the report renders "
                                f"({type(exc).__name__}: {exc})") from None
    files = [os.path.join(args.out, name) for name in written]
    if args.json:  # the study's rows as the report shows them, and where they went
        import json
        from vfcert.io import json_safe
        rows = [{"name": r["name"], "certificate": {k: v for k, v in r["certificate"].items()
                                                    if k.startswith("gamma_") or k == "verified"},
                 "camera": (r.get("camera") or {}).get("verdict")} for r in study.rows]
        print(json.dumps(json_safe({"rows": rows, "files": files}), indent=2, sort_keys=True, allow_nan=False))
        return 0
    print(render_terminal(study))
    for path in files:
        print(f"wrote {path}")
    return 0


def _workers(text):
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= 64:
        raise argparse.ArgumentTypeError(f"--workers takes a whole number of processes from 1 to 64, got {text!r}")
    return n


def add_parser(sub):
    """Register ``report``."""
    help_ = "certified against simulated: the study of the paper's gain sets as HTML and PDF"
    p = sub.add_parser("report", help=help_, description=help_ + ".",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  vfcert report\n  vfcert report --frame-rate 60 --delay 0\n"
                              "  vfcert report --load vfcert-report/results.json --format html")
    p.add_argument("--gains", nargs="*", metavar="FILE",
                   help="gain-set files to report (they replace the designed gain set)")
    p.add_argument("--pd", nargs=3, type=finite, metavar=("X", "Y", "Z"),
                   help="reference position p_d [m] (default 0 0 1)")
    p.add_argument("--frame-rate", type=positive, default=30.0, metavar="HZ",
                   help="the study's camera frame rate [Hz] (default 30)")
    p.add_argument("--delay", type=whole_frames, default=1, metavar="D",
                   help="the study's camera latency [frames] (default 1)")
    p.add_argument("--out", default="vfcert-report", metavar="DIR",
                   help="output folder (default vfcert-report/)")
    p.add_argument("--format", default="html,pdf", help="html, pdf or html,pdf (default both)")
    p.add_argument("--load", metavar="RESULTS.json",
                   help="re-render a saved results.json without recomputing")
    p.add_argument("--montecarlo", metavar="DIR", help="add a Monte-Carlo dataset (vfcert montecarlo) to the report")
    p.add_argument("--schedule", metavar="DIR", help="add a gain schedule (vfcert schedule): its leaves as a figure")
    p.add_argument("--workers", type=_workers, metavar="N",
                   help="processes the study and the drawing run on (default 2 on a machine of 2 cores or more; "
                        "1: all in this process; the numbers are the same)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print the gain sets' gammas and the files written as JSON")
    p.set_defaults(func=run)
