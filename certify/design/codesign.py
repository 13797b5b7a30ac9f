"""Co-design of gains and storage weights for the weighted-storage certificate.

For fixed storage weights alpha the weighted LMI is linear in the gains, and for
fixed gains it is linear in alpha: alternating the two SDPs, starting from the
Theorem 2 design tightened, never returns a certificate worse than that start,
and every candidate is re-certified from its gains alone before it is kept.
"""

import numpy as np

from vfcert.certify.design.theorem2 import theorem2_design, user_constraints
from vfcert.certify.lmi import gain_expressions, limit_constraints, tight_lmi_constraints
from vfcert.certify.design.result import Design
from vfcert.certify.design.verify import verified_design
from vfcert.errors import InfeasibleLimitsError, NotCertifiableError, SolverError
from vfcert.certify.model import B
from vfcert.certify.solver import solve_clarabel

__all__ = ["tight_design"]


def _gain_step(p_d, structure, limits, alpha, objective, target, constraints=None):
    """Best gains for fixed storage weights alpha: one SDP (not DPP: alpha multiplies K)."""
    import cvxpy as cp
    gains, Kc, Ke, Kmat, effort = gain_expressions(B(p_d), structure, limits)
    g2 = cp.Variable(name="gamma2")
    cons = tight_lmi_constraints(Kmat, cp.Constant(alpha), g2)
    cons += limit_constraints(gains, Kmat, effort, limits)
    cons += user_constraints(constraints, {"K_c": Kc, "K_e": Ke, "K": Kmat})
    if objective == "gamma":
        prob = cp.Problem(cp.Minimize(g2), cons)
    else:
        prob = cp.Problem(cp.Minimize(effort), cons + [g2 <= (target * (1 - 1e-7)) ** 2])
    info = solve_clarabel(prob, "tight design (gain step)")
    if info["status"] != cp.OPTIMAL:
        return None, info
    return (np.asarray(Kc.value, dtype=float), np.asarray(Ke.value, dtype=float)), info


def _feasible(p_d, structure, limits, constraints=None):
    """Do any gains satisfy these limits at all (K > 0 aside)?"""
    import cvxpy as cp
    gains, Kc, Ke, Kmat, effort = gain_expressions(B(p_d), structure, limits)
    cons = limit_constraints(gains, Kmat, effort, limits)
    cons += user_constraints(constraints, {"K_c": Kc, "K_e": Ke, "K": Kmat})
    try:
        info = solve_clarabel(cp.Problem(cp.Minimize(0), cons), "limits")
    except SolverError:
        return True  # unknown: say nothing about it
    return info["status"] == cp.OPTIMAL


def _conflict(p_d, structure, limits, constraints=None):
    """Which limits exclude every gain set, named: each one without which some gains satisfy the rest."""
    names = [n for n in limits.active() if limits.without(n).active() and _feasible(p_d, structure, limits.without(n),
                                                                                    constraints)]
    which = ", ".join(f"{n} = {getattr(limits, n):g}" for n in names) or "the limits together"
    return (f"no gains satisfy the limits: {which} conflict (a camera's rate bound is rate_max = mu c_d F); "
            "relax one of them")


def _positive_start(p_d, R_d, structure, limits, constraints=None):
    """Gains within the limits that maximise lambda_min(K), certified with the weighted storage.

    The start of the co-design when the limits exclude Theorem 2's storage (slow
    cameras, long latency, far targets): every K > 0 has a finite weighted-storage
    gamma, so the only refusal left is one true of every kind, that no gains within
    the limits make K positive definite.
    """
    import cvxpy as cp
    gains, Kc, Ke, Kmat, effort = gain_expressions(B(p_d), structure, limits)
    t = cp.Variable(name="lambda_min_K")
    cons = [0.5 * (Kmat + Kmat.T) - t * np.eye(12) >> 0, t <= 1e6]
    cons += limit_constraints(gains, Kmat, effort, limits)
    cons += user_constraints(constraints, {"K_c": Kc, "K_e": Ke, "K": Kmat})
    info = solve_clarabel(cp.Problem(cp.Maximize(t), cons), "tight design (start)")
    if info["status"] in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise InfeasibleLimitsError("tight design: " + _conflict(p_d, structure, limits, constraints))
    if info["status"] != cp.OPTIMAL or not t.value > 0:
        raise InfeasibleLimitsError(
            "tight design: no gains within the limits make K positive definite (lambda_min(K) <= 0 "
            "for all of them), so neither storage certifies a finite gamma: relax the limits")
    return verified_design(np.asarray(Kc.value, dtype=float), np.asarray(Ke.value, dtype=float), p_d, R_d,
                           structure, limits, "gamma", "tight", None, info)


def tight_design(p_d, R_d, structure, limits, objective, target, max_iter=8, rtol=1e-4, constraints=None):
    """Alternate gain SDPs (alpha fixed) and weight SDPs (gains fixed), keeping the best.

    Starts from the Theorem 2 design (tightened), or, when the limits exclude
    Theorem 2's storage, from the gains that maximise lambda_min(K) within them.
    """
    try:
        best = theorem2_design(p_d, R_d, structure, limits, objective, target, constraints)
    except InfeasibleLimitsError:
        if objective != "effort":
            best = _positive_start(p_d, R_d, structure, limits, constraints)
            max_iter = max(max_iter, 20)  # from a start far from the optimum the rounds count
            return _alternate(best, p_d, R_d, structure, limits, objective, target, max_iter, rtol, constraints)
        start = tight_design(p_d, R_d, structure, limits, "gamma", None, max_iter, rtol, constraints)
        if start.gamma > target:
            raise InfeasibleLimitsError(
                f"no gains within the limits certify gamma <= {target:g}: the best tight "
                f"gamma under them is {start.gamma:.6g}") from None
        best = start
    return _alternate(best, p_d, R_d, structure, limits, objective, target, max_iter, rtol, constraints)


def _alternate(best, p_d, R_d, structure, limits, objective, target, max_iter, rtol, constraints=None):
    score = (lambda d: d.gamma) if objective == "gamma" else (lambda d: d.effort)
    history = [best.gamma if objective == "gamma" else best.effort]
    it = 0
    for it in range(1, max_iter + 1):
        gains, info = _gain_step(p_d, structure, limits, best.certificate.alpha, objective, target, constraints)
        if gains is None:
            break
        try:
            cand = verified_design(*gains, p_d, R_d, structure, limits, objective, "tight",
                                    target, info)
        except (SolverError, NotCertifiableError):
            break
        history.append(score(cand))
        if score(cand) >= score(best) * (1 - rtol):
            if score(cand) < score(best):
                best = cand
            break
        best = cand
    return Design(**{**best.__dict__, "certificate_kind": "tight", "objective": objective,
                     "iterations": it, "history": tuple(history)})
