"""Pinhole camera, feature layout, image Jacobian and the measured estimation error (Section 3).

The one camera model of vfcert: the proofs in :mod:`vfcert.certify` and the simulator in
:mod:`vfcert.sim` both use it.

References
----------
.. [1] The paper, eqs. (22)-(24), (28)-(32); the corrected (31) is in docs/theory.rst *The closed loop*.
"""

import math

import numpy as np

from vfcert.errors import InvalidInputError
from vfcert.io import read_bounded
from vfcert.lie import hat, skew
from vfcert.validate import as_positive

__all__ = ["grid_features", "feature_points_camera", "project", "pinhole_entries", "pinhole_jacobian", "point_jacobian", "image_jacobian",
           "measured_estimation_error", "read_features", "read_layout_error", "check_camera",
           "MIN_TARGET_PX", "MAX_PIXELS"]

MIN_TARGET_PX = 10.0
"""The least extent of the target's image at the reference pose that vfcert takes [px]: a smaller one is a unit
mistake (a focal length in metres or millimetres), not a camera."""

MAX_PIXELS = 1e7
"""The largest focal length and image side vfcert takes [px]."""

FAR_DEPTH = 20.0
"""A reference depth beyond it [m], with a target too small to see, is named as a depth in millimetres."""


def grid_features(n_side=3, pitch=0.1):
    """Planar ``n_side x n_side`` grid in the object's x-y plane, centred (the default: the paper's Fig. 4 is not in its text)."""
    c = (np.arange(n_side) - (n_side - 1) / 2) * pitch
    X, Y = np.meshgrid(c, c, indexing="xy")
    return np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)


def feature_points_camera(p, R, p_o):
    """``p_ci = p + R p_oi`` (22): (N,3), (N,3,3), (n,3) -> (N, n, 3)."""
    return p[:, None, :] + np.einsum("nij,kj->nki", R, p_o)


def project(p_c, lam):
    """``f_i = lam / z_ci [x_ci; y_ci]`` (23): (N, n, 3) -> (N, 2n)."""
    f = lam * p_c[..., :2] / p_c[..., 2:3]
    return f.reshape(p_c.shape[0], -1)


def pinhole_jacobian(q, lam=1.0):
    """The derivative of the projection ``lam (x, y) / z`` (23) at camera-frame points ``q = (x, y, z)``.

    ``lam [I, -m] / z`` with ``m = (x, y) / z``: the one pinhole derivative of vfcert, used by
    :func:`image_jacobian` (the simulator, batched) and :func:`point_jacobian` (the proofs).

    Parameters
    ----------
    q : array_like, shape (..., 3)
        Points in the camera frame [m], real or complex (complex steps differentiate it).
    lam : float
        Focal length [px]; 1 gives it in units of the focal length.

    Returns
    -------
    ndarray, shape (..., 2, 3)
    """
    q = np.asarray(q)
    D = np.zeros(q.shape[:-1] + (2, 3), dtype=np.result_type(q, float))
    D[..., 0, 0], D[..., 0, 2], D[..., 1, 2] = pinhole_entries(q[..., 0], q[..., 1], q[..., 2], lam)
    D[..., 1, 1] = D[..., 0, 0]
    return D


def pinhole_entries(x, y, z, lam=1.0):
    """The entries of the pinhole derivative ``lam [I, -m] / z`` (23): ``(lam / z, -lam x / z^2, -lam y / z^2)``.

    Plain arithmetic on scalars or arrays, real or complex: :func:`pinhole_jacobian` evaluates it on arrays,
    and the compiled loop (:mod:`vfcert.sim.kernel`) compiles this same function, so that one function gives
    the pinhole derivative to the proofs and to both simulators.
    """
    return lam / z, -lam * x / (z * z), -lam * y / (z * z)


def point_jacobian(c, R, q, lam=1.0):
    """``J_i = lam Dpi(c) [I, -R hat(q)]`` (31): one feature ``q`` of the layout seen at camera-frame point ``c``.

    Complex-safe (the proofs differentiate it by complex steps); shape (2, 6).
    """
    return lam * pinhole_jacobian(c) @ np.hstack([np.eye(3), -R @ skew(q)])


def image_jacobian(p_bar, R_bar, p_o, lam):
    """``J(p_bar, R_bar)`` of (30) with the corrected ``L_i`` of (31): -> (N, 2n, 6)."""
    pc = feature_points_camera(p_bar, R_bar, p_o)
    N, n = pc.shape[:2]
    D = pinhole_jacobian(pc, lam)
    G = np.zeros((N, n, 3, 6))
    G[..., :3] = np.eye(3)
    G[..., 3:] = -np.einsum("nij,kjl->nkil", R_bar, hat(p_o))
    return np.einsum("nkij,nkjl->nkil", D, G).reshape(N, 2 * n, 6)


def measured_estimation_error(f, p_bar, R_bar, p_o, lam, with_cond=False):
    """``e_e = J^+(p_bar, R_bar)(f - f_bar)`` (32), optionally with J's condition number.

    The pseudo-inverse of the full-column-rank J is applied through the normal
    equations (6x6), which is exact here and much cheaper than an SVD; the
    condition number, when asked for, comes from the eigenvalues of ``J^T J``.

    Returns ``(e_e (N, 6), cond (N,) or None, z_bar_min (N,))``.
    """
    J = image_jacobian(p_bar, R_bar, p_o, lam)
    pc_bar = feature_points_camera(p_bar, R_bar, p_o)
    r = f - project(pc_bar, lam)
    JT = np.swapaxes(J, -1, -2)
    G = JT @ J
    ok = np.all(np.isfinite(G), axis=(1, 2)) & np.all(np.isfinite(r), axis=1)
    rows = np.flatnonzero(ok)
    e = np.full(r.shape[:1] + (6,), np.nan)
    cond = np.full(r.shape[0], np.inf)  # a row that is not finite has lost J: the run stops there
    if rows.size:
        rhs = JT[rows] @ r[rows][..., None]
        try:
            e[rows] = np.linalg.solve(G[rows], rhs)[..., 0]
        except np.linalg.LinAlgError:  # J lost rank somewhere: solve row by row, the singular ones stay NaN
            for j, i in enumerate(rows):
                try:
                    e[i] = np.linalg.solve(G[i], rhs[j])[:, 0]
                except np.linalg.LinAlgError:
                    pass
        if with_cond:
            w = np.linalg.eigvalsh(G[rows])
            cond[rows] = np.sqrt(w[:, -1] / np.maximum(w[:, 0], 1e-300))
    return e, cond if with_cond else None, pc_bar[..., 2].min(axis=1)


MAX_POINT_ROWS = 10_000
"""Most rows read from a feature or layout-error CSV (a target has tens of points)."""


def _read_point_rows(path, what, columns, expected=""):
    """The rows of three numbers of a CSV of points (``#`` lines are comments), as an (n, 3) array.

    ``expected`` (e.g. "9 rows, one per feature point") is named in the refusal, so that it says what to write."""
    from vfcert.readers import number_rows
    data = read_bounded(path, what)
    try:  # bounded, ASCII numbers only, a field as long as the file
        rows = number_rows(data, "", f"a {what}", error=InvalidInputError, max_rows=MAX_POINT_ROWS)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: every row must be three numbers {columns} [m]{expected} "
                                f"({str(exc).removeprefix(': ')})") from None
    if any(len(r) != 3 for r in rows):
        raise InvalidInputError(f"{path}: every row must be three numbers {columns} [m]{expected}")
    return np.array(rows, dtype=float).reshape(-1, 3)


def read_features(path):
    """A feature-layout CSV: one row ``x,y,z`` [m] per point of the target, in its own frame (``#`` lines are comments)."""
    arr = _read_point_rows(path, "feature file", "x,y,z", "; expected at least 4 rows, the target's points")
    if arr.ndim != 2 or arr.shape[0] < 4 or arr.shape[1] != 3 or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{path}: expected at least 4 rows of three finite numbers x,y,z [m] (the target's "
                                f"points in its frame), got shape {arr.shape}")
    if np.linalg.matrix_rank(arr - arr.mean(0), tol=1e-9) < 2:
        raise InvalidInputError(f"{path}: the points are collinear: the pose is not observable from them")
    return arr


def read_layout_error(path, n=None):
    """A layout-error CSV: one row dx,dy,dz [m] per feature point (n, default the 3x3 grid's 9; ``#`` lines are comments)."""
    n = grid_features().shape[0] if n is None else int(n)
    arr = _read_point_rows(path, "layout error file", "dx,dy,dz",
                           f"; expected {n} rows, one per feature point{' of the 3x3 grid' if n == 9 else ''}")
    if arr.shape != (n, 3) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{path}: expected {n} rows of three finite numbers dx,dy,dz [m] (one per feature "
                                f"point{' of the 3x3 grid' if n == 9 else ''}), got shape {arr.shape}")
    return arr


def check_camera(focal_length, image_size=None, features=None, p_d=None, R_d=None):
    """Refuse a focal length or an image size that no camera has, naming the likely mistake.

    Parameters
    ----------
    focal_length : float
        [px], from 1 to :data:`MAX_PIXELS`: below one pixel it reads as metres.
    image_size : (width, height) or None
        [px], each side from 1 to :data:`MAX_PIXELS`.
    features, p_d, R_d : array_like, optional
        The target's points in its frame [m] and the reference pose: with them, the target's image at the
        reference must span at least :data:`MIN_TARGET_PX` pixels (a smaller one is a focal length in the
        wrong unit) and, for a finite image, fit in it.

    Returns
    -------
    (float, tuple or None)
        The focal length and the image size as floats.
    """
    lam = as_positive(focal_length, "focal length [px]")
    if lam < 1.0:
        raise InvalidInputError(f"a focal length of {lam:g} px is less than one pixel: it reads as metres; give it "
                                "in pixels (the focal length over the pixel pitch, e.g. 8 mm / 0.01 mm = 800 px)")
    if lam > MAX_PIXELS:
        raise InvalidInputError(f"a focal length of {lam:g} px is beyond any camera's (at most {MAX_PIXELS:g} px)")
    if image_size is not None:
        try:
            size = tuple(float(v) for v in image_size)
        except (TypeError, ValueError):
            raise InvalidInputError(f"image size must be two numbers of pixels (width height), got {image_size!r}") \
                from None
        if len(size) != 2 or not all(math.isfinite(v) and 1.0 <= v <= MAX_PIXELS for v in size):
            raise InvalidInputError(f"image size must be two numbers of pixels (width height) from 1 to "
                                    f"{MAX_PIXELS:g}, got {image_size!r}")
        image_size = size
    if features is not None and p_d is not None:
        po = np.asarray(features, dtype=float)
        R = np.eye(3) if R_d is None else np.asarray(R_d, dtype=float)
        pts = project(feature_points_camera(np.asarray(p_d, dtype=float)[None], R[None], po), lam).reshape(-1, 2)
        extent = float(np.ptp(pts, axis=0).max())
        depth = float(np.asarray(p_d, dtype=float)[2])
        if extent < MIN_TARGET_PX:
            likely = (f"p_d's depth of {depth:g} m reads as millimetres (p_d is in metres, e.g. 0 0 1)"
                      if depth > FAR_DEPTH else "the focal length is in pixels (e.g. 800), not in metres or millimetres")
            raise InvalidInputError(f"with a focal length of {lam:g} px the target spans {extent:.3g} px in the image "
                                    f"at p_d (fewer than {MIN_TARGET_PX:g}): {likely}")
        if image_size is not None:
            need = np.ptp(pts, axis=0)
            if need[0] > image_size[0] or need[1] > image_size[1]:
                likely = (f"a focal length of {lam:g} px magnifies it beyond any lens for this image (the focal length "
                          "is in pixels, e.g. 800)" if lam > 20 * max(image_size) else
                          "the image size is in pixels (width height), e.g. 640 480")
                raise InvalidInputError(f"the target's image at p_d ({need[0]:.4g} x {need[1]:.4g} px) does not fit a "
                                        f"{image_size[0]:g} x {image_size[1]:g} px image: {likely}")
    return lam, image_size
