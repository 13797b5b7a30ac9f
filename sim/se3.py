"""SO(3)/SE(3) helpers: pure numpy over a leading batch axis (DESIGN §1).

Twists are translation first, ``[v; w]``.  ``hat``/``vee`` are certify's (one
definition).  Small-angle branches use Taylor series below ``_SMALL``; ``log``
has a near-pi branch.

References
----------
.. [1] The paper, eqs. (5), (14), (A6); DESIGN §5 for the right Jacobian.
"""

import numpy as np

from certify.errors import InvalidInputError
from certify.model import hat, vee

__all__ = ["hat", "vee", "exp", "log", "left_jacobian", "right_jacobian", "dexp_inv",
           "se3_exp", "se3_log", "e_R", "phi", "adjoint", "sk"]

_SMALL = 1e-4


def _vec3(a, name):
    a = np.asarray(a, dtype=float)
    if a.shape[-1:] != (3,):
        raise InvalidInputError(f"{name} must have shape (..., 3), got {a.shape}")
    return a


def _mat3(R, name):
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise InvalidInputError(f"{name} must have shape (..., 3, 3), got {R.shape}")
    return R


def _coeffs(theta):
    """sin(t)/t, (1-cos t)/t^2, (t - sin t)/t^3 with series below _SMALL."""
    t2 = theta * theta
    small = theta < _SMALL
    ts = np.where(small, 1.0, theta)
    a = np.where(small, 1 - t2 / 6 + t2 * t2 / 120, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t2 / 24 + t2 * t2 / 720, (1 - np.cos(ts)) / ts ** 2)
    c = np.where(small, 1 / 6 - t2 / 120 + t2 * t2 / 5040, (ts - np.sin(ts)) / ts ** 3)
    return a, b, c


def exp(w):
    """Rodrigues: ``exp(hat(w))``, shape (..., 3) -> (..., 3, 3)."""
    w = _vec3(w, "exp: w")
    a, b, _ = _coeffs(np.linalg.norm(w, axis=-1))
    W = hat(w)
    return np.eye(3) + a[..., None, None] * W + b[..., None, None] * (W @ W)


def log(R):
    """Rotation vector of R, shape (..., 3, 3) -> (..., 3), with a near-pi branch."""
    R = _mat3(R, "log: R")
    cos_t = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    theta = np.arccos(cos_t)
    v = vee(R)  # = sin(theta) * axis
    a, _, _ = _coeffs(theta)
    out = v / a[..., None]
    near_pi = theta > np.pi - 1e-3
    if np.any(near_pi):
        # axis from the symmetric part: R + I ~ 2 n n^T near pi
        Rp = R[near_pi]
        S = 0.5 * (Rp + np.swapaxes(Rp, -1, -2))
        B = (S - cos_t[near_pi][..., None, None] * np.eye(3)) / (1 - cos_t[near_pi])[..., None, None]
        idx = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
        n = np.take_along_axis(B, idx[..., None, None].repeat(3, -1), axis=-2)[..., 0, :]
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        sign = np.where(np.einsum("...i,...i->...", n, v[near_pi]) < 0, -1.0, 1.0)
        out[near_pi] = (sign * theta[near_pi])[..., None] * n
    return out


def left_jacobian(w):
    """SO(3) left Jacobian ``J_l(w) = I + b hat(w) + c hat(w)^2``."""
    w = _vec3(w, "left_jacobian: w")
    _, b, c = _coeffs(np.linalg.norm(w, axis=-1))
    W = hat(w)
    return np.eye(3) + b[..., None, None] * W + c[..., None, None] * (W @ W)


def right_jacobian(w):
    """SO(3) right Jacobian ``J_r(w) = J_l(-w)``: ``omega_body = J_r(xi) xi_dot`` (DESIGN §5)."""
    return left_jacobian(-_vec3(w, "right_jacobian: w"))


def dexp_inv(u, w):
    """Inverse of the left-trivialised dexp on so(3): ``J_l(u)^-1 w`` (RKMK stages)."""
    u, w = _vec3(u, "dexp_inv: u"), _vec3(w, "dexp_inv: w")
    theta = np.linalg.norm(u, axis=-1)
    small = theta < _SMALL
    ts = np.where(small, 1.0, theta)
    half = ts / 2
    d = np.where(small, 1 / 12 + theta ** 2 / 720, (1 - half / np.tan(half)) / ts ** 2)
    uxw = np.cross(u, w)
    return w - 0.5 * uxw + d[..., None] * np.cross(u, uxw)


def se3_exp(xi):
    """``exp`` of a twist ``[v; w]`` -> ``(R, p)`` with ``p = J_l(w) v`` (body-velocity flow)."""
    xi = np.asarray(xi, dtype=float)
    if xi.shape[-1:] != (6,):
        raise InvalidInputError(f"se3_exp: xi must have shape (..., 6), got {xi.shape}")
    return exp(xi[..., 3:]), np.einsum("...ij,...j->...i", left_jacobian(xi[..., 3:]), xi[..., :3])


def se3_log(R, p):
    """Inverse of :func:`se3_exp`: ``(R, p)`` -> twist ``[v; w]``."""
    w = log(R)
    v = np.linalg.solve(left_jacobian(w), np.asarray(p, dtype=float)[..., None])[..., 0]
    return np.concatenate([v, w], axis=-1)


def adjoint(R, p):
    """SE(3) adjoint ``[[R, hat(p) R], [0, R]]`` for translation-first twists."""
    R = _mat3(R, "adjoint: R")
    out = np.zeros(R.shape[:-2] + (6, 6))
    out[..., :3, :3] = out[..., 3:, 3:] = R
    out[..., :3, 3:] = hat(p) @ R
    return out


def sk(A):
    """``sk(A) = (A - A^T)/2`` (A6)."""
    return 0.5 * (A - np.swapaxes(A, -1, -2))


def e_R(R):
    """``e_R(R) = vee(sk(R))``, eq. (14)."""
    return vee(_mat3(R, "e_R: R"))


def phi(R):
    """``phi(R) = tr(I - R)/2``, eq. (A6)."""
    return 0.5 * (3.0 - np.trace(_mat3(R, "phi: R"), axis1=-2, axis2=-1))
