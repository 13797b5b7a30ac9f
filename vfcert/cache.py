"""Where vfcert keeps what it computes once per machine: the compiled loop kernel.

numba's default is a ``__pycache__`` folder beside the kernel's source, which for a regular
install is inside ``site-packages/vfcert``.  Those files are in no installer's record, so a
later ``pip install -e .`` leaves them behind and the leftover folder shadows the editable
install.  vfcert therefore keeps its cache in a per-user folder, never inside the package:

1. ``$VFCERT_CACHE_DIR`` when set;
2. else ``$NUMBA_CACHE_DIR`` when set (numba's own override, honoured as numba would);
3. else ``$XDG_CACHE_HOME/vfcert`` (``~/.cache/vfcert`` when ``XDG_CACHE_HOME`` is unset);
4. else, when that folder cannot be written (no home folder), ``<tmp>/vfcert-<user>``.
"""

import contextlib
import os
import tempfile

__all__ = ["cache_dir", "numba_cache_dir", "kernel_cache", "cached_njit"]


def _writable(folder):
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def cache_dir():
    """The per-user folder vfcert caches in (created; see the module docstring for the order).

    Returns
    -------
    str
        An absolute path outside the installed package.
    """
    override = os.environ.get("VFCERT_CACHE_DIR")
    if override:
        return os.path.abspath(os.path.expanduser(override))
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = os.path.abspath(os.path.join(base, "vfcert"))
    if _writable(folder):
        return folder
    try:
        user = str(os.getuid())
    except AttributeError:  # no uid on Windows
        user = os.environ.get("USERNAME", "user")
    return os.path.join(tempfile.gettempdir(), f"vfcert-{user}")


def numba_cache_dir():
    """The folder numba writes vfcert's compiled kernel to (``$NUMBA_CACHE_DIR`` wins over ours)."""
    if os.environ.get("VFCERT_CACHE_DIR"):
        return os.path.join(cache_dir(), "numba")
    return os.environ.get("NUMBA_CACHE_DIR") or os.path.join(cache_dir(), "numba")


@contextlib.contextmanager
def kernel_cache():
    """Within this block, ``@njit(cache=True)`` caches into :func:`numba_cache_dir`.

    numba picks a function's cache folder when it is decorated, from ``numba.config.CACHE_DIR``;
    the setting is restored afterwards, so other numba code in the process keeps its own.
    """
    from numba.core import config
    before = config.CACHE_DIR
    config.CACHE_DIR = numba_cache_dir()
    try:
        yield
    finally:
        config.CACHE_DIR = before


def cached_njit(func):
    """``numba.njit(cache=True)(func)``, its cache in :func:`numba_cache_dir` (a decorator)."""
    from numba import njit
    with kernel_cache():
        return njit(cache=True)(func)
