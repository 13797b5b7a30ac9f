"""Gain-set files: certified gains that another tool or a robot controller reads back.

The JSON file is the certificate: schema version, reference pose, the full gain
matrices, structure, limits, the three gammas, storage weights, margins, solver
record, package versions, creation time and a SHA-256 over the canonical content
(``json.dumps(sort_keys=True, separators=(",", ":"))`` of everything but the
hash).  Loading re-verifies: the hash, every field's type, the structure, the
limits and the gammas are all checked against the gains, and any disagreement is
an error naming the file and the field.

Formats, chosen by the file's ending, are one table (:mod:`vfcert.certify.files.formats`):
``.json`` (the certificate itself; its JSON Schema ships as
``vfcert/schemas/gainset.schema.json``), ``.yaml`` (ROS 2 parameters), ``.mat``, ``.npz``
and ``.csv``.  Every one embeds the certificate's JSON, and its reader checks every value
the file carries against it, so all of them load and re-verify alike.

Files are read bounded (regular files of at most 64 MiB, opened without blocking), and
written to a temporary file in the target folder and renamed, after the written bytes
were read back and re-verified.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any
from datetime import datetime, timezone
import hashlib
import json
import math
import os

import numpy as np

from vfcert.errors import (GainFileError, InvalidInputError, MissingDependencyError,
                           NotCertifiableError, VfcertError)
from vfcert.io import atomic_write, check_extension, check_output_file, package_versions, read_bounded, validate_schema
from vfcert.certify.certificate import Certificate
from vfcert.certify.files.formats import EXTENSIONS, GAIN_FORMATS
from vfcert.certify.model import K

__all__ = ["SCHEMA", "EXTENSIONS", "GainSet", "gainset_content", "save_gainset", "load_gainset",
           "structure_of", "canonical_sha256", "check_gainset_path"]

SCHEMA = "vfcert.gainset/2"
_REL = 1e-9
# scalar gains are diagonal, diagonal ones block, block ones full
_NESTING = {"scalar": 0, "diagonal": 1, "block": 2, "full": 3, "general": 4}


def _matrix_field(content, name, shape, path):
    value = content.get(name)
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise GainFileError(f"{path}: field {name!r} must be a {shape} array of numbers") from None
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise GainFileError(f"{path}: field {name!r} must be a finite {shape} array, got shape {a.shape}")
    return a


def _region_record(rc):
    d = rc.to_dict()
    return {**rc.region.record(), "gamma_theorem2": d["gamma_theorem2_region"],
            "vertex": d["gamma_theorem2_region_vertex"], "min_frame_rate": d["min_frame_rate_region"]}


def _verify_region(record, ctx, path):
    """The region record: every vertex re-certified from the gains; the stored numbers must agree."""
    from vfcert.certify.region.polytope import certify_region, region_from_record
    where = f"{path}: field 'region'"
    if not isinstance(record, dict):
        raise GainFileError(f"{where}: must be an object")
    shape = {k: v for k, v in record.items() if k in ("box", "vertices")}
    try:
        region = region_from_record(shape)
        rc = certify_region(ctx.K_c, ctx.K_e, region)
    except VfcertError as exc:
        raise GainFileError(f"{where}: {exc}") from None
    fresh = _region_record(rc)
    if set(record) != set(fresh):
        raise GainFileError(f"{where}: holds {sorted(record)}, expected {sorted(fresh)}")
    g = record.get("gamma_theorem2")
    if not (isinstance(g, (int, float)) and not isinstance(g, bool) and math.isclose(g, fresh["gamma_theorem2"],
                                                                                      rel_tol=1e-9)):
        raise GainFileError(f"{where}: gamma_theorem2 = {g!r} is not Theorem 2's gamma over the region "
                            f"({fresh['gamma_theorem2']!r}, at the vertex {fresh['vertex']})")
    if record.get("vertex") != fresh["vertex"] or record.get("min_frame_rate") is None or any(
            not math.isclose(float(record["min_frame_rate"].get(k, -1)), v, rel_tol=1e-9)
            for k, v in fresh["min_frame_rate"].items()):
        raise GainFileError(f"{where}: the worst vertex or F_min disagrees with the recomputed region certificate")
    if not any(np.allclose(ctx.p_d, v) for v in region.vertices) and not np.allclose(ctx.p_d, region.center):
        raise GainFileError(f"{where}: p_d is not the region's centre")
    return rc


PROVENANCE = ("created", "versions", "design", "solver")
"""Keys beside the certified content: when, with what and how the gains were obtained (the design's record, the
design solver's record, which file they were certified from).  The hash leaves them out."""

TIMINGS = ("solve_time", "wall_time")
"""A solver record's timings, wherever one stands (each bound's ``solver``): the hash leaves them out too, so the
same gains certified twice, or from any file format, hash the same."""

_HASH_RULES = ("certified", "without created and versions", "everything")
"""How files were hashed: the certified content only (this version); the content without ``created`` and
``versions`` (0.2.0 until now); everything but the hash (earlier).  Files of every rule still verify."""


def _without_timings(value):
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k not in TIMINGS}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def canonical_sha256(content, provenance=False, rule=None):
    """SHA-256 of the canonical JSON of the certified content of ``content``.

    The certified content is everything but the ``sha256`` key, the ``PROVENANCE`` keys (``created``,
    ``versions``, ``design``, ``solver``) and the solver timings (``TIMINGS``: ``solve_time``, ``wall_time``).
    ``rule`` picks an earlier rule instead (``"without created and versions"``, or ``"everything"``, which
    ``provenance=True`` also picks), as earlier versions hashed; their files still verify.
    """
    rule = rule or ("everything" if provenance else "certified")
    if rule == "certified":
        body = _without_timings({k: v for k, v in content.items() if k != "sha256" and k not in PROVENANCE})
    elif rule == "without created and versions":
        body = {k: v for k, v in content.items() if k not in ("sha256", "created", "versions")}
    elif rule == "everything":
        body = {k: v for k, v in content.items() if k != "sha256"}
    else:
        raise ValueError(f"unknown hash rule {rule!r}; one of {_HASH_RULES}")
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def structure_of(K_c, K_e, tol=1e-12):
    """The narrowest gain structure that the matrices have, or ``"general"``."""
    def offdiag(G):
        return np.abs(G - np.diag(np.diag(G))).max()

    def blockdiag(G):
        return np.abs(G[:3, 3:]).max() == 0
    ke_ok = blockdiag(K_e) and np.abs(K_e[3:, 3:] - K_e[3, 3] * np.eye(3)).max() <= tol * K_e[3, 3]
    if not ke_ok:
        return "general"
    if offdiag(K_c) == 0 and offdiag(K_e) == 0:
        if np.ptp(np.diag(K_c)) == 0 and np.ptp(np.diag(K_e)) == 0:
            return "scalar"
        return "diagonal"
    return "block" if blockdiag(K_c) else "full"


def gainset_content(certificate, structure=None, limits=None, solver=None, design=None, camera=None, region=None,
                    real_loop=None, real_loop_camera=None):
    """The JSON content of a gain-set file (with its hash) for a verified certificate.

    ``bounds`` records which certificate kinds the file holds, each with its gamma,
    margin, status and data (:meth:`vfcert.certify.kinds.Bound.to_dict`).  ``region``, a
    :class:`vfcert.certify.region.polytope.RegionCertificate`, adds the region the gains are certified
    over (``{"box": [...]}`` or ``{"vertices": [...]}``) with Theorem 2's γ over it. ``real_loop``,
    a record of :func:`vfcert.certify.realloop.proof.roa_record`, adds the proven region of attraction;
    ``real_loop_camera``, a record of :func:`vfcert.certify.realloop.camera.record.camera_roa_record`, the
    proven region of the real loop on a camera.
    """
    c = certificate
    if camera is None and c.camera is not None:
        camera = {"frame_rate": c.camera.frame_rate, "delay": c.camera.delay, "jitter": c.camera.jitter}
    content = {
        "schema": SCHEMA,
        "p_d": c.p_d.tolist(), "R_d": c.R_d.tolist(),
        "K_c": c.K_c.tolist(), "K_e": c.K_e.tolist(),
        "structure": structure or structure_of(c.K_c, c.K_e),
        "limits": limits.to_dict() if limits is not None else None,
        "invariance": c.invariance,
        "bounds": {n: b.to_dict() for n, b in c.bounds.items()},
        "verified": c.verified,
        "design": design,
        "camera": camera,
        "solver": solver,
        **({"region": _region_record(region)} if region is not None else {}),
        **({"real_loop": real_loop} if real_loop is not None else {}),
        **({"real_loop_camera": real_loop_camera} if real_loop_camera is not None else {}),
        "versions": package_versions(),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    content["sha256"] = canonical_sha256(content)
    return content


def check_gainset_path(path):
    """Refuse an output path vfcert cannot write, before any solve."""
    ext = check_extension(path, EXTENSIONS, "gain-set file")
    check_output_file(path)
    return ext


def save_gainset(path: str | os.PathLike, gainset: Any) -> str:
    """Write a gain set by the file's ending (:data:`vfcert.certify.files.formats.GAIN_FORMATS`), atomically.

    What is written is first read back by the format's own reader and re-verified, so
    ``save`` never writes a file that ``check`` would refuse.

    Parameters
    ----------
    path : str or path-like
    gainset : GainSet, Design, Certificate or dict
        A dict is the content of :func:`gainset_content`.
    """
    path = os.fspath(path)
    content = GainSet.coerce(gainset).content() if not isinstance(gainset, dict) else gainset
    ext = check_gainset_path(path)
    if not content.get("verified"):
        raise GainFileError("refusing to write a gain set whose certificate is not verified")
    fmt = GAIN_FORMATS[ext]
    data = fmt.write(content)
    raw = data if isinstance(data, bytes) else data.encode("utf-8")
    try:
        _verify_content(fmt.read(raw, path), path)
    except GainFileError as exc:
        raise GainFileError(f"refusing to write {path}: it would not re-verify ({exc})") from None
    atomic_write(path, raw, mode="wb")
    return path


# --- readers ---------------------------------------------------------------------

def _read(path):
    """The embedded content of a gain-set file, every value the file carries checked against it."""
    ext = os.path.splitext(path)[1].lower()
    fmt = GAIN_FORMATS.get(ext)
    if fmt is None:
        raise GainFileError(f"{path}: unknown gain-set file type {ext or '(none)'!r}; vfcert reads "
                            f"{', '.join(EXTENSIONS)}")
    data = read_bounded(path, "gain-set file", error=GainFileError)
    try:
        return fmt.read(data, path)
    except (GainFileError, MissingDependencyError):
        raise
    except RecursionError:
        raise GainFileError(f"{path}: unreadable gain set (nested too deeply)") from None
    except (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError) as exc:
        raise GainFileError(f"{path}: unreadable gain set ({type(exc).__name__}: {exc})") from None


def _required_kinds(sch):
    """The kinds a file must hold, from the registry: those neither optional nor needing a camera."""
    from vfcert.certify.kinds import KINDS
    sch["properties"]["bounds"]["required"] = [n for n, k in KINDS.items() if not k.optional and not k.needs_camera]


def _close(a, b, rel=_REL):
    return math.isclose(float(a), float(b), rel_tol=rel, abs_tol=0.0)


def _verify(content, path):
    """Re-verify a gain set's content from its gains: the fresh Certificate and, for a region,
    its :class:`vfcert.certify.region.polytope.RegionCertificate` (else None)."""
    from vfcert.certify.certificate import context_of
    from vfcert.certify.kinds import KINDS
    from vfcert.certify.sampled.bracket import Camera
    if not isinstance(content, dict) or content.get("schema") != SCHEMA:
        found = content.get("schema") if isinstance(content, dict) else None
        if isinstance(found, str) and found.startswith("vfcert.gainset/"):
            raise GainFileError(f"{path}: written by another version of vfcert (schema {found!r}, this one "
                                f"reads {SCHEMA!r}); re-create it with vfcert design")
        raise GainFileError(f"{path}: not a vfcert gain set (schema {found!r}, expected {SCHEMA!r})")
    try:
        digests = [canonical_sha256(content, rule=rule) for rule in _HASH_RULES]
    except (TypeError, ValueError) as exc:
        raise GainFileError(f"{path}: content is not canonical JSON ({exc})") from None
    if content.get("sha256") not in digests:
        raise GainFileError(f"{path}: SHA-256 mismatch, the file was edited after it was certified")
    try:
        validate_schema(content, "gainset", path, adapt=_required_kinds)
    except InvalidInputError as exc:
        raise GainFileError(str(exc)) from None
    K_c = _matrix_field(content, "K_c", (6, 6), path)
    K_e = _matrix_field(content, "K_e", (6, 6), path)
    p_d = _matrix_field(content, "p_d", (3,), path)
    R_d = _matrix_field(content, "R_d", (3, 3), path)
    camera = None
    if content.get("camera") is not None:
        cam = content["camera"]
        try:
            camera = Camera(cam["frame_rate"], cam["delay"], cam.get("jitter"))
        except (KeyError, TypeError, VfcertError) as exc:
            raise GainFileError(f"{path}: field 'camera': {exc}") from None
    try:
        ctx = context_of(K_c, K_e, p_d, R_d, camera)
    except VfcertError as exc:
        raise GainFileError(f"{path}: gains do not certify: {exc}") from None
    structure, stored_structure = structure_of(ctx.K_c, ctx.K_e), content["structure"]
    if _NESTING.get(structure, 9) > _NESTING.get(stored_structure, -1):
        raise GainFileError(f"{path}: structure {stored_structure!r} does not match the gains ({structure})")
    if content["invariance"] != ctx.invariance:
        raise GainFileError(f"{path}: invariance {content['invariance']!r} does not match the gains "
                            f"({ctx.invariance})")
    stored = content["bounds"]
    unknown = sorted(set(stored) - set(KINDS))
    if unknown:
        raise GainFileError(f"{path}: unknown certificate kind(s) {', '.join(unknown)}; "
                            f"this vfcert knows {', '.join(KINDS)}")
    for needed in (n for n, k in KINDS.items() if not k.optional and not k.needs_camera):
        if needed not in stored:
            raise GainFileError(f"{path}: field 'bounds' must hold {needed!r}")
    for name in (n for n, k in KINDS.items() if k.needs_camera):
        if (camera is None) != (name not in stored):
            raise GainFileError(f"{path}: " + (f"a camera record without the {name!r} bound it implies"
                                               if camera is not None else
                                               f"a {name!r} bound without the camera record it was computed for"))
    bounds = {}
    try:
        for name, kind in KINDS.items():  # registry order: a kind may use those before it
            if name in stored:
                bounds[name] = kind.verify_stored(ctx, stored[name], f"{path}: bounds.{name}")
    except NotCertifiableError as exc:
        raise GainFileError(f"{path}: gains do not certify: {exc}") from None
    cert = Certificate(p_d=ctx.p_d, R_d=ctx.R_d, K_c=ctx.K_c, K_e=ctx.K_e,
                       K_e_certified=ctx.K_e_certified, invariance=ctx.invariance, bounds=bounds,
                       camera=camera)
    if not cert.verified:
        raise GainFileError(f"{path}: stored gammas are out of order (floors <= certificates, "
                            "tight <= theorem2)")
    if content.get("limits") is not None:
        from vfcert.certify.limits import Limits, check_limits
        try:
            check_limits(ctx.K_c, ctx.K_e, ctx.p_d, Limits.from_dict(content["limits"]))
        except VfcertError as exc:
            raise GainFileError(f"{path}: field 'limits': {exc}") from None
    if content.get("camera") is not None:
        _verify_camera(content["camera"], ctx.K_lin, path)
    region = _verify_region(content["region"], ctx, path) if content.get("region") is not None else None
    if region is not None and content.get("camera") is not None and "stability_margin" in content["camera"]:
        for v in region.region.vertices:  # a region design's rate bound holds at every vertex
            _verify_camera(content["camera"], K(ctx.K_c, ctx.K_e, v), f"{path} (vertex {v.tolist()})")
    design = content.get("design")
    _verify_design_record(design, ctx, content, path, region)
    if isinstance(design, dict) and design.get("noise") is not None:
        from vfcert.certify.noise import verify_noise_record
        verify_noise_record(design["noise"], ctx.K_c, ctx.K_e, ctx.p_d, f"{path}: field 'design.noise'")
    if isinstance(design, dict) and design.get("real_loop") is not None:
        from vfcert.certify.design.realloop.record import verify_real_loop_record
        verify_real_loop_record(design["real_loop"], ctx.K_c, ctx.K_e, ctx.p_d, ctx.R_d,
                                f"{path}: field 'design.real_loop'")
    if content.get("real_loop") is not None:
        _check_roa_camera(content["real_loop"], f"{path}: field 'real_loop'")
        from vfcert.certify.realloop.proof import verify_roa_record
        verify_roa_record(content["real_loop"], ctx.K_c, ctx.K_e, ctx.p_d, ctx.R_d, f"{path}: field 'real_loop'")
    if content.get("real_loop_camera") is not None:
        _check_roa_camera(content["real_loop_camera"], f"{path}: field 'real_loop_camera'")
        from vfcert.certify.realloop.camera.record import verify_camera_roa_record
        verify_camera_roa_record(content["real_loop_camera"], ctx.K_c, ctx.K_e, ctx.p_d, ctx.R_d,
                                 f"{path}: field 'real_loop_camera'")
    return cert, region


def _check_roa_camera(record, where):
    """The camera of a region-of-attraction record within what any camera has, before the proof uses it
    (an image of 1e308 px overflowed the visibility level's arithmetic)."""
    from vfcert.camera import check_camera
    cam = record.get("camera") if isinstance(record, dict) else None
    if not isinstance(cam, dict):
        return  # the record's own verifier refuses it, naming the key
    lam, size = cam.get("focal_length"), cam.get("image_size")
    if isinstance(lam, bool) or not isinstance(lam, (int, float)):
        return
    try:
        check_camera(lam, size)
    except VfcertError as exc:
        raise GainFileError(f"{where}: camera: {exc}") from None


def _size(obj, depth=0):
    """(elements, depth) of a JSON value, stopping early past the bounds."""
    if depth > _DESIGN_DEPTH:
        return 0, depth
    if isinstance(obj, dict):
        items = list(obj.values())
    elif isinstance(obj, list):
        items = obj
    else:
        return 1, depth
    n, d = 1, depth
    for v in items:
        k, dv = _size(v, depth + 1)
        n, d = n + k, max(d, dv)
        if n > _DESIGN_ELEMENTS:
            break
    return n, d


_DESIGN_DEPTH, _DESIGN_ELEMENTS = 8, 10_000


def _verify_design_record(design, ctx, content, path, region=None):
    """The design record: bounded, and every number of it that the gains determine re-derived from them.

    For a region design the rate and the limits' slacks are the worst over the region's vertices."""
    where = f"{path}: field 'design'"
    if design is None:
        return
    if not isinstance(design, dict):
        raise GainFileError(f"{where}: must be an object")
    n, depth = _size(design)
    if depth > _DESIGN_DEPTH or n > _DESIGN_ELEMENTS:
        raise GainFileError(f"{where}: larger than any record vfcert writes ({n} elements, depth {depth})")
    points = [ctx.p_d] if region is None else list(region.region.vertices)
    if "rate" in design:
        rate = max(float(np.linalg.eigvalsh(K(ctx.K_c, ctx.K_e, v))[-1]) for v in points)
        if not (isinstance(design["rate"], (int, float)) and not isinstance(design["rate"], bool)
                and math.isclose(design["rate"], rate, rel_tol=1e-6, abs_tol=1e-9)):
            raise GainFileError(f"{where}: rate {design['rate']!r} is not lambda_max(K) = {rate:.10g} of the gains: "
                                "the file was edited")
    limits = content.get("limits")
    if limits is not None and ("effort" in design or "limit_slacks" in design):
        from vfcert.certify.limits import Limits, check_limits, effort
        lim = Limits.from_dict(limits)
        if "effort" in design:
            e = effort(ctx.K_c, ctx.K_e, lim)
            if not (isinstance(design["effort"], (int, float)) and math.isclose(design["effort"], e, rel_tol=1e-6,
                                                                                abs_tol=1e-9)):
                raise GainFileError(f"{where}: effort {design['effort']!r} is not that of the gains ({e:.10g}): the "
                                    "file was edited")
        if "limit_slacks" in design:
            fresh: dict = {}
            for v in points:
                for k, val in check_limits(ctx.K_c, ctx.K_e, v, lim).items():
                    fresh[k] = min(val, fresh.get(k, math.inf))
            got = design["limit_slacks"]
            if not isinstance(got, dict) or set(got) != set(fresh) or any(
                    not isinstance(got[k], (int, float)) or not math.isclose(got[k], v, rel_tol=1e-6, abs_tol=1e-6)
                    for k, v in fresh.items()):
                raise GainFileError(f"{where}: limit_slacks are not those of the gains and limits: the file was edited")


def _verify_content(content, path):
    """Re-verify a gain set's content from its gains; returns the fresh Certificate."""
    return _verify(content, path)[0]


_CAMERA_KEYS = {"frame_rate", "delay", "jitter"}
_CAMERA_DESIGN_KEYS = {"stability_margin", "rate_bound"}


def _verify_camera(cam, K_mat, path):
    """The camera record, every field accounted for: a design's rate bound ``mu c_d F``, and that K meets it."""
    from vfcert.certify.sampled.hybrid import rate_bound
    where = f"{path}: field 'camera'"
    unknown = sorted(set(cam) - _CAMERA_KEYS - _CAMERA_DESIGN_KEYS)
    if unknown:
        raise GainFileError(f"{where}: holds fields vfcert does not write ({', '.join(unknown)}): the file was edited")
    if ("stability_margin" in cam) != ("rate_bound" in cam):
        raise GainFileError(f"{where}: a design's camera record has both stability_margin and rate_bound, a "
                            "certificate's neither: the file was edited")
    if "stability_margin" not in cam:
        return  # a certificate for a camera, not a design for it
    try:
        mu, F, d = float(cam["stability_margin"]), float(cam["frame_rate"]), int(cam["delay"])
    except (KeyError, TypeError, ValueError) as exc:
        raise GainFileError(f"{where}: {exc}") from None
    jitter = cam.get("jitter")
    bound = rate_bound(F, d, mu, jitter)
    if not 0 < mu < 1 or not _close(cam.get("rate_bound", -1), bound):
        raise GainFileError(f"{where}: rate_bound does not match mu c_d F = {bound:.10g}")
    if float(np.linalg.eigvalsh(K_mat)[-1]) > bound * (1 + 1e-6):
        raise GainFileError(f"{where}: lambda_max(K) exceeds the camera's rate bound mu c_d F = {bound:.6g}")


def load_gainset(path: str | os.PathLike) -> tuple[dict, Certificate]:
    """Read a gain set and re-verify it from the gains alone.

    Parameters
    ----------
    path : str or path-like
        A file of any format of :data:`vfcert.certify.files.formats.GAIN_FORMATS`.

    Returns
    -------
    (content, certificate)
        The file's content and the :class:`vfcert.certify.certificate.Certificate` of the stored
        numbers, each re-checked by eigenvalues.

    Raises
    ------
    GainFileError
        With the file and the field: unreadable, wrong schema, hash mismatch
        (edited), a field of the wrong type, structure or limits inconsistent with
        the gains, or a gamma or margin that does not verify.
    """
    path = os.fspath(path)
    content = _read(path)
    return content, _verify_content(content, path)


@dataclass(frozen=True, eq=False)
class GainSet:
    """A verified gain set as a file holds it: certificate, structure, limits, provenance.

    Build one with :meth:`from_design` or :meth:`from_certificate`; :meth:`save`
    writes any of the formats of this module; :meth:`load` re-verifies.

    Attributes
    ----------
    certificate : Certificate
        Re-derived from the gains alone.
    structure : str | None
        ``scalar``, ``diagonal``, ``block`` or ``full``.
    limits : Limits | None
        The limits of the design, checked again on load.
    solver, design, camera : dict | None
        The solver's record, the design's record and the camera the gains were made for.
    created : str | None
        ISO 8601 time of writing.
    versions : dict
        The versions of vfcert and its numerical libraries that wrote the file.
    region : RegionCertificate | None
        Theorem 2's certificate over a region, re-verified at every vertex.
    real_loop : dict | None
        The proven region of attraction of the real loop (:func:`vfcert.certify.realloop.proof.roa_record`),
        re-derived from the gains on load.
    real_loop_camera : dict | None
        The proven region of the real loop on a camera
        (:func:`vfcert.certify.realloop.camera.record.camera_roa_record`), re-derived from the gains on load.
    """

    certificate: Certificate
    structure: str | None = None
    limits: object = None
    solver: dict | None = None
    design: dict | None = None
    camera: dict | None = None
    created: str | None = None
    versions: dict = field(default_factory=dict)
    region: Any = None
    real_loop: dict | None = None
    real_loop_camera: dict | None = None

    @classmethod
    def from_certificate(cls, certificate: Certificate) -> GainSet:
        """A gain set of a certificate alone (no design record).

        Parameters
        ----------
        certificate : Certificate
        """
        return cls(certificate=certificate)

    @classmethod
    def from_design(cls, d: Any) -> GainSet:
        """A gain set of a design, with its limits, solver record and camera.

        Parameters
        ----------
        d : Design
            Anything with ``certificate``, ``structure``, ``limits``, ``solver``, ``camera``
            and ``record()``.
        """
        return cls(certificate=d.certificate, structure=d.structure, limits=d.limits,
                   solver=d.solver, design=d.record(), camera=d.camera, region=getattr(d, "region", None))

    @classmethod
    def coerce(cls, obj: Any) -> GainSet:
        """A GainSet from a GainSet, a Design (anything with ``certificate`` and ``record()``) or a Certificate.

        Parameters
        ----------
        obj : GainSet | Design | Certificate
        """
        if isinstance(obj, GainSet):
            return obj
        if isinstance(getattr(obj, "certificate", None), Certificate) and callable(getattr(obj, "record", None)):
            return cls.from_design(obj)
        if isinstance(obj, Certificate):
            return cls.from_certificate(obj)
        raise InvalidInputError(f"cannot save a {type(obj).__name__} as a gain set; give a Design, "
                                "a Certificate or a GainSet")

    def content(self) -> dict[str, Any]:
        """The file's JSON content, with its SHA-256."""
        return gainset_content(self.certificate, self.structure, self.limits, self.solver, self.design,
                               self.camera, self.region, self.real_loop, self.real_loop_camera)

    def to_dict(self) -> dict[str, Any]:
        return self.content()

    @classmethod
    def from_dict(cls, content: dict, source: str = "<dict>") -> GainSet:
        """Re-verify a content dict (as :meth:`to_dict` gives) and return the GainSet.

        Parameters
        ----------
        content : dict
            A gain file's content.
        source : str
            Named in error messages.
        """
        cert, region = _verify(content, source)
        from vfcert.certify.limits import Limits
        return cls(certificate=cert, structure=content.get("structure"),
                   limits=Limits.from_dict(content["limits"]) if content.get("limits") else None,
                   solver=content.get("solver"), design=content.get("design"),
                   camera=content.get("camera"), created=content.get("created"), versions=content.get("versions") or {},
                   region=region, real_loop=content.get("real_loop"),
                   real_loop_camera=content.get("real_loop_camera"))

    def save(self, path: str | os.PathLike) -> str:
        """Write the gain set atomically; the format follows the extension.

        Parameters
        ----------
        path : str or path-like
            ``.json``, ``.yaml``, ``.csv``, ``.npz`` or ``.mat`` (:data:`vfcert.certify.files.formats.GAIN_FORMATS`).
        """
        return save_gainset(path, self.content())

    @classmethod
    def load(cls, path: str | os.PathLike) -> GainSet:
        """Read and re-verify a gain set file (:func:`load_gainset`).

        Parameters
        ----------
        path : str or path-like
        """
        path = os.fspath(path)
        return cls.from_dict(_read(path), path)

    def __repr__(self):
        c = self.certificate
        gammas = ", ".join(f"gamma_{n}={'n/a' if b.gamma is None else f'{b.gamma:.10g}'}"
                           for n, b in c.bounds.items())
        return f"GainSet({self.structure or structure_of(c.K_c, c.K_e)}, p_d={c.p_d.tolist()}, {gammas})"

    def _repr_html_(self):
        return self.certificate._repr_html_()
