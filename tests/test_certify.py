"""Certificates: the paper's values, closed form against SDP and eigenvalues, invariances."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from vfcert.certify import certify_gains, gamma_theorem2, K, P
from vfcert.certify.certificate import (gamma_tight_for_alpha, tight_lmi)
from vfcert.certify.checks import lambda_min
from vfcert.certify.kinds.tight import best_scaled_storage
from vfcert.errors import NotCertifiableError, InvalidInputError
from vfcert.certify.model import E0
from vfcert.lie import hat, vee
from conftest import PAPER_PD, PAPER_GAINS, random_rotation

I6 = np.eye(6)

# Exact minima of gamma with P(gamma) >= 0 at p_d = [0, 0, 1] (closed form of docs/theory.rst,
# 2/s = 1/k_e + 1/(k_c (3 - sqrt 5)/2 - 1/2)); the paper rounds them up to 0.61 and 0.21.
EXACT = {(24.0, 2.4): 0.6020290851506674, (72.0, 24.0): 0.20239244407704157}


def _closed_form_scalar(kc, ke):
    sig2 = (3 - np.sqrt(5)) / 2  # lambda_min(B^T B) for |p_d| = 1
    s = 2 / (1 / ke + 1 / (kc * sig2 - 0.5))
    return 1 / np.sqrt(s - 1)


@pytest.mark.parametrize("kc,ke,paper_gamma", PAPER_GAINS)
def test_paper_gammas_hold_and_exact_minima(kc, ke, paper_gamma):
    # Section 6: P(0.61) >= 0 for K_c = 24 I, K_e = 2.4 I; P(0.21) >= 0 for 72 I, 24 I
    assert np.linalg.eigvalsh(P(kc * I6, ke * I6, PAPER_PD, paper_gamma))[0] > 0
    g = gamma_theorem2(kc * I6, ke * I6, PAPER_PD)
    assert g == pytest.approx(EXACT[(kc, ke)], rel=1e-12)
    assert g == pytest.approx(_closed_form_scalar(kc, ke), rel=1e-12)
    assert g < paper_gamma
    # both sides of the boundary
    eps = 1e-6
    assert np.linalg.eigvalsh(P(kc * I6, ke * I6, PAPER_PD, g * (1 + eps)))[0] >= 0
    assert np.linalg.eigvalsh(P(kc * I6, ke * I6, PAPER_PD, g * (1 - eps)))[0] < 0


@pytest.mark.parametrize("kc,ke,_", PAPER_GAINS)
def test_certificate_paper_gains(kc, ke, _):
    c = certify_gains(kc * I6, ke * I6, PAPER_PD)
    assert c.verified and c.invariance == "exact"
    assert c.gamma_theorem2 >= EXACT[(kc, ke)] and c.gamma_theorem2 == pytest.approx(EXACT[(kc, ke)], rel=1e-9)
    assert c.margin_theorem2 >= 0 and c.margin_tight >= 0
    assert c.gamma_linear <= c.gamma_tight <= c.gamma_theorem2
    # the tight certificate at its alpha: boundary on both sides
    Kc = K(kc * I6, ke * I6, PAPER_PD)
    assert np.linalg.eigvalsh(tight_lmi(Kc, c.alpha, c.gamma_tight))[0] >= 0
    assert np.linalg.eigvalsh(tight_lmi(Kc, c.alpha, c.gamma_tight * (1 - 1e-6)))[0] < 0
    # gamma_linear is sigma_max(K^-1 E0)
    assert c.gamma_linear == pytest.approx(np.linalg.svd(np.linalg.solve(Kc, E0()), compute_uv=False)[0], rel=1e-9)


def test_paper_gains_tight_and_linear_values():
    # Pinned from this implementation (SDP to ~1e-8, python-control H-inf norm): the
    # weighted storage closes the gap to the linear floor for both paper gain sets.
    c1 = certify_gains(24 * I6, 2.4 * I6, PAPER_PD)
    c2 = certify_gains(72 * I6, 24 * I6, PAPER_PD)
    assert c1.gamma_linear == pytest.approx(0.53694881899, rel=1e-9)
    assert c2.gamma_linear == pytest.approx(0.08608468217, rel=1e-9)
    assert c1.gamma_tight == pytest.approx(c1.gamma_linear, rel=1e-6)
    assert c2.gamma_tight == pytest.approx(c2.gamma_linear, rel=1e-6)


def test_alpha_one_gives_theorem2():
    Kc = K(24 * I6, 2.4 * I6, PAPER_PD)
    assert gamma_tight_for_alpha(Kc, np.ones(4)) == pytest.approx(EXACT[(24.0, 2.4)], rel=1e-12)


def test_closed_form_against_sdp_and_bisection(rng):
    import cvxpy as cp
    for _ in range(3):
        p = rng.uniform([-0.5, -0.5, 0.3], [0.5, 0.5, 2.0])
        kc, ke = rng.uniform(5, 80), rng.uniform(2, 40)
        g = gamma_theorem2(kc * I6, ke * I6, p)
        # plain SDP: maximise s with P(s) >= 0 at fixed gains
        s = cp.Variable()
        Km = K(kc * I6, ke * I6, p)
        D = cp.hstack([np.zeros(6), 0.5 * s * np.ones(6)])
        prob = cp.Problem(cp.Maximize(s), [Km - 0.5 * np.diag(np.r_[np.ones(6), np.zeros(6)]) - cp.diag(D) >> 0])
        from vfcert.certify.solver import solve_clarabel
        assert solve_clarabel(prob, "plain SDP")["status"] == cp.OPTIMAL
        assert 1 / np.sqrt(s.value - 1) == pytest.approx(g, rel=1e-6)
        # bisection on the smallest eigenvalue
        lo, hi = g * 0.5, g * 2
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if np.linalg.eigvalsh(P(kc * I6, ke * I6, p, mid))[0] >= 0 else (mid, hi)
        assert hi == pytest.approx(g, rel=1e-9)


def test_gamma_independent_of_R_d(rng):
    base = certify_gains(24 * I6, 2.4 * I6, PAPER_PD)
    for _ in range(3):
        c = certify_gains(24 * I6, 2.4 * I6, PAPER_PD, R_d=random_rotation(rng))
        assert c.gamma_theorem2 == base.gamma_theorem2
        assert c.gamma_linear == pytest.approx(base.gamma_linear, rel=1e-12)


def test_spectrum_of_P_independent_of_R_bar_for_admissible_K_e(rng):
    Kep = np.array([[3.0, 0.5, 0.1], [0.5, 2.0, 0.2], [0.1, 0.2, 4.0]])
    Ke = np.zeros((6, 6)); Ke[:3, :3] = Kep; Ke[3:, 3:] = 2.5 * np.eye(3)
    Kc = np.diag([20, 25, 30, 15, 18, 22.0])
    ref = np.linalg.eigvalsh(P(Kc, Ke, PAPER_PD, 0.7))
    for _ in range(5):
        lam = np.linalg.eigvalsh(P(Kc, Ke, PAPER_PD, 0.7, R_bar=random_rotation(rng)))
        np.testing.assert_allclose(lam, ref, atol=1e-12 * np.abs(ref).max())


def test_isotropic_floor_is_sound_over_sampled_R_bar(rng):
    Kc = 24 * I6
    Ke = np.diag([2.4, 2.4, 2.4, 2.0, 3.0, 6.0])
    c = certify_gains(Kc, Ke, [0.1, -0.05, 0.9])
    assert c.invariance == "isotropic-floor"
    assert np.allclose(c.K_e_certified[3:, 3:], 2.0 * np.eye(3))
    worst = np.inf
    for _ in range(300):
        worst = min(worst, np.linalg.eigvalsh(P(Kc, Ke, c.p_d, c.gamma_theorem2, R_bar=random_rotation(rng)))[0])
    assert worst >= 0
    # and the floor is not vacuous: at R_bar = I the anisotropic gains certify less
    assert gamma_theorem2(Kc, Ke, c.p_d) < c.gamma_theorem2


def test_coupled_K_e_refused():
    Ke = 2.4 * I6
    Ke[0, 4] = Ke[4, 0] = 0.3
    with pytest.raises(NotCertifiableError, match="couples"):
        certify_gains(24 * I6, Ke, PAPER_PD)


def test_no_finite_gamma_says_why():
    # the closed form of the paper's storage refuses, naming the condition that failed
    with pytest.raises(NotCertifiableError, match=r"B\^T K_c B"):
        gamma_theorem2(0.5 * I6, 2.4 * I6, PAPER_PD)
    with pytest.raises(NotCertifiableError, match="K_e"):
        gamma_theorem2(24 * I6, 0.4 * I6, PAPER_PD)


@pytest.mark.parametrize("kc,ke,pd", [(0.5, 2.4, PAPER_PD), (24, 0.4, PAPER_PD), (2, 2, [0, 0, 2]),
                                      (0.6, 0.6, PAPER_PD), (0.05, 3, [0.3, -0.2, 1.5])])
def test_weighted_storage_stands_on_its_own(kc, ke, pd):
    # lambda_min(B^T K_c B) <= 1/2 or K_e too small: Theorem 2's storage certifies nothing, the
    # weighted storage (a multiple of it, at least) certifies a finite gamma for every K > 0
    cert = certify_gains(kc * I6, ke * I6, pd)
    t2, t = cert.bounds["theorem2"], cert.bounds["tight"]
    assert t2.gamma is None and t2.status.startswith("unavailable: no finite gamma with the paper's storage")
    Km = K(kc * I6, ke * I6, pd)
    assert t.available and cert.verified and cert.gamma_linear <= t.gamma
    alpha = cert.alpha
    assert lambda_min(tight_lmi(Km, alpha, t.gamma)) >= 0  # at the printed value
    assert lambda_min(tight_lmi(Km, alpha, t.gamma * (1 - 1e-6))) < 0  # and not below it
    assert best_scaled_storage(Km, np.ones(4))[1] < np.inf  # the solver-free fallback is finite too


def test_issue_small_gains_reach_the_floor():
    # vfcert gamma --pd 0 0 2 --kc 2 --ke 2: the weighted storage certifies the linear floor 4.4888
    cert = certify_gains(2 * I6, 2 * I6, [0, 0, 2])
    assert cert.gamma_tight == pytest.approx(4.4888188, rel=1e-6)
    assert cert.gamma_tight <= cert.gamma_linear * (1 + 1e-8)


@pytest.mark.parametrize("bad,msg", [
    (dict(p_d=[0, 0, np.nan]), "finite"), (dict(p_d=[0, 0]), r"shape \(3,\)"),
    (dict(p_d=[0, 0, -1]), "z > 0"), (dict(K_c=-24 * I6), "positive definite"),
    (dict(K_c=np.triu(np.ones((6, 6))) + 24 * I6), "symmetric"), (dict(K_e=np.eye(5)), r"\(6, 6\)"),
])
def test_bad_input(bad, msg):
    args = dict(K_c=24 * I6, K_e=2.4 * I6, p_d=PAPER_PD)
    args.update(bad)
    with pytest.raises(InvalidInputError, match=msg):
        certify_gains(**args)


def test_hat_vee_identities(rng):
    a, b = rng.normal(size=(2, 5, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", hat(a), b), np.cross(a, b), atol=1e-12)
    np.testing.assert_allclose(vee(hat(a)), a, atol=1e-15)
    with pytest.raises(InvalidInputError, match=r"\(\.\.\., 3\)"):
        hat(np.zeros(4))


@settings(max_examples=25, deadline=None)
@given(x=st.floats(-0.6, 0.6), y=st.floats(-0.6, 0.6), z=st.floats(0.3, 2.5),
       kc=st.lists(st.floats(3.0, 100.0), min_size=6, max_size=6),
       kep=st.lists(st.floats(1.0, 50.0), min_size=3, max_size=3), ker=st.floats(1.0, 50.0))
def test_property_order_of_the_three_gammas(x, y, z, kc, kep, ker):
    Kc, Ke = np.diag(kc), np.diag(kep + [ker] * 3)
    c = certify_gains(Kc, Ke, [x, y, z])  # K > 0: the weighted storage always certifies
    assert c.gamma_linear <= c.gamma_tight * (1 + 1e-9)
    if c.gamma_theorem2 is None:
        with pytest.raises(NotCertifiableError):
            gamma_theorem2(Kc, Ke, c.p_d)
        return
    assert c.gamma_tight <= c.gamma_theorem2
    assert np.linalg.eigvalsh(P(Kc, Ke, c.p_d, c.gamma_theorem2))[0] >= 0
    assert np.linalg.eigvalsh(P(Kc, Ke, c.p_d, c.gamma_theorem2 * (1 - 1e-6)))[0] < 0
