"""The console entry point, kept free of imports: a Ctrl-C while the command line loads is one line too."""


def _in_a_spawned_child():
    """True while a multiprocessing child (a local Dask nanny or worker) re-imports the ``vfcert`` script."""
    import sys
    mp = sys.modules.get("multiprocessing.process")
    return bool(mp is not None and getattr(mp.current_process(), "_inheriting", False))


if _in_a_spawned_child():  # Ctrl-C goes to the whole process group; the parent stops the cluster
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


from vfcert._sigterm import (  # import-free: the handler and its flag
    TERMINATED,
    on_sigterm,
)


def run():
    """``vfcert``: import the command line (numpy, the solvers: seconds on a cold start), then run it."""
    import signal
    import sys
    signal.signal(signal.SIGTERM, on_sigterm)  # (vfcert/__init__ installed it already, as the command's first line)
    from vfcert.threads import limit_threads
    limit_threads()  # before numpy loads its BLAS (vfcert.threads says why)
    try:
        from vfcert.commands import run as _run
    except KeyboardInterrupt:
        if TERMINATED:
            sys.stderr.write("vfcert: terminated; nothing was written\n")
            sys.stderr.flush()
            import os
            os._exit(143)
        sys.stderr.write("vfcert: interrupted; nothing was written\n")
        sys.stderr.flush()
        import os
        os._exit(130)  # not SystemExit: an import unwound by Ctrl-C may leave CPython to exit by SIGINT
    try:
        _run()
    except KeyboardInterrupt:  # only in the instants before main() answers signals itself, or after it returned
        sys.stderr.write("vfcert: terminated\n" if TERMINATED else "vfcert: interrupted\n")
        sys.stderr.flush()
        import os
        os._exit(143 if TERMINATED else 130)
