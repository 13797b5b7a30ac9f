"""The matrix inequalities as pure functions from data to cvxpy ``(variables, constraints)``.

Nothing here solves: each builder returns expressions and constraints that the
design and certificate modules put into problems.  Fixed data that changes
between solves (``B(p_d)``) may be a :class:`cvxpy.Parameter`; every builder keeps the
problem DPP (parameter x variable products only).

References
----------
.. [1] The paper, Theorem 2 and eqs. (46)-(48); the weighted storage is in
   ``docs/theory.rst``.
"""

import numpy as np

from vfcert.errors import InvalidInputError
from vfcert.certify.model import E0

__all__ = ["STRUCTURES", "gain_variables", "gain_expressions", "bound_constraints", "limit_constraints",
           "closed_loop_K", "theorem2_lmi", "tight_lmi_constraints"]

STRUCTURES = ("scalar", "diagonal", "block", "full")


def gain_variables(structure):
    """cvxpy expressions of K_c and K_e for a gain structure, with their free variables.

    Returns
    -------
    (variables, K_c, K_e)
        ``variables = {"c": [...], "e": [...]}`` lists the free parameters of each
        gain (each appears once, so bounds on them are not repeated: repeated
        constraints make the SDP degenerate).  K_e always has an isotropic rotation
        block, which makes the certificate exact for every rotation estimate.
    """
    import cvxpy as cp
    I3, Z3 = np.eye(3), np.zeros((3, 3))
    if structure not in STRUCTURES:
        raise InvalidInputError(f"unknown structure {structure!r}; choose one of {', '.join(STRUCTURES)}")
    if structure == "scalar":
        kc, ke = cp.Variable(name="k_c"), cp.Variable(name="k_e")
        return {"c": [kc], "e": [ke]}, kc * np.eye(6), ke * np.eye(6)
    ker = cp.Variable(name="k_er")
    if structure == "diagonal":
        kc, kep = cp.Variable(6, name="k_c"), cp.Variable(3, name="k_ep")
        return ({"c": [kc], "e": [kep, ker]}, cp.diag(kc),
                cp.diag(cp.hstack([kep, ker * np.ones(3)])))
    kep = cp.Variable((3, 3), symmetric=True, name="K_ep")
    Ke = cp.bmat([[kep, Z3], [Z3, ker * I3]])
    if structure == "full":
        Kc = cp.Variable((6, 6), symmetric=True, name="K_c")
        return {"c": [Kc], "e": [kep, ker]}, Kc, Ke
    kcp = cp.Variable((3, 3), symmetric=True, name="K_cp")
    kcr = cp.Variable((3, 3), symmetric=True, name="K_cr")
    return {"c": [kcp, kcr], "e": [kep, ker]}, cp.bmat([[kcp, Z3], [Z3, kcr]]), Ke


def bound_constraints(free, lo, hi):
    """``lo I <= G <= hi I`` on each free part of a gain: entrywise or as an LMI."""
    cons = []
    for x in free:
        n = x.shape[0] if x.ndim == 2 else None
        if lo is not None:
            cons.append(x - lo * np.eye(n) >> 0 if n else x >= lo)
        if hi is not None:
            cons.append(hi * np.eye(n) - x >> 0 if n else x <= hi)
    return cons


def limit_constraints(gains, K_expr, effort, limits):
    """Constraints of the engineering limits on the gains (shared by every design SDP).

    Parameters
    ----------
    gains : dict
        Free variables from :func:`gain_variables`.
    K_expr : cvxpy expression (12, 12)
        The closed-loop matrix K (47).
    effort : cvxpy expression
        ``w_c tr K_c + w_e tr K_e``.
    limits : vfcert.certify.limits.Limits
    """
    cons = bound_constraints(gains["c"], limits.kc_min, limits.kc_max)
    cons += bound_constraints(gains["e"], limits.ke_min, limits.ke_max)
    if limits.rate_max is not None:
        cons.append(limits.rate_max * np.eye(12) - 0.5 * (K_expr + K_expr.T) >> 0)
    if limits.budget is not None:
        cons.append(effort <= limits.budget)
    return cons


def gain_expressions(B_d, structure, limits):
    """The gains, K (47) at a fixed ``B(p_d)`` and the effort, as cvxpy expressions (no DPP parameter).

    Returns ``(variables, K_c, K_e, K, effort)``; ``variables`` as :func:`gain_variables` gives them.
    """
    import cvxpy as cp
    gains, Kc, Ke = gain_variables(structure)
    A = B_d.T @ Kc @ B_d
    Kmat = closed_loop_K(0.5 * (A + A.T), Ke)
    wc, we = limits.budget_weights
    return gains, Kc, Ke, Kmat, wc * cp.trace(Kc) + we * cp.trace(Ke)


def closed_loop_K(A, K_e):
    """``K`` (47) at R_bar = I from ``A = B^T K_c B`` (exact for an isotropic rotation block)."""
    import cvxpy as cp
    return cp.bmat([[A + K_e, -K_e], [-K_e, K_e]])


def theorem2_lmi(B_param, structure, limits):
    """Theorem 2 as constraints: a pure function from data to ``(variables, constraints)``.

    Parameters
    ----------
    B_param : cvxpy Parameter or ndarray, shape (6, 6)
        ``B(p_d)``; a Parameter makes the problem DPP in the reference position.
    structure : {"scalar", "diagonal", "block", "full"}
    limits : Limits

    Returns
    -------
    (variables, constraints)
        ``variables`` maps ``"K_c"``, ``"K_e"``, ``"K"`` (expressions), ``"s"``
        (the variable ``1 + 1/gamma^2``), ``"effort"`` and ``"gains"`` (the raw
        cvxpy variables).

    References
    ----------
    Eq. (47), (48).
    """
    import cvxpy as cp
    gains, Kc, Ke = gain_variables(structure)
    s = cp.Variable(name="s")
    Y = cp.Variable((6, 6), name="Y")  # Y = K_c B keeps B^T K_c B DPP
    A = B_param.T @ Y
    A = 0.5 * (A + A.T)
    Kmat = closed_loop_K(A, Ke)
    P = cp.bmat([[A + Ke - 0.5 * np.eye(6), -Ke], [-Ke, Ke - 0.5 * s * np.eye(6)]])
    wc, we = limits.budget_weights
    effort = wc * cp.trace(Kc) + we * cp.trace(Ke)
    # s >= 1: below it no finite gamma exists, and with it infeasible limits are
    # detected as such instead of driving s to -inf
    cons = [Y == Kc @ B_param, 0.5 * (P + P.T) >> 0, s >= 1]
    cons += limit_constraints(gains, Kmat, effort, limits)
    return {"K_c": Kc, "K_e": Ke, "K": Kmat, "s": s, "effort": effort, "gains": gains}, cons


def tight_lmi_constraints(K_expr, alpha, g2, tie_rotation=False):
    """The weighted-storage LMI as cvxpy constraints.

    Parameters
    ----------
    K_expr : cvxpy expression or ndarray, shape (12, 12)
    alpha : cvxpy expression, shape (4,)
    g2 : cvxpy expression, gamma squared
    tie_rotation : bool
        Add ``alpha_2 == alpha_4``, which keeps the LMI monotone in the rotation
        block of K_e so that the isotropic floor stays sound.
    """
    import cvxpy as cp
    W = cp.diag(cp.hstack([alpha[i] * np.ones(3) for i in range(4)]))
    WK = W @ K_expr
    WE = W @ E0()
    L = cp.bmat([[0.5 * (WK + WK.T) - 0.5 * np.eye(12), -0.5 * WE],
                 [-0.5 * WE.T, 0.5 * g2 * np.eye(6)]])
    cons = [0.5 * (L + L.T) >> 0, alpha >= 0]
    if tie_rotation:
        cons.append(alpha[1] == alpha[3])
    return cons
