"""What is proven on a level set of Theorem 2's storage: the linearisation error, the features, J's rank.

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

That bound on n is a norm bound: it does not see how the residual of the features avoids the
poorly observed tilt of the target, so it is far above the sampled supremum
(:func:`vfcert.sim.roa.sampled.sampled_n_ratio`, a lower bound of the true one, not a proof).
:func:`n_ratio_bound` returns the smaller of it and the structured bound of
:mod:`vfcert.certify.realloop.structured`, which follows the residual's direction (about 80 times
smaller at small levels for the paper's grid).

References
----------
.. [1] The paper, eqs. (22)-(23), (25)-(26), (30)-(32), (42); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from vfcert.camera import point_jacobian
from vfcert.certify.realloop.rank import (_ALLOW, complex_step_estimates, feature_lengths, fourth_order_rest,
                                          third_order_rest)
from vfcert.certify.realloop.structured import _least, reference_forms, structured_ratio

__all__ = ["feature_radii", "visibility_level", "NBound", "n_ratio_bound", "roa_record", "verify_roa_record",
           "binding_above", "RECORD_KEYS", "RECORD_STATUS"]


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


def _jacobian(pb, Rb, po):
    """The image Jacobian (30) at the pose ``(pb, Rb)``, in units of the focal length, complex-safe."""
    return np.vstack([point_jacobian(pb + Rb @ q, Rb, q) for q in po])


def _jacobian_derivatives(p_d, R_d, features):
    """``J_0 = J(p_d, R_d)``, its six directional derivatives along ``(p_ec, w_ec)`` (complex step)
    and the structured bound's reference forms (:func:`vfcert.certify.realloop.structured.reference_forms`).

    Cached per pose and layout (the forms' SDP certificates take about a second).
    """
    p_d, R_d, features = (np.ascontiguousarray(a, dtype=float) for a in (p_d, R_d, features))
    key = (p_d.tobytes(), R_d.tobytes(), features.shape, features.tobytes())
    if key not in _REFERENCE_CACHE:
        if len(_REFERENCE_CACHE) >= 64:
            _REFERENCE_CACHE.pop(next(iter(_REFERENCE_CACHE)))
        _REFERENCE_CACHE[key] = _reference(p_d, R_d, features)
    return _REFERENCE_CACHE[key]


_REFERENCE_CACHE: dict = {}


def _reference(p_d, R_d, features):
    """What :func:`_jacobian_derivatives` caches."""
    J0 = _jacobian(p_d, R_d, features)
    out = [_jacobian(pb, Rb, features).imag / h for pb, Rb, _, h in complex_step_estimates(p_d, R_d, features)]
    forms = reference_forms(J0, out, p_d, R_d, features)
    for a in (J0, *out):
        a.setflags(write=False)  # shared through the cache
    return J0, tuple(out), forms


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
    norm_ratio : float
        The norm bound ``|J^+| |r| / |e_e|``.
    structured_ratio : float
        The structured bound (:mod:`vfcert.certify.realloop.structured`); ``ratio`` is the smaller.
    quadratic : float
        The bound of ``sup |J_0^+ D_0 q^0(x)| / |x|^2``, the structured bound's leading constant.
    """

    level: float
    ratio: float
    pinv_norm: float
    e_bound: float
    residual: float
    norm_ratio: float = math.inf
    structured_ratio: float = math.inf
    quadratic: float = math.inf

    def to_dict(self) -> dict:
        return asdict(self)  # every field is a float: the record's n_bound, key for key


def n_ratio_bound(c, p_d, R_d, features, _derivs=None):
    """A proven upper bound of ``|n| / |e_e|`` over ``S_c``: the smaller of the norm and structured bounds.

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
    return _n_ratio_parts(c, p_d, R_d, features, _derivs)[0]


def _n_ratio_parts(c, p_d, R_d, features, _derivs=None):
    """:func:`n_ratio_bound` and the structured bound's two terms and constants (a dict; empty when inf)."""
    p_d, R_d, po = np.asarray(p_d, float), np.asarray(R_d, float), np.asarray(features, float)
    J0, dJ, forms = _derivs or _jacobian_derivatives(p_d, R_d, po)
    J0p = np.linalg.pinv(J0)
    pinv_norm = float(np.linalg.norm(J0p, 2)) * (1 + _ALLOW)
    s = math.sqrt(2.0 * c)
    if not s < math.sqrt(2.0):
        return NBound(c, math.inf, pinv_norm, math.inf, math.inf), {}
    theta_max = 2 * math.asin(s / 2)  # u = 2 sin(theta/2) <= s
    kappa = theta_max / s  # |w| <= kappa u
    po_n, g = feature_lengths(po)
    q0 = p_d + po @ R_d.T
    r_est, r_true = feature_radii(c, po)
    z_est, mu_est = _point_bounds(q0, r_est)
    z_true, _ = _point_bounds(q0, r_true)
    if not (np.all(z_est > 0) and np.all(z_true > 0)):
        return NBound(c, math.inf, pinv_norm, math.inf, math.inf), {}
    # |E|: exact first order, |sum_k d_k J0+ dJ_k| <= |d| forms.first_order (|d| <= kappa s), plus the remainder
    first = s * kappa * forms.first_order
    dp, dw = s, s * kappa  # |p_ec| <= s, |w_ec| <= kappa s
    v1 = dp + dw * po_n  # |q'| along the segment t -> (t p_ec, exp(t w_ec))
    v2 = dw ** 2 * po_n  # |q''|
    # |(D G)''| <= |D''| |G| + 2 |D'| |G'| + |D| |G''| with the pinhole's bounds over the ball
    D2 = 6 * mu_est * v1 ** 2 / z_est ** 3 + 2 * mu_est * v2 / z_est ** 2
    D1 = 2 * mu_est * v1 / z_est ** 2
    B = D2 * g + 2 * D1 * dw * po_n + (mu_est / z_est) * dw ** 2 * po_n
    jac_remainder = math.sqrt(float(np.sum((0.5 * B) ** 2)))  # |J - J0 - first order|
    second = pinv_norm * jac_remainder
    # or the exact second order (a lift) and a third-order rest: only the rest meets |J0^+|
    rest = math.sqrt(float(np.sum(third_order_rest(s, kappa, po, z_est, mu_est) ** 2)))
    # or the exact third order too (a lift) and a fourth-order rest
    rest4 = math.sqrt(float(np.sum(fourth_order_rest(s, kappa, po, z_est, mu_est) ** 2)))
    e_alts = [(first / s, second / s ** 2 * (1 + _ALLOW)),
              (first / s, forms.second_order * kappa ** 2, pinv_norm * rest / s ** 3 * (1 + _ALLOW)),
              (first / s, forms.second_order * kappa ** 2, forms.third_order * kappa ** 3,
               pinv_norm * rest4 / s ** 4 * (1 + _ALLOW))]
    f_alts = [(kappa * forms.perp_first_order, jac_remainder / s ** 2 * (1 + _ALLOW)),
              (kappa * forms.perp_first_order, forms.second_order_perp * kappa ** 2, rest / s ** 3),
              (kappa * forms.perp_first_order, forms.second_order_perp * kappa ** 2, forms.third_order_perp * kappa ** 3,
               rest4 / s ** 4)]
    e_bound = float(_least(e_alts, s)) * (1 + _ALLOW)
    if not e_bound < 1:
        return NBound(c, math.inf, pinv_norm, e_bound, math.inf), {}
    pinv_sup = pinv_norm / (1 - e_bound)
    # |v_i| <= rho_e^2 (|p_oi|/2 + (1 + |p_oi|^2)/z_i) with rho_e^2 = |p_ee|^2 + u_ee^2 <= 2c,
    # |e_e| >= sqrt(1 - u^2/4) rho_e (sin theta = u sqrt(1 - u^2/4)), |D_i| <= mu_i / z_bar_i
    per = (mu_est / z_est) * (po_n / 2 + g ** 2 / z_true)
    residual = s * math.sqrt(float(np.sum(per ** 2))) / math.sqrt(1 - s * s / 4) * (1 + _ALLOW)
    norm = pinv_sup * residual * (1 + _ALLOW)
    # the structured bound: |E| and |F| as polynomials in s_eta (each remainder scales with its order)
    structured, parts = structured_ratio(s, forms, pinv_norm, e_alts, f_alts, po, q0[:, 2],
                                         (z_est, mu_est, z_true))
    return NBound(c, min(norm, structured), pinv_norm, e_bound, residual, norm, structured, forms.quadratic), parts


def binding_above(level, c_vis, rho_star, p_d, R_d, features, _derivs=None):
    """What fails 1 % above a level below the visibility level: ``"rank"``, ``"depth"`` or ``"n"``.

    None when nothing fails there: the level is not the largest the bound proves.
    """
    above = n_ratio_bound(min(level * 1.01, c_vis), p_d, R_d, features, _derivs)
    return ("rank" if not above.e_bound < 1 else "depth" if not math.isfinite(above.ratio)
            else "n" if above.ratio > rho_star else None)


RECORD_KEYS = ("camera", "level", "rho", "rho_star", "tau", "binding", "n_bound", "visibility_level", "status")
RECORD_STATUS = "proven: V decreases on {V <= level}, the features stay in view and J keeps its rank"
_CAMERA_KEYS = ("focal_length", "image_size", "min_depth", "features")
_MAX_FEATURES = 1000


def roa_record(result):
    """The region-of-attraction record a gain file carries: the camera, the level, rho and the bound's constants.

    Parameters
    ----------
    result : vfcert.sim.roa.analysis.RegionOfAttraction
        A certified region (``level_proven > 0``).

    Returns
    -------
    dict
        Every number of it re-derived from the gains by :func:`verify_roa_record`.
    """
    if not result.level_proven > 0:
        raise ValueError("no region certified: nothing to record")
    cam = result.camera
    return {"camera": {k: cam[k] for k in _CAMERA_KEYS}, "level": result.level_proven,
            "rho": result.proof["n_bound"]["ratio"], "rho_star": result.rho_star, "tau": result.proof["tau"],
            "binding": result.binding, "n_bound": dict(result.proof["n_bound"]),
            "visibility_level": result.proof["visibility_level"], "status": RECORD_STATUS}


def _number(x, where, positive=True):
    from vfcert.errors import GainFileError
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or (positive and not x > 0):
        raise GainFileError(f"{where} must be a finite {'positive ' if positive else ''}number, got {x!r}")
    return float(x)


def _same(a, b):
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-15)


def verify_roa_record(record, K_c, K_e, p_d, R_d, where):
    """Re-derive a gain file's region-of-attraction record from the gains, or refuse it (GainFileError).

    Every key is accounted for: the camera (closed), the level's proven bound of ``|n|/|e_e|`` and
    its constants (recomputed, equal to 1e-9), rho (the bound, which must not exceed rho*), rho*
    (recomputed), the multiplier (the decay condition's eigenvalues at it must be positive),
    the visibility level (recomputed; the level must not exceed it), the binding constraint
    and the status, exactly as the writer writes them.

    Parameters
    ----------
    record : dict
    K_c, K_e : ndarray, shape (6, 6)
    p_d : ndarray, shape (3,)
    R_d : ndarray, shape (3, 3)
    where : str
        Named in the error.
    """
    from vfcert.errors import GainFileError
    from vfcert.certify.checks import classify_invariance
    from vfcert.certify.model import K
    from vfcert.certify.noise import E_n
    from vfcert.certify.realloop.lmi import decay_matrix, rho_max
    if not isinstance(record, dict) or set(record) != set(RECORD_KEYS):
        raise GainFileError(f"{where}: the region-of-attraction record must have exactly the keys "
                            f"{', '.join(RECORD_KEYS)}")
    if record["status"] != RECORD_STATUS:
        raise GainFileError(f"{where}: status {record['status']!r} is not the one vfcert writes ({RECORD_STATUS!r})")
    cam = record["camera"]
    if not isinstance(cam, dict) or set(cam) != set(_CAMERA_KEYS):
        raise GainFileError(f"{where}: camera must have exactly the keys {', '.join(_CAMERA_KEYS)}")
    lam = _number(cam["focal_length"], f"{where}: camera.focal_length")
    z_min = _number(cam["min_depth"], f"{where}: camera.min_depth")
    size = cam["image_size"]
    if size is not None:
        if not isinstance(size, list) or len(size) != 2:
            raise GainFileError(f"{where}: camera.image_size must be [width, height] or null")
        size = tuple(_number(v, f"{where}: camera.image_size") for v in size)
    feats = cam["features"]
    if not (isinstance(feats, list) and 4 <= len(feats) <= _MAX_FEATURES
            and all(isinstance(f, list) and len(f) == 3 for f in feats)):
        raise GainFileError(f"{where}: camera.features must be 4 to {_MAX_FEATURES} points [x, y, z]")
    po = np.array([[_number(v, f"{where}: camera.features", positive=False) for v in f] for f in feats])
    if classify_invariance(K_e)[0] != "exact":
        raise GainFileError(f"{where}: a region of attraction is certified for K_e = diag(K_ep, k I3) only")
    level = _number(record["level"], f"{where}: level")
    if not level < 1:
        raise GainFileError(f"{where}: level must be below 1, got {level!r}")
    K_mat, En = K(K_c, K_e, p_d, R_d), E_n(K_e)
    rho_star, _ = rho_max(K_mat, En)
    if not _same(_number(record["rho_star"], f"{where}: rho_star"), rho_star):
        raise GainFileError(f"{where}: rho_star {record['rho_star']!r} is not that of the gains ({rho_star:.10g})")
    c_vis, c_vis_binding = visibility_level(p_d, R_d, po, z_min, lam, size)
    if not _same(_number(record["visibility_level"], f"{where}: visibility_level"), c_vis):
        raise GainFileError(f"{where}: visibility_level {record['visibility_level']!r} is not that of the camera "
                            f"({c_vis:.10g})")
    if level > c_vis:
        raise GainFileError(f"{where}: level {level!r} is above the camera's visibility level {c_vis:.10g}")
    b = n_ratio_bound(level, p_d, R_d, po)
    nb = record["n_bound"]
    if not isinstance(nb, dict) or set(nb) != set(b.to_dict()):
        raise GainFileError(f"{where}: n_bound must have exactly the keys {', '.join(b.to_dict())}")
    for k, v in b.to_dict().items():
        if not _same(_number(nb[k], f"{where}: n_bound.{k}"), v):
            raise GainFileError(f"{where}: n_bound.{k} {nb[k]!r} is not the bound at this level ({v:.10g})")
    rho = _number(record["rho"], f"{where}: rho")
    if not _same(rho, b.ratio):  # each comparison its own message: which one failed
        raise GainFileError(f"{where}: rho {rho!r} is not the proven bound of |n|/|e_e| at this level "
                            f"({b.ratio:.10g})")
    if not rho <= rho_star:
        raise GainFileError(f"{where}: rho {rho!r} exceeds rho* {rho_star:.10g} (the largest sector bound with "
                            "decay)")
    if not b.e_bound < 1:
        raise GainFileError(f"{where}: the level's bound on |J0^+ (J - J0)| is {b.e_bound:.10g}, not below 1 (J's "
                            "rank is not proven)")
    tau = _number(record["tau"], f"{where}: tau")
    if not np.linalg.eigvalsh(decay_matrix(K_mat, En, rho, tau))[0] > 0:
        raise GainFileError(f"{where}: the decay condition fails its eigenvalue check at rho {rho!r}, tau {tau!r}")
    if _same(level, c_vis):
        binding = c_vis_binding
    else:  # the level is the proven one: 1 % above it the bound no longer holds
        binding = binding_above(level, c_vis, rho_star, p_d, R_d, po)
        if binding is None:
            raise GainFileError(f"{where}: level {level!r} is not the proven level of these gains and this camera "
                                "(the bound still holds 1 % above it); re-create the record with vfcert roa")
    if record["binding"] != binding:
        raise GainFileError(f"{where}: binding {record['binding']!r} is not what binds at this level ({binding!r})")
