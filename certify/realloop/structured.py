"""A proven bound of the linearisation error that sees the structure of the image residual.

The norm bound of :mod:`vfcert.certify.realloop.proof` multiplies ``|J^+|`` (40.8 for the paper's grid at
1 m: the tilt of a planar target is poorly observed) by a bound of the whole residual ``|r|``.
But the residual of the linearisation is nearly orthogonal to the poorly observed direction:
the quadratic form ``x -> J_0^+ D_0 q^0(x)`` of the reference has a sup of 1.1 on the unit
sphere where the norm bound pays 130. This module proves it and keeps the structure:

- **the pseudoinverse, split exactly** (``P_0 = J_0 J_0^+``, ``E = J_0^+ J - I``,
  ``F = (I - P_0) J``)::

      n = J^+ r = t_1 + t_2,   t_1 = (I + E)^{-1} J_0^+ r,
      t_2 = (J^T J)^{-1} F^T ((I - P_0) r - F t_1),

  so ``|t_1| <= |J_0^+ r| / sigma`` with ``sigma <= sigma_min(I + E)``, and, with
  ``a = (sigma_min(J_0) sigma)^2 <= lambda_min(J^T J - F^T F)`` and ``|F| <= phi``,
  ``|(J^T J)^{-1} F^T| <= phi / (a + phi^2)`` when ``phi <= sqrt(a)``, else ``1 / (2 sqrt(a))``:
  only the out-of-range part of r meets ``|J_0^+|^2``, and only through F;
- **the residual, to third order exactly**: ``r = D v`` (:mod:`~vfcert.certify.realloop.proof`); with
  ``x = (p_ee, u a)`` (``u = |R_ee - I|``), ``sym R_ee - I = -(u^2 I - (ua)(ua)^T) / 2`` and
  ``R_ee - I = cos(theta/2) hat(ua) + hat(ua)^2 / 2`` exactly, so ``v = q(x) + c(x) + O(|x|^4)``
  with q quadratic and c cubic (:mod:`~vfcert.certify.realloop.cubic`);
- **the estimate, to second order exactly**: ``M D q`` (``M = J_0^+`` or ``I - P_0``) at the
  estimate is its value at the reference, plus its exact first-order change (a complex step),
  plus its exact second-order change (:mod:`~vfcert.certify.realloop.hessian`), plus a proven rest;
- **the forms' sups**: each form (quadratic in x; linear or quadratic in the estimate and
  quadratic in x; cubic in x, and its first-order change) is bounded through M by the Gram lift
  ``sqrt(lambda_max(W W^T))`` of its coefficient matrix W (rows: M's outputs); those with a
  36-dimensional lift by a checked SDP certificate (:mod:`~vfcert.certify.realloop.sos`);
- **E and F**: the exact first order (six directional derivatives), the exact second and third
  orders of J (lifts) and a proven fourth-order rest (:mod:`~vfcert.certify.realloop.rank`);
  ``sigma_min(I + E)`` also from ``1 + lambda_min(E_1 + E_1^T)``, the first order's symmetric part.

Every rest is a closed form over the balls that hold the feature points on ``S_c``; each of the
alternatives (the norm route and the structured one, per term) is a bound, and the least is used.
The sup over the split between the estimate error ``s_eta = |(p_ec, u_ec)|`` and ``|x|``
(``s_eta^2 + |x|^2 <= 2c``) is taken on arcs of the quarter circle, with the bound at each arc's
largest ``s_eta`` and largest ``|x|`` (it increases in both).

References
----------
.. [1] The paper, eqs. (30)-(32), (42); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vfcert.certify.realloop.cubic import cubic_constants, cubic_lifts, cubic_variation_lifts, cubic_variation_rest
from vfcert.certify.realloop.hessian import hessian_lifts, hessian_rest
from vfcert.certify.realloop.rank import (_ALLOW, _pinhole_norms, _projection_rows, complex_step_estimates, feature_lengths, gram_lift,
                       leibniz, path_bounds, polarise, projectors, reciprocal_norms, second_order_lifts,
                       third_order_lifts)
from vfcert.certify.realloop.sos import product_keys, sup_of_square_form, sup_on_spheres

__all__ = ["ReferenceForms", "reference_forms", "quadratic_residual", "structured_ratio"]

def quadratic_residual(x, R, features, depths):
    """``q(x)``: the second-order part of ``v`` at an estimate of rotation R, stacked per feature, shape (3n,).

    ``q_i = -R (|w|^2 I - w w^T) p_oi / 2 - d_zi d_i / z_i`` with ``d_i = p + R (w x p_oi)``,
    ``x = (p, w)`` and ``z_i`` the estimated point's depth: exactly quadratic in x. At the
    reference (``R = R_d``, depths ``z0``) it is ``q^0``. Complex-safe in R and the depths.
    """
    p, w = np.asarray(x[:3], float), np.asarray(x[3:], float)
    d = p + np.cross(w, features) @ R.T
    sym = -0.5 * ((w @ w) * features - np.outer(features @ w, w)) @ R.T
    return (sym - d[:, 2:3] * d / depths[:, None]).ravel()


def _polarised(R, features, depths):
    """The symmetric matrices ``S_j`` with ``q_j(x) = x^T S_j x``, shape (3n, 6, 6)."""
    return polarise(lambda x: quadratic_residual(x, R, features, depths), 2)


def _variation_lifts(Ms, p_d, R_d, features):
    """Bounds of ``sup |d/d eta [M D(g_bar) q(g_bar; x)]| / (|eta| |x|^2)`` at the reference, per M.

    The derivative along each of the six directions of ``eta = (p_ec, w_ec)`` is a complex step
    of ``D(g_bar) S(g_bar)``; the trilinear form ``(eta, x, x) -> sum_k eta_k M dDS_k[x, x]`` is
    bounded by the Gram lift of its coefficient matrix (rows: M's outputs; columns: (k, a, b)).
    """
    dDS = np.array([np.einsum("ij,jab->iab", _projection_rows(qb), _polarised(Rb, features, qb[:, 2])).imag / h
                    for _, Rb, qb, h in complex_step_estimates(p_d, R_d, features)])  # (6, 2n, 6, 6)
    return [gram_lift(np.einsum("mi,kiab->mkab", M, dDS).reshape(len(M), -1)) for M in Ms]


def variation_rest(kappa, features, z_est, mu_est):
    """Per feature, a bound of half the second derivative of ``D_i q_i`` along the estimate's path, per ``s_eta^2 |x|^2``.

    Along ``t -> (p_d + t p_ec, exp(t hat w_ec) R_d)`` (``|p_ec| <= s_eta``, ``|w_ec| <= kappa s_eta``):
    ``(D q)'' = D''q + 2D'q' + Dq''`` with the pinhole's bounds over the ball and ``q``'s from
    ``|R_bar^(j)| <= |w|^j``, ``|d| <= sqrt(1 + |p_o|^2) |x|``, ``|d^(j)| <= |w|^j |p_o| |x|``.
    """
    po_n, g = feature_lengths(features)
    v = [1 + kappa * po_n, kappa ** 2 * po_n]  # |q_bar'|, |q_bar''| per s_eta, s_eta^2
    A = [0.5 * po_n * kappa ** j for j in range(3)]  # -R_bar (u^2 I - w w^T) p_o / 2 and its derivatives
    d1 = [g, kappa * po_n, kappa ** 2 * po_n]
    Pf = leibniz(leibniz(d1, d1), path_bounds(reciprocal_norms(z_est, 2), v))  # (d_z d) / z_bar
    q = [a + b for a, b in zip(A, Pf)]
    D = path_bounds(_pinhole_norms(z_est, mu_est, order=2), v)
    return 0.5 * leibniz(D, q)[2] * (1 + _ALLOW)


def _lift_bound(M, S):
    """``sup_{|x| = 1} |M q^0(x)|`` from above: the Gram lift, tightened by a checked SDP certificate (vfcert.certify.realloop.sos)."""
    W = np.einsum("kj,jab->kab", M, S).reshape(len(M), -1)
    return math.sqrt(sup_of_square_form(W.T @ W, 6)) * (1 + _ALLOW)


def _column_bound(A):
    """``sqrt(lambda_max(sum_k A_k^T A_k))``: ``|sum_k eta_k A_k| <= |eta|`` times it."""
    return math.sqrt(float(np.linalg.eigvalsh(sum(a.T @ a for a in A))[-1]))


def _first_order_sup(A):
    """``sup_{|eta| = |x| = 1} |sum_k eta_k A_k x|``: the column bound, or a checked SDP certificate (vfcert.certify.realloop.sos)."""
    col = _column_bound(A)
    Q = np.einsum("kia,lib->kalb", np.array(A), np.array(A)).reshape(36, 36)
    return min(col, math.sqrt(sup_on_spheres(Q, product_keys(6, 6)))) * (1 + _ALLOW)


def _symmetric_first_order_sup(A):
    """``sup_{|eta| = |x| = 1} |x^T (sum_k eta_k (A_k + A_k^T)) x|``: the column bound, or a checked SDP certificate."""
    S = [a + a.T for a in A]
    col = _column_bound(S)
    W = np.array([m.ravel() for m in S])
    return min(col, math.sqrt(sup_of_square_form(W.T @ W, 6))) * (1 + _ALLOW)


def _least(alternatives, x):
    """The least of the polynomials ``sum_j c_j x^(j+1)`` given by their coefficients, at x (an array)."""
    return np.min([sum(c * x ** (j + 1) for j, c in enumerate(coeffs)) for coeffs in alternatives], axis=0)


@dataclass(frozen=True)
class ReferenceForms:
    """What the structured bound needs of the reference pose; it does not depend on the level.

    Attributes
    ----------
    quadratic : float
        Bound of ``sup |J_0^+ D_0 q^0(x)| / |x|^2``.
    quadratic_perp : float
        Bound of ``sup |(I - P_0) D_0 q^0(x)| / |x|^2``.
    pinv_projection_norm : float
        ``|J_0^+ D_0|``.
    perp_projection_norm : float
        ``|(I - P_0) D_0|``.
    perp_first_order : float
        ``sqrt(lambda_max(sum_k (P_perp dJ_k)^T (P_perp dJ_k)))``: the first-order coefficient of ``|F|``.
    second_order, second_order_perp : float
        Bounds of ``sup_{|eta| = 1} |J_0^+ J''[eta, eta]| / 2`` and of the same off ``J_0``'s range
        (:func:`vfcert.certify.realloop.rank.second_order_lifts`): the second-order coefficients of ``|E|`` and ``|F|``.
    variation, variation_perp : float
        Bounds of ``sup |d/d eta [M D q](x)| / (|eta| |x|^2)`` for ``M = J_0^+`` and ``I - P_0``: how the
        quadratic residual seen through M changes with the estimate, to first order.
    cubic, cubic_perp : float
        Bounds of ``sup |M D_0 c^0(x)| / |x|^3`` for ``M = J_0^+`` and ``I - P_0``
        (:func:`vfcert.certify.realloop.cubic.cubic_lifts`).
    sym_first_order : float
        ``sqrt(lambda_max(sum_k S_k^T S_k))``, ``S_k = A_k + A_k^T``, ``A_k = J_0^+ dJ_k``: with it
        ``sigma_min(I + E_1)^2 >= 1 + lambda_min(E_1 + E_1^T) >= 1 - sym_first_order |eta|``.
    hessian, hessian_perp : float
        Bounds of ``sup |M (D q)''[eta, eta; x, x]| / 2`` for ``M = J_0^+`` and ``I - P_0``
        (:func:`vfcert.certify.realloop.hessian.hessian_lifts`): the second-order change with the estimate.
    cubic_variation, cubic_variation_perp : float
        Bounds of ``sup |d/d eta [M D c](x)| / (|eta| |x|^3)``
        (:func:`vfcert.certify.realloop.cubic.cubic_variation_lifts`).
    third_order, third_order_perp : float
        Bounds of ``sup_{|eta| = 1} |M J^(3)[eta, eta, eta]| / 6``
        (:func:`vfcert.certify.realloop.rank.third_order_lifts`): the third-order coefficients of ``|E|`` and ``|F|``.
    first_order : float
        A bound of ``sup_{|eta| = 1} |sum_k eta_k J_0^+ dJ_k|``: the first-order coefficient of ``|E|``.
    """

    quadratic: float
    quadratic_perp: float
    pinv_projection_norm: float
    perp_projection_norm: float
    perp_first_order: float
    second_order: float
    second_order_perp: float
    variation: float = math.inf
    variation_perp: float = math.inf
    cubic: float = math.inf
    cubic_perp: float = math.inf
    sym_first_order: float = math.inf
    hessian: float = math.inf
    hessian_perp: float = math.inf
    cubic_variation: float = math.inf
    cubic_variation_perp: float = math.inf
    third_order: float = math.inf
    third_order_perp: float = math.inf
    first_order: float = math.inf


def reference_forms(J0, dJ, p_d, R_d, features):
    """The level-independent constants of the structured bound (:class:`ReferenceForms`).

    Parameters
    ----------
    J0 : ndarray, shape (2n, 6)
        The image Jacobian at the reference, focal units.
    dJ : list of ndarray, shape (2n, 6)
        Its directional derivatives along ``(p_ec, w_ec)``.
    p_d : ndarray, shape (3,)
    R_d : ndarray, shape (3, 3)
    features : ndarray, shape (n, 3)
    """
    q0 = p_d + features @ R_d.T
    Ms = J0p, perp = projectors(J0)
    D0 = _projection_rows(q0)
    S = _polarised(R_d, features, q0[:, 2])
    M, Mp = J0p @ D0, perp @ D0
    A_e, A_f = [J0p @ d for d in dJ], [perp @ d for d in dJ]  # E's and F's first orders
    up = 1 + _ALLOW
    e2, f2 = second_order_lifts(Ms, p_d, R_d, features)
    var, var_p = _variation_lifts(Ms, p_d, R_d, features)
    cub, cub_p = cubic_lifts(Ms, D0, R_d, features, q0[:, 2])
    hess, hess_p = hessian_lifts(Ms, p_d, R_d, features)
    cvar, cvar_p = cubic_variation_lifts(Ms, p_d, R_d, features)
    e3, f3 = third_order_lifts(Ms, p_d, R_d, features)
    return ReferenceForms(quadratic=_lift_bound(M, S), quadratic_perp=_lift_bound(Mp, S),
                          pinv_projection_norm=float(np.linalg.norm(M, 2)) * up,
                          perp_projection_norm=float(np.linalg.norm(Mp, 2)) * up,
                          perp_first_order=_first_order_sup(A_f), first_order=_first_order_sup(A_e),
                          second_order=e2, second_order_perp=f2, variation=var, variation_perp=var_p,
                          cubic=cub, cubic_perp=cub_p, hessian=hess, hessian_perp=hess_p,
                          cubic_variation=cvar, cubic_variation_perp=cvar_p, third_order=e3, third_order_perp=f3,
                          sym_first_order=_symmetric_first_order_sup(A_e))


def structured_ratio(s, forms, pinv_norm, e_coeffs, jac_coeffs, features, z0, balls, intervals=256):
    """The structured bound of ``sup |n| / |e_e|`` on ``S_c``, ``s = sqrt(2c)`` (module docstring).

    The bound at a split ``(s_eta, s_x)`` of the level increases in both; its sup over the quarter
    circle ``s_eta^2 + s_x^2 = s^2`` is bounded on each of ``intervals`` arcs by its value at the
    arc's largest ``s_eta`` and largest ``s_x``.

    Parameters
    ----------
    s : float
        ``sqrt(2c)``.
    forms : ReferenceForms
    pinv_norm : float
        ``|J_0^+|``.
    e_coeffs : list of tuples of float
        Alternative bounds ``|E| = |J_0^+ (J - J_0)| <= sum_j e_j s_eta^(j+1)`` on the level (the least
        is used; < 1 at ``s_eta = s``).
    jac_coeffs : list of tuples of float
        The same for ``|F| = |(I - P_0)(J - J_0)|``.
    features : ndarray, shape (n, 3)
    z0 : ndarray, shape (n,)
        Depths of the feature points at the reference.
    balls : tuple of ndarray, shape (n,)
        ``(z_est, mu_est, z_true)``: the least depth and the largest ``sqrt(1 + |m|^2)`` of the
        estimated points, and the least depth of the true points, over their balls on the level.
    intervals : int
        Arcs of the quarter circle.

    Returns
    -------
    ratio : float
    parts : dict
        ``t1`` and ``t2`` (the two terms' bounds of ``|n| / |e_e|`` on the arc where their sum
        is largest) and the constants behind them.
    """
    z_est, mu_est, z_true = balls
    po_n, g = feature_lengths(features)
    lam, lam_p = forms.quadratic, forms.quadratic_perp
    # per feature, with s_x = |x| and s_eta the estimate error:
    v_size = po_n / 2 + g ** 2 / z_true                      # |v_i| <= s_x^2 v_size
    d_lip = 2 * mu_est * g / z_est ** 2                       # |D_i - D0_i| <= s_eta d_lip
    cubic = 2 * g * po_n * (0.5 + s / 4) / z_true + g ** 3 / (z_true * z_est)   # |v_i - q_i| <= s_x^3 cubic
    offset = 0.5 * po_n + 2 * g * po_n / z_est + g ** 3 / (z_est * z0)         # |q_i - q0_i| <= s_eta s_x^2 offset
    dv = math.sqrt(float(np.sum((d_lip * v_size) ** 2)))
    off, cub = math.sqrt(float(np.sum(offset ** 2))), math.sqrt(float(np.sum(cubic ** 2)))
    # |J0^+ r| <= s_x^2 (lam + a1 s_eta + a2 s_x), |P_perp r| <= s_x^2 (lam_p + b1 s_eta + b2 s_x)
    a1 = pinv_norm * dv + forms.pinv_projection_norm * off
    a2 = forms.pinv_projection_norm * cub
    b1 = dv + forms.perp_projection_norm * off
    b2 = forms.perp_projection_norm * cub
    # or through the estimate's exact first-order change (a lift) and a second-order rest: r = D v,
    # M D v = M D q(g_bar; x) + M D (v - q) with M D q expanded in the estimate about the reference
    kappa = 2 * math.asin(s / 2) / s
    rest = math.sqrt(float(np.sum(variation_rest(kappa, features, z_est, mu_est) ** 2)))
    cub_d = math.sqrt(float(np.sum((mu_est / z_est * cubic) ** 2)))
    # the arcs' corners: the largest s_eta and the largest s_x on each
    th = np.linspace(0.0, math.pi / 2, intervals + 1)
    se, sx = s * np.cos(th[:-1]), s * np.sin(th[1:])
    # sigma_min(I + E) from below: 1 - |E|, or the first order's symmetric part less the higher orders
    eps = _least(e_coeffs, se)
    higher = eps - e_coeffs[0][0] * se  # every alternative shares the exact first order
    one = np.maximum(1 - eps, np.sqrt(np.maximum(1 - kappa * forms.sym_first_order * se, 0)) - higher)
    phi = _least(jac_coeffs, se)
    # and M D (v - q) by norms, or as the exact cubic (a lift at the reference, its change with
    # the estimate) and a fourth-order rest (vfcert.certify.realloop.cubic)
    c_var, c_rest = (math.sqrt(float(np.sum((v * w) ** 2)))
                     for v, w in zip(cubic_constants(s, features, z0, z_est, mu_est, z_true), (1, mu_est / z_est)))
    c_rest2 = math.sqrt(float(np.sum(cubic_variation_rest(kappa, features, z_est, mu_est) ** 2)))
    third = np.minimum.reduce([np.full_like(se, pinv_norm * cub_d),
                               forms.cubic + pinv_norm * (c_var * se + c_rest * sx),
                               forms.cubic + kappa * forms.cubic_variation * se
                               + pinv_norm * (c_rest2 * se ** 2 + c_rest * sx)])
    third_p = np.minimum.reduce([np.full_like(se, cub_d), forms.cubic_perp + c_var * se + c_rest * sx,
                                 forms.cubic_perp + kappa * forms.cubic_variation_perp * se
                                 + c_rest2 * se ** 2 + c_rest * sx])
    # the second order in the estimate by norms, or exactly (a lift) with a third-order rest (vfcert.certify.realloop.hessian)
    rest3 = math.sqrt(float(np.sum(hessian_rest(kappa, features, z_est, mu_est) ** 2)))
    second = np.minimum(pinv_norm * rest, kappa ** 2 * forms.hessian + pinv_norm * rest3 * se) * se ** 2
    second_p = np.minimum(rest, kappa ** 2 * forms.hessian_perp + rest3 * se) * se ** 2
    j0r = sx * np.minimum(lam + a1 * se + a2 * sx,  # |J0^+ r| / s_x
                          lam + kappa * forms.variation * se + second + third * sx)
    pr = sx * np.minimum(lam_p + b1 * se + b2 * sx,  # |P_perp r| / s_x
                         lam_p + kappa * forms.variation_perp * se + second_p + third_p * sx)
    t1 = j0r / one
    # z = (A + F^T F)^-1 F^T y with A = J^T J - F^T F >= a = (sigma_min(J0) sigma_min(I + E))^2 gives
    # a |z|^2 <= |F z| - |F z|^2, so |z| <= phi / (a + phi^2) when phi <= sqrt(a), else 1 / (2 sqrt(a))
    root_a = one / pinv_norm
    t2 = np.where(phi <= root_a, phi / (root_a ** 2 + phi ** 2), 1 / (2 * root_a)) * (pr + phi * t1)
    k = np.sqrt(1 - sx * sx / 4)  # |e_e| >= k |x|
    up = (1 + _ALLOW) ** 2
    total = (t1 + t2) / k * up
    j = int(np.argmax(total))
    return float(total[j]), {"t1": float(t1[j] / k[j] * up), "t2": float(t2[j] / k[j] * up), "a1": a1, "a2": a2,
                             "b1": b1, "b2": b2, "kappa": kappa, "rest": rest, "cubic": cub_d, "rest3": rest3}
