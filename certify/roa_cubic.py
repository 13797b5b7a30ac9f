"""The third-order part of the linearisation's residual: exactly, as a cubic form, and a proven fourth-order rest.

With ``x = (p_ee, u a)``, ``d_i = d1_i + e2_i`` where ``d1_i = p + R_bar (w x p_oi)`` is linear in x
and ``e2_i = R_bar ((cos(theta/2) - 1) hat(w) + hat(w)^2 / 2) p_oi`` is second order
(``|e2_i| <= alpha_i |x|^2``, ``alpha_i = |p_oi| (1/2 + s/4)``). Expanding
``d_z d / z`` with ``z = z_bar + d_z`` gives the quadratic part of :mod:`~vfcert.certify.roa_structured`
and the cubic part

    ``c_i(x) = -(a_zi d1_i + d1_zi a_i) / z_bar_i + d1_zi^2 d1_i / z_bar_i^2``,  ``a_i = R_bar hat(w)^2 p_oi / 2``,

with the rest of ``v - q - c`` at most ``quartic_i |x|^4``: the terms of ``(d3_z d1 + d1_z d3)/z_bar``,
``e2_z e2 / z_bar``, ``(e2_z d1_z d1 + d_z X) / z_bar^2`` (X the part of ``d_z d`` beyond
``d1_z d1``) and ``d_z^3 d / (z_bar^2 z)``, each bounded by the lengths above.

References
----------
.. [1] The paper, eqs. (30)-(32); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = ["cubic_residual", "cubic_lifts", "cubic_constants"]

_ALLOW = 1e-9  # relative allowance for floating-point rounding in the computed norms


def cubic_residual(x, R, features, depths):
    """``c(x)``: the third-order part of ``v`` at an estimate of rotation R, stacked per feature, shape (3n,)."""
    p, w = np.asarray(x[:3], float), np.asarray(x[3:], float)
    d1 = p + np.cross(w, features) @ R.T
    a = 0.5 * (np.outer(features @ w, w) - (w @ w) * features) @ R.T  # R hat(w)^2 p_o / 2
    z = depths[:, None]
    return (-(a[:, 2:3] * d1 + d1[:, 2:3] * a) / z + d1[:, 2:3] ** 2 * d1 / z ** 2).ravel()


def cubic_lifts(Ms, D0, R_d, features, depths):
    """Bounds of ``sup_{|x| = 1} |M D_0 c^0(x)|`` per M: the Gram lift of the polarised cubic form.

    The symmetric coefficients ``T_abc = (1/48) sum_{signs} e1 e2 e3 c(e1 u_a + e2 u_b + e3 u_c)``
    (exact for a homogeneous cubic); ``|M D_0 c^0(x)| = |W (x ⊗ x ⊗ x)| <= sqrt(lambda_max(W W^T)) |x|^3``.
    """
    eye = np.eye(6)
    T = np.empty((3 * len(features), 6, 6, 6))
    signs = list(itertools.product((1.0, -1.0), repeat=3))
    for a, b, c in itertools.combinations_with_replacement(range(6), 3):
        v = sum(e1 * e2 * e3 * cubic_residual(e1 * eye[a] + e2 * eye[b] + e3 * eye[c], R_d, features, depths)
                for e1, e2, e3 in signs) / 48
        for i, j, k in set(itertools.permutations((a, b, c))):
            T[:, i, j, k] = v
    out = []
    for M in Ms:
        W = np.einsum("mi,ij,jabc->mabc", M, D0, T).reshape(len(M), -1)
        out.append(math.sqrt(max(float(np.linalg.eigvalsh(W @ W.T)[-1]), 0.0)) * (1 + _ALLOW))
    return out


def cubic_constants(s, features, z0, z_est, mu_est, z_true):
    """Per feature: how ``D_i c_i`` changes with the estimate, and the fourth-order rest of ``v_i``.

    Returns
    -------
    variation : ndarray, shape (n,)
        ``|D_i(g_bar) c_i(g_bar; x) - D0_i c0_i(x)| <= variation_i s_eta |x|^3``.
    quartic : ndarray, shape (n,)
        ``|v_i - q_i - c_i| <= quartic_i |x|^4`` (``q_i``, ``c_i`` at the estimate).
    """
    po_n = np.sqrt(np.sum(np.square(features), 1))
    g = np.sqrt(1 + po_n ** 2)
    zb, z = z_est, z_true
    d_lip = 2 * mu_est * g / zb ** 2  # |D_i - D0_i| per s_eta
    size = g * po_n / zb + g ** 3 / zb ** 2  # |c_i| per |x|^3
    # |c_i(g_bar) - c0_i| per s_eta |x|^3: R_bar in a and d1, and z_bar in the denominators
    lip = (po_n * (g + po_n) / zb + g ** 2 * po_n / (zb * z0) + 3 * g ** 2 * po_n / zb ** 2
           + g ** 4 * (1 / zb + 1 / z0) / (zb * z0))
    variation = (d_lip * size + mu_est / zb * lip) * (1 + _ALLOW)
    alpha = po_n * (0.5 + s / 4)
    quartic = (g * po_n / (2 * zb) + alpha ** 2 / zb + (3 * g ** 2 * alpha + alpha ** 2 * g * s) / zb ** 2
               + g ** 4 / (zb ** 2 * z)) * (1 + _ALLOW)
    return variation, quartic
