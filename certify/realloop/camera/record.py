"""Re-derive a camera proof from the gains and its stored storage: the check anyone can run, without a solver.

Given the gains, the pose, the camera and a stored ``storage_camera`` record (the JSON of
``vfcert roa --frame-rate``), :func:`verify_camera_storage` recomputes every bound the proof uses
(the continuous proof's bound of n at the frame level, the flow's remainder constants, the
visibility level, J's rank between frames) and rebuilds the LMI from the stored P and
multipliers alone, then checks both matrices by their eigenvalues. Nothing of the record but P,
the multipliers, theta, the frame rate, the latency and the frame level is taken from it.

References
----------
.. [1] The paper, eqs. (32), (41), (42), (46), (47); docs/theory.rst *The real loop on a camera*.
"""

from __future__ import annotations

import math

import numpy as np
from vfcert.certify.realloop.camera.bounds import frame_bounds
from vfcert.certify.realloop.camera.proof import between_level
from vfcert.certify.realloop.camera.storage import DELTA, check_storage, lifted_matrices
from vfcert.certify.realloop.proof import _MAX_FEATURES, n_ratio_bound, visibility_level
from vfcert.certify.sampled.hybrid import delay_constant

from vfcert.errors import GainFileError

__all__ = ["CAMERA_RECORD_KEYS", "CAMERA_RECORD_STATUS", "STORAGE_KEYS", "camera_roa_record",
           "verify_camera_roa_record", "verify_camera_storage"]

STORAGE_KEYS = ("frame_rate", "delay", "P", "tau_n", "sigma", "kappa", "theta", "frame_level")
"""The keys of a stored camera storage that the check reads (the rest is recomputed)."""


def _num(x, what, where):
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise GainFileError(f"{where}: {what} must be a finite number, got {x!r}")
    return float(x)


def verify_camera_storage(storage, K_c, K_e, p_d, R_d, features, focal_length=800.0, image_size=(640.0, 480.0),
                          min_depth=0.1, where="storage_camera"):
    """The proven camera level of a stored storage, every number re-derived; GainFileError when it does not hold.

    Parameters
    ----------
    storage : dict
        A ``storage_camera`` record (its keys :data:`STORAGE_KEYS` are read).
    K_c, K_e : array_like, shape (6, 6)
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : array_like, shape (n, 3)
    focal_length : float
    image_size : (width, height) or None
    min_depth : float
    where : str
        Named in the refusal.

    Returns
    -------
    float
        The proven level ``frame_level (1 - 2 theta)`` of Theorem 2's storage from rest.
    """
    if not isinstance(storage, dict) or set(STORAGE_KEYS) - set(storage):
        raise GainFileError(f"{where}: a camera storage needs the keys {', '.join(STORAGE_KEYS)}")
    K_c, K_e = np.asarray(K_c, float), np.asarray(K_e, float)
    p_d, R_d, po = np.asarray(p_d, float), np.asarray(R_d, float), np.asarray(features, float)
    F = _num(storage["frame_rate"], "frame_rate", where)
    d = storage["delay"]
    if isinstance(d, bool) or not isinstance(d, int) or not 0 <= d <= 10:
        raise GainFileError(f"{where}: delay must be a whole number of frames from 0 to 10, got {d!r}")
    if not F > 0:
        raise GainFileError(f"{where}: frame_rate must be positive, got {F!r}")
    c_f = _num(storage["frame_level"], "frame_level", where)
    theta = _num(storage["theta"], "theta", where)
    tau = _num(storage["tau_n"], "tau_n", where)
    sig = [_num(v, "sigma", where) for v in storage["sigma"]]
    kap = [_num(v, "kappa", where) for v in storage["kappa"]]
    if not (0 < c_f < 1 and 0 <= theta < 0.5 and tau >= 0 and len(sig) == 4 and len(kap) == 3
            and min(sig + kap) >= 0):
        raise GainFileError(f"{where}: frame_level, theta or a multiplier is outside its range")
    h = 1.0 / F
    mats = lifted_matrices(K_c, K_e, p_d, R_d, h, d)
    if not h * float(np.linalg.eigvalsh(mats["K"])[-1]) < delay_constant(d):
        raise GainFileError(f"{where}: the loop is not stable at {F:g} Hz with {d} frame(s) of latency")
    P = np.asarray(storage["P"], float)
    if not d and P.size == 0:
        P = np.zeros((0, 0))  # d = 0: the storage is V itself
    if P.shape != ((mats["nz"], mats["nz"]) if d else (0, 0)) or not np.all(np.isfinite(P)) \
            or (d and np.any(P[:12, :12] != 0)):
        raise GainFileError(f"{where}: P must be a finite {mats['nz']} x {mats['nz']} matrix with a zero e-block")
    b = n_ratio_bound(c_f, p_d, R_d, po)
    if not (math.isfinite(b.ratio) and b.e_bound < 1):
        raise GainFileError(f"{where}: the bound of n is not finite at the frame level {c_f!r}")
    fb = frame_bounds(K_c, K_e, p_d, R_d, c_f, b.ratio, h)
    lo_L, lo_W = check_storage(mats, P, tau, sig, kap, theta, b.ratio, fb)
    if not (lo_L >= 0 and lo_W >= 0):
        raise GainFileError(f"{where}: the storage fails its eigenvalue check (least eigenvalues {lo_L:.3g}, "
                            f"{lo_W:.3g}; decrease {DELTA:g} a frame)")
    c_b = between_level(c_f, fb, b.ratio, mats)
    c_vis, _ = visibility_level(p_d, R_d, po, min_depth, focal_length, image_size)
    if not c_b <= c_vis:
        raise GainFileError(f"{where}: between frames V reaches {c_b:.4g}, above the visibility level {c_vis:.4g}")
    if not n_ratio_bound(c_b, p_d, R_d, po).e_bound < 1:
        raise GainFileError(f"{where}: J may lose its rank between frames (level {c_b:.4g})")
    return c_f * (1 - 2 * theta)


CAMERA_RECORD_KEYS = ("camera", "level", "storage", "status")
"""The keys of a gain file's camera record (field ``real_loop_camera``), every one checked on load."""
CAMERA_RECORD_STATUS = ("proven: from rest with V <= level the camera loop stays in view and converges; the "
                        "storage decreases every frame")
_CAMERA_KEYS = ("focal_length", "image_size", "min_depth", "features", "frame_rate", "delay")


def camera_roa_record(result):
    """The record a gain file carries of a proven region of the real loop on a camera (``roa --frame-rate``).

    Parameters
    ----------
    result : vfcert.sim.roa.analysis.RegionOfAttraction
        ``region_of_attraction(..., frame_rate=F, delay=D)`` with a proven level (``level_proven > 0``).

    Returns
    -------
    dict
        The camera (image, features, frame rate, latency), the level, the storage's numbers
        (:data:`STORAGE_KEYS`) and the status: what :func:`verify_camera_roa_record` re-derives.
    """
    if not result.level_proven > 0 or result.storage_camera is None:
        raise ValueError("no region proven on the camera: nothing to record")
    cam = result.camera
    return {"camera": {k: cam[k] for k in _CAMERA_KEYS}, "level": result.level_proven,
            "storage": {k: result.storage_camera[k] for k in STORAGE_KEYS}, "status": CAMERA_RECORD_STATUS}


def verify_camera_roa_record(record, K_c, K_e, p_d, R_d, where):
    """Re-derive a gain file's camera record from the gains, or refuse it (GainFileError, one line).

    Every key is accounted for: the keys are exactly :data:`CAMERA_RECORD_KEYS` (the camera's exactly its six,
    the storage's exactly :data:`STORAGE_KEYS`), the status is the one vfcert writes, the camera's frame rate
    and latency are the storage's, and the level is the one :func:`verify_camera_storage` proves from the
    stored storage and the gains (to 1e-9): the bounds, the visibility level and the rank recomputed, the LMI
    checked by its eigenvalues.

    Parameters
    ----------
    record : dict
    K_c, K_e : ndarray, shape (6, 6)
    p_d : ndarray, shape (3,)
    R_d : ndarray, shape (3, 3)
    where : str
        Named in the refusal.

    Returns
    -------
    float
        The proven level.
    """
    if not isinstance(record, dict) or set(record) != set(CAMERA_RECORD_KEYS):
        raise GainFileError(f"{where}: the camera record must have exactly the keys {', '.join(CAMERA_RECORD_KEYS)}")
    if record["status"] != CAMERA_RECORD_STATUS:
        raise GainFileError(f"{where}: status {record['status']!r} is not the one vfcert writes")
    cam, st = record["camera"], record["storage"]
    if not isinstance(cam, dict) or set(cam) != set(_CAMERA_KEYS):
        raise GainFileError(f"{where}: camera must have exactly the keys {', '.join(_CAMERA_KEYS)}")
    if not isinstance(st, dict) or set(st) != set(STORAGE_KEYS):
        raise GainFileError(f"{where}: storage must have exactly the keys {', '.join(STORAGE_KEYS)}")
    if cam["frame_rate"] != st["frame_rate"] or cam["delay"] != st["delay"]:
        raise GainFileError(f"{where}: the camera's frame rate and latency are not the storage's")
    lam = _num(cam["focal_length"], "camera.focal_length", where)
    z_min = _num(cam["min_depth"], "camera.min_depth", where)
    size = cam["image_size"]
    if size is not None:
        if not isinstance(size, list) or len(size) != 2:
            raise GainFileError(f"{where}: camera.image_size must be [width, height] or null")
        size = tuple(_num(v, "camera.image_size", where) for v in size)
    feats = cam["features"]
    if not (isinstance(feats, list) and 4 <= len(feats) <= _MAX_FEATURES
            and all(isinstance(f, list) and len(f) == 3 for f in feats)):
        raise GainFileError(f"{where}: camera.features must be 4 to {_MAX_FEATURES} points [x, y, z]")
    po = np.array([[_num(v, "camera.features", where) for v in f] for f in feats])
    if not (lam > 0 and z_min > 0 and (size is None or min(size) > 0)):
        raise GainFileError(f"{where}: the camera's focal length, least depth and image size must be positive")
    level = _num(record["level"], "level", where)
    proven = verify_camera_storage(st, K_c, K_e, p_d, R_d, po, lam, size, z_min, f"{where}: storage")
    if not math.isclose(level, proven, rel_tol=1e-9, abs_tol=1e-15):
        raise GainFileError(f"{where}: level {level!r} is not the level its storage proves ({proven:.10g})")
    return proven
