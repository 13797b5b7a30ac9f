"""Tighter sups of quadratic forms on products of unit spheres: an SDP finds a certificate, eigenvalues check it.

A form ``y^T L y`` with ``y = x ⊗ x`` (or ``eta ⊗ x``) of unit vectors is at most ``lambda_max(L)``, the
Gram lift. Any symmetric N whose form vanishes on such y (the sum of its entries over each
monomial is zero) leaves the form unchanged, so ``sup <= lambda_max(L + N)`` for every such N
(the first level of the sum-of-squares hierarchy). Clarabel picks N; the bound returned is
``lambda_max(L + N)`` by ``eigvalsh`` plus ``sum |monomial coefficients of N|`` (what N's
form can still be on unit vectors after rounding), never the solver's objective. A solve that
is not ``OPTIMAL`` leaves the Gram lift.

References
----------
.. [1] P. A. Parrilo, "Semidefinite programming relaxations for semialgebraic problems",
   Math. Program. 96 (2003), 293-320.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = ["sup_on_spheres", "sup_of_square_form", "product_keys"]


def _symmetric_basis(n):
    """``P`` (n^2, n(n+1)/2) with orthonormal columns spanning the symmetric part of R^n ⊗ R^n, its index pairs and scales.

    ``x ⊗ x = P z`` with ``z_(ab) = c_ab x_a x_b``, ``c_aa = 1``, ``c_ab = sqrt(2)`` (a < b).
    """
    pairs = list(itertools.combinations_with_replacement(range(n), 2))
    P = np.zeros((n * n, len(pairs)))
    scale = np.empty(len(pairs))
    for k, (a, b) in enumerate(pairs):
        if a == b:
            P[a * n + a, k], scale[k] = 1.0, 1.0
        else:
            P[a * n + b, k] = P[b * n + a, k] = 1 / math.sqrt(2)
            scale[k] = math.sqrt(2)
    return P, pairs, scale


def sup_of_square_form(L, n):
    """A certified upper bound of ``sup (x ⊗ x)^T L (x ⊗ x)`` over unit x in R^n (L of size n^2).

    Works on the symmetric subspace (``x ⊗ x = P z``), where the SDP is smaller.
    """
    P, pairs, scale = _symmetric_basis(n)
    keys = [[tuple(sorted(p + q)) for q in pairs] for p in pairs]
    return sup_on_spheres(P.T @ L @ P, keys, np.outer(scale, scale))


def product_keys(m, n):
    """Monomial of each entry of the lift ``y = eta ⊗ x`` (eta in R^m, x in R^n): sorted eta pair, sorted x pair."""
    idx = list(itertools.product(range(m), range(n)))
    return [[(tuple(sorted((k, l))), tuple(sorted((a, b)))) for (l, b) in idx] for (k, a) in idx]


def sup_on_spheres(L, keys, weights=None):
    """A certified upper bound of ``sup y^T L y`` over the lifts y of unit vectors (module docstring).

    Parameters
    ----------
    L : ndarray, shape (d, d)
        Symmetric positive semidefinite.
    keys : list of lists
        ``keys[i][j]``: the monomial of entry (i, j) (:func:`product_keys`).
    weights : ndarray, shape (d, d), optional
        ``y_i y_j = weights[i, j]`` times the monomial ``keys[i][j]`` of unit vectors (default 1).

    Returns
    -------
    float
        At most ``lambda_max(L)``.
    """
    import cvxpy as cp
    import scipy.sparse as sp
    from vfcert.certify.solver import LARGE_LMI_SETTINGS
    gram = float(np.linalg.eigvalsh(L)[-1])
    d = len(L)
    weights = np.ones((d, d)) if weights is None else weights
    index, rows, cols, vals = {}, [], [], []
    for i in range(d):
        for j in range(d):  # the form counts (i, j) and (j, i): N's coefficient of each monomial
            rows.append(index.setdefault(keys[i][j], len(index)))
            cols.append(i + d * j)  # cvxpy's vec is column-major
            vals.append(weights[i, j])
    A = sp.csr_matrix((vals, (rows, cols)), shape=(len(index), d * d))
    N = cp.Variable((d, d), symmetric=True)
    t = cp.Variable()
    prob = cp.Problem(cp.Minimize(t), [A @ cp.vec(N, order="F") == 0, t * np.eye(d) - (L + N) >> 0])
    try:
        prob.solve(solver=cp.CLARABEL, **LARGE_LMI_SETTINGS)
    except cp.error.SolverError:
        return gram
    if prob.status != cp.OPTIMAL or N.value is None:
        return gram
    Nv = 0.5 * (N.value + N.value.T)
    slack = float(np.sum(np.abs(A @ Nv.ravel(order="F"))))  # N's form on unit vectors is at most this
    bound = float(np.linalg.eigvalsh(L + Nv)[-1]) * (1 + 1e-12) + slack
    return min(gram, bound) if math.isfinite(bound) else gram
