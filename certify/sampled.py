"""The loop a real camera runs: frame rate, latency, and the L2-gain of the sampled loop.

The camera takes the image at ``t_k = k h`` (``h = 1/F``) and the inputs of frame k,
computed from the image of frame ``k - d``, are held until the next frame (ZOH).
Linearised at ``e = 0`` the loop is ``e'(t) = -K e(t_{k-d}) + E0 w(t)`` on
``[t_k, t_{k+1})``, with the output e in continuous time.

* **Stability.** K is symmetric positive definite, so the loop splits into modes
  ``x_{k+1} = x_k - h lambda x_{k-d}``, stable exactly when
  ``0 < h lambda < c_d = 2 sin(pi / (2 (2d + 1)))``: the slowest stable frame rate is
  ``F_min(d) = lambda_max(K) / c_d`` (:func:`min_frame_rate`), checked against the
  spectral radius of the lifted loop (:func:`spectral_radius`).
* **L2-gain** (:func:`gamma_sampled`), continuous w to continuous e with the
  intersample behaviour: for a trial gamma, a storage ``V(x, tau) = x^T X(tau) x``
  of the hybrid state ``x = (e, u, r_1..r_d)`` over one frame solves the Riccati
  differential equation run back from ``X(h) = J^T Q J`` (J the frame's jump), in
  closed form through the exponential of a Hamiltonian.  If ``Q >= 0`` with
  ``F(Q) <= Q`` exists and X stays finite over the frame, V proves gain <= gamma:
  vfcert finds Q by Newton's method on the fixed point (each step a Stein
  equation), then checks ``Q - F(Q) >= 0`` and ``X(tau) >= 0`` by eigenvalues.
  Bisection on gamma gives ``[lower, upper]``: ``upper`` passed that check,
  ``lower`` failed it (or is the linear floor, a proven lower bound).
* **Oracle** (:func:`gamma_fast_sampling_lower`): restricting w to be piecewise
  constant on ``h/N`` sub-intervals gives a discrete lifted system whose gain (a
  frequency sweep of it) is a lower bound that rises as N doubles.

The result is exact for the *linearised* sampled loop and a floor for the
nonlinear one, not a certificate of it.

References
----------
.. [1] B. Bamieh and J. B. Pearson, "A general framework for linear periodic systems
   with applications to H-infinity sampled-data control", IEEE Trans. Automatic
   Control 37(4), 1992 (the lifting and the gamma-test).
.. [2] T. Chen and B. Francis, "Optimal Sampled-Data Control Systems", Springer, 1995.
"""

from dataclasses import dataclass
import math

import numpy as np

from vfcert.errors import InvalidInputError
from .model import E0

__all__ = ["Camera", "camera_verdict", "delay_constant", "min_frame_rate", "spectral_radius", "SampledGain",
           "gamma_sampled", "gamma_fast_sampling_lower", "hybrid_matrices"]

_ESCAPE_GRID = 32
_REL_GAP = 1e-4


def delay_constant(d):
    """``c_d = 2 sin(pi / (2 (2d + 1)))``: mode ``h lambda`` is stable iff ``0 < h lambda < c_d``."""
    return 2.0 * math.sin(math.pi / (2.0 * (2 * d + 1)))


@dataclass(frozen=True)
class Camera:
    """A camera as the loop sees it.

    Attributes
    ----------
    frame_rate : float
        F [Hz], > 0.
    delay : int
        Latency d in whole frames (>= 0): the inputs of frame k use the image of frame k - d.
    jitter : float | None
        Largest frame interval h_max [s] (>= 1/F) when frames are aperiodic.
    """

    frame_rate: float
    delay: int = 0
    jitter: float | None = None

    def __post_init__(self):
        F = self.frame_rate
        if isinstance(F, bool) or not isinstance(F, (int, float, np.floating, np.integer)) \
                or not math.isfinite(F) or F <= 0 or not 1e-3 <= F <= 1e6:
            raise InvalidInputError(f"frame rate must be a number of Hz from 0.001 to 1e6, got {F!r}")
        object.__setattr__(self, "frame_rate", float(F))
        d = self.delay
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0 or d > 10:
            raise InvalidInputError(f"delay must be a whole number of frames from 0 to 10, got {d!r}")
        object.__setattr__(self, "delay", int(d))
        if self.jitter is not None:
            from vfcert.validate import as_positive
            j = as_positive(self.jitter, "jitter (the largest frame interval) [s]")
            if j < 1.0 / F * (1 - 1e-12) or j > 1e3:
                raise InvalidInputError(f"jitter (the largest frame interval) must be >= 1/F = "
                                        f"{1.0 / F:.6g} s, got {self.jitter!r}")
            object.__setattr__(self, "jitter", j)

    @property
    def period(self):
        return 1.0 / self.frame_rate


def min_frame_rate(K_mat, delay=0):
    """``F_min(d) = lambda_max(K) / c_d`` [Hz]: below it the linearised sampled loop is unstable."""
    return float(np.linalg.eigvalsh(0.5 * (K_mat + K_mat.T))[-1]) / delay_constant(delay)


def hybrid_matrices(K_mat, delay):
    """Flow ``x' = A x + B w``, output ``z = C x`` and frame jump ``x+ = J x`` of the hybrid loop.

    The state is ``x = (e, u, r_1, ..., r_d)``: e, the input being applied, and d
    inputs waiting; only ``e' = u + E0 w`` flows.  At a frame: ``u+ = r_1``,
    ``r_i+ = r_{i+1}``, ``r_d+ = -K e`` (for d = 0, ``u+ = -K e``).
    """
    n = K_mat.shape[0]
    m = E0().shape[1]
    blocks = 2 + delay
    N = n * blocks
    A = np.zeros((N, N))
    A[:n, n:2 * n] = np.eye(n)
    B = np.zeros((N, m))
    B[:n] = E0()
    C = np.zeros((n, N))
    C[:, :n] = np.eye(n)
    J = np.zeros((N, N))
    J[:n, :n] = np.eye(n)
    for i in range(1, blocks - 1):  # u <- r_1, r_i <- r_{i+1}
        J[i * n:(i + 1) * n, (i + 1) * n:(i + 2) * n] = np.eye(n)
    J[(blocks - 1) * n:, :n] = -K_mat
    return A, B, C, J


def spectral_radius(K_mat, frame_rate, delay=0):
    """Spectral radius of the linearised loop over one frame (< 1: stable)."""
    A, _, _, J = hybrid_matrices(K_mat, delay)
    from scipy.linalg import expm
    Phi = expm(A / frame_rate) @ J
    return float(np.abs(np.linalg.eigvals(Phi)).max())


class _GammaTest:
    """The storage test at one gamma (see the module docstring)."""

    def __init__(self, K_mat, h, delay):
        self.A, self.B, self.C, self.J = hybrid_matrices(K_mat, delay)
        self.h, self.N = h, self.A.shape[0]

    def _phis(self, gamma):
        """Blocks of ``exp(-H tau)`` at ``tau = h i / G``, i = 1..G (one expm, then powers)."""
        from scipy.linalg import expm
        A, B, C = self.A, self.B, self.C
        H = np.block([[A, B @ B.T / gamma ** 2], [-C.T @ C, -A.T]])
        step = expm(-H * self.h / _ESCAPE_GRID)
        n, P, out = self.N, np.eye(2 * self.N), []
        for _ in range(_ESCAPE_GRID):
            P = P @ step
            out.append((P[:n, :n], P[:n, n:], P[n:, :n], P[n:, n:]))
        return out

    def _F(self, Phi, Q):
        P11, P12, P21, P22 = Phi
        S = self.J.T @ Q @ self.J
        M = np.linalg.inv(P11 + P12 @ S)
        X0 = (P21 + P22 @ S) @ M
        return 0.5 * (X0 + X0.T), M

    def passes(self, gamma):
        """True when a storage proving gain <= gamma was found and checked by eigenvalues."""
        from scipy.linalg import solve_discrete_lyapunov
        grid = self._phis(gamma)
        Phi = grid[-1]
        Q = np.zeros((self.N, self.N))
        try:
            for _ in range(60):
                FQ, M = self._F(Phi, Q)
                Acl = self.J @ M
                if not np.all(np.isfinite(FQ)) or np.abs(np.linalg.eigvals(Acl)).max() >= 1.0:
                    # below the gain the linearised fixed-point map has no stabilising solution
                    if _ > 0:
                        return False
                    Q = FQ  # the first step from Q = 0 may still be outside
                    continue
                step = solve_discrete_lyapunov(Acl.T, FQ - Q)  # Newton: dQ - Acl^T dQ Acl = F(Q) - Q
                Q = 0.5 * (Q + step + (Q + step).T)
                if np.abs(step).max() <= 1e-13 * max(1.0, np.abs(Q).max()):
                    break
            FQ, M = self._F(Phi, Q)
            Acl = self.J @ M
            if np.abs(np.linalg.eigvals(Acl)).max() >= 1.0:
                return False
            D = solve_discrete_lyapunov(Acl.T, np.eye(self.N))
            scale = max(1.0, np.abs(Q).max()) / max(1e-300, np.abs(D).max())
        except (np.linalg.LinAlgError, ValueError):
            return False
        for t in (1e-10, 1e-8, 1e-6, 1e-4):
            Qs = Q + t * scale * D
            if self._certifies(grid, Qs):
                return True
        return False

    def _certifies(self, grid, Q):
        """Q >= 0, F(Q) <= Q, and X(tau) finite and >= 0 over the frame (grid of the frame)."""
        try:
            if np.linalg.eigvalsh(Q)[0] < 0:
                return False
            FQ, _ = self._F(grid[-1], Q)
            if np.linalg.eigvalsh(0.5 * ((Q - FQ) + (Q - FQ).T))[0] < 0:
                return False
            S = self.J.T @ Q @ self.J
            for P11, P12, P21, P22 in grid:
                # X = Y Z^-1 must stay finite: Z singular inside the frame is a finite escape
                X = np.linalg.solve((P11 + P12 @ S).T, (P21 + P22 @ S).T).T
                X = 0.5 * (X + X.T)
                if not np.all(np.isfinite(X)) or np.abs(X).max() > 1e12 * max(1.0, np.abs(Q).max()):
                    return False
                if np.linalg.eigvalsh(X)[0] < -1e-9 * max(1.0, np.abs(X).max()):
                    return False
        except np.linalg.LinAlgError:
            return False
        return True


@dataclass(frozen=True)
class SampledGain:
    """The L2-gain of the linearised sampled loop as a bracket.

    ``upper`` passed the storage test of :func:`gamma_sampled` (a proof for the
    linearised loop); ``lower`` is the largest gamma that failed it, or the linear
    floor.  Exact for the linearised sampled loop, a floor for the nonlinear one.
    """

    frame_rate: float
    delay: int
    lower: float | None
    upper: float | None
    stable: bool
    min_frame_rate: float
    tests: int = 0

    def to_dict(self):
        return {"frame_rate": self.frame_rate, "delay": self.delay, "lower": self.lower,
                "upper": self.upper, "stable": self.stable, "min_frame_rate": self.min_frame_rate}


def gamma_sampled(K_mat, frame_rate, delay=0, rel_gap=_REL_GAP):
    """Bracket ``[lower, upper]`` of the L2-gain of the linearised sampled loop.

    Parameters
    ----------
    K_mat : ndarray (12, 12)
        The closed-loop K of (47), symmetric positive definite.
    frame_rate : float
        F [Hz].
    delay : int
        Latency d in frames.
    rel_gap : float
        Bisection stops when ``upper / lower - 1 <= rel_gap``.

    Returns
    -------
    SampledGain
        ``lower = upper = None`` and ``stable = False`` below ``F_min(d)``.
    """
    from .kinds.linear import gamma_linear
    cam = Camera(frame_rate, delay)
    F_min = min_frame_rate(K_mat, cam.delay)
    rho = spectral_radius(K_mat, cam.frame_rate, cam.delay)
    if rho >= 1.0:
        return SampledGain(cam.frame_rate, cam.delay, None, None, False, F_min)
    test = _GammaTest(K_mat, cam.period, cam.delay)
    lo = gamma_linear(K_mat)  # the DC gain is the same: a proven lower bound
    lo = max(lo, 2.0 * cam.period / math.pi)  # and the intersample operator's norm
    # away from F_min the gain is within a hair of the floor: try the tightest bracket first,
    # then widen it tenfold at a time
    floor, n = lo, 0
    for widen in (rel_gap, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5, 1e6):
        hi = floor * (1.0 + widen)
        n += 1
        if test.passes(hi):
            break
        lo = hi
    else:
        return SampledGain(cam.frame_rate, cam.delay, lo, None, True, F_min, n)
    while hi / lo - 1.0 > rel_gap:
        n += 1
        mid = math.sqrt(lo * hi)
        if test.passes(mid):
            hi = mid
        else:
            lo = mid
    return SampledGain(cam.frame_rate, cam.delay, lo, hi, True, F_min, n)


def gamma_fast_sampling_lower(K_mat, frame_rate, delay=0, N=16, n_freq=400):
    """A lower bound of the sampled loop's gain: w piecewise constant on h/N sub-intervals.

    The output energy over each sub-interval is exact
    (``int_0^delta |e + tau v|^2 = delta|e|^2 + delta^2 e^T v + delta^3/3 |v|^2``); over one
    frame the loop is a discrete LTI system with 6N inputs, whose gain on a grid of
    frequencies (refined around the peak) is returned.  It rises as N doubles.
    """
    cam = Camera(frame_rate, delay)
    A, B, C, J = hybrid_matrices(K_mat, cam.delay)
    h = cam.period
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
    Cd, Dd = L[:, :nx], L[:, nx:] / math.sqrt(dt)
    Bd = Bd / math.sqrt(dt)

    def gain(theta):
        G = Cd @ np.linalg.solve(np.exp(1j * theta) * np.eye(nx) - Ad, Bd) + Dd
        return np.linalg.svd(G, compute_uv=False)[0]
    thetas = np.linspace(0.0, math.pi, n_freq)
    g = np.array([gain(t) for t in thetas])
    k = int(np.argmax(g))
    a, b = thetas[max(k - 1, 0)], thetas[min(k + 1, n_freq - 1)]
    fine = np.linspace(a, b, 60)
    return float(max(g.max(), max(gain(t) for t in fine)))


def camera_verdict(K_mat, camera, bound=None):
    """Everything vfcert says about gains on a camera, as a JSON-ready dict.

    Keys: ``frame_rate``, ``delay``, ``jitter``, ``min_frame_rate`` (for this delay),
    ``min_frame_rate_d0``, ``min_frame_rate_d1``, ``min_frame_rate_ratio`` (``F_min / F``,
    < 1 when stable), ``stable_at_frame_rate``, ``gamma_sampled_lower``,
    ``gamma_sampled_upper`` (None when unstable), ``jitter_certified`` and
    ``verdict`` (one sentence).  ``bound``, the ``sampled`` kind's
    :class:`vfcert.certify.kinds.Bound` when it is already computed, saves the bisection.
    """
    if bound is None:
        g = gamma_sampled(K_mat, camera.frame_rate, camera.delay)
    else:
        d = bound.data
        g = SampledGain(d["frame_rate"], d["delay"], d["lower"], bound.gamma, d["stable"], d["min_frame_rate"])
    F_min = g.min_frame_rate
    out = {"frame_rate": camera.frame_rate, "delay": camera.delay, "jitter": camera.jitter,
           "min_frame_rate": F_min, "min_frame_rate_d0": min_frame_rate(K_mat, 0),
           "min_frame_rate_d1": min_frame_rate(K_mat, 1),
           "min_frame_rate_ratio": F_min / camera.frame_rate, "stable_at_frame_rate": g.stable,
           "gamma_sampled_lower": g.lower, "gamma_sampled_upper": g.upper,
           "gamma_sampled_label": "exact for the linearised sampled loop; a floor for the nonlinear one"}
    if not g.stable:
        out["verdict"] = (f"NOT stable on this camera: the linearised loop at {camera.frame_rate:g} Hz "
                          f"with {camera.delay} frame(s) of latency is unstable; these gains need "
                          f"F >= {F_min:.4g} Hz")
    else:
        out["verdict"] = (f"stable at {camera.frame_rate:g} Hz with {camera.delay} frame(s) of latency "
                          f"(F_min = {F_min:.4g} Hz); sampled-loop gain in [{g.lower:.6g}, {g.upper:.6g}]")
    if camera.jitter is not None:
        lam = float(np.linalg.eigvalsh(K_mat)[-1])
        if camera.delay == 0:
            # each step I - h_k K is symmetric with spectrum in (-1, 1): a 2-norm contraction
            ok = camera.jitter * lam < 2.0
            out["jitter_certified"] = bool(ok)
            out["jitter_note"] = (f"h_max lambda_max(K) = {camera.jitter * lam:.4g} "
                                  + ("< 2: stable for any frame intervals up to h_max (contraction)"
                                     if ok else ">= 2: not certified under this jitter"))
        else:
            out["jitter_certified"] = False
            out["jitter_note"] = "with latency d >= 1 only periodic frames are certified"
    return out
