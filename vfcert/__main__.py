"""``python -m vfcert``: the same command line as ``vfcert``."""

from vfcert.cli import run

run()
