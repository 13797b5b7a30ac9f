"""Closed-form bounds of the camera loop over one frame: the held flow against its linear part.

Write ``e = (p_ec, e_R(R_ec), p_ee, e_R(R_ee))`` (39), ``M`` of (41) at ``R1 = diag(I, R_d)`` and
``U = (v_c, w_c, v_ue, w_ue)`` the input held over the frame. Two exact facts carry the proof:

- **the storage**: for *any* held input, Theorem 2's storage (42) obeys ``V' = -U^T M e(t)``
  exactly (the derivation of (42)'s derivative does not use the control law), so over
  ``[0, tau]`` ``V(tau) - V(0) = -tau eta^T e(0) + tau^2 |eta|^2 / 2 + R_V(tau)`` with
  ``eta = M^T U`` and ``R_V(tau) = -int_0^tau eta^T r(t) dt``;
- **the remainder** ``r(tau) = e(tau) - e(0) + tau M^T U`` of the closed-form flow
  (:mod:`vfcert.certify.realloop.camera.frame_map`) is bounded by its pieces, with
  ``phi = tau |w_c|``, ``Q = exp(-tau hat(w_c))``, ``|Q - I| <= phi``,
  ``|Q - I + tau hat(w_c)| <= phi^2/2 + phi^3/6``, ``|J_l(x) - I| <= |x|/2 + |x|^2/6`` and, for
  ``R' = hat(w) R``, ``d/dt e_R(R) = E(R) w`` with ``E(R) = (tr(R) I - R)/2``,
  ``|E(R) - I| <= g(theta) = 2 sin^2(theta/2) + sin(theta/2)``:

  * ``|r_pec| <= tau |w_c| (|p_ec| + (phi/2 + phi^2/6) |p_d| + tau (1/2 + phi/6) |v_ue - v_c|)``,
  * ``|r_pee| <= tau |w_c| (|p_ee| + tau (1/2 + phi/6) |v_ue|)``,
  * ``r_Rec``: with ``w = -w_c + R_ec(t) b``, ``b = R_d w_ue``, the integrand
    ``(E(R) - I) w + (R - I) b = (tr R - 3) w / 2 + (R - I)(w_c + b) / 2 - (R - I)^2 b / 2``, so
    ``|r_Rec| <= tau ((2 s^2 + s) |w_c| + (4 s^2 + s) |w_ue|)``, ``s = sin(theta'/2)``,
    ``theta' = theta_ec + tau (|w_c| + |w_ue|)`` (the angle moves at most at the rate's norm),
  * ``|r_Ree| <= tau |w_ue| g(theta_ee + tau |w_ue|)``; and in the storage's remainder the
    skew part of ``R - I`` drops from ``w_ue^T (E(R) - I) w_ue``: ``|w_ue^T r_Ree(t)| <= 3 t s_e^2 |w_ue|^2``.

Each block b then obeys ``|r_b(tau)| <= tau (alpha_b |w_c| + beta_b |w_ue|)``, squared with the
weights ``(alpha + beta) alpha``, ``(alpha + beta) beta`` into ``|r_b(tau)|^2 <= tau^2 U^T Lambda_b U``.
The largest values are those on the frame level ``{V <= c}`` (the four lengths in a ball of radius
``sqrt(2c)``: ``|p| <= sqrt(2c)``, ``2 sin(theta/2) <= sqrt(2c)``) and of the held input (computed
at a frame of the same level with ``|n| <= rho |e_e|``). Every constant is rounded up by a
relative allowance.

References
----------
.. [1] The paper, eqs. (5), (14), (21), (25)-(26), (33)-(34), (41), (42), (46); docs/theory.rst
   *The real loop on a camera*.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from vfcert.certify.model import B, M

__all__ = ["FrameBounds", "frame_bounds", "g_rotation", "input_maxima"]

_ALLOW = 1e-9


def g_rotation(theta):
    """``g(theta) = 2 sin^2(theta/2) + sin(theta/2)``, a bound of ``|E(R) - I|`` at angle theta (increasing on [0, pi])."""
    s = math.sin(min(theta, math.pi) / 2)
    return 2 * s * s + s


def _norm(A):
    return float(np.linalg.norm(A, 2)) * (1 + _ALLOW)


def input_maxima(K_c, K_e, p_d, R_d, c, rho):
    """Bounds of ``|v_c|, |w_c|, |v_ue|, |w_ue|`` of an input computed at a frame in ``{V <= c}`` with ``|n| <= rho |e_e|``.

    ``|e| <= sqrt(2c)`` on the level (``|e_R| = sin theta <= 2 sin(theta/2)``).
    """
    s = math.sqrt(2 * c)
    KcB = np.asarray(K_c, float) @ B(p_d)
    Mm = M(p_d, R_d)
    Ke = np.asarray(K_e, float)
    KeM = Ke @ Mm[6:]  # u_e = K_e (M_e e + n), M_e = [-R1^T, I]
    return (_norm(KcB[:3]) * s, _norm(KcB[3:]) * s, (_norm(KeM[:3]) + _norm(Ke[:3]) * rho) * s,
            (_norm(KeM[3:]) + _norm(Ke[3:]) * rho) * s)


@dataclass(frozen=True)
class FrameBounds:
    """The remainder constants of one frame on the frame level c.

    Attributes
    ----------
    level : float
        The frame level c (every frame instant in ``{V <= c}``).
    h : float
        The frame period [s].
    v_max, w_max, vue_max, wue_max : float
        Bounds of the held input's four parts.
    alpha, beta : tuple of four floats
        Per block (p_ec, R_ec, p_ee, R_ee): ``|r_b(tau)| <= tau (alpha_b |w_c| + beta_b |w_ue|)``.
    ee_quadratic : float
        ``|w_ue^T r_Ree(tau)| <= tau ee_quadratic |w_ue|^2``.
    theta_max : float
        The largest rotation angle on the level [rad].
    mu : float
        ``|R_V(tau)| <= (tau^2/2) mu |eta|^2`` (Cauchy-Schwarz over the blocks): the bound between frames.
    """

    level: float
    h: float
    v_max: float
    w_max: float
    vue_max: float
    wue_max: float
    alpha: tuple
    beta: tuple
    ee_quadratic: float
    theta_max: float
    mu: float

    def Lambda(self, block):
        """``Lambda_b`` (12 x 12): ``|r_b(tau)|^2 <= tau^2 U^T Lambda_b U``."""
        a, b = self.alpha[block], self.beta[block]
        return np.diag(np.repeat([0.0, (a + b) * a, 0.0, (a + b) * b], 3)) * (1 + _ALLOW)

    def to_dict(self):
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def frame_bounds(K_c, K_e, p_d, R_d, c, rho, h):
    """The constants of the module docstring on the frame level c, with the bound rho of ``|n|/|e_e|`` there.

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    p_d : ndarray, shape (3,)
    R_d : ndarray, shape (3, 3)
    c : float
        The frame level, ``0 < c < 1``.
    rho : float
        The proven bound of ``|n|/|e_e|`` on ``{V <= c}``.
    h : float
        The frame period [s].

    Returns
    -------
    FrameBounds
    """
    r = math.sqrt(2 * c)
    theta = 2 * math.asin(min(r / 2, 1.0))
    v, w, vue, wue = input_maxima(K_c, K_e, p_d, R_d, c, rho)
    phi = h * w
    pd = float(np.linalg.norm(p_d))
    a_pec = (r + (phi / 2 + phi ** 2 / 6) * pd + h * (0.5 + phi / 6) * (v + vue)) * (1 + _ALLOW)
    a_pee = (r + h * (0.5 + phi / 6) * vue) * (1 + _ALLOW)
    s = math.sin(min(theta + h * (w + wue), math.pi) / 2)
    s_e = math.sin(min(theta + h * wue, math.pi) / 2)
    alpha = (a_pec, (2 * s * s + s) * (1 + _ALLOW), a_pee, 0.0)
    beta = (0.0, (4 * s * s + s) * (1 + _ALLOW), 0.0, (2 * s_e * s_e + s_e) * (1 + _ALLOW))
    ee_q = 3 * s_e * s_e * (1 + _ALLOW)
    Minv_T = np.linalg.inv(M(p_d, R_d)).T
    lam_sum = np.diag(np.repeat([0.0, sum((a + b) * a for a, b in zip(alpha, beta)), 0.0,
                                 sum((a + b) * b for a, b in zip(alpha, beta))], 3))
    mu = (_norm(np.sqrt(lam_sum) @ Minv_T) + ee_q * _norm(Minv_T[9:12]) ** 2) * (1 + 1e-6)
    return FrameBounds(c, h, v, w, vue, wue, alpha, beta, ee_q, theta, mu)
