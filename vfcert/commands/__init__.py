"""The ``vfcert`` command: one parser, one module per subcommand.

Each command is a module of this package with ``add_parser(sub)`` (its options) and
``run(args)`` (thin over the library), and one entry in :data:`COMMANDS`; what they share
(argument types, option groups, tables, JSON) is :mod:`vfcert.commands.options`.

Exit codes follow :mod:`vfcert.errors`: 0 done, 2 a user error (one line on
stderr), 3 a simulation that stopped (the diagnosis in the output), 1 a bug
(one line; the traceback with ``--debug``).
"""

import argparse
import logging
import os
import re
import sys
import traceback

from vfcert._sigterm import TERMINATED, on_sigterm
from vfcert._sigterm import Terminated as _Terminated
from vfcert._version import __version__
from vfcert.errors import EXIT_BROKEN_PIPE, EXIT_STOPPED, StoppedError, VfcertError

__all__ = ["main", "run", "build_parser", "finite", "positive", "COMMANDS"]

COMMANDS = ("gamma", "design", "check", "certify", "export", "sweep", "schedule",
            "simulate", "montecarlo", "calibration", "roa", "report")
"""The subcommands, in the order ``vfcert --help`` lists them: each is ``vfcert.commands.<name>``."""

EXAMPLES = """examples:
  vfcert gamma --pd 0 0 1 --kc 24 --ke 2.4
  vfcert design --pd 0 0 1 --structure diagonal --kc-max 100 --ke-max 100 --rate-max 60 --out g.json
  vfcert check g.json
  vfcert simulate --gains g.json --frame-rate 60
  vfcert report                       # the paper's study as HTML and PDF in vfcert-report/
"""


def __getattr__(name):  # the argument types, re-exported lazily: importing this module stays free of numpy,
    if name in ("finite", "positive"):  # so a Ctrl-C while the subcommands import is one line (main catches it)
        from vfcert.commands import options
        return getattr(options, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# argparse reads "-1e-3" as an option (its negative-number pattern has no exponent): this one has
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


_SEPARATED = re.compile(r"[,\s]+")  # between the numbers of one option's value: commas, spaces or both


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):  # one line, no usage dump
        sub = self.prog.split()[-1] if " " in self.prog else None
        sys.stderr.write(f"vfcert: error: {message}" + (f" (see vfcert {sub} --help)\n" if sub else "\n"))
        sys.exit(2)


def build_parser():
    """The whole command line: every module of :data:`COMMANDS` adds its subcommand."""
    import importlib
    parser = _Parser(prog="vfcert", epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter,
                     description="Certify, design and validate the L2-gain of passivity-based 3-D "
                                 "visual feedback control.")
    parser.add_argument("--version", action="version", version=f"vfcert {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="on an internal error, print the traceback")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser,
                                metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"vfcert.commands.{name}").add_parser(sub)
    return parser


def _subparser(parser, name):
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices.get(name)


def _command_of(parser, argv):
    """``(name, subparser)`` of the subcommand in ``argv`` before argparse has read it (``(None, None)``: none)."""
    command = next((a for a in argv if not a.startswith("-")), None)
    sp = _subparser(parser, command) if command else None
    return command, sp


def _numbers_with_commas(parser, argv):
    """``--pd 0,0,1`` (or one quoted ``"0 0 1"``) as ``--pd 0 0 1``: every option that takes a fixed count of
    numbers takes each spelling, as ``--kc`` does."""
    command, sp = _command_of(parser, argv)
    if sp is None:
        return argv
    counts = {o: a.nargs for a in sp._actions for o in a.option_strings if isinstance(a.nargs, int) and a.nargs > 1}
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        name, eq, value = a.partition("=")
        i += 1
        if name in counts and eq and _SEPARATED.search(value.strip()):  # --pd=0,0,1
            out += [name] + [v for v in _SEPARATED.split(value.strip()) if v]
            continue
        out.append(a)
        if a in counts:  # split the values that follow while they hold separators and the count is not reached
            taken = 0
            while i < len(argv) and taken < counts[a] and _SEPARATED.search(argv[i].strip()):
                values = [v for v in _SEPARATED.split(argv[i].strip()) if v]
                out += values
                taken += len(values)
                i += 1
    return out


def _note_given(parser, args):
    """``args._given``: the options given on the command line (their values differ from the defaults), each with
    its spelling, so that a command mode that uses only some options refuses the others
    (:func:`vfcert.commands.options.refuse_beside`)."""
    sp = _subparser(parser, args.command)
    args._given = {a.dest: a.option_strings[-1] for a in sp._actions
                   if a.option_strings and a.dest != "help" and getattr(args, a.dest, None) != a.default}


def _refuse_unknown_options(parser, argv):
    """Options the subcommand does not have (nor abbreviates) are refused with the nearest one it has; a command
    vfcert does not have, with the nearest one it has."""
    command, sp = _command_of(parser, argv)
    if command is not None and sp is None:
        import difflib
        near = difflib.get_close_matches(command, COMMANDS, n=1, cutoff=0.6)
        parser.error(f"no command {command!r}" + (f": did you mean {near[0]}?" if near else "")
                     + f" (the commands: {', '.join(COMMANDS)})")
    if sp is None:
        return
    known = [o for a in sp._actions for o in a.option_strings]
    unknown = []
    for a in argv[argv.index(command) + 1:]:
        if a == "--":
            break
        if not a.startswith("--") or _NEGATIVE_NUMBER.match(a):
            continue
        name = a.split("=", 1)[0]
        if name not in known and not any(o.startswith(name) for o in known):
            unknown.append(a)
    if unknown:
        _unrecognized(parser, argparse.Namespace(command=command), unknown)


def _unrecognized(parser, args, unknown):
    """The one-line refusal of options the command does not have, with the nearest it does have."""
    import difflib
    sp = _subparser(parser, args.command) if args.command else None
    target = sp or parser
    options = [o for a in target._actions for o in a.option_strings if o.startswith("--")]
    norm = {o.lstrip("-").replace("_", "").replace("-", "").lower(): o for o in options}
    hints = []
    for u in unknown:
        if not u.startswith("-"):
            continue
        key = u.split("=", 1)[0].lstrip("-").replace("_", "").replace("-", "").lower()
        near = norm.get(key) or next(iter(difflib.get_close_matches(key, list(norm), n=1, cutoff=0.7)), None)
        if near is not None:
            hints.append(f"{u.split('=', 1)[0]}: did you mean {norm[near] if near in norm else near}?")
    target.error(f"unrecognized arguments: {' '.join(unknown)}" + (f" ({'; '.join(hints)})" if hints else ""))


class _OneLine(logging.Formatter):
    def format(self, record):
        level = "" if record.levelno == logging.INFO else f"{record.levelname.lower()}: "
        return f"vfcert: {level}{' '.join(record.getMessage().split())}"


class _StderrHandler(logging.StreamHandler):
    """A handler that writes to ``sys.stderr`` as it is at each message, not as it was when the handler was made
    (a second ``main()`` in one process, under a redirection or a test's capture, shows its messages there)."""

    @property  # type: ignore[override]
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def _install_log_handler(debug, quiet=False):
    """The library logs to the 'vfcert' logger; the command line shows it on stderr, one line a message."""
    logger = logging.getLogger("vfcert")
    if not any(getattr(h, "_vfcert_cli", False) for h in logger.handlers):
        handler = _StderrHandler()
        handler.setFormatter(_OneLine())
        handler._vfcert_cli = True
        logger.addHandler(handler)
        logger.propagate = False
    logger.setLevel(logging.DEBUG if debug else logging.WARNING if quiet else logging.INFO)


def main(argv=None):
    """Run the command line; returns the exit code."""
    import signal
    interrupted = []

    def on_interrupt(signum, frame):  # noted: a Ctrl-C inside numpy's C import surfaces as its ImportError
        interrupted.append(signum)
        raise KeyboardInterrupt
    try:
        previous = signal.signal(signal.SIGINT, on_interrupt)
    except ValueError:  # not the main thread: no handler, the plain KeyboardInterrupt still counts
        previous = None
    previous_term = _terminate_like_interrupt()  # SIGTERM from here on: one line, exit 143
    try:  # building the parser imports every subcommand's modules: seconds in which Ctrl-C may come
        parser = build_parser()
        argv = _numbers_with_commas(parser, sys.argv[1:] if argv is None else list(argv))
        _refuse_unknown_options(parser, argv)  # before argparse, whose "required" error would hide a typo
        args, unknown = parser.parse_known_args(argv)
        if unknown:
            _unrecognized(parser, args, unknown)
        if interrupted:  # swallowed on the way: an optional import's `except ImportError` took it
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        _restore(previous_term)
        if TERMINATED:
            sys.stderr.write("vfcert: terminated; nothing was written\n")
            return 143
        sys.stderr.write("vfcert: interrupted; nothing was written\n")
        return 130
    except Exception:
        _restore(previous_term)
        if TERMINATED:
            sys.stderr.write("vfcert: terminated; nothing was written\n")
            return 143
        if interrupted:
            sys.stderr.write("vfcert: interrupted; nothing was written\n")
            return 130
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    if args.command is None:  # bare `vfcert`: what it can do, and a user error's exit code
        parser.print_help(sys.stderr)
        return 2
    _note_given(parser, args)
    from vfcert.commands.options import ReadOptions
    args = ReadOptions(**vars(args))
    _install_log_handler(args.debug, getattr(args, "quiet", False))
    previous = previous_term
    try:
        code = args.func(args) or 0
        sys.stdout.flush()  # a reader that went away shows here, not at interpreter exit
        if code == 0 and os.environ.get("VFCERT_CHECK_OPTIONS") and args.ignored():
            sys.stderr.write(f"vfcert: internal error (given but never used: {', '.join(args.ignored())}); "
                             "please report it with the command line\n")
            return 1
        return code
    except BrokenPipeError:  # e.g. piped into head: stop quietly, as a killed-by-SIGPIPE tool does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except StoppedError as exc:
        sys.stderr.write(f"vfcert {args.command}: stopped: {' '.join(str(exc).split())}\n")
        return EXIT_STOPPED
    except (VfcertError, OSError) as exc:
        msg = " ".join(str(exc).split())
        sys.stderr.write(f"vfcert: error: {msg}\n")
        return 2
    except KeyboardInterrupt as exc:
        if TERMINATED or isinstance(exc, _Terminated):  # a command's own handler may re-raise it as an interrupt
            sys.stderr.write(f"vfcert {args.command}: terminated; nothing half-written is left\n")
            return 143
        sys.stderr.write(f"vfcert {args.command}: {str(exc) or 'interrupted; nothing was written'}\n")
        return 130
    except Exception as exc:  # a bug: say so, in one line unless asked for the traceback
        if args.debug:
            traceback.print_exc()
        sys.stderr.write(f"vfcert: internal error ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:200]}); please report it with the command "
                         f"line{'' if args.debug else ' and the output of --debug'}\n")
        return 1
    finally:
        _restore(previous)


def _terminate_like_interrupt():
    """Install the SIGTERM handler of :mod:`vfcert._entry` (it notes the signal and raises :class:`_Terminated`)."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return None
    TERMINATED.clear()  # a new main() in this process: an earlier run's SIGTERM is not this one's
    try:
        return signal.signal(signal.SIGTERM, on_sigterm)
    except (ValueError, OSError):
        return None


def _restore(previous):
    import signal
    if previous is not None:
        try:
            signal.signal(signal.SIGTERM, previous)
        except (ValueError, OSError):
            pass


def run():
    """The console entry: :func:`main`, then exit; a Ctrl-C or a SIGTERM once the command has ended is ignored.

    The interpreter's own shutdown puts SIGTERM back to its default action, so a SIGTERM in those instants
    killed the process with no line and status -15 (the command's work was done); now SIGTERM is blocked once
    :func:`main` has returned, and the process leaves with the command's code by ``_leave`` (the exit
    hooks run, the streams are flushed, no interpreter shutdown in which a signal could land).
    """
    import signal
    code = main()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    except (ValueError, OSError, AttributeError):  # no signal mask here: the interpreter's exit as before
        if code == 130:
            exit_interrupted()
        sys.exit(code)
    _leave(code)


def _leave(code):
    """Run the exit hooks, flush stdout and stderr, and end the process with ``code`` (no interpreter shutdown)."""
    import atexit
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a reader that went away, a closed stream: the code still counts
            pass
    os._exit(code)


def exit_interrupted():
    """Leave with exit code 130 after a Ctrl-C that was handled.

    A Ctrl-C that unwinds through an import can leave CPython's "unhandled KeyboardInterrupt" flag
    set although the command caught it; the interpreter would then end itself by SIGINT at exit
    (status -2) instead of returning 130. So: run the exit hooks, flush, and leave with the code.
    """
    _leave(130)


if __name__ == "__main__":
    run()
