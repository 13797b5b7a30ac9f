"""``python -m vfcert``: the same command line as ``vfcert``."""

from vfcert._entry import run

run()
