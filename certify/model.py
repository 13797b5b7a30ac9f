"""Model matrices of the passivity-based visual feedback loop.

One definition of each object of the paper, in the conventions of
``docs/theory.rst``: twists translation first, ``hat(a) b = a x b``
(:mod:`vfcert.lie`), error vectors stacked ``e = [e_c; e_e]``.  Every function is
pure numpy.

References
----------
.. [1] "Passivity-based Visual Feedback Control of Nonlinear Mechanical
   Systems - Stability and L2-Gain Performance Analysis", equations (13), (41),
   (46)-(48).
"""

import math

import numpy as np

from vfcert.lie import hat
from vfcert.validate import as_shape

__all__ = [
    "B",
    "R1",
    "M",
    "K",
    "P",
    "E0",
    "storage_weights",
    "s_from_gamma",
    "gamma_from_s",
    "check_target_gamma",
    "TARGET_GAMMA_RANGE",
]

_I6 = np.eye(6)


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
    out[3:, :3] = hat(as_shape(a, (3,), "B: a"))
    return out


def R1(R_bar=None):
    """``R1 = diag(I, R_bar)``, eq. (35); ``R_bar = I`` when omitted."""
    out = np.eye(6)
    if R_bar is not None:
        out[3:, 3:] = as_shape(R_bar, (3, 3), "R1: R_bar")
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
    """Disturbance input matrix ``[0; I6]`` of the linearised loop (``docs/theory.rst``)."""
    return np.vstack([np.zeros((6, 6)), _I6])


def s_from_gamma(gamma):
    """``s = 1 + 1/gamma^2``, the scalar in (48) that the SDPs maximise."""
    return 1.0 + 1.0 / float(gamma) ** 2


TARGET_GAMMA_RANGE = (1e-6, 1e6)
"""The target gammas a design takes: outside, s = 1 + 1/gamma^2 of (48) is no number a solver can hold to
(above 1e6, 1/gamma^2 is below the solvers' tolerance of about 1e-8 relative; below 1e-6, s passes 1e12)."""


def check_target_gamma(gamma, what="target gamma"):
    """``gamma`` as a float when it is a finite number in :data:`TARGET_GAMMA_RANGE`, else InvalidInputError.

    Parameters
    ----------
    gamma : float
        The L2-gain a design is asked to certify, the gamma of (48).
    what : str
        Named in the refusal.
    """
    from vfcert.errors import InvalidInputError
    lo, hi = TARGET_GAMMA_RANGE
    try:
        g = None if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.floating, np.integer)) \
            else float(gamma)
    except OverflowError:  # an integer past the floats
        g = None
    if g is None or not math.isfinite(g) or not lo <= g <= hi:
        said = repr(gamma) if len(repr(gamma)) <= 40 else f"{repr(gamma)[:20]}... ({len(repr(gamma))} characters)"
        raise InvalidInputError(f"{what} must be a finite number from {lo:g} to {hi:g}, got {said}")
    return g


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
    """``W = diag(alpha kron 1_3)`` of the weighted storage ``V_alpha``."""
    alpha = as_shape(alpha, (4,), "storage_weights: alpha")
    return np.diag(np.repeat(alpha, 3))
