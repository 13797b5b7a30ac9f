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
over the balls of the feature points. One order further, ``J'''(0)`` (with ``D''' = D^3D[q']^3 +
3 D^2D[q', q''] + DD[q''']``) is a cubic form, bounded the same way, and the rest is
``sup |J''''| / 24``. Multiplied by ``|J_0^+|`` only the last rest meets the poorly observed tilt,
where the second-order rest of :mod:`vfcert.certify.realloop.proof` met it.

References
----------
.. [1] The paper, eqs. (30)-(31); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from vfcert.camera import pinhole_jacobian
from vfcert.lie import skew

__all__ = ["complex_step_estimates", "feature_lengths", "projectors", "pinhole_derivative", "gram_lift", "polarise", "leibniz",
           "path_bounds", "reciprocal_norms", "second_derivative", "second_order_lifts", "third_order_rest", "third_derivative",
           "third_order_lifts", "fourth_order_rest"]

_ALLOW = 1e-9  # relative allowance for floating-point rounding in the computed norms


def feature_lengths(features):
    """Per feature point of the target, ``|p_oi|`` and ``sqrt(1 + |p_oi|^2)``, each shape (n,)."""
    po_n = np.sqrt(np.sum(np.square(features), 1))
    return po_n, np.sqrt(1 + po_n ** 2)


def projectors(J0):
    """``(J_0^+, I - J_0 J_0^+)``: the two M through which the lifts bound J's and the residual's forms."""
    J0p = np.linalg.pinv(J0)
    return J0p, np.eye(len(J0)) - J0 @ J0p


def _projection_rows(q):
    """The blocks ``Dpi(q_i)`` stacked block-diagonally, shape (2n, 3n); complex-safe."""
    n = len(q)
    D = np.zeros((2 * n, 3 * n), dtype=np.result_type(q, float))
    for i, qi in enumerate(q):
        D[2 * i:2 * i + 2, 3 * i:3 * i + 3] = pinhole_jacobian(qi)
    return D


def gram_lift(W):
    """``sqrt(lambda_max(W W^T))``, rounded up: ``|W y| <= gram_lift(W) |y|``."""
    return math.sqrt(max(float(np.linalg.eigvalsh(W @ W.T)[-1]), 0.0)) * (1 + _ALLOW)


def polarise(f, degree, n=6):
    """The symmetric coefficients of a homogeneous form f of degree 2 or 3 on R^n, shape ``f(x).shape + (n,) * degree``.

    Degree 2: ``B(u_a, u_b) = (f(u_a + u_b) - f(u_a - u_b)) / 4``; degree 3:
    ``T(u_a, u_b, u_c) = (1/48) sum_{signs} e1 e2 e3 f(e1 u_a + e2 u_b + e3 u_c)``. Exact for such forms.
    """
    if degree not in (2, 3):
        raise ValueError(f"polarise: degree 2 or 3, got {degree}")
    eye = np.eye(n)
    signs = list(itertools.product((1.0, -1.0), repeat=3))
    out = None
    for idx in itertools.combinations_with_replacement(range(n), degree):
        if degree == 2:
            a, b = idx
            v = (np.asarray(f(eye[a] + eye[b])) - np.asarray(f(eye[a] - eye[b]))) / 4
        else:
            a, b, c = idx
            v = sum(e1 * e2 * e3 * np.asarray(f(e1 * eye[a] + e2 * eye[b] + e3 * eye[c]))
                    for e1, e2, e3 in signs) / 48
        if out is None:
            out = np.empty(v.shape + (n,) * degree, dtype=v.dtype)
        for perm in set(itertools.permutations(idx)):
            out[(...,) + perm] = v
    return out


def leibniz(A, B):
    """Bounds of a product's path derivatives ``(AB)^(j)`` from its factors' (j up to the shorter list's last order)."""
    return [sum(math.comb(j, i) * A[i] * B[j - i] for i in range(j + 1)) for j in range(min(len(A), len(B)))]


def path_bounds(K, v):
    """Bounds of ``F(q(t))``'s path derivatives, orders 0 to ``len(K) - 1`` (2 to 4), by Faa di Bruno.

    ``K[k]`` bounds ``|D^k F|`` on unit directions, ``v[j - 1]`` bounds ``|q^(j)|``.
    """
    out = [K[0], K[1] * v[0], K[2] * v[0] ** 2 + K[1] * v[1]]
    if len(K) > 3:
        out.append(K[3] * v[0] ** 3 + 3 * K[2] * v[0] * v[1] + K[1] * v[2])
    if len(K) > 4:
        out.append(K[4] * v[0] ** 4 + 6 * K[3] * v[0] ** 2 * v[1] + 3 * K[2] * v[1] ** 2 + 4 * K[2] * v[0] * v[2]
                   + K[1] * v[3])
    return out


def reciprocal_norms(z, order):
    """``|d^k (1/z)| = k! / z^(k+1)``, k = 0..order, at depth >= z (for :func:`path_bounds`)."""
    return [math.factorial(k) / z ** (k + 1) for k in range(order + 1)]


_STEP = 1e-30  # complex step: exact first derivatives (no cancellation)


def complex_step_estimates(p_d, R_d, features):
    """For each of the six directions of ``eta = (p_ec, w_ec)``, the estimate one complex step along it.

    Yields ``(p_bar, R_bar, q_bar, h)``: ``p_bar = p_d + i h e_k[:3]``, ``R_bar = (I + hat(i h e_k[3:])) R_d``
    (exp's first order), the estimated points and the step; ``Im f(...) / h`` is f's exact
    derivative along e_k.
    """
    for k in range(6):
        d = np.zeros(6, complex)
        d[k] = 1j * _STEP
        Rb = (np.eye(3) + skew(d[3:])) @ R_d
        yield p_d + d[:3], Rb, p_d + d[:3] + features @ Rb.T, _STEP


def _feature_paths(p_d, R_d, features, eta, order):
    """Per feature, along the estimate's path: q0, Dpi(q0), ``q_bar^(j)`` and ``G^(j)`` for j = 1..order."""
    p, W = np.asarray(eta[:3], float), skew(np.asarray(eta[3:], float))
    for po in features:
        y = R_d @ po
        q = p_d + y
        Wj = [np.linalg.matrix_power(W, j) for j in range(order + 1)]
        qs = [p + W @ y] + [Wj[j] @ y for j in range(2, order + 1)]
        Gs = [np.hstack([np.eye(3), -R_d @ skew(po)])] + [
            np.hstack([np.zeros((3, 3)), -Wj[j] @ R_d @ skew(po)]) for j in range(1, order + 1)]
        yield q, pinhole_jacobian(q), qs, Gs


def pinhole_derivative(q, h, k):
    """``D^(k)[h, ..., h]``: the k-th directional derivative of ``Dpi`` at q along h (k >= 1), shape (2, 3)."""
    x, y, z = q
    a, b, c = h
    mx, my = x / z, y / z
    f = (-1) ** k * math.factorial(k) * c ** (k - 1) / z ** (k + 1)
    return f * np.array([[c, 0.0, -((k + 1) * mx * c - k * a)], [0.0, c, -((k + 1) * my * c - k * b)]])


def second_derivative(p_d, R_d, features, eta):
    """``J''(0)`` along ``t -> (p_d + t p, exp(t hat w) R_d)``, ``eta = (p, w)``, focal units, shape (2n, 6)."""
    out = []
    for q, D, (q1, q2), Gs in _feature_paths(p_d, R_d, features, eta, 2):
        D1 = pinhole_derivative(q, q1, 1)
        D2 = pinhole_derivative(q, q1, 2) + pinhole_derivative(q, q2, 1)
        out.append(D2 @ Gs[0] + 2 * D1 @ Gs[1] + D @ Gs[2])
    return np.vstack(out)


def second_order_lifts(Ms, p_d, R_d, features):
    """Bounds of ``sup_{|eta| = 1} |M J''(0)[eta, eta]| / 2`` per M (``J_0^+`` and ``I - J_0 J_0^+``: :func:`projectors`).

    ``J''(0)`` is polarised into symmetric matrix coefficients ``H_kl``; the sup of the spectral
    norm is at most that of the Frobenius norm, ``sqrt(lambda_max)`` of their Gram matrix.
    """
    H = polarise(lambda e: second_derivative(p_d, R_d, features, e), 2)  # (2n, 6, k, l)
    # rows: the pairs (k, l); columns: M H_kl's entries
    return tuple(0.5 * gram_lift(np.einsum("ij,jckl->klic", M, H).reshape(36, -1)) for M in Ms)


def _pinhole_norms(z, mu, order=3):
    """Bounds of ``|D^k D|`` on unit directions, k = 0..order, at depth >= z and ``sqrt(1 + |m|^2) <= mu``."""
    m2 = mu ** 2 - 1
    return [mu / z] + [math.factorial(k) * np.sqrt(1 + k * k + (k + 1) ** 2 * m2) / z ** (k + 1)
                       for k in range(1, order + 1)]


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
    po_n, g = feature_lengths(features)
    dp, dw = s_eta, kappa * s_eta
    v = [dp + dw * po_n, dw ** 2 * po_n, dw ** 3 * po_n]  # the path's |q'|, |q''|, |q'''|
    D = path_bounds(_pinhole_norms(z_est, mu_est), v)
    G = [g] + [dw ** j * po_n for j in (1, 2, 3)]
    return leibniz(D, G)[3] / 6 * (1 + _ALLOW)


def third_derivative(p_d, R_d, features, eta):
    """``J'''(0)`` along ``t -> (p_d + t p, exp(t hat w) R_d)``, ``eta = (p, w)``, focal units, shape (2n, 6).

    ``D''' = D^3 D[q', q', q'] + 3 D^2 D[q', q''] + D D[q''']`` (the mixed term polarised) and
    ``J''' = D'''G + 3D''G' + 3D'G'' + DG'''``.
    """
    out = []
    for q, D, (q1, q2, q3), Gs in _feature_paths(p_d, R_d, features, eta, 3):
        mixed = (pinhole_derivative(q, q1 + q2, 2) - pinhole_derivative(q, q1 - q2, 2)) / 4
        D1 = pinhole_derivative(q, q1, 1)
        D2 = pinhole_derivative(q, q1, 2) + pinhole_derivative(q, q2, 1)
        D3 = pinhole_derivative(q, q1, 3) + 3 * mixed + pinhole_derivative(q, q3, 1)
        out.append(D3 @ Gs[0] + 3 * D2 @ Gs[1] + 3 * D1 @ Gs[2] + D @ Gs[3])
    return np.vstack(out)


def third_order_lifts(Ms, p_d, R_d, features):
    """Bounds of ``sup_{|eta| = 1} |M J'''(0)[eta, eta, eta]| / 6`` per M (``J_0^+`` and ``I - J_0 J_0^+``: :func:`projectors`).

    ``J'''(0)`` is a cubic form in eta, polarised (``(1/48) sum_{signs}``) into symmetric
    coefficients; the sup of the spectral norm is at most that of the Frobenius norm.
    """
    T = polarise(lambda e: third_derivative(p_d, R_d, features, e), 3)  # (2n, 6, a, b, c)
    return tuple(gram_lift(np.einsum("ij,jdabc->abcid", M, T).reshape(216, -1)) / 6 for M in Ms)


def fourth_order_rest(s_eta, kappa, features, z_est, mu_est):
    """Per feature, ``sup |J_i''''| / 24``: a bound of J_i's rest after its third-order Taylor polynomial.

    ``D''''`` by Faa di Bruno (``D^4D[q']^4 + 6 D^3D[q', q', q''] + 3 D^2D[q'', q''] + 4 D^2D[q', q'''] + DD[q'''']``)
    with the pinhole's bounds over the ball, and ``J'''' = sum_i C(4, i) D^(i) G^(4-i)``.
    """
    po_n, g = feature_lengths(features)
    dp, dw = s_eta, kappa * s_eta
    v = [dp + dw * po_n] + [dw ** j * po_n for j in (2, 3, 4)]  # the path's |q^(j)|, j = 1..4
    D = path_bounds(_pinhole_norms(z_est, mu_est, order=4), v)
    G = [g] + [dw ** j * po_n for j in (1, 2, 3, 4)]
    return leibniz(D, G)[4] / 24 * (1 + _ALLOW)
