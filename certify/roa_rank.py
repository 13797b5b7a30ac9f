"""The image Jacobian away from the reference: ``J - J_0`` to second order exactly, a proven third-order rest.

Along the estimate's path ``t -> (p_d + t p, exp(t hat w) R_d)``, ``t`` in [0, 1], each feature's
block ``J_i = D(q_i) G_i`` (``D = Dpi``, ``G_i = [I, -R hat(p_oi)]``) has the exact derivatives
``J' = D'G + DG'`` and ``J'' = D''G + 2D'G' + DG''``, with the pinhole's directional derivatives
along ``h = (a, b, c)`` at ``q = (x, y, z)``, ``m = (x, y)/z``:

    ``D^(k)[h, ..., h] = (-1)^k k! c^(k-1) / z^(k+1) [[c, 0, -((k+1) m_x c - k a)], [0, c, -((k+1) m_y c - k b)]]``,

whose norm is at most ``k! sqrt(1 + k^2 + (k+1)^2 |m|^2) / z^(k+1)`` on unit h. So

    ``J(1) - J_0 = J'(0) + J''(0)/2 + R_3``,  ``|R_3| <= sup |J'''| / 6``,

where ``J''(0)`` is a quadratic form in ``eta = (p, w)`` whose sup through ``J_0^+`` (and through
the projection off ``J_0``'s range) is bounded by a Gram lift, and ``sup |J'''|`` is a closed form
over the balls of the feature points. Multiplied by ``|J_0^+|`` only the third-order rest meets
the poorly observed tilt, where the second-order rest of :mod:`vfcert.certify.roa_proof` met it.

References
----------
.. [1] The paper, eqs. (30)-(31); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["pinhole_derivative", "second_derivative", "second_order_lifts", "third_order_rest"]

_ALLOW = 1e-9  # relative allowance for floating-point rounding in the computed norms


def _hat(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def pinhole_derivative(q, h, k):
    """``D^(k)[h, ..., h]``: the k-th directional derivative of ``Dpi`` at q along h (k = 1, 2), shape (2, 3)."""
    x, y, z = q
    a, b, c = h
    mx, my = x / z, y / z
    f = (-1) ** k * math.factorial(k) * c ** (k - 1) / z ** (k + 1)
    return f * np.array([[c, 0.0, -((k + 1) * mx * c - k * a)], [0.0, c, -((k + 1) * my * c - k * b)]])


def second_derivative(p_d, R_d, features, eta):
    """``J''(0)`` along ``t -> (p_d + t p, exp(t hat w) R_d)``, ``eta = (p, w)``, focal units, shape (2n, 6)."""
    p, w = np.asarray(eta[:3], float), np.asarray(eta[3:], float)
    W = _hat(w)
    out = []
    for po in features:
        y = R_d @ po
        q = p_d + y
        x, yy, z = q
        D = np.array([[1 / z, 0.0, -x / z ** 2], [0.0, 1 / z, -yy / z ** 2]])
        q1, q2 = p + W @ y, W @ W @ y
        G = np.hstack([np.eye(3), -R_d @ _hat(po)])
        G1 = np.hstack([np.zeros((3, 3)), -W @ R_d @ _hat(po)])
        G2 = np.hstack([np.zeros((3, 3)), -W @ W @ R_d @ _hat(po)])
        D1 = pinhole_derivative(q, q1, 1)
        D2 = pinhole_derivative(q, q1, 2) + pinhole_derivative(q, q2, 1)
        out.append(D2 @ G + 2 * D1 @ G1 + D @ G2)
    return np.vstack(out)


def second_order_lifts(J0, p_d, R_d, features):
    """Bounds of ``sup_{|eta| = 1} |M J''(0)[eta, eta]| / 2`` for ``M = J_0^+`` and ``I - J_0 J_0^+``.

    ``J''(0)`` is polarised into symmetric matrix coefficients ``H_kl``; the sup of the spectral
    norm is at most that of the Frobenius norm, ``sqrt(lambda_max)`` of their Gram matrix.
    """
    eye = np.eye(6)
    H = np.empty((6, 6) + J0.shape)
    for k in range(6):
        for l in range(k, 6):
            H[k, l] = H[l, k] = (second_derivative(p_d, R_d, features, eye[k] + eye[l])
                                 - second_derivative(p_d, R_d, features, eye[k] - eye[l])) / 4
    J0p = np.linalg.pinv(J0)
    perp = np.eye(len(J0)) - J0 @ J0p
    out = []
    for M in (J0p, perp):
        W = np.einsum("ij,kljc->klic", M, H).reshape(36, -1)  # rows: the pairs (k, l); columns: M H_kl's entries
        out.append(0.5 * math.sqrt(max(float(np.linalg.eigvalsh(W @ W.T)[-1]), 0.0)) * (1 + _ALLOW))
    return tuple(out)


def _pinhole_norms(z, mu):
    """Bounds of ``|D^k D|`` on unit directions, k = 0..3, at depth >= z and ``sqrt(1 + |m|^2) <= mu``."""
    m2 = mu ** 2 - 1
    return [mu / z] + [math.factorial(k) * np.sqrt(1 + k * k + (k + 1) ** 2 * m2) / z ** (k + 1) for k in (1, 2, 3)]


def third_order_rest(s_eta, kappa, features, z_est, mu_est):
    """Per feature, a bound of ``|J_i(1) - J_i(0) - J_i'(0) - J_i''(0)/2|`` for estimate errors up to s_eta.

    Parameters
    ----------
    s_eta : float
        Bound of ``|(p_ec, u_ec)|``.
    kappa : float
        ``|w_ec| <= kappa u_ec``.
    features : ndarray, shape (n, 3)
    z_est, mu_est : ndarray, shape (n,)
        The least depth and the largest ``sqrt(1 + |m|^2)`` over the estimated points' balls.

    Returns
    -------
    ndarray, shape (n,)
        ``sup |J_i'''| / 6`` over the path.
    """
    po_n = np.sqrt(np.sum(np.square(features), 1))
    g = np.sqrt(1 + po_n ** 2)
    dp, dw = s_eta, kappa * s_eta
    v1, v2, v3 = dp + dw * po_n, dw ** 2 * po_n, dw ** 3 * po_n  # |q'|, |q''|, |q'''|
    K0, K1, K2, K3 = _pinhole_norms(z_est, mu_est)
    D1 = K1 * v1
    D2 = K2 * v1 ** 2 + K1 * v2
    D3 = K3 * v1 ** 3 + 3 * K2 * v1 * v2 + K1 * v3
    J3 = D3 * g + 3 * D2 * dw * po_n + 3 * D1 * dw ** 2 * po_n + K0 * dw ** 3 * po_n
    return J3 / 6 * (1 + _ALLOW)
