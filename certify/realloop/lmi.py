"""The two S-procedure conditions of the real loop: decay under a sector bound on n, and a local L2 gain.

With exact calibration and no noise the measurement channel of the loop is the error of the
linearisation (32), ``n = e~_e - e_e``: a function of the state. The storage of Theorem 2 obeys
``V' = -e^T K e + e^T E0 w + e^T E_n n`` exactly. Where ``|n| <= rho |e_e|`` holds (one quadratic
constraint, so the S-procedure is lossless):

- **decay** (w = 0): ``V' < 0`` for ``e != 0`` when some ``tau > 0`` gives
  ``[[K - tau rho^2 Pi_e, -E_n/2], [-E_n^T/2, tau I]] > 0`` (``Pi_e = diag(0, I6)``). The
  largest such rho is ``rho*``;
- **local L2 gain**: ``[[K - I/2 - tau rho^2 Pi_e, -E0/2, -E_n/2], [., gamma^2/2 I, 0],
  [., 0, tau I]] >= 0`` gives ``int |e|^2 <= gamma^2 int |w|^2 + 2 V(0)`` while the state stays
  where the bound on n holds. It has a finite gamma only for ``rho`` below the largest rho of the
  decay condition with K replaced by ``K - I/2``.

Both are exact for every rotation estimate when ``K_e = diag(K_ep, k I3)``. For fixed tau each
is a closed form (an eigenvalue, a Schur complement); tau is searched on a log grid first
(gamma(tau) can be finite on a narrow interval only) and then refined; every returned number
is re-checked by the eigenvalues of the full matrix.

References
----------
.. [1] The paper, eqs. (32), (42), (47), (48); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math

import numpy as np

from vfcert.certify.checks import sym

__all__ = ["decay_matrix", "rho_max", "local_gain_matrix", "local_gamma", "rho_max_frame"]

_TAUS = np.logspace(-8, 8, 321)
_MARGIN = 1e-10  # an eigenvalue counts as positive above this multiple of the matrix's size


def _pi_e():
    out = np.zeros((12, 12))
    out[6:, 6:] = np.eye(6)
    return out


def _lmin(M):
    return float(np.linalg.eigvalsh(sym(M))[0])


def _golden(f, lo, hi):
    """Maximise a unimodal f on [lo, hi] (log tau): scipy's bounded Brent search."""
    from scipy.optimize import minimize_scalar
    res = minimize_scalar(lambda x: -f(x), bounds=(lo, hi), method="bounded", options={"xatol": 1e-9})
    return float(res.x), float(-res.fun)


def decay_matrix(K_mat, E_n, rho, tau, n_block=None):
    """``[[K - tau rho^2 Pi_e, -E_n/2], [-E_n^T/2, tau I - n_block]]`` (18 x 18).

    Parameters
    ----------
    K_mat : ndarray, shape (12, 12)
        The dissipation matrix K of (47) (or ``K - I/2`` for the local gain's finiteness).
    E_n : ndarray, shape (12, 6)
        Input matrix of n.
    rho : float
        The sector bound ``|n| <= rho |e_e|``.
    tau : float
        The S-procedure multiplier.
    n_block : ndarray, shape (6, 6), optional
        Subtracted from ``tau I`` (the camera's one-frame condition).
    """
    out = np.zeros((18, 18))
    out[:12, :12] = K_mat - tau * rho ** 2 * _pi_e()
    out[:12, 12:] = -0.5 * E_n
    out[12:, :12] = -0.5 * E_n.T
    out[12:, 12:] = tau * np.eye(6) - (0 if n_block is None else n_block)
    return out


def _decay_matrices(K_mat, E_n, rho, taus, n_block=None, symmetrise=True):
    """:func:`decay_matrix` at every tau of ``taus`` at once, shape ``(len(taus), 18, 18)``.

    Element for element the same arithmetic as ``decay_matrix(K_mat, E_n, rho, tau, n_block)``
    (``sym`` of it when ``symmetrise``) for each tau, so the eigenvalues are those of the
    one-by-one loop, bit for bit.
    """
    taus = np.asarray(taus, dtype=float)
    out = np.zeros((len(taus), 18, 18))
    out[:, :12, :12] = K_mat - (taus * rho ** 2)[:, None, None] * _pi_e()
    out[:, :12, 12:] = -0.5 * E_n
    out[:, 12:, :12] = -0.5 * E_n.T
    out[:, 12:, 12:] = taus[:, None, None] * np.eye(6) - (0 if n_block is None else n_block)
    return 0.5 * (out + np.swapaxes(out, 1, 2)) if symmetrise else out


def _best_tau(K_mat, E_n, rho, n_block=None):
    """``(tau, lambda_min)`` maximising the decay matrix's least eigenvalue (concave in tau)."""
    # the log grid in one batched eigenvalue call (the same values as one _lmin per tau)
    vals = [float(v) for v in np.linalg.eigvalsh(_decay_matrices(K_mat, E_n, rho, _TAUS, n_block))[:, 0]]
    k = int(np.argmax(vals))
    lo, hi = math.log(_TAUS[max(k - 1, 0)]), math.log(_TAUS[min(k + 1, len(_TAUS) - 1)])
    lt, v = _golden(lambda x: _lmin(decay_matrix(K_mat, E_n, rho, math.exp(x), n_block)), lo, hi)
    return (math.exp(lt), v) if v > vals[k] else (float(_TAUS[k]), float(vals[k]))


def _holds(K_mat, E_n, rho, n_block=None):
    tau, v = _best_tau(K_mat, E_n, rho, n_block)
    scale = max(1.0, float(np.abs(K_mat).max()), float(np.abs(E_n).max()))
    return (tau if v > _MARGIN * scale else None), v


def rho_max(K_mat, E_n, n_block=None, tol=1e-6):
    """The largest rho with a verified multiplier for the decay condition, by bisection.

    Parameters
    ----------
    K_mat : ndarray, shape (12, 12)
        K of (47), or ``K - I/2`` for the largest rho with a finite local gain.
    E_n : ndarray, shape (12, 6)
        Input matrix of n.
    n_block : ndarray, shape (6, 6), optional
        See :func:`decay_matrix`.
    tol : float
        Bisection tolerance on rho (relative).

    Returns
    -------
    rho : float
        The lower end of the bisection: the condition holds at it, with ``tau``. 0 when it
        holds for no rho > 0 (K itself not positive definite).
    tau : float or None
        A multiplier at which the eigenvalues of the decay matrix at rho are positive (of the
        matrices as given: the search runs on them normalised to a largest entry of 1, which
        leaves rho unchanged, so rho* does not depend on the gains' scale).

    References
    ----------
    .. [1] The paper, eqs. (42), (47); docs/theory.rst *The real loop*.
    """
    # The condition is homogeneous: dividing K, E_n and n_block by c divides the matrix by c at tau / c,
    # so rho* is that of the normalised gains (exactly) and tau scales back by c.  Without it the
    # multiplier grid and the eigenvalue margin, both absolute, lose gains far from 1 (1e-9: 0.109 for 0.689).
    c = max(float(np.abs(K_mat).max()), float(np.abs(E_n).max()),
            0.0 if n_block is None else float(np.abs(n_block).max()))
    if not (math.isfinite(c) and c > 0):
        return 0.0, None
    rho, tau = _rho_max(K_mat / c, E_n / c, None if n_block is None else n_block / c, tol)
    return rho, (None if tau is None else tau * c)


def _rho_max(K_mat, E_n, n_block, tol):
    """:func:`rho_max` of gains normalised to a largest entry of 1."""
    tau0, _ = _holds(K_mat, E_n, 1e-12, n_block)
    if tau0 is None:
        return 0.0, None
    lo, tau_lo, hi = 1e-12, tau0, 1.0
    while True:
        t, _ = _holds(K_mat, E_n, hi, n_block)
        if t is None:
            break
        lo, tau_lo, hi = hi, t, hi * 2
        if hi > 1e8:
            return lo, tau_lo
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        t, _ = _holds(K_mat, E_n, mid, n_block)
        if t is None:
            hi = mid
        else:
            lo, tau_lo = mid, t
    return lo, tau_lo


def local_gain_matrix(K_mat, E0, E_n, rho, tau, gamma):
    """The 24 x 24 local-gain matrix that must be PSD (module docstring)."""
    out = np.zeros((24, 24))
    out[:12, :12] = K_mat - 0.5 * np.eye(12) - tau * rho ** 2 * _pi_e()
    out[:12, 12:18], out[12:18, :12] = -0.5 * E0, -0.5 * E0.T
    out[:12, 18:], out[18:, :12] = -0.5 * E_n, -0.5 * E_n.T
    out[12:18, 12:18] = 0.5 * gamma ** 2 * np.eye(6)
    out[18:, 18:] = tau * np.eye(6)
    return out


def _gamma_at(K_mat, E0, E_n, rho, tau):
    """The least gamma of the local-gain matrix at this tau (Schur complement); inf when none."""
    A = decay_matrix(K_mat - 0.5 * np.eye(12), E_n, rho, tau)
    w = np.linalg.eigvalsh(A)
    if not w[0] > _MARGIN * max(1.0, float(np.abs(A).max())):
        return math.inf
    B = np.vstack([E0, np.zeros((6, 6))])
    S = B.T @ np.linalg.solve(A, B)
    return math.sqrt(max(0.5 * float(np.linalg.eigvalsh(sym(S))[-1]), 0.0))


def _gammas_at(K_mat, E0, E_n, rho, taus):
    """:func:`_gamma_at` at every tau of ``taus`` (a list), its eigenvalue screens in one batched call.

    The same numbers as ``[_gamma_at(K_mat, E0, E_n, rho, t) for t in taus]``, bit for bit: the
    matrices are built by the same arithmetic, and LAPACK solves and decomposes each matrix of a
    stack as it does one alone (``tests/test_roa.py`` holds the two to equality).
    """
    A = _decay_matrices(K_mat - 0.5 * np.eye(12), E_n, rho, taus, symmetrise=False)
    least = np.linalg.eigvalsh(A)[:, 0]
    scale = np.maximum(1.0, np.abs(A).max(axis=(1, 2)))
    ok = least > _MARGIN * scale
    out = [math.inf] * len(A)
    if ok.any():
        B = np.vstack([E0, np.zeros((6, 6))])
        S = B.T @ np.linalg.solve(A[ok], B)
        top = np.linalg.eigvalsh(0.5 * (S + np.swapaxes(S, 1, 2)))[:, -1]
        for k, v in zip(np.flatnonzero(ok), top):
            out[k] = math.sqrt(max(0.5 * float(v), 0.0))
    return out


def local_gamma(K_mat, E0, E_n, rho):
    """The least verified local L2 gain at the sector bound rho, and its multiplier.

    Parameters
    ----------
    K_mat : ndarray, shape (12, 12)
        K of (47).
    E0, E_n : ndarray, shape (12, 6)
        Input matrices of w and n.
    rho : float
        The proven bound of ``|n| / |e_e|`` on the region.

    Returns
    -------
    gamma : float or None
        None when no multiplier gives a finite gain; otherwise a gamma at which the eigenvalues
        of the local-gain matrix are non-negative (rounded up until they are).
    tau : float or None

    References
    ----------
    .. [1] The paper, eqs. (42), (47), (48); docs/theory.rst *The real loop*.
    """
    gs = _gammas_at(K_mat, E0, E_n, rho, _TAUS)
    k = int(np.argmin(gs))
    if not math.isfinite(gs[k]):
        return None, None
    lo, hi = math.log(_TAUS[max(k - 1, 0)]), math.log(_TAUS[min(k + 1, len(_TAUS) - 1)])
    lt, neg = _golden(lambda x: -_gamma_at(K_mat, E0, E_n, rho, math.exp(x)), lo, hi)
    tau, g = (math.exp(lt), -neg) if -neg < gs[k] else (float(_TAUS[k]), gs[k])
    for _ in range(60):  # the printed gamma passes the eigenvalue check of the full matrix
        if _lmin(local_gain_matrix(K_mat, E0, E_n, rho, tau, g)) >= 0:
            return g, tau
        g = g * (1 + 1e-9) + 1e-12
    return None, None


def rho_max_frame(K_mat, E_n, frame_rate):
    """The camera's one-frame decay condition, linearised in the frame's kinematics (not a proof).

    ``[[K - (h/2) K^2 - tau rho^2 Pi_e, -(I - h K) E_n / 2], [., tau I - (h/2) E_n^T E_n]] > 0``
    with ``h = 1/F``: the held input's first-order change of V over one frame.

    Parameters
    ----------
    K_mat : ndarray, shape (12, 12)
    E_n : ndarray, shape (12, 6)
    frame_rate : float
        Frames per second.

    Returns
    -------
    float
        The largest rho (0 when the frame map itself fails the condition).
    """
    h = 1.0 / float(frame_rate)
    Kh = sym(K_mat - 0.5 * h * K_mat @ K_mat)
    Eh = (np.eye(12) - h * K_mat) @ E_n
    return rho_max(Kh, Eh, n_block=0.5 * h * E_n.T @ E_n)[0]
