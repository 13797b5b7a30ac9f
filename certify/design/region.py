"""Design for a region: one gain set certified by Theorem 2 at every vertex, in one SDP.

``P(γ; p_v) >= 0`` at every vertex p_v is affine in ``(K_c, K_e, s)``: the vertex LMIs share
the gain variables and s, and with a camera ``lambda_max(K(p_v)) <= mu c_d F`` holds at every
vertex.  By the vertex theorem of :mod:`vfcert.certify.region.polytope` the result holds on the whole
polytope.  The gains are re-certified from scratch, vertex by vertex, before they are returned.

References
----------
.. [1] The paper, Theorem 2, eqs. (47), (48).
"""

from __future__ import annotations

from functools import lru_cache


import numpy as np

from vfcert.errors import InfeasibleLimitsError, InvalidInputError, NotCertifiableError, SolverError
from vfcert.certify.certificate import certify_gains, with_camera
from vfcert.certify.limits import Limits, check_limits
from vfcert.certify.lmi import closed_loop_K, gain_variables, limit_constraints
from vfcert.certify.model import B, K, check_target_gamma, s_from_gamma
from vfcert.certify.region.polytope import Region, certify_region
from vfcert.certify.solver import solve_clarabel, status_error
from vfcert.certify.design.result import Design
from vfcert.certify.limits import effort
from vfcert.certify.design.verify import tidy_gains

__all__ = ["region_design"]


@lru_cache(maxsize=32)
def _region_problem(n_vertices, structure, limits, objective, rate_bound):
    """The region SDP for n vertices, compiled once: each ``B(p_v)`` is a ``cp.Parameter`` (DPP).

    ``B^T K_c B`` is written ``B^T Y`` with ``Y = K_c B`` so that the problem stays DPP, as in
    :mod:`vfcert.certify.design.theorem2`.
    """
    import cvxpy as cp
    gains, Kc, Ke = gain_variables(structure)
    s = cp.Variable(name="s")
    s_target = cp.Parameter(name="s_target", value=2.0)
    wc, we = limits.budget_weights
    cost = wc * cp.trace(Kc) + we * cp.trace(Ke)
    cons = [s >= 1]
    rates = [r for r in (limits.rate_max, rate_bound) if r is not None]
    B_params = []
    for i in range(n_vertices):
        Bv = cp.Parameter((6, 6), name=f"B_{i}", value=np.eye(6))
        B_params.append(Bv)
        Y = cp.Variable((6, 6), name=f"Y_{i}")
        A = Bv.T @ Y
        A = 0.5 * (A + A.T)
        Kmat = closed_loop_K(A, Ke)
        Pv = cp.bmat([[A + Ke - 0.5 * np.eye(6), -Ke], [-Ke, Ke - 0.5 * s * np.eye(6)]])
        cons += [Y == Kc @ Bv, 0.5 * (Pv + Pv.T) >> 0]
        if i == 0:  # the gain bounds and the budget once (repeated, they make the SDP degenerate)
            cons += limit_constraints(gains, Kmat, cost, Limits(**{**limits.to_dict(), "rate_max": None,
                                                                  "budget_weights": limits.budget_weights}))
        if rates:
            cons.append(min(rates) * np.eye(12) - 0.5 * (Kmat + Kmat.T) >> 0)
    if objective == "gamma":
        prob = cp.Problem(cp.Maximize(s), cons)
    else:
        prob = cp.Problem(cp.Minimize(cost), cons + [s >= s_target])
    return prob, B_params, s_target, Kc, Ke, s


def region_design(region: Region, structure: str = "scalar", limits: Limits | None = None,
                  objective: str = "gamma", target_gamma: float | None = None, camera=None,
                  stability_margin: float = 0.8) -> Design:
    """Gains certified by Theorem 2 over a whole region (box or polytope), the smallest γ or least effort.

    Returns a :class:`vfcert.certify.design.result.Design` whose certificate is the point certificate at
    the region's centre and whose ``region`` holds the :class:`vfcert.certify.region.polytope.RegionCertificate` (every vertex
    verified by eigenvalues); with a camera the rate bound ``mu c_d F`` holds at every vertex.
    """
    import cvxpy as cp
    limits = Limits() if limits is None else limits
    if objective not in ("gamma", "effort"):
        raise InvalidInputError(f"unknown objective {objective!r}; choose gamma or effort")
    rate_bound, record = None, None
    if camera is not None:
        if not 0 < stability_margin < 1:
            raise InvalidInputError(f"stability margin mu must be in (0, 1), got {stability_margin!r}")
        record = camera.design_record(stability_margin)
        rate_bound = record["rate_bound"]
    prob, B_params, s_target, Kc, Ke, s = _region_problem(len(region.vertices), structure, limits, objective,
                                                          rate_bound)
    for Bp, v in zip(B_params, region.vertices):
        Bp.value = B(v)
    if objective == "effort":
        s_target.value = s_from_gamma(check_target_gamma(target_gamma)) * (1 + 1e-7)
    info = solve_clarabel(prob, "region design")
    if info["status"] != cp.OPTIMAL:
        err = status_error(info["status"], "region design")
        if isinstance(err, InfeasibleLimitsError):
            raise InfeasibleLimitsError("region design: the limits admit no gains with a finite gamma at every "
                                        "vertex of the region (shrink the region or relax the limits)") from None
        raise err
    if objective == "gamma" and not s.value > 1:
        raise InfeasibleLimitsError("region design: the limits admit no gains with a finite gamma at every vertex "
                                    "of the region (shrink the region or relax the limits)")
    Kc_, Ke_ = tidy_gains(np.asarray(Kc.value, dtype=float), np.asarray(Ke.value, dtype=float), structure, limits)
    slacks: dict[str, float] = {}
    for v in region.vertices:  # every limit at every vertex, from the gains alone
        for name, slack in check_limits(Kc_, Ke_, v, limits).items():
            slacks[name] = min(slack, slacks.get(name, np.inf))
        if rate_bound is not None and np.linalg.eigvalsh(K(Kc_, Ke_, v))[-1] > rate_bound * (1 + 1e-6):
            raise SolverError(f"region design: lambda_max(K) at {v.tolist()} exceeds the camera's rate bound")
    try:
        rc = certify_region(Kc_, Ke_, region)
    except NotCertifiableError as exc:
        raise SolverError(f"region design: the solver's gains do not certify ({exc})") from None
    if target_gamma is not None and rc.gamma_theorem2 > target_gamma:
        raise SolverError(f"region design: the gains certify gamma = {rc.gamma_theorem2:.10g} over the region, "
                          f"above the target {target_gamma:.10g}; nothing certified")
    cert = certify_gains(Kc_, Ke_, region.center, tight=False)
    if camera is not None:
        cert = with_camera(cert, camera)
    rate = max(float(np.linalg.eigvalsh(K(Kc_, Ke_, v))[-1]) for v in region.vertices)
    return Design(certificate=cert, structure=structure, limits=limits, objective=objective,
                  certificate_kind="theorem2", target_gamma=target_gamma, effort=effort(Kc_, Ke_, limits),
                  rate=rate, limit_slacks=slacks, solver=info, camera=record, region=rc)
