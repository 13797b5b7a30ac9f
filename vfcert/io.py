"""Files: atomic writes, strict JSON and the provenance every saved artefact carries.

Every file vfcert writes goes to a temporary file in the target folder and is
renamed into place, so a killed process leaves either the old file or the new
one, never half of one.  JSON is strict (``allow_nan=False``): a non-finite
number is written as ``null`` by the caller, with a reason beside it.
"""

import json
import os
import re
import tempfile

from vfcert.errors import InvalidInputError

__all__ = ["first_difference", "atomic_write", "write_set", "check_set_folder", "check_output_file", "check_set", "file_sha256", "SET_INDEX", "package_versions", "check_extension", "schema",
           "validate_schema", "read_bounded", "strict_json_loads", "json_safe", "MAX_FILE_BYTES",
           "remove_dead_writers_temps"]

MAX_FILE_BYTES = 64 * 2 ** 20
"""The largest file vfcert reads (gain sets, manifests, studies, trajectories): 64 MiB."""


def _named(exc, path):
    """The OSError, saying which of the user's paths it is about (never a temporary name)."""
    out = OSError(f"cannot write {path}: {exc.strerror or exc}")
    out.errno = exc.errno
    return out


def check_output_file(path):
    """Refuse, before any work, a file that :func:`atomic_write` could not write.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    str
        ``path`` as a string.

    Raises
    ------
    InvalidInputError
        Its folder does not exist or is a file, ``path`` is a folder, or the folder is not
        writable.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    _existing_folder(path, folder)
    if os.path.isdir(path):
        raise InvalidInputError(f"cannot write {path}: it is a folder; give a file name")
    _writable(path, folder)
    return path


def _existing_folder(path, folder):
    """Refuse writing ``path`` into ``folder`` when that is missing or a file."""
    if not os.path.isdir(folder):
        if os.path.exists(folder):
            raise InvalidInputError(f"cannot write {path}: {folder} is a file, not a folder")
        raise InvalidInputError(f"cannot write {path}: folder {folder} does not exist")


def _writable(path, folder, hint=""):
    """Refuse writing ``path`` into ``folder`` when this process may not create files there."""
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InvalidInputError(f"cannot write {path}: folder {folder} is not writable{hint}")


def _host_tag():
    import hashlib
    import socket
    return hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]


def _temp_prefix():
    """``.vfcert-tmp-<host>-<pid>-``: whose temporary file it is, so a later run can tell a dead writer's."""
    return f".vfcert-tmp-{_host_tag()}-{os.getpid()}-"


_TEMP = re.compile(r"^\.vfcert-tmp-([0-9a-f]{8})-([0-9]+)-[A-Za-z0-9_]{8}\.tmp$")
_TEMP_STALE_SECONDS = 86_400  # another host's temporary file: removed only once a day old


def remove_dead_writers_temps(folder):
    """Remove the temporary files of :func:`atomic_write` that a killed run left in ``folder``.

    Only files named as ``atomic_write`` names them (``.vfcert-tmp-<host>-<pid>-<random>.tmp``),
    regular files, not links, and of a writer that is gone: a process of this host that no
    longer runs, or another host's file a day old.  Never a user's file.
    """
    import time
    try:
        entries = os.listdir(folder)
    except OSError:
        return
    host, now = _host_tag(), time.time()
    for entry in entries:
        m = _TEMP.match(entry)
        if m is None:
            continue
        path = os.path.join(folder, entry)
        try:
            if os.path.islink(path) or not os.path.isfile(path):
                continue
            if m.group(1) == host:
                pid = int(m.group(2))
                if pid == os.getpid():
                    continue
                try:
                    os.kill(pid, 0)
                    continue  # still running: its file
                except ProcessLookupError:
                    pass
                except PermissionError:
                    continue  # another user's live process
            elif now - os.path.getmtime(path) < _TEMP_STALE_SECONDS:
                continue
            os.unlink(path)
        except OSError:
            pass


def atomic_write(path, data, mode="w"):
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    The temporary file is named after this host and process; a killed run's is removed by
    the next write into the folder (:func:`remove_dead_writers_temps`).

    Raises
    ------
    InvalidInputError
        When the folder does not exist or ``path`` is a folder.
    OSError
        When the folder is not writable; the message names ``path``, never the
        temporary file.
    """
    path = check_output_file(path)
    folder = os.path.dirname(os.path.abspath(path))
    remove_dead_writers_temps(folder)
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=_temp_prefix(), suffix=".tmp")
    except OSError as exc:
        raise _named(exc, path) from None
    try:
        with os.fdopen(fd, mode) as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 is not what a saved file should have
        os.replace(tmp, path)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise _named(exc, path) from None
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def json_safe(obj):
    """``obj`` with every non-finite float replaced by None (strict JSON), recursively."""
    import math
    import numpy as np
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    return obj


def _a(what):
    """``what`` with its indefinite article."""
    return ("an " if what[:1].lower() in "aeiou" else "a ") + what


def read_bounded(path, what, limit=MAX_FILE_BYTES, error=InvalidInputError):
    """The bytes of a regular file of at most ``limit`` bytes; anything else is refused unread.

    The file is opened without blocking and checked on its descriptor, so a FIFO, a
    device (``/dev/zero``), a socket or a folder behind the name (a link included) is
    refused at once instead of hanging or reading without bound.

    Raises
    ------
    error
        (``InvalidInputError`` by default) naming ``path`` and what it is.
    """
    import stat
    path = os.fspath(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except IsADirectoryError:
        raise error(f"{path}: is a folder, not {_a(what)}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read it ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise error(f"{path}: is a folder, not {_a(what)}")
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{path}: not a regular file (a device, pipe or socket); {_a(what)} is a file")
        if st.st_size > limit:
            raise error(f"{path}: {st.st_size} bytes, larger than any {what} vfcert writes "
                        f"(at most {limit} bytes read)")
        # one read of the whole file (a regular file answers it in full): one copy of it in memory, not two
        data = os.read(fd, min(st.st_size, limit) + 1)
        chunks, total = [data], len(data)
        while total <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > limit:
            raise error(f"{path}: larger than any {what} vfcert writes (at most {limit} bytes read)")
        return data if len(chunks) == 1 else b"".join(chunks)
    except OSError as exc:
        raise error(f"{path}: cannot read it ({exc.strerror or exc})") from None
    finally:
        os.close(fd)


def _no_duplicates(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def _no_constant(name):
    raise ValueError(f"{name} is not JSON")


def _bounded_int(text):
    # an integer that no float holds (10**400 in a limit or a gain) is refused where it is read, not deep in numpy
    if len(text.lstrip("-")) > 300:
        raise ValueError(f"an integer of {len(text.lstrip('-'))} digits is beyond any number vfcert reads")
    return int(text)


def strict_json_loads(data):
    """JSON as vfcert writes it: no duplicate keys, no NaN or Infinity (ValueError otherwise)."""
    import json
    from vfcert.readers import check_json_shape
    if isinstance(data, bytes):
        data = data.decode("utf-8")
    check_json_shape(data, "", error=ValueError)  # depth and size bounded before the parser recurses
    return json.loads(data, object_pairs_hook=_no_duplicates, parse_constant=_no_constant, parse_int=_bounded_int)


def check_extension(path, allowed, what):
    """Refuse an output path whose ending is not one of ``allowed`` (before any work)."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in allowed:
        raise InvalidInputError(f"{what} {path!r}: unknown file type {ext or '(none)'!r}; "
                                f"use {', '.join(allowed)}")
    return ext


def package_versions():
    """Versions of vfcert and its numerical dependencies, for provenance."""
    from importlib import metadata
    out = {}
    for name in ("vfcert", "numpy", "scipy", "cvxpy", "clarabel", "control", "slycot"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def schema(name):
    """The JSON Schema shipped in ``vfcert/schemas/NAME.schema.json``."""
    import json
    from importlib import resources
    return json.loads(resources.files("vfcert.schemas").joinpath(f"{name}.schema.json").read_text("utf-8"))


def validate_schema(obj, name, source, adapt=None):
    """Check ``obj`` against a shipped schema; one error naming ``source`` and the field.

    ``adapt(schema)``, when given, may complete the schema first (for example with the
    required certificate kinds, which come from the registry, not from the file).
    """
    import jsonschema
    sch = schema(name)
    if adapt is not None:
        adapt(sch)
    validator = jsonschema.Draft202012Validator(sch)
    error = jsonschema.exceptions.best_match(validator.iter_errors(obj))
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "(top level)"
        raise InvalidInputError(f"{source}: field {where}: {error.message[:200]}")


_STAGED = re.compile(r"^\.vfcert-staged-[0-9a-f]{32}-[A-Za-z0-9._-]+\.tmp$")
_STALE_SECONDS = 600  # a staged file this old belongs to no run still writing (a report takes seconds)


def _clean_litter(folder):
    """Remove what a killed earlier run left in ``folder``: only files named as this module stages them, with a
    random 128-bit token (``.vfcert-staged-<token>-<name>.tmp``) and older than any run takes; nothing else."""
    import time
    now = time.time()
    for entry in os.listdir(folder):
        path = os.path.join(folder, entry)
        if _STAGED.match(entry) and os.path.isfile(path) and not os.path.islink(path) \
                and now - os.path.getmtime(path) > _STALE_SECONDS:
            try:
                os.unlink(path)
            except OSError:
                pass


SET_INDEX = ".vfcert-set.json"
"""The index of the set a folder holds: each file's SHA-256, written last (see :func:`check_set`)."""


def file_sha256(path):
    """SHA-256 of a file's bytes, read in blocks (report sets and dataset chunks alike)."""
    import hashlib
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_set(path):
    """Refuse a file of a written set that its folder's index does not name (a run killed between its renames).

    Parameters
    ----------
    path : str or path-like
        A file of a set written by :func:`write_set` (no index beside it: nothing to check).
    """
    folder, name = os.path.split(os.path.abspath(os.fspath(path)))
    index_path = os.path.join(folder, SET_INDEX)
    if not os.path.isfile(index_path):
        return
    try:
        with open(index_path, encoding="utf-8") as fh:
            index = json.load(fh)
        want = index["files"].get(name)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        raise InvalidInputError(f"{index_path}: unreadable set index; run the command that wrote the folder again")
    if want is not None and file_sha256(path) != want:
        raise InvalidInputError(f"{path}: not the file of the set its folder holds (a run was stopped between "
                                "writing its files): run it again to write the whole set")


def check_set_folder(folder):
    """Refuse, before any work, a folder that :func:`write_set` could not write into.

    Parameters
    ----------
    folder : str

    Returns
    -------
    str
        The folder's absolute path.

    Raises
    ------
    InvalidInputError
        ``folder`` is a file, its parent folder does not exist, or the folder (or, when it is
        still to be made, its parent) is not writable.
    """
    folder = os.path.abspath(os.fspath(folder))
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise InvalidInputError(f"cannot write the report into {folder}: it is a file, not a folder")
    parent = os.path.dirname(folder)
    _existing_folder(folder, parent)
    _writable(folder, folder if os.path.isdir(folder) else parent, " (choose another --out)")
    return folder


def write_set(folder, writers, drop=(), owned=None):
    """Write a set of files into ``folder``, the user's own files in it untouched.

    The folder is created when missing (its mode follows the umask) and never replaced,
    so a symlink to a folder, or a mount point, is written through.  Each file of the
    set is written to a hidden temporary file in the folder (``.vfcert-PID-...``) and the
    set is renamed into place only once every file is complete: a kill while writing
    leaves the old set.  Then the old set's index and members go before the first new file
    lands, so a kill during the swap leaves files of one run only (some of the old set, or
    some of the new one), never a mix; the index, renamed in last, says whether the set is whole.  What a killed run left (its staged files, named with its random
    token) is removed at a later run; nothing else in the folder or beside it is touched.

    Parameters
    ----------
    folder : str
    writers : dict
        ``{file name: callable(path)}``; each writes its file at the path it is given.
    drop : sequence of str
        Names of the set that are removed when not rewritten (a stale member of an older
        set would make the new one inconsistent).
    owned : callable | None
        ``owned(name, path) -> bool``: is the file there one this tool wrote? Only those are
        dropped (a user's own file of the same name stays). None: every one.

    Returns
    -------
    list of str
        The names written, inside ``folder``.
    """
    import uuid
    folder = check_set_folder(folder)
    staged = {}
    try:
        os.makedirs(folder, exist_ok=True)
        _clean_litter(folder)
        umask = os.umask(0)
        os.umask(umask)
        tag = f".vfcert-staged-{uuid.uuid4().hex}"  # this run's own token: only its files are ever removed
        for name, write in writers.items():
            staged[name] = os.path.join(folder, f"{tag}-{name}.tmp")
            write(staged[name])
            os.chmod(staged[name], 0o666 & ~umask)
        # the set's index, renamed in last: a kill between the renames leaves files the index does not name,
        # which readers (check_set) and the next run see; the index itself is the old set's or the new one's
        index = {"set": tag.split("-")[-1], "files": {name: file_sha256(tmp) for name, tmp in staged.items()}}
        staged[SET_INDEX] = os.path.join(folder, f"{tag}-{SET_INDEX}.tmp")
        with open(staged[SET_INDEX], "w", encoding="utf-8") as fh:
            json.dump(index, fh, sort_keys=True)
            fh.write("\n")
        os.chmod(staged[SET_INDEX], 0o666 & ~umask)
        # the old set goes before any file of the new one lands: its index first, then its members (those this
        # tool wrote, and those the new set replaces), so that a kill at any moment leaves files of one run only
        if os.path.isfile(os.path.join(folder, SET_INDEX)):
            os.unlink(os.path.join(folder, SET_INDEX))
        for name in list(writers) + [n for n in drop if n not in writers]:
            path = os.path.join(folder, name)
            if os.path.isfile(path) and not os.path.islink(path) and (
                    name in writers or owned is None or owned(name, path)):
                os.unlink(path)
        for name, tmp in list(staged.items()):  # the complete set lands, file after file, the index last
            os.replace(tmp, os.path.join(folder, name))
            del staged[name]
        for name in drop:
            path = os.path.join(folder, name)
            if name not in writers and os.path.isfile(path) and (owned is None or owned(name, path)):
                os.unlink(path)
    except OSError as exc:
        raise _named(exc, folder) from None
    finally:
        for tmp in staged.values():
            if os.path.exists(tmp):
                os.unlink(tmp)
    return list(writers)


def first_difference(stored, fresh, where="", name_keys=False):
    """The first key (dotted, ``[i]`` for list items) at which two JSON values differ, or None.

    Floats agree to 1e-9 relative (1e-12 absolute); bools, None and strings must be equal and of one type. With
    ``name_keys``, a dict whose keys differ is named with up to three of the differing keys.
    """
    import math
    if isinstance(fresh, dict):
        if not isinstance(stored, dict) or set(stored) != set(fresh):
            extra = sorted(set(stored) ^ set(fresh)) if name_keys and isinstance(stored, dict) else []
            return f"{where or '(top level)'}{f' (keys {extra[:3]})' if extra else ''}"
        for k in fresh:
            hit = first_difference(stored[k], fresh[k], f"{where}.{k}" if where else k, name_keys)
            if hit:
                return hit
        return None
    if isinstance(fresh, list):
        if not isinstance(stored, list) or len(stored) != len(fresh):
            return where
        for i, (a, b) in enumerate(zip(stored, fresh)):
            hit = first_difference(a, b, f"{where}[{i}]", name_keys)
            if hit:
                return hit
        return None
    if isinstance(fresh, bool) or fresh is None or isinstance(fresh, str):
        return None if (type(stored) is type(fresh) and stored == fresh) else where
    if isinstance(stored, bool) or not isinstance(stored, (int, float)):
        return where
    return None if math.isclose(stored, fresh, rel_tol=1e-9, abs_tol=1e-12) else where
