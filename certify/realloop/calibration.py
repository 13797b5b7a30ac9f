"""A proof that the loop is locally stable for every calibration error of a tolerance box.

The box: the observer's focal length is ``(1 + eps)`` times the camera's with
``|eps| <= focal``, and every coordinate of its feature layout is off by at most
``layout`` metres. The proof has three parts, each a bound that holds for every point of
the box (no sampling):

1. **The equilibrium exists and is near the reference.** The rest pose solves
   ``F(y) = J_m^+ (f(y) - f_m) = 0`` (``y = (dp, b)``, ``R = R_d exp(b)``). Measured in
   the image metric ``|y|_W = |J_0 y|``, ``T(y) = y - F(y)`` maps a ball of radius r into
   itself when ``|W F(0)| + int_0^r kappa <= r`` (``kappa(rho)`` bounds its Lipschitz constant
   on the ball of radius rho, so ``|W (T(y) - T(0))| <= int_0^|y| kappa``: the mean-value theorem
   in integral form, an upper Riemann sum of the increasing kappa) and contracts it when
   ``kappa(r) < 1``: then exactly one equilibrium lies in it (Banach).
2. **The Jacobian moves in three known ways.** ``A = G L``
   (:func:`vfcert.sim.calibration.equilibrium.closed_loop_jacobian`). u_c does not see the image and
   G's u_e columns are constant, so ``A - A_0 = sum_k E_k Delta_k F_k`` exactly
   (``_blocks``): the estimate's columns (``(J_m^T J_m)^-1 H(r)`` with
   ``H(r) xi = (dJ_m[xi])^T r``), the true pose's columns (``J_m^+ (J_t - J_m)``) and the
   rows of G that hold the true pose. Each ``|Delta_k|`` is bounded by its exact first
   order at exact calibration (complex-step derivatives of the image Jacobian) plus
   closed-form bounds of the remainders from per-feature bounds of the pinhole projection
   over balls (:func:`vfcert.certify.realloop.calibration.perturbation_bound`).
3. **Small gain.** ``A_0`` is the exact-calibration Jacobian in closed form. With
   ``E = [beta_k E_k]`` and ``F = [F_k]``, the bounded-real lemma at gain 1, with P from its
   Riccati equation and the LMI checked by eigenvalues, proves ``|F (sI - A_0)^-1 E| < 1``
   and so the stability of every perturbation within the bounds; with a camera the same
   for the frame map, the perturbation entering where the jump writes ``A e``.

Floating-point rounding is covered by relative allowances (1e-9 on the bounds, an
absolute ``1e-12 |A_0|`` charged to a block for the closed-form Jacobian); every bound is a closed form, so no solver
status is involved.

References
----------
.. [1] The paper, eqs. (21)-(23), (30)-(32), (41), (46); docs/theory.rst *Calibration errors*.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_continuous_are, solve_discrete_are
from vfcert.certify.model import B
from vfcert.certify.sampled.hybrid import hybrid_matrices

from vfcert.camera import image_jacobian
from vfcert.camera import point_jacobian as _point_jacobian
from vfcert.lie import skew as _hat

__all__ = ["nominal_jacobian", "perturbation_bound", "proof_scalings", "prove_box"]

_REL = 1e-9   # relative allowance for the rounding of every bound
FOCAL_LENGTH = 800.0  # px, as in vfcert.sim.calibration.equilibrium (the bounds scale with it, the result does not)


def _norm(M):
    return float(np.linalg.norm(M, 2))


def _ball(c0, s):
    """Sup over the ball of radius s around the camera-frame point c0 of the projection's bounds.

    Returns ``(z_lo, G1, DG1, PI)``: the least depth, sup |g_1|_F (g_1 = dpi/dc),
    sup of the operator bound of Dg_1 (|Dg_1[v]|_F <= DG1 |v|) and sup |pi(c)|; None when
    the ball reaches the camera plane.
    """
    z_lo = c0[2] - s
    if not z_lo > 0:
        return None
    t = (math.hypot(c0[0], c0[1]) + s) / z_lo
    return z_lo, math.sqrt(2 + t * t) / z_lo, (1 + math.sqrt(2 + 4 * t * t)) / z_lo ** 2, t


def nominal_jacobian(K_c, K_e, p_d, R_d):
    """``(A_0, G_0, L_0)``: the closed loop's Jacobian at exact calibration, in closed form.

    State ``x = (dp_bar, a, dp, b)`` as in :func:`vfcert.sim.calibration.equilibrium.closed_loop_jacobian`;
    at exact calibration ``d e_e/dx = [-I, I]`` (the image Jacobian's pseudo-inverse
    inverts it exactly), so ``L_0 = [[K_c B(p_d) C_c], [K_e ([-I, I] - C_r)]]``.
    """
    K_c, K_e, p_d, R_d = (np.asarray(v, float) for v in (K_c, K_e, p_d, R_d))
    I3, I6 = np.eye(3), np.eye(6)
    Cc = np.zeros((6, 12))  # d e_c / dx
    Cc[:3, :3], Cc[3:, 3:6] = I3, R_d
    Cr = np.zeros((6, 12))  # d (R1^T e_c) / dx at e_c = 0
    Cr[:3, :3], Cr[3:, 3:6] = I3, I3
    L0 = np.vstack([K_c @ B(p_d) @ Cc, K_e @ (np.hstack([-I6, I6]) - Cr)])
    G0 = np.zeros((12, 12))
    G0[0:3, 0:3], G0[0:3, 3:6], G0[0:3, 6:9] = -I3, _hat(p_d), I3
    G0[3:6, 3:6], G0[3:6, 9:12] = -R_d.T, I3
    G0[6:9, 0:3], G0[6:9, 3:6] = -I3, _hat(p_d)
    G0[9:12, 3:6] = -R_d.T
    return G0 @ L0, G0, L0


def _hinf_estimate(M, E, F, discrete, points=300):
    """``max |F (sI - M)^-1 E|`` on a frequency grid: a guide for the ladder, never the certificate."""
    N = M.shape[0]
    pts = (np.exp(1j * np.linspace(0.0, math.pi, points)) if discrete else
           1j * np.concatenate([[0.0], np.logspace(-3, 4, points)]))
    # every frequency in one batched solve and one batched norm (a per-point loop was a third of a calibration proof)
    R = np.linalg.solve(pts[:, None, None] * np.eye(N) - M, np.broadcast_to(E, (len(pts),) + E.shape))
    return float(np.linalg.norm(F @ R, 2, axis=(1, 2)).max())


def _brl_check(M, E, F, discrete, g=1.0):
    """The bounded-real LMI at gain g, checked by eigenvalues, with P from its Riccati equation.

    Continuous: ``[[M^T P + P M + F^T F, P E], [E^T P, -g^2 I]] < 0``; discrete:
    ``[[M^T P M - P + F^T F, M^T P E], [E^T P M, E^T P E - g^2 I]] < 0``; and ``P > 0``.
    Together they prove ``|F (sI - M)^-1 E| < g`` with M stable (that check, not the Riccati
    solver, is the certificate; a failed solve only means no certificate).
    """
    N, m = M.shape[0], E.shape[1]
    out = {"verified": False, "gain_estimate": _hinf_estimate(M, E, F, discrete),
           "method": "small gain, one norm (bounded-real lemma)"}
    if not out["gain_estimate"] < g:
        out["reason"] = f"small-gain index {out['gain_estimate']:.3g} >= {g:g}"
        return out
    tau = 1e-6 * max(1.0, _norm(F.T @ F))
    try:
        if discrete:
            P = solve_discrete_are(M, E, F.T @ F + tau * np.eye(N), -g * g * np.eye(m))
        else:
            P = solve_continuous_are(M, E, F.T @ F + tau * np.eye(N), -g * g * np.eye(m))
    except (np.linalg.LinAlgError, ValueError) as exc:
        out["reason"] = f"no Riccati solution ({exc})"
        return out
    P = 0.5 * (P + P.T)
    if discrete:
        X = np.block([[M.T @ P @ M - P + F.T @ F, M.T @ P @ E], [E.T @ P @ M, E.T @ P @ E - g * g * np.eye(m)]])
    else:
        X = np.block([[M.T @ P + P @ M + F.T @ F, P @ E], [E.T @ P, -g * g * np.eye(m)]])
    X = 0.5 * (X + X.T)
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(X))):
        out["reason"] = "the Riccati solution is not finite"
        return out
    lam_X, lam_P = float(np.linalg.eigvalsh(X)[-1]), float(np.linalg.eigvalsh(P)[0])
    allowance = 1e-12 * (np.abs(X).sum() + 1.0)  # eigvalsh's and the products' rounding, generously
    out.update({"lmi_max_eigenvalue": lam_X, "p_min_eigenvalue": lam_P,
                "verified": bool(lam_X < -allowance and lam_P > 0)})
    if not out["verified"]:
        out["reason"] = "the bounded-real LMI does not check out by eigenvalues"
    return out


_CS = 1e-30  # complex step: the derivative to rounding, no truncation error worth the name


def _pose_tensor(p, R, po, lam):
    """``T[:, :, k] = dJ/dxi_k`` (2n x 6 x 6) for a pose perturbation ``xi = (dp, a)``, ``R -> R exp(a)``."""
    T = np.zeros((2 * len(po), 6, 6))
    for k in range(6):
        xi = np.zeros(6, complex)
        xi[k] = 1j * _CS
        Rk = R @ (np.eye(3) + _hat(xi[3:]))  # exp(a) to first order: the same first derivative
        for i, q in enumerate(po):
            T[2 * i:2 * i + 2, :, k] = _point_jacobian(p + xi[:3] + Rk @ q, Rk, q, lam).imag / _CS
    return T


def _layout_maps(p, R, po, lam):
    """``M_i[:, :, j] = dJ_i/dq_ij`` (2 x 6 x 3 per feature): the model Jacobian's first order in the layout."""
    out = []
    for q in po:
        M = np.zeros((2, 6, 3))
        for j in range(3):
            dq = np.zeros(3, complex)
            dq[j] = 1j * _CS
            M[:, :, j] = _point_jacobian(p + R @ (q + dq), R, q + dq, lam).imag / _CS
        out.append(M)
    return out


def _second_derivative_bound(z_lo, t):
    """D2G: ``|D^2 g_1[v, w]|_F <= D2G |v| |w|`` over a ball (g_1 = dpi/dc)."""
    return (2 * math.sqrt(2) + 4 + 6 * t) / z_lo ** 3


def perturbation_bound(K_e, p_d, R_d, features, focal, layout):
    """Bounds over the box ``|eps| <= focal``, ``|delta_ij| <= layout``: the equilibrium's ball and the blocks of ``A - A_0``.

    The equilibrium's ball is measured in the image metric ``|y|_W = |W y|``,
    ``W = Sigma V^T`` of the true camera's Jacobian ``J_0 = U Sigma V^T`` at the
    reference (so ``|y|_W = |J_0 y|`` px): the rest pose moves far along the poorly
    observed tilt and little elsewhere, and a Euclidean ball would waste the bound on
    directions it never moves in. Every quantity is its exact first order at exact
    calibration (the image Jacobian's derivatives by complex step, to rounding) plus a
    closed-form bound of the second-order remainder over the box.

    Parameters
    ----------
    K_e : ndarray, shape (6, 6)
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : ndarray, shape (n, 3)
        The real layout in the object frame.
    focal : float
        Largest relative focal-length error.
    layout : float
        Largest error of each layout coordinate [m].

    Returns
    -------
    dict
        ``ok`` and, when the bounds close, ``radius`` (of the W-ball holding exactly one
        equilibrium, px), ``translation_m`` and ``rotation_rad`` (the most the rest pose can
        move), ``kappa`` (the contraction factor), ``blocks`` (bounds of the three
        perturbation blocks, see :func:`prove_box`), ``W_inv`` and the terms behind them;
        else ``reason``.
    """
    p_d, R_d, po = np.asarray(p_d, float), np.asarray(R_d, float), np.asarray(features, float)
    n = len(po)
    lam = FOCAL_LENGTH
    lam_hi = lam * (1 + focal)
    J0 = image_jacobian(p_d[None], R_d[None], po, lam)[0]
    U, sv, Vt = np.linalg.svd(J0, full_matrices=False)
    sig0, J0n, J0rn = float(sv[-1]), float(sv[0]), _norm(J0[:, 3:])
    Winv = Vt.T / sv  # W^-1 = V Sigma^-1
    Winv_n, a_p, a_b = _norm(Winv), _norm(Winv[:3]), _norm(Winv[3:])
    dq = math.sqrt(3.0) * layout  # |delta_i| per feature
    qn = np.linalg.norm(po, axis=1)
    c0 = p_d[None] + po @ R_d.T
    move = np.array([_norm(np.hstack([np.eye(3), -R_d @ _hat(q)]) @ Winv) for q in po])
    model = [_ball(c, dq) for c in c0]
    if any(b is None for b in model):
        return {"ok": False, "reason": "a model feature can reach the camera plane within the layout tolerance"}
    T0 = _pose_tensor(p_d, R_d, po, lam)
    # first-order operator norms at exact calibration
    tau_T = _norm(np.stack([(T0 @ Winv[:, j]).ravel() for j in range(6)], axis=1))          # |T0[W^-1 z]|
    tau_UT = _norm(np.stack([(U.T @ (T0 @ Winv[:, j])).ravel() for j in range(6)], axis=1))  # |U^T T0[W^-1 z]|
    # the contraction's first order, one bilinear form: (J_0 - J_t(y)) W^-1 z and -J_0[:, 3:] (J_r(b) - I) (W^-1 z)_rot
    # with J_r(b) - I = -hat(b)/2 + ...; b = (W^-1 y)_rot
    tau_TW = _norm(np.stack([(T0 @ Winv[:, j]) @ Winv[:, k]
                             - 0.5 * J0[:, 3:] @ _hat(Winv[3:, j]) @ Winv[3:, k] for j in range(6) for k in range(6)],
                            axis=1))
    P0 = U @ U.T
    WinvT = Winv.T  # W^-T: W (J0^T J0)^-1 = W^-T

    def H_map(Pr):
        # r -> W^-T [T0[e_k]^T Pr r]_k, as a (36 x 2n) matrix into the Frobenius norm
        return np.stack([(WinvT @ np.stack([T0[:, :, k].T @ Pr[:, m] for k in range(6)], axis=1)).ravel()
                         for m in range(2 * n)], axis=1)
    N0, NT = _norm(H_map(np.eye(2 * n) - P0)), _norm(H_map(np.eye(2 * n)))
    g1_0 = [_ball(c, 0.0)[1] for c in c0]
    Ms = _layout_maps(p_d, R_d, po, lam)
    lay = math.sqrt(sum(_norm(M.reshape(12, 3)) ** 2 for M in Ms))
    layW = math.sqrt(sum(_norm(np.stack([(M[:, :, j] @ Winv).ravel() for j in range(3)], axis=1)) ** 2 for M in Ms))
    # the model against the true camera at the reference: first order eps J0 + M_i delta_i, plus the remainder
    rem_m2, df2, tau_m2, beta2 = 0.0, 0.0, 0.0, 0.0
    for i, (zl, G1, DG1, PI) in enumerate(model):
        D2G = _second_derivative_bound(zl, PI)
        qm = qn[i] + dq
        rem_m2 += (0.5 * lam_hi * (D2G * math.sqrt(1 + qm ** 2) + 2 * DG1) * dq ** 2
                   + lam * focal * (DG1 * math.sqrt(1 + qm ** 2) + G1) * dq) ** 2
        df2 += (lam * G1 * dq + lam * focal * PI) ** 2
        b1 = DG1 * (1 + qm) * math.sqrt(1 + qm * qm) + G1 * qm  # |dJ_i[xi]|_F / (lam |xi|) anywhere in the ball
        beta2 += (lam_hi * b1) ** 2
        tau_m2 += (lam * focal * b1 + lam * dq * (D2G * (1 + qm) * math.sqrt(1 + qm ** 2) + DG1 * math.sqrt(1 + qm ** 2)
                                                   + DG1 * (1 + qm) + DG1 * qm + G1)) ** 2
    rem_m, df0, tau_m, T_m = math.sqrt(rem_m2), math.sqrt(df2), math.sqrt(tau_m2), math.sqrt(beta2)
    dJm = focal * J0n + lay * dq + rem_m        # |J_m - J_0|
    e = focal + layW * dq + rem_m * Winv_n     # |(J_m - J_0) W^-1|  (J_0 W^-1 = U)
    sig_m = sig0 - dJm
    if not (sig_m > 0 and e < 0.5):
        return {"ok": False, "reason": "the model's image Jacobian may lose rank within the box"}
    WJm_pinv = 1.0 / (1.0 - e)  # |W J_m^+| = 1 / sigma_min(U + (J_m - J_0) W^-1)

    def at_radius(r):
        """Over the W-ball of radius r: |J_t - J_0|, |(J_t - J_0) W^-1|, |J_t[:, 3:]|, |r|, |b|; or None."""
        b = a_b * r
        s_t = move * r + qn * b ** 2 / 2  # |c_i - c0_i|, with |exp(b) - I - hat(b)| <= |b|^2 / 2
        rem2, rho2 = 0.0, 0.0
        for i in range(n):
            ball = _ball(c0[i], s_t[i])
            if ball is None:
                return None
            zl, G1, DG1, PI = ball
            D2G, q = _second_derivative_bound(zl, PI), qn[i]
            u = a_p * r + b * q  # |dc/ds| along the segment to the equilibrium
            rem2 += (0.5 * lam * (D2G * u * u * math.sqrt(1 + q * q) + DG1 * b * b * q * math.sqrt(1 + q * q)
                                  + 2 * DG1 * u * b * q + G1 * b * b * q)) ** 2
            # f_i(c_i) - f_i(c0_i) - J_0,i y: Taylor's remainder and the exponential's second order
            rho2 += (0.5 * lam * DG1 * s_t[i] ** 2 + lam * g1_0[i] * q * b * b / 2) ** 2
        rem = math.sqrt(rem2)
        dJt = tau_T * r + rem
        jr2 = (math.expm1(b) - b - b * b / 2) / b if b > 0 else 0.0  # |J_r(b) - I + hat(b)/2| <= sum_k>=2 |b|^k/(k+1)!
        jr = (math.expm1(b) - b) / b if b > 0 else 0.0                # |J_r(b) - I|
        # |(J_m - dF/dy) W^-1| - e: the bilinear first order, the remainders, J_t[:, 3:] - J_0[:, 3:] against J_r - I
        dJtW = tau_TW * r + rem * Winv_n + (J0rn * jr2 + dJt * jr) * a_b
        # r = f(g*) - f_m = (I - P_m)(f_0 - f_m + (J_0 - J_m) y + rho): J_m^T r = 0 at the equilibrium
        r_img = df0 + e * r + math.sqrt(rho2)
        dJtU = tau_UT * r + rem  # |U^T (J_t - J_0)|
        return dJt, dJtW, dJtU, r_img, b

    def kappa(r):
        got = at_radius(r)
        if got is None:
            return math.inf, None
        return WJm_pinv * (e + got[1]) * (1 + _REL), got

    T_0 = WJm_pinv * df0 * (1 + _REL)  # |W F(0)| <= |W J_m^+| |f_0 - f_m|

    def moved(r, steps=24):
        """An upper Riemann sum of ``int_0^r kappa``: ``|W (T(y) - T(0))| <= int_0^|y| kappa`` (kappa increases)."""
        return sum(kappa(r * (i + 1) / steps)[0] for i in range(steps)) * r / steps
    # the least r with T_0 + int_0^r kappa <= r (the mean-value theorem in integral form: the curvature is charged
    # at half its weight, where T_0 + kappa(r) r <= r charged it in full), by the monotone iteration from below
    r = T_0
    for _it in range(200):
        k, _got = kappa(r)
        if not k < 1:
            return {"ok": False, "reason": "no contraction: the box may move the equilibrium too far to bound"}
        r_next = T_0 + moved(r)
        if r_next <= r * (1 + 1e-9) + 1e-300:
            break
        r = r_next
    r = r * (1 + 1e-6) if r > 0 else 0.0
    k, got = kappa(r)
    if got is None or not (k < 1 and T_0 + moved(r) <= r):
        return {"ok": False, "reason": "no contraction: the box may move the equilibrium too far to bound"}
    dJt, _, dJtU, r_img, b = got
    # W J_m^+ (J_t - J_m) = (U + E)^+ (J_t - J_0) - (U + E)^+ (J_m - J_0), |(U + E)^+ - U^T| <= sqrt(2) e / (1 - e)
    # (Wedin); W (J_m^T J_m)^-1 H = (I + D)^-1 W^-T H with |D| <= 2e + e^2; H = T_m^T r, r = (I - P_m) r, |P_m - P_0| <= e
    D = 2 * e + e * e
    est = (N0 + NT * e + Winv_n * tau_m) * r_img + D / (1 - D) * Winv_n * T_m * r_img
    blocks = {"estimate": est * (1 + _REL), "true_pose": (dJtU + math.sqrt(2) * e / (1 - e) * dJt + WJm_pinv * dJm) * (1 + _REL),
              "rates": math.hypot(a_p, a_b) * r * (1 + _REL)}
    return {"ok": True, "radius": r, "translation_m": a_p * r, "rotation_rad": b, "kappa": k, "blocks": blocks,
            "image_residual_px": float(r_img), "sigma_min_model_lower": sig_m, "jacobian_change_true": dJt,
            "jacobian_change_model": dJm, "W_inv": Winv}


def _blocks(K_e, G0, L0, Winv):
    """``A - A_0 = sum_k E_k Delta_k F_k`` exactly, with the Delta_k bounded by :func:`perturbation_bound`.

    Only the u_e rows of L move (u_c does not see the image), and G's u_e columns are
    constant, so ``G L - G_0 L_0 = G_0[:, u_e] K_e X + (G - G_0)[:, w_c] L_0[w_c, :]`` with
    ``X = [(J_m^T J_m)^-1 H, J_m^+ (J_t - J_m)] = W^-1 (W J_m^+) [J_m^+T H, J_t - J_m]``.
    """
    E1 = G0[:, 6:12] @ np.asarray(K_e, float) @ Winv
    F_est, F_true = np.zeros((6, 12)), np.zeros((6, 12))
    F_est[:, :6], F_true[:, 6:] = np.eye(6), np.eye(6)
    E2 = np.zeros((12, 6))
    E2[6:] = np.eye(6)
    return {"estimate": (E1, F_est), "true_pose": (E1, F_true), "rates": (E2, L0[3:6, :])}


def _frame_data(A0, E, F, frame_rate, delay):
    """The frame map ``M_d`` and where the perturbation enters it: ``(M_d, E_d, F_d)`` (the jump writes ``A e``)."""
    h = 1.0 / float(frame_rate)
    Ah, _, _, Jm = hybrid_matrices(-A0, int(delay))
    Md = Jm @ (np.eye(Ah.shape[0]) + h * Ah)
    N, n = Md.shape[0], A0.shape[0]
    Ed = np.zeros((N, E.shape[1]))
    Ed[N - n:] = E
    Ff = np.zeros((n, N))
    Ff[:, :n], Ff[:, n:2 * n] = np.eye(n), h * np.eye(n)
    return Md, Ed, F @ Ff


def _scaled_lmi(M, Es, Fs, lam, P, discrete):
    """The S-procedure matrix with one multiplier per block (``|w_k| <= |F_k x|``), at given P and multipliers.

    Continuous: ``[[M^T P + P M + sum lam_k F_k^T F_k, P E], [E^T P, -Lambda]]``; discrete:
    ``[[M^T P M - P + sum lam_k F_k^T F_k, M^T P E], [E^T P M, E^T P E - Lambda]]``, with
    ``E = [E_k]`` and ``Lambda = diag(lam_k I)``.
    """
    E = np.hstack(Es)
    S = sum(lk * Fk.T @ Fk for lk, Fk in zip(lam, Fs))
    Lam = np.diag(np.concatenate([np.full(Ek.shape[1], lk) for lk, Ek in zip(lam, Es)]))
    if discrete:
        X = np.block([[M.T @ P @ M - P + S, M.T @ P @ E], [E.T @ P @ M, E.T @ P @ E - Lam]])
    else:
        X = np.block([[M.T @ P + P @ M + S, P @ E], [E.T @ P, -Lam]])
    return 0.5 * (X + X.T)


def _scaled_check(M, Es, Fs, discrete, what):
    """Proof by a D-scaled small gain: one multiplier per full block, found by Clarabel, checked by eigenvalues.

    With ``w_k = Delta_k F_k x``, ``|Delta_k| <= 1``: ``|w_k|^2 <= |F_k x|^2``, so a P > 0 and
    multipliers lam_k > 0 that make :func:`_scaled_lmi` negative definite prove
    ``V(x) = x^T P x`` decreasing for every such perturbation at once (S-procedure). This is the
    small gain with the blocks scaled against each other (the D-scalings of structured singular
    values for full blocks), which one norm of ``F (sI - M)^-1 E`` cannot see. Only an OPTIMAL
    status is used, and the certificate is the eigenvalue check at the returned numbers.
    """
    import cvxpy as cp
    from vfcert.certify.solver import solve_clarabel
    N = M.shape[0]
    sizes = [Ek.shape[1] for Ek in Es]
    # balance every block (E_k c, F_k / c): the multiplier absorbs it, the solver sees numbers of one size
    c = [math.sqrt(max(_norm(Fk), 1e-300) / max(_norm(Ek), 1e-300)) for Ek, Fk in zip(Es, Fs)]
    Es = [Ek * ck for Ek, ck in zip(Es, c)]
    Fs = [Fk / ck for Fk, ck in zip(Fs, c)]
    out = {"verified": False, "method": "D-scaled small gain (S-procedure, one multiplier per block)"}
    P = cp.Variable((N, N), symmetric=True)
    lam = cp.Variable(len(Es))
    E = np.hstack(Es)
    S = sum(lam[k] * (Fs[k].T @ Fs[k]) for k in range(len(Es)))
    Lam = cp.diag(cp.hstack([lam[k] * np.ones(sz) for k, sz in enumerate(sizes)]))
    if discrete:
        X = cp.bmat([[M.T @ P @ M - P + S, M.T @ P @ E], [E.T @ P @ M, E.T @ P @ E - Lam]])
    else:
        X = cp.bmat([[M.T @ P + P @ M + S, P @ E], [E.T @ P, -Lam]])
    m = N + E.shape[1]
    prob = cp.Problem(cp.Minimize(cp.trace(P) / N + cp.sum(lam)),
                      [P >> np.eye(N), 0.5 * (X + X.T) << -1e-3 * np.eye(m), lam >= 1e-6])
    try:
        info = solve_clarabel(prob, what)
    except Exception as exc:  # noqa: BLE001 - a solver failure is no certificate, said as such
        out["reason"] = f"no solution ({exc})"
        return out
    out["solver"] = {"name": info["name"], "status": info["status"]}
    if info["status"] != cp.OPTIMAL or P.value is None or lam.value is None:
        out["reason"] = f"solver status {info['status']}: no certificate"
        return out
    Pv, lv = 0.5 * (P.value + P.value.T), np.asarray(lam.value, float)
    Xv = _scaled_lmi(M, Es, Fs, lv, Pv, discrete)
    lam_X, lam_P = float(np.linalg.eigvalsh(Xv)[-1]), float(np.linalg.eigvalsh(Pv)[0])
    allowance = 1e-12 * (np.abs(Xv).sum() + 1.0)
    out.update({"lmi_max_eigenvalue": lam_X, "p_min_eigenvalue": lam_P, "multipliers": (lv * np.array(c) ** -2).tolist(),
                "verified": bool(lam_X < -allowance and lam_P > 0 and np.all(lv > 0))})
    # the scaled index, for the table: |D F (sI - M)^-1 E D^-1| with the multipliers found (a guide, not the proof)
    d = np.sqrt(np.maximum(lv, 1e-300))
    out["gain_estimate"] = _hinf_estimate(M, np.hstack([Ek / dk for Ek, dk in zip(Es, d)]),
                                          np.vstack([Fk * dk for Fk, dk in zip(Fs, d)]), discrete)
    if not out["verified"]:
        out["reason"] = "the D-scaled LMI does not check out by eigenvalues"
    return out


def _brl_at_scalings(M, Es, Fs, discrete, d):
    """:func:`_brl_check` of the blocks scaled by ``d`` (``E_k / d_k``, ``d_k F_k``): any scalings prove what they verify."""
    d = np.asarray(d, float)
    got = _brl_check(M, np.hstack([Ek / dk for Ek, dk in zip(Es, d)]), np.vstack([Fk * dk for Fk, dk in zip(Fs, d)]),
                     discrete)
    got.update({"method": "D-scaled small gain (bounded-real lemma, one scaling per block)", "scalings": d.tolist()})
    return got


def _scaled_brl(M, Es, Fs, discrete, d0=None, hint=None):
    """The small gain with the blocks scaled, ``|D F (sI - M)^-1 E D^-1| < 1``, proven by the bounded-real lemma.

    ``D = diag(d_k I)`` commutes with the block-diagonal ``Delta`` (``E Delta F = (E D^-1) Delta (D F)``), so
    any scalings prove what they verify; they come from ``hint`` (the scalings of a nearby box, say the
    previous step of a search over the box's scale), from ``d0`` (another loop's multipliers) or from a
    Nelder-Mead search of the largest gain on a frequency grid, started at ``hint`` when given (a guide: the
    certificate is the LMI of :func:`_brl_check`, checked by eigenvalues, at the scalings printed).
    """
    from scipy.optimize import minimize

    def attempt(logd):
        return _brl_at_scalings(M, Es, Fs, discrete, np.exp(np.concatenate([[0.0], logd])))
    for start in (hint, d0):
        if start is not None and len(start) == len(Es):
            out = attempt(np.log(np.asarray(start[1:], float) / start[0]))
            if out["verified"] or len(Es) == 1:
                return out
    # the transfer matrix on a frequency grid once; the scaled gain is then a few small norms per scaling
    N = M.shape[0]
    pts = (np.exp(1j * np.linspace(0.0, math.pi, 120)) if discrete else
           1j * np.concatenate([[0.0], np.logspace(-3, 4, 120)]))
    E, F = np.hstack(Es), np.vstack(Fs)
    Ts = np.array([F @ np.linalg.solve(z * np.eye(N) - M, E) for z in pts])
    rows = np.concatenate([np.full(Fk.shape[0], k) for k, Fk in enumerate(Fs)])
    cols = np.concatenate([np.full(Ek.shape[1], k) for k, Ek in enumerate(Es)])

    def index(logd):  # the grid's norms in one batched call (the search's hot loop; each as _norm computes it)
        d = np.exp(np.concatenate([[0.0], logd]))
        return float(np.linalg.norm(d[rows][None, :, None] * Ts / d[cols][None, None, :], 2, axis=(1, 2)).max())
    start = hint if hint is not None and len(hint) == len(Es) else d0
    x0 = np.zeros(len(Es) - 1) if start is None else np.log(np.asarray(start[1:], float) / start[0])
    res = minimize(index, x0, method="Nelder-Mead", options={"maxiter": 200, "xatol": 1e-3, "fatol": 1e-4})
    return attempt(res.x)


def _small_gain(A0, blocks, bounds, frame_rate=None, delay=0, scalings=None):
    """Proof that every ``A_0 + sum E_k Delta_k F_k`` with ``|Delta_k| <= bounds[k]`` is stable (and on the camera).

    First the small gain with one norm (the bounded-real lemma at gamma = 1:
    ``|F (sI - A_0)^-1 E| < 1`` for ``E = [beta_k E_k]``, ``F = [F_k]``, P from its Riccati
    equation); where it does not close, the blocks scaled against each other: continuous, by the
    S-procedure LMI of :func:`_scaled_check` (Clarabel, checked by eigenvalues); on the camera by
    :func:`_scaled_brl` with the continuous multipliers or searched scalings (the frame map's LMI is
    too large to solve at every scale of a search). ``scalings`` (``{"continuous": d, "camera": d}``, a nearby
    box's) are tried first: a guide, the proof is the eigenvalue check at whatever scalings are printed. For the
    camera the perturbation enters the frame map where the jump writes ``A e``.
    """
    Es = [bounds[k] * blocks[k][0] for k in blocks]
    Fs = [blocks[k][1] for k in blocks]
    E, F = np.hstack(Es), np.vstack(Fs)
    hints = scalings or {}
    out = {"continuous": _brl_check(A0, E, F, False)}
    d0 = None
    if not out["continuous"]["verified"] and hints.get("continuous") is not None and len(Es) > 1:
        # a nearby box's scalings, checked by a Riccati equation and eigenvalues: when they verify, no SDP is needed
        # (a search over the box's scale solves one per step otherwise: most of its time)
        hinted = _brl_at_scalings(A0, Es, Fs, False, hints["continuous"])
        if hinted["verified"]:
            out["continuous"] = hinted
            d0 = np.asarray(hints["continuous"], float)
    if not out["continuous"]["verified"]:
        out["continuous"] = _scaled_check(A0, Es, Fs, False, "calibration box (continuous)")
        if out["continuous"].get("multipliers") is not None:
            d0 = np.sqrt(np.maximum(out["continuous"]["multipliers"], 1e-300))
    if frame_rate is not None:
        Md, Ed, Fd = _frame_data(A0, E, F, frame_rate, delay)
        out["camera"] = _brl_check(Md, Ed, Fd, True)
        if not out["camera"]["verified"]:
            cols = np.cumsum([0] + [Ek.shape[1] for Ek in Es])
            rows = np.cumsum([0] + [Fk.shape[0] for Fk in Fs])
            out["camera"] = _scaled_brl(Md, [Ed[:, cols[i]:cols[i + 1]] for i in range(len(Es))],
                                        [Fd[rows[i]:rows[i + 1]] for i in range(len(Fs))], True, d0,
                                        hints.get("camera"))
    out["proven"] = all(v["verified"] for v in out.values())
    return out


def proof_scalings(record):
    """The D-scalings a :func:`prove_box` record used, ``{"continuous": d, "camera": d}`` (for the next box's hint)."""
    out = {}
    for part, v in ((record or {}).get("small_gain") or {}).items():
        if not isinstance(v, dict):
            continue
        if v.get("scalings") is not None:
            out[part] = list(v["scalings"])
        elif v.get("multipliers") is not None:  # the S-procedure's multipliers are the squared scalings
            d = np.sqrt(np.maximum(np.asarray(v["multipliers"], float), 1e-300))
            out[part] = (d / d[0]).tolist()
    return out


def _nominal_stability(A0, frame_rate, delay):
    """Reasons the exact-calibration loop itself is not stable (an empty list when it is)."""
    why = []
    if np.linalg.eigvals(A0).real.max() >= 0:
        why.append("unstable at exact calibration")
    if frame_rate is not None:
        Ah, _, _, Jm = hybrid_matrices(-A0, int(delay))
        if np.abs(np.linalg.eigvals(Jm @ (np.eye(Ah.shape[0]) + Ah / float(frame_rate)))).max() >= 1:
            why.append("unstable on the camera at exact calibration")
    return why


def prove_box(K_c, K_e, p_d, R_d, features, focal, layout, frame_rate=None, delay=0, scalings=None):
    """Try to prove local stability over the box; the proof's numbers, or the reason it does not close.

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : ndarray, shape (n, 3)
    focal : float
        Largest relative focal-length error.
    layout : float
        Largest error of each layout coordinate [m].
    frame_rate : float | None
        A camera: the frame map must be proven stable too.
    delay : int
        Latency in whole frames.
    scalings : dict, optional
        ``{"continuous": d, "camera": d}``: D-scalings to try first for the small gains (those of a nearby
        box, :func:`proof_scalings`): a guide only; whatever scalings are used, the proof is the
        eigenvalue check at them.

    Returns
    -------
    dict
        ``proven`` (bool), ``box``, ``bounds`` (of the three perturbation blocks),
        ``small_gain`` (the index, < 1 needed, and the LMI check, continuous and on the camera),
        the equilibrium's ball and, when not proven, ``reason``.
    """
    K_c, K_e = np.asarray(K_c, float), np.asarray(K_e, float)
    A0, G0, L0 = nominal_jacobian(K_c, K_e, p_d, R_d)
    box = {"focal": float(focal), "layout": float(layout)}
    why = _nominal_stability(A0, frame_rate, delay)
    if why:
        return {"proven": False, "box": box, "reason": "; ".join(why)}
    pb = perturbation_bound(K_e, p_d, R_d, features, focal, layout)
    if not pb["ok"]:
        return {"proven": False, "box": box, "reason": pb["reason"]}
    blocks = _blocks(K_e, G0, L0, pb["W_inv"])
    bounds = dict(pb["blocks"])
    bounds["rates"] += 1e-12 * _norm(A0)  # the closed-form A_0 is itself rounded: charged to a full-rank block
    sg = _small_gain(A0, blocks, bounds, frame_rate, delay, scalings)
    out = {"proven": bool(sg["proven"]), "box": box, "bounds": bounds,
           "small_gain": {k: v for k, v in sg.items() if k != "proven"},
           "equilibrium_radius_px": pb["radius"], "equilibrium_translation_m": pb["translation_m"],
           "equilibrium_rotation_rad": pb["rotation_rad"], "contraction": pb["kappa"],
           "terms": {k: pb[k] for k in ("image_residual_px", "sigma_min_model_lower", "jacobian_change_true",
                                        "jacobian_change_model")}}
    if not out["proven"]:
        out["reason"] = "; ".join(f"{k}: {v['reason']}" for k, v in out["small_gain"].items() if "reason" in v)
    return out
