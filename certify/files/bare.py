"""Bring your own gains: K_c, K_e and p_d from a file another tool wrote, to be certified here.

A *bare* file holds only the gains and the reference, as MATLAB/Octave, NumPy, a ROS 2
parameter file, JSON or a CSV would write them; it carries no certificate. vfcert reads the
three arrays, certifies them from scratch, and can write a verified gain-set file from them
(``vfcert certify FILE --out g.json``). A file that does carry vfcert's certificate (a
``certificate_json`` or ``schema`` entry) is never read as bare: it goes to the strict
reader of :mod:`vfcert.certify.files.formats`, so an edited gain-set file is refused, not
re-certified.

Accepted shapes: a gain is 6x6, 36 numbers (row-major), six (the diagonal) or one (k I6);
p_d is three numbers (3, 1x3 or 3x1). Names: ``K_c``/``Kc``, ``K_e``/``Ke``, ``p_d``/``pd``
(any case), in a ROS 2 file under ``ros__parameters`` with or without a ``vfcert.`` prefix.
"""

from __future__ import annotations

import csv
import io
import json
import os
from typing import NamedTuple

import numpy as np

from vfcert.errors import GainFileError
from vfcert.io import read_bounded, strict_json_loads
from vfcert.certify.files.formats import HDF5_MAT, is_hdf5_mat

__all__ = ["BareGains", "is_vfcert_gain_set", "read_bare_gains"]

_NAMES = {"K_c": ("k_c", "kc"), "K_e": ("k_e", "ke"), "p_d": ("p_d", "pd")}
BINARY = (".mat", ".npz")


class BareGains(NamedTuple):
    """``(K_c, K_e, p_d)`` read from a bare file, with ``source`` saying which file and format."""

    K_c: np.ndarray
    K_e: np.ndarray
    p_d: np.ndarray
    source: str = ""


def is_vfcert_gain_set(data: bytes, ext: str) -> bool:
    """Does this file carry vfcert's certificate (then only the strict reader may read it)?"""
    if ext in BINARY:
        return b"certificate_json" in data
    text = data.decode("utf-8", errors="replace")
    if ext == ".json":
        try:
            obj = json.loads(text)
        except ValueError:
            return False
        return isinstance(obj, dict) and ("schema" in obj or "certificate" in obj)
    return "certificate_json" in text


def _gain(value, name, path):
    a = np.asarray(value, dtype=float)
    if a.size == 36:
        a = a.reshape(6, 6)  # row-major, as ROS 2 and numpy write it (a 6x6 .mat variable is already 6x6)
    elif a.size == 6:
        a = np.diag(a.ravel())
    elif a.size == 1:
        a = float(a.ravel()[0]) * np.eye(6)
    else:
        raise GainFileError(f"{path}: {name} must be 6x6, 36 numbers (row-major), six (the diagonal) or one "
                            f"(k I6), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GainFileError(f"{path}: {name} has a value that is not finite")
    return a


def _position(value, path):
    a = np.asarray(value, dtype=float)
    if a.size != 3:
        raise GainFileError(f"{path}: p_d must be three numbers (3, 1x3 or 3x1), got shape {a.shape}")
    a = a.ravel()
    if not np.all(np.isfinite(a)):
        raise GainFileError(f"{path}: p_d has a value that is not finite")
    return a


def _pick(found, path, where) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K_c, K_e, p_d from a name -> value mapping, names matched loosely (case, underscore)."""
    norm = {str(k).lower().replace("vfcert.", ""): v for k, v in found.items()}
    out = {}
    for key, aliases in _NAMES.items():
        hits = [norm[a] for a in aliases if a in norm]
        if not hits:
            raise GainFileError(f"{path}: no {key} in {where} (a bare file holds K_c, K_e and p_d; found "
                                f"{', '.join(sorted(map(str, found))) or 'nothing'})")
        if len(hits) > 1:
            raise GainFileError(f"{path}: {key} is given twice ({' and '.join(a for a in aliases if a in norm)})")
        out[key] = hits[0]
    try:
        return (_gain(out["K_c"], "K_c", path), _gain(out["K_e"], "K_e", path), _position(out["p_d"], path))
    except GainFileError:
        raise
    except (TypeError, ValueError) as exc:
        raise GainFileError(f"{path}: K_c, K_e and p_d must be numbers ({exc})") from None


def _ros_parameters(tree, path):
    """The ``ros__parameters`` mapping of a ROS 2 file (one node), with a nested ``vfcert:`` flattened."""
    if not isinstance(tree, dict):
        raise GainFileError(f"{path}: not a ROS 2 parameter file (a mapping of node names is expected)")
    nodes = [v["ros__parameters"] for v in tree.values() if isinstance(v, dict) and "ros__parameters" in v]
    if len(nodes) != 1 or not isinstance(nodes[0], dict):
        raise GainFileError(f"{path}: a ROS 2 parameter file with one node's ros__parameters is expected, found "
                            f"{len(nodes)}")
    params = dict(nodes[0])
    inner = params.pop("vfcert", None)
    if isinstance(inner, dict):
        params.update(inner)
    return params


def read_bare_gains(path: str | os.PathLike) -> BareGains:
    """Read K_c, K_e and p_d from a bare file (.mat, .npz, .json, .yaml/.yml, .csv).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    BareGains
        ``(K_c, K_e, p_d)``, each a float array (6x6, 6x6, 3).

    Raises
    ------
    GainFileError
        One line: what is missing or ill-shaped, or that the file is a vfcert gain set (read
        it with the strict reader).
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    data = read_bounded(path, "gain file", error=GainFileError)
    if is_vfcert_gain_set(data, ext):
        raise GainFileError(f"{path}: a vfcert gain set, not a bare file: it is read and re-verified as such")
    return _parse(data, path, ext)


def _parse(data: bytes, path: str, ext: str) -> BareGains:
    """K_c, K_e and p_d from the bytes of a bare file (no vfcert certificate in it)."""
    if ext == ".npz":
        import zipfile
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                found = {k: z[k] for k in z.files}
        except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
            raise GainFileError(f"{path}: not a readable .npz file ({type(exc).__name__})") from None
        return BareGains(*_pick(found, path, "the archive"), f"{path} (npz)")
    if ext == ".mat":
        from scipy.io import loadmat
        if is_hdf5_mat(data):
            raise GainFileError(HDF5_MAT.format(path=path))
        try:
            m = loadmat(io.BytesIO(data))  # type: ignore[arg-type]
        except Exception as exc:  # scipy raises many types on a file that is not MAT
            raise GainFileError(f"{path}: not a readable .mat file (MATLAB v5/v7; {type(exc).__name__})") from None
        return BareGains(*_pick({k: v for k, v in m.items() if not k.startswith("__")}, path, "the MAT file"),
                         source=f"{path} (mat)")
    text = data.decode("utf-8", errors="strict") if data else ""
    if ext == ".json":
        try:
            obj = strict_json_loads(text)
        except ValueError as exc:
            raise GainFileError(f"{path}: not valid JSON ({exc})") from None
        if not isinstance(obj, dict):
            raise GainFileError(f"{path}: a JSON object with K_c, K_e and p_d is expected")
        return BareGains(*_pick(obj, path, "the JSON object"), f"{path} (json)")
    if ext in (".yaml", ".yml"):
        import yaml
        try:
            tree = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise GainFileError(f"{path}: not valid YAML ({getattr(exc, 'problem', None) or exc})") from None
        return BareGains(*_pick(_ros_parameters(tree, path), path, "ros__parameters"), f"{path} (ROS 2)")
    if ext == ".csv":
        rows = [r for r in csv.reader(io.StringIO(text)) if r and r[0].strip() and not r[0].lstrip().startswith("#")]
        values: dict[str, list] = {}
        for r in rows:  # name, then values: one row a matrix or one row a matrix row
            vals = [c for c in r[1:] if c.strip()]
            try:
                values.setdefault(r[0].strip(), []).extend(float(v) for v in vals)
            except ValueError:
                raise GainFileError(f"{path}: row {r[0].strip()!r} must be a name followed by numbers") from None
        return BareGains(*_pick(values, path, "the CSV rows"), f"{path} (csv)")
    raise GainFileError(f"{path}: unknown file type {ext or '(none)'!r}; bare gains are read from .mat, .npz, "
                        ".json, .yaml/.yml or .csv")


def gains_from_file(path: str | os.PathLike):
    """``(K_c, K_e, p_d, R_d, certificate, content)`` from a vfcert gain set or a bare file.

    A vfcert gain set is read strictly and re-verified (``certificate`` and ``content`` are
    its own); a bare file gives the three arrays with ``R_d = I`` and ``certificate``,
    ``content`` None (the caller certifies them).

    Parameters
    ----------
    path : str or path-like
    """
    from vfcert.certify.files.gainset import load_gainset
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    data = read_bounded(path, "gain file", error=GainFileError)
    if is_vfcert_gain_set(data, ext):
        content, cert = load_gainset(path)
        return cert.K_c, cert.K_e, cert.p_d, cert.R_d, cert, content
    bare = _parse(data, path, ext)  # the bytes already read and found bare
    return bare.K_c, bare.K_e, bare.p_d, np.eye(3), None, None
