"""What a miscalibrated camera does to the loop: the biased equilibrium, its stability, pixel noise.

A camera whose model (the observer's focal length and feature layout) differs from the
real one has, for a static target, an equilibrium where the controller rests: ``e_c = 0``
(the estimate at the reference) and a measured estimation error of zero,
``J(g_d)^+ (f(g) - f_model(g_d)) = 0``. Its pose ``g*`` is solved exactly here (Newton's
method on those six equations, with the exact image Jacobian of the true camera); the
first order is 16-26 % off for layout errors. ``g*`` does not depend on the gains: any
positive definite gains rest there. The gains decide whether the loop comes to rest: the
eigenvalues of the closed loop's Jacobian at ``g*`` (continuous time) and the spectral
radius of its frame map (a camera at F Hz with d frames of latency).

Pixel noise: per-frame i.i.d. noise of sigma px enters as ``n = J^+ nu``; the steady-state
RMS of the linearised sampled loop comes from a discrete Lyapunov equation (exact for the
linearised loop), beside the bound that the two-channel certificate (52') gives.

The verdict over a tolerance box (a witness, a proof or neither) is
:mod:`vfcert.sim.calibration.box`.

Everything uses the simulator's own camera (:mod:`vfcert.camera`) and controller, so
the numbers are those of ``vfcert simulate`` linearised, not of a separate model.

References
----------
.. [1] The paper, eqs. (21), (32), (41), (46); the two-channel bound (52') is in
   docs/theory.rst *The measurement channel*.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import solve_discrete_lyapunov

from vfcert.certify.sampled.hybrid import hybrid_matrices
from vfcert.certify.model import B
from vfcert.errors import InvalidInputError, NotCertifiableError
from vfcert.lie import e_R, exp, hat, log
from vfcert.camera import feature_points_camera, grid_features, image_jacobian, measured_estimation_error, project

__all__ = ["Equilibrium", "biased_equilibrium", "closed_loop_jacobian", "stability", "pixel_noise_rms",
           "DEFAULT_FOCAL_TOLERANCE", "DEFAULT_LAYOUT_TOLERANCE"]

DEFAULT_FOCAL_TOLERANCE = 0.02   # 2 % focal length
DEFAULT_LAYOUT_TOLERANCE = 0.002  # 2 mm per coordinate of every feature point
FOCAL_LENGTH = 800.0  # px; without noise the results do not depend on it (J and f - f_bar scale with it)
_FD_STEP = 1e-6


def _image(p, R, features, lam):
    return project(feature_points_camera(p[None], R[None], features), lam)[0]


@dataclass(frozen=True)
class Equilibrium:
    """The biased equilibrium of a static target: the true relative pose where the loop rests.

    Attributes
    ----------
    p, R : ndarray
        The true pose of the object in the camera frame at rest.
    p_d, R_d : ndarray
        The reference pose (where the estimate rests).
    translation_error_mm, rotation_error_deg : float
        ``|p - p_d|`` in mm and the angle of ``R R_d^T`` in degrees: the final pose error.
    residual : float
        ``|J^+ (f - f_model)|`` at the solution (the equations solved, to rounding).
    iterations : int
    """

    p: np.ndarray
    R: np.ndarray
    p_d: np.ndarray
    R_d: np.ndarray
    translation_error_mm: float
    rotation_error_deg: float
    residual: float
    iterations: int

    def to_dict(self) -> dict:
        return {"p": self.p.tolist(), "R": self.R.tolist(), "translation_error_mm": self.translation_error_mm,
                "rotation_error_deg": self.rotation_error_deg, "residual": self.residual,
                "iterations": self.iterations}


def biased_equilibrium(p_d: ArrayLike, R_d: ArrayLike | None = None, features: ArrayLike | None = None,
                       focal_error: float = 0.0, layout_error: ArrayLike | None = None, tol: float = 1e-13,
                       max_iter: int = 50, image_size: tuple | None = None,
                       start: tuple | None = None, max_step: float = 10.0) -> Equilibrium:
    """The pose at which the loop with a miscalibrated camera rests on a static target (exact).

    Solves ``J(p_d, R_d)^+ (f(p, R) - f_model(p_d, R_d)) = 0`` for the true pose ``(p, R)``
    by Newton's method; its Jacobian is ``J_model^+ J_true(p, R)`` with the image
    Jacobian of the real camera (a right perturbation of R, as in (30)).

    Parameters
    ----------
    p_d : array_like, shape (3,)
        Reference position [m].
    R_d : array_like, shape (3, 3), optional
        Reference rotation (default the identity).
    features : array_like, shape (n, 3), optional
        The real feature layout in the object frame (default the 3x3 grid of pitch 0.1 m).
    focal_error : float
        The observer's focal length is ``(1 + focal_error)`` times the camera's.
    layout_error : array_like, shape (n, 3), optional
        The observer's layout minus the real one [m].
    tol : float
        Stop when the equations' residual is below this.
    max_iter : int
    image_size : (width, height) | None
        A finite image [px, at 800 px focal length]: an equilibrium with a feature outside it is refused.
    start : (p, R) | None
        Newton's first iterate (default the reference pose): a continuation starts from the last equilibrium.
    max_step : float
        A Newton step longer than this (m or rad) is taken as divergence.

    Returns
    -------
    Equilibrium

    Raises
    ------
    NotCertifiableError
        When Newton does not converge (the calibration error is too large for an equilibrium near p_d).
    """
    p_d = np.asarray(p_d, dtype=float)
    R_d = np.eye(3) if R_d is None else np.asarray(R_d, dtype=float)
    po = grid_features() if features is None else np.asarray(features, dtype=float)
    pm = po if layout_error is None else po + np.asarray(layout_error, dtype=float).reshape(po.shape)
    lam, lam_m = FOCAL_LENGTH, FOCAL_LENGTH * (1.0 + float(focal_error))
    if feature_points_camera(p_d[None], R_d[None], pm)[0, :, 2].min() <= 0:
        raise InvalidInputError("this calibration error puts a model feature point behind the camera at the "
                                "reference; give smaller errors or a reference pose farther from the target")
    f_model = _image(p_d, R_d, pm, lam_m)
    Jm = image_jacobian(p_d[None], R_d[None], pm, lam_m)[0]
    Jm_pinv = np.linalg.solve(Jm.T @ Jm, Jm.T)
    p, R = (p_d.copy(), R_d.copy()) if start is None else (np.array(start[0], float), np.array(start[1], float))
    res = math.inf
    for it in range(1, max_iter + 1):
        F = Jm_pinv @ (_image(p, R, po, lam) - f_model)
        res = float(np.linalg.norm(F))
        if res < tol:
            break
        Jt = image_jacobian(p[None], R[None], po, lam)[0]
        step = np.linalg.solve(Jm_pinv @ Jt, -F)
        if not (np.all(np.isfinite(step)) and np.linalg.norm(step) < max_step):
            break  # Newton diverges: no equilibrium near p_d (a step of 10 m or rad is no correction)
        p, R = p + step[:3], R @ exp(step[3:])
        if not np.all(np.isfinite(p)) or p[2] <= 0:
            break
    if not res < max(tol, 1e-10):
        raise NotCertifiableError(f"no equilibrium near p_d for this calibration error (residual {res:.3g} after "
                                  f"{it} Newton steps); the error is too large for the loop to rest near p_d")
    if feature_points_camera(p[None], R[None], po)[0, :, 2].min() <= 0:
        raise InvalidInputError("this calibration error puts a real feature point behind the camera at the "
                                "equilibrium; give smaller errors or a reference pose farther from the target")
    if image_size is not None:
        f = _image(p, R, po, lam)
        if np.abs(f[0::2]).max() > image_size[0] / 2 or np.abs(f[1::2]).max() > image_size[1] / 2:
            raise InvalidInputError(f"this calibration error puts a feature out of the {image_size[0]:g} x "
                                    f"{image_size[1]:g} px image at the equilibrium; give smaller errors or a "
                                    "larger image")
    return Equilibrium(p, R, p_d, R_d, float(1e3 * np.linalg.norm(p - p_d)),
                       float(np.degrees(np.linalg.norm(log(R @ R_d.T)))), res, it)


def _input_map(K_c, K_e, eq, po, pm, lam, lam_m):
    """u(X) near the equilibrium, batched: rows x = (dp_bar, a, dp, b), R_bar = R_d exp(a), R = R* exp(b)."""
    KcB = K_c @ B(eq.p_d)

    def inputs(X):
        pb, Rb = eq.p_d + X[:, :3], eq.R_d @ exp(X[:, 3:6])
        p, R = eq.p + X[:, 6:9], eq.R @ exp(X[:, 9:12])
        f = project(feature_points_camera(p, R, po), lam)
        ee, _, _ = measured_estimation_error(f, pb, Rb, pm, lam_m)
        ec = np.concatenate([pb - eq.p_d, e_R(Rb @ eq.R_d.T)], axis=1)
        R1t_ec = np.concatenate([ec[:, :3], np.einsum("nji,nj->ni", Rb, ec[:, 3:])], axis=1)
        return np.concatenate([ec @ KcB.T, (ee - R1t_ec) @ K_e.T], axis=1)
    return inputs


def _rates_map(eq):
    """G: the first-order rates of x for held inputs u = (v_c, w_c, v_ue, w_ue) at the equilibrium.

    The rates are bilinear in the state and the inputs, and the inputs vanish at rest,
    so this is the whole linearisation: ``x' = G u`` (camera (5), observer (21)).
    """
    G = np.zeros((12, 12))
    I3 = np.eye(3)
    G[0:3, 0:3], G[0:3, 3:6], G[0:3, 6:9] = -I3, hat(eq.p_d), I3     # p_bar' = -v_c + p_bar x w_c + v_ue
    G[3:6, 3:6], G[3:6, 9:12] = -eq.R_d.T, I3                          # a' = -R_d^T w_c + w_ue
    G[6:9, 0:3], G[6:9, 3:6] = -I3, hat(eq.p)                          # p' = -v_c + p x w_c
    G[9:12, 3:6] = -eq.R.T                                              # b' = -R*^T w_c
    return G


def closed_loop_jacobian(K_c, K_e, eq, features=None, focal_error=0.0, layout_error=None):
    """``(A, G, L)``: the closed loop's Jacobian ``A = G L`` at an equilibrium, and its factors.

    ``L = du/dx`` by central differences of the simulator's controller (the image, (32)
    and (46)); with exact calibration the eigenvalues of A are those of ``-K`` (47).

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    eq : Equilibrium
    features : array_like, shape (n, 3), optional
    focal_error : float
    layout_error : array_like, shape (n, 3), optional
        As for :func:`biased_equilibrium`.
    """
    po = grid_features() if features is None else np.asarray(features, dtype=float)
    pm = po if layout_error is None else po + np.asarray(layout_error, dtype=float).reshape(po.shape)
    inputs = _input_map(np.asarray(K_c, float), np.asarray(K_e, float), eq, po, pm, FOCAL_LENGTH,
                        FOCAL_LENGTH * (1.0 + float(focal_error)))
    U = inputs(np.vstack([np.eye(12), -np.eye(12)]) * _FD_STEP)  # the 24 central-difference points at once
    L = ((U[:12] - U[12:]) / (2 * _FD_STEP)).T
    G = _rates_map(eq)
    return G @ L, G, L


def stability(A, frame_rate=None, delay=0):
    """Local stability of the equilibrium: continuous (max real part) and, given a camera, its frame map.

    Parameters
    ----------
    A : ndarray, shape (12, 12)
        The closed loop's Jacobian (:func:`closed_loop_jacobian`).
    frame_rate : float | None
        Camera frame rate F [Hz].
    delay : int
        Latency in whole frames.

    Returns
    -------
    dict
        ``max_real_eigenvalue`` (< 0: stable), ``stable_continuous`` and, with a camera,
        ``spectral_radius`` (< 1: stable) and ``stable_sampled``.
    """
    lam = np.linalg.eigvals(A)
    out = {"max_real_eigenvalue": float(lam.real.max()), "stable_continuous": bool(lam.real.max() < 0)}
    if frame_rate is not None:
        rho = _spectral_radius(A, frame_rate, delay)
        out.update({"spectral_radius": rho, "stable_sampled": bool(rho < 1.0)})
    return out


def _frame_map(A, frame_rate, delay):
    # the hybrid loop of vfcert.certify.sampled.hybrid with -A in place of K: x' = u held, the jump writes A x
    Ah, _, _, J = hybrid_matrices(-A, delay)
    return J @ (np.eye(Ah.shape[0]) + Ah / frame_rate)


def _spectral_radius(A, frame_rate, delay):
    return float(np.abs(np.linalg.eigvals(_frame_map(A, frame_rate, delay))).max())


def pixel_noise_rms(K_c, K_e, p_d, noise_px, frame_rate, delay=0, R_d=None, gamma_n=None, features=None):
    """Steady-state RMS of the error under per-frame i.i.d. pixel noise (linearised sampled loop, exact).

    The noise ``nu ~ N(0, sigma^2 I)`` of each frame enters as ``n = J^+ nu`` (covariance
    ``sigma^2 (J^T J)^-1``) through ``u_e = K_e (e_e + n - R1^T e_c)``. The state covariance
    solves a discrete Lyapunov equation of the frame map; the RMS over time includes the
    motion within each frame (``x + tau u``, averaged over tau exactly).

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    p_d : array_like, shape (3,)
    noise_px : float
        sigma [px] at a focal length of 800 px.
    frame_rate : float
        F [Hz].
    delay : int
        Latency in whole frames.
    R_d : array_like, shape (3, 3), optional
    gamma_n : float | None
        A certified L2-gain from n to e (52'); the bound ``gamma_n RMS(n)`` is reported beside.
    features : array_like, shape (n, 3), optional

    Returns
    -------
    dict
        ``rms_e`` (of ``|e|`` with ``e = [e_c; e_e]``), ``rms_translation_mm`` and ``rms_rotation_deg`` of the
        true pose error, ``rms_n``, and ``rms_e_bound_52prime`` when ``gamma_n`` is given.
    """
    eq = biased_equilibrium(p_d, R_d, features)
    A, G, L = closed_loop_jacobian(K_c, K_e, eq, features)
    if _spectral_radius(A, frame_rate, delay) >= 1.0:
        raise NotCertifiableError(f"the linearised loop is unstable at {frame_rate:g} Hz with {delay} frame(s) of "
                                  "latency: no steady state")
    po = grid_features() if features is None else np.asarray(features, dtype=float)
    Jm = image_jacobian(eq.p_d[None], eq.R_d[None], po, FOCAL_LENGTH)[0]
    Sigma_n = noise_px ** 2 * np.linalg.inv(Jm.T @ Jm)
    Bn = G @ np.vstack([np.zeros((6, 6)), np.asarray(K_e, float)])  # noise into the rates, as the inputs
    Ad = _frame_map(A, frame_rate, delay)
    N = Ad.shape[0]
    Bd = np.zeros((N, 6))
    Bd[N - 12:] = Bn  # the jump writes the new (noisy) input into the last register
    P = solve_discrete_lyapunov(Ad, Bd @ Sigma_n @ Bd.T)
    h = 1.0 / frame_rate
    Pxx, Pxu, Puu = P[:12, :12], P[:12, 12:24], P[12:24, 12:24]

    def mean_square(C):  # (1/h) int_0^h E|C (x + tau u)|^2 dtau
        return float(np.trace(C @ Pxx @ C.T) + h * np.trace(C @ Pxu @ C.T) + h * h / 3 * np.trace(C @ Puu @ C.T))
    # e = [e_c; e_e] and the pose error to first order in x = (dp_bar, a, dp, b) at exact calibration
    Ce = np.zeros((12, 12))
    Ce[0:3, 0:3], Ce[3:6, 3:6] = np.eye(3), eq.R_d
    Ce[6:9, 6:9], Ce[6:9, 0:3] = np.eye(3), -np.eye(3)
    Ce[9:12, 9:12], Ce[9:12, 3:6] = np.eye(3), -np.eye(3)
    Ct, Cr = np.zeros((3, 12)), np.zeros((3, 12))
    Ct[:, 6:9], Cr[:, 9:12] = np.eye(3), eq.R_d
    rms_n = math.sqrt(float(np.trace(Sigma_n)))
    out = {"noise_px": float(noise_px), "rms_e": math.sqrt(mean_square(Ce)),
           "rms_translation_mm": 1e3 * math.sqrt(mean_square(Ct)),
           "rms_rotation_deg": math.degrees(math.sqrt(mean_square(Cr))), "rms_n": rms_n,
           "method": "exact for the linearised sampled loop (discrete Lyapunov equation)"}
    if gamma_n is not None:
        out["gamma_n"] = float(gamma_n)
        out["rms_e_bound_52prime"] = float(gamma_n) * rms_n
        out["bound_label"] = ("gamma_n x RMS(n): the two-channel bound (52') of the continuous loop, with n held over "
                              "each frame; not a bound of the sampled loop")
    return out
