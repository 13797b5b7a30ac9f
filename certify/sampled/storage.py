"""Upper ends of the sampled loop's L2-gain: a storage function of the hybrid loop, found and checked.

For a trial gamma let ``H = [[A, B B^T / gamma^2], [-C^T C, -A^T]]`` and
``Phi(tau) = exp(-H tau)`` in blocks.  Run back from ``X(h) = J^T Q J``, the
Riccati differential equation ``-X' = A^T X + X A + C^T C + X B B^T X / gamma^2``
has ``X(h - tau) = (Phi21 + Phi22 S)(Phi11 + Phi12 S)^-1`` (``S = J^T Q J``).  If
``Q >= 0``, ``F(Q) := X(0) <= Q`` and X stays finite and ``>= 0`` over the frame, then
``V(x, tau) = x^T X(tau) x`` is a storage function of the hybrid loop
(``V' = -|z|^2 + gamma^2 |w|^2 - gamma^2 |w - B^T X x / gamma^2|^2`` along the flow,
V unchanged across a jump): the L2-gain is <= gamma.

:class:`StorageTest` looks for Q by Newton's method on the fixed point ``F(Q) = Q``
(each step a Stein equation, :func:`scipy.linalg.solve_discrete_lyapunov`) and checks the conditions above by eigenvalues on 32
points of the frame.  Newton needs a start inside its basin: from ``Q = 0`` it fails
at some gammas above the gain, so a failure proves nothing.  :func:`prove_gain_below`
therefore continues from a larger gamma that passed, warm-starting Newton, down to the
gamma asked for: it never assumes that the test is monotone in gamma.

References
----------
.. [1] T. Chen and B. Francis, "Optimal Sampled-Data Control Systems", Springer, 1995,
   ch. 13 (the gamma-test of the lifted loop by a Hamiltonian's exponential).
"""

import warnings

import numpy as np
from scipy.linalg import expm, solve_discrete_lyapunov

from vfcert.certify.sampled.hybrid import hybrid_matrices

__all__ = ["StorageTest", "prove_gain_below"]

_ESCAPE_GRID = 32  # points of the frame where X(tau) is checked (a power of two)
_NEWTON_STEPS = 60
_GAPS = (0.0, 1e-5, 2.5e-5)  # Newton's gamma, relative to the gamma tested, below it
_PUSHES = (1e-10, 1e-8, 1e-6, 1e-4)  # steps into F(Q) < Q along the Stein solution D


class StorageTest:
    """The storage test of the hybrid loop at one frame rate (see the module docstring).

    Parameters
    ----------
    K_mat : ndarray (12, 12)
        The closed-loop K (47).
    period : float
        The frame period h [s].
    delay : int
        Latency d in frames.
    """

    def __init__(self, K_mat, period, delay):
        self.A, self.B, self.C, self.J = hybrid_matrices(K_mat, delay)
        self.h, self.N = float(period), self.A.shape[0]

    def _step(self, gamma):
        A, B, C = self.A, self.B, self.C
        H = np.block([[A, B @ B.T / gamma ** 2], [-C.T @ C, -A.T]])
        return expm(-H * self.h / _ESCAPE_GRID)

    def _blocks(self, P):
        n = self.N
        return P[:n, :n], P[:n, n:], P[n:, :n], P[n:, n:]

    def _frame(self, step):
        P = step
        for _ in range(int(np.log2(_ESCAPE_GRID))):
            P = P @ P
        return self._blocks(P)

    def _F(self, Phi, Q):
        P11, P12, P21, P22 = Phi
        S = self.J.T @ Q @ self.J
        M = np.linalg.inv(P11 + P12 @ S)
        X0 = (P21 + P22 @ S) @ M
        return 0.5 * (X0 + X0.T), M

    def _newton(self, Phi, Q):
        """Newton's method on ``F(Q) = Q`` from Q; the stabilising fixed point or None."""
        with warnings.catch_warnings():
            # close to F_min scipy perturbs a Stein equation it finds ill-posed and says so; whatever
            # Newton returns is checked by eigenvalues afterwards, so the warning is not the user's
            warnings.simplefilter("ignore", RuntimeWarning)
            return self._newton_steps(Phi, Q)

    def _newton_steps(self, Phi, Q):
        prev = np.inf
        for i in range(_NEWTON_STEPS):
            FQ, M = self._F(Phi, Q)
            Acl = self.J @ M
            if not np.all(np.isfinite(FQ)) or np.abs(np.linalg.eigvals(Acl)).max() >= 1.0:
                if i > 0:
                    return None
                Q = FQ  # the first step from a cold start may still be outside
                continue
            step = solve_discrete_lyapunov(Acl.T, FQ - Q)  # dQ - Acl^T dQ Acl = F(Q) - Q
            Q = 0.5 * (Q + step + (Q + step).T)
            if not np.all(np.isfinite(Q)):
                return None
            size, scale = np.abs(step).max(), max(1.0, np.abs(Q).max())
            # converged, or stalled at rounding level (the check below decides either way)
            if size <= 1e-13 * scale or (size <= 1e-9 * scale and size > 0.25 * prev):
                break
            prev = size
        return Q

    def passes(self, gamma, start=None):
        """A storage proving gain <= gamma, checked by eigenvalues: the Q at the jump, or None.

        ``start`` is Newton's starting point (a Q that passed at a nearby gamma);
        ``None`` starts from 0.  Q is Newton's fixed point at gamma, or at a gamma a
        hair below (``_GAPS``), pushed strictly inside ``F(Q) <= Q``: a fixed point
        at gamma meets ``F(Q) <= Q`` with no margin at all, which rounding can break,
        and one at a smaller gamma has a margin in the directions w excites.  None
        proves nothing about the gain.
        """
        try:
            step, grid = self._step(gamma), None
            for gap in _GAPS:
                Phi = self._frame(step if gap == 0 else self._step(gamma * (1.0 - gap)))
                Q = self._newton(Phi, np.zeros((self.N, self.N)) if start is None else start)
                if Q is None:
                    continue
                _, M = self._F(Phi, Q)
                Acl = self.J @ M
                if np.abs(np.linalg.eigvals(Acl)).max() >= 1.0:
                    continue
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    D = solve_discrete_lyapunov(Acl.T, np.eye(self.N))
                scale = max(1.0, np.abs(Q).max()) / max(1e-300, np.abs(D).max())
                grid = self._grid(step) if grid is None else grid
                for t in _PUSHES:
                    Qs = Q + t * scale * D  # F(Qs) < Qs by about t scale, to first order
                    if self._certifies(grid, Qs):
                        return Qs
        except (np.linalg.LinAlgError, ValueError, FloatingPointError, OverflowError):
            return None
        return None

    def _grid(self, step):
        P, out = np.eye(2 * self.N), []
        for _ in range(_ESCAPE_GRID):
            P = P @ step
            out.append(self._blocks(P))
        return out

    def _certifies(self, grid, Q):
        """Q >= 0, F(Q) <= Q, and X(tau) finite and >= 0 over the frame (grid of the frame)."""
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
        return True


def prove_gain_below(test, gamma, ceiling=1e6, budget=24):
    """The smallest gamma near ``gamma`` with a checked storage, by continuation when needed.

    Tries ``gamma`` from a cold start; if that fails, finds the first of
    ``gamma (1 + 10^k)`` (k = -3, -2, ...; up to ``ceiling`` times gamma) that passes
    cold, and walks down towards ``gamma`` warm-starting Newton from the last storage
    that passed, halving the step after a failure.  Every gamma returned passed the
    eigenvalue checks of :meth:`StorageTest.passes` itself.

    Returns
    -------
    (gamma_proved, tests) : (float | None, int)
        ``gamma`` itself when the walk reached it, a larger gamma that passed when it
        stopped short (within ``budget`` tests), None when nothing up to ``ceiling``
        times gamma passed; and the number of tests run.
    """
    n = 1
    if test.passes(gamma) is not None:
        return float(gamma), n
    hi = Q_hi = None
    k = -3
    while 1 + 10.0 ** k <= ceiling * (1 + 1e-12) and n < budget:
        n += 1
        g = gamma * (1 + 10.0 ** k)
        Q_hi = test.passes(g)
        if Q_hi is not None:
            hi = g
            break
        k += 1
    if hi is None:
        return None, n
    frac = 0.25
    while n + 2 <= budget:
        n += 1
        if test.passes(gamma, start=Q_hi) is not None:
            return float(gamma), n
        g = gamma + (hi - gamma) * frac
        n += 1
        Q = test.passes(g, start=Q_hi)
        if Q is not None:
            hi, Q_hi, frac = g, Q, 0.25
        else:
            frac = 0.5 * (1 + frac)  # a smaller step down from hi
            if frac > 1 - 1e-6:
                break
    return float(hi), n
