"""The real loop's proven record of gains on a level: re-derived from the gains, for a design and for its gain file.

:func:`verify_real_loop` runs the proof of ``vfcert roa`` at one level of Theorem 2's storage
(the visibility and depth level, the rank of J and the proven bound ``rho(c)`` of ``|n| / |e_e|``,
the decay and local-gain conditions by eigenvalues at that rho);
:func:`verify_real_loop_record` re-derives a gain file's record with it. :class:`RealLoop` says
what a real-loop design is asked for (:mod:`vfcert.certify.design.realloop.design`).

References
----------
.. [1] The paper, eqs. (32), (42), (46)-(48); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vfcert.errors import InvalidInputError, SolverError
from vfcert.certify.model import E0, K
from vfcert.certify.noise import E_n

__all__ = ["RealLoop", "verify_real_loop", "level_of_radius", "level_radii", "DEFAULT_IMAGE_SIZE",
           "DEFAULT_MIN_DEPTH", "DEFAULT_FOCAL_LENGTH", "REAL_LOOP_STATUS", "FILE_KEYS", "file_record",
           "verify_real_loop_record"]

DEFAULT_IMAGE_SIZE = (640.0, 480.0)
"""The image [px] of the default camera (VGA, principal point at its centre), as ``vfcert roa``'s."""
DEFAULT_MIN_DEPTH = 0.1
"""Least depth of a feature point [m]."""
DEFAULT_FOCAL_LENGTH = 800.0
"""lambda [px]."""
REAL_LOOP_STATUS = ("proven: on {V <= level} V decreases, the features stay in view and J keeps its rank, and "
                    "int |e|^2 <= local_gamma^2 int |w|^2 + 2 V(0) while the state stays in it")

def level_radii(c):
    """The largest pure translation [mm] and pure rotation [deg] error of one pose inside ``S_c``.

    ``V = |p|^2 / 2`` for a translation and ``1 - cos(theta)`` for a rotation (42).
    """
    return 1000 * math.sqrt(2 * c), math.degrees(math.acos(max(1 - c, -1.0)))


def level_of_radius(mm, deg):
    """The least level ``c`` whose ``S_c`` holds the pure translation ``mm`` [mm] and the pure rotation ``deg`` [deg].

    The inverse of :func:`level_radii`: ``c = max((mm / 1000)^2 / 2, 1 - cos(deg))``.
    """
    for v, what in ((mm, "translation [mm]"), (deg, "rotation [deg]")):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v) \
                or v < 0:
            raise InvalidInputError(f"the required {what} must be a finite number >= 0, got {v!r}")
    if not mm > 0 and not deg > 0:
        raise InvalidInputError("the required region is empty: give a translation [mm] or a rotation [deg] > 0")
    if mm >= 1000.0 * math.sqrt(2.0):  # (mm / 1000)^2 / 2 >= 1 (and 1e300 mm squared is no float)
        raise InvalidInputError(f"a translation of {mm:g} mm is beyond every level below 1 ({1000 * math.sqrt(2):.0f} "
                                "mm): the proof holds for levels below 1 only")
    if deg >= 90:
        raise InvalidInputError(f"a rotation of {deg:g} deg is beyond every level below 1 (90 deg): the proof holds "
                                "for rotations below 90 deg only")
    return max((mm / 1000.0) ** 2 / 2, 1 - math.cos(math.radians(deg)))


@dataclass(frozen=True)
class RealLoop:
    """What a real-loop design is asked for, and the camera it is proven for.

    Exactly one of ``level``, ``radius`` and ``target_gamma``.

    Attributes
    ----------
    level : float, optional
        The required level c of Theorem 2's storage, ``0 < c < 1``.
    radius : (float, float), optional
        The pure translation [mm] and rotation [deg] the required level must contain.
    target_gamma : float, optional
        G: the gains with the largest proven level on which the local gamma is <= G.
    focal_length : float
        lambda [px].
    image_size : (float, float) or None
        The image [px], centred on the principal point; None: unbounded.
    min_depth : float
        Least depth of a feature point [m].
    features : array_like (n, 3), optional
        The target's points in its frame (default the 3 x 3 grid of pitch 0.1 m).
    """

    level: float | None = None
    radius: tuple | None = None
    target_gamma: float | None = None
    focal_length: float = DEFAULT_FOCAL_LENGTH
    image_size: tuple | None = DEFAULT_IMAGE_SIZE
    min_depth: float = DEFAULT_MIN_DEPTH
    features: Any = None

    @classmethod
    def coerce(cls, spec) -> "RealLoop":
        """A :class:`RealLoop` from itself or a dict of its fields (unknown keys refused)."""
        if isinstance(spec, cls):
            return spec
        if isinstance(spec, dict):
            unknown = set(spec) - set(cls.__dataclass_fields__)
            if unknown:
                raise InvalidInputError(f"real_loop: unknown keys {', '.join(sorted(unknown))}; known: "
                                        f"{', '.join(cls.__dataclass_fields__)}")
            return cls(**spec)
        raise InvalidInputError(f"real_loop must be a vfcert RealLoop or a dict of its fields, got "
                                f"{type(spec).__name__}")

    def mode(self):
        """``"level"``, ``"radius"`` or ``"target_gamma"``: the one that is given."""
        given = [n for n in ("level", "radius", "target_gamma") if getattr(self, n) is not None]
        if len(given) != 1:
            raise InvalidInputError("a real-loop design takes exactly one of a level (--level C), a radius "
                                    "(--radius MM DEG) or a target (--target-gamma G)")
        return given[0]

@dataclass(frozen=True)
class _Camera:
    lam: float
    size: tuple | None
    z_min: float
    po: np.ndarray

    def record(self):
        return {"focal_length": self.lam, "image_size": list(self.size) if self.size else None,
                "min_depth": self.z_min, "features": self.po.tolist()}


def _camera(spec, p_d, R_d):
    from vfcert.camera import check_camera, grid_features
    from vfcert.validate import as_positive
    lam, size = check_camera(spec.focal_length, spec.image_size)
    z_min = as_positive(spec.min_depth, "least depth [m]")
    po = grid_features() if spec.features is None else np.asarray(spec.features, dtype=float)
    if po.ndim != 2 or po.shape[1] != 3 or po.shape[0] < 4 or not np.all(np.isfinite(po)):
        raise InvalidInputError(f"features must be a finite (n, 3) array of the target's points with n >= 4, "
                                f"got shape {po.shape}")
    check_camera(lam, size, po, p_d, R_d)
    return _Camera(lam, size, z_min, po)

def verify_real_loop(K_c, K_e, p_d, R_d, camera, level, tau_hint=None):
    """The real-loop record of gains on a level, re-derived from the gains by the proof of ``vfcert roa``.

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
        ``K_e = diag(K_ep, k I3)``.
    p_d : ndarray, shape (3,)
    R_d : ndarray, shape (3, 3)
    camera : dict
        ``focal_length``, ``image_size``, ``min_depth``, ``features``.
    level : float
    tau_hint : float, optional
        A multiplier to try beside the log grid of :func:`vfcert.certify.realloop.lmi.local_gamma`
        (the SDP's: near the edge of feasibility gamma(tau) is finite on a narrow interval only);
        whichever gives the smaller gamma is checked by eigenvalues like the other.

    Returns
    -------
    dict
        ``level``, the radii, ``rho`` (the proven bound at the level) with ``n_bound``, ``rho_star``,
        the decay condition's multiplier and least eigenvalue at rho, the local gamma with its
        multiplier and the local-gain matrix's least eigenvalue there, the visibility level and
        what binds it, the camera and the status.

    Raises
    ------
    InvalidInputError
        When the level is outside the visibility level or the bound is not finite there.
    SolverError
        When the gains fail the decay or the local-gain condition at the level (nothing certified).
    """
    from vfcert.certify.checks import classify_invariance
    from vfcert.certify.realloop.lmi import (_best_tau, _gamma_at, decay_matrix, local_gain_matrix, local_gamma,
                                             rho_max)
    from vfcert.certify.realloop.proof import n_ratio_bound, visibility_level
    if classify_invariance(K_e)[0] != "exact":
        raise InvalidInputError("the real loop is proven for K_e = diag(K_ep, k I3) only")
    po = np.asarray(camera["features"], dtype=float)
    size = None if camera["image_size"] is None else tuple(camera["image_size"])
    c_vis, vis_binding = visibility_level(p_d, R_d, po, camera["min_depth"], camera["focal_length"], size)
    if not 0 < level <= c_vis:
        raise InvalidInputError(f"level {level:.6g} is outside the visibility level {c_vis:.6g} of this camera")
    b = n_ratio_bound(level, p_d, R_d, po)
    if not (math.isfinite(b.ratio) and b.e_bound < 1):
        raise InvalidInputError(f"the bound of |n|/|e_e| is not finite at level {level:.6g}")
    K_mat, En = K(K_c, K_e, p_d, R_d), E_n(K_e)
    rho_star, _ = rho_max(K_mat, En)
    tau, _ = _best_tau(K_mat, En, b.ratio)
    decay_min = float(np.linalg.eigvalsh(decay_matrix(K_mat, En, b.ratio, tau))[0])
    if not decay_min > 0:
        raise SolverError(f"the gains fail the decay condition at rho = {b.ratio:.6g} (least eigenvalue "
                          f"{decay_min:.3g}): nothing certified")
    with np.errstate(invalid="ignore"):  # the bounded search meets inf where no tau gives a finite gamma
        g, g_tau = local_gamma(K_mat, E0(), En, b.ratio)
    if tau_hint is not None and tau_hint > 0:
        g_h = _gamma_at(K_mat, E0(), En, b.ratio, float(tau_hint))
        if math.isfinite(g_h) and (g is None or g_h < g):
            g, g_tau = g_h, float(tau_hint)
            for _ in range(60):  # rounded up until the full matrix passes its eigenvalue check
                if np.linalg.eigvalsh(local_gain_matrix(K_mat, E0(), En, b.ratio, g_tau, g))[0] >= 0:
                    break
                g = g * (1 + 1e-9) + 1e-12
    if g is None:
        raise SolverError(f"the gains have no finite local gamma at rho = {b.ratio:.6g}: nothing certified")
    g_min = float(np.linalg.eigvalsh(local_gain_matrix(K_mat, E0(), En, b.ratio, g_tau, g))[0])
    if not g_min >= 0:
        raise SolverError("the local-gain condition fails its eigenvalue check: nothing certified")
    mm, deg = level_radii(level)
    return {"level": float(level), "radius_translation_mm": mm, "radius_rotation_deg": deg, "rho": b.ratio,
            "n_bound": b.to_dict(), "rho_star": rho_star, "decay_tau": tau, "decay_min_eigenvalue": decay_min,
            "local_gamma": g, "local_gamma_tau": g_tau, "local_gain_min_eigenvalue": g_min,
            "visibility_level": c_vis, "visibility_binding": vis_binding,
            "camera": {k: camera[k] for k in ("focal_length", "image_size", "min_depth", "features")},
            "status": REAL_LOOP_STATUS}

FILE_KEYS = ("mode", "required", "binding", "level", "radius_translation_mm", "radius_rotation_deg", "rho", "n_bound",
             "rho_star", "decay_tau", "decay_min_eigenvalue", "local_gamma", "local_gamma_tau",
             "local_gain_min_eigenvalue", "visibility_level", "visibility_binding", "camera", "status")
"""The keys of the real-loop record a gain file's ``design`` carries (the SDP's own gamma is not among them)."""


def file_record(record):
    """The record a gain file keeps: the keys of :data:`FILE_KEYS`; re-derived by :func:`verify_real_loop_record`."""
    return {k: record[k] for k in FILE_KEYS}


def _same(a, b):
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-15)


def verify_real_loop_record(record, K_c, K_e, p_d, R_d, where):
    """Re-derive a gain file's real-loop design record from the gains, or refuse it (GainFileError).

    The camera is closed (the keys of ``vfcert roa``'s); every number is recomputed by
    :func:`verify_real_loop` at the recorded level (with the recorded multiplier tried beside the
    grid, as when it was written) and must agree to 1e-9; the asked region must be the level
    (or lie inside it), a target must be met, and the binding must be what binds.

    Parameters
    ----------
    record : dict
    K_c, K_e : ndarray, shape (6, 6)
    p_d : ndarray, shape (3,)
    R_d : ndarray (3, 3) or None
    where : str
        Named in the error.
    """
    from vfcert.certify.realloop.proof import _number  # the files' one number check
    from vfcert.errors import GainFileError, VfcertError
    if not isinstance(record, dict) or set(record) != set(FILE_KEYS):
        raise GainFileError(f"{where}: the real-loop record must have exactly the keys {', '.join(FILE_KEYS)}")
    if record["status"] != REAL_LOOP_STATUS:
        raise GainFileError(f"{where}: status {record['status']!r} is not the one vfcert writes")
    cam = record["camera"]
    keys = ("focal_length", "image_size", "min_depth", "features")
    if not isinstance(cam, dict) or set(cam) != set(keys):
        raise GainFileError(f"{where}: camera must have exactly the keys {', '.join(keys)}")
    size = cam["image_size"]
    if size is not None and not (isinstance(size, list) and len(size) == 2):
        raise GainFileError(f"{where}: camera.image_size must be [width, height] or null")
    feats = cam["features"]
    if not (isinstance(feats, list) and 4 <= len(feats) <= 1000 and all(isinstance(f, list) and len(f) == 3
                                                                         for f in feats)):
        raise GainFileError(f"{where}: camera.features must be 4 to 1000 points [x, y, z]")
    spec = {"focal_length": _number(cam["focal_length"], f"{where}: camera.focal_length"),
            "min_depth": _number(cam["min_depth"], f"{where}: camera.min_depth"),
            "image_size": None if size is None else [_number(v, f"{where}: camera.image_size") for v in size],
            "features": [[_number(v, f"{where}: camera.features", positive=False) for v in f] for f in feats]}
    level = _number(record["level"], f"{where}: level")
    R_d = np.eye(3) if R_d is None else np.asarray(R_d, dtype=float)
    tau_hint = _number(record["local_gamma_tau"], f"{where}: local_gamma_tau")
    try:
        _camera(RealLoop(level=level, focal_length=spec["focal_length"], min_depth=spec["min_depth"],
                         image_size=None if size is None else tuple(spec["image_size"]),
                         features=np.array(spec["features"])), p_d, R_d)
        fresh = verify_real_loop(K_c, K_e, p_d, R_d, spec, level, tau_hint)
    except VfcertError as exc:
        raise GainFileError(f"{where}: the real loop does not re-verify: {exc}") from None
    for k in ("radius_translation_mm", "radius_rotation_deg", "rho", "rho_star", "decay_tau", "decay_min_eigenvalue",
              "local_gamma", "local_gamma_tau", "local_gain_min_eigenvalue", "visibility_level"):
        v = record[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _same(float(v), fresh[k]):
            raise GainFileError(f"{where}: {k} {v!r} is not that of the gains at this level ({fresh[k]:.10g})")
    nb = record["n_bound"]
    if not isinstance(nb, dict) or set(nb) != set(fresh["n_bound"]) or any(
            isinstance(nb[k], bool) or not isinstance(nb[k], (int, float)) or not _same(float(nb[k]), v)
            for k, v in fresh["n_bound"].items()):
        raise GainFileError(f"{where}: n_bound is not the proven bound at this level")
    if record["visibility_binding"] != fresh["visibility_binding"]:
        raise GainFileError(f"{where}: visibility_binding {record['visibility_binding']!r} is not what binds the "
                            f"camera's level ({fresh['visibility_binding']!r})")
    mode, req = record["mode"], record["required"]
    if mode not in ("level", "radius", "target_gamma") or not isinstance(req, dict):
        raise GainFileError(f"{where}: mode must be level, radius or target_gamma, with its required region")
    if mode == "level":
        ok = set(req) == {"level"} and req["level"] == level and record["binding"] == "required level"
    elif mode == "radius":
        ok = (set(req) == {"radius_mm", "radius_deg", "level"} and record["binding"] == "required level"
              and all(isinstance(req[k], (int, float)) and not isinstance(req[k], bool) for k in req)
              and req["level"] == level and _same(level_of_radius(req["radius_mm"], req["radius_deg"]), level))
    else:
        G = req.get("target_gamma") if set(req) == {"target_gamma"} else None
        at_vis = _same(level, fresh["visibility_level"])
        ok = (isinstance(G, (int, float)) and not isinstance(G, bool) and fresh["local_gamma"] <= G
              and record["binding"] == (fresh["visibility_binding"] if at_vis else "gamma"))
    if not ok:
        raise GainFileError(f"{where}: the required region, the target or the binding ({record['binding']!r}) is not "
                            f"that of the level {level!r}")
