"""``python -m vfcert``: the same command line as ``vfcert``."""

import sys

from vfcert.cli import main

sys.exit(main())
