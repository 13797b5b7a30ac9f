"""The third-order part of the linearisation's residual: exactly, as a cubic form, and a proven fourth-order rest.

With ``x = (p_ee, u a)``, ``d_i = d1_i + e2_i`` where ``d1_i = p + R_bar (w x p_oi)`` is linear in x
and ``e2_i = R_bar ((cos(theta/2) - 1) hat(w) + hat(w)^2 / 2) p_oi`` is second order
(``|e2_i| <= alpha_i |x|^2``, ``alpha_i = |p_oi| (1/2 + s/4)``). Expanding
``d_z d / z`` with ``z = z_bar + d_z`` gives the quadratic part of :mod:`~vfcert.certify.realloop.structured`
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


import numpy as np

from vfcert.certify.realloop.rank import (_ALLOW, _pinhole_norms, _projection_rows, complex_step_estimates, feature_lengths, gram_lift,
                       leibniz, path_bounds, polarise, reciprocal_norms)

__all__ = ["cubic_residual", "cubic_lifts", "cubic_constants", "cubic_variation_lifts", "cubic_variation_rest"]

def cubic_residual(x, R, features, depths):
    """``c(x)``: the third-order part of ``v`` at an estimate of rotation R, stacked per feature, shape (3n,)."""
    p, w = np.asarray(x[:3], float), np.asarray(x[3:], float)
    d1 = p + np.cross(w, features) @ R.T
    a = 0.5 * (np.outer(features @ w, w) - (w @ w) * features) @ R.T  # R hat(w)^2 p_o / 2
    z = depths[:, None]
    return (-(a[:, 2:3] * d1 + d1[:, 2:3] * a) / z + d1[:, 2:3] ** 2 * d1 / z ** 2).ravel()


def _polarised_cubic(R, features, depths):
    """The symmetric coefficients ``T_abc`` of c (:func:`vfcert.certify.realloop.rank.polarise`), shape (3n, 6, 6, 6)."""
    return polarise(lambda x: cubic_residual(x, R, features, depths), 3)


def cubic_lifts(Ms, D0, R_d, features, depths):
    """Bounds of ``sup_{|x| = 1} |M D_0 c^0(x)|`` per M: the Gram lift of the polarised cubic form.

    ``|M D_0 c^0(x)| = |W (x ⊗ x ⊗ x)| <= sqrt(lambda_max(W W^T)) |x|^3``.
    """
    T = _polarised_cubic(R_d, features, depths)
    return [gram_lift(np.einsum("mi,ij,jabc->mabc", M, D0, T).reshape(len(M), -1)) for M in Ms]


def cubic_variation_lifts(Ms, p_d, R_d, features):
    """Bounds of ``sup |d/d eta [M D(g_bar) c(g_bar; x)]| / (|eta| |x|^3)`` at the reference, per M.

    A complex step of ``D T`` along each direction of ``eta = (p_ec, w_ec)``; the form
    ``(eta, x, x, x) -> sum_k eta_k M dDT_k[x, x, x]`` is bounded by its Gram lift.
    """
    dDT = np.array([np.einsum("ij,jabc->iabc", _projection_rows(qb), _polarised_cubic(Rb, features, qb[:, 2])).imag / h
                    for _, Rb, qb, h in complex_step_estimates(p_d, R_d, features)])  # (6, 2n, 6, 6, 6)
    return [gram_lift(np.einsum("mi,kiabc->mkabc", M, dDT).reshape(len(M), -1)) for M in Ms]


def cubic_variation_rest(kappa, features, z_est, mu_est):
    """Per feature, ``sup |(D_i c_i)''| / 2`` along the estimate's path, per ``s_eta^2 |x|^3``.

    From ``c = -(a_z d1 + d1_z a) f + d1_z^2 d1 f^2`` (``f = 1 / z_bar``), the bounds
    ``|a^(j)| <= |p_o| |w|^j |x|^2 / 2``, ``|d1| <= g |x|``, ``|d1^(j)| <= |w|^j |p_o| |x|`` and the
    pinhole's and ``f``'s derivatives over the ball, by Leibniz.
    """
    po_n, g = feature_lengths(features)
    k = kappa
    v = [1 + k * po_n, k ** 2 * po_n]  # |q_bar'|, |q_bar''| per s_eta, s_eta^2
    a = [0.5 * po_n, 0.5 * po_n * k, 0.5 * po_n * k ** 2]
    d1 = [g, k * po_n, k ** 2 * po_n]
    f = path_bounds(reciprocal_norms(z_est, 2), v)
    first = leibniz([2 * t for t in leibniz(a, d1)], f)
    second = leibniz(leibniz(leibniz(d1, d1), d1), leibniz(f, f))
    c = [u + w for u, w in zip(first, second)]
    D = path_bounds(_pinhole_norms(z_est, mu_est, order=2), v)
    return 0.5 * leibniz(D, c)[2] * (1 + _ALLOW)


def cubic_constants(s, features, z0, z_est, mu_est, z_true):
    """Per feature: how ``D_i c_i`` changes with the estimate, and the fourth-order rest of ``v_i``.

    Returns
    -------
    variation : ndarray, shape (n,)
        ``|D_i(g_bar) c_i(g_bar; x) - D0_i c0_i(x)| <= variation_i s_eta |x|^3``.
    quartic : ndarray, shape (n,)
        ``|v_i - q_i - c_i| <= quartic_i |x|^4`` (``q_i``, ``c_i`` at the estimate).
    """
    po_n, g = feature_lengths(features)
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
