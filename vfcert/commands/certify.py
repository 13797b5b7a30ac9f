"""The ``certify`` command: certify the gains of a file another tool wrote, and write a verified gain set."""

import os


from vfcert.commands.options import add_command, add_file_argument, emit, file_from_args
from vfcert.certify.certificate import certify_gains
from vfcert.certify.files.gainset import GainSet, check_gainset_path
from vfcert.certify.files.formats import EXTENSIONS

__all__ = ["add_parser", "run"]


def run(args):
    file_from_args(args)
    """Certify the gains of a bare file (or re-verify a gain set) and write a verified gain-set file."""
    from vfcert.certify.files.bare import gains_from_file
    check_gainset_path(args.out)
    K_c, K_e, p_d, R_d, cert, _ = gains_from_file(args.file)
    if cert is None:
        cert = certify_gains(K_c, K_e, p_d, R_d)
    GainSet(certificate=cert, design={"certified_from": os.path.basename(args.file)}).save(args.out)
    emit({**cert.to_dict(), "source": args.file, "file": args.out}, args.json,
         [("source", args.file)] + cert.summary_rows() + [("written", args.out)])
    return 0


def add_parser(sub):
    """Register ``certify``."""
    p = add_command(sub, "certify", "certify the gains of a file another tool wrote (K_c, K_e, p_d in .mat, .npz, .json, "
                             "ROS 2 .yaml or .csv) and write a verified gain-set file",
             "vfcert certify gains_from_matlab.mat --out gains.json")
    add_file_argument(p, "a bare file holding K_c, K_e and p_d (or a vfcert gain set, re-verified)")
    p.add_argument("--out", required=True, metavar="FILE", help="the gain-set file to write (" + ", ".join(EXTENSIONS) + ")")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)
