"""Compiled core of the loop: a whole RKMK4 run, or a whole sampled-data run, in one numba call.

The scenario does not depend on the loop's state, so its pose and velocity are
evaluated beforehand (vectorised) at every stage time; the integration itself,
over all steps and batch items, then runs as machine code.  The arithmetic is
that of :mod:`vfcert.sim.loop` (which remains the readable reference and runs the
sampled-data mode); tests hold the two to 1e-12.

References
----------
.. [1] The paper, eqs. (5), (21), (22)-(23), (30)-(32), (46); docs/theory.rst *The closed loop*.
"""

import numpy as np

from vfcert.cache import cached_njit
from vfcert.camera import pinhole_entries

__all__ = ["run_rkmk4", "run_sampled", "RECORD_LAYOUT", "RECORD_SLICES", "N_REC", "needs_compiling"]

# The record of one time step, named once: (name, width); the image coordinates f
# (2n values) follow the fixed part.  vfcert.sim.loop reads the records by these names.
RECORD_LAYOUT = (("e_c", 6), ("e_e", 6), ("e_e_meas", 6), ("e_r", 6), ("u_c", 6), ("u_e", 6),
                 ("V_wo", 6), ("storage", 4), ("cond", 1), ("z_min", 1), ("z_min_feature", 1),
                 ("orthogonality_error", 1))
RECORD_SLICES = {}
_offset = 0
for _name, _width in RECORD_LAYOUT:
    RECORD_SLICES[_name] = (_offset, _offset + _width)
    _offset += _width
N_REC = _offset
# offsets as module constants: numba folds them into the compiled code
R_EC, R_EE, R_EEM, R_ER = (RECORD_SLICES[k][0] for k in ("e_c", "e_e", "e_e_meas", "e_r"))
R_UC, R_UE, R_V, R_STORE = (RECORD_SLICES[k][0] for k in ("u_c", "u_e", "V_wo", "storage"))
R_COND, R_ZMIN, R_ZARG, R_ORTH = (RECORD_SLICES[k][0] for k in ("cond", "z_min", "z_min_feature",
                                                               "orthogonality_error"))
STOP_BEHIND, STOP_ESTIMATE_BEHIND, STOP_RANK, STOP_DIVERGED = 1, 2, 3, 4


_pinhole_entries = cached_njit(pinhole_entries)  # the camera model's own function, compiled


@cached_njit
def _hat(a):
    H = np.zeros((3, 3))
    H[0, 1], H[0, 2], H[1, 0] = -a[2], a[1], a[2]
    H[1, 2], H[2, 0], H[2, 1] = -a[0], -a[1], a[0]
    return H


@cached_njit
def _vee_sk(R):
    return 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])


@cached_njit
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@cached_njit
def _mv(A, x):
    """A @ x for small dense A, without a BLAS call (whose overhead dominates at 3x3)."""
    m, n = A.shape
    out = np.zeros(m)
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc += A[i, j] * x[j]
        out[i] = acc
    return out


@cached_njit
def _mtv(A, x):
    """A.T @ x without BLAS."""
    m, n = A.shape
    out = np.zeros(n)
    for j in range(n):
        acc = 0.0
        for i in range(m):
            acc += A[i, j] * x[i]
        out[j] = acc
    return out


@cached_njit
def _mm(A, B):
    """A @ B without BLAS."""
    m, k = A.shape
    n = B.shape[1]
    out = np.zeros((m, n))
    for i in range(m):
        for j in range(n):
            acc = 0.0
            for l in range(k):
                acc += A[i, l] * B[l, j]
            out[i, j] = acc
    return out


@cached_njit
def _mtm(A, B):
    """A.T @ B without BLAS."""
    return _mm(A.T.copy(), B)


@cached_njit
def _solve_spd6(G, b):
    """Cholesky solve of the 6x6 normal equations J^T J x = J^T r."""
    n = 6
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            acc = G[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = np.sqrt(acc) if acc > 0 else np.nan
            else:
                L[i, j] = acc / L[j, j]
    y = np.zeros(n)
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    x = np.zeros(n)
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]
    return x


@cached_njit
def _orth_err(R):
    """max |R^T R - I|: how far a propagated rotation is from SO(3)."""
    worst = 0.0
    for i in range(3):
        for j in range(3):
            acc = -1.0 if i == j else 0.0
            for k in range(3):
                acc += R[k, i] * R[k, j]
            worst = max(worst, abs(acc))
    return worst


@cached_njit
def _exp(w):
    t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    th = np.sqrt(t2)
    if th < 1e-4:
        a = 1 - t2 / 6 + t2 * t2 / 120
        b = 0.5 - t2 / 24 + t2 * t2 / 720
    else:
        a = np.sin(th) / th
        b = (1 - np.cos(th)) / t2
    W = _hat(w)
    return np.eye(3) + a * W + b * _mm(W, W)


@cached_njit
def _dexp_inv(u, w):
    t2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    th = np.sqrt(t2)
    if th < 1e-4:
        d = 1.0 / 12 + t2 / 720
    else:
        d = (1 - 0.5 * th / np.tan(0.5 * th)) / t2
    uxw = _cross(u, w)
    return w - 0.5 * uxw + d * _cross(u, uxw)


@cached_njit
def _evaluate(pwo, Rwo, V, Rc, pc, Rb, pb, KcB, Ke, pd, Rd, po, lam, pm, lam_m, noise, rec):
    """Rates of the loop at one state; fills ``rec`` (length N_REC + 2n) when it has length.

    The camera sees the true features ``po`` with focal length ``lam`` (plus ``noise``,
    2n pixels); the observer's model of them is ``pm`` and ``lam_m`` (calibration errors).
    """
    n = po.shape[0]
    p = _mtv(Rc, pwo - pc)
    R = _mtm(Rc, Rwo)
    JtJ = np.zeros((6, 6))
    Jtr = np.zeros(6)
    zmin, zarg = 1e300, 0
    row = np.zeros(6)
    for i in range(n):
        # scalar arithmetic: this loop is the hot spot, and small-array temporaries cost
        # more than the flops here
        ox, oy, oz = po[i, 0], po[i, 1], po[i, 2]
        cx = p[0] + R[0, 0] * ox + R[0, 1] * oy + R[0, 2] * oz      # p_ci = p + R p_oi (22)
        cy = p[1] + R[1, 0] * ox + R[1, 1] * oy + R[1, 2] * oz
        cz = p[2] + R[2, 0] * ox + R[2, 1] * oy + R[2, 2] * oz
        ox, oy, oz = pm[i, 0], pm[i, 1], pm[i, 2]                    # the observer's model
        bx = pb[0] + Rb[0, 0] * ox + Rb[0, 1] * oy + Rb[0, 2] * oz  # p_bar_ci
        by = pb[1] + Rb[1, 0] * ox + Rb[1, 1] * oy + Rb[1, 2] * oz
        bz = pb[2] + Rb[2, 0] * ox + Rb[2, 1] * oy + Rb[2, 2] * oz
        if cz < zmin:
            zmin, zarg = cz, i
        f0 = lam * cx / cz + noise[2 * i]                           # (23)
        f1 = lam * cy / cz + noise[2 * i + 1]
        diag, dx, dy = _pinhole_entries(bx, by, bz, lam_m)                 # vfcert.camera's pinhole derivative
        for k in range(2):
            # row k of L_i (31): dk^T [I, -R_bar hat(p_oi)], dk^T(-R_bar hat(o)) = o x (R_bar^T dk)
            d0 = diag if k == 0 else 0.0
            d1 = diag if k == 1 else 0.0
            d2 = dx if k == 0 else dy
            g0 = Rb[0, 0] * d0 + Rb[1, 0] * d1 + Rb[2, 0] * d2
            g1 = Rb[0, 1] * d0 + Rb[1, 1] * d1 + Rb[2, 1] * d2
            g2 = Rb[0, 2] * d0 + Rb[1, 2] * d1 + Rb[2, 2] * d2
            row[0], row[1], row[2] = d0, d1, d2
            row[3], row[4], row[5] = oy * g2 - oz * g1, oz * g0 - ox * g2, ox * g1 - oy * g0
            rk = (f0 - lam_m * bx / bz) if k == 0 else (f1 - lam_m * by / bz)
            for a in range(6):
                Jtr[a] += row[a] * rk
                for b in range(a, 6):
                    JtJ[a, b] += row[a] * row[b]
        if rec.shape[0] > 0:
            rec[N_REC + 2 * i] = f0
            rec[N_REC + 2 * i + 1] = f1
    for a in range(6):
        for b in range(a):
            JtJ[a, b] = JtJ[b, a]
    ee_meas = _solve_spd6(JtJ, Jtr)
    Rec = _mm(Rb, Rd.T.copy())
    ec = np.zeros(6)
    ec[:3] = pb - pd
    ec[3:] = _vee_sk(Rec)
    Ree = _mtm(Rb, R)
    ee = np.zeros(6)
    ee[:3] = p - pb
    ee[3:] = _vee_sk(Ree)
    uc = _mv(KcB, ec)
    r1t = np.zeros(6)
    r1t[:3] = ec[:3]
    r1t[3:] = _mtv(Rb, ec[3:])
    ue = _mv(Ke, ee_meas - r1t)
    vc, wc = uc[:3], uc[3:]
    dpc = _mv(Rc, vc)
    wRc = _mv(Rc, wc)
    dpb = -vc + _cross(pb, wc) + ue[:3]
    wRb = -wc + _mv(Rb, ue[3:])
    e2 = 0.0
    for a in range(6):
        e2 += ec[a] * ec[a] + ee[a] * ee[a]
    dq = np.array([e2, V[0] ** 2 + V[1] ** 2 + V[2] ** 2 + V[3] ** 2 + V[4] ** 2 + V[5] ** 2])
    if rec.shape[0] > 0:
        rec[R_EC:R_EC + 6], rec[R_EE:R_EE + 6], rec[R_EEM:R_EEM + 6] = ec, ee, ee_meas
        rec[R_ER:R_ER + 3] = p - pd
        rec[R_ER + 3:R_ER + 6] = _vee_sk(_mm(R, Rd.T.copy()))
        rec[R_UC:R_UC + 6], rec[R_UE:R_UE + 6], rec[R_V:R_V + 6] = uc, ue, V
        rec[R_STORE] = 0.5 * (ec[0] ** 2 + ec[1] ** 2 + ec[2] ** 2)
        rec[R_STORE + 1] = 0.5 * (3.0 - Rec[0, 0] - Rec[1, 1] - Rec[2, 2])
        rec[R_STORE + 2] = 0.5 * (ee[0] ** 2 + ee[1] ** 2 + ee[2] ** 2)
        rec[R_STORE + 3] = 0.5 * (3.0 - Ree[0, 0] - Ree[1, 1] - Ree[2, 2])
        if np.all(np.isfinite(JtJ)):
            w = np.linalg.eigvalsh(JtJ)
            rec[R_COND] = np.sqrt(w[5] / max(w[0], 1e-300))
        else:  # the loop has left the numbers behind: report J as lost, the run stops there
            rec[R_COND] = np.inf
        rec[R_ZMIN] = zmin
        rec[R_ZARG] = zarg
        rec[R_ORTH] = max(_orth_err(Rc), _orth_err(Rb))
    return dpc, wRc, dpb, wRb, dq


@cached_njit
def _stop_code(r, e2, pb, Rb, pm, cond_max, err_max):
    """Why the run must stop at this record (0: it goes on); one test for both loops."""
    if not (r[R_ZMIN] > 0):
        return STOP_BEHIND
    if not (r[R_COND] <= cond_max):
        return STOP_RANK
    if not (e2 <= err_max * err_max):
        return STOP_DIVERGED
    for a in range(pm.shape[0]):  # the estimate's features must stay in front too
        if (pb + _mv(Rb, pm[a]))[2] <= 0:
            return STOP_ESTIMATE_BEHIND
    return 0


# The continuous-time kernel below computes what _evaluate, _exp, _dexp_inv and the RKMK4 step compute,
# operation for operation and in the same order (a sum starts from 0.0 and adds term by term, as _mm
# and _mv do; an element of exp is (I + a W) + b W^2, as np.eye(3) + a * W + b * _mm(W, W) adds), but
# into arrays allocated once a call: the numbers are the same to the last bit (tests/test_sim.py holds
# it to the readable _evaluate), and a step allocates nothing.

@cached_njit
def _exp_into(w, W, WW, out):
    """``out = _exp(w)``; W and WW are 3 x 3 scratch."""
    t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    th = np.sqrt(t2)
    if th < 1e-4:
        a = 1 - t2 / 6 + t2 * t2 / 120
        b = 0.5 - t2 / 24 + t2 * t2 / 720
    else:
        a = np.sin(th) / th
        b = (1 - np.cos(th)) / t2
    W[0, 0], W[1, 1], W[2, 2] = 0.0, 0.0, 0.0
    W[0, 1], W[0, 2], W[1, 0] = -w[2], w[1], w[2]
    W[1, 2], W[2, 0], W[2, 1] = -w[0], -w[1], w[0]
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for l in range(3):
                acc += W[i, l] * W[l, j]
            WW[i, j] = acc
    for i in range(3):
        for j in range(3):
            out[i, j] = ((1.0 if i == j else 0.0) + a * W[i, j]) + b * WW[i, j]


@cached_njit
def _mm_into(A, B, out):
    """``out = A @ B`` for 3 x 3, as :func:`_mm` sums."""
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for l in range(3):
                acc += A[i, l] * B[l, j]
            out[i, j] = acc


@cached_njit
def _dexp_inv_into(u, w, out):
    """``out = _dexp_inv(u, w)``."""
    t2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    th = np.sqrt(t2)
    if th < 1e-4:
        d = 1.0 / 12 + t2 / 720
    else:
        d = (1 - 0.5 * th / np.tan(0.5 * th)) / t2
    x0 = u[1] * w[2] - u[2] * w[1]
    x1 = u[2] * w[0] - u[0] * w[2]
    x2 = u[0] * w[1] - u[1] * w[0]
    c0 = u[1] * x2 - u[2] * x1
    c1 = u[2] * x0 - u[0] * x2
    c2 = u[0] * x1 - u[1] * x0
    out[0] = (w[0] - 0.5 * x0) + d * c0
    out[1] = (w[1] - 0.5 * x1) + d * c1
    out[2] = (w[2] - 0.5 * x2) + d * c2


@cached_njit
def _evaluate_into(pwo, Rwo, V, Rc, pc, Rb, pb, KcB, Ke, pd, Rd, po, lam, pm, lam_m, noise, rec, ws, Ls, rates):
    """:func:`_evaluate` into ``rates`` (rows dpc, wRc, dpb, wRb; row 4 holds dq), scratch ``ws`` (12, 6), ``Ls`` (3, 6, 6).

    Returns |e|^2 (dq[0]).
    """
    n = po.shape[0]
    p, e_d, ec, ee, uc, ue = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5]
    Jtr, row, y, x, r1t, dm = ws[6], ws[7], ws[8], ws[9], ws[10], ws[11]
    JtJ, L, M3 = Ls[0], Ls[1], Ls[2]
    R, Rec, Ree, Rrd = M3[0:3, 0:3], M3[0:3, 3:6], M3[3:6, 0:3], M3[3:6, 3:6]
    for a in range(3):
        e_d[a] = pwo[a] - pc[a]
    for j in range(3):  # p = Rc^T (pwo - pc)
        acc = 0.0
        for i in range(3):
            acc += Rc[i, j] * e_d[i]
        p[j] = acc
    for i in range(3):  # R = Rc^T Rwo
        for j in range(3):
            acc = 0.0
            for l in range(3):
                acc += Rc[l, i] * Rwo[l, j]
            R[i, j] = acc
    for a in range(6):
        Jtr[a] = 0.0
        for b in range(6):
            JtJ[a, b] = 0.0
    zmin, zarg = 1e300, 0
    for i in range(n):
        ox, oy, oz = po[i, 0], po[i, 1], po[i, 2]
        cx = p[0] + R[0, 0] * ox + R[0, 1] * oy + R[0, 2] * oz      # p_ci = p + R p_oi (22)
        cy = p[1] + R[1, 0] * ox + R[1, 1] * oy + R[1, 2] * oz
        cz = p[2] + R[2, 0] * ox + R[2, 1] * oy + R[2, 2] * oz
        ox, oy, oz = pm[i, 0], pm[i, 1], pm[i, 2]                    # the observer's model
        bx = pb[0] + Rb[0, 0] * ox + Rb[0, 1] * oy + Rb[0, 2] * oz  # p_bar_ci
        by = pb[1] + Rb[1, 0] * ox + Rb[1, 1] * oy + Rb[1, 2] * oz
        bz = pb[2] + Rb[2, 0] * ox + Rb[2, 1] * oy + Rb[2, 2] * oz
        if cz < zmin:
            zmin, zarg = cz, i
        f0 = lam * cx / cz + noise[2 * i]                           # (23)
        f1 = lam * cy / cz + noise[2 * i + 1]
        for k in range(2):
            d0 = lam_m / bz if k == 0 else 0.0
            d1 = lam_m / bz if k == 1 else 0.0
            d2 = -lam_m * (bx if k == 0 else by) / (bz * bz)
            g0 = Rb[0, 0] * d0 + Rb[1, 0] * d1 + Rb[2, 0] * d2
            g1 = Rb[0, 1] * d0 + Rb[1, 1] * d1 + Rb[2, 1] * d2
            g2 = Rb[0, 2] * d0 + Rb[1, 2] * d1 + Rb[2, 2] * d2
            row[0], row[1], row[2] = d0, d1, d2
            row[3], row[4], row[5] = oy * g2 - oz * g1, oz * g0 - ox * g2, ox * g1 - oy * g0
            rk = (f0 - lam_m * bx / bz) if k == 0 else (f1 - lam_m * by / bz)
            for a in range(6):
                Jtr[a] += row[a] * rk
                for b in range(a, 6):
                    JtJ[a, b] += row[a] * row[b]
        if rec.shape[0] > 0:
            rec[N_REC + 2 * i] = f0
            rec[N_REC + 2 * i + 1] = f1
    for a in range(6):
        for b in range(a):
            JtJ[a, b] = JtJ[b, a]
    # ee_meas = _solve_spd6(JtJ, Jtr), into x (L, y scratch)
    for i in range(6):
        for j in range(i + 1):
            acc = JtJ[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = np.sqrt(acc) if acc > 0 else np.nan
            else:
                L[i, j] = acc / L[j, j]
    for i in range(6):
        acc = Jtr[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(5, -1, -1):
        acc = y[i]
        for k in range(i + 1, 6):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]
    ee_meas = x
    for i in range(3):  # Rec = Rb Rd^T
        for j in range(3):
            acc = 0.0
            for l in range(3):
                acc += Rb[i, l] * Rd[j, l]
            Rec[i, j] = acc
    for a in range(3):
        ec[a] = pb[a] - pd[a]
    ec[3] = 0.5 * (Rec[2, 1] - Rec[1, 2])
    ec[4] = 0.5 * (Rec[0, 2] - Rec[2, 0])
    ec[5] = 0.5 * (Rec[1, 0] - Rec[0, 1])
    for i in range(3):  # Ree = Rb^T R
        for j in range(3):
            acc = 0.0
            for l in range(3):
                acc += Rb[l, i] * R[l, j]
            Ree[i, j] = acc
    for a in range(3):
        ee[a] = p[a] - pb[a]
    ee[3] = 0.5 * (Ree[2, 1] - Ree[1, 2])
    ee[4] = 0.5 * (Ree[0, 2] - Ree[2, 0])
    ee[5] = 0.5 * (Ree[1, 0] - Ree[0, 1])
    for i in range(6):  # uc = KcB ec
        acc = 0.0
        for j in range(6):
            acc += KcB[i, j] * ec[j]
        uc[i] = acc
    for a in range(3):
        r1t[a] = ec[a]
    for j in range(3):  # r1t[3:] = Rb^T ec[3:]
        acc = 0.0
        for i in range(3):
            acc += Rb[i, j] * ec[3 + i]
        r1t[3 + j] = acc
    for a in range(6):
        dm[a] = ee_meas[a] - r1t[a]
    for i in range(6):  # ue = Ke (ee_meas - r1t)
        acc = 0.0
        for j in range(6):
            acc += Ke[i, j] * dm[j]
        ue[i] = acc
    for i in range(3):
        acc = 0.0
        for j in range(3):
            acc += Rc[i, j] * uc[j]
        rates[0, i] = acc                                            # dpc = Rc vc
        acc = 0.0
        for j in range(3):
            acc += Rc[i, j] * uc[3 + j]
        rates[1, i] = acc                                            # wRc = Rc wc
    # dpb = -vc + pb x wc + ue[:3]
    rates[2, 0] = (-uc[0] + (pb[1] * uc[5] - pb[2] * uc[4])) + ue[0]
    rates[2, 1] = (-uc[1] + (pb[2] * uc[3] - pb[0] * uc[5])) + ue[1]
    rates[2, 2] = (-uc[2] + (pb[0] * uc[4] - pb[1] * uc[3])) + ue[2]
    for i in range(3):  # wRb = -wc + Rb ue[3:]
        acc = 0.0
        for j in range(3):
            acc += Rb[i, j] * ue[3 + j]
        rates[3, i] = -uc[3 + i] + acc
    e2 = 0.0
    for a in range(6):
        e2 += ec[a] * ec[a] + ee[a] * ee[a]
    rates[4, 0] = e2
    rates[4, 1] = V[0] ** 2 + V[1] ** 2 + V[2] ** 2 + V[3] ** 2 + V[4] ** 2 + V[5] ** 2
    if rec.shape[0] > 0:
        for a in range(6):
            rec[R_EC + a], rec[R_EE + a], rec[R_EEM + a] = ec[a], ee[a], ee_meas[a]
        for a in range(3):
            rec[R_ER + a] = p[a] - pd[a]
        for i in range(3):  # R Rd^T
            for j in range(3):
                acc = 0.0
                for l in range(3):
                    acc += R[i, l] * Rd[j, l]
                Rrd[i, j] = acc
        rec[R_ER + 3] = 0.5 * (Rrd[2, 1] - Rrd[1, 2])
        rec[R_ER + 4] = 0.5 * (Rrd[0, 2] - Rrd[2, 0])
        rec[R_ER + 5] = 0.5 * (Rrd[1, 0] - Rrd[0, 1])
        for a in range(6):
            rec[R_UC + a], rec[R_UE + a], rec[R_V + a] = uc[a], ue[a], V[a]
        rec[R_STORE] = 0.5 * (ec[0] ** 2 + ec[1] ** 2 + ec[2] ** 2)
        rec[R_STORE + 1] = 0.5 * (3.0 - Rec[0, 0] - Rec[1, 1] - Rec[2, 2])
        rec[R_STORE + 2] = 0.5 * (ee[0] ** 2 + ee[1] ** 2 + ee[2] ** 2)
        rec[R_STORE + 3] = 0.5 * (3.0 - Ree[0, 0] - Ree[1, 1] - Ree[2, 2])
        if np.all(np.isfinite(JtJ)):
            w = np.linalg.eigvalsh(JtJ)
            rec[R_COND] = np.sqrt(w[5] / max(w[0], 1e-300))
        else:  # the loop has left the numbers behind: report J as lost, the run stops there
            rec[R_COND] = np.inf
        rec[R_ZMIN] = zmin
        rec[R_ZARG] = zarg
        rec[R_ORTH] = max(_orth_err(Rc), _orth_err(Rb))
    return e2


@cached_njit
def run_rkmk4(t, k_begin, k_end, P0, R0, V0, Pm, Rm, Vm, P1, R1, V1, Rc, pc, Rb, pb, q_all,
              KcB, Ke, pd, Rd, po, lam, pm, lam_m, cond_max, err_max, rec, integ, stop, code):
    """Record t_k and step to t_{k+1} for k_begin <= k < k_end, for every live item.

    Records go into ``rec`` (N, T, N_REC + 2n); the state ``Rc, pc, Rb, pb`` and the
    running integrals ``q_all`` are updated in place, so a run is a sequence of
    calls (the progress bar advances between them).  Scenario arrays: ``*0`` at
    t_k (right limits), ``*m`` at t_k + h/2, ``*1`` at t_{k+1} (left limits).
    ``stop[i]`` is the index at which item i stopped (a feature at or behind the
    camera, J above ``cond_max``, |e| above ``err_max`` or non-finite), else -1.
    The arithmetic of RKMK4 with :func:`_evaluate`, step for step (see the note above).
    """
    N, T = Rc.shape[0], t.shape[0]
    empty = np.zeros(0)
    quiet = np.zeros(2 * po.shape[0])  # no pixel noise in continuous time
    ws = np.zeros((12, 6))
    Ls = np.zeros((3, 6, 6))
    ks = np.zeros((4, 5, 3))  # the stages: dpc, dexp^-1 wRc, dpb, dexp^-1 wRb, dq (first two)
    rates = np.zeros((5, 3))
    Rci, Rbi = np.zeros((3, 3)), np.zeros((3, 3))
    pci, pbi, q = np.zeros(3), np.zeros(3), np.zeros(2)
    Rcs, Rbs, E, W, WW = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3))
    pcs, pbs, uc, ub, dx = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    for i in range(N):
        if stop[i] >= 0:
            continue
        Rci[:, :], pci[:], Rbi[:, :], pbi[:] = Rc[i], pc[i], Rb[i], pb[i]
        q[:] = q_all[i]
        for k in range(k_begin, k_end):
            r = rec[i, k]
            e2 = _evaluate_into(P0[k, i], R0[k, i], V0[k, i], Rci, pci, Rbi, pbi, KcB[i], Ke[i], pd[i],
                                Rd[i], po, lam, pm, lam_m, quiet, r, ws, Ls, rates)
            for a in range(3):
                ks[0, 0, a], ks[0, 1, a], ks[0, 2, a], ks[0, 3, a] = rates[0, a], rates[1, a], rates[2, a], rates[3, a]
            ks[0, 4, 0], ks[0, 4, 1] = rates[4, 0], rates[4, 1]
            integ[i, k, 0], integ[i, k, 1] = q[0], q[1]
            code[i] = _stop_code(r, e2, pbi, Rbi, pm, cond_max, err_max)
            if code[i] != 0:
                stop[i] = k
                break
            if k == T - 1:
                break
            h = t[k + 1] - t[k]
            for s in range(3):
                c = 0.5 if s < 2 else 1.0
                ch = c * h
                for a in range(3):
                    uc[a], ub[a] = ch * ks[s, 1, a], ch * ks[s, 3, a]
                _exp_into(uc, W, WW, E)
                _mm_into(E, Rci, Rcs)
                _exp_into(ub, W, WW, E)
                _mm_into(E, Rbi, Rbs)
                for a in range(3):
                    pcs[a], pbs[a] = pci[a] + ch * ks[s, 0, a], pbi[a] + ch * ks[s, 2, a]
                if s < 2:
                    _evaluate_into(Pm[k, i], Rm[k, i], Vm[k, i], Rcs, pcs, Rbs, pbs, KcB[i], Ke[i],
                                   pd[i], Rd[i], po, lam, pm, lam_m, quiet, empty, ws, Ls, rates)
                else:
                    _evaluate_into(P1[k, i], R1[k, i], V1[k, i], Rcs, pcs, Rbs, pbs, KcB[i], Ke[i],
                                   pd[i], Rd[i], po, lam, pm, lam_m, quiet, empty, ws, Ls, rates)
                for a in range(3):
                    ks[s + 1, 0, a], ks[s + 1, 2, a] = rates[0, a], rates[2, a]
                _dexp_inv_into(uc, rates[1], dx)
                for a in range(3):
                    ks[s + 1, 1, a] = dx[a]
                _dexp_inv_into(ub, rates[3], dx)
                for a in range(3):
                    ks[s + 1, 3, a] = dx[a]
                ks[s + 1, 4, 0], ks[s + 1, 4, 1] = rates[4, 0], rates[4, 1]
            w6 = h / 6.0
            for a in range(3):  # w6 * (k0 + 2 k1 + 2 k2 + k3), element for element
                uc[a] = w6 * (ks[0, 1, a] + 2 * ks[1, 1, a] + 2 * ks[2, 1, a] + ks[3, 1, a])  # uRc
                ub[a] = w6 * (ks[0, 3, a] + 2 * ks[1, 3, a] + 2 * ks[2, 3, a] + ks[3, 3, a])  # uRb
                pcs[a] = w6 * (ks[0, 0, a] + 2 * ks[1, 0, a] + 2 * ks[2, 0, a] + ks[3, 0, a])  # dpc
                pbs[a] = w6 * (ks[0, 2, a] + 2 * ks[1, 2, a] + 2 * ks[2, 2, a] + ks[3, 2, a])  # dpb
            for a in range(2):
                q[a] = q[a] + w6 * (ks[0, 4, a] + 2 * ks[1, 4, a] + 2 * ks[2, 4, a] + ks[3, 4, a])
            _exp_into(uc, W, WW, E)
            _mm_into(E, Rci, Rcs)
            _exp_into(ub, W, WW, E)
            _mm_into(E, Rbi, Rbs)
            Rci[:, :], Rbi[:, :] = Rcs, Rbs
            for a in range(3):
                pci[a], pbi[a] = pci[a] + pcs[a], pbi[a] + pbs[a]
        Rc[i], pc[i], Rb[i], pb[i], q_all[i] = Rci, pci, Rbi, pbi, q


@cached_njit
def _left_jacobian(w):
    t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    th = np.sqrt(t2)
    if th < 1e-4:
        b = 0.5 - t2 / 24 + t2 * t2 / 720
        c = 1.0 / 6 - t2 / 120 + t2 * t2 / 5040
    else:
        b = (1 - np.cos(th)) / t2
        c = (th - np.sin(th)) / (t2 * th)
    W = _hat(w)
    return np.eye(3) + b * W + c * _mm(W, W)


@cached_njit
def _errors(pwo, Rwo, Rc, pc, Rb, pb, pd, Rd):
    """|e|^2 of the true errors e = [e_c; e_e] at one state (for the trapezoid of int |e|^2)."""
    p = _mtv(Rc, pwo - pc)
    R = _mtm(Rc, Rwo)
    ec_p = pb - pd
    ec_r = _vee_sk(_mm(Rb, Rd.T.copy()))
    ee_p = p - pb
    ee_r = _vee_sk(_mtm(Rb, R))
    acc = 0.0
    for a in range(3):
        acc += ec_p[a] ** 2 + ec_r[a] ** 2 + ee_p[a] ** 2 + ee_r[a] ** 2
    return acc


@cached_njit
def run_sampled(t, is_frame, delay, k_begin, k_end, P0, R0, V0, P1, R1, V1, Rc, pc, Rb, pb, q_all,
                queue, n_queued, held, frame_no, noise, KcB, Ke, pd, Rd, po, lam, pm, lam_m, cond_max, err_max,
                rec, integ, stop, code):
    """The sampled-data loop (image at the frames, inputs held, exact flows) for k_begin <= k < k_end.

    The arithmetic of :func:`vfcert.sim.loop.simulate_arrays` in sampled mode: at a
    frame the inputs computed from the image join a queue of ``delay + 1``; the
    controller applies the oldest once ``delay`` newer ones wait (zeros before).
    ``queue`` (N, delay + 1, 18), ``n_queued`` (N,), ``held`` (N, 18) and ``frame_no``
    (N,) carry the controller's state between calls, like the loop's state; ``noise``
    (frames, N, 2n) is the pixel noise of each frame.  Scenario arrays:
    ``*0`` at t_k (right limits), ``*1`` at t_{k+1} (left limits).
    """
    N, T = Rc.shape[0], t.shape[0]
    quiet = np.zeros(2 * po.shape[0])
    for i in range(N):
        if stop[i] >= 0:
            continue
        Rci, pci, Rbi, pbi = Rc[i].copy(), pc[i].copy(), Rb[i].copy(), pb[i].copy()
        q = q_all[i].copy()
        for k in range(k_begin, k_end):
            r = rec[i, k]
            if is_frame[k]:
                px = noise[frame_no[i] if noise.shape[0] > 1 else 0, i]
                frame_no[i] += 1
            else:
                px = quiet
            ev = _evaluate(P0[k, i], R0[k, i], V0[k, i], Rci, pci, Rbi, pbi, KcB[i], Ke[i], pd[i],
                           Rd[i], po, lam, pm, lam_m, px, r)
            if is_frame[k]:
                m = n_queued[i]
                queue[i, m, 0:6] = r[R_UC:R_UC + 6]
                queue[i, m, 6:12] = r[R_UE:R_UE + 6]
                queue[i, m, 12:18] = r[R_EEM:R_EEM + 6]
                n_queued[i] = m + 1
                if n_queued[i] > delay:
                    held[i] = queue[i, 0]
                    for j in range(n_queued[i] - 1):
                        queue[i, j] = queue[i, j + 1]
                    n_queued[i] -= 1
            # the controller applies what it holds (the records show the held values)
            r[R_UC:R_UC + 6] = held[i, 0:6]
            r[R_UE:R_UE + 6] = held[i, 6:12]
            r[R_EEM:R_EEM + 6] = held[i, 12:18]
            integ[i, k, 0], integ[i, k, 1] = q[0], q[1]
            e2 = ev[4][0]
            code[i] = _stop_code(r, e2, pbi, Rbi, pm, cond_max, err_max)
            if code[i] != 0:
                stop[i] = k
                break
            if k == T - 1:
                break
            h = t[k + 1] - t[k]
            vc, wc = held[i, 0:3].copy(), held[i, 3:6].copy()
            vue, wue = held[i, 6:9].copy(), held[i, 9:12].copy()
            Rc_n = _mm(Rci, _exp(h * wc))
            pc_n = pci + _mv(Rci, _mv(_left_jacobian(h * wc), h * vc))
            E = _exp(-h * wc)
            Rb_n = _mm(_mm(E, Rbi), _exp(h * wue))
            pb_n = _mv(E, pbi) + _mv(_left_jacobian(-h * wc), h * (vue - vc))
            e2_next = _errors(P1[k, i], R1[k, i], Rc_n, pc_n, Rb_n, pb_n, pd[i], Rd[i])
            w2 = 0.0
            w2n = 0.0
            for a in range(6):
                w2 += V0[k, i, a] ** 2
                w2n += V1[k, i, a] ** 2
            q[0] += 0.5 * h * (e2 + e2_next)
            q[1] += 0.5 * h * (w2 + w2n)
            Rci, pci, Rbi, pbi = Rc_n, pc_n, Rb_n, pb_n
        Rc[i], pc[i], Rb[i], pb[i], q_all[i] = Rci, pci, Rbi, pbi, q


def needs_compiling():
    """Will the next run compile the kernel (about 15 s)? False once it is compiled here or cached in :func:`vfcert.cache.numba_cache_dir`."""
    import os
    try:
        if run_rkmk4.signatures:
            return False
        return not os.path.exists(run_rkmk4._cache._cache_file._index_path)
    except AttributeError:  # another numba's internals: say it, to be safe
        return True
