"""Numerical checks every certificate kind shares: eigenvalue tests and verified rounding.

A printed gamma is the decimal (10 significant digits, rounded up) at which the
kind's matrix inequality passes its eigenvalue check; ``round_up_verified`` finds it.
"""

from decimal import ROUND_CEILING, ROUND_FLOOR, Decimal
import math

import numpy as np

from vfcert.errors import NotCertifiableError, SolverError

__all__ = ["sym", "lambda_min", "ceil_significant", "floor_significant", "round_up_verified", "classify_invariance",
           "INVARIANCE_TOL"]

INVARIANCE_TOL = 1e-9


def sym(A):
    """The symmetric part ``(A + A^T)/2``."""
    return 0.5 * (A + A.T)


def lambda_min(A):
    """Smallest eigenvalue of the symmetric part of A."""
    return float(np.linalg.eigvalsh(sym(A))[0])


def ceil_significant(x, digits=10):
    """Round ``x > 0`` up to ``digits`` significant digits (the float nearest that decimal)."""
    if not math.isfinite(x) or x <= 0:
        return x
    q = Decimal(10) ** (math.floor(math.log10(x)) - digits + 1)
    # float() of a decimal >= x is >= x, since x is itself a float
    return float((Decimal(x) / q).to_integral_value(ROUND_CEILING) * q)


def floor_significant(x, digits=3):
    """Round ``x > 0`` down to ``digits`` significant digits (a proven extent, printed, stays proven)."""
    if not math.isfinite(x) or x <= 0:
        return x
    q = Decimal(10) ** (math.floor(math.log10(x)) - digits + 1)
    # float() of a decimal <= x is <= x, since x is itself a float
    return float((Decimal(x) / q).to_integral_value(ROUND_FLOOR) * q)


def round_up_verified(gamma, lmi_at):
    """Smallest of a few upward roundings of ``gamma`` at which ``lmi_at(g)`` is PSD.

    Parameters
    ----------
    gamma : float
        Candidate value from a closed form or a solver.
    lmi_at : callable
        ``lmi_at(g)`` returns the symmetric matrix that must be PSD at ``g``.

    Returns
    -------
    (gamma_verified, margin) : (float, float)
        ``margin`` is the smallest eigenvalue of ``lmi_at(gamma_verified)``, >= 0.
    """
    margin = float("nan")
    for rel in (0.0, 1e-12, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6):
        g = ceil_significant(gamma * (1.0 + rel))
        margin = lambda_min(lmi_at(g))
        if margin >= 0.0:
            return g, margin
    raise SolverError(
        f"gamma = {gamma:.12g} does not verify: the LMI stays indefinite up to "
        f"1e-6 above it (smallest eigenvalue {margin:.3g})")


def classify_invariance(K_e, tol=INVARIANCE_TOL):
    """How the certificate is made independent of the rotation estimate R_bar.

    Returns
    -------
    (kind, K_e_certified) : (str, ndarray)
        ``"exact"`` when ``K_e = diag(K_ep, k I3)`` (the spectrum of P is the same
        for every R_bar); ``"isotropic-floor"`` for a block-diagonal K_e with an
        anisotropic rotation block, certified with that block replaced by
        ``lambda_min I3`` (sound for every R_bar: docs/theory.rst *Invariance in the estimate*).

    Raises
    ------
    NotCertifiableError
        For a K_e that couples translation and rotation.
    """
    scale = max(1.0, np.abs(K_e).max())
    if np.abs(K_e[:3, 3:]).max() > tol * scale:
        raise NotCertifiableError(
            "K_e couples translation and rotation: no R_bar-independent certificate "
            "is offered; use K_e = diag(K_ep, K_er) (block diagonal)")
    Ker = K_e[3:, 3:]
    k = float(np.trace(Ker)) / 3.0
    out = K_e.copy()
    out[:3, 3:] = out[3:, :3] = 0.0
    if np.abs(Ker - k * np.eye(3)).max() <= tol * scale:
        out[3:, 3:] = k * np.eye(3)
        return "exact", out
    out[3:, 3:] = np.linalg.eigvalsh(Ker)[0] * np.eye(3)
    return "isotropic-floor", out
