"""Theorem 2's gamma and the linear floor in closed form, taking what :func:`~vfcert.certify.certificate.certify_gains` takes.

The kinds' own functions (:mod:`vfcert.certify.kinds`) take validated matrices and are the fast
path inside vfcert; these two are the notebook's: a gain may be a number, six numbers or a 6x6
matrix, p_d a list, and bad input gets vfcert's one-line errors, never a numpy traceback.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from vfcert.certify.certificate import context_of
from vfcert.certify.kinds.linear import gamma_linear as _gamma_linear_of_K
from vfcert.certify.kinds.theorem2 import gamma_theorem2 as _gamma_theorem2

__all__ = ["gamma_theorem2", "gamma_linear"]


def gamma_theorem2(K_c: ArrayLike, K_e: ArrayLike, p_d: ArrayLike, R_d: ArrayLike | None = None) -> float:
    """The smallest gamma with ``P(gamma) >= 0`` (48), exact and unrounded, with no solver.

    Parameters
    ----------
    K_c, K_e : float, six numbers or array_like (6, 6)
        Symmetric positive definite gains; an anisotropic rotation block of K_e is certified
        with its isotropic floor, as :func:`vfcert.certify.certificate.certify_gains` does.
    p_d : array_like, shape (3,)
        Reference position [m], z > 0.
    R_d : array_like, shape (3, 3), optional

    Returns
    -------
    float

    Raises
    ------
    InvalidInputError, NotCertifiableError

    References
    ----------
    Theorem 2, eq. (48).

    Examples
    --------
    >>> round(gamma_theorem2(24, 2.4, [0, 0, 1]), 10)
    0.6020290852
    """
    ctx = context_of(K_c, K_e, p_d, R_d, solve_sdp=False)
    return float(_gamma_theorem2(ctx.K_c, ctx.K_e_certified, ctx.p_d))


def gamma_linear(K_c: ArrayLike, K_e: ArrayLike | None = None, p_d: ArrayLike | None = None,
                 R_d: ArrayLike | None = None) -> float:
    """The H-infinity norm of the linearised loop, ``sigma_max(K^-1 E0)``: the floor no certificate beats.

    Parameters
    ----------
    K_c : float, six numbers or array_like (6, 6); or the 12 x 12 matrix K of (47) alone
    K_e : float, six numbers or array_like (6, 6), optional
        With ``p_d``; omitted when the first argument is K itself.
    p_d : array_like, shape (3,), optional
    R_d : array_like, shape (3, 3), optional

    Returns
    -------
    float

    Examples
    --------
    >>> round(gamma_linear(24, 2.4, [0, 0, 1]), 7)
    0.5369488
    """
    if K_e is None and p_d is None:
        from vfcert.validate import as_real_array
        K_mat = np.asarray(as_real_array(K_c, "K"), dtype=float)
        if K_mat.shape != (12, 12):
            from vfcert.errors import InvalidInputError
            raise InvalidInputError(f"gamma_linear takes (K_c, K_e, p_d) or the 12 x 12 matrix K, got shape "
                                    f"{K_mat.shape}")
        return _gamma_linear_of_K(K_mat)
    if K_e is None or p_d is None:
        from vfcert.errors import InvalidInputError
        raise InvalidInputError("gamma_linear takes (K_c, K_e, p_d) or the 12 x 12 matrix K alone")
    return _gamma_linear_of_K(context_of(K_c, K_e, p_d, R_d, solve_sdp=False).K_lin)
