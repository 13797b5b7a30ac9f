"""The ``vfcert`` command: one parser, subcommands registered by each package.

Every failure the user can cause prints one line on stderr and exits 2.
"""

import argparse
import math
import os
import sys

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        sys.stderr.write(f"vfcert: error: {message} (see vfcert {self.prog.split()[-1]} --help)\n"
                         if " " in self.prog else f"vfcert: error: {message}\n")
        sys.exit(2)


def _finite(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def build_parser():
    from certify.cli import add_subcommands as add_certify
    parser = _Parser(prog="vfcert", description=(
        "Certify, design and validate the L2-gain of passivity-based 3-D visual feedback control."))
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    add_certify(sub, _finite)
    try:
        from sim.cli import add_subcommands as add_sim
        add_sim(sub, _finite)
    except ImportError:
        pass
    try:
        from reports.report_cli import add_subcommands as add_report
        add_report(sub, _finite)
    except ImportError:
        pass
    return parser


def main(argv=None):
    from certify.errors import VfcertError
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args) or 0
    except BrokenPipeError:  # e.g. piped into head: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except (VfcertError, OSError, ValueError) as exc:
        msg = " ".join(str(exc).split())
        sys.stderr.write(f"vfcert: error: {msg}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("vfcert: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
