"""The linearised loop a camera runs, as a hybrid system: flow within a frame, jump at a frame.

The camera takes the image at ``t_k = k h`` (``h = 1/F``); the inputs of frame k,
computed from the image of frame ``k - d``, are held until the next frame (ZOH).
Linearised at ``e = 0`` the loop is ``e'(t) = -K e(t_{k-d}) + E0 w(t)`` on
``[t_k, t_{k+1})``.  K is symmetric positive definite, so the loop splits into the
modes ``x_{k+1} = x_k - h lambda x_{k-d}``, stable exactly when
``0 < h lambda < c_d = 2 sin(pi / (2 (2d + 1)))``: the slowest stable frame rate is
``F_min(d) = lambda_max(K) / c_d``.

References
----------
.. [1] The paper, eqs. (46), (47) (the loop and its matrix K).
"""

import math

import numpy as np

from vfcert.certify.model import E0

__all__ = ["delay_constant", "rate_bound", "min_frame_rate", "hybrid_matrices", "frame_map", "spectral_radius"]


def delay_constant(d):
    """``c_d = 2 sin(pi / (2 (2d + 1)))``: mode ``h lambda`` is stable iff ``0 < h lambda < c_d``.

    Examples
    --------
    >>> delay_constant(0), round(delay_constant(1), 12), round(delay_constant(2), 6)
    (2.0, 1.0, 0.618034)
    """
    return 2.0 * math.sin(math.pi / (2.0 * (2 * d + 1)))


def rate_bound(frame_rate, delay=0, stability_margin=0.8, jitter=None):
    """``mu c_d F``: the largest ``lambda_max(K)`` a design for this camera allows.

    With jitter (delay 0) the contraction argument needs ``h_max lambda_max(K) < 2``, so the
    bound is ``mu c_0 / h_max``.
    """
    return float(stability_margin) * delay_constant(delay) * (frame_rate if jitter is None else 1.0 / float(jitter))


def min_frame_rate(K_mat, delay=0):
    """``F_min(d) = lambda_max(K) / c_d`` [Hz]: below it the linearised sampled loop is unstable."""
    return float(np.linalg.eigvalsh(0.5 * (K_mat + K_mat.T))[-1]) / delay_constant(delay)


def hybrid_matrices(K_mat, delay):
    """Flow ``x' = A x + B w``, output ``z = C x`` and frame jump ``x+ = J x`` of the hybrid loop.

    The state is ``x = (e, u, r_1, ..., r_d)``: e, the input being applied, and d
    inputs waiting; only ``e' = u + E0 w`` flows.  At a frame: ``u+ = r_1``,
    ``r_i+ = r_{i+1}``, ``r_d+ = -K e`` (for d = 0, ``u+ = -K e``).

    Returns
    -------
    (A, B, C, J) : ndarrays of shapes (N, N), (N, 6), (12, N), (N, N), ``N = 12 (2 + d)``
    """
    n = K_mat.shape[0]
    m = E0().shape[1]
    blocks = 2 + delay
    N = n * blocks
    A = np.zeros((N, N))
    A[:n, n:2 * n] = np.eye(n)
    B = np.zeros((N, m))
    B[:n] = E0()
    C = np.zeros((n, N))
    C[:, :n] = np.eye(n)
    J = np.zeros((N, N))
    J[:n, :n] = np.eye(n)
    for i in range(1, blocks - 1):  # u <- r_1, r_i <- r_{i+1}
        J[i * n:(i + 1) * n, (i + 1) * n:(i + 2) * n] = np.eye(n)
    J[(blocks - 1) * n:, :n] = -K_mat
    return A, B, C, J


def frame_map(K_mat, frame_rate, delay=0):
    """The state after one frame's jump as a function of the last: ``x_{k+1} = Ad x_k`` (w = 0).

    Only ``e' = u`` flows and u is held, so the flow over a frame is exactly
    ``e -> e + h u``: ``Ad = J (I + h A)``.
    """
    A, _, _, J = hybrid_matrices(K_mat, delay)
    return J @ (np.eye(A.shape[0]) + A / frame_rate)


def spectral_radius(K_mat, frame_rate, delay=0):
    """Spectral radius of the linearised loop over one frame (< 1: stable)."""
    return float(np.abs(np.linalg.eigvals(frame_map(K_mat, frame_rate, delay))).max())
