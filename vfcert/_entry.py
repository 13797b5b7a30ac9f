"""The console entry point, kept free of imports: a Ctrl-C while the command line loads is one line too."""


def run():
    """``vfcert``: import the command line (numpy, the solvers: seconds on a cold start), then run it."""
    import sys
    try:
        from vfcert.cli import run as _run
    except KeyboardInterrupt:
        sys.stderr.write("vfcert: interrupted; nothing was written\n")
        raise SystemExit(130) from None
    _run()
