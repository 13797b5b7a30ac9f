"""Pinhole camera, image Jacobian and the measured estimation error (Section 3).

References
----------
.. [1] The paper, eqs. (22)-(24), (28)-(32); the corrected (31) is in docs/theory.rst *The closed loop*.
"""

import numpy as np

from vfcert.lie import hat

__all__ = ["grid_features", "feature_points_camera", "project", "image_jacobian",
           "measured_estimation_error"]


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


def image_jacobian(p_bar, R_bar, p_o, lam):
    """``J(p_bar, R_bar)`` of (30) with the corrected ``L_i`` of (31): -> (N, 2n, 6)."""
    pc = feature_points_camera(p_bar, R_bar, p_o)
    x, y, z = pc[..., 0], pc[..., 1], pc[..., 2]
    N, n = x.shape
    D = np.zeros((N, n, 2, 3))
    D[..., 0, 0] = D[..., 1, 1] = lam / z
    D[..., 0, 2] = -lam * x / z ** 2
    D[..., 1, 2] = -lam * y / z ** 2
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
