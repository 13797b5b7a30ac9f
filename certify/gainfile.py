"""Gain-set files: certified gains that another tool or a robot controller reads back.

The JSON file is the certificate: schema version, reference pose, the full gain
matrices, structure, limits, the three gammas, storage weights, margins, solver
record, package versions, creation time and a SHA-256 over the canonical content
(``json.dumps(sort_keys=True, separators=(",", ":"))`` of everything but the
hash).  Loading re-verifies: the hash, the structure, the limits and the gammas
are all recomputed from the gains, and any disagreement is an error with the
reason.  CSV and ``.npz`` are exports for other tools; ``.npz`` embeds the JSON
and so loads (and re-verifies) like it.  Every file is written to a temporary
file in the target folder and renamed, so no half-written file is ever left.
"""

import csv
from datetime import datetime, timezone
import hashlib
import io
import json
import math
import os
import tempfile

import numpy as np

from .certificate import certify_gains, tight_lmi
from .errors import GainFileError, InvalidInputError, VfcertError
from .model import K, P

__all__ = ["SCHEMA", "gainset_content", "save_gainset", "load_gainset", "atomic_write",
           "package_versions", "structure_of", "canonical_sha256"]

SCHEMA = "vfcert.gainset/1"
_REL = 1e-9
# scalar gains are diagonal, diagonal ones block, block ones full
_NESTING = {"scalar": 0, "diagonal": 1, "block": 2, "full": 3, "general": 4}


def package_versions():
    """Versions of vfcert's numerical dependencies, for provenance."""
    from importlib import metadata
    out = {}
    for name in ("vfcert", "numpy", "scipy", "cvxpy", "clarabel", "control", "slycot"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def atomic_write(path, data, mode="w"):
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InvalidInputError(f"cannot write {path}: folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".vfcert-", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 is not what a saved file should have
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def canonical_sha256(content):
    """SHA-256 of the canonical JSON of ``content`` without its ``sha256`` key."""
    body = {k: v for k, v in content.items() if k != "sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def structure_of(K_c, K_e, tol=1e-12):
    """The narrowest gain structure that the matrices have, or ``"general"``."""
    def offdiag(G):
        return np.abs(G - np.diag(np.diag(G))).max()
    blockdiag = lambda G: np.abs(G[:3, 3:]).max() == 0
    ke_ok = blockdiag(K_e) and np.abs(K_e[3:, 3:] - K_e[3, 3] * np.eye(3)).max() <= tol * K_e[3, 3]
    if not ke_ok:
        return "general"
    if offdiag(K_c) == 0 and offdiag(K_e) == 0:
        if np.ptp(np.diag(K_c)) == 0 and np.ptp(np.diag(K_e)) == 0:
            return "scalar"
        return "diagonal"
    return "block" if blockdiag(K_c) else "full"


def gainset_content(certificate, structure=None, limits=None, solver=None, design=None):
    """The JSON content of a gain-set file (with its hash) for a verified certificate."""
    c = certificate
    content = {
        "schema": SCHEMA,
        "p_d": c.p_d.tolist(), "R_d": c.R_d.tolist(),
        "K_c": c.K_c.tolist(), "K_e": c.K_e.tolist(),
        "structure": structure or structure_of(c.K_c, c.K_e),
        "limits": limits.to_dict() if limits is not None else None,
        "invariance": c.invariance,
        "gamma_theorem2": c.gamma_theorem2, "gamma_tight": c.gamma_tight,
        "gamma_linear": c.gamma_linear, "alpha": c.alpha.tolist(),
        "margins": {"theorem2": c.margin_theorem2, "tight": c.margin_tight},
        "verified": c.verified,
        "design": design,
        "solver": solver,
        "versions": package_versions(),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    content["sha256"] = canonical_sha256(content)
    return content


def _csv_text(content):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["quantity", "row", "c1", "c2", "c3", "c4", "c5", "c6"])
    for name in ("K_c", "K_e"):
        for i, row in enumerate(content[name]):
            w.writerow([name, i + 1] + [repr(float(x)) for x in row])
    w.writerow(["p_d", 1] + [repr(float(x)) for x in content["p_d"]])
    for name in ("gamma_theorem2", "gamma_tight", "gamma_linear"):
        w.writerow([name, 1, repr(float(content[name]))])
    w.writerow(["alpha", 1] + [repr(float(x)) for x in content["alpha"]])
    w.writerow(["sha256", 1, content["sha256"]])
    return buf.getvalue()


def save_gainset(path, content):
    """Write a gain set as ``.json``, ``.csv`` or ``.npz`` (by the file's ending), atomically."""
    path = os.fspath(path)
    if not content.get("verified"):
        raise GainFileError("refusing to write a gain set whose certificate is not verified")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".json":
        atomic_write(path, json.dumps(content, indent=2, sort_keys=True, allow_nan=False) + "\n")
    elif ext == ".csv":
        atomic_write(path, _csv_text(content))
    elif ext == ".npz":
        buf = io.BytesIO()
        np.savez(buf, K_c=np.array(content["K_c"]), K_e=np.array(content["K_e"]),
                 p_d=np.array(content["p_d"]), R_d=np.array(content["R_d"]),
                 gamma=np.array([content["gamma_theorem2"], content["gamma_tight"],
                                 content["gamma_linear"]]),
                 alpha=np.array(content["alpha"]),
                 certificate_json=np.array(json.dumps(content, sort_keys=True)))
        atomic_write(path, buf.getvalue(), mode="wb")
    else:
        raise InvalidInputError(f"unknown gain-set file type {ext or '(none)'!r}; use .json, .csv or .npz")
    return path


def _read(path):
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".npz":
            with np.load(path, allow_pickle=False) as z:
                content = json.loads(str(z["certificate_json"]))
                for key in ("K_c", "K_e", "p_d"):
                    if not np.array_equal(np.array(content[key]), z[key]):
                        raise GainFileError(f"{path}: array {key} differs from the embedded certificate")
            return content
        if ext == ".csv":
            raise GainFileError(f"{path}: CSV is an export only; check the .json or .npz gain set")
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except GainFileError:
        raise
    except FileNotFoundError:
        raise GainFileError(f"{path}: no such file") from None
    except (OSError, ValueError, KeyError) as exc:
        raise GainFileError(f"{path}: unreadable gain set ({type(exc).__name__}: {exc})") from None


def _close(a, b, rel=_REL):
    return math.isclose(float(a), float(b), rel_tol=rel, abs_tol=0.0)


def load_gainset(path):
    """Read a gain set and re-verify it from the gains alone.

    Returns
    -------
    (content, certificate)
        The file's content and a freshly computed :class:`certify.Certificate`.

    Raises
    ------
    GainFileError
        With the reason: unreadable, wrong schema, hash mismatch (edited),
        structure or limits inconsistent with the gains, or a gamma that does not
        verify.
    """
    content = _read(path)
    if not isinstance(content, dict) or content.get("schema") != SCHEMA:
        raise GainFileError(f"{path}: not a vfcert gain set (schema {content.get('schema') if isinstance(content, dict) else None!r}, expected {SCHEMA!r})")
    try:
        digest = canonical_sha256(content)
    except (TypeError, ValueError) as exc:
        raise GainFileError(f"{path}: content is not canonical JSON ({exc})") from None
    if digest != content.get("sha256"):
        raise GainFileError(f"{path}: SHA-256 mismatch, the file was edited after it was certified")
    try:
        K_c, K_e = np.array(content["K_c"], dtype=float), np.array(content["K_e"], dtype=float)
        cert = certify_gains(K_c, K_e, content["p_d"], content["R_d"])
    except KeyError as exc:
        raise GainFileError(f"{path}: missing field {exc}") from None
    except VfcertError as exc:
        raise GainFileError(f"{path}: gains do not certify: {exc}") from None
    structure, stored_structure = structure_of(cert.K_c, cert.K_e), content.get("structure")
    if _NESTING.get(structure, 9) > _NESTING.get(stored_structure, -1):
        raise GainFileError(f"{path}: structure {stored_structure!r} does not match the gains ({structure})")
    K_cert = K(cert.K_c, cert.K_e_certified, cert.p_d)
    g2, gt = float(content["gamma_theorem2"]), float(content["gamma_tight"])
    if np.linalg.eigvalsh(P(cert.K_c, cert.K_e_certified, cert.p_d, g2))[0] < 0:
        raise GainFileError(f"{path}: P(gamma_theorem2 = {g2:.10g}) is not positive semidefinite")
    if np.linalg.eigvalsh(tight_lmi(K_cert, np.array(content["alpha"], dtype=float), gt))[0] < 0:
        raise GainFileError(f"{path}: the weighted LMI fails at the stored alpha and gamma_tight = {gt:.10g}")
    for key in ("gamma_theorem2", "gamma_linear"):
        if not _close(content[key], getattr(cert, key)):
            raise GainFileError(f"{path}: stored {key} = {content[key]!r} disagrees with the "
                                f"recomputed {getattr(cert, key)!r}")
    if not content["gamma_linear"] <= gt <= g2:
        raise GainFileError(f"{path}: stored gammas are out of order (linear <= tight <= theorem2)")
    if content.get("limits"):
        from .design import Limits, check_limits
        try:
            check_limits(cert.K_c, cert.K_e, cert.p_d, Limits.from_dict(content["limits"]))
        except VfcertError as exc:
            raise GainFileError(f"{path}: gains break the stored limits ({exc})") from None
    return content, cert
