"""Noise-aware design: the smallest gamma_w subject to gamma_n <= G (the measurement channel, (52')).

With ``gamma_w^2`` and ``gamma_n^2`` as the variables the two-channel LMI of
:mod:`vfcert.certify.noise` is affine in ``(K_c, K_e, gamma_w^2, gamma_n^2)`` for fixed storage
weights (``E_n = [K_e; -K_e]`` is affine in K_e): "min gamma_w subject to gamma_n <= G" is one
SDP with Theorem 2's storage (``s = 1 + 1/gamma^2`` is not jointly convex here).  The weighted
storage alternates that SDP with the SDP in the weights at fixed gains, starting from Theorem 2's
design, and keeps a candidate only when its re-derived gamma_w is smaller: never worse than the
paper storage.  ``G < 1`` is refused: ``K^-1 E_n = -E0`` makes the noise channel's floor 1 for
every gain set.  Every result is re-derived from the gains alone: gamma_w by bisection on the
closed form of :func:`vfcert.certify.noise.noise_gain_for_alpha` (monotone in gamma_w), then the
pair checked by the eigenvalues of the 24x24 LMI.
"""

from __future__ import annotations

import math

import numpy as np

from vfcert.errors import InfeasibleLimitsError, InvalidInputError, SolverError
from vfcert.certify.checks import ceil_significant, lambda_min
from vfcert.certify.limits import Limits, check_limits
from vfcert.certify.lmi import gain_expressions, limit_constraints
from vfcert.certify.model import B, E0, K
from vfcert.certify.noise import noise_gain_for_alpha, two_channel_lmi
from vfcert.certify.solver import solve_clarabel
from vfcert.certify.design.result import Design
from vfcert.certify.limits import effort
from vfcert.certify.design.verify import tidy_gains

__all__ = ["noise_design", "smallest_gamma_w"]


def _gain_sdp(p_d, structure, limits, G, alpha):
    """min gamma_w^2 s.t. gamma_n^2 <= G^2, storage weights alpha fixed; the solver's gains or None."""
    import cvxpy as cp
    gains, Kc, Ke, Kmat, cost = gain_expressions(B(p_d), structure, limits)
    W = np.diag(np.repeat(alpha, 3))
    gw2, gn2 = cp.Variable(), cp.Variable()
    WK, WE, WN = W @ Kmat, W @ E0(), W @ cp.vstack([Ke, -Ke])
    L = cp.bmat([[0.5 * (WK + WK.T) - 0.5 * np.eye(12), -0.5 * WE, -0.5 * WN],
                 [-0.5 * WE.T, 0.5 * gw2 * np.eye(6), np.zeros((6, 6))],
                 [-0.5 * WN.T, np.zeros((6, 6)), 0.5 * gn2 * np.eye(6)]])
    cons = [0.5 * (L + L.T) >> 0, gn2 <= (G * (1 - 1e-7)) ** 2]
    cons += limit_constraints(gains, Kmat, cost, limits)
    info = solve_clarabel(cp.Problem(cp.Minimize(gw2), cons), "noise-aware design")
    if info["status"] != cp.OPTIMAL:
        return None, info
    return (np.asarray(Kc.value, dtype=float), np.asarray(Ke.value, dtype=float)), info


def _alpha_sdp(K_mat, K_e, G):
    """min gamma_w^2 over the weights at fixed gains, gamma_n <= G; the solver's alpha or None."""
    import cvxpy as cp
    from vfcert.certify.noise import E_n
    alpha, gw2, gn2 = cp.Variable(4), cp.Variable(), cp.Variable()
    W = cp.diag(cp.hstack([alpha[i] * np.ones(3) for i in range(4)]))
    WK, WE, WN = W @ K_mat, W @ E0(), W @ E_n(K_e)
    L = cp.bmat([[0.5 * (WK + WK.T) - 0.5 * np.eye(12), -0.5 * WE, -0.5 * WN],
                 [-0.5 * WE.T, 0.5 * gw2 * np.eye(6), np.zeros((6, 6))],
                 [-0.5 * WN.T, np.zeros((6, 6)), 0.5 * gn2 * np.eye(6)]])
    info = solve_clarabel(cp.Problem(cp.Minimize(gw2), [0.5 * (L + L.T) >> 0, alpha >= 0,
                                                        gn2 <= (G * (1 - 1e-7)) ** 2]), "noise-aware design")
    if info["status"] != cp.OPTIMAL or alpha.value is None:
        return None, info
    return np.asarray(alpha.value, dtype=float), info


def smallest_gamma_w(K_mat, K_e, alpha, G):
    """The smallest verified gamma_w with gamma_n <= G for fixed weights: ``(gamma_w, gamma_n, margin)`` or None.

    Bisection on the closed form (gamma_n falls as gamma_w grows), then gamma_w rounded up to 10
    digits and the pair ``(gamma_w, gamma_n(gamma_w))`` checked by eigenvalues.
    """
    f = lambda gw: noise_gain_for_alpha(K_mat, K_e, alpha, gw)  # noqa: E731
    hi = 1.0
    while f(hi) > G:
        hi *= 2.0
        if hi > 1e8:
            return None
    lo = hi / 2.0
    while f(lo) <= G and lo > 1e-9:
        hi, lo = lo, lo / 2.0
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if f(mid) <= G:
            hi = mid
        else:
            lo = mid
        if hi / lo - 1 < 1e-13:
            break
    for rel in (0.0, 1e-12, 1e-10, 1e-8, 1e-6):
        gw = ceil_significant(hi * (1 + rel))
        gn = ceil_significant(f(gw))
        if gn <= G:
            m = lambda_min(two_channel_lmi(K_mat, K_e, alpha, gw, gn))
            if m >= 0:
                return gw, gn, m
    return None


G_CAP = 1e4
"""A ``--noise-gain-max`` above this acts as this (the certified gamma_n is <= it, hence <= G)."""


def _weighted_seed(p, structure, limits, G, candidate, n=6):
    """``(candidate, solver record)``: the best verified one over a grid of scalar gains within the limits, each with its weights' SDP."""
    hi_c = limits.kc_max or 100.0
    hi_e = limits.ke_max or 100.0
    lo_c, lo_e = (limits.kc_min or hi_c / 100), (limits.ke_min or hi_e / 1000)
    best = None
    for kc in np.geomspace(lo_c, hi_c, n):
        for ke in np.geomspace(lo_e, hi_e, n):
            Kc, Ke = kc * np.eye(6), ke * np.eye(6)
            try:
                check_limits(Kc, Ke, p, limits)
            except SolverError:
                continue
            try:
                a, info = _alpha_sdp(K(Kc, Ke, p), Ke, G)
            except SolverError:  # Clarabel failed at every tolerance here: this seed gives nothing
                continue
            if a is None:
                continue
            try:
                cand = candidate(Kc, Ke, a)
            except SolverError:
                continue
            if cand is not None and (best is None or cand[0][3][0] < best[0][3][0]):
                best = (cand, info)
    return best


def noise_design(p_d, G, structure="scalar", limits=None, certificate="theorem2", max_iter=8) -> Design:
    """Gains with the smallest gamma_w subject to gamma_n <= G, verified from the gains alone.

    The returned :class:`vfcert.certify.design.result.Design` has ``noise``: ``{"noise_gain_max": G,
    "gamma_w", "gamma_n", "margin", "storage", "alpha"}``.
    """
    from vfcert.validate import as_pose_position, as_positive
    from vfcert.certify.certificate import certify_gains
    p = as_pose_position(p_d)
    G = as_positive(G, "--noise-gain-max")
    G_asked = G
    # gamma_n <= G_CAP already leaves gamma_w at the one-channel design to within the solver's tolerance; a larger G
    # only makes G^2 overflow the SDP's scaling (1e8 failed, 1e308 overflowed): it acts as G_CAP
    G = min(G, G_CAP)
    if G < 1:
        raise InvalidInputError(f"--noise-gain-max {G:g} < 1: no gain set gets gamma_n < 1 (K^-1 E_n = -E0 makes "
                                "the noise channel's linear floor 1 for every gain set)")
    if certificate not in ("theorem2", "tight"):
        raise InvalidInputError(f"unknown certificate {certificate!r}; choose theorem2 or tight")
    limits = Limits() if limits is None else limits
    ones = np.ones(4)
    gains, info = _gain_sdp(p, structure, limits, G, ones)

    def candidate(Kc, Ke, alpha):
        Kc, Ke = tidy_gains(Kc, Ke, structure, limits)
        check_limits(Kc, Ke, p, limits)
        Km = K(Kc, Ke, p)
        r = smallest_gamma_w(Km, Ke, alpha, G)
        return None if r is None else (Kc, Ke, alpha, r)
    if gains is not None:
        best = candidate(gains[0], gains[1], ones)
        if best is None:
            raise SolverError("noise-aware design: the solver's gains do not verify")
    elif certificate == "tight":
        # the paper's storage certifies nothing here; the weighted one may: seed the alternation from scalar gain
        # sets within the limits, each with its own weights
        seeded = _weighted_seed(p, structure, limits, G, candidate)
        if seeded is None:
            raise InfeasibleLimitsError(f"noise-aware design: no gains within the limits certify gamma_n <= {G:g}, "
                                        "with the paper's storage (solver status "
                                        f"{info['status']}) nor with the weighted storage from a grid of scalar gains; "
                                        "raise --noise-gain-max or relax the limits")
        best, info = seeded
    else:
        raise InfeasibleLimitsError(f"noise-aware design: no gains within the limits certify gamma_n <= {G:g} "
                                    f"with the paper's storage (solver status {info['status']}); "
                                    "--certificate tight also searches the weighted storage")
    history = [best[3][0]]
    if certificate == "tight":
        for _ in range(max_iter):
            a, _ = _alpha_sdp(K(best[0], best[1], p), best[1], G)
            if a is None:
                break
            cand = candidate(best[0], best[1], a)
            if cand is not None and cand[3][0] < best[3][0]:
                best = cand
            new, _ = _gain_sdp(p, structure, limits, G, best[2])
            cand = None if new is None else candidate(new[0], new[1], best[2])
            if cand is None or cand[3][0] >= best[3][0] * (1 - 1e-4):
                if cand is not None and cand[3][0] < best[3][0]:
                    best = cand
                break
            best = cand
            history.append(best[3][0])
    Kc, Ke, alpha, (gw, gn, margin) = best
    cert = certify_gains(Kc, Ke, p)
    record = {"noise_gain_max": G_asked, "gamma_w": gw, "gamma_n": gn, "margin": margin,
              "storage": "theorem2" if np.array_equal(alpha, ones) else "tight", "alpha": [float(a) for a in alpha]}
    return Design(certificate=cert, structure=structure, limits=limits, objective="gamma_w at gamma_n <= G",
                  certificate_kind="theorem2" if record["storage"] == "theorem2" else "tight", target_gamma=None,
                  effort=effort(Kc, Ke, limits), rate=float(np.linalg.eigvalsh(K(Kc, Ke, p))[-1]),
                  limit_slacks=check_limits(Kc, Ke, p, limits), solver=info, iterations=len(history),
                  history=tuple(history), noise=record)
