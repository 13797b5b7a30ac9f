"""How the image of the quadratic residual changes with the estimate: to second order exactly, a proven third-order rest.

Along the estimate's path ``t -> (p_d + t p, exp(t hat w) R_d)`` the image ``D_i(t) q_i(t; x)`` of the
quadratic residual (:func:`vfcert.certify.realloop.structured.quadratic_residual`) has, at t = 0, the exact
second derivative

    ``(D q)'' = D''q + 2D'q' + Dq''``,  ``q = -R_bar Y / 2 - (d1_z d1) f``,  ``f = 1 / z_bar``,

with ``Y = (|w_x|^2 I - w_x w_x^T) p_o``, ``d1 = p_x + R_bar (w_x x p_o)``, ``R_bar^(j) = hat(w)^j R_bar``,
``z_bar^(j)`` the depth of ``q_bar^(j)`` and the pinhole's directional derivatives
(:func:`vfcert.certify.realloop.rank.pinhole_derivative`). It is a quadratic form in the estimate's
step ``eta = (p, w)`` and in ``x``; its sup through ``M`` is bounded by a Gram lift, and the rest
after it by ``sup |(D q)'''| / 6``, a closed form over the balls of the feature points.

References
----------
.. [1] The paper, eqs. (30)-(32); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import itertools

import numpy as np

from vfcert.camera import pinhole_jacobian
from vfcert.certify.realloop.rank import (_ALLOW, _pinhole_norms, feature_lengths, gram_lift, leibniz, path_bounds,
                                          pinhole_derivative, reciprocal_norms)
from vfcert.lie import skew

__all__ = ["path_second_derivative", "hessian_lifts", "hessian_rest"]

def path_second_derivative(p_d, R_d, features, eta, X):
    """``(D_i q_i)''(0)`` along the estimate's path for the step ``eta = (p, w)``, per x in X, shape (B, 2n).

    Parameters
    ----------
    p_d : ndarray, shape (3,)
    R_d : ndarray, shape (3, 3)
    features : ndarray, shape (n, 3)
    eta : array_like, shape (6,)
    X : ndarray, shape (B, 6)
        Errors ``x = (p_ee, u a)``.
    """
    p, W = np.asarray(eta[:3], float), skew(np.asarray(eta[3:], float))
    px, wx = X[:, :3], X[:, 3:]
    out = []
    for po in features:
        y = R_d @ po
        q = p_d + y
        q1, q2 = p + W @ y, W @ W @ y
        D = pinhole_jacobian(q)
        D1 = pinhole_derivative(q, q1, 1)
        D2 = pinhole_derivative(q, q2, 1) + pinhole_derivative(q, q1, 2)
        Y = np.sum(wx * wx, 1)[:, None] * po - (wx @ po)[:, None] * wx  # (B, 3)
        c = np.cross(wx, po)
        d = [px + c @ R_d.T, c @ (W @ R_d).T, c @ (W @ W @ R_d).T]  # d1 and its path derivatives
        f = [1 / q[2], -q1[2] / q[2] ** 2, 2 * q1[2] ** 2 / q[2] ** 3 - q2[2] / q[2] ** 2]
        P2 = leibniz([dj[:, 2:3] for dj in d], d)  # d1_z d1
        Rs = [R_d, W @ R_d, W @ W @ R_d]
        qs = [-0.5 * Y @ Rj.T - Pf for Rj, Pf in zip(Rs, leibniz(P2, f))]
        out.append(qs[0] @ D2.T + 2 * qs[1] @ D1.T + qs[2] @ D.T)
    return np.hstack(out)


def hessian_lifts(Ms, p_d, R_d, features):
    """Bounds of ``sup |M (D q)''[eta, eta; x, x]| / 2`` over unit eta and x, per M (a Gram lift).

    ``(D q)''`` is polarised in eta (the pairs ``k <= l``) and in x; the coefficient tensor's rows
    are M's outputs and its columns the four indices.
    """
    eye = np.eye(6)
    pairs = list(itertools.combinations_with_replacement(range(6), 2))
    X = np.array([eye[a] + sgn * eye[b] for a, b in pairs for sgn in (1.0, -1.0)])
    n2 = 2 * len(features)
    C = np.zeros((n2, 6, 6, 6, 6))
    for k, l in pairs:
        fk = (path_second_derivative(p_d, R_d, features, eye[k] + eye[l], X)
              - path_second_derivative(p_d, R_d, features, eye[k] - eye[l], X)) / 4  # (2 * pairs, n2)
        for j, (a, b) in enumerate(pairs):
            v = (fk[2 * j] - fk[2 * j + 1]) / 4
            for kk, ll in {(k, l), (l, k)}:
                for aa, bb in {(a, b), (b, a)}:
                    C[:, kk, ll, aa, bb] = v
    return [0.5 * gram_lift(np.einsum("mi,iklab->mklab", M, C).reshape(len(M), -1)) for M in Ms]


def hessian_rest(kappa, features, z_est, mu_est):
    """Per feature, a bound of ``sup |(D_i q_i)'''| / 6`` along the path, per ``s_eta^3 |x|^2``.

    ``(D q)''' = D'''q + 3D''q' + 3D'q'' + Dq'''`` with ``|R_bar^(j)| <= |w|^j``, ``|d1| <= g |x|``,
    ``|d1^(j)| <= |w|^j |p_o| |x|`` and the pinhole's and ``1 / z_bar``'s derivatives over the ball.
    """
    po_n, g = feature_lengths(features)
    k = kappa
    v = [1 + k * po_n, k ** 2 * po_n, k ** 3 * po_n]  # |q_bar^(j)| per s_eta^j
    D = path_bounds(_pinhole_norms(z_est, mu_est), v)
    f = path_bounds(reciprocal_norms(z_est, 3), v)  # 1 / z_bar
    d = [g] + [k ** j * po_n for j in (1, 2, 3)]  # |d1^(j)| per |x| s_eta^j
    A = [0.5 * po_n * k ** j for j in range(4)]
    q = [a + b for a, b in zip(A, leibniz(leibniz(d, d), f))]
    return leibniz(D, q)[3] / 6 * (1 + _ALLOW)
