"""The camera loop's storage: an S-procedure LMI over one frame of the lifted map, and its eigenvalue check.

The lifted state at frame k is ``zeta = (e_k, q_1, ..., q_d)``: the errors (39) and the d inputs
waiting, each as ``q = h eta = h M^T U`` (the displacement it causes over a frame), oldest first.
The storage is

    ``W(zeta) = V(g) + zeta^T P zeta``,  with P's ``e``-block zero,

Theorem 2's storage (42) plus a quadratic form in the queue and its coupling with e. V is not
replaced by a quadratic form: over a frame it changes by exactly
``-a^T e + |a|^2/2 + R_V`` whatever the camera's rotation
(:mod:`vfcert.certify.realloop.camera.bounds`), so the rotation of the position errors costs it
nothing at first order, as in continuous time. The quadratic part meets the flow only through
``e_{k+1} = e_k - a + r`` with the remainder r, of order h, times P's coupling, itself of order
h. With ``n_k`` the linearisation error of (32) at frame k, one frame is

- ``e+ = e - a + r``, ``q_j+ = q_{j+1}``, ``q_d+ = h (K e + N n)`` (``N = M^T diag(K_c, K_e) [0; I]``),
- ``a = q_1`` (d >= 1) or ``a = h (K e + N n)`` (d = 0): the displacement applied in this frame,
- ``Delta V = -a^T e + |a|^2 / 2 - sum_b a_b^T y_b + R_ee`` with ``y_b = (1/h) int_0^h r_b`` over the
  blocks b = p_ec, R_ec, p_ee and ``|R_ee| <= (ee/2) a^T Gamma_w a`` (``Gamma_w = M^-1 diag(0, 0, 0, I) M^-T``),

with the constraints ``|n|^2 <= rho^2 |e_e|^2`` (the continuous proof's bound, at the frame
instant), ``|r_b|^2 <= a^T Gamma_b a`` and ``|y_b|^2 <= a^T Gamma_b a / 4`` per block
(``Gamma_b = M^-1 Lambda_b M^-T``). The LMI, in ``xi = (zeta, n, r, y)``, is

    ``L = -[Delta V form] - [Delta (zeta^T P zeta)] - tau_n (rho^2 Pi_e - Pi_n)
    - sum_b sigma_b (Gamma_b,a - Pi_rb) - sum_b kappa_b (Gamma_b,a / 4 - Pi_yb) - delta Z^T Z >= 0``

(the S-procedure, one multiplier per constraint; ``delta > 0`` is the decrease), and
``P + theta diag(I_12, 0) >= 0`` gives ``W >= (1 - 2 theta) V`` (``|e|^2 <= 2 V``). It is solved by
cvxpy + Clarabel (least theta); only an OPTIMAL status is used, and the numbers returned pass the
eigenvalue check of both matrices, built again from them alone by :func:`condition_matrix`.

References
----------
.. [1] The paper, eqs. (32), (41), (42), (46), (47); docs/theory.rst *The real loop on a camera*.
"""

from __future__ import annotations

import numpy as np
from vfcert.certify.model import K, M

__all__ = ["DELTA", "check_storage", "condition_matrix", "lifted_matrices", "solve_storage"]

DELTA = 1e-7
"""The decrease required of the storage per frame, ``Delta W <= -DELTA |zeta|^2`` (strict: convergence)."""
_SLACK = 1e-8  # the SDP asks this much more of each matrix than the check does


_BLOCKS = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12))  # p_ec, R_ec, p_ee, R_ee of a 12-vector


def lifted_matrices(K_c, K_e, p_d, R_d, h, delay):
    """``K``, ``N`` and the selector matrices of ``xi = (zeta, n, r, y)`` (module docstring).

    Returns
    -------
    dict
        ``K, N, nz, dim, Ee, En, Er, Ey, Aa, Anew, Z, Zp`` (numpy arrays; ``Zp`` maps xi to zeta+,
        ``Er`` and ``Ey`` are lists of the blocks' selectors).
    """
    d = int(delay)
    Km = K(K_c, K_e, p_d, R_d)
    Mm = M(p_d, R_d)
    D = np.zeros((12, 12))
    D[:6, :6], D[6:, 6:] = K_c, K_e
    Pi = np.vstack([np.zeros((6, 6)), np.eye(6)])
    N = Mm.T @ D @ Pi
    nz = 12 * (1 + d)
    nr = 12 if d else 0
    dim = nz + 6 + nr + 9
    eye = np.eye(dim)
    Ee, En = eye[0:12], eye[nz:nz + 6]
    r0, y0 = nz + 6, nz + 6 + nr
    Er = [eye[r0 + b.start:r0 + b.stop] for b in _BLOCKS] if d else []
    Ey = [eye[y0 + 3 * j:y0 + 3 * j + 3] for j in range(3)]
    Eq = [eye[12 * j:12 * j + 12] for j in range(1, d + 1)]
    Anew = h * (Km @ Ee + N @ En)
    Aa = Eq[0] if d else Anew
    Z = eye[:nz]
    Zp = None
    if d:
        Zp = np.vstack([Ee - Aa + eye[r0:r0 + 12]] + Eq[1:] + [Anew])
    return {"K": Km, "N": N, "M": Mm, "nz": nz, "dim": dim, "Ee": Ee, "En": En, "Er": Er, "Ey": Ey, "Aa": Aa,
            "Anew": Anew, "Z": Z, "Zp": Zp, "delay": d, "h": h}


def _pieces(mats, rho, bounds):
    """The constant matrices of L: ``base`` (the Delta V form's negative less delta Z^T Z) and the S-procedure's forms."""
    Ee, En, Aa, Z = mats["Ee"], mats["En"], mats["Aa"], mats["Z"]
    Mi = np.linalg.inv(mats["M"])
    Gam = [Mi @ bounds.Lambda(j) @ Mi.T for j in range(4)]
    Gw = Mi @ np.diag(np.repeat([0.0, 0.0, 0.0, 1.0], 3)) @ Mi.T
    yterm = sum(Aa[_BLOCKS[j]].T @ mats["Ey"][j] for j in range(3))  # sum_b a_b^T y_b
    FV = (-0.5 * (Ee.T @ Aa + Aa.T @ Ee) + 0.5 * Aa.T @ Aa - 0.5 * (yterm + yterm.T)
          + 0.5 * bounds.ee_quadratic * Aa.T @ Gw @ Aa)
    base = -FV - DELTA * Z.T @ Z
    Pie = np.diag(np.r_[np.zeros(6), np.ones(6)])
    Sn = rho ** 2 * Ee.T @ Pie @ Ee - En.T @ En
    Sr = [Aa.T @ Gam[j] @ Aa - mats["Er"][j].T @ mats["Er"][j] for j in range(4)] if mats["delay"] else []
    Sy = [0.25 * Aa.T @ Gam[j] @ Aa - mats["Ey"][j].T @ mats["Ey"][j] for j in range(3)]
    return base, Sn, Sr, Sy


def condition_matrix(mats, P, tau_n, sigma, kappa, rho, bounds):
    """``L`` of the module docstring at given numbers (numpy): it must be positive semidefinite.

    Parameters
    ----------
    mats : dict
        :func:`lifted_matrices`.
    P : array_like (nz, nz)
        The storage's quadratic part (empty for d = 0).
    tau_n : float
        The multiplier of the bound of n.
    sigma : sequence of 4 floats
        The multipliers of the flow's remainder per block (d >= 1; ignored for d = 0).
    kappa : sequence of 3 floats
        The multipliers of the storage's remainder per block.
    rho : float
    bounds : vfcert.certify.realloop.camera.bounds.FrameBounds
    """
    base, Sn, Sr, Sy = _pieces(mats, rho, bounds)
    L = base - tau_n * Sn - sum(k * S for k, S in zip(kappa, Sy))
    if mats["delay"]:
        Z, Zp = mats["Z"], mats["Zp"]
        P = np.asarray(P, float)
        L = L - (Zp.T @ P @ Zp - Z.T @ P @ Z) - sum(s * S for s, S in zip(sigma, Sr))
    return 0.5 * (L + L.T)


def check_storage(mats, P, tau_n, sigma, kappa, theta, rho, bounds):
    """The eigenvalue check at exactly these numbers: ``(lambda_min(L), lambda_min(P + theta diag(I, 0)))``, both must be >= 0."""
    L = condition_matrix(mats, P, tau_n, sigma, kappa, rho, bounds)
    lo = float(np.linalg.eigvalsh(L)[0])
    if not mats["delay"]:
        return lo, 0.0
    T = np.asarray(P, float).copy()
    T[:12, :12] += theta * np.eye(12)
    return lo, float(np.linalg.eigvalsh(0.5 * (T + T.T))[0])


def solve_storage(mats, rho, bounds, tolerances=None):
    """The storage with the least theta (cvxpy + Clarabel), checked by eigenvalues; None when there is none.

    Parameters
    ----------
    mats : dict
        :func:`lifted_matrices`.
    rho : float
        The proven bound of ``|n|/|e_e|`` on the frame level.
    bounds : vfcert.certify.realloop.camera.bounds.FrameBounds
    tolerances : sequence of float, optional
        Clarabel's tolerances, tried in turn (:func:`vfcert.certify.solver.solve_clarabel`; default
        all of them). Which ones were tried changes only whether a storage is found, never what is
        accepted: every storage returned passes the eigenvalue check.

    Returns
    -------
    dict or None
        ``P`` (list of lists), ``tau_n``, ``sigma``, ``kappa``, ``theta``, ``lambda_min_L``, ``lambda_min_W``,
        ``solver`` (status and tolerance). None: the SDP has no OPTIMAL solution, or its numbers
        fail the eigenvalue check (a solver's word alone is never taken).
    """
    import cvxpy as cp
    from vfcert.certify.solver import LARGE_LMI_SETTINGS, SOLVER_TOLERANCES, solve_clarabel

    from vfcert.errors import SolverError
    d, nz, dim = mats["delay"], mats["nz"], mats["dim"]
    base, Sn, Sr, Sy = _pieces(mats, rho, bounds)
    tau = cp.Variable(nonneg=True)
    kap = cp.Variable(3, nonneg=True)
    L = base - tau * Sn - sum(kap[j] * Sy[j] for j in range(3))
    cons = []
    if d:
        P = cp.Variable((nz, nz), symmetric=True)
        sig = cp.Variable(4, nonneg=True)
        th = cp.Variable(nonneg=True)
        Z, Zp = mats["Z"], mats["Zp"]
        L = L - (Zp.T @ P @ Zp - Z.T @ P @ Z) - sum(sig[j] * Sr[j] for j in range(4))
        Tm = P + th * np.diag(np.r_[np.ones(12), np.zeros(nz - 12)])
        cons += [P[:12, :12] == 0, 0.5 * (Tm + Tm.T) >> _SLACK * np.eye(nz), th <= 0.5]
        objective = cp.Minimize(th)
    else:
        objective = cp.Minimize(0)
    cons.append(0.5 * (L + L.T) >> _SLACK * np.eye(dim))
    prob = cp.Problem(objective, cons)
    try:
        info = solve_clarabel(prob, "camera storage", SOLVER_TOLERANCES if tolerances is None else tuple(tolerances),
                              settings=LARGE_LMI_SETTINGS)
    except SolverError:
        return None
    if info["status"] != cp.OPTIMAL:
        return None
    t = max(float(tau.value), 0.0)
    k = [max(float(v), 0.0) for v in kap.value]
    if d:
        Pv = np.asarray(P.value, float)
        Pv = 0.5 * (Pv + Pv.T)
        Pv[:12, :12] = 0.0
        s, th_v = [max(float(v), 0.0) for v in sig.value], float(th.value)
    else:
        Pv, s, th_v = np.zeros((0, 0)), [0.0] * 4, 0.0
    lo_L, lo_W = check_storage(mats, Pv, t, s, k, th_v, rho, bounds)
    if d and lo_W < 0:  # theta rounded up until the check passes at the stored number
        th_v += -2 * lo_W + 1e-12
        lo_L, lo_W = check_storage(mats, Pv, t, s, k, th_v, rho, bounds)
    if not (lo_L >= 0 and lo_W >= 0 and 0 <= th_v < 0.5):
        return None
    return {"P": Pv.tolist(), "tau_n": t, "sigma": s, "kappa": k, "theta": th_v, "lambda_min_L": lo_L,
            "lambda_min_W": lo_W, "solver": {"status": info["status"], "tolerance": info["tolerance"]}}
