"""The ``export`` command: one row of a sweep or schedule dataset as a gain-set file."""



from vfcert.commands.options import add_command, dataset_row, emit
from vfcert.certify.files.gainset import GainSet, check_gainset_path
from vfcert.certify.files.formats import format_help

__all__ = ["add_parser", "run"]


def run(args):
    from vfcert.certify.limits import Limits
    check_gainset_path(args.out)
    ds, row, cert, region, camera = dataset_row(args)
    spec = ds.manifest["spec"]
    GainSet(certificate=cert, structure=spec["structure"], limits=Limits.from_dict(spec["limits"]),
            design={ds.manifest["kind"]: args.file, "row": args.row}, camera=camera, region=region).save(args.out)
    emit({**cert.to_dict(), "file": args.out}, args.json, cert.summary_rows() + [("written", args.out)])
    return 0


def add_parser(sub):
    """Register ``export``."""
    p = add_command(sub, "export", "write one row of a sweep or schedule dataset as a gain-set file",
             "vfcert export grid/ --row 17 --out gains.yaml")
    p.add_argument("file", metavar="DATASET", help="a sweep or schedule dataset folder")
    p.add_argument("--row", type=int, required=True, metavar="I", help="the row to export")
    p.add_argument("--out", required=True, metavar="FILE",
                   help="gain-set file: " + format_help())
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)
