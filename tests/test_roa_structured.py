"""The structured bound of the linearisation error: its identities exact, each of its bounds attacked.

The residual r and n are computed here through the camera model (projections of the true and
estimated points), never through the module under test.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from vfcert.certify.realloop.proof import _jacobian_derivatives, _n_ratio_parts, n_ratio_bound
from vfcert.certify.realloop.structured import _polarised, _projection_rows, quadratic_residual
from vfcert.lie import exp
from vfcert.camera import feature_points_camera, grid_features, image_jacobian, project
from vfcert.sim.roa.analysis import region_of_attraction
from vfcert.sim.roa.sampled import lengths_to_errors, linearisation_error, sample_level_set, sampled_n_ratio

PD = np.array([0.0, 0.0, 1.0])
PO = grid_features()


def _residual(p_d, R_d, p_ec, w_ec, p_ee, w_ee):
    """``r = f - f_bar - J(g_bar) e_e`` (focal units) by projecting the points, and J, e_e."""
    Rb, pb, Ree = exp(w_ec) @ R_d, p_d + p_ec, exp(w_ee)
    f = project(feature_points_camera((pb + p_ee)[None], (Rb @ Ree)[None], PO), 1.0)[0].ravel()
    fb = project(feature_points_camera(pb[None], Rb[None], PO), 1.0)[0].ravel()
    J = image_jacobian(pb[None], Rb[None], PO, 1.0)[0]
    th = np.linalg.norm(w_ee)
    e_e = np.concatenate([p_ee, np.sin(th) * w_ee / th if th > 0 else np.zeros(3)])
    return f - fb - J @ e_e, J, e_e


def _lengths(v):
    """|(p, u a)| of an error (p, w): u = 2 sin(theta/2)."""
    p, w = v
    return math.sqrt(p @ p + (2 * math.sin(np.linalg.norm(w) / 2)) ** 2)


def _level(c):
    """What the bounds on S_c are computed from: J0^+, the reference forms, s, kappa and the estimates' ball."""
    from vfcert.certify.realloop.proof import _point_bounds, feature_radii
    J0, dJ, forms = _jacobian_derivatives(PD, np.eye(3), PO)
    s = math.sqrt(2 * c)
    z_est, mu_est = _point_bounds(PD + PO, feature_radii(c, PO)[0])
    return np.linalg.pinv(J0), forms, s, 2 * math.asin(s / 2) / s, z_est, mu_est


def _unit_and_estimate(rng, s, low=0.3):
    """A random unit error x and a random estimate step eta = (p_ec, w_ec) of length in [low s, s], with its s_eta."""
    x = rng.normal(size=6)
    x /= np.linalg.norm(x)
    y = rng.normal(size=6)
    y *= s / np.linalg.norm(y) * rng.uniform(low, 1)
    p_ec, w_ec, _, _ = lengths_to_errors(np.concatenate([y, np.zeros(6)])[None])
    eta = np.concatenate([p_ec[0], w_ec[0]])
    return x, eta, _lengths((eta[:3], eta[3:]))


def test_the_quadratic_residual_is_the_second_order_part_of_r_and_its_polarisation_is_exact():
    rng = np.random.default_rng(0)
    q0 = PD + PO
    D0 = _projection_rows(q0)
    S = _polarised(np.eye(3), PO, q0[:, 2])
    for _ in range(10):
        x = rng.normal(size=6)
        x /= np.linalg.norm(x)
        q = quadratic_residual(x, np.eye(3), PO, q0[:, 2])
        assert np.allclose(np.einsum("a,jab,b->j", x, S, x), q, rtol=0, atol=1e-13)
        errs = []
        for t in (1e-2, 1e-3):
            p_ee, w_ee = lengths_to_errors(np.concatenate([np.zeros(6), t * x])[None])[2:]
            r, _, _ = _residual(PD, np.eye(3), np.zeros(3), np.zeros(3), p_ee[0], w_ee[0])
            errs.append(np.linalg.norm(r / t ** 2 - D0 @ q))
        assert errs[1] < errs[0] / 8  # the difference is third order: O(t)


def test_the_pseudoinverse_split_is_exact():
    # n = (I + E)^-1 J0^+ r + (J^T J)^-1 F^T ((I - P0) r - F t1), the identity the bound is built on
    rng = np.random.default_rng(1)
    J0 = image_jacobian(PD[None], np.eye(3)[None], PO, 1.0)[0]
    J0p = np.linalg.pinv(J0)
    perp = np.eye(18) - J0 @ J0p
    for _ in range(20):
        p_ec, w_ec, p_ee, w_ee = (rng.normal(size=3) * 0.04 for _ in range(4))
        r, J, _ = _residual(PD, np.eye(3), p_ec, w_ec, p_ee, w_ee)
        n, _ = linearisation_error(p_ec[None], w_ec[None], p_ee[None], w_ee[None], PD, np.eye(3), PO)
        E, F = J0p @ J - np.eye(6), perp @ J
        t1 = np.linalg.solve(np.eye(6) + E, J0p @ r)
        t2 = np.linalg.solve(J.T @ J, F.T @ (perp @ r - F @ t1))
        assert np.allclose(t1 + t2, n[0], rtol=0, atol=1e-12)


def test_the_lift_bounds_are_bounds_and_not_trivially_large():
    J0, _, forms = _jacobian_derivatives(PD, np.eye(3), PO)
    q0 = PD + PO
    D0 = _projection_rows(q0)
    J0p = np.linalg.pinv(J0)
    perp = np.eye(18) - J0 @ J0p
    rng = np.random.default_rng(2)
    X = rng.normal(size=(20000, 6))
    X /= np.linalg.norm(X, axis=1)[:, None]
    Q = np.array([quadratic_residual(x, np.eye(3), PO, q0[:, 2]) for x in X])
    sup, sup_perp = np.linalg.norm(Q @ (J0p @ D0).T, axis=1).max(), np.linalg.norm(Q @ (perp @ D0).T, axis=1).max()
    assert sup <= forms.quadratic <= 1.02 * sup  # the SDP certificate is tight here (the Gram lift: 1.47x)
    assert sup_perp <= forms.quadratic_perp <= 1.02 * sup_perp
    # the norm route pays |J0^+| sup |D0 q0(x)| on the same form: the structure is the point
    assert 10 * forms.quadratic < np.linalg.norm(J0p, 2) * np.linalg.norm(Q @ D0.T, axis=1).max()


@pytest.mark.parametrize("c", [1e-5, 1e-4, 4.1e-3])
def test_the_two_intermediate_bounds_hold_at_random_points(c):
    # |J0^+ r| <= s_x^2 (Lambda + a1 s_eta + a2 s_x) and |(I - P0) r| <= s_x^2 (Lambda_perp + b1 s_eta + b2 s_x)
    b, parts = _n_ratio_parts(c, PD, np.eye(3), PO)
    _, _, forms = _jacobian_derivatives(PD, np.eye(3), PO)
    J0 = image_jacobian(PD[None], np.eye(3)[None], PO, 1.0)[0]
    J0p = np.linalg.pinv(J0)
    perp = np.eye(18) - J0 @ J0p
    rng = np.random.default_rng(3)
    pts = sample_level_set(c, 1500, rng)
    P = np.linalg.norm(J0p, 2)
    worst = np.zeros(4)
    for k in range(1500):
        p_ec, w_ec, p_ee, w_ee = (v[k] for v in pts)
        se, sx = _lengths((p_ec, w_ec)), _lengths((p_ee, w_ee))
        r, _, _ = _residual(PD, np.eye(3), p_ec, w_ec, p_ee, w_ee)
        a, b = np.linalg.norm(J0p @ r) / sx ** 2, np.linalg.norm(perp @ r) / sx ** 2
        var = parts["kappa"] * se, parts["rest"] * se ** 2 + parts["cubic"] * sx  # the second alternative's terms
        worst = np.maximum(worst, [a / (forms.quadratic + parts["a1"] * se + parts["a2"] * sx),
                                   b / (forms.quadratic_perp + parts["b1"] * se + parts["b2"] * sx),
                                   a / (forms.quadratic + forms.variation * var[0] + P * var[1]),
                                   b / (forms.quadratic_perp + forms.variation_perp * var[0] + var[1])])
    assert np.all(worst <= 1) and np.all(worst > 0.02)


def test_the_structured_bound_holds_against_a_climbing_search_and_beats_the_norm_bound():
    for c in (1e-6, 1e-5, 1e-4, 4.1e-3):
        b = n_ratio_bound(c, PD, np.eye(3), PO)
        found, _ = sampled_n_ratio(c, PD, np.eye(3), PO, samples=3000, seed=4)
        assert 0 < found <= b.structured_ratio and b.ratio == min(b.norm_ratio, b.structured_ratio)
    small = n_ratio_bound(1e-6, PD, np.eye(3), PO)
    assert small.norm_ratio > 50 * small.structured_ratio


@pytest.mark.slow  # 20 poses, each with its own reference forms and SDP certificates (about 1 s a pose)
@settings(max_examples=20, deadline=None)
@given(x=st.floats(-0.15, 0.15), y=st.floats(-0.15, 0.15), z=st.floats(0.7, 1.5),
       w=st.tuples(*[st.floats(-0.3, 0.3)] * 3), c=st.floats(1e-6, 5e-3), seed=st.integers(0, 10 ** 6))
def test_the_structured_bound_holds_at_random_poses(x, y, z, w, c, seed):
    p_d, R_d = np.array([x, y, z]), exp(np.array(w))
    b = n_ratio_bound(c, p_d, R_d, PO)
    if not math.isfinite(b.structured_ratio):
        return
    rng = np.random.default_rng(seed)
    pts = sample_level_set(c, 300, rng)
    n, e = linearisation_error(*pts, p_d, R_d, PO)
    assert (np.linalg.norm(n, axis=1) / np.linalg.norm(e, axis=1)).max() <= b.structured_ratio


@pytest.mark.parametrize("kc,ke", [(24.0, 2.4), (72.0, 24.0)])
def test_the_proven_level_of_the_paper_gains(kc, ke):
    # 182x and 208x the norm bound's 2.2e-5 and 1.8e-5: 87-90 mm or 5.0-5.2 deg, 0.41-0.45 of the sampled level
    r = region_of_attraction(kc, ke, samples=500)
    assert 3.7e-3 < r.level_proven < 4.3e-3 and r.binding == "n"
    assert r.level_proven >= 0.4 * r.level_sampled
    assert r.proof["n_bound"]["structured_ratio"] <= r.rho_star < r.proof["n_bound"]["norm_ratio"]


def test_the_pinhole_and_jacobian_derivatives_match_finite_differences():
    from vfcert.certify.realloop.rank import pinhole_derivative, second_derivative

    def Dpi(q):
        return np.array([[1 / q[2], 0, -q[0] / q[2] ** 2], [0, 1 / q[2], -q[1] / q[2] ** 2]])
    rng = np.random.default_rng(5)
    h = 1e-4
    for _ in range(10):
        q, d = np.array([0.2, -0.1, 0.9]) + 0.1 * rng.normal(size=3), rng.normal(size=3)
        assert np.allclose(pinhole_derivative(q, d, 1), (Dpi(q + h * d) - Dpi(q - h * d)) / (2 * h), atol=1e-6)
        assert np.allclose(pinhole_derivative(q, d, 2), (Dpi(q + h * d) - 2 * Dpi(q) + Dpi(q - h * d)) / h ** 2,
                           atol=1e-4)
        p_d, R_d, eta = PD + 0.1 * rng.normal(size=3), exp(0.2 * rng.normal(size=3)), rng.normal(size=6)

        def J(t):
            return image_jacobian((p_d + t * eta[:3])[None], (exp(t * eta[3:]) @ R_d)[None], PO, 1.0)[0]
        assert np.allclose(second_derivative(p_d, R_d, PO, eta), (J(h) - 2 * J(0) + J(-h)) / h ** 2, atol=2e-4)


@pytest.mark.parametrize("c", [1e-4, 6.3e-4, 2e-3])
def test_the_third_order_rest_and_the_second_order_lifts_are_bounds(c):
    from vfcert.certify.realloop.rank import second_derivative, third_order_rest
    J0p, forms, s, kappa, z_est, mu_est = _level(c)
    J0, dJ, _ = _jacobian_derivatives(PD, np.eye(3), PO)
    rest = third_order_rest(s, kappa, PO, z_est, mu_est)
    rng = np.random.default_rng(6)
    worst = worst_lift = 0.0
    for _ in range(300):
        _, eta, _ = _unit_and_estimate(rng, s, low=0.5)
        J = image_jacobian((PD + eta[:3])[None], exp(eta[3:])[None], PO, 1.0)[0]
        H = second_derivative(PD, np.eye(3), PO, eta)
        R3 = J - J0 - np.tensordot(eta, np.array(dJ), 1) - H / 2
        worst = max(worst, max(np.linalg.norm(R3[2 * i:2 * i + 2], 2) / rest[i] for i in range(len(PO))))
        worst_lift = max(worst_lift, np.linalg.norm(J0p @ H, 2) / 2 / (eta @ eta) / forms.second_order)
    assert 0.01 < worst <= 1 and 0.2 < worst_lift <= 1


@pytest.mark.parametrize("c", [4.1e-3, 5e-3])
def test_the_rank_bound_holds_at_the_new_levels(c):
    b = n_ratio_bound(c, PD, np.eye(3), PO)
    J0 = image_jacobian(PD[None], np.eye(3)[None], PO, 1.0)[0]
    P = np.linalg.pinv(J0)
    p_ec, w_ec, _, _ = sample_level_set(c, 600, np.random.default_rng(7))
    J = image_jacobian(PD + p_ec, exp(w_ec), PO, 1.0)
    worst = max(np.linalg.norm(P @ (Ji - J0), 2) for Ji in J)
    assert worst <= b.e_bound < 1


def _Dq(eta, x, p_d=PD, R_d=np.eye(3)):
    """``col_i(D_i q_i)`` at the estimate ``(p_d + p_ec, exp(w_ec) R_d)``: the quadratic residual's image."""
    Rb = exp(eta[3:]) @ R_d
    qb = p_d + eta[:3] + PO @ Rb.T
    return _projection_rows(qb) @ quadratic_residual(x, Rb, PO, qb[:, 2])


@pytest.mark.parametrize("c", [1e-4, 1.1e-3, 3e-3])
def test_the_variation_lift_and_its_rest_are_bounds(c):
    from vfcert.certify.realloop.structured import variation_rest
    J0p, forms, s, kappa, z_est, mu_est = _level(c)
    rest = variation_rest(kappa, PO, z_est, mu_est)
    rng = np.random.default_rng(8)
    worst_lift = worst_rest = 0.0
    for _ in range(200):
        x, eta, se = _unit_and_estimate(rng, s)
        h = 1e-5
        deriv = (_Dq(h * eta, x) - _Dq(-h * eta, x)) / (2 * h)
        worst_lift = max(worst_lift, np.linalg.norm(J0p @ deriv) / np.linalg.norm(eta) / forms.variation)
        R2 = _Dq(eta, x) - _Dq(np.zeros(6), x) - deriv
        worst_rest = max(worst_rest, max(np.linalg.norm(R2[2 * i:2 * i + 2]) / (rest[i] * se ** 2)
                                         for i in range(len(PO))))
    assert 0.3 < worst_lift <= 1 and 0.01 < worst_rest <= 1


def _v(eta, p_ee, w_ee, p_d=PD, R_d=np.eye(3)):
    """``col_i(v_i)`` written out: ``R_bar (sym R_ee - I) p_oi - (d_zi / z_i) d_i``, with the estimate's depths."""
    Rb, Ree = exp(eta[3:]) @ R_d, exp(w_ee)
    qb = p_d + eta[:3] + PO @ Rb.T
    S = 0.5 * (Ree + Ree.T) - np.eye(3)
    out = []
    for p, q in zip(PO, qb):
        d = p_ee + Rb @ (Ree - np.eye(3)) @ p
        out.append(Rb @ S @ p - d[2] / (q[2] + d[2]) * d)
    return np.concatenate(out), Rb, qb


def test_the_cubic_residual_is_the_third_order_part_of_v():
    from vfcert.certify.realloop.cubic import cubic_residual
    rng = np.random.default_rng(9)
    for _ in range(5):
        x = rng.normal(size=6)
        x /= np.linalg.norm(x)
        eta = 0.05 * rng.normal(size=6)
        errs = []
        for t in (2e-2, 2e-3):
            p_ee, w_ee = lengths_to_errors(np.concatenate([np.zeros(6), t * x])[None])[2:]
            v, Rb, qb = _v(eta, p_ee[0], w_ee[0])
            q = quadratic_residual(t * x, Rb, PO, qb[:, 2])
            errs.append(np.linalg.norm((v - q) / t ** 3 - cubic_residual(x, Rb, PO, qb[:, 2])))
        assert errs[1] < errs[0] / 8  # the rest is fourth order


@pytest.mark.parametrize("c", [1e-4, 1.9e-3, 4e-3])
def test_the_cubic_lift_and_constants_are_bounds(c):
    from vfcert.certify.realloop.cubic import cubic_constants, cubic_residual
    from vfcert.certify.realloop.proof import _point_bounds, feature_radii
    J0, _, forms = _jacobian_derivatives(PD, np.eye(3), PO)
    J0p = np.linalg.pinv(J0)
    q0 = PD + PO
    D0 = _projection_rows(q0)
    s = math.sqrt(2 * c)
    r_est, r_true = feature_radii(c, PO)
    z_est, mu_est = _point_bounds(q0, r_est)
    z_true, _ = _point_bounds(q0, r_true)
    var, quart = cubic_constants(s, PO, q0[:, 2], z_est, mu_est, z_true)
    rng = np.random.default_rng(10)
    pts = sample_level_set(c, 400, rng)
    worst = np.zeros(3)
    for k in range(400):
        p_ec, w_ec, p_ee, w_ee = (v[k] for v in pts)
        eta, se, sx = np.concatenate([p_ec, w_ec]), _lengths((p_ec, w_ec)), _lengths((p_ee, w_ee))
        x = np.concatenate([p_ee, w_ee / np.linalg.norm(w_ee) * 2 * math.sin(np.linalg.norm(w_ee) / 2)])
        v, Rb, qb = _v(eta, p_ee, w_ee)
        cub = cubic_residual(x, Rb, PO, qb[:, 2])
        rest = v - quadratic_residual(x, Rb, PO, qb[:, 2]) - cub
        change = _projection_rows(qb) @ cub - D0 @ cubic_residual(x, np.eye(3), PO, q0[:, 2])
        worst = np.maximum(worst, [
            np.linalg.norm(J0p @ D0 @ cubic_residual(x, np.eye(3), PO, q0[:, 2])) / sx ** 3 / forms.cubic,
            max(np.linalg.norm(change[2 * i:2 * i + 2]) / (var[i] * se * sx ** 3) for i in range(len(PO))),
            max(np.linalg.norm(rest[3 * i:3 * i + 3]) / (quart[i] * sx ** 4) for i in range(len(PO)))])
    assert np.all(worst <= 1) and np.all(worst > 0.01)


@pytest.mark.parametrize("c", [1e-4, 2.4e-3, 5e-3])
def test_the_second_order_change_with_the_estimate_and_its_rest_are_bounds(c):
    from vfcert.certify.realloop.hessian import hessian_rest, path_second_derivative
    J0p, forms, s, kappa, z_est, mu_est = _level(c)
    rest = hessian_rest(kappa, PO, z_est, mu_est)
    rng = np.random.default_rng(11)
    worst = np.zeros(3)
    for _ in range(150):
        x, eta, se = _unit_and_estimate(rng, s)
        h = 1e-3 / np.linalg.norm(eta)  # a step of 1e-3 along eta
        H = path_second_derivative(PD, np.eye(3), PO, eta, x[None])[0]
        fd = (_Dq(h * eta, x) - 2 * _Dq(np.zeros(6), x) + _Dq(-h * eta, x)) / h ** 2
        worst[0] = max(worst[0], np.linalg.norm(H - fd) / np.linalg.norm(H) * 1e3)  # finite differences agree
        worst[1] = max(worst[1], np.linalg.norm(J0p @ H) / 2 / (eta @ eta) / forms.hessian)
        d1 = (_Dq(h * eta, x) - _Dq(-h * eta, x)) / (2 * h)
        R3 = _Dq(eta, x) - _Dq(np.zeros(6), x) - d1 - H / 2
        worst[2] = max(worst[2], max(np.linalg.norm(R3[2 * i:2 * i + 2]) / (rest[i] * se ** 3) for i in range(len(PO))))
    assert worst[0] < 1 and 0.2 < worst[1] <= 1 and 0.01 < worst[2] <= 1


@pytest.mark.parametrize("c", [1e-4, 3.4e-3, 6e-3])
def test_the_third_order_of_j_and_its_fourth_order_rest_are_bounds(c):
    from vfcert.certify.realloop.rank import pinhole_derivative, second_derivative, third_derivative, fourth_order_rest
    J0p, forms, s, kappa, z_est, mu_est = _level(c)
    J0, dJ, _ = _jacobian_derivatives(PD, np.eye(3), PO)
    perp = np.eye(18) - J0 @ J0p
    rest = fourth_order_rest(s, kappa, PO, z_est, mu_est)
    rng = np.random.default_rng(12)
    worst = np.zeros(4)
    for _ in range(150):
        _, eta, _ = _unit_and_estimate(rng, s, low=0.5)
        h = 1e-3 / np.linalg.norm(eta)

        def J(t):
            return image_jacobian((PD + t * eta[:3])[None], exp(t * eta[3:])[None], PO, 1.0)[0]
        T3 = third_derivative(PD, np.eye(3), PO, eta)
        fd = (J(2 * h) - 2 * J(h) + 2 * J(-h) - J(-2 * h)) / (2 * h ** 3)
        worst[0] = max(worst[0], np.linalg.norm(T3 - fd) / np.linalg.norm(T3) * 1e3)
        n3 = np.linalg.norm(eta) ** 3
        worst[1] = max(worst[1], np.linalg.norm(J0p @ T3, 2) / 6 / n3 / forms.third_order)
        worst[2] = max(worst[2], np.linalg.norm(perp @ T3, 2) / 6 / n3 / forms.third_order_perp)
        R4 = (J(1.0) - J0 - np.tensordot(eta, np.array(dJ), 1) - second_derivative(PD, np.eye(3), PO, eta) / 2
              - T3 / 6)
        worst[3] = max(worst[3], max(np.linalg.norm(R4[2 * i:2 * i + 2], 2) / rest[i] for i in range(len(PO))))
    assert worst[0] < 1 and np.all(worst[1:] <= 1) and np.all(worst[1:] > 0.01)
    # the pinhole's third derivative along a line
    q, d, h = np.array([0.1, -0.2, 0.9]), np.array([0.3, 0.5, -0.4]), 1e-3
    D = [pinhole_derivative(q + t * d, d, 1) for t in (-h, 0.0, h)]  # D' along the line, differentiated twice
    assert np.allclose(pinhole_derivative(q, d, 3), (D[0] - 2 * D[1] + D[2]) / h ** 2, atol=1e-4)


@pytest.mark.parametrize("c", [1e-4, 3.4e-3, 6e-3])
def test_the_cubic_s_change_with_the_estimate_is_bounded(c):
    from vfcert.certify.realloop.cubic import _polarised_cubic, cubic_residual, cubic_variation_rest
    J0p, forms, s, kappa, z_est, mu_est = _level(c)
    rest = cubic_variation_rest(kappa, PO, z_est, mu_est)
    perp = np.eye(18) - image_jacobian(PD[None], np.eye(3)[None], PO, 1.0)[0] @ J0p

    def Dc(eta, x):
        Rb = exp(eta[3:])
        qb = PD + eta[:3] + PO @ Rb.T
        return _projection_rows(qb) @ cubic_residual(x, Rb, PO, qb[:, 2])
    rng = np.random.default_rng(13)
    worst = np.zeros(3)
    T = _polarised_cubic(np.eye(3), PO, PD[2] + PO[:, 2])
    x = rng.normal(size=6)
    assert np.allclose(np.einsum("jabc,a,b,c->j", T, x, x, x), cubic_residual(x, np.eye(3), PO, PD[2] + PO[:, 2]),
                       atol=1e-13)
    for _ in range(150):
        x, eta, se = _unit_and_estimate(rng, s)
        h = 1e-3 / np.linalg.norm(eta)
        d1 = (Dc(h * eta, x) - Dc(-h * eta, x)) / (2 * h)
        worst[0] = max(worst[0], np.linalg.norm(J0p @ d1) / np.linalg.norm(eta) / forms.cubic_variation)
        worst[1] = max(worst[1], np.linalg.norm(perp @ d1) / np.linalg.norm(eta) / forms.cubic_variation_perp)
        R2 = Dc(eta, x) - Dc(np.zeros(6), x) - d1
        worst[2] = max(worst[2], max(np.linalg.norm(R2[2 * i:2 * i + 2]) / (rest[i] * se ** 2) for i in range(len(PO))))
    assert np.all(worst <= 1) and np.all(worst > 0.01)


def test_the_sdp_certificate_is_a_bound_and_tight_where_the_gram_lift_is_not():
    from vfcert.certify.realloop.sos import product_keys, sup_of_square_form, sup_on_spheres
    # (x^T x)^2 = 1 on the unit sphere: the Gram lift says 6 (|vec I|^2), the certificate 1
    v = np.eye(6).ravel()
    b = sup_of_square_form(np.outer(v, v), 6)
    assert 1.0 <= b < 1 + 1e-6 and np.linalg.eigvalsh(np.outer(v, v))[-1] == pytest.approx(6)
    rng = np.random.default_rng(14)
    for _ in range(3):
        W = rng.normal(size=(4, 36))
        L = W.T @ W
        X = rng.normal(size=(20000, 6))
        X /= np.linalg.norm(X, axis=1)[:, None]
        Y = np.einsum("na,nb->nab", X, X).reshape(-1, 36)
        found = np.max(np.einsum("ni,ij,nj->n", Y, L, Y))
        assert found <= sup_of_square_form(L, 6) <= np.linalg.eigvalsh(L)[-1] * (1 + 1e-12)
        A = rng.normal(size=(6, 5, 6))
        Q = np.einsum("kia,lib->kalb", A, A).reshape(36, 36)
        E = rng.normal(size=(20000, 6))
        E /= np.linalg.norm(E, axis=1)[:, None]
        found = max(np.linalg.norm(np.tensordot(e, A, 1) @ x) ** 2 for e, x in zip(E[:3000], X[:3000]))
        assert found <= sup_on_spheres(Q, product_keys(6, 6)) <= np.linalg.eigvalsh(Q)[-1] * (1 + 1e-12)


@pytest.mark.slow  # 10 layouts, each with its own reference forms and a refined sampled supremum
@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10 ** 6), n=st.integers(4, 12), c=st.floats(1e-6, 3e-3))
def test_the_structured_bound_holds_for_random_layouts(seed, n, c):
    # non-planar targets of 4-12 points in a 0.3 m cube at 1 m: every term of the structured bound is exercised
    rng = np.random.default_rng(seed)
    po = rng.uniform(-0.15, 0.15, size=(n, 3))
    b = n_ratio_bound(c, PD, np.eye(3), po)
    if not math.isfinite(b.structured_ratio):
        return
    found, _ = sampled_n_ratio(c, PD, np.eye(3), po, samples=400, seed=seed, refine=4)
    assert found <= b.structured_ratio
