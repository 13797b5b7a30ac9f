"""The gain-set file formats, one table: extension -> description, writer, reader.

Every format embeds the certificate's JSON (the content of
:func:`vfcert.certify.files.gainset.gainset_content`) beside the values a reader uses
(the matrices, the gammas, the storage weights, for a robot controller or a
spreadsheet).  A reader returns the embedded content only after checking that every
value the file carries is exactly what the writer derives from that content:

* text formats (``.yaml``, ``.csv``) are written again from the content and must be
  the same, line by line (an edited parameter, a duplicate key, a second node block,
  a tag or a comment is a difference, reported with its line);
* binary formats (``.npz``, ``.mat``) must hold exactly the writer's arrays, no
  more, no fewer, each equal to the writer's, and no duplicate members;
* ``.json`` is the content itself, read strictly (no duplicate keys, no NaN).

The content is then re-verified from the gains by the caller, so together every
number a reader could use is re-derived.  Writers and readers are pure functions of
bytes; :mod:`vfcert.certify.files.gainset` does the file system.
"""

from dataclasses import dataclass
import csv
import io
import json
from typing import Callable

import numpy as np

from vfcert.errors import GainFileError, MissingDependencyError
from vfcert.io import strict_json_loads
from vfcert.readers import check_json_shape, load_yaml, mat_variables, npy_array, zip_members

__all__ = ["GainFormat", "GAIN_FORMATS", "EXTENSIONS", "format_help", "is_hdf5_mat", "HDF5_MAT"]


def _gammas(content):
    """``{kind: gamma}`` of the bounds a file holds, in the registry's order (JSON sorts keys)."""
    from vfcert.certify.kinds import KINDS
    bounds = content["bounds"]
    order = [n for n in KINDS if n in bounds] + sorted(n for n in bounds if n not in KINDS)
    return {n: bounds[n].get("gamma") for n in order}


def _alpha(content):
    tight = content["bounds"].get("tight") or {}
    return (tight.get("data") or {}).get("alpha") or [1.0] * 4


def _certificate_json(content):
    return json.dumps(content, sort_keys=True, allow_nan=False)


GAIN_SET_VALUES = 50_000
"""Most JSON values read from a gain set (one vfcert writes holds a few hundred; a region's vertices and a
design record a few thousand): more is refused before the parser builds anything."""


def _embedded(text, path):
    check_json_shape(text, path, error=GainFileError, elements=GAIN_SET_VALUES)
    try:
        content = strict_json_loads(text)
    except (ValueError, TypeError, RecursionError) as exc:
        raise GainFileError(f"{path}: the embedded certificate is not valid JSON ({exc})") from None
    if not isinstance(content, dict):
        raise GainFileError(f"{path}: the embedded certificate is not a JSON object")
    return content


def _same_text(path, found, content, write):
    """The file must be what the writer makes of its own embedded content, line by line."""
    try:
        expected = write(content)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        raise GainFileError(f"{path}: the embedded certificate is malformed ({type(exc).__name__}: {exc})") from None
    if found == expected:
        return content
    a, b = found.splitlines(), expected.splitlines()
    if a == b:  # the same lines with other line endings (CRLF from a Windows editor or git): the same file
        return content
    for i, (x, y) in enumerate(zip(a, b), start=1):
        if x != y:
            shown = x if len(x) <= 80 else x[:77] + "..."
            raise GainFileError(f"{path}: line {i} ({shown.strip()!r}) is not what the embedded certificate "
                                "gives: the file was edited; re-export it with vfcert export or design")
    extra = "more" if len(a) > len(b) else "fewer"
    raise GainFileError(f"{path}: {extra} lines than the embedded certificate gives: the file was edited; "
                        "re-export it")


# --- JSON ------------------------------------------------------------------------

def _write_json(content):
    return json.dumps(content, indent=2, sort_keys=True, allow_nan=False) + "\n"


def _read_json(data, path):
    check_json_shape(data, path, error=GainFileError, elements=GAIN_SET_VALUES)
    try:
        content = strict_json_loads(data)
    except UnicodeDecodeError:
        raise GainFileError(f"{path}: not a text file (a JSON gain set is UTF-8 text)") from None
    except (ValueError, TypeError, RecursionError) as exc:
        raise GainFileError(f"{path}: unreadable gain set, not valid JSON ({exc})") from None
    if not isinstance(content, dict):
        raise GainFileError(f"{path}: not a vfcert gain set (a JSON object is expected)")
    return content


# --- CSV ---------------------------------------------------------------------------

def _write_csv(content):
    """A rectangular CSV: every row has the same eight fields; the last row embeds the JSON."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")

    def row(name, i, values):
        cells = [name, i] + list(values)
        w.writerow(cells + [""] * (8 - len(cells)))
    row("quantity", "row", ["c1", "c2", "c3", "c4", "c5", "c6"])
    for name in ("K_c", "K_e"):
        for i, r in enumerate(content[name]):
            row(name, i + 1, [repr(float(x)) for x in r])
    row("p_d", 1, [repr(float(x)) for x in content["p_d"]])
    for kind, gamma in _gammas(content).items():
        row(f"gamma_{kind}", 1, ["" if gamma is None else repr(float(gamma))])
    row("alpha", 1, [repr(float(x)) for x in _alpha(content)])
    row("sha256", 1, [content["sha256"]])
    row("certificate_json", 1, [_certificate_json(content)])
    return buf.getvalue()


def _read_csv(data, path):
    text = _text(data, path, "CSV")
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as exc:
        raise GainFileError(f"{path}: not a valid CSV file ({exc})") from None
    cells = [r[2] for r in rows if len(r) >= 3 and r[0] == "certificate_json"]
    if len(cells) != 1:
        raise GainFileError(f"{path}: a vfcert CSV gain set has one certificate_json row, found {len(cells)}")
    return _same_text(path, text, _embedded(cells[0], path), _write_csv)


# --- YAML (ROS 2 parameters) --------------------------------------------------------

def _yaml_float(x):
    """A float YAML 1.1 (PyYAML) reads back as the same float: always with a '.'."""
    s = repr(float(x))
    if "e" in s and "." not in s.split("e")[0]:
        m, e = s.split("e")
        s = f"{m}.0e{e}"
    elif "." not in s and "e" not in s:
        s += ".0"
    return s


def _write_yaml(content):
    """A ROS 2 parameter file for every node (``/**``), matrices row-major."""
    def arr(values):
        return "[" + ", ".join(_yaml_float(v) for v in values) + "]"
    lines = ["# vfcert certified gain set: K_c and K_e are 6x6, row-major; re-verify with",
             "# `vfcert check` on this file (it embeds the certificate's JSON).",
             "/**:", "  ros__parameters:", "    vfcert:"]
    for name in ("K_c", "K_e"):
        lines.append(f"      {name}: {arr(np.ravel(content[name]))}")
    lines.append(f"      p_d: {arr(content['p_d'])}")
    lines.append(f"      R_d: {arr(np.ravel(content['R_d']))}")
    for kind, gamma in _gammas(content).items():
        if gamma is not None:
            lines.append(f"      gamma_{kind}: {_yaml_float(gamma)}")
    lines.append(f"      alpha: {arr(_alpha(content))}")
    lines.append(f"      structure: {json.dumps(content['structure'])}")
    lines.append(f"      sha256: {json.dumps(content['sha256'])}")
    lines.append(f"      certificate_json: {json.dumps(_certificate_json(content))}")
    return "\n".join(lines) + "\n"


def _read_yaml(data, path):
    try:
        import yaml  # noqa: F401
    except ImportError:
        raise MissingDependencyError("pyyaml", f"reading {path}") from None
    text = _text(data, path, "YAML")
    # bounded, by the YAML 1.2 core schema, no anchors, aliases, tags or duplicate keys (vfcert.readers)
    tree = load_yaml(text, path, error=GainFileError, elements=GAIN_ELEMENTS)
    try:
        cert = tree["/**"]["ros__parameters"]["vfcert"]["certificate_json"]
    except (KeyError, TypeError):
        raise GainFileError(f"{path}: not a vfcert ROS 2 parameter file (no /**: ros__parameters: vfcert: "
                            "certificate_json)") from None
    if not isinstance(cert, str):
        raise GainFileError(f"{path}: certificate_json must be a string")
    return _same_text(path, text, _embedded(cert, path), _write_yaml)


def _text(data, path, what):
    if len(data) > TEXT_BYTES:
        raise GainFileError(f"{path}: {len(data)} bytes; a {what} gain set vfcert writes is a few kB (at most "
                            f"{TEXT_BYTES} read)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise GainFileError(f"{path}: not a text file (a {what} gain set is UTF-8 text)") from None


# --- binary formats: NPZ and MAT -------------------------------------------------------

def _arrays(content):
    """The arrays a binary file carries beside the embedded JSON, as the writer makes them."""
    gammas = _gammas(content)
    return {"K_c": np.array(content["K_c"], dtype=float), "K_e": np.array(content["K_e"], dtype=float),
            "p_d": np.array(content["p_d"], dtype=float), "R_d": np.array(content["R_d"], dtype=float),
            "alpha": np.array(_alpha(content), dtype=float)}, gammas


def _check_arrays(path, found, content, expected):
    """Exactly the writer's arrays: no extra, none missing, each equal (NaN where the writer puts NaN)."""
    extra, missing = sorted(set(found) - set(expected)), sorted(set(expected) - set(found))
    if extra:
        raise GainFileError(f"{path}: holds entries vfcert does not write ({', '.join(extra)}): the file "
                            "was edited; re-export it")
    if missing:
        raise GainFileError(f"{path}: lacks {', '.join(missing)}")
    for key, want in expected.items():
        got = found[key]
        if isinstance(want, str):
            ok = str(np.ravel(got)[0]) == want if np.size(got) == 1 else False
        else:
            try:
                g, w = np.asarray(got), np.asarray(want)
                ok = g.dtype.kind == w.dtype.kind and g.shape == w.shape and np.array_equal(
                    g, w, equal_nan=g.dtype.kind == "f")
            except (TypeError, ValueError):
                ok = False
        if not ok:
            raise GainFileError(f"{path}: {key} is not what the embedded certificate gives: the file was "
                                "edited; re-export it")
    return content


_NPZ_MEMBERS = ("K_c", "K_e", "p_d", "R_d", "alpha", "gamma_kinds", "gamma", "certificate_json")


def _write_npz(content):
    arrays, gammas = _arrays(content)
    buf = io.BytesIO()
    np.savez(buf, **arrays, gamma_kinds=np.array(list(gammas)),
             gamma=np.array([np.nan if g is None else g for g in gammas.values()]),
             certificate_json=np.array(_certificate_json(content)))
    return buf.getvalue()


_MEMBER_BYTES = 1 << 20  # a member of a vfcert archive is a few kB: anything larger is refused before it expands
GAIN_ELEMENTS = 10_000  # values in a YAML gain set (about 150 in one vfcert writes, a region's vertices more)
TEXT_BYTES = 1 << 20  # likewise a YAML or CSV gain set (a few kB): parsing a larger one would take seconds


def _read_npz(data, path):
    # exactly one archive as numpy writes it, every byte accounted for, nothing expanded past the cap
    members = zip_members(data, path, error=GainFileError, member_bytes=_MEMBER_BYTES, total_bytes=8 * _MEMBER_BYTES,
                          members=64)
    want = {k + ".npy" for k in _NPZ_MEMBERS}
    if set(members) != want:
        odd = sorted(set(members) ^ want)
        raise GainFileError(f"{path}: the archive's members are not the writer's ({', '.join(odd)}): the file "
                            "was edited; re-export it")
    found = {name[:-4]: npy_array(member, name, path, error=GainFileError, limit=_MEMBER_BYTES)
             for name, member in members.items()}
    if "certificate_json" not in found:
        raise GainFileError(f"{path}: not a vfcert gain set (no certificate_json array)")
    content = _embedded(str(found["certificate_json"]), path)
    try:
        arrays, gammas = _arrays(content)
    except (KeyError, TypeError, ValueError) as exc:
        raise GainFileError(f"{path}: the embedded certificate is malformed ({exc})") from None
    expected = {**arrays, "gamma_kinds": np.array(list(gammas)),
                "gamma": np.array([np.nan if g is None else g for g in gammas.values()], dtype=float),
                "certificate_json": _certificate_json(content)}
    return _check_arrays(path, found, content, expected)


_MAT_META = ("__header__", "__version__", "__globals__")


def _write_mat(content):
    from scipy.io import savemat
    arrays, gammas = _arrays(content)
    fields = {**arrays, "sha256": content["sha256"], "certificate_json": _certificate_json(content)}
    fields.update({f"gamma_{k}": g for k, g in gammas.items() if g is not None})
    buf = io.BytesIO()
    savemat(buf, fields, do_compression=True)
    return buf.getvalue()


HDF5_MAT = ("{path}: a MATLAB v7.3 (HDF5) file, which vfcert does not read: save it as v7 (MATLAB: save(file, ..., "
            "'-v7'); Octave: save -v7 file ...)")


def is_hdf5_mat(data: bytes) -> bool:
    """Is this a MATLAB v7.3 file (an HDF5 file behind a 512-byte MAT header), or Octave's ``save -hdf5``?"""
    signature = b"\x89HDF\r\n\x1a\n"
    return data[:8] == signature or data[512:520] == signature or data[:19] == b"MATLAB 7.3 MAT-file"


def _read_mat(data, path):
    from scipy.io import loadmat
    if is_hdf5_mat(data):
        raise GainFileError(HDF5_MAT.format(path=path))
    # the records walked from their headers, each compressed one expanded in bounded steps (vfcert.readers)
    variables = mat_variables(data, path, error=GainFileError, expanded_bytes=8 * _MEMBER_BYTES, variables=64)
    names = [v["name"] for v in variables]
    if len(names) != len(set(names)):
        raise GainFileError(f"{path}: duplicate variables in the MAT file: the file was edited")
    try:
        for v in variables:  # a number array is bounded here, text by the expansion budget above
            if v["class"] != "text" and int(np.prod(v["dims"], dtype=float)) > _MEMBER_BYTES // 8:
                raise GainFileError(f"{path}: variable {v['name']} holds {int(np.prod(v['dims'], dtype=float))} "
                                    "elements; a vfcert MAT file holds a few")
        m = loadmat(io.BytesIO(data))
    except GainFileError:
        raise
    except Exception as exc:  # scipy raises a zoo of types on a corrupted MAT file
        raise GainFileError(f"{path}: not a readable .mat file ({type(exc).__name__}: "
                            f"{' '.join(str(exc).split())[:120]})") from None
    found = {k: v for k, v in m.items() if k not in _MAT_META}
    if "certificate_json" not in found:
        raise GainFileError(f"{path}: not a vfcert gain set (no certificate_json variable)")
    content = _embedded(str(np.ravel(found["certificate_json"])[0]), path)
    try:
        arrays, gammas = _arrays(content)
    except (KeyError, TypeError, ValueError) as exc:
        raise GainFileError(f"{path}: the embedded certificate is malformed ({exc})") from None
    expected = {**arrays, "sha256": str(content.get("sha256")), "certificate_json": _certificate_json(content)}
    expected.update({f"gamma_{k}": np.array(float(g)) for k, g in gammas.items() if g is not None})
    # as loadmat gives back what the writer saves: 2-D, a scalar 1 x 1, a vector a row
    expected = {k: (v if isinstance(v, str) else np.atleast_2d(np.asarray(v))) for k, v in expected.items()}
    return _check_arrays(path, found, content, expected)


@dataclass(frozen=True)
class GainFormat:
    """One gain-set file format.

    Attributes
    ----------
    description : str
        How help texts name it.
    write : callable
        ``write(content) -> str | bytes``, pure.
    read : callable
        ``read(data, path) -> content``: the embedded content, after every value the file
        carries was checked against it.
    binary : bool
    """

    description: str
    write: Callable
    read: Callable
    binary: bool = False


GAIN_FORMATS = {
    ".json": GainFormat("the certificate itself (JSON)", _write_json, _read_json),
    ".yaml": GainFormat("ROS 2 parameters (YAML)", _write_yaml, _read_yaml),
    ".yml": GainFormat("ROS 2 parameters (YAML)", _write_yaml, _read_yaml),
    ".mat": GainFormat("MATLAB (scipy.io.savemat)", _write_mat, _read_mat, binary=True),
    ".npz": GainFormat("NumPy arrays", _write_npz, _read_npz, binary=True),
    ".csv": GainFormat("a rectangular table for spreadsheets", _write_csv, _read_csv),
}
"""The format table: file ending -> :class:`GainFormat` (description, writer, reader)."""
EXTENSIONS = tuple(GAIN_FORMATS)


def format_help():
    """``.json (the certificate itself), .yaml (ROS 2 ...), ...`` for help texts, from the table."""
    seen, parts = set(), []
    for ext, f in GAIN_FORMATS.items():
        if f.description in seen:
            continue
        seen.add(f.description)
        parts.append(f"{ext} ({f.description})")
    return ", ".join(parts)
