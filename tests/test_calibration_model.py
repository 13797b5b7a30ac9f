"""The Taylor models of the closed loop's Jacobian over a calibration box: exact first order, proven rests.

The first derivatives are checked against central differences of the simulator's own Jacobian
(:func:`vfcert.sim.calibration.equilibrium.closed_loop_jacobian` at Newton's equilibrium); every
proven number (dev, rem, the equilibrium's ball, the rests of the three blocks) is attacked at
random points and at vertices of the box and must hold at every one.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from vfcert.certify.realloop import taylor
from vfcert.certify.realloop.calibration_model import box_jacobian
from vfcert.sim.calibration.equilibrium import biased_equilibrium, closed_loop_jacobian

from vfcert.camera import grid_features, image_jacobian, pinhole_jacobian
from vfcert.lie import log

PO = grid_features()
PD = np.array([0.0, 0.0, 1.0])
I3, I6 = np.eye(3), np.eye(6)


def test_the_pinholes_derivatives_are_its_complex_step_ones():
    c = np.array([0.13, -0.07, 0.9])
    _, d1, d2, d3 = taylor._pi_derivs(c)
    h = 1e-30
    assert np.allclose(d1, pinhole_jacobian(c), rtol=1e-14, atol=0)
    for k in range(3):
        ck = c.astype(complex)
        ck[k] += 1j * h
        assert np.allclose(d1[:, k], (ck[:2] / ck[2]).imag / h, rtol=1e-13, atol=1e-15)
        assert np.allclose(d2[:, :, k], pinhole_jacobian(ck).imag / h, rtol=1e-13, atol=1e-15)
        d2k = np.zeros((2, 3, 3), complex)
        x, y, z = ck
        for a, ca in ((0, x), (1, y)):  # D^2 pi written out, complex-stepped once more
            d2k[a, a, 2] = d2k[a, 2, a] = -1 / z ** 2
            d2k[a, 2, 2] = 2 * ca / z ** 3
        assert np.allclose(d3[:, :, :, k], d2k.imag / h, rtol=1e-13, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(0.5, 2.0), st.floats(0.0, 0.3),
       st.integers(0, 2 ** 31 - 1))
def test_the_pinholes_sups_hold_everywhere_in_the_ball(x, y, z, s, seed):
    c0 = np.array([x, y, z])
    sups = taylor._pi_sups(c0, s)
    if sups is None:
        assert z - s <= 0
        return
    rng = np.random.default_rng(seed)
    v = rng.normal(size=3)
    c = c0 + s * rng.uniform() ** (1 / 3) * v / np.linalg.norm(v)
    d = taylor._pi_derivs(c)
    for k in range(3):
        assert np.linalg.norm(d[k + 1]) <= sups[k] * (1 + 1e-12)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2 ** 31 - 1), st.floats(0.01, 0.2), st.floats(0.0, 0.05))
def test_a_models_dev_and_rem_hold_at_random_points_of_its_domain(seed, r, s):
    # the image of one feature as the model builds it, against its direct evaluation
    rng = np.random.default_rng(seed)
    dom = taylor.Domain(np.eye(3), r, s, 2)
    C = rng.normal(size=(3, 5)) * 0.1
    c = taylor.variables(dom, range(5), C, offset=np.array([0.05, -0.1, 1.0]))
    lam = taylor.variables(dom, [3], [0.5], offset=1.0)
    f = taylor.einsum(",i->i", lam, taylor.pinhole(c, 0))
    J = taylor.einsum(",ij->ij", lam, taylor.pinhole(c, 1))
    G = taylor.inverse(taylor.einsum("ai,aj->ij", J, J) + np.eye(3))
    for _ in range(20):
        z = rng.normal(size=3)
        z *= r * rng.uniform() / np.linalg.norm(z)
        v = np.concatenate([z, rng.uniform(-s, s, size=2)])
        cv = c.c0 + C @ v
        lv = 1.0 + 0.5 * v[3]
        fv, Jv = lv * cv[:2] / cv[2], lv * pinhole_jacobian(cv)
        Gv = np.linalg.inv(Jv.T @ Jv + np.eye(3))
        for m, true in ((f, fv), (J, Jv), (G, Gv)):
            assert np.linalg.norm(true - m.c0) <= m.dev * (1 + 1e-9) + 1e-12
            assert np.linalg.norm(true - m.c0 - m.c1 @ v) <= m.rem * (1 + 1e-9) + 1e-12


@pytest.fixture(scope="module")
def small_box():
    return box_jacobian(24 * I6, 2.4 * I6, PD, I3, PO, 1e-4, 1e-5)


def _jacobian_at(phi, focal, layout, Kc=24 * I6, Ke=2.4 * I6):
    eps, delta = focal * phi[0], (layout * phi[1:]).reshape(PO.shape)
    eq = biased_equilibrium(PD, I3, PO, eps, delta)
    return closed_loop_jacobian(Kc, Ke, eq, PO, eps, delta)[0], eq


def test_the_first_derivatives_are_the_simulators(small_box):
    # central differences of the simulator's Jacobian along random directions of the box
    rng = np.random.default_rng(3)
    for _ in range(3):
        phi = rng.uniform(-1, 1, size=28)
        h = 1e-2
        dA = (_jacobian_at(h * phi, 1e-4, 1e-5)[0] - _jacobian_at(-h * phi, 1e-4, 1e-5)[0]) / (2 * h)
        lin = np.einsum("k,kij->ij", phi, small_box.A_j)
        assert np.abs(dA - lin).max() <= 1e-3 * np.abs(lin).max()


def test_the_rest_and_the_ball_hold_at_vertices_of_the_box(small_box):
    J0 = image_jacobian(PD[None], I3[None], PO, 800.0)[0]
    _, sv, Vt = np.linalg.svd(J0, full_matrices=False)
    W = sv[:, None] * Vt
    bound = sum(np.linalg.norm(E, 2) * eta * np.linalg.norm(F, 2) for E, F, eta in small_box.blocks.values())
    rng = np.random.default_rng(5)
    for _ in range(8):
        phi = rng.choice([-1.0, 1.0], size=28)
        A, eq = _jacobian_at(phi, 1e-4, 1e-5)
        rest = A - small_box.A0 - np.einsum("k,kij->ij", phi, small_box.A_j)
        assert np.linalg.norm(rest, 2) <= bound
        y = np.concatenate([eq.p - PD, log(eq.R)])
        assert np.linalg.norm(W @ y) <= small_box.terms["radius_px"]
        assert np.linalg.norm(W @ y - small_box.z1 @ phi) <= small_box.rho


def test_a_box_whose_ball_does_not_close_is_refused():
    # the isotropic ball bounds the rotation's curvature in every direction: it closes on small boxes only
    assert box_jacobian(24 * I6, 2.4 * I6, PD, I3, PO, 0.02 * 0.02, 0.002 * 0.02) is None
    assert box_jacobian(24 * I6, 2.4 * I6, PD, I3, PO, 0.02 * 0.002, 0.002 * 0.002) is not None
    assert math.isfinite(box_jacobian(24 * I6, 2.4 * I6, PD, I3, PO, 0.0, 0.0).rho)
