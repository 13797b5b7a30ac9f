"""Attained lower bounds of the sampled loop's L2-gain: the lifted loop on a subspace of inputs.

Lifting turns the sampled loop (continuous w, continuous e) into a discrete system
whose input and output at frame k are the signals over ``[t_k, t_{k+1})``.  Any
subspace of inputs gives a lower bound of the gain: restricted to it, the lifted
loop is a finite-dimensional discrete LTI system ``(Ad, Bd, Cd, Dd)``, and for a
stable discrete system ``||G||_inf >= sigma_max(G(e^{j theta}))`` at every
``theta``.  The value at one frequency is attained (in the limit of a long
sinusoidal input of that frequency in the subspace), so it is a proven lower end,
which no failed test could give.

* :func:`lifted_peak`: w within a frame a polynomial of degree p (orthonormal
  Legendre basis).  Only ``e' = u + E0 w`` flows and u is held, so e is a
  polynomial too and its energy over the frame is exact by Gauss-Legendre
  quadrature.  The worst input within a frame is smooth (``h / gamma`` is small),
  so the bound converges fast in p: p = 3 agrees with p = 5 to 1e-12 on the paper's
  gain sets, 1.0001 F_min included.
* :func:`gamma_fast_sampling_lower`: w piecewise constant on ``h/N`` sub-intervals,
  the classical fast-sampling bound that rises as N doubles; the test oracle.

References
----------
.. [1] B. Bamieh and J. B. Pearson, "A general framework for linear periodic systems
   with applications to H-infinity sampled-data control", IEEE Trans. Automatic
   Control 37(4), 1992 (the lifting).
.. [2] T. Chen and B. Francis, "Optimal Sampled-Data Control Systems", Springer, 1995,
   ch. 10 (fast sampling).
"""

from dataclasses import dataclass
import math

import numpy as np
from numpy.polynomial import legendre

from vfcert.certify.sampled.hybrid import frame_map, hybrid_matrices

__all__ = ["LiftedPeak", "lifted_system", "lifted_gain_at", "lifted_peak", "fast_sampling_system",
           "fast_sampling_gain_at", "gamma_fast_sampling_lower", "LIFT_DEGREE"]

LIFT_DEGREE = 3
"""Degree of the polynomial inputs within a frame (see the module docstring)."""

_GRID = 33
_REFINE = 28
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def lifted_system(K_mat, frame_rate, delay=0, degree=LIFT_DEGREE):
    """The lifted loop with w a polynomial of ``degree`` within each frame.

    Returns ``(Ad, Bd, Cd, Dd)``: ``x_{k+1} = Ad x_k + Bd c_k``, ``z_k = Cd x_k + Dd c_k``,
    with ``x_k`` the hybrid state after frame k's jump, ``c_k`` the input's coordinates
    in an orthonormal basis of ``L2[0, h]^6`` (``|c_k|^2`` is the input's energy over the
    frame) and ``|z_k|^2`` the energy of e over the frame, both exact.
    """
    A, B, C, J = hybrid_matrices(K_mat, delay)
    h = 1.0 / float(frame_rate)
    nx, ne, nw = A.shape[0], C.shape[0], B.shape[1]
    p = int(degree)
    nq = p + 2  # |e|^2 has degree 2p + 2: Gauss-Legendre with p + 2 nodes is exact
    xq, wq = legendre.leggauss(nq)
    tq, sq = h * (1.0 + xq) / 2.0, np.sqrt(h * wq / 2.0)
    # Psi_j(tau) = int_0^tau psi_j, psi_j = sqrt((2j + 1)/h) P_j(2 tau/h - 1) orthonormal on [0, h]
    Psi_q, Psi_h = np.zeros((nq, p + 1)), np.zeros(p + 1)
    for j in range(p + 1):
        integral = legendre.Legendre.basis(j).integ(lbnd=-1)
        scale = math.sqrt((2 * j + 1) / h) * h / 2.0
        Psi_q[:, j], Psi_h[j] = scale * integral(xq), scale * integral(1.0)
    E0 = B[:ne]
    Cd, Dd = np.zeros((ne * nq, nx)), np.zeros((ne * nq, nw * (p + 1)))
    for q in range(nq):  # e(tau_q) = e_k + tau_q u_k + E0 sum_j Psi_j(tau_q) c_j
        rows = slice(q * ne, (q + 1) * ne)
        Cd[rows, :ne] = sq[q] * np.eye(ne)
        Cd[rows, ne:2 * ne] = sq[q] * tq[q] * np.eye(ne)
        Dd[rows] = sq[q] * np.kron(Psi_q[q], E0)
    Bend = np.zeros((nx, nw * (p + 1)))
    Bend[:ne] = np.kron(Psi_h, E0)
    return frame_map(K_mat, frame_rate, delay), J @ Bend, Cd, Dd


def _gain_precise(system, theta, dps=40):
    """``sigma_max(G(e^{j theta}))`` of the float matrices in ``dps`` digits (mpmath): rounding no longer matters."""
    import mpmath as mp
    Ad, Bd, Cd, Dd = system
    with mp.workdps(dps):
        z = mp.expj(mp.mpf(float(theta)))
        n, m = Ad.shape[0], Bd.shape[1]
        M = mp.matrix(n, n)
        for i in range(n):
            for j in range(n):
                M[i, j] = (z if i == j else 0) - mp.mpf(float(Ad[i, j]))
        G = mp.matrix(Cd.tolist()) * (mp.inverse(M) * mp.matrix(Bd.tolist())) + mp.matrix(Dd.tolist())
        top = max(mp.eighe(G.transpose_conj() * G, eigvals_only=True))
        value = mp.sqrt(max(top, 0)) * (1 - mp.mpf(10) ** (4 - dps))
        f = float(value)
        return float(np.nextafter(f, 0.0)) if f > value else f  # the float at or below it


_KAPPA_PRECISE = 1e8  # above it the float allowance would pass ~1e-6 relative: evaluate in 40 digits instead


def _gain(system, theta):
    """``sigma_max(G(e^{j theta}))``, a value the true one is never below (an attained lower end).

    The resolvent ``(zI - Ad)^-1`` in floats is off by up to ``N eps kappa(zI - Ad)`` relative; near
    F_min a mode nears the unit circle and kappa grows without bound (a 40-digit evaluation was
    1.8e-8 to 1.6e-7 relative below the float one there). Up to ``kappa = 1e8`` the float value less
    ten times that allowance is returned (at most about 1e-6 relative lost); beyond, the 40-digit
    value (mpmath), rounded down to a float.
    """
    Ad, Bd, Cd, Dd = system
    M = np.exp(1j * theta) * np.eye(Ad.shape[0]) - Ad
    sv = np.linalg.svd(M, compute_uv=False)
    kappa = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if not kappa <= _KAPPA_PRECISE:
        return _gain_precise(system, theta)
    G = Cd @ np.linalg.solve(M, Bd) + Dd
    sigma = float(np.linalg.svd(G, compute_uv=False)[0])
    return sigma * (1.0 - 10.0 * Ad.shape[0] * np.finfo(float).eps * (kappa + 1.0))


def _gain_float(system, theta):
    """The float value, for the search only (where to look); never reported."""
    Ad, Bd, Cd, Dd = system
    G = Cd @ np.linalg.solve(np.exp(1j * theta) * np.eye(Ad.shape[0]) - Ad, Bd) + Dd
    return float(np.linalg.svd(G, compute_uv=False)[0])


def _modal(system):
    """A fast evaluator of the gain for the search (modal form), or the direct one.

    ``G(z) = (Cd V) diag(1/(z - lambda)) (V^-1 Bd) + Dd`` when Ad's eigenvectors are
    well conditioned; the value reported is always evaluated directly (:func:`_gain`).
    """
    Ad, Bd, Cd, Dd = system
    lam, V = np.linalg.eig(Ad)
    if not np.linalg.cond(V) < 1e6:
        return lambda theta: _gain_float(system, theta)
    CV, VB = Cd @ V, np.linalg.solve(V, Bd)

    def gain(theta):
        G = (CV / (np.exp(1j * theta) - lam)) @ VB + Dd
        return float(np.sqrt(max(np.linalg.eigvalsh(G.conj().T @ G)[-1], 0.0)))
    return gain


def lifted_gain_at(K_mat, frame_rate, delay, theta, degree=LIFT_DEGREE):
    """``sigma_max`` of the lifted loop's response at ``theta`` [rad per frame]: an attained gain."""
    return _gain(lifted_system(K_mat, frame_rate, delay, degree), float(theta))


@dataclass(frozen=True)
class LiftedPeak:
    """The largest attained gain found, and where.

    Attributes
    ----------
    gamma : float
        ``sigma_max(G(e^{j theta}))`` of the lifted loop, a lower bound of the L2-gain.
    theta : float
        The frequency [rad per frame] in ``[0, pi]`` where it is attained.
    degree : int
        Degree of the polynomial inputs within a frame.
    """

    gamma: float
    theta: float
    degree: int


def lifted_peak(K_mat, frame_rate, delay=0, degree=LIFT_DEGREE):
    """The peak over frequency of the lifted loop's gain (a grid, the modes' angles, then golden sections).

    The search only decides where to look; the value returned is the gain evaluated at
    the returned ``theta``, so it is a lower bound wherever the search lands.  The
    loop must be stable (spectral radius < 1).
    """
    system = lifted_system(K_mat, frame_rate, delay, degree)
    search = _modal(system)
    lam = np.linalg.eigvals(system[0])
    # a lightly damped mode peaks near its angle, within about 1 - |lambda| of it
    modes = [(abs(float(np.angle(z))), max(1.0 - abs(z), 1e-9)) for z in lam if abs(z) > 0.5]
    step = math.pi / (_GRID - 1)
    candidates = [(t, step) for t in np.linspace(0.0, math.pi, _GRID)]
    candidates += [(t, min(step, 4.0 * w)) for t, w in modes]
    values = [(search(t), t, w) for t, w in candidates]
    values.sort(reverse=True)
    best_g, best_t = values[0][0], values[0][1]
    for g0, t0, w in values[:2]:
        a, b = max(0.0, t0 - w), min(math.pi, t0 + w)
        c1, c2 = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
        f1, f2 = search(c1), search(c2)
        for _ in range(_REFINE):
            for f, c in ((f1, c1), (f2, c2)):
                if f > best_g:
                    best_g, best_t = f, c
            if f1 > f2:
                b, c2, f2 = c2, c1, f1
                c1 = b - _GOLDEN * (b - a)
                f1 = search(c1)
            else:
                a, c1, f1 = c1, c2, f2
                c2 = a + _GOLDEN * (b - a)
                f2 = search(c2)
    return LiftedPeak(_gain(system, best_t), float(best_t), int(degree))


def fast_sampling_system(K_mat, frame_rate, delay=0, N=16):
    """The lifted loop with w piecewise constant on h/N sub-intervals, as ``(Ad, Bd, Cd, Dd)``.

    The output energy over each sub-interval is exact
    (``int_0^delta |e + tau v|^2 = delta|e|^2 + delta^2 e^T v + delta^3/3 |v|^2``).
    """
    A, B, C, J = hybrid_matrices(K_mat, delay)
    h = 1.0 / float(frame_rate)
    dt = h / N
    nx, nw = A.shape[0], B.shape[1]
    # the state after the frame's jump, x_k = J x(t_k^-); within the frame u and r are constant
    # zeta = [x_k; w_1..w_N]; e_j (start of sub-interval j) and v_j = u + E0 w_j are linear in zeta
    n_e = C.shape[0]
    dim = nx + nw * N
    Ex = np.zeros((n_e, dim))
    Ex[:, :nx] = C
    U = np.zeros((n_e, dim))
    U[:, n_e:2 * n_e] = np.eye(n_e)  # u sits right after e in x
    Qf = np.zeros((dim, dim))
    e_j = Ex.copy()
    Bw = B[:n_e]
    for j in range(N):
        v_j = U.copy()
        v_j[:, nx + j * nw:nx + (j + 1) * nw] += Bw
        Qf += dt * e_j.T @ e_j + 0.5 * dt ** 2 * (e_j.T @ v_j + v_j.T @ e_j) + dt ** 3 / 3 * v_j.T @ v_j
        e_j = e_j + dt * v_j
    # frame end: x(t_{k+1}^-) = x_k with e replaced by e_N; next state after the jump
    Xend = np.zeros((nx, dim))
    Xend[:, :nx] = np.eye(nx)
    Xend[:n_e] = e_j
    Next = J @ Xend
    Ad, Bd = Next[:, :nx], Next[:, nx:]
    w_, V_ = np.linalg.eigh(0.5 * (Qf + Qf.T))
    L = (V_ * np.sqrt(np.clip(w_, 0, None))) @ V_.T  # z = L zeta, |z|^2 = energy of the frame
    # the discrete input of sub-interval j is sqrt(dt) w_j, so that its energy is the L2 one
    return Ad, Bd / math.sqrt(dt), L[:, :nx], L[:, nx:] / math.sqrt(dt)


def fast_sampling_gain_at(K_mat, frame_rate, delay, theta, N=16):
    """``sigma_max`` of the fast-sampling lifted loop at ``theta`` [rad per frame]."""
    return _gain(fast_sampling_system(K_mat, frame_rate, delay, N), float(theta))


def gamma_fast_sampling_lower(K_mat, frame_rate, delay=0, N=16, n_freq=400):
    """A lower bound of the sampled loop's gain: w piecewise constant on h/N sub-intervals.

    Over one frame the loop is a discrete LTI system with 6N inputs
    (:func:`vfcert.certify.sampled.lifting.fast_sampling_system`), whose gain on a grid of frequencies (refined around
    the peak) is returned.  It rises as N doubles.  The grid can step over a sharp
    resonance close to F_min; :func:`vfcert.certify.sampled.lifting.lifted_peak` also looks at the modes' angles.
    """
    system = fast_sampling_system(K_mat, frame_rate, delay, N)
    thetas = np.linspace(0.0, math.pi, n_freq)
    g = np.array([_gain(system, t) for t in thetas])
    k = int(np.argmax(g))
    fine = np.linspace(thetas[max(k - 1, 0)], thetas[min(k + 1, n_freq - 1)], 60)
    return float(max(g.max(), max(_gain(system, t) for t in fine)))
