"""From a solver's gains to a verified design: tidy, check the limits, re-certify.

The solver's own gamma is never reported: every :class:`vfcert.certify.design.result.Design`
holds a :class:`vfcert.certify.certificate.Certificate` re-derived from the gains alone.
"""

from __future__ import annotations

import numpy as np

from vfcert.errors import NotCertifiableError, SolverError
from vfcert.certify.certificate import certify_gains, classify_invariance, gamma_theorem2, round_up_verified
from vfcert.certify.limits import check_limits, effort  # effort is re-exported: it lives with the limits' weights
from vfcert.certify.design.result import Design
from vfcert.certify.model import K, P

__all__ = ["tidy_gains", "verify_theorem2", "verified_design", "effort"]


def _clip_eigs(G, lo, hi):
    w, V = np.linalg.eigh(G)
    out = (V * np.clip(w, lo, hi)) @ V.T
    return 0.5 * (out + out.T)


def tidy_gains(Kc, Ke, structure, limits):
    """Symmetrise, restore the exact structure and clip to the eigenvalue bounds.

    The solver's answer meets its constraints to ~1e-8; this makes the structure
    exact so that the invariance classification and the files see what was asked.
    """
    Kc, Ke = 0.5 * (Kc + Kc.T), 0.5 * (Ke + Ke.T)
    lo_c = -np.inf if limits.kc_min is None else limits.kc_min
    hi_c = np.inf if limits.kc_max is None else limits.kc_max
    lo_e = -np.inf if limits.ke_min is None else limits.ke_min
    hi_e = np.inf if limits.ke_max is None else limits.ke_max
    if structure == "scalar":
        return (np.clip(np.mean(np.diag(Kc)), lo_c, hi_c) * np.eye(6),
                np.clip(np.mean(np.diag(Ke)), lo_e, hi_e) * np.eye(6))
    ke = np.diag(Ke).copy()
    ke_rot = np.clip(np.mean(ke[3:]), lo_e, hi_e)
    if structure == "diagonal":
        ke[:3], ke[3:] = np.clip(ke[:3], lo_e, hi_e), ke_rot
        return np.diag(np.clip(np.diag(Kc), lo_c, hi_c)), np.diag(ke)
    Ke_out = np.zeros((6, 6))
    Ke_out[:3, :3], Ke_out[3:, 3:] = _clip_eigs(Ke[:3, :3], lo_e, hi_e), ke_rot * np.eye(3)
    if structure == "full":
        return _clip_eigs(Kc, lo_c, hi_c), Ke_out
    Kc_out = np.zeros((6, 6))
    Kc_out[:3, :3], Kc_out[3:, 3:] = _clip_eigs(Kc[:3, :3], lo_c, hi_c), _clip_eigs(Kc[3:, 3:], lo_c, hi_c)
    return Kc_out, Ke_out


def verify_theorem2(K_c, K_e, p_d):
    """Closed-form gamma of Theorem 2, rounded up until ``P`` passes its eigenvalue check.

    Returns ``(gamma, margin)``.
    """
    _, Ke_cert = classify_invariance(K_e)
    g = gamma_theorem2(K_c, Ke_cert, p_d)
    return round_up_verified(g, lambda x: P(K_c, Ke_cert, p_d, x))


def verified_design(Kc, Ke, p_d, R_d, structure, limits, objective, kind, target, info,
                    iterations=1, history=()):
    """Tidy the solver's gains, check every limit, re-certify; a :class:`vfcert.certify.design.result.Design` or an error."""
    Kc, Ke = tidy_gains(Kc, Ke, structure, limits)
    slacks = check_limits(Kc, Ke, p_d, limits)
    cert = certify_gains(Kc, Ke, p_d, R_d)
    gamma = cert.gamma(kind)
    if gamma is None:
        raise NotCertifiableError(f"the designed gains have no {kind} certificate: {cert.bounds[kind].status}")
    if target is not None and gamma > target:
        raise SolverError(f"the designed gains certify gamma = {gamma:.10g}, above the target "
                          f"{target:.10g}; nothing certified")
    return Design(certificate=cert, structure=structure, limits=limits, objective=objective,
                  certificate_kind=kind, target_gamma=target, effort=effort(Kc, Ke, limits),
                  rate=float(np.linalg.eigvalsh(K(Kc, Ke, p_d))[-1]), limit_slacks=slacks,
                  solver=info, iterations=iterations, history=tuple(history))
