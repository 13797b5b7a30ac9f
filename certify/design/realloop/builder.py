"""The real loop's design problem as a pure builder: data to cvxpy ``(variables, constraints)``.

On ``S_c = {V <= c}`` with a proven bound ``|n| <= rho |e_e|`` (``rho = rho(c)``,
:func:`vfcert.certify.realloop.proof.n_ratio_bound`, which does not depend on the gains), the
local-gain condition of :mod:`vfcert.certify.realloop.lmi`

    ``[[K - I/2 - tau rho^2 Pi_e, -E0/2, -E_n/2], [-E0^T/2, gamma^2/2 I, 0], [-E_n^T/2, 0, tau I]] >= 0``

is linear in ``(K_c, K_e, tau, gamma^2)`` jointly: ``K = M^T diag(K_c, K_e) M`` (47) is linear in
the gains and ``E_n = [R1; -I] K_e`` in K_e. Its principal block without the w rows is the decay
condition with K replaced by ``K - I/2``, so with ``tau > 0`` it also gives the decay condition
``[[K - tau rho^2 Pi_e, -E_n/2], [-E_n^T/2, tau I]] > 0`` at the same rho. Minimising ``gamma^2``
at one level is one SDP; ``rho^2`` and ``B(p_d)`` are :class:`cvxpy.Parameter` objects, so the
problem is compiled once per (structure, limits) and stays DPP (``B^T K_c B`` is written ``B^T Y``
with ``Y = K_c B``, as in :mod:`vfcert.certify.design.theorem2`).

Nothing here solves; :mod:`vfcert.certify.design.realloop.design` solves and re-verifies.

References
----------
.. [1] The paper, eqs. (32), (42), (46)-(48); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import numpy as np

from vfcert.certify.lmi import closed_loop_K, gain_variables, limit_constraints
from vfcert.certify.model import E0

__all__ = ["realloop_lmi", "TAU_MAX"]

TAU_MAX = 1e6
"""An upper bound on the S-procedure multiplier: keeps the SDP bounded when rho is 0 (tau free)."""


def realloop_lmi(B_param, rho2_param, structure, limits):
    """The local-gain condition of the real loop as constraints in the gains, tau and gamma^2.

    Parameters
    ----------
    B_param : cvxpy Parameter or ndarray, shape (6, 6)
        ``B(p_d)`` of (13).
    rho2_param : cvxpy Parameter or float
        ``rho^2``, the square of the proven bound of ``|n| / |e_e|`` on the level.
    structure : {"scalar", "diagonal", "block", "full"}
        As :func:`vfcert.certify.lmi.gain_variables` (K_e's rotation block is ``k I3``: the
        condition is exact for every rotation estimate).
    limits : vfcert.certify.limits.Limits

    Returns
    -------
    (variables, constraints)
        ``variables`` maps ``"K_c"``, ``"K_e"``, ``"K"`` (expressions), ``"tau"``, ``"gamma2"``
        (variables), ``"effort"`` and ``"gains"`` (the raw variables).

    References
    ----------
    Eqs. (47), (48); docs/theory.rst *The real loop*.
    """
    import cvxpy as cp
    gains, Kc, Ke = gain_variables(structure)
    tau = cp.Variable(name="tau")
    gamma2 = cp.Variable(name="gamma2")
    Y = cp.Variable((6, 6), name="Y")  # Y = K_c B keeps B^T K_c B DPP
    A = B_param.T @ Y
    A = 0.5 * (A + A.T)
    Kmat = closed_loop_K(A, Ke)
    En = cp.vstack([Ke, -Ke])  # E_n = [R1; -I] K_e at R_bar = I (exact for every R_bar here)
    Pi = np.zeros((12, 12))
    Pi[6:, 6:] = np.eye(6)
    Z = np.zeros((6, 6))
    top = Kmat - 0.5 * np.eye(12) - (rho2_param * tau) * Pi
    L = cp.bmat([[top, -0.5 * E0(), -0.5 * En],
                 [-0.5 * E0().T, 0.5 * gamma2 * np.eye(6), Z],
                 [-0.5 * En.T, Z, tau * np.eye(6)]])
    wc, we = limits.budget_weights
    effort = wc * cp.trace(Kc) + we * cp.trace(Ke)
    cons = [Y == Kc @ B_param, 0.5 * (L + L.T) >> 0, tau >= 0, tau <= TAU_MAX]
    cons += limit_constraints(gains, Kmat, effort, limits)
    return {"K_c": Kc, "K_e": Ke, "K": Kmat, "tau": tau, "gamma2": gamma2, "effort": effort,
            "gains": gains}, cons
