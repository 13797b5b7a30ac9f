"""Progress bars and messages: tqdm where someone watches, nothing where nobody does.

A bar is drawn in a notebook (tqdm's widget when ipywidgets is installed, its text bar
otherwise, without a warning) and on a terminal; when stderr is not a terminal (a
script, a pipe, CI) no bar is drawn.  Messages go to the ``vfcert`` logger; the
command line shows them on stderr.
"""

import logging
import sys

__all__ = ["progress_bar", "log"]

log = logging.getLogger("vfcert")


def _in_notebook():
    shell = getattr(sys.modules.get("IPython"), "get_ipython", lambda: None)()
    return shell is not None and type(shell).__name__ == "ZMQInteractiveShell"


def progress_bar(enabled=True, **kwargs):
    """A tqdm bar (``total=``, ``desc=``, ``unit=``, ...) or None when nobody would see it."""
    if not enabled:
        return None
    if _in_notebook():
        try:
            import ipywidgets  # noqa: F401 - tqdm's notebook bar needs it
            from tqdm.notebook import tqdm
        except ImportError:
            from tqdm.std import tqdm
        return tqdm(**kwargs)
    stream = sys.stderr
    if not (hasattr(stream, "isatty") and stream.isatty()):
        return None
    from tqdm.std import tqdm
    return tqdm(file=stream, **kwargs)
