"""The ``report`` subcommand: compute (or ``--load``) a study, then render HTML and PDF."""

import os


from certify.errors import InvalidInputError
from .render import render_html, render_pdf, render_terminal
from .study import Study, run_study

__all__ = ["add_subcommands"]


def cmd_report(args):
    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    bad = [f for f in formats if f not in ("html", "pdf")]
    if bad or not formats:
        raise InvalidInputError(f"--format takes html, pdf or both, got {args.format!r}")
    os.makedirs(args.out, exist_ok=True)
    if args.load:
        study = Study.load(args.load)
    else:
        study = run_study(args.gains or (), p_d=args.pd or (0.0, 0.0, 1.0), progress=not args.quiet)
        study.save(os.path.join(args.out, "results.json"))
    written = []
    if "html" in formats:
        written.append(render_html(study, os.path.join(args.out, "report.html")))
    if "pdf" in formats:
        written.append(render_pdf(study, os.path.join(args.out, "report.pdf")))
    print(render_terminal(study))
    for w in written:
        print(f"wrote {w}")
    return 0


def add_subcommands(sub, pd_type):
    p = sub.add_parser("report", help="certified against simulated: HTML and PDF report")
    p.add_argument("--gains", nargs="*", help="gain-set files (replace the designed gain set)")
    p.add_argument("--pd", nargs=3, type=pd_type, metavar=("X", "Y", "Z"))
    p.add_argument("--scenario", choices=("paper",), default="paper",
                   help="the study runs the paper scenario and the worst case")
    p.add_argument("--out", default="vfcert-report", help="output folder (default vfcert-report/)")
    p.add_argument("--format", default="html,pdf")
    p.add_argument("--load", help="re-render a saved results.json without recomputing")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_report)
