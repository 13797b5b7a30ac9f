"""Datasets of chunked results: one Parquet file a chunk and a manifest, resumable and checked.

A dataset folder holds ``_manifest.json`` (schema ``vfcert.dataset/2``, checked
against ``vfcert/schemas/dataset.schema.json``: the kind of study, its spec, the
spec's SHA-256, the chunk size and, per finished chunk, its file, row count, the
file's SHA-256 and the SHA-256 of its values) and ``chunk-NNNNNN.parquet`` files.
Names that start with ``_`` or ``.`` (the manifest, the lock, files being written)
are the ones pyarrow skips, so ``pandas.read_parquet(DIR)`` and
``pyarrow.dataset.dataset(DIR)`` read the rows as they are.

* Each chunk is written to a hidden temporary file and renamed; its Parquet metadata
  records the spec's hash, the chunk's index and the hash of its values.  The
  manifest is written atomically, at most every two seconds and at the end.
* On resume a chunk file the manifest does not list yet (a kill in between) is
  adopted only after its content is checked against the spec: the spec's hash and
  index in its metadata, the rows it must hold (exactly ``start..stop-1``), the
  values' hash recomputed from the table.  Anything else is set aside
  (``.rejected-...``) and the chunk is done again.  Listed chunks whose file is
  missing or fails its checksum are done again too.
* One writer at a time: an advisory lock (``fcntl.flock`` on ``.vfcert.lock``) is
  held for the whole run; a second run into the same folder is refused in one line.  The
  lock file is removed when the run ends, however it ends (done, refused, Ctrl-C, SIGTERM).
* A different spec is refused, naming the fields that differ.
"""

import hashlib
import json
import os

import numpy as np

from vfcert.errors import InvalidInputError, MissingDependencyError, VfcertError
from vfcert.io import atomic_write, file_sha256, read_bounded, strict_json_loads, validate_schema

__all__ = ["SCHEMA", "MANIFEST", "WORK", "Dataset", "DatasetLockedError", "spec_hash", "values_hash", "fill",
           "read_dataset", "ROW_VERIFIERS", "VERIFIED_KINDS"]

SCHEMA = "vfcert.dataset/2"
MANIFEST = "_manifest.json"
_OLD_MANIFEST = "manifest.json"
_LOCK = ".vfcert.lock"
WORK = "_work"  # a command's own intermediate datasets (a schedule's octree levels); pyarrow skips "_" names


class DatasetLockedError(InvalidInputError):
    """Another vfcert run holds the dataset folder."""


def spec_hash(spec):
    """SHA-256 of the canonical JSON of a spec."""
    return hashlib.sha256(json.dumps(spec, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def values_hash(rows):
    """SHA-256 of a chunk's rows as canonical JSON (floats by repr, NaN as null)."""
    def clean(v):
        if isinstance(v, float) and v != v:
            return None
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v
    try:  # no NaN or infinity: cleaning changes nothing, and the rows are dumped as they are (the client's hot path)
        text = json.dumps(rows, sort_keys=True, separators=(",", ":"), allow_nan=False, default=str)
    except ValueError:
        text = json.dumps([{k: clean(v) for k, v in r.items()} for r in rows], sort_keys=True,
                          separators=(",", ":"), allow_nan=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


ROW_VERIFIERS: dict = {}
"""kind -> ``verify(rows, spec, index, where)``: re-verifies a chunk's rows from their own numbers (a sweep row's
gains, a schedule leaf's box) and raises a VfcertError naming the first that fails. The layers above register
theirs (``certify`` for sweeps and schedules); a kind without one is checked for its structure only."""


VERIFIED_KINDS = ("sweep", "schedule", "montecarlo")
"""Kinds whose rows are never read unverified: their verifiers register in :data:`ROW_VERIFIERS`."""


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise MissingDependencyError("pyarrow", "datasets of chunked results", extra="scale") from None
    return pyarrow


def _diff(a, b, prefix=""):
    out = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key), b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _diff(va, vb, f"{prefix}{key}.")
        elif va != vb:
            out.append(f"{prefix}{key}")
    return out


def _chunk_name(index):
    return f"chunk-{index:06d}.parquet"


class Dataset:
    """A dataset folder: open or create it for a spec, record chunks, read rows.

    Parameters
    ----------
    folder : str
    """

    def __init__(self, folder):
        self.folder = os.fspath(folder)
        self.manifest = None
        self._lock_fd = None

    @property
    def _manifest_path(self):
        return os.path.join(self.folder, MANIFEST)

    # --- reading ------------------------------------------------------------------

    @classmethod
    def open(cls, folder):
        """An existing dataset (for reading); errors name the folder and what is wrong."""
        ds = cls(folder)
        if not os.path.isdir(ds.folder):
            raise InvalidInputError(f"{ds.folder}: no such dataset folder")
        if not os.path.exists(ds._manifest_path):
            if os.path.exists(os.path.join(ds.folder, _OLD_MANIFEST)):
                raise InvalidInputError(f"{ds.folder}: written by an older vfcert (schema vfcert.dataset/1); "
                                        "run the study again into a new folder")
            raise InvalidInputError(f"{ds.folder} is not a vfcert dataset (no {MANIFEST})")
        data = read_bounded(ds._manifest_path, "dataset manifest")  # its own one-line refusal, not wrapped
        try:
            m = strict_json_loads(data)
        except (ValueError, RecursionError) as exc:
            raise InvalidInputError(f"{ds._manifest_path}: unreadable manifest ({exc})") from None
        validate_schema(m, "dataset", ds._manifest_path)
        if spec_hash(m["spec"]) != m["spec_hash"]:
            raise InvalidInputError(f"{ds._manifest_path}: the spec does not match its hash (edited)")
        if m["n_chunks"] != -(-m["n_items"] // m["chunk_size"]):
            raise InvalidInputError(f"{ds._manifest_path}: n_chunks does not match n_items / chunk_size (edited)")
        for key, rec in m["chunks"].items():
            k = int(key)
            if k >= m["n_chunks"] or rec["file"] != _chunk_name(k) or rec["rows"] != ds._expected_rows(m, k):
                raise InvalidInputError(f"{ds._manifest_path}: chunk {key} is not a chunk of this dataset "
                                        f"(index, file or row count); the manifest was edited")
        ds.manifest = m
        return ds

    @staticmethod
    def _expected_rows(m, index):
        start = index * m["chunk_size"]
        return max(0, min(m["n_items"], start + m["chunk_size"]) - start)

    def done_chunks(self):
        return {int(k) for k in self.manifest["chunks"]}

    @property
    def complete(self):
        """Every chunk is done."""
        return len(self.manifest["chunks"]) == self.manifest["n_chunks"]

    @property
    def n_rows(self):
        return sum(rec["rows"] for rec in self.manifest["chunks"].values())

    def rows_in(self, index):
        """The rows of one chunk as a list of dicts (checksum verified)."""
        import pyarrow.parquet as pq
        rec = self.manifest["chunks"].get(str(index))
        if rec is None:
            raise InvalidInputError(f"{self.folder}: chunk {index} is not done (re-run the command to finish it)")
        path = os.path.join(self.folder, rec["file"])
        if not os.path.isfile(path) or file_sha256(path) != rec["sha256"]:
            raise InvalidInputError(f"{path}: missing or corrupted (checksum); re-run the command to redo it")
        rows = pq.read_table(path).to_pylist()
        start = index * self.manifest["chunk_size"]
        if [r.get("row") for r in rows] != list(range(start, start + self._expected_rows(self.manifest, index))):
            raise InvalidInputError(f"{path}: holds the rows of another chunk (the manifest was edited); re-run the "
                                    "command to repair it")
        return rows

    def verify_rows(self, index, rows, full=False):
        """Re-verify one chunk's rows with its kind's verifier (:data:`ROW_VERIFIERS`); raises naming the row.

        A kind whose rows are re-derivable (:data:`VERIFIED_KINDS`) is refused when its verifier is not
        registered (its layer not imported): ``vfcert.read_dataset`` imports them.  ``full`` asks a
        sampling verifier (Monte-Carlo runs) to re-run every row.
        """
        kind = self.manifest["kind"]
        fn = ROW_VERIFIERS.get(kind)
        if fn is None and kind in VERIFIED_KINDS:
            raise InvalidInputError(f"{self.folder}: {kind} rows are read only re-verified, and their verifier is not "
                                    "loaded: use vfcert.read_dataset (or import vfcert.sim and vfcert.certify)")
        if fn is not None:
            where = f"{self.folder} chunk {index}"
            fn(rows, self.manifest["spec"], index, where, full=True) if full else fn(
                rows, self.manifest["spec"], index, where)

    def row(self, i):
        """Row ``i`` (0-based, in the order of the spec's enumeration)."""
        total = self.manifest["n_items"]
        if isinstance(i, bool) or not isinstance(i, int) or i < 0 or i >= total:
            raise InvalidInputError(f"--row must be a whole number from 0 to {total - 1}, got {i!r}")
        cs = self.manifest["chunk_size"]
        for r in self.rows_in(i // cs):
            if r.get("row") == i:
                return r
        raise InvalidInputError(f"{self.folder}: row {i} is not in the dataset")

    def all_rows(self):
        """Every row, chunk by chunk (a generator: memory stays bounded)."""
        for index in sorted(self.done_chunks()):
            yield from self.rows_in(index)

    def verified_rows(self, full=False):
        """Every row, chunk by chunk, each chunk re-verified first (:meth:`verify_rows`; ``full``: every row)."""
        for index in sorted(self.done_chunks()):
            rows = self.rows_in(index)
            self.verify_rows(index, rows, full=full)
            yield from rows

    # --- writing ------------------------------------------------------------------

    def _lock(self):
        """Hold the folder's advisory lock for this process, or refuse in one line."""
        import fcntl
        path = os.path.join(self.folder, _LOCK)
        for _ in range(10):  # the lock file is removed on release: a lock won on a removed file is no lock
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 64).decode(errors="replace").strip()
                os.close(fd)
                raise DatasetLockedError(f"{self.folder}: another vfcert run is writing this dataset"
                                         + (f" (pid {holder})" if holder else "")
                                         + "; wait for it to finish, or use another --out") from None
            try:
                if os.stat(path).st_ino == os.fstat(fd).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        else:
            raise DatasetLockedError(f"{self.folder}: its lock keeps changing hands; try again")
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._lock_fd = fd

    def close(self):
        """Write the manifest if needed and release the lock."""
        try:
            self.flush()
        finally:
            self._unlock()

    def _unlock(self):
        """Remove the lock file (still holding it, so no other run holds it) and release the flock."""
        if self._lock_fd is not None:
            path = os.path.join(self.folder, _LOCK)
            try:
                if os.stat(path).st_ino == os.fstat(self._lock_fd).st_ino:
                    os.remove(path)  # nothing of a run is left once it ended, however it ended
            except OSError:
                pass
            os.close(self._lock_fd)  # closing the descriptor releases the flock
            self._lock_fd = None

    @classmethod
    def create_or_resume(cls, folder, kind, spec, chunk_size, n_items):
        """Open ``folder`` for this spec, locked: new, or resumed when the spec matches.

        Returns the dataset; ``done_chunks()`` tells which chunks are already there.
        Call :meth:`close` when done (``fill`` does).
        """
        _pyarrow()
        ds = cls(folder)
        _refuse_a_file_on_the_way(folder)
        spec = json.loads(json.dumps(spec))
        n_chunks = -(-n_items // chunk_size)
        fresh = not os.path.isdir(ds.folder) or not [e for e in os.listdir(ds.folder) if e != WORK]
        made = not os.path.isdir(ds.folder)
        lock_was_there = os.path.exists(os.path.join(ds.folder, _LOCK))
        os.makedirs(ds.folder, exist_ok=True)
        ds._lock()
        try:
            entries = [e for e in os.listdir(ds.folder) if e not in (_LOCK, WORK)]
            if entries:
                if not os.path.exists(ds._manifest_path) and not fresh and not any(
                        e.startswith("chunk-") for e in entries):
                    raise InvalidInputError(f"{ds.folder} is not empty and not a vfcert dataset; "
                                            "give a new or empty folder")
                _repair_counts(ds._manifest_path, spec, n_items, chunk_size)
                old = cls.open(ds.folder)
                m = old.manifest
                if m["kind"] != kind or m["spec"] != spec or m["chunk_size"] != chunk_size:
                    fields = _diff({"kind": m["kind"], "chunk_size": m["chunk_size"], **m["spec"]},
                                   {"kind": kind, "chunk_size": chunk_size, **spec})
                    raise InvalidInputError(f"{ds.folder} holds a different {m['kind']} (fields that differ: "
                                            f"{', '.join(fields)}); use another --out, or the same arguments "
                                            "to resume")
                ds.manifest = m
                changed = ds._drop_corrupted()
                if ds._adopt_orphans() or changed:
                    ds._save_manifest()
                return ds
            ds.manifest = {"schema": SCHEMA, "kind": kind, "spec": spec, "spec_hash": spec_hash(spec),
                           "chunk_size": int(chunk_size), "n_chunks": int(n_chunks), "n_items": int(n_items),
                           "chunks": {}, "errors": {}}
            ds._save_manifest()
            return ds
        except BaseException:
            ds.close()
            if not lock_was_there and not os.path.exists(ds._manifest_path):  # refused: leave the folder as it was
                try:
                    os.remove(os.path.join(ds.folder, _LOCK))
                    if made and not os.listdir(ds.folder):
                        os.rmdir(ds.folder)
                except OSError:
                    pass
            raise

    def _save_manifest(self, force=True):
        """Write the manifest atomically; ``force=False`` writes at most every 2 s (chunk by chunk
        the rewrite would cost O(chunks^2); the chunk files themselves are the record)."""
        import time
        now = time.monotonic()
        if not force and now - getattr(self, "_saved_at", -1e9) < 2.0:
            self._dirty = True
            return
        atomic_write(self._manifest_path, json.dumps(self.manifest, sort_keys=True) + "\n")
        self._saved_at, self._dirty = now, False

    def flush(self):
        """Write the manifest if chunks were recorded since the last write."""
        if getattr(self, "_dirty", False):
            self._save_manifest()

    def _check_chunk(self, index, path):
        """The values' hash when the file is chunk ``index`` of this spec and its rows re-verify, else the reason."""
        import pyarrow.parquet as pq
        try:
            pf = pq.ParquetFile(path)
            meta = {k.decode(): v.decode() for k, v in (pf.schema_arrow.metadata or {}).items()}
            rows = pf.read().to_pylist()
        except Exception as exc:  # a truncated or bit-flipped Parquet file fails in many ways
            return None, f"unreadable ({type(exc).__name__})"
        m = self.manifest
        if meta.get("vfcert.spec_hash") != m["spec_hash"]:
            return None, "written for another spec"
        if meta.get("vfcert.chunk") != str(index):
            return None, f"written as chunk {meta.get('vfcert.chunk')}"
        start = index * m["chunk_size"]
        want = list(range(start, start + self._expected_rows(m, index)))
        if [r.get("row") for r in rows] != want:
            return None, f"holds rows other than {want[0] if want else 0}..{want[-1] if want else -1}"
        digest = values_hash(rows)
        if meta.get("vfcert.values_sha256") != digest:
            return None, "its values do not match their hash"
        try:  # kept or adopted only when its rows re-verify (a forged chunk with its hashes recomputed is not)
            self.verify_rows(index, rows)
        except VfcertError as exc:
            return None, f"a row does not re-verify ({' '.join(str(exc).split())[:160]})"
        return digest, None

    def _adopt_orphans(self):
        """Chunk files finished after the manifest's last write (a kill in between) are adopted
        after their content was checked; anything else is set aside and the chunk redone."""
        known = {rec["file"] for rec in self.manifest["chunks"].values()}
        adopted = 0
        for name in sorted(os.listdir(self.folder)):
            if not (name.startswith("chunk-") and name.endswith(".parquet")) or name in known:
                continue
            path = os.path.join(self.folder, name)
            try:
                index = int(name[6:-8])
            except ValueError:
                index = -1
            digest, why = (None, "not a chunk of this dataset") if not 0 <= index < self.manifest["n_chunks"] \
                else self._check_chunk(index, path)
            if digest is None:
                os.replace(path, os.path.join(self.folder, f".rejected-{name}"))
                import logging
                logging.getLogger("vfcert").warning("%s: not adopted (%s); the chunk is done again", path, why)
                continue
            self.manifest["chunks"][str(index)] = {"file": name, "rows": self._expected_rows(self.manifest, index),
                                                   "sha256": file_sha256(path), "values_sha256": digest}
            adopted += 1
        return adopted

    def _drop_corrupted(self):
        """Forget chunks whose file is gone, fails its checksum, holds other rows than its index's, or whose rows do
        not re-verify (a forged chunk with its hashes recomputed): they are done again, and the run says so."""
        import logging
        bad = []
        for key, rec in self.manifest["chunks"].items():
            path = os.path.join(self.folder, rec["file"])
            why = None
            if not os.path.isfile(path) or file_sha256(path) != rec["sha256"]:
                why = "missing or corrupted"
            else:
                digest, why = self._check_chunk(int(key), path)
                if why is None and digest != rec.get("values_sha256"):
                    why = "its values are not those the manifest recorded"
            if why is not None:
                bad.append(key)
                if os.path.isfile(path) and why != "missing or corrupted":
                    os.replace(path, os.path.join(self.folder, f".rejected-{rec['file']}"))
                logging.getLogger("vfcert").warning("%s: chunk %s %s; it is done again", self.folder, key, why)
        for key in bad:
            del self.manifest["chunks"][key]
        return bad

    def write_chunk(self, index, rows):
        """Write one chunk's rows (a list of flat dicts) and record it in the manifest."""
        pa = _pyarrow()
        import pyarrow.parquet as pq
        want = self._expected_rows(self.manifest, index)
        if len(rows) != want:
            raise InvalidInputError(f"chunk {index}: {len(rows)} rows, expected {want}")
        name = _chunk_name(index)
        path = os.path.join(self.folder, name)
        tmp = os.path.join(self.folder, f".{name}.tmp")  # hidden: readers of the folder skip it
        table = pa.Table.from_pylist(rows)
        digest = values_hash(table.to_pylist())  # as a reader will see the values
        table = table.replace_schema_metadata({"vfcert.spec_hash": self.manifest["spec_hash"],
                                               "vfcert.chunk": str(index), "vfcert.values_sha256": digest})
        pq.write_table(table, tmp)
        os.replace(tmp, path)
        self.manifest["chunks"][str(index)] = {"file": name, "rows": len(rows), "sha256": file_sha256(path),
                                               "values_sha256": digest}
        self.manifest["errors"].pop(str(index), None)
        self._save_manifest(force=False)

    def record_error(self, index, message):
        self.manifest["errors"][str(index)] = message
        self._save_manifest()


def fill(folder, kind, spec, n_items, chunk_size, task, workers=None, scheduler=None, progress=True,
         cluster_timeout=None):
    """Create or resume the dataset of ``n_items`` rows and run ``task`` on the chunks still to do.

    Each chunk is ``{"index", "spec", "start", "stop"}``; ``task`` (a module-level function
    of :mod:`vfcert.execute`'s kind) returns its rows.  Returns ``(dataset, summary)``;
    ``dataset.complete`` says whether every chunk is done.
    """
    from vfcert.execute import _check, run_chunks
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or not 1 <= chunk_size <= MAX_CHUNK_SIZE:
        raise InvalidInputError(f"--chunk-size must be a whole number from 1 to {MAX_CHUNK_SIZE:,} (a chunk's rows "
                                f"are held in memory), got {chunk_size!r}")
    if isinstance(n_items, bool) or not isinstance(n_items, int) or not 0 <= n_items <= MAX_ITEMS:
        raise InvalidInputError(f"a dataset holds at most {MAX_ITEMS:,} rows, not {n_items!r}")
    _check(workers, scheduler)  # --workers and --scheduler refused before the folder is made
    n_chunks = -(-n_items // chunk_size)
    made = _outermost_missing(folder)  # what this call makes (a schedule's level also makes its _work and its folder)
    ds = Dataset.create_or_resume(folder, kind, spec, chunk_size, n_items)
    done = ds.done_chunks()

    def chunks():  # a generator: the client never holds the whole list
        for k in range(n_chunks):
            if k not in done:
                yield {"index": k, "spec": spec, "start": k * chunk_size,
                       "stop": min(n_items, (k + 1) * chunk_size)}
    try:
        summary = run_chunks(task, chunks(), lambda c, rows: ds.write_chunk(c["index"], rows),
                             lambda c, msg: ds.record_error(c["index"], msg), workers=workers,
                             scheduler=scheduler, progress=progress, skipped=len(done), desc=kind,
                             total=n_chunks - len(done), timeout=cluster_timeout)
    except InvalidInputError:  # refused before any chunk ran (no scheduler answered): the folders it made go
        ds.close()
        if made is not None and not ds.manifest["chunks"] and not ds.manifest["errors"]:
            _remove_unused(ds.folder, made)
        raise
    finally:
        ds.close()
    return ds, summary


def _outermost_missing(folder):
    """The outermost of ``folder`` and its parents that does not exist yet (None when ``folder`` exists)."""
    folder, missing = os.path.abspath(folder), None
    while not os.path.exists(folder):
        missing, folder = folder, os.path.dirname(folder)
    return missing


MAX_CHUNK_SIZE = 100_000
"""The most rows of one chunk (held in memory while it is written)."""
MAX_ITEMS = 10_000_000
"""The most rows of one dataset (its manifest lists every chunk)."""


def _refuse_a_file_on_the_way(folder):
    """Refuse, in one line, a dataset folder that is a file or lies under one (``--out afile/``, ``afile/sub``)."""
    here = os.path.abspath(os.fspath(folder))  # abspath drops a trailing slash, which made "afile/" look absent
    while True:
        if os.path.lexists(here):
            if not os.path.isdir(here):
                what = "is a file, not a folder" if here == os.path.abspath(os.fspath(folder)) else \
                    f"lies under {here}, which is a file"
                raise InvalidInputError(f"cannot write the dataset {os.fspath(folder)}: it {what}; give a folder")
            return
        parent = os.path.dirname(here)
        if parent == here:
            return
        here = parent


def _remove_unused(folder, made):
    """Remove a dataset folder this run wrote nothing into but its manifest and lock, and its parents
    up to ``made`` (the outermost one it made), each only when nothing else is in it."""
    folder, made = os.path.abspath(folder), os.path.abspath(made)
    try:
        for name in (MANIFEST, _LOCK):
            path = os.path.join(folder, name)
            if os.path.isfile(path):
                os.remove(path)
        while True:
            os.rmdir(folder)
            if folder == made:
                break
            folder = os.path.dirname(folder)
    except OSError:
        pass


def _as_matrix(v):
    """A cell that holds a matrix (a list of equal rows of numbers) as a float ndarray; anything else unchanged."""
    if isinstance(v, (list, tuple)) and v and all(isinstance(r, (list, tuple)) for r in v) \
            and len({len(r) for r in v}) == 1:
        try:
            return np.array(v, dtype=float)
        except (TypeError, ValueError):
            return v
    return v


def _repair_counts(manifest_path, spec, n_items, chunk_size):
    """Counts come from the spec, never from the manifest: an edited n_items or n_chunks is rewritten (and said)."""
    import logging
    try:
        m = strict_json_loads(read_bounded(manifest_path, "dataset manifest"))
    except (OSError, ValueError, RecursionError, InvalidInputError):
        return  # open() says what is wrong with it
    if not isinstance(m, dict) or m.get("spec") != spec or spec_hash(spec) != m.get("spec_hash") \
            or m.get("chunk_size") != chunk_size:
        return  # another spec: refused by the caller
    n_chunks = -(-n_items // chunk_size)
    if m.get("n_items") == n_items and m.get("n_chunks") == n_chunks:
        return
    logging.getLogger("vfcert").warning("%s: n_items/n_chunks were %s/%s, the spec gives %d/%d (edited): repaired",
                                        manifest_path, m.get("n_items"), m.get("n_chunks"), n_items, n_chunks)
    m["n_items"], m["n_chunks"] = int(n_items), int(n_chunks)
    chunks = m.get("chunks") if isinstance(m.get("chunks"), dict) else {}
    def fits(k, v):  # a record the spec-derived counts agree with; others are checked again as orphans
        if not (str(k).isdigit() and int(k) < n_chunks and isinstance(v, dict)):
            return False
        start = int(k) * chunk_size
        return v.get("rows") == max(0, min(n_items, start + chunk_size) - start) and v.get("file") == _chunk_name(int(k))
    m["chunks"] = {k: v for k, v in chunks.items() if fits(k, v)}
    atomic_write(manifest_path, json.dumps(m, sort_keys=True) + "\n")


def read_dataset(folder):
    """A sweep, schedule or Monte-Carlo dataset as a pandas DataFrame, its matrices as (6, 6) float arrays.

    Every chunk is read through the manifest (its checksum verified, chunks in the spec's
    order); ``pandas.read_parquet(folder)`` reads the same rows but gives each matrix as an
    object array of row arrays.

    Parameters
    ----------
    folder : str or path-like
        A dataset folder written by ``vfcert sweep``, ``vfcert schedule`` or ``vfcert montecarlo``.

    Returns
    -------
    pandas.DataFrame
    """
    try:
        import pandas as pd
    except ImportError:
        raise MissingDependencyError("pandas", "read_dataset (datasets as DataFrames)", extra="pandas") from None
    ds = Dataset.open(folder)
    rows = []
    for index in sorted(ds.done_chunks()):
        chunk = ds.rows_in(index)
        ds.verify_rows(index, chunk)  # nothing forged is read: each row re-verified from its own numbers
        rows += chunk
    df = pd.DataFrame(rows)
    for col in df.columns:
        if len(df) and isinstance(df[col].iloc[0], (list, tuple)):
            df[col] = [_as_matrix(v) for v in df[col]]
    return df
