"""The sampled-data real loop over one frame, exactly: the lifted frame map the camera runs.

The camera takes the image at ``t_k = k h`` (``h = 1/F``). The inputs ``U = (u_c, u_e)`` of
(46) computed from the image of frame k are held (zero-order hold) from frame ``k + d`` until the
next frame; before the first image has come through the latency (the first d frames) the held
inputs are zero: this is how :func:`vfcert.sim.loop.simulate_arrays` runs a camera from a fresh
start, and so the lifted state at ``t = 0`` is ``(g_ec, g_ee, 0, ..., 0)``.

With the target at rest and an input held over ``[0, tau]`` the errors move in closed form
(``Q = exp(-tau hat(omega_c))``, ``J_l`` the left Jacobian of SO(3)):

- ``R_ee(tau) = exp(-tau hat(omega_ue)) R_ee``,
- ``p_ee(tau) = Q p_ee - tau J_l(-tau omega_c) v_ue``,
- ``R_ec(tau) = Q R_ec exp(tau hat(R_d omega_ue))``,
- ``p_ec(tau) = Q (p_ec + p_d) - p_d + tau J_l(-tau omega_c) (v_ue - v_c)``,

the camera's (5) and the observer's (21) exact flows written for the errors (25), (26), (33), (34).
The controller at a frame is (32) and (46) through the camera model:
``u_c = K_c B(p_d) e_c``, ``u_e = K_e (e~_e - R1^T e_c)`` with ``e~_e = J^+(f - f_bar)``.

References
----------
.. [1] The paper, eqs. (5), (21), (22)-(23), (25)-(26), (32)-(34), (46); docs/theory.rst *The real
   loop on a camera*.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from vfcert.certify.model import B

from vfcert.camera import feature_points_camera, measured_estimation_error, project
from vfcert.lie import e_R, exp, left_jacobian, phi

__all__ = [
    "CameraState",
    "controller_input",
    "errors_of",
    "frame_step",
    "held_flow",
    "run_frames",
    "storage_of",
]


@dataclass(frozen=True)
class CameraState:
    """The lifted state at a frame instant: the pose errors and the queue of inputs waiting.

    Attributes
    ----------
    p_ec, p_ee : ndarray, shape (3,)
        Position errors (33), (25) [m].
    R_ec, R_ee : ndarray, shape (3, 3)
        Rotation errors ``R_bar R_d^T`` (34) and ``R_bar^T R`` (26).
    queue : tuple of ndarray, shape (12,)
        The d inputs ``(u_c, u_e)`` computed from the last d images, oldest first (applied first).
    """

    p_ec: np.ndarray
    R_ec: np.ndarray
    p_ee: np.ndarray
    R_ee: np.ndarray
    queue: tuple = ()

    @classmethod
    def at_rest(cls, p_ec, w_ec, p_ee, w_ee, delay):
        """The simulator's start: errors from rotation vectors, the d held inputs zero."""
        return cls(np.asarray(p_ec, float), exp(np.asarray(w_ec, float)), np.asarray(p_ee, float),
                   exp(np.asarray(w_ee, float)), tuple(np.zeros(12) for _ in range(int(delay))))


def storage_of(state):
    """Theorem 2's storage (42) of the pose errors: ``|p_ec|^2/2 + phi(R_ec) + |p_ee|^2/2 + phi(R_ee)``."""
    return float(0.5 * state.p_ec @ state.p_ec + phi(state.R_ec) + 0.5 * state.p_ee @ state.p_ee + phi(state.R_ee))


def errors_of(state):
    """``e = (e_c, e_e)`` of (39) in R^12 (rotations as ``e_R``)."""
    return np.concatenate([state.p_ec, e_R(state.R_ec), state.p_ee, e_R(state.R_ee)])


def held_flow(state, U, tau, p_d, R_d):
    """The pose errors after ``tau`` seconds with the input ``U = (v_c, w_c, v_ue, w_ue)`` held (closed form).

    Parameters
    ----------
    state : CameraState
        The queue is carried unchanged.
    U : array_like, shape (12,)
    tau : float
    p_d : ndarray, shape (3,)
    R_d : ndarray, shape (3, 3)

    Returns
    -------
    CameraState
    """
    U = np.asarray(U, float)
    v, w, vue, wue = U[0:3], U[3:6], U[6:9], U[9:12]
    Q = exp(-tau * w)
    Jl = left_jacobian(-tau * w)
    return CameraState(Q @ (state.p_ec + p_d) - p_d + tau * Jl @ (vue - v),
                       Q @ state.R_ec @ exp(tau * (R_d @ wue)),
                       Q @ state.p_ee - tau * Jl @ vue,
                       exp(-tau * wue) @ state.R_ee, state.queue)


def controller_input(state, K_c, K_e, p_d, R_d, features, lam=800.0):
    """The inputs (46) the controller computes from the image of this frame, with e~_e of (32).

    Returns
    -------
    U : ndarray, shape (12,)
        ``(u_c, u_e)``.
    """
    R_bar = state.R_ec @ R_d
    p_bar = p_d + state.p_ec
    p, R = p_bar + state.p_ee, R_bar @ state.R_ee
    f = project(feature_points_camera(p[None], R[None], features), lam)
    e_meas, _, _ = measured_estimation_error(f, p_bar[None], R_bar[None], features, lam)
    e_c = np.concatenate([state.p_ec, e_R(state.R_ec)])
    u_c = K_c @ (B(p_d) @ e_c)
    u_e = K_e @ (e_meas[0] - np.concatenate([e_c[:3], R_bar.T @ e_c[3:]]))
    return np.concatenate([u_c, u_e])


def frame_step(state, K_c, K_e, p_d, R_d, features, h, lam=800.0):
    """One frame of the lifted map: take the image, queue its input, apply the oldest one for ``h`` seconds.

    Returns
    -------
    next_state : CameraState
    applied : ndarray, shape (12,)
        The input held over this frame.
    """
    U = controller_input(state, K_c, K_e, p_d, R_d, features, lam)
    queue = state.queue + (U,)
    applied, rest = queue[0], queue[1:]
    out = held_flow(state, applied, h, p_d, R_d)
    return CameraState(out.p_ec, out.R_ec, out.p_ee, out.R_ee, rest), applied


def run_frames(state, K_c, K_e, p_d, R_d, features, frame_rate, frames, lam=800.0):
    """The lifted map iterated: the states at frames 0 .. frames (a list of ``frames + 1``)."""
    h = 1.0 / float(frame_rate)
    p_d, R_d = np.asarray(p_d, float), np.asarray(R_d, float)
    out = [state]
    for _ in range(int(frames)):
        state, _ = frame_step(state, np.asarray(K_c, float), np.asarray(K_e, float), p_d, R_d,
                              np.asarray(features, float), h, lam)
        out.append(state)
    return out
