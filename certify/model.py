"""Model matrices of the passivity-based visual feedback loop.

One definition of each object of the paper, in the conventions of DESIGN.md §1:
twists translation first, ``hat(a) b = a x b``, error vectors stacked
``e = [e_c; e_e]``.  Every function is pure numpy; ``hat`` and ``vee`` accept a
leading batch axis.

References
----------
.. [1] "Passivity-based Visual Feedback Control of Nonlinear Mechanical
   Systems - Stability and L2-Gain Performance Analysis", equations (13), (41),
   (46)-(48).
"""

import numpy as np

from .errors import InvalidInputError

__all__ = [
    "hat",
    "vee",
    "B",
    "R1",
    "M",
    "K",
    "P",
    "E0",
    "storage_weights",
    "s_from_gamma",
    "gamma_from_s",
    "as_pose_position",
    "as_rotation",
    "as_gain",
]

_I3 = np.eye(3)
_I6 = np.eye(6)


def _check_last(a, shape, name):
    a = np.asarray(a, dtype=float)
    if a.shape[a.ndim - len(shape):] != shape:
        raise InvalidInputError(
            f"{name} must have shape (..., {', '.join(map(str, shape))}), got {a.shape}")
    return a


def hat(a):
    """Skew matrix of a 3-vector, ``hat(a) @ b == cross(a, b)`` (Section 2.1).

    Parameters
    ----------
    a : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    a = _check_last(a, (3,), "hat: a")
    out = np.zeros(a.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -a[..., 2], a[..., 1]
    out[..., 1, 0], out[..., 1, 2] = a[..., 2], -a[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -a[..., 1], a[..., 0]
    return out


def vee(S):
    """Inverse of :func:`hat` on the skew part of ``S``.

    Parameters
    ----------
    S : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    S = _check_last(S, (3, 3), "vee: S")
    return 0.5 * np.stack([S[..., 2, 1] - S[..., 1, 2],
                           S[..., 0, 2] - S[..., 2, 0],
                           S[..., 1, 0] - S[..., 0, 1]], axis=-1)


def B(a):
    """``B(a) = [[I, 0], [hat(a), I]]``, eq. (13).

    Parameters
    ----------
    a : array_like, shape (3,)

    Returns
    -------
    ndarray, shape (6, 6)
    """
    out = np.eye(6)
    out[3:, :3] = hat(_check_last(a, (3,), "B: a"))
    return out


def R1(R_bar=None):
    """``R1 = diag(I, R_bar)``, eq. (35); ``R_bar = I`` when omitted."""
    out = np.eye(6)
    if R_bar is not None:
        out[3:, 3:] = _check_last(R_bar, (3, 3), "R1: R_bar")
    return out


def M(p_d, R_bar=None):
    """``M = [[B(p_d), 0], [-R1^T, I]]`` so that ``nu = -M e``, eq. (41)."""
    out = np.zeros((12, 12))
    out[:6, :6] = B(p_d)
    out[6:, :6] = -R1(R_bar).T
    out[6:, 6:] = _I6
    return out


def K(K_c, K_e, p_d, R_bar=None):
    """Closed-loop dissipation matrix ``K = M^T diag(K_c, K_e) M``, eq. (47).

    Parameters
    ----------
    K_c, K_e : array_like, shape (6, 6)
        Control and estimation gains, eq. (46).
    p_d : array_like, shape (3,)
        Reference position of the object in the camera frame.
    R_bar : array_like, shape (3, 3), optional
        Rotation estimate; only matters for K_e outside ``diag(K_ep, k I3)``.
    """
    Mm = M(p_d, R_bar)
    G = np.zeros((12, 12))
    G[:6, :6], G[6:, 6:] = K_c, K_e
    out = Mm.T @ G @ Mm
    return 0.5 * (out + out.T)


def E0():
    """Disturbance input matrix ``[0; I6]`` of the linearised loop (DESIGN §4)."""
    return np.vstack([np.zeros((6, 6)), _I6])


def s_from_gamma(gamma):
    """``s = 1 + 1/gamma^2``, the scalar in (48) that the SDPs maximise."""
    return 1.0 + 1.0 / float(gamma) ** 2


def gamma_from_s(s):
    """Inverse of :func:`s_from_gamma`; ``inf`` when ``s <= 1``."""
    return float("inf") if s <= 1.0 else 1.0 / np.sqrt(s - 1.0)


def P(K_c, K_e, p_d, gamma, R_bar=None):
    """``P(gamma) = K - 1/2 diag(I6, (1 + 1/gamma^2) I6)``, eq. (48).

    Theorem 2: ``P(gamma) >= 0`` implies L2-gain from ``V_wo`` to ``e`` at most gamma.
    """
    D = np.ones(12)
    D[6:] = s_from_gamma(gamma)
    return K(K_c, K_e, p_d, R_bar) - 0.5 * np.diag(D)


def storage_weights(alpha):
    """``W = diag(alpha kron 1_3)`` of the weighted storage ``V_alpha`` (DESIGN §4)."""
    alpha = _check_last(alpha, (4,), "storage_weights: alpha")
    return np.diag(np.repeat(alpha, 3))


# --- input validation shared by the library and the command line -----------------

def as_pose_position(p_d):
    """Validate a reference position: finite, shape (3,), z > 0 (in front of the camera)."""
    try:
        p = np.asarray(p_d, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"p_d must be three numbers, got {p_d!r}") from None
    if p.shape != (3,):
        raise InvalidInputError(f"p_d must have shape (3,), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InvalidInputError(f"p_d must be finite, got {p.tolist()}")
    if p[2] <= 0:
        raise InvalidInputError(
            f"p_d must lie in front of the camera (z > 0), got z = {p[2]:g}")
    return p


def as_rotation(R, name="R_d", tol=1e-9):
    """Validate a rotation matrix: shape (3, 3), finite, orthogonal, det +1."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InvalidInputError(f"{name} must be a finite 3x3 rotation matrix, got shape {R.shape}")
    if np.abs(R.T @ R - _I3).max() > tol or np.linalg.det(R) <= 0:
        raise InvalidInputError(f"{name} is not a rotation matrix (R^T R != I or det <= 0)")
    return R


def as_gain(Kx, name, sym_tol=1e-9):
    """Validate a gain: finite, 6x6, symmetric (to ``sym_tol`` relative) and positive definite."""
    try:
        G = np.asarray(Kx, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a 6x6 matrix of numbers") from None
    if G.shape != (6, 6):
        raise InvalidInputError(f"{name} must have shape (6, 6), got {G.shape}")
    if not np.all(np.isfinite(G)):
        raise InvalidInputError(f"{name} must be finite")
    scale = max(1.0, np.abs(G).max())
    if np.abs(G - G.T).max() > sym_tol * scale:
        raise InvalidInputError(f"{name} must be symmetric (max |G - G^T| = {np.abs(G - G.T).max():.3g})")
    G = 0.5 * (G + G.T)
    lam = np.linalg.eigvalsh(G)[0]
    if lam <= 0:
        raise InvalidInputError(f"{name} must be positive definite (smallest eigenvalue {lam:.6g})")
    return G
