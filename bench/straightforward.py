"""The straightforward implementation the simulator is benchmarked against.

The same closed loop (camera (5), observer (21), measured e_e from (32), control
(46)) written the obvious way: one state vector with flattened rotation
matrices, integrated by ``scipy.integrate.solve_ivp`` (RK45) piece by piece
around t = 4, and the integrals of |e|^2 and |V_wo|^2 as extra states.
"""

import numpy as np
from scipy.integrate import solve_ivp


def _hat(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def _vee(S):
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def _expm_so3(w):
    th = np.linalg.norm(w)
    W = _hat(w)
    if th < 1e-8:
        return np.eye(3) + W + 0.5 * W @ W
    return np.eye(3) + np.sin(th) / th * W + (1 - np.cos(th)) / th ** 2 * W @ W


def _target(t):
    if t < 4.0:
        s, c = np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)
        p = np.array([0.25 * s, 0.25 * s, 1 + 0.25 * s])
        pdot = 0.5 * np.pi * c * np.ones(3)
        xi = np.pi / 8 * np.array([s, c, c])
        xidot = np.pi ** 2 / 4 * np.array([c, -s, -s])
    else:
        p, pdot = np.array([0.0, 0, 1]), np.zeros(3)
        xi, xidot = np.array([0.0, np.pi / 8, np.pi / 8]), np.zeros(3)
    R = _expm_so3(xi)
    th = np.linalg.norm(xi)
    X = _hat(xi)
    Jr = np.eye(3) - (1 - np.cos(th)) / th ** 2 * X + (th - np.sin(th)) / th ** 3 * X @ X
    return p, R, np.concatenate([R.T @ pdot, Jr @ xidot])


def make_rhs(Kc, Ke, p_d, features, lam=800.0):
    Bd = np.eye(6)
    Bd[3:, :3] = _hat(p_d)
    KcB = Kc @ Bd

    def rhs(t, y):
        pc, Rc = y[0:3], y[3:12].reshape(3, 3)
        pb, Rb = y[12:15], y[15:24].reshape(3, 3)
        p_wo, R_wo, V = _target(t)
        p, R = Rc.T @ (p_wo - pc), Rc.T @ R_wo
        J, r = [], []
        for po in features:
            pci, pbi = p + R @ po, pb + Rb @ po
            f = lam * pci[:2] / pci[2]
            fb = lam * pbi[:2] / pbi[2]
            D = np.array([[lam / pbi[2], 0, -lam * pbi[0] / pbi[2] ** 2],
                          [0, lam / pbi[2], -lam * pbi[1] / pbi[2] ** 2]])
            J.append(D @ np.hstack([np.eye(3), -Rb @ _hat(po)]))
            r.append(f - fb)
        ee = np.linalg.pinv(np.vstack(J)) @ np.concatenate(r)
        ec = np.concatenate([pb - p_d, _vee(Rb)])
        uc = KcB @ ec
        ue = Ke @ (ee - np.concatenate([ec[:3], Rb.T @ ec[3:]]))
        v, w = uc[:3], uc[3:]
        dRc = Rc @ _hat(w)
        dRb = -_hat(w) @ Rb + Rb @ _hat(ue[3:])
        e_true = np.concatenate([ec, p - pb, _vee(Rb.T @ R)])
        return np.concatenate([Rc @ v, dRc.ravel(), -v + np.cross(pb, w) + ue[:3], dRb.ravel(),
                               [e_true @ e_true, V @ V]])
    return rhs


def run(Kc, Ke, p_d, features, rtol, atol, duration=8.0, method="RK45"):
    """Returns (int |e|^2, int |V_wo|^2, number of RHS evaluations)."""
    rhs = make_rhs(Kc, Ke, np.asarray(p_d, float), features)
    y = np.concatenate([np.zeros(3), np.eye(3).ravel(), [0, 0, 1.0], np.eye(3).ravel(), [0, 0]])
    nfev = 0
    for a, b in ((0.0, min(4.0, duration)), (4.0, duration)):
        if b <= a:
            continue
        sol = solve_ivp(rhs, (a, b), y, method=method, rtol=rtol, atol=atol)
        y, nfev = sol.y[:, -1], nfev + sol.nfev
    return y[24], y[25], nfev
