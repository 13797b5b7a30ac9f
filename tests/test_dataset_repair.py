"""Datasets re-verify what they keep: edited manifests and forged chunks (hashes recomputed) are repaired or refused."""

import json
import os

import numpy as np
import pytest

pytest.importorskip("pyarrow")

import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

import vfcert  # noqa: E402
from vfcert.certify.region.sweep_dataset import run_sweep, sweep_spec  # noqa: E402
from vfcert.dataset import MANIFEST, values_hash  # noqa: E402
from vfcert.io import file_sha256  # noqa: E402
from vfcert.commands import main  # noqa: E402

SPEC = sweep_spec((-0.2, 0.2, 3), (0.0, 0.0, 1), (0.8, 1.2, 3), "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))


def _sweep(folder):
    ds, s = run_sweep(str(folder), SPEC, chunk_size=3, workers=1, progress=False)
    return ds


def _manifest(folder):
    return json.loads((folder / MANIFEST).read_text())


def _save_manifest(folder, m):
    (folder / MANIFEST).write_text(json.dumps(m, sort_keys=True) + "\n")


def _rewrite_chunk(folder, index, edit):
    """Edit a chunk's rows and recompute every hash, as a careful forger would."""
    m = _manifest(folder)
    rec = m["chunks"][str(index)]
    path = folder / rec["file"]
    table = pq.read_table(path)
    rows = edit(table.to_pylist())
    new = pa.Table.from_pylist(rows)
    digest = values_hash(new.to_pylist())
    meta = {k.decode(): v.decode() for k, v in table.schema.metadata.items()}
    meta["vfcert.values_sha256"] = digest
    pq.write_table(new.replace_schema_metadata(meta), path)
    rec["sha256"], rec["values_sha256"] = file_sha256(str(path)), digest
    _save_manifest(folder, m)


def test_a_forged_chunk_is_refused_by_readers_and_redone_on_resume(tmp_path):
    folder = tmp_path / "grid"
    _sweep(folder)
    genuine = vfcert.read_dataset(folder)

    def double(rows):
        for r in rows:
            r["K_c"] = (2 * np.array(r["K_c"])).tolist()  # gains x2, gamma kept
        return rows
    _rewrite_chunk(folder, 1, double)
    with pytest.raises(vfcert.VfcertError, match="disagrees"):
        vfcert.read_dataset(folder)
    assert main(["check", str(folder), "--row", "4"]) == 2
    _sweep(folder)  # the same command repairs it: the forged file set aside, the chunk done again
    assert (folder / ".rejected-chunk-000001.parquet").exists()
    again = vfcert.read_dataset(folder)
    assert all(np.array_equal(a, b) for a, b in zip(again["K_c"], genuine["K_c"]))


def test_swapped_chunks_with_swapped_hashes_are_repaired(tmp_path, capsys):
    folder = tmp_path / "grid"
    _sweep(folder)
    m = _manifest(folder)
    a, b = m["chunks"]["0"], m["chunks"]["1"]
    os.replace(folder / a["file"], folder / "tmp")
    os.replace(folder / b["file"], folder / a["file"])
    os.replace(folder / "tmp", folder / b["file"])
    a["sha256"], b["sha256"] = b["sha256"], a["sha256"]
    a["values_sha256"], b["values_sha256"] = b["values_sha256"], a["values_sha256"]
    _save_manifest(folder, m)
    assert main(["check", str(folder), "--row", "1"]) == 2
    assert "rows of another chunk" in capsys.readouterr().err
    _sweep(folder)
    assert main(["check", str(folder), "--row", "1"]) == 0
    assert list(vfcert.read_dataset(folder)["row"]) == list(range(9))


def test_counts_come_from_the_spec_not_the_manifest(tmp_path):
    folder = tmp_path / "grid"
    _sweep(folder)
    m = _manifest(folder)
    m["n_items"], m["n_chunks"] = 4, 2  # halved, consistently
    m["chunks"] = {k: v for k, v in m["chunks"].items() if int(k) < 2}
    m["chunks"]["1"]["rows"] = 1
    _save_manifest(folder, m)
    ds = _sweep(folder)  # resumes, repaired, instead of failing every time
    assert ds.complete and ds.n_rows == 9 and _manifest(folder)["n_items"] == 9


def test_a_forged_orphan_chunk_is_not_adopted(tmp_path):
    # a chunk file the manifest does not list yet (a kill before its write) is adopted only if its rows re-verify
    folder = tmp_path / "grid"
    _sweep(folder)

    def double(rows):
        for r in rows:
            r["K_e"] = (2 * np.array(r["K_e"])).tolist()
        return rows
    _rewrite_chunk(folder, 2, double)
    m = _manifest(folder)
    del m["chunks"]["2"]
    _save_manifest(folder, m)
    _sweep(folder)
    assert (folder / ".rejected-chunk-000002.parquet").exists()
    assert np.allclose(vfcert.read_dataset(folder)["K_e"][8], 2.4 * np.eye(6))


def test_the_values_hash_is_the_canonical_json_of_the_cleaned_rows():
    # the fast path (no NaN, no infinity: dumped as they are) gives the hash every dataset on disk was written with
    import hashlib

    from vfcert.dataset import values_hash

    def by_definition(rows):  # NaN as null at any depth of lists, everything else as json writes it
        def clean(v):
            if isinstance(v, float) and v != v:
                return None
            return [clean(x) for x in v] if isinstance(v, list) else v
        text = json.dumps([{k: clean(v) for k, v in r.items()} for r in rows], sort_keys=True,
                          separators=(",", ":"), allow_nan=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()
    rng = np.random.default_rng(7)
    for _ in range(200):
        rows = [{"row": i, "x": float(rng.normal()), "K_c": rng.normal(size=(6, 6)).tolist(), "status": "certified",
                 "note": None} for i in range(4)]
        for r in rows:
            u = rng.random()
            if u < 0.2:
                r["x"] = float("nan")
            elif u < 0.3:
                r["K_c"][1][4] = float("nan")
            elif u < 0.4:
                r["x"] = float("-inf")
        assert values_hash(rows) == by_definition(rows)
    assert values_hash([{"a": 1.0}]) == hashlib.sha256(b'[{"a":1.0}]').hexdigest()  # pinned: the format itself
