"""One reader discipline for every file vfcert reads: bounded before parsing, exact types, no ambiguity.

Every reader of a user's file (gain sets, bare gain files, datasets, ``--init``, ``--region-file``,
``roa --load``, ``report --load``, ...) goes through these helpers, so that one rule holds everywhere:

* **bounded before parsing**: the nesting depth and the number of elements of JSON and YAML are counted
  on the text before a parser builds anything (:func:`check_json_shape`, :func:`load_yaml`); a container
  (.npz, .mat) is walked from its headers, and no member is expanded past a cap
  (:func:`zip_members`, :func:`mat_variables`); a CSV field is bounded by the file, not by the csv
  module's 131,072 characters (:func:`csv_rows`);
* **exact types**: a number is a finite real written as a number (:func:`real_array`); a bool, a string,
  a date, binary data, a complex number, or a YAML 1.1 form that YAML 1.2 reads otherwise (``yes``,
  ``030``, ``2_4``, ``1:20``) is refused by name;
* **no ambiguity**: a YAML anchor, alias or tag, a duplicate key, a container member or variable twice
  (``K_c`` and ``K_c.npy``), bytes outside the members, or a flag that the local header and the central
  directory of a zip disagree on, is refused.

Every refusal is the caller's error class with one line naming the file and what is wrong.
"""

from __future__ import annotations

import csv
import io
import re
import struct
import zlib

import numpy as np

__all__ = ["MAX_DEPTH", "MAX_ELEMENTS", "check_json_shape", "csv_rows", "decode_text", "load_yaml", "mat_variables",
           "npy_array", "number_cell", "number_rows", "real_array", "zip_members"]

MAX_DEPTH = 64
"""Deepest nesting read in any JSON or YAML file (vfcert's own records nest fewer than ten levels)."""
MAX_ELEMENTS = 2_000_000
"""Most values (numbers, strings, containers) read from one JSON or YAML file."""

_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)


def check_json_shape(data, source, error=ValueError, depth=MAX_DEPTH, elements=MAX_ELEMENTS):
    """Refuse JSON nested deeper than ``depth`` or holding more than ``elements`` values, before parsing.

    Strings are skipped (a bracket inside one does not count); the count runs on bytes in chunks, so the
    cost is linear in the file and its memory a few MB.

    Parameters
    ----------
    data : str or bytes
    source : str
        Named in the refusal.
    error : type
        The exception raised.
    """
    where = f"{source}: " if source else ""
    raw = data.encode("utf-8", errors="surrogatepass") if isinstance(data, str) else bytes(data)
    raw = _STRING.sub(b'""', raw)
    level, values = 0, 0
    for start in range(0, len(raw), 1 << 20):
        a = np.frombuffer(raw, dtype=np.uint8, count=min(1 << 20, len(raw) - start), offset=start)
        step = (np.isin(a, (0x5B, 0x7B)).astype(np.int32) - np.isin(a, (0x5D, 0x7D)).astype(np.int32))
        if step.any():
            levels = level + np.cumsum(step, dtype=np.int64)
            if int(levels.max()) > depth:
                raise error(f"{where}nested deeper than {depth} levels; no file vfcert reads nests so deep")
            level = int(levels[-1])
        values += int(np.count_nonzero(a == 0x2C)) + int(np.count_nonzero(step > 0))
        if values > elements:
            raise error(f"{where}more than {elements} values; no file vfcert reads holds so many")


def decode_text(data, source, what, error=ValueError):
    """UTF-8 text (a leading byte-order mark allowed); anything else, UTF-16 included, refused in one line."""
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise error(f"{source}: UTF-16 text; {what} is read as UTF-8: save it as UTF-8")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{source}: not UTF-8 text (byte {exc.start}); {what} is read as UTF-8") from None
    text = text.removeprefix("\ufeff")
    if "\x00" in text:
        raise error(f"{source}: holds a NUL character; {what} is text")
    return text


# --- YAML by the 1.2 core schema ---------------------------------------------------------------------------------

_CORE_INT = re.compile(r"^[-+]?[0-9]+$|^0o[0-7]+$|^0x[0-9a-fA-F]+$", re.ASCII)
_CORE_FLOAT = re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$|^[-+]?\.(inf|Inf|INF)$|"
                         r"^\.(nan|NaN|NAN)$", re.ASCII)
_CORE_BOOL = re.compile(r"^(true|True|TRUE|false|False|FALSE)$")
_CORE_NULL = re.compile(r"^(~|null|Null|NULL|)$")
# plain scalars YAML 1.1 (PyYAML, older ROS tools) reads as something else than YAML 1.2's core schema does
_YAML11 = [
    (re.compile(r"^(y|Y|yes|Yes|YES|n|N|no|No|NO|on|On|ON|off|Off|OFF)$"), "a YAML 1.1 boolean"),
    (re.compile(r"^[-+]?0[0-9_]+$", re.ASCII), "a YAML 1.1 octal (leading zero: 1.1 reads 030 as 24, 1.2 as 30)"),
    (re.compile(r"^[-+]?0b[01_]+$", re.ASCII), "a YAML 1.1 binary integer"),
    (re.compile(r"^[-+]?[0-9][0-9_]*(:[0-5]?[0-9])+(\.[0-9_]*)?$", re.ASCII), "a YAML 1.1 base-60 number"),
    (re.compile(r"^[-+]?([0-9][0-9_]*)?\.?[0-9_]*([eE][-+][0-9]+)?$", re.ASCII), "a YAML 1.1 number with '_'"),
    (re.compile(r"^[0-9]{4}-[0-9]{1,2}-[0-9]{1,2}([Tt ].*)?$", re.ASCII), "a YAML 1.1 date"),
    (re.compile(r"^=$"), "a YAML 1.1 value key"),
]
_DIGITS = 300


def _yaml_loader(error, source):
    import yaml
    c_parser = getattr(yaml, "CParser", None)  # libyaml: ten times faster than the pure-Python parser

    class CoreResolver(yaml.resolver.BaseResolver):
        def resolve(self, kind, value, implicit):
            if kind is yaml.ScalarNode and implicit[0]:
                if _CORE_NULL.match(value):
                    return "tag:yaml.org,2002:null"
                if _CORE_BOOL.match(value):
                    return "tag:yaml.org,2002:bool"
                if _CORE_INT.match(value):
                    return "tag:yaml.org,2002:int"
                if _CORE_FLOAT.match(value):
                    return "tag:yaml.org,2002:float"
                if "_" in value or ":" in value or value in ("=",) or value[:1].isdigit() or value.lower() in (
                        "y", "n", "yes", "no", "on", "off"):
                    for pattern, name in _YAML11:
                        if pattern.match(value) and not (name.endswith("'_'") and "_" not in value):
                            raise error(f"{source}: {value!r} is {name}, which YAML 1.2 (ROS 2) reads otherwise; "
                                        "write it unambiguously (quoted if a string, plain digits if a number)")
                return "tag:yaml.org,2002:str"
            return super().resolve(kind, value, implicit)

    class CoreConstructor(yaml.constructor.SafeConstructor):
        def construct_yaml_int(self, node):
            v = node.value
            digits = len(v.lstrip("+-"))
            if digits > _DIGITS:
                raise error(f"{source}: an integer of {digits} digits (line {node.start_mark.line + 1}) is beyond "
                            "any number vfcert reads")
            if _CORE_INT.match(v) and v.lstrip("+-").isdigit() and len(v.lstrip("+-")) > 1 and \
                    v.lstrip("+-").startswith("0"):
                raise error(f"{source}: {v!r} (line {node.start_mark.line + 1}) is a YAML 1.1 octal; write it "
                            "without the leading zero")
            return int(v, 0) if v.startswith(("0o", "0x")) else int(v)

        def construct_yaml_float(self, node):
            v = node.value.lower()
            if v.endswith("inf"):
                return float("-inf") if v.startswith("-") else float("inf")
            if v.endswith("nan"):
                return float("nan")
            return float(v)

        def construct_mapping(self, node, deep=False):
            seen = set()
            for key_node, _ in node.value:
                key = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
                if key is None:
                    raise error(f"{source}: a mapping key that is not a plain value (line "
                                f"{key_node.start_mark.line + 1})")
                if key == "<<":
                    raise error(f"{source}: a YAML merge key '<<' (line {key_node.start_mark.line + 1}) is not read")
                if key in seen:
                    raise error(f"{source}: key {key!r} is given twice (line {key_node.start_mark.line + 1})")
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    for tag, fn in (("tag:yaml.org,2002:int", CoreConstructor.construct_yaml_int),
                    ("tag:yaml.org,2002:float", CoreConstructor.construct_yaml_float)):
        CoreConstructor.add_constructor(tag, fn)
    streamed = (c_parser,) if c_parser is not None else (yaml.reader.Reader, yaml.scanner.Scanner,
                                                          yaml.parser.Parser, yaml.composer.Composer)

    class CoreLoader(*streamed, CoreConstructor, CoreResolver):  # type: ignore[misc]
        def __init__(self, stream):
            if c_parser is not None:
                c_parser.__init__(self, stream)
            else:
                yaml.reader.Reader.__init__(self, stream)
                yaml.scanner.Scanner.__init__(self)
                yaml.parser.Parser.__init__(self)
                yaml.composer.Composer.__init__(self)
            CoreConstructor.__init__(self)
            CoreResolver.__init__(self)

    return CoreLoader


def load_yaml(text, source, error=ValueError, depth=MAX_DEPTH, elements=MAX_ELEMENTS):
    """One YAML document read by the YAML 1.2 core schema, bounded and unambiguous.

    Refused before anything is built: an anchor or alias (a "billion laughs" expands from them), a tag
    (``!!binary``, ``!!python/...``), nesting deeper than ``depth``, more than ``elements`` values, more
    than one document.  Refused while building: a duplicate key, a merge key, and any plain scalar that
    YAML 1.1 reads otherwise than 1.2 (``yes``, ``030``, ``2_4``, ``1:20``, a date), named.

    Parameters
    ----------
    text : str
    source : str
        Named in the refusal.
    error : type
        The exception raised.

    Returns
    -------
    object
        ``dict``, ``list``, ``str``, ``int``, ``float``, ``bool`` or ``None``.
    """
    import yaml
    scanner = yaml.CLoader(text) if getattr(yaml, "CLoader", None) else yaml.Loader(text)
    level, values, documents = 0, 0, 0
    try:
        try:
            while True:
                token = scanner.get_token()
                if token is None:
                    break
                if isinstance(token, (yaml.AnchorToken, yaml.AliasToken)):
                    raise error(f"{source}: a YAML anchor or alias (line {token.start_mark.line + 1}); vfcert reads "
                                "YAML without them: write the values out")
                if isinstance(token, yaml.TagToken):
                    raise error(f"{source}: a YAML tag (line {token.start_mark.line + 1}) is not read; write plain "
                                "values")
                if isinstance(token, yaml.DocumentStartToken):
                    documents += 1
                    if documents > 1:
                        raise error(f"{source}: more than one YAML document; one is read")
                if isinstance(token, (yaml.BlockMappingStartToken, yaml.BlockSequenceStartToken,
                                      yaml.FlowMappingStartToken, yaml.FlowSequenceStartToken)):
                    level += 1
                    values += 1
                    if level > depth:
                        raise error(f"{source}: nested deeper than {depth} levels; no file vfcert reads nests so "
                                    "deep")
                elif isinstance(token, (yaml.BlockEndToken, yaml.FlowMappingEndToken, yaml.FlowSequenceEndToken)):
                    level -= 1
                elif isinstance(token, yaml.ScalarToken):
                    values += 1
                    if values > elements:
                        raise error(f"{source}: more than {elements} values; no file vfcert reads holds so many")
        finally:
            scanner.dispose()
        loader = _yaml_loader(error, source)(text)
        try:
            return loader.get_single_data()
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{source}: not valid YAML{where} ({problem})") from None
    except RecursionError:
        raise error(f"{source}: nested too deeply") from None


# --- numbers -----------------------------------------------------------------------------------------------------

def _kind(value):
    """What a non-number is, by name, or None for a real number."""
    import datetime
    if isinstance(value, (bool, np.bool_)):
        return "a boolean"
    if isinstance(value, (int, np.integer)):
        return None if len(str(abs(int(value)))) <= _DIGITS else f"an integer of more than {_DIGITS} digits"
    if isinstance(value, (float, np.floating)):
        return None
    if isinstance(value, (complex, np.complexfloating)):
        return "a complex number"
    if isinstance(value, str):
        return f"a string ({value[:20]!r})"
    if isinstance(value, (bytes, bytearray)):
        return "binary data"
    if isinstance(value, (datetime.date, datetime.datetime)):
        return "a date"
    if value is None:
        return "null"
    if isinstance(value, dict):
        return "a mapping"
    return f"a {type(value).__name__}"


_DTYPE_KINDS = {"b": "booleans", "c": "complex numbers", "U": "text", "S": "bytes", "O": "Python objects",
                "M": "dates", "m": "time spans", "V": "records (a structured array)"}


def real_array(value, name, source, error=ValueError, limit=MAX_ELEMENTS):
    """A float array of finite real numbers written as numbers, or a one-line refusal naming what it is.

    Lists nest to a rectangular array; a numpy array must be of a real numeric dtype (integers or
    floats; never booleans, complex, text, dates or objects).

    Parameters
    ----------
    value : list, number or numpy.ndarray
    name : str
        The quantity, as the message names it.
    source : str
    error : type
    limit : int
        Most elements read.
    """
    if isinstance(value, np.ndarray):
        if value.dtype.kind in _DTYPE_KINDS:
            raise error(f"{source}: {name} holds {_DTYPE_KINDS[value.dtype.kind]}, not real numbers")
        if value.size > limit:
            raise error(f"{source}: {name} holds {value.size} elements, more than {limit}")
        a = value.astype(float) if value.dtype.kind in "iuf" else None
    else:
        stack, count = [value], 0
        while stack:
            v = stack.pop()
            if isinstance(v, (list, tuple)):
                stack.extend(v)
                count += len(v)
                if count > limit:
                    raise error(f"{source}: {name} holds more than {limit} elements")
                continue
            kind = _kind(v)
            if kind is not None:
                raise error(f"{source}: {name} holds {kind}; a gain or a position is a number written as a number")
        try:
            with np.errstate(all="ignore"):
                a = np.array(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise error(f"{source}: {name} is not a rectangular array of numbers") from None
    if not np.all(np.isfinite(a)):
        raise error(f"{source}: {name} has a value that is not finite (or beyond a float's range)")
    return a


_NUMBER = re.compile(r"^[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?$", re.ASCII)


def number_cell(cell, what, source, error=ValueError):
    """A CSV cell as a float: ASCII digits only (no ``2_4``, no ``٢٤`` or ``２４``), finite."""
    s = cell.strip()
    if not _NUMBER.match(s):
        raise error(f"{source}: {what}: {s[:20]!r} is not a number written in ASCII digits")
    if len(s) > _DIGITS + 20:
        raise error(f"{source}: {what}: a number of {len(s)} characters is beyond any number vfcert reads")
    with np.errstate(all="ignore"):
        x = float(s)
    if not np.isfinite(x):
        raise error(f"{source}: {what}: {s[:20]!r} is beyond a float's range")
    return x


def csv_rows(text, source, error=ValueError):
    """The rows of a CSV text; a field may be as long as the file (bounded by it), not only 131,072 characters."""
    old = csv.field_size_limit()
    try:
        csv.field_size_limit(max(old, len(text) + 1))
        return list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise error(f"{source}: not a valid CSV file ({exc})") from None
    finally:
        csv.field_size_limit(old)


def number_rows(data, source, what, error=ValueError, max_bytes=1 << 20, max_rows=10_000, header=False):
    """The numeric rows of a CSV file (``#`` lines are comments) as lists of floats, bounded and exact.

    Parameters
    ----------
    data : bytes
    source, what : str
        The file and what it is, as the refusal names them.
    max_bytes, max_rows : int
        Refused past either, before any number is converted.
    header : bool
        Allow one leading row whose first cell is not a number (a header).
    """
    if len(data) > max_bytes:
        raise error(f"{source}: {len(data)} bytes; {what} is read up to {max_bytes} bytes")
    rows = [r for r in csv_rows(decode_text(data, source, what, error), source, error)
            if r and not r[0].lstrip().startswith("#")]
    if header and rows and not _NUMBER.match(rows[0][0].strip()):
        rows = rows[1:]
    if len(rows) > max_rows:
        raise error(f"{source}: {len(rows)} rows; {what} is read up to {max_rows} rows")
    return [[number_cell(c, f"row {i + 1}", source, error) for c in r] for i, r in enumerate(rows)]


# --- containers: zip (.npz) and MAT ------------------------------------------------------------------------------

def zip_members(data, source, error=ValueError, member_bytes=16 << 20, total_bytes=32 << 20, members=256):
    """The members of one zip archive, every byte accounted for, as ``{name: bytes}`` in archive order.

    Refused: data before or after the archive (a prepended archive), a comment, bytes between members,
    a name twice, encryption (in the central directory or in a local header only), a local header
    that disagrees with the central directory, more than ``members`` members, a member that expands
    past ``member_bytes`` or all of them past ``total_bytes`` (read from the directory, before anything
    is expanded).
    """
    import zipfile
    if not data.startswith(b"PK\x03\x04") or len(data) < 22 or data[-22:-18] != b"PK\x05\x06":
        raise error(f"{source}: not one zip archive as numpy writes it (data before or after it, or a comment)")
    try:
        z = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise error(f"{source}: not a readable zip archive ({exc})") from None
    with z:
        infos = z.infolist()
        if len(infos) > members:
            raise error(f"{source}: {len(infos)} members; a gain archive holds a few")
        names = [i.filename for i in infos]
        if len(set(names)) != len(names):
            twice = min(n for n in names if names.count(n) > 1)
            raise error(f"{source}: duplicate members in the archive ({twice} twice)")
        total = 0
        for info in infos:
            if info.flag_bits & 0x41:
                raise error(f"{source}: member {info.filename} is encrypted")
            if info.file_size > member_bytes:
                raise error(f"{source}: member {info.filename} would expand to {info.file_size} bytes, more than "
                            f"{member_bytes}")
            total += info.file_size
            if total > total_bytes:
                raise error(f"{source}: the members would expand to more than {total_bytes} bytes")
            pos = info.header_offset
            local = data[pos:pos + 30]
            if len(local) < 30 or local[:4] != b"PK\x03\x04":
                raise error(f"{source}: member {info.filename} has no local header where the directory says")
            flags, method = struct.unpack("<HH", local[6:10])
            name_len = struct.unpack("<H", local[26:28])[0]
            if flags & 0x41 or flags != info.flag_bits or method != info.compress_type or \
                    data[pos + 30:pos + 30 + name_len] != info.orig_filename.encode("utf-8" if flags & 0x800 else "cp437"):
                raise error(f"{source}: member {info.filename}'s local header disagrees with the directory (flags, "
                            "method or name): the file was edited")
        _contiguous(data, infos, source, error)
        out = {}
        try:
            for info in infos:
                out[info.filename] = z.read(info)
        except (zipfile.BadZipFile, OSError, EOFError, ValueError, RuntimeError, zlib.error) as exc:
            raise error(f"{source}: a member is corrupted ({exc})") from None
        return out


def _contiguous(data, infos, source, error):
    """The members' local records tile the file from byte 0 to the central directory: nothing hidden between."""
    size_cd, offset_cd = struct.unpack("<II", data[-10:-2])
    if offset_cd + size_cd != len(data) - 22:
        raise error(f"{source}: data before the archive or after its directory (a second archive prepended?)")
    pos = 0
    for info in sorted(infos, key=lambda i: i.header_offset):
        if info.header_offset != pos or data[pos:pos + 4] != b"PK\x03\x04":
            raise error(f"{source}: bytes between the archive's members")
        name_len, extra_len = struct.unpack("<HH", data[pos + 26:pos + 30])
        pos += 30 + name_len + extra_len + info.compress_size
        if info.flag_bits & 0x08:  # a data descriptor follows the data (signature optional, zip64 sizes)
            for size in (16, 12, 24, 20):
                if data[pos + size:pos + size + 4] in (b"PK\x03\x04", b"PK\x01\x02"):
                    pos += size
                    break
    if pos != offset_cd:
        raise error(f"{source}: bytes between the archive's members and its directory")


def npy_array(member, name, source, error=ValueError, limit=1 << 20):
    """A ``.npy`` member as an array: its header read first (shape, dtype), the bytes exactly those it declares."""
    from numpy.lib import format as npf
    f = io.BytesIO(member)
    try:
        version = npf.read_magic(f)
        header = {(1, 0): npf.read_array_header_1_0, (2, 0): npf.read_array_header_2_0}.get(version)
        if header is None:
            raise error(f"{source}: member {name} is a .npy of version {version}, not read")
        shape, fortran, dtype = header(f)
    except (ValueError, SyntaxError, TypeError) as exc:
        raise error(f"{source}: member {name} is not a NumPy array ({' '.join(str(exc).split())[:80]})") from None
    n = int(np.prod(shape, dtype=float))
    if n > limit:
        raise error(f"{source}: member {name} declares {n} elements, more than {limit}")
    if dtype.hasobject:
        raise error(f"{source}: member {name} holds Python objects, not numbers")
    if len(member) - f.tell() != n * dtype.itemsize:
        raise error(f"{source}: member {name} holds {len(member) - f.tell()} bytes of data, its header declares "
                    f"{n * dtype.itemsize}")
    a = np.frombuffer(member, dtype=dtype, count=n, offset=f.tell())
    return a.reshape(shape, order="F" if fortran else "C").copy()


_MAT_CLASSES = {1: "a cell array", 2: "a struct", 3: "an object", 4: "text", 5: "a sparse matrix", 6: "double",
                7: "single", 8: "int8", 9: "uint8", 10: "int16", 11: "uint16", 12: "int32", 13: "uint32",
                14: "int64", 15: "uint64", 16: "a function handle", 17: "an opaque object"}


def mat_variables(data, source, error=ValueError, expanded_bytes=16 << 20, variables=256):
    """The variables of a MATLAB v5/v7 file from their headers, every byte accounted for.

    Each compressed variable is expanded in bounded steps (never past ``expanded_bytes`` for the
    whole file) and must end where its record ends; the file must end where the last record ends.

    Returns
    -------
    list of dict
        ``{"name", "class", "complex", "logical", "dims"}`` per variable, in file order.
    """
    if len(data) < 128:
        raise error(f"{source}: too short for a MATLAB v5/v7 file")
    endian = {b"IM": "<", b"MI": ">"}.get(data[126:128])
    if endian is None:
        raise error(f"{source}: not a MATLAB v5/v7 file (no endian mark)")
    pos, budget, out = 128, expanded_bytes, []
    while pos < len(data):
        if pos + 8 > len(data):
            raise error(f"{source}: {len(data) - pos} trailing bytes after the last variable")
        mdtype, nbytes = struct.unpack(endian + "II", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + nbytes]
        if len(body) != nbytes:
            raise error(f"{source}: a variable's record runs past the end of the file")
        if mdtype == 15:  # miCOMPRESSED: expand in steps, bounded
            d = zlib.decompressobj()
            try:
                head = d.decompress(body, 4096)
                size = len(head)
                tail = d.unconsumed_tail
                while tail:
                    size += len(d.decompress(tail, 1 << 20))
                    tail = d.unconsumed_tail
                    if size > budget:
                        break
                if size <= budget:
                    size += len(d.flush())
            except zlib.error as exc:
                raise error(f"{source}: a compressed variable is corrupted ({exc})") from None
            if size > budget:
                raise error(f"{source}: the variables would expand to more than {expanded_bytes} bytes; a gain file "
                            "holds a few kB")
            if not d.eof or d.unused_data:
                raise error(f"{source}: a compressed variable does not end where its record does")
            budget -= size
            inner, inner_size = head, size
        elif mdtype == 14:
            inner, inner_size = data[pos:pos + 8 + nbytes], 8 + nbytes
        else:
            raise error(f"{source}: a top-level record of type {mdtype}, not a variable")
        out.append(_mat_header(inner, inner_size, endian, source, error))
        if len(out) > variables:
            raise error(f"{source}: more than {variables} variables; a gain file holds a few")
        pos += 8 + nbytes
    return out


def _mat_header(inner, size, e, source, error):
    """Name, class, flags and dimensions from the start of one miMATRIX record."""
    try:
        mdtype, nbytes = struct.unpack(e + "II", inner[:8])
        if mdtype != 14 or nbytes + 8 != size:
            raise error(f"{source}: a compressed record that is not one variable of its declared size")
        flags = struct.unpack(e + "I", inner[16:20])[0]
        p = 24
        dlen = struct.unpack(e + "I", inner[p + 4:p + 8])[0]
        if dlen % 4 or dlen > 4 * 32:
            raise error(f"{source}: a variable with {dlen // 4} dimensions")
        dims = struct.unpack(f"{e}{dlen // 4}i", inner[p + 8:p + 8 + dlen])
        p += 8 + dlen + (-dlen % 8)
        ntype, nlen = struct.unpack(e + "II", inner[p:p + 8])
        if ntype >> 16:  # a small element: the name in the tag's four bytes
            nlen, name = ntype >> 16, inner[p + 4:p + 4 + (ntype >> 16)]
        else:
            if nlen > 4096:
                raise error(f"{source}: a variable name of {nlen} bytes")
            name = inner[p + 8:p + 8 + nlen]
        cls = flags & 0xFF
        return {"name": name.decode("ascii"), "class": _MAT_CLASSES.get(cls, f"class {cls}"), "numeric": 6 <= cls <= 15,
                "complex": bool(flags & 0x800), "logical": bool(flags & 0x200), "dims": dims}
    except (struct.error, UnicodeDecodeError):
        raise error(f"{source}: a variable's header is malformed") from None
