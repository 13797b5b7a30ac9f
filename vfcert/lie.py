"""SO(3)/SE(3) helpers: pure numpy functions over a leading batch axis.

The one place where vfcert's Lie-group conventions are written down
(``docs/theory.rst``, "Conventions"): twists are translation first, ``[v; w]``;
``hat(a) @ b == cross(a, b)``; ``e_R(R) = vee(sk(R))`` (14); ``phi(R) = tr(I - R)/2``
(A6).  Every function accepts any number of leading batch axes and raises
:class:`vfcert.errors.InvalidInputError` naming the expected shape.  Below
:data:`SMALL_ANGLE` the trigonometric coefficients switch to their Taylor series;
``log`` takes the angle from ``atan2`` (accurate near 0 and near pi) and the axis
near pi from the symmetric part of R.

Note that ``scipy.spatial.transform`` orders exponential coordinates of SE(3) as
``[w; v]``: convert at that boundary.

References
----------
.. [1] The paper, eqs. (5), (14), (A6); the right Jacobian enters the target's body
   velocity in Section 6.
"""

import numpy as np

from vfcert.errors import InvalidInputError

__all__ = ["SMALL_ANGLE", "hat", "skew", "vee", "exp", "log", "left_jacobian", "right_jacobian",
           "dexp_inv", "se3_exp", "se3_log", "e_R", "phi"]

#: Below this rotation angle [rad] the coefficients of exp, log and the Jacobians use
#: their Taylor series (the closed forms lose digits to cancellation there).
SMALL_ANGLE = 1e-4
_NEAR_PI = 1e-3


def _last(a, shape, name):
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be an array of real numbers") from None
    if a.shape[a.ndim - len(shape):] != shape or a.ndim < len(shape):
        raise InvalidInputError(
            f"{name} must have shape (..., {', '.join(map(str, shape))}), got {a.shape}")
    return a


def _coeffs(theta):
    """``sin t / t``, ``(1 - cos t)/t^2``, ``(t - sin t)/t^3``, series below SMALL_ANGLE."""
    small = theta < SMALL_ANGLE
    t2 = np.where(small, theta, 0.0) ** 2  # the series only where it is used: no overflow for huge angles
    ts = np.where(small, 1.0, theta)
    a = np.where(small, 1 - t2 / 6 + t2 * t2 / 120, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t2 / 24 + t2 * t2 / 720, (1 - np.cos(ts)) / ts ** 2)
    c = np.where(small, 1 / 6 - t2 / 120 + t2 * t2 / 5040, (ts - np.sin(ts)) / ts ** 3)
    return a, b, c


def skew(a):
    """``hat(a)`` of one 3-vector, complex-safe (for complex-step derivatives; :func:`hat` is real and batched)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def hat(a):
    """Skew matrix of a 3-vector, ``hat(a) @ b == cross(a, b)``.

    Parameters
    ----------
    a : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    a = _last(a, (3,), "hat: a")
    out = np.zeros(a.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -a[..., 2], a[..., 1]
    out[..., 1, 0], out[..., 1, 2] = a[..., 2], -a[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -a[..., 1], a[..., 0]
    return out


def vee(S):
    """Inverse of :func:`hat` on the skew part of ``S``: ``vee(S) = vee(sk(S))``.

    Parameters
    ----------
    S : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    S = _last(S, (3, 3), "vee: S")
    return 0.5 * np.stack([S[..., 2, 1] - S[..., 1, 2],
                           S[..., 0, 2] - S[..., 2, 0],
                           S[..., 1, 0] - S[..., 0, 1]], axis=-1)


def exp(w):
    """Rodrigues' formula ``exp(hat(w))``.

    Parameters
    ----------
    w : array_like, shape (..., 3)
        Rotation vectors [rad].

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    w = _last(w, (3,), "exp: w")
    a, b, _ = _coeffs(np.linalg.norm(w, axis=-1))
    W = hat(w)
    return np.eye(3) + a[..., None, None] * W + b[..., None, None] * (W @ W)


def log(R):
    """Rotation vector of R, the inverse of :func:`exp` on angles in [0, pi].

    The angle is ``atan2(|vee(R)|, (tr R - 1)/2)``; within 1e-3 of pi the axis is
    taken from the symmetric part ``(R + R^T)/2 - cos(t) I = (1 - cos t) n n^T``.

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    R = _last(R, (3, 3), "log: R")
    v = vee(R)  # sin(theta) * axis
    sin_t = np.linalg.norm(v, axis=-1)
    cos_t = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(sin_t, cos_t)
    a, _, _ = _coeffs(theta)
    out = v / a[..., None]
    near_pi = theta > np.pi - _NEAR_PI
    if np.any(near_pi):
        Rp = R[near_pi]
        c = cos_t[near_pi][..., None, None]
        S = (0.5 * (Rp + np.swapaxes(Rp, -1, -2)) - c * np.eye(3)) / (1.0 - c)
        idx = np.argmax(np.diagonal(S, axis1=-2, axis2=-1), axis=-1)
        n = np.take_along_axis(S, idx[..., None, None].repeat(3, -1), axis=-2)[..., 0, :]
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        # the sign of the axis follows vee(R) = sin(theta) n while sin(theta) > 0
        sign = np.where(np.einsum("...i,...i->...", n, v[near_pi]) < 0, -1.0, 1.0)
        out[near_pi] = (sign * theta[near_pi])[..., None] * n
    return out


def left_jacobian(w):
    """SO(3) left Jacobian ``J_l(w) = I + b hat(w) + c hat(w)^2``.

    Parameters
    ----------
    w : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    w = _last(w, (3,), "left_jacobian: w")
    _, b, c = _coeffs(np.linalg.norm(w, axis=-1))
    W = hat(w)
    return np.eye(3) + b[..., None, None] * W + c[..., None, None] * (W @ W)


def right_jacobian(w):
    """SO(3) right Jacobian ``J_r(w) = J_l(-w)``: body rate ``omega = J_r(xi) xi_dot``.

    Parameters
    ----------
    w : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    return left_jacobian(-_last(w, (3,), "right_jacobian: w"))


def dexp_inv(u, w):
    """Inverse of the left-trivialised dexp on so(3), ``J_l(u)^-1 w`` (RKMK stages).

    Parameters
    ----------
    u, w : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    u, w = _last(u, (3,), "dexp_inv: u"), _last(w, (3,), "dexp_inv: w")
    theta = np.linalg.norm(u, axis=-1)
    small = theta < SMALL_ANGLE
    ts = np.where(small, 1.0, theta)
    half = ts / 2
    d = np.where(small, 1 / 12 + theta ** 2 / 720, (1 - half / np.tan(half)) / ts ** 2)
    uxw = np.cross(u, w)
    return w - 0.5 * uxw + d[..., None] * np.cross(u, uxw)


def se3_exp(xi):
    """Exponential of a twist ``[v; w]``: ``(R, p) = (exp(w), J_l(w) v)``.

    Parameters
    ----------
    xi : array_like, shape (..., 6)

    Returns
    -------
    (ndarray (..., 3, 3), ndarray (..., 3))
    """
    xi = _last(xi, (6,), "se3_exp: xi")
    return exp(xi[..., 3:]), np.einsum("...ij,...j->...i", left_jacobian(xi[..., 3:]), xi[..., :3])


def se3_log(R, p):
    """Inverse of :func:`se3_exp`: ``(R, p)`` to the twist ``[v; w]``.

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)
    p : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 6)
    """
    w = log(R)
    p = _last(p, (3,), "se3_log: p")
    v = np.linalg.solve(left_jacobian(w), p[..., None])[..., 0]
    return np.concatenate([v, w], axis=-1)


def e_R(R):
    """Rotation error vector ``e_R(R) = vee((R - R^T)/2)``, eq. (14).

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    return vee(_last(R, (3, 3), "e_R: R"))


def phi(R):
    """Rotation storage ``phi(R) = tr(I - R)/2``, eq. (A6).

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (...)
    """
    return 0.5 * (3.0 - np.trace(_last(R, (3, 3), "phi: R"), axis1=-2, axis2=-1))
