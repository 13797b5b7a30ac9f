"""Bring your own gains: K_c, K_e and p_d from a file another tool wrote, to be certified here.

A *bare* file holds only the gains and the reference, as MATLAB/Octave, NumPy, a ROS 2
parameter file, JSON or a CSV would write them; it carries no certificate. vfcert reads the
three arrays, certifies them from scratch, and can write a verified gain-set file from them
(``vfcert certify FILE --out g.json``). A file that does carry vfcert's certificate (a
``certificate_json``, ``sha256`` or ``schema`` entry, in any spelling or compression) is never read as bare: it goes to the strict
reader of :mod:`vfcert.certify.files.formats`, so an edited gain-set file is refused, not
re-certified.

Accepted shapes: a gain is 6x6, 36 numbers (row-major), six (the diagonal) or one (k I6);
p_d is three numbers (3, 1x3 or 3x1). Names: ``K_c``/``Kc``, ``K_e``/``Ke``, ``p_d``/``pd``
(any case), in a ROS 2 file under ``ros__parameters`` with or without a ``vfcert.`` prefix; a
quantity given twice in any of these spellings, or in two places, is refused.  Every file is read
by the discipline of :mod:`vfcert.readers` (bounded, exact types, no ambiguity).
"""

from __future__ import annotations

import io
import os
from typing import NamedTuple

import numpy as np
from vfcert.certify.files.formats import HDF5_MAT, is_hdf5_mat

from vfcert.errors import GainFileError
from vfcert.io import read_bounded, strict_json_loads
from vfcert.readers import (
    csv_rows,
    decode_text,
    load_yaml,
    mat_variables,
    npy_array,
    number_cell,
    real_array,
    zip_members,
)

__all__ = ["BareGains", "is_vfcert_gain_set", "read_bare_gains"]

_NAMES = {"K_c": ("k_c", "kc"), "K_e": ("k_e", "ke"), "p_d": ("p_d", "pd")}
_CERTIFICATE_NAMES = ("certificate_json", "sha256", "certificate")
BINARY = (".mat", ".npz")
TEXT_BYTES = 1 << 20  # a bare text file holds about a hundred numbers: parsing more than 1 MiB is refused unread
TEXT_ELEMENTS = 10_000  # values in a bare YAML file (a ROS 2 node's parameters): more is refused before building
EXPANDED_BYTES = 16 << 20  # all members or variables of a bare .npz or .mat, expanded


class BareGains(NamedTuple):
    """``(K_c, K_e, p_d)`` read from a bare file, with ``source`` saying which file and format."""

    K_c: np.ndarray
    K_e: np.ndarray
    p_d: np.ndarray
    source: str = ""


def _canonical(name):
    """The quantity a name stands for (``K_c``, ``K_e``, ``p_d``), a certificate's name, or None."""
    n = str(name).strip().lower().removeprefix("vfcert.").removesuffix(".npy")
    if n in _CERTIFICATE_NAMES:
        return "certificate"
    for key, aliases in _NAMES.items():
        if n in aliases:
            return key
    return None


def _keys(tree, depth=0):
    """Every mapping key of a parsed JSON/YAML tree (its size already bounded by the reader)."""
    stack = [tree]
    while stack:
        v = stack.pop()
        if isinstance(v, dict):
            yield from v
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)


def _names(names, path, where):
    """``{quantity: name}`` of K_c, K_e and p_d among ``names``; a quantity named twice, in any spelling, refused."""
    out: dict[str, list] = {}
    for name in names:
        key = _canonical(name)
        if key is not None and key != "certificate":
            out.setdefault(key, []).append(str(name))
    for key, given in out.items():
        if len(given) > 1:
            raise GainFileError(f"{path}: {key} is given twice ({' and '.join(given)}); give each gain once")
    missing = [k for k in _NAMES if k not in out]
    if missing:
        raise GainFileError(f"{path}: no {missing[0]} in {where} (a bare file holds K_c, K_e and p_d; found "
                            f"{', '.join(sorted(map(str, names)))[:200] or 'nothing'})")
    return {k: v[0] for k, v in out.items()}


def _gain(value, name, path):
    a = real_array(value, name, path, error=GainFileError)
    if a.size == 36:
        a = a.reshape(6, 6)  # row-major, as ROS 2 and numpy write it (a 6x6 .mat variable is already 6x6)
    elif a.size == 6:
        a = np.diag(a.ravel())
    elif a.size == 1:
        a = float(a.ravel()[0]) * np.eye(6)
    else:
        raise GainFileError(f"{path}: {name} must be 6x6, 36 numbers (row-major), six (the diagonal) or one "
                            f"(k I6), got shape {a.shape}")
    return a


def _position(value, path):
    a = real_array(value, "p_d", path, error=GainFileError)
    if a.size != 3:
        raise GainFileError(f"{path}: p_d must be three numbers (3, 1x3 or 3x1), got shape {a.shape}")
    return a.ravel()


def _pick(found, path, where) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K_c, K_e, p_d from a name -> value mapping, names matched loosely (case, ``vfcert.``), each once."""
    names = _names(found, path, where)
    return (_gain(found[names["K_c"]], "K_c", path), _gain(found[names["K_e"]], "K_e", path),
            _position(found[names["p_d"]], path))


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
        for k, v in inner.items():
            name = f"vfcert.{k}"
            if name in params:
                raise GainFileError(f"{path}: {name} is given twice (as vfcert.{k} and nested under vfcert:)")
            params[name] = v
    return params


def _text(data, path):
    if len(data) > TEXT_BYTES:
        raise GainFileError(f"{path}: {len(data)} bytes; a bare gain file holds about a hundred numbers (at most "
                            f"{TEXT_BYTES} bytes read)")
    return decode_text(data, path, "a gain file", error=GainFileError)


def _parse_tree(data: bytes, path: str, ext: str):
    """``(found, where, fmt)`` of a bare file, or None when it carries vfcert's certificate (a gain set)."""
    if ext == ".npz":
        members = zip_members(data, path, error=GainFileError, member_bytes=EXPANDED_BYTES,
                              total_bytes=EXPANDED_BYTES)
        by_key: dict[str, str] = {}
        for name in members:
            key = name.removesuffix(".npy")
            if key in by_key:
                raise GainFileError(f"{path}: {key} is given twice in the archive ({by_key[key]} and {name})")
            by_key[key] = name
        if any(_canonical(k) == "certificate" for k in by_key):
            return None
        names = _names(by_key, path, "the archive")
        found = {by_key[n]: npy_array(members[by_key[n]], n, path, error=GainFileError)
                 for n in names.values()}
        for name in members:  # every member accounted for: each a well-formed array of its declared size
            if name not in found:
                npy_array(members[name], name, path, error=GainFileError, limit=EXPANDED_BYTES)
        return {k: found[by_key[k]] for k in names.values()}, "the archive", "npz"
    if ext == ".mat":
        return _parse_mat(data, path)
    if ext not in (".json", ".yaml", ".yml", ".csv"):
        raise GainFileError(f"{path}: unknown file type {ext or '(none)'!r}; bare gains are read from .mat, .npz, "
                            ".json, .yaml/.yml or .csv")
    text = _text(data, path)
    if ext == ".json":
        try:
            obj = strict_json_loads(text)
        except ValueError as exc:
            raise GainFileError(f"{path}: not valid JSON ({exc})") from None
        if isinstance(obj, dict) and ("schema" in obj or any(_canonical(k) == "certificate" for k in _keys(obj))):
            return None
        if not isinstance(obj, dict):
            raise GainFileError(f"{path}: a JSON object with K_c, K_e and p_d is expected")
        return obj, "the JSON object", "json"
    if ext in (".yaml", ".yml"):
        tree = load_yaml(text, path, error=GainFileError, elements=TEXT_ELEMENTS)
        if any(_canonical(k) == "certificate" for k in _keys(tree)):
            return None
        return _ros_parameters(tree, path), "ros__parameters", "ROS 2"
    rows = [r for r in csv_rows(text, path, error=GainFileError)
            if r and r[0].strip() and not r[0].lstrip().startswith("#")]
    if any(_canonical(r[0]) == "certificate" for r in rows):
        return None
    values: dict[str, list] = {}
    for r in rows:  # name, then values: one row a matrix or one row a matrix row
        name = r[0].strip()
        values.setdefault(name, []).extend(
            number_cell(c, f"row {name[:20]!r}", path, error=GainFileError) for c in r[1:] if c.strip())
    return values, "the CSV rows", "csv"


def _parse_mat(data, path):
    from scipy.io import loadmat, whosmat
    from scipy.io.matlab import matfile_version
    if is_hdf5_mat(data):
        raise GainFileError(HDF5_MAT.format(path=path))
    try:
        major = matfile_version(io.BytesIO(data))[0]
    except Exception as exc:  # noqa: BLE001 (scipy raises many types on a file that is not MAT)
        raise GainFileError(f"{path}: not a readable .mat file (MATLAB v5/v7 or v4; {type(exc).__name__})") from None
    if major == 1:
        variables = mat_variables(data, path, error=GainFileError, expanded_bytes=EXPANDED_BYTES)
    else:  # v4: no compression, each header read in place
        try:
            variables = [{"name": n, "class": c, "numeric": c not in ("char", "sparse"), "complex": False, "logical": False,
                          "dims": s} for n, s, c in whosmat(io.BytesIO(data))]
        except Exception as exc:  # noqa: BLE001
            raise GainFileError(f"{path}: not a readable .mat file (v4; {type(exc).__name__})") from None
    seen: set[str] = set()
    for v in variables:
        if v["name"] in seen:
            raise GainFileError(f"{path}: variable {v['name']} is in the MAT file twice")
        seen.add(v["name"])
    if any(_canonical(v["name"]) == "certificate" for v in variables):
        return None
    names = _names([v["name"] for v in variables], path, "the MAT file")
    header = {v["name"]: v for v in variables}
    for key, name in names.items():
        v = header[name]
        what = ("complex numbers" if v["complex"] else "booleans (logical)" if v["logical"] else
                None if v["numeric"] else v["class"])
        if what is not None:
            raise GainFileError(f"{path}: {key} ({name}) holds {what}, not real numbers")
        if int(np.prod(v["dims"], dtype=float)) > 36:
            raise GainFileError(f"{path}: {key} ({name}) holds {int(np.prod(v['dims'], dtype=float))} elements; a "
                                "gain holds at most 36")
    try:
        m = loadmat(io.BytesIO(data), variable_names=list(names.values()))  # type: ignore[arg-type]
    except Exception as exc:  # noqa: BLE001
        raise GainFileError(f"{path}: not a readable .mat file (MATLAB v5/v7; {type(exc).__name__})") from None
    return {n: m[n] for n in names.values()}, "the MAT file", "mat"


def is_vfcert_gain_set(data: bytes, ext: str, path: str = "gain file") -> bool:
    """Does this file carry vfcert's certificate in any form (then only the strict reader may read it)?

    The file is parsed, bounded, as a bare file would be: a ``certificate_json`` or ``sha256``
    entry in any spelling the reader accepts, a compressed .mat variable or an escaped YAML key
    included, makes it a gain set.

    Raises
    ------
    GainFileError
        When the file is not readable as either.
    """
    return _parse_tree(data, path, ext) is None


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
        One line: what is missing, ill-shaped, ambiguous or not a number, or that the file is a
        vfcert gain set (read it with the strict reader).
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    data = read_bounded(path, "gain file", error=GainFileError)
    bare = _parse(data, path, ext)
    if bare is None:
        raise GainFileError(f"{path}: a vfcert gain set, not a bare file: it is read and re-verified as such")
    return bare


def _parse(data: bytes, path: str, ext: str) -> BareGains | None:
    """K_c, K_e and p_d from the bytes of a bare file, or None when it carries vfcert's certificate."""
    tree = _parse_tree(data, path, ext)
    if tree is None:
        return None
    found, where, fmt = tree
    return BareGains(*_pick(found, path, where), f"{path} ({fmt})")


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
    bare = _parse(data, path, ext)
    if bare is None:  # it carries vfcert's certificate: a gain set, read strictly and re-verified
        content, cert = load_gainset(path)
        return cert.K_c, cert.K_e, cert.p_d, cert.R_d, cert, content
    return bare.K_c, bare.K_e, bare.p_d, np.eye(3), None, None
