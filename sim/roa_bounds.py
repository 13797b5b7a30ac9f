"""What holds on a level set of Theorem 2's storage: the linearisation error, the features, J's rank.

The level set ``S_c = {V <= c}`` of the storage (42) lives in ``(e_c, e_e)``. With
``u = |R - I| = 2 sin(theta/2)`` (the spectral norm) the rotation storage is ``phi(R) = u^2/2``,
so ``V = (|p_ec|^2 + u_ec^2 + |p_ee|^2 + u_ee^2) / 2``: the four lengths lie in a ball of radius
``sqrt(2c)``. Every bound below follows from that, for every point of ``S_c`` (no sampling):

- **features**: the estimated point ``q_bar_i`` is within ``sqrt(2c) sqrt(1 + |p_oi|^2)`` of its
  place at the reference, the true point ``q_i`` within ``sqrt(2c) sqrt(2 (1 + |p_oi|^2))``
  (Cauchy-Schwarz); over a ball, "in the image" (``|x| <= t z``) and "at depth >= z_min" are
  linear in the point, so their worst case is a closed form;
- **rank**: ``J(g_bar) = J_0 (I + E) + F`` with F orthogonal to J_0's range, so
  ``sigma_min(J) >= sigma_min(J_0) (1 - |E|)``; ``|E| = |J_0^+ (J - J_0)|`` is bounded by its
  exact first order (directional derivatives of J at the reference) plus a closed-form bound of
  the second-order remainder from per-feature bounds of the pinhole projection;
- **the linearisation error**: ``n = J^+(g_bar) r`` exactly, with ``r_i = D_i v_i``,
  ``v_i = R_bar (sym R_ee - I) p_oi - (d_zi / z_i) d_i`` and ``d_i = p_ee + R_bar (R_ee - I) p_oi``
  (the projection's exact difference quotient); so
  ``|n| / |e_e| <= |J^+| |r| / |e_e|``, each factor bounded in closed form.

The bound on n is a norm bound: it does not see how the residual of the nine features avoids
the poorly observed tilt of the target, so it is far above the sampled supremum
(:func:`sampled_n_ratio`), which is a lower bound of the true one, not a proof.

References
----------
.. [1] The paper, eqs. (22)-(23), (25)-(26), (30)-(32), (42); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vfcert.lie import e_R, exp, phi
from .camera import feature_points_camera, image_jacobian, measured_estimation_error, project

__all__ = ["linearisation_error", "feature_radii", "visibility_level", "NBound", "n_ratio_bound",
           "sampled_n_ratio", "sample_level_set", "storage"]

_ALLOW = 1e-9  # relative allowance for floating-point rounding in the computed norms


def storage(p_ec, R_ec, p_ee, R_ee):
    """Theorem 2's storage (42): ``|p_ec|^2/2 + phi(R_ec) + |p_ee|^2/2 + phi(R_ee)``, batched."""
    return (0.5 * np.sum(np.square(p_ec), -1) + phi(R_ec) + 0.5 * np.sum(np.square(p_ee), -1) + phi(R_ee))


def linearisation_error(p_ec, w_ec, p_ee, w_ee, p_d, R_d, features, lam=800.0):
    """The exact ``n = e~_e - e_e`` of (32) at errors ``(p_ec, exp(w_ec))``, ``(p_ee, exp(w_ee))``.

    Parameters
    ----------
    p_ec, w_ec, p_ee, w_ee : array_like, shape (N, 3)
        Control and estimation errors: ``p_bar = p_d + p_ec``, ``R_bar = exp(w_ec) R_d``,
        ``p = p_bar + p_ee``, ``R = R_bar exp(w_ee)``.
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : array_like, shape (n, 3)
        The target's points in its own frame.
    lam : float
        Focal length [px] (n does not depend on it).

    Returns
    -------
    n, e_e : ndarray, shape (N, 6)
    """
    p_d, R_d = np.asarray(p_d, float), np.asarray(R_d, float)
    Rb = exp(np.asarray(w_ec, float)) @ R_d
    pb = p_d + np.asarray(p_ec, float)
    Ree = exp(np.asarray(w_ee, float))
    f = project(feature_points_camera(pb + p_ee, Rb @ Ree, features), lam)
    e_tilde, _, _ = measured_estimation_error(f, pb, Rb, features, lam)
    e_e = np.concatenate([np.asarray(p_ee, float), e_R(Ree)], -1)
    return e_tilde - e_e, e_e


def feature_radii(c, features):
    """Radii of the balls that hold every estimated and every true feature point on ``S_c``."""
    m = np.sqrt(1.0 + np.sum(np.square(features), 1))
    s = math.sqrt(2.0 * c)
    return s * m, s * math.sqrt(2.0) * m


def _admissible_radius(q0, t_x, t_y, z_min):
    """Per point: the largest ball radius around q0 inside the image pyramid and at depth >= z_min."""
    x, y, z = q0[:, 0], q0[:, 1], q0[:, 2]
    depth = z - z_min
    img = np.full_like(z, np.inf)
    if t_x is not None:
        img = np.minimum(img, (t_x * z - np.abs(x)) / math.sqrt(1 + t_x ** 2))
        img = np.minimum(img, (t_y * z - np.abs(y)) / math.sqrt(1 + t_y ** 2))
    return depth, img


def visibility_level(p_d, R_d, features, z_min, lam=800.0, image_size=None):
    """The largest level at which every true and estimated feature is in the image and deep enough.

    Parameters
    ----------
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : array_like, shape (n, 3)
    z_min : float
        Least depth [m].
    lam : float
        Focal length [px].
    image_size : (width, height) in px, optional
        The image, centred on the principal point; None: unbounded.

    Returns
    -------
    level : float
        0 when a feature is outside at the reference itself.
    binding : str
        ``"image"`` or ``"depth"``.
    """
    q0 = np.asarray(p_d, float) + features @ np.asarray(R_d, float).T
    t_x = t_y = None
    if image_size is not None:
        t_x, t_y = image_size[0] / (2 * lam), image_size[1] / (2 * lam)
    depth, img = _admissible_radius(q0, t_x, t_y, z_min)
    k = math.sqrt(2.0) * np.sqrt(1.0 + np.sum(np.square(features), 1))  # the true points' radius per sqrt(2c)
    levels = {"depth": float(np.min(np.maximum(depth, 0) / k) ** 2 / 2),
              "image": float(np.min(np.maximum(img, 0) / k) ** 2 / 2) if t_x is not None else math.inf}
    binding = min(levels, key=levels.get)
    return levels[binding] * (1 - _ALLOW), binding


def _point_bounds(q0, r):
    """Over the ball B(q0, r) of camera-frame points: least depth and sup of ``mu = sqrt(1 + |m|^2)``, m = (x, y)/z."""
    z_lo = q0[:, 2] - r
    m = (np.hypot(q0[:, 0], q0[:, 1]) + r) / np.where(z_lo > 0, z_lo, np.nan)
    return z_lo, np.sqrt(1 + m ** 2)


def _jacobian_derivatives(p_d, R_d, features):
    """``J_0 = J(p_d, R_d)`` and its six directional derivatives along ``(p_ec, w_ec)`` (complex step)."""
    J0 = image_jacobian(p_d[None], R_d[None], features, 1.0)[0]
    h = 1e-30
    out = []
    for k in range(6):
        d = np.zeros(6, complex)
        d[k] = 1j * h
        pb = p_d + d[:3]
        Rb = _exp_complex(d[3:]) @ R_d
        out.append(_jacobian_complex(pb, Rb, features).imag / h)
    return J0, out


def _exp_complex(w):
    """Rodrigues to first order in the (imaginary, tiny) step: exact for complex-step derivatives."""
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]], dtype=complex)
    return np.eye(3, dtype=complex) + W + 0.5 * W @ W


def _jacobian_complex(pb, Rb, po):
    pc = pb[None, :] + po @ Rb.T
    x, y, z = pc[:, 0], pc[:, 1], pc[:, 2]
    rows = []
    for i in range(po.shape[0]):
        D = np.array([[1 / z[i], 0, -x[i] / z[i] ** 2], [0, 1 / z[i], -y[i] / z[i] ** 2]])
        P = np.array([[0, -po[i, 2], po[i, 1]], [po[i, 2], 0, -po[i, 0]], [-po[i, 1], po[i, 0], 0]])
        G = np.hstack([np.eye(3), -Rb @ P])
        rows.append(D @ G)
    return np.vstack(rows)


@dataclass(frozen=True)
class NBound:
    """The proven bound of ``|n| / |e_e|`` on ``S_c`` and the constants behind it.

    Attributes
    ----------
    level : float
        c.
    ratio : float
        The bound of ``sup |n| / |e_e|`` on S_c (inf when a constant is unbounded).
    pinv_norm : float
        ``|J_0^+|`` at the reference (image in units of the focal length).
    e_bound : float
        The bound of ``|J_0^+ (J(g_bar) - J_0)|`` (J keeps its rank when it is < 1).
    residual : float
        The bound of ``|r| / |e_e|`` (the image residual of the linearisation).
    """

    level: float
    ratio: float
    pinv_norm: float
    e_bound: float
    residual: float

    def to_dict(self) -> dict:
        return {"level": self.level, "ratio": self.ratio, "pinv_norm": self.pinv_norm,
                "e_bound": self.e_bound, "residual": self.residual}


def n_ratio_bound(c, p_d, R_d, features, _derivs=None):
    """A proven upper bound of ``|n| / |e_e|`` over ``S_c`` (module docstring).

    Parameters
    ----------
    c : float
        The level, ``0 < c < 1``.
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : array_like, shape (n, 3)

    Returns
    -------
    NBound
        ``ratio`` is inf when a feature may reach the camera plane or J may lose its rank.

    References
    ----------
    .. [1] The paper, eqs. (30)-(32); docs/theory.rst *The real loop*.
    """
    p_d, R_d, po = np.asarray(p_d, float), np.asarray(R_d, float), np.asarray(features, float)
    J0, dJ = _derivs or _jacobian_derivatives(p_d, R_d, po)
    J0p = np.linalg.pinv(J0)
    pinv_norm = float(np.linalg.norm(J0p, 2)) * (1 + _ALLOW)
    s = math.sqrt(2.0 * c)
    if not s < math.sqrt(2.0):
        return NBound(c, math.inf, pinv_norm, math.inf, math.inf)
    theta_max = 2 * math.asin(s / 2)  # u = 2 sin(theta/2) <= s
    kappa = theta_max / s  # |w| <= kappa u
    po_n = np.sqrt(np.sum(np.square(po), 1))
    g = np.sqrt(1 + po_n ** 2)
    q0 = p_d + po @ R_d.T
    r_est, r_true = feature_radii(c, po)
    z_est, mu_est = _point_bounds(q0, r_est)
    z_true, _ = _point_bounds(q0, r_true)
    if not (np.all(z_est > 0) and np.all(z_true > 0)):
        return NBound(c, math.inf, pinv_norm, math.inf, math.inf)
    # |E|: exact first order, |sum_k d_k J0+ dJ_k| <= |d| sqrt(|sum_k A_k^T A_k|), plus the remainder
    A = [J0p @ d for d in dJ]
    first = s * kappa * math.sqrt(float(np.linalg.eigvalsh(sum(a.T @ a for a in A))[-1])) * (1 + _ALLOW)
    dp, dw = s, s * kappa  # |p_ec| <= s, |w_ec| <= kappa s
    v1 = dp + dw * po_n  # |q'| along the segment t -> (t p_ec, exp(t w_ec))
    v2 = dw ** 2 * po_n  # |q''|
    # |(D G)''| <= |D''| |G| + 2 |D'| |G'| + |D| |G''| with the pinhole's bounds over the ball
    D2 = 6 * mu_est * v1 ** 2 / z_est ** 3 + 2 * mu_est * v2 / z_est ** 2
    D1 = 2 * mu_est * v1 / z_est ** 2
    B = D2 * g + 2 * D1 * dw * po_n + (mu_est / z_est) * dw ** 2 * po_n
    second = pinv_norm * math.sqrt(float(np.sum((0.5 * B) ** 2)))
    e_bound = (first + second) * (1 + _ALLOW)
    if not e_bound < 1:
        return NBound(c, math.inf, pinv_norm, e_bound, math.inf)
    pinv_sup = pinv_norm / (1 - e_bound)
    # |v_i| <= rho_e^2 (|p_oi|/2 + (1 + |p_oi|^2)/z_i) with rho_e^2 = |p_ee|^2 + u_ee^2 <= 2c,
    # |e_e| >= sqrt(1 - u^2/4) rho_e (sin theta = u sqrt(1 - u^2/4)), |D_i| <= mu_i / z_bar_i
    per = (mu_est / z_est) * (po_n / 2 + g ** 2 / z_true)
    residual = s * math.sqrt(float(np.sum(per ** 2))) / math.sqrt(1 - s * s / 4) * (1 + _ALLOW)
    return NBound(c, pinv_sup * residual * (1 + _ALLOW), pinv_norm, e_bound, residual)


def sample_level_set(c, N, rng):
    """N points of ``S_c`` (uniform in the ball of the four lengths, random axes), as ``(p_ec, w_ec, p_ee, w_ee)``."""
    x = rng.normal(size=(N, 12))
    x /= np.linalg.norm(x, axis=1)[:, None]
    x *= rng.uniform(0, 1, size=(N, 1)) ** (1 / 12) * math.sqrt(2 * c)

    def rot(v):  # |v| is u = 2 sin(theta/2)
        u = np.linalg.norm(v, axis=1)
        th = 2 * np.arcsin(np.minimum(u / 2, 1.0))
        return v / np.maximum(u, 1e-300)[:, None] * th[:, None]
    return x[:, 0:3], rot(x[:, 3:6]), x[:, 6:9], rot(x[:, 9:12])


def sampled_n_ratio(c, p_d, R_d, features, samples=4000, seed=0, refine=8):
    """The largest ``|n| / |e_e|`` found on ``S_c``: a sampled supremum, a lower bound (not a proof).

    Samples the level set, then climbs from the ``refine`` best points by random local steps
    that stay in it.

    Returns
    -------
    ratio : float
    point : tuple of four ndarray, shape (3,)
        ``(p_ec, w_ec, p_ee, w_ee)`` where it was found.
    """
    rng = np.random.default_rng(seed)
    pts = sample_level_set(c, samples, rng)
    n, e = linearisation_error(*pts, p_d, R_d, features)
    r = np.linalg.norm(n, axis=1) / np.maximum(np.linalg.norm(e, axis=1), 1e-300)
    best = np.argsort(r)[-refine:]
    x = np.concatenate(pts, 1)[best]
    val = r[best]
    step = 0.3 * math.sqrt(2 * c)
    for _ in range(40):
        y = x + rng.normal(size=x.shape) * step
        V = storage(y[:, 0:3], exp(y[:, 3:6]), y[:, 6:9], exp(y[:, 9:12]))
        ok = V <= c
        n, e = linearisation_error(y[:, 0:3], y[:, 3:6], y[:, 6:9], y[:, 9:12], p_d, R_d, features)
        ry = np.linalg.norm(n, axis=1) / np.maximum(np.linalg.norm(e, axis=1), 1e-300)
        better = ok & (ry > val)
        x[better], val[better] = y[better], ry[better]
        step *= 0.9
    k = int(np.argmax(val))
    return float(val[k]), (x[k, 0:3], x[k, 3:6], x[k, 6:9], x[k, 9:12])

