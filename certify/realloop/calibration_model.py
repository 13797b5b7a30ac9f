"""The closed loop's Jacobian over a calibration box: ``A(phi) = A_0 + sum_j phi_j A_j + R``, R proven.

The calibration error is normalised to the box: ``eps = focal phi_0`` and
``delta_ij = layout phi_(1 + 3 i + j)``, ``|phi|_inf <= 1``. Poses are measured in the image
metric ``z = W y`` (``W = Sigma V^T`` of the true camera's image Jacobian ``J_0 = U Sigma V^T`` at
the reference, ``y = (dp, b)``, ``R = R_d exp(b)``), so that ``J W^-1`` is well conditioned.

Every factor of the Jacobian is a first-order Taylor model over (the ball ``|z| <= r``) x (the
box) (:mod:`vfcert.certify.realloop.taylor`): its first derivatives are exact closed forms (no
differences) and its rest beyond first order is proven over the whole domain:

- the equilibrium's equation ``F = W J_m^+ (f_t(y) - f_m)`` (32) at the reference; the Newton
  map ``z -> z - F_z^-1 F`` maps the ball into itself and contracts (``dF/dz`` is a model too):
  exactly one equilibrium lies in the ball for every error of the box, ``z* = z_1 phi + rest``
  with ``z_1 = -F_z^-1 F_phi`` and ``|rest| <= rho = |F_z^-1| rem_F``;
- ``A - A_0 = E_1 [P_1, P_2 - I] S + [0; I] dG L_0[w_c]`` exactly (the u_c rows do not see
  the image, G's u_e columns are constant), with ``P_1 = W (J_m^T J_m)^-1 H(r) W^-1``,
  ``P_2 = W J_m^+ J_t W^-1``, ``dG = [hat(dp); R_d^T - R^T]``, ``S = diag(W, W)``,
  ``E_1 = G_0[:, u_e] K_e W^-1`` (eqs. (30)-(32), (41), (46));
- ``A_j`` is each factor's exact first order with the equilibrium's shift included
  (``M_z z_1 + M_phi``); each block's rest is proven: ``|M_z|_(2->F) rho + rem_M``.

So ``A(phi) = A_0 + sum_j phi_j A_j + sum_k E_k Delta_k F_k`` with ``|Delta_k|_2 <= eta_k`` for every
error of the box: the form a structured (D-scaled) robust-stability LMI takes. The ball is
isotropic in z, so its rotation reaches ``r |W^-1[3:]|`` in every direction and the rotation's
curvature is charged in full: the ball closes on boxes up to about ``x0.005`` of the default one,
while :func:`vfcert.certify.realloop.calibration.prove_box` reaches ``x0.0347`` with its three
blocks, so :func:`box_jacobian` is not yet used by it. The first derivatives are exact everywhere.

References
----------
.. [1] The paper, eqs. (23), (30)-(32), (41), (46); docs/theory.rst *Calibration errors*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from vfcert.certify.realloop.taylor import (
    Domain,
    concat,
    constant,
    einsum,
    inverse,
    pinhole,
    right_jacobian,
    rotation_exp,
    total,
    variables,
)

from vfcert.lie import skew as _hat

__all__ = ["BoxJacobian", "box_jacobian"]

_REL = 1e-9  # relative allowance for the rounding of the floating-point coefficients, charged to the rest
FOCAL_LENGTH = 800.0  # px, as in vfcert.sim.calibration.equilibrium


@dataclass(frozen=True)
class BoxJacobian:
    """``A(phi) = A0 + sum_j phi_j A_j + sum_k E_k Delta_k F_k`` over ``|phi|_inf <= 1``, ``|Delta_k|_2 <= eta_k``.

    Attributes
    ----------
    A0 : ndarray, shape (12, 12)
        The Jacobian at exact calibration (closed form).
    A_j : ndarray, shape (m, 12, 12)
        Its exact first derivatives in the normalised parameters, the equilibrium's shift included.
    blocks : dict
        ``name -> (E_k, F_k, eta_k)``: the rest beyond first order, in the structure ``A - A_0`` has
        (the estimate's columns, the true pose's columns, the rates' rows), each a full block with a
        proven bound ``eta_k`` over the whole box; ``"rounding"`` (E = F = I) charges the floating point.
    z1 : ndarray, shape (6, m)
        The equilibrium's exact first derivative in ``z = W y``.
    rho : float
        A proven bound of ``|z* - z1 phi|_2`` (the equilibrium's rest beyond first order).
    terms : dict
        The equilibrium's ball (``radius_px``, ``translation_m``, ``rotation_rad``, ``contraction``) and the rests.
    """

    A0: np.ndarray
    A_j: np.ndarray
    blocks: dict
    z1: np.ndarray
    rho: float
    terms: dict


def _hat_tensor():
    H = np.zeros((3, 3, 3))
    for k in range(3):
        H[:, :, k] = _hat(np.eye(3)[k])
    return H


def _models(K_e, p_d, R_d, po, focal, layout, radius, W, W_inv):
    """The Taylor models over (the ball ``|z| <= radius``, ``z = W y``) x (the box), in image-normalised form.

    Returns ``(F, DF, P1, P2, dG, theta)``: ``F = W J_m^+ r`` (the equilibrium's equation),
    ``DF = dF/dz``, ``P1 = W (J_m^T J_m)^-1 H W^-1``, ``P2 = W J_m^+ J_t W^-1`` (the estimate's and
    the true pose's columns of ``d e_e / dx``, similar by W), ``dG`` (6 x 3: the change of the rates'
    ``w_c`` columns, ``[hat(dp); R_d^T - R^T]``) and the largest rotation of the ball.
    """
    n = len(po)
    lam = FOCAL_LENGTH
    m = 1 + 3 * n
    dom = Domain(np.eye(6), float(radius), 1.0, m)
    HAT, I3 = _hat_tensor(), np.eye(3)
    Wp, Wr = W_inv[:3], W_inv[3:]  # y = W^-1 z: dp = Wp z, b = Wr z
    lam_m = variables(dom, [6], [lam * focal], offset=lam)
    yp = variables(dom, range(6), Wp)
    theta = radius * float(np.linalg.norm(Wr, 2))
    E = rotation_exp(dom, Wr, theta)
    Rt = einsum("ij,jk->ik", R_d, E)
    Kw = np.einsum("ij,jlk->ilk", -R_d, np.einsum("ijl,lk->ijk", HAT, Wr))  # -R_d hat(W^-1[3:] e_k)
    b_sum, G_sum, P2_sum, H_sum = [], [], [], []
    for i, q in enumerate(po):
        qm = variables(dom, range(7 + 3 * i, 10 + 3 * i), layout * I3, offset=q)
        cm = einsum("ij,j->i", R_d, qm) + p_d
        hq_m = einsum("ijk,k->ij", HAT, qm)
        MWm = einsum("ij,jk->ik", einsum("ij,jk->ik", -R_d, hq_m), Wr) + Wp  # [I, -R_d hat(q_m)] W^-1 (affine)
        D1m, D2m = pinhole(cm, 1), pinhole(cm, 2)
        Jm = einsum(",ij->ij", lam_m, einsum("ij,jk->ik", D1m, MWm))  # J_m W^-1
        fm = einsum(",i->i", lam_m, pinhole(cm, 0))
        # dJ_m[W^-1 zeta] W^-1 = lam_m (D^2 pi[M W^-1 zeta] M W^-1 + D pi [0, -R_d hat(a) hat(q_m)] W^-1)
        T1 = einsum("abk,bl->alk", einsum("abc,ck->abk", D2m, MWm), MWm)
        Nw = einsum("bmk,ml->blk", einsum("bjk,jm->bmk", Kw, hq_m), Wr)  # affine
        T = einsum(",alk->alk", lam_m, T1 + einsum("ab,blk->alk", D1m, Nw))
        c = einsum("ij,j->i", Rt, q) + yp + p_d
        MWt = einsum("ij,jk->ik", Rt, -_hat(q) @ Wr) + Wp  # [I, -R hat(q)] W^-1
        Jt = einsum(",ij->ij", constant(lam, dom), einsum("ij,jk->ik", pinhole(c, 1), MWt))
        r = einsum(",i->i", constant(lam, dom), pinhole(c, 0)) - fm
        b_sum.append(einsum("ai,a->i", Jm, r))
        G_sum.append(einsum("ai,aj->ij", Jm, Jm))
        P2_sum.append(einsum("ai,aj->ij", Jm, Jt))
        H_sum.append(einsum("alk,a->lk", T, r))
    Ginv = inverse(total(G_sum))
    F = einsum("ij,j->i", Ginv, total(b_sum))
    P1 = einsum("ij,jk->ik", Ginv, total(H_sum))
    P2 = einsum("ij,jk->ik", Ginv, total(P2_sum))
    # dF/dz = W J_m^+ J_t diag(I, J_r(b)) W^-1 = P2 (I + W[:, 3:] (J_r - I) W^-1[3:])
    Jr = right_jacobian(dom, Wr, theta)
    DF = einsum("ij,jk->ik", P2, einsum("ij,jk->ik", einsum("ij,jk->ik", W[:, 3:], Jr - I3), Wr) + np.eye(6))
    dG = concat([einsum("ijk,k->ij", HAT, yp), einsum("ji,jk->ik", E - I3, -R_d.T)], 0)
    return F, DF, P1, P2, dG, theta


def _ball(K_e, p_d, R_d, po, focal, layout, W, W_inv):
    """The least radius r (to a few %) of a ball ``|z| <= r`` (``z = W y``) mapped into itself by the Newton map.

    ``T(z) = z - F_z^-1 F(z, phi) = z_1 phi - F_z^-1 R_F``: ``|T(z)| <= sup |z_1 phi| + |F_z^-1| rem_F(r) <= r``
    is a self-map of the ball; its Lipschitz constant is ``|F_z^-1| sup |DF - F_z|`` (the ball is convex);
    below 1 it is a contraction, so exactly one equilibrium lies in the ball (Banach), for every error of
    the box, and it is the one continued from the reference.
    """
    models = _models(K_e, p_d, R_d, po, focal, layout, 0.0, W, W_inv)
    F = models[0]
    Fz, Fphi = F.c1[:, :6], F.c1[:, 6:]
    Fz_inv = np.linalg.inv(Fz)
    z1 = -Fz_inv @ Fphi
    lin = min(float(np.linalg.norm(np.abs(z1).sum(axis=1))), math.sqrt(z1.shape[1]) * float(np.linalg.norm(z1, 2)))
    gain = float(np.linalg.norm(Fz_inv, 2))
    r = lin
    for _ in range(60):
        try:
            models = _models(K_e, p_d, R_d, po, focal, layout, r, W, W_inv)
        except ArithmeticError:
            return None
        F, DF = models[0], models[1]
        need = (lin + gain * (F.rem + float(np.linalg.norm(F.c0)))) * (1 + _REL)
        if need <= r:
            kappa = gain * (DF.dev + float(np.linalg.norm(DF.c0 - Fz, 2)))
            return (r, models, z1, Fz_inv, kappa) if kappa < 1 else None
        r = max(need, 1.02 * r)
    return None


def box_jacobian(K_c, K_e, p_d, R_d, features, focal, layout):
    """The Jacobian's structured form over the box ``|eps| <= focal``, ``|delta_ij| <= layout``.

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3)
    features : ndarray, shape (n, 3)
        The real layout in the object frame.
    focal, layout : float
        The box (relative focal error; metres per layout coordinate).

    Returns
    -------
    BoxJacobian | None
        None when a bound does not close (no self-mapped ball, no contraction, a feature may
        reach the camera plane, ``J_m^T J_m`` may be singular).
    """
    from vfcert.certify.realloop.calibration import nominal_jacobian

    from vfcert.camera import image_jacobian
    K_c, K_e = np.asarray(K_c, float), np.asarray(K_e, float)
    p_d, R_d, po = np.asarray(p_d, float), np.asarray(R_d, float), np.asarray(features, float)
    J0 = image_jacobian(p_d[None], R_d[None], po, FOCAL_LENGTH)[0]
    _, sv, Vt = np.linalg.svd(J0, full_matrices=False)
    W, W_inv = sv[:, None] * Vt, Vt.T / sv
    got = _ball(K_e, p_d, R_d, po, float(focal), float(layout), W, W_inv)
    if got is None:
        return None
    radius, (F, _DF, P1, P2, dG, theta), z1, Fz_inv, kappa = got
    A0, G0, L0 = nominal_jacobian(K_c, K_e, p_d, R_d)
    m = z1.shape[1]
    rho = float(np.linalg.norm(Fz_inv, 2)) * (F.rem + float(np.linalg.norm(F.c0))) * (1 + _REL)
    # A - A_0 = E1 [P1, P2 - I] S + [0; I6] dG L0[w_c]  (S = diag(W, W); E1 = G_0[:, u_e] K_e W^-1), exactly
    S = np.zeros((12, 12))
    S[:6, :6], S[6:, 6:] = W, W
    E1 = G0[:, 6:12] @ K_e @ W_inv
    Eg = np.zeros((12, 6))
    Eg[6:] = np.eye(6)
    Lw = L0[3:6, :]

    def first(M):  # the exact first order in phi, the equilibrium's shift included: M_z z_1 + M_phi
        return np.einsum("...z,zk->...k", M.c1[..., :6], z1) + M.c1[..., 6:]

    def rest(M):  # |M(z*, phi) - M0 - first(M) phi| <= |M_z|_(2->F) rho + rem_M
        return float(np.linalg.norm(M.c1[..., :6].reshape(-1, 6), 2)) * rho + M.rem
    X1 = np.concatenate([first(P1), first(P2)], axis=1)  # (6, 12, m)
    A_j = (np.einsum("ia,ajk,jl->kil", E1, X1, S) + np.einsum("ia,ajk,jl->kil", Eg, first(dG), Lw))
    blocks = {"estimate": (E1, S[:6], rest(P1)), "true_pose": (E1, S[6:], rest(P2)), "rates": (Eg, Lw, rest(dG))}
    rounding = _REL * (float(np.linalg.norm(A0)) + float(np.linalg.norm(A_j.reshape(m, -1), axis=1).sum()))
    blocks = {k: (Ek, Fk, float(eta * (1 + _REL))) for k, (Ek, Fk, eta) in blocks.items()}
    blocks["rounding"] = (np.eye(12), np.eye(12), float(rounding + 1e-12 * np.linalg.norm(A0)))
    return BoxJacobian(A0, A_j, blocks, z1, rho,
                       {"contraction": kappa, "radius_px": float(radius), "rotation_rad": theta,
                        "translation_m": radius * float(np.linalg.norm(W_inv[:3], 2)),
                        "rem_F": F.rem, "P1_rest": blocks["estimate"][2], "P2_rest": blocks["true_pose"][2],
                        "rates_rest": blocks["rates"][2]})
