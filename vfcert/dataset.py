"""Datasets of chunked results: one Parquet file a chunk and a manifest, resumable.

A dataset folder holds ``manifest.json`` (schema ``vfcert.dataset/1``: the kind of
study, its spec, the spec's SHA-256, the chunk size and, per finished chunk, its file,
row count and SHA-256) and ``chunk-NNNNNN.parquet`` files.  Each chunk is written to a
temporary file and renamed, then recorded in the manifest (itself written
atomically, at most every two seconds and at the end); a chunk file finished after
the manifest's last write is adopted on resume, so a killed run loses at most the
chunks in flight.  Re-opening with the
same spec resumes: chunks whose file is missing or whose checksum fails are done
again; a different spec is refused, naming the fields that differ.
"""

import hashlib
import json
import os

from vfcert.errors import InvalidInputError, MissingDependencyError
from vfcert.io import atomic_write

__all__ = ["SCHEMA", "Dataset", "spec_hash", "fill"]

SCHEMA = "vfcert.dataset/1"
MANIFEST = "manifest.json"


def spec_hash(spec):
    """SHA-256 of the canonical JSON of a spec."""
    return hashlib.sha256(json.dumps(spec, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _file_sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise MissingDependencyError("pyarrow", "datasets of chunked results") from None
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


class Dataset:
    """A dataset folder: open or create it for a spec, record chunks, read rows.

    Parameters
    ----------
    folder : str
    """

    def __init__(self, folder):
        self.folder = os.fspath(folder)
        self.manifest = None

    @property
    def _manifest_path(self):
        return os.path.join(self.folder, MANIFEST)

    @classmethod
    def open(cls, folder):
        """An existing dataset (for reading); errors name the folder and what is wrong."""
        ds = cls(folder)
        if not os.path.isdir(ds.folder):
            raise InvalidInputError(f"{ds.folder}: no such dataset folder")
        try:
            with open(ds._manifest_path, encoding="utf-8") as fh:
                m = json.load(fh)
        except FileNotFoundError:
            raise InvalidInputError(f"{ds.folder} is not a vfcert dataset (no {MANIFEST})") from None
        except (OSError, ValueError) as exc:
            raise InvalidInputError(f"{ds._manifest_path}: unreadable manifest ({exc})") from None
        if not isinstance(m, dict) or m.get("schema") != SCHEMA or not isinstance(m.get("chunks"), dict) \
                or not isinstance(m.get("spec"), dict) or not isinstance(m.get("chunk_size"), int):
            raise InvalidInputError(f"{ds.folder} is not a vfcert dataset (manifest schema {SCHEMA})")
        if spec_hash(m["spec"]) != m.get("spec_hash"):
            raise InvalidInputError(f"{ds._manifest_path}: the spec does not match its hash (edited)")
        ds.manifest = m
        return ds

    @classmethod
    def create_or_resume(cls, folder, kind, spec, chunk_size, n_chunks):
        """Open ``folder`` for this spec: new, or resumed when the spec matches.

        Returns the dataset; ``done_chunks()`` tells which chunks are already there.
        """
        _pyarrow()
        ds = cls(folder)
        if os.path.exists(ds.folder) and not os.path.isdir(ds.folder):
            raise InvalidInputError(f"{ds.folder} exists and is not a folder")
        spec = json.loads(json.dumps(spec))
        if os.path.isdir(ds.folder) and os.listdir(ds.folder):
            old = cls.open(ds.folder)
            m = old.manifest
            if m.get("kind") != kind or m["spec"] != spec or m["chunk_size"] != chunk_size:
                fields = _diff({"kind": m.get("kind"), "chunk_size": m["chunk_size"], **m["spec"]},
                               {"kind": kind, "chunk_size": chunk_size, **spec})
                raise InvalidInputError(f"{ds.folder} holds a different {m.get('kind')} (fields that differ: "
                                        f"{', '.join(fields)}); use another --out, or the same arguments to resume")
            ds.manifest = m
            adopted = ds._adopt_orphans()
            if not ds._drop_corrupted() and adopted:
                ds._save_manifest()
            return ds
        os.makedirs(ds.folder, exist_ok=True)
        ds.manifest = {"schema": SCHEMA, "kind": kind, "spec": spec, "spec_hash": spec_hash(spec),
                       "chunk_size": int(chunk_size), "n_chunks": int(n_chunks), "chunks": {}, "errors": {}}
        ds._save_manifest()
        return ds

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

    def _adopt_orphans(self):
        """Chunk files finished after the manifest's last write (a kill in between) are adopted:
        a chunk file only gets its final name once it is complete."""
        import pyarrow.parquet as pq
        known = {rec["file"] for rec in self.manifest["chunks"].values()}
        adopted = 0
        for name in os.listdir(self.folder):
            if name.startswith("chunk-") and name.endswith(".parquet") and name not in known:
                try:
                    index = int(name[6:-8])
                    rows = pq.ParquetFile(os.path.join(self.folder, name)).metadata.num_rows
                except (ValueError, OSError):
                    continue
                if 0 <= index < self.manifest["n_chunks"]:
                    self.manifest["chunks"][str(index)] = {"file": name, "rows": rows,
                                                           "sha256": _file_sha256(os.path.join(self.folder, name))}
                    adopted += 1
        return adopted

    def _drop_corrupted(self):
        """Forget chunks whose file is gone or fails its checksum: they are done again."""
        bad = []
        for key, rec in self.manifest["chunks"].items():
            path = os.path.join(self.folder, rec["file"])
            if not os.path.isfile(path) or _file_sha256(path) != rec["sha256"]:
                bad.append(key)
        for key in bad:
            del self.manifest["chunks"][key]
        if bad:
            self._save_manifest()
        return bad

    def done_chunks(self):
        return {int(k) for k in self.manifest["chunks"]}

    def write_chunk(self, index, rows):
        """Write one chunk's rows (a list of flat dicts) and record it in the manifest."""
        pa = _pyarrow()
        import pyarrow.parquet as pq
        name = f"chunk-{index:06d}.parquet"
        path = os.path.join(self.folder, name)
        tmp = path + ".tmp"
        table = pa.Table.from_pylist(rows)
        pq.write_table(table, tmp)
        os.replace(tmp, path)
        self.manifest["chunks"][str(index)] = {"file": name, "rows": len(rows), "sha256": _file_sha256(path)}
        self.manifest["errors"].pop(str(index), None)
        self._save_manifest(force=False)

    def record_error(self, index, message):
        self.manifest["errors"][str(index)] = message
        self._save_manifest()

    def rows_in(self, index):
        """The rows of one chunk as a list of dicts (checksum verified)."""
        import pyarrow.parquet as pq
        rec = self.manifest["chunks"].get(str(index))
        if rec is None:
            raise InvalidInputError(f"{self.folder}: chunk {index} is not done (re-run the command to finish it)")
        path = os.path.join(self.folder, rec["file"])
        if not os.path.isfile(path) or _file_sha256(path) != rec["sha256"]:
            raise InvalidInputError(f"{path}: missing or corrupted (checksum); re-run the command to redo it")
        return pq.read_table(path).to_pylist()

    def row(self, i):
        """Row ``i`` (0-based, in the order of the spec's enumeration)."""
        total = self.manifest["n_chunks"] * self.manifest["chunk_size"]
        if isinstance(i, bool) or not isinstance(i, int) or i < 0 or i >= total:
            raise InvalidInputError(f"--row must be a whole number from 0 to the number of rows - 1, got {i!r}")
        cs = self.manifest["chunk_size"]
        for r in self.rows_in(i // cs):
            if r.get("row") == i:
                return r
        raise InvalidInputError(f"{self.folder}: row {i} is not in the dataset")

    def all_rows(self):
        """Every row, chunk by chunk (a generator: memory stays bounded)."""
        for index in sorted(self.done_chunks()):
            yield from self.rows_in(index)


def fill(folder, kind, spec, n_items, chunk_size, task, workers=None, scheduler=None, progress=True):
    """Create or resume the dataset of ``n_items`` rows and run ``task`` on the chunks still to do.

    Each chunk is ``{"index", "spec", "start", "stop"}``; ``task`` (a module-level function
    of :mod:`vfcert.execute`'s kind) returns its rows.  Returns ``(dataset, summary)``.
    """
    from vfcert.execute import run_chunks
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise InvalidInputError(f"--chunk-size must be a whole number >= 1, got {chunk_size!r}")
    n_chunks = -(-n_items // chunk_size)
    ds = Dataset.create_or_resume(folder, kind, spec, chunk_size, n_chunks)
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
                             total=n_chunks - len(done))
    finally:
        ds.flush()
    return ds, summary
