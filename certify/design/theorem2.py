"""The Theorem 2 design: one SDP in ``(K_c, K_e, s)``, compiled once per problem shape.

With ``s = 1 + 1/gamma^2`` the matrix ``P`` of (48) is affine in the gains and s,
so minimising gamma is maximising s.  The problem is compiled once per
(structure, limits, objective) with the reference position entering through a
``cp.Parameter`` holding ``B(p_d)``: the product ``B^T K_c B`` is written
``B^T Y`` with the linear constraint ``Y = K_c B`` so that the problem stays DPP;
:class:`vfcert.certify.design.dpp.PoseSolver` then hands its conic data straight to
Clarabel at every pose.

References
----------
.. [1] The paper, Theorem 2, eqs. (46)-(48).
"""

from functools import lru_cache

import numpy as np

from vfcert.errors import InfeasibleLimitsError, InvalidInputError, NotCertifiableError, SolverError
from vfcert.certify.lmi import theorem2_lmi
from vfcert.certify.model import B, s_from_gamma
from vfcert.certify.design.verify import verified_design

__all__ = ["compiled_theorem2_problem", "pose_solver", "solve_theorem2", "diagnose_infeasible",
           "theorem2_design", "user_constraints"]


@lru_cache(maxsize=64)
def compiled_theorem2_problem(structure, limits, objective):
    """The DPP problem for (structure, limits, objective), built once and cached.

    Returns ``(problem, B_param, s_target_param, variables)``.
    """
    import cvxpy as cp
    B_param = cp.Parameter((6, 6), name="B_pd", value=np.eye(6))
    s_target = cp.Parameter(name="s_target", value=2.0)
    variables, cons = theorem2_lmi(B_param, structure, limits)
    if objective == "gamma":
        prob = cp.Problem(cp.Maximize(variables["s"]), cons)
    elif objective == "effort":
        prob = cp.Problem(cp.Minimize(variables["effort"]), cons + [variables["s"] >= s_target])
    else:
        raise InvalidInputError(f"unknown objective {objective!r}; choose gamma or effort")
    assert prob.is_dcp(dpp=True)
    return prob, B_param, s_target, variables


@lru_cache(maxsize=64)
def pose_solver(structure, limits, objective):
    """The cached :class:`vfcert.certify.design.dpp.PoseSolver` of a compiled design problem."""
    from vfcert.certify.design.dpp import PoseSolver
    return PoseSolver(*compiled_theorem2_problem(structure, limits, objective))


def solve_theorem2(p_d, structure, limits, objective="gamma", target_gamma=None):
    """Solve the Theorem 2 design at one reference position (cached DPP data, Clarabel).

    Returns ``(K_c, K_e, s, solver_info)`` straight from the solver (unverified).
    """
    s_target = 2.0
    if objective == "effort":
        # a hair above the target so the verified gamma lands at or below it
        s_target = s_from_gamma(target_gamma) * (1 + 1e-7)
    return pose_solver(structure, limits, objective).solve(p_d, s_target)


def diagnose_infeasible(p_d, structure, limits, what):
    """The error naming the limits whose removal restores a finite gamma."""
    Bd = B(p_d)
    sig2 = float(np.linalg.eigvalsh(Bd.T @ Bd)[0])
    hints = []
    if limits.kc_max is not None and limits.kc_max * sig2 <= 0.5:
        hints.append(f"kc_max = {limits.kc_max:g} gives lambda_min(B^T K_c B) <= "
                     f"{limits.kc_max * sig2:.4g} <= 1/2 (need kc_max > {0.5 / sig2:.4g})")
    if limits.ke_max is not None and limits.ke_max <= 0.5:
        hints.append(f"ke_max = {limits.ke_max:g} <= 1/2 bounds s = 1 + 1/gamma^2 by 2 ke_max <= 1")
    if limits.rate_max is not None and limits.rate_max <= 0.5:
        hints.append(f"rate_max = {limits.rate_max:g} <= 1/2, but P >= 0 needs lambda_min(K) > 1/2")
    if limits.budget is not None:
        wc, we = limits.budget_weights
        # A > I/2 needs K_c > B^-T B^-1 / 2 and s > 1 needs K_e > I/2
        need = wc * 0.5 * np.trace(np.linalg.inv(Bd @ Bd.T)) + we * 3.0
        if limits.budget <= need:
            hints.append(f"budget = {limits.budget:g} <= {need:.4g}, the least effort with a finite gamma")
    if not hints:
        for name in limits.active():
            relaxed = limits.without(name)
            if not relaxed.active():
                continue
            try:
                _, _, s, _ = solve_theorem2(p_d, structure, relaxed)
            except SolverError:
                continue
            if s > 1.0:
                hints.append(f"{name} = {getattr(limits, name):g} (without it gamma is finite)")
    reason = "; ".join(hints) if hints else "the limits together"
    return InfeasibleLimitsError(f"{what}: the limits admit no gains with a finite gamma: {reason}")


def user_constraints(constraints, variables):
    """The user's extra cvxpy constraints: ``constraints({"K_c", "K_e", "K"})`` -> list of constraints."""
    import cvxpy as cp
    if constraints is None:
        return []
    if not callable(constraints):
        raise InvalidInputError("constraints must be a callable taking {'K_c', 'K_e', 'K'} (cvxpy expressions) "
                                "and returning a list of cvxpy constraints")
    try:
        extra = constraints({k: variables[k] for k in ("K_c", "K_e", "K")})
    except Exception as exc:  # the user's code: say where it failed
        raise InvalidInputError(f"constraints(...) raised {type(exc).__name__}: {exc}") from None
    extra = [extra] if isinstance(extra, cp.constraints.constraint.Constraint) else list(extra or [])
    if not all(isinstance(c, cp.constraints.constraint.Constraint) for c in extra):
        raise InvalidInputError("constraints(...) must return cvxpy constraints (for example [K_c[0, 0] <= 10])")
    return extra


def _solve_with(p_d, structure, limits, objective, target_gamma, constraints):
    """The Theorem 2 design with the user's constraints: one uncached problem (they change it)."""
    import cvxpy as cp
    from vfcert.certify.solver import solve_clarabel, status_error
    variables, cons = theorem2_lmi(B(p_d), structure, limits)
    cons = cons + user_constraints(constraints, variables)
    if objective == "gamma":
        prob = cp.Problem(cp.Maximize(variables["s"]), cons)
    else:
        prob = cp.Problem(cp.Minimize(variables["effort"]),
                          cons + [variables["s"] >= s_from_gamma(target_gamma) * (1 + 1e-7)])
    info = solve_clarabel(prob, "theorem2 design")
    if info["status"] != cp.OPTIMAL:
        raise status_error(info["status"], "theorem2 design (with the given constraints)")
    return (np.asarray(variables["K_c"].value, dtype=float), np.asarray(variables["K_e"].value, dtype=float),
            float(variables["s"].value), info)


def theorem2_design(p_d, R_d, structure, limits, objective, target, constraints=None):
    """The verified Theorem 2 design (see :func:`vfcert.certify.design.gains.design`)."""
    try:
        if constraints is not None:
            Kc, Ke, s, info = _solve_with(p_d, structure, limits, objective, target, constraints)
        else:
            Kc, Ke, s, info = solve_theorem2(p_d, structure, limits, objective, target)
    except InfeasibleLimitsError:
        if objective == "effort":
            try:
                best = theorem2_design(p_d, R_d, structure, limits, "gamma", None, constraints)
                raise InfeasibleLimitsError(
                    f"no gains within the limits certify gamma <= {target:g}: the best "
                    f"Theorem 2 gamma under them is {best.gamma:.6g}") from None
            except NotCertifiableError:
                pass
        if constraints is not None:
            raise InfeasibleLimitsError("theorem2 design: the limits and the given constraints admit no gains "
                                        "with a finite gamma") from None
        raise diagnose_infeasible(p_d, structure, limits, "theorem2 design") from None
    if objective == "gamma" and s <= 1.0:
        raise diagnose_infeasible(p_d, structure, limits, "theorem2 design")
    try:
        return verified_design(Kc, Ke, p_d, R_d, structure, limits, objective, "theorem2",
                               target, info)
    except NotCertifiableError as exc:
        raise diagnose_infeasible(p_d, structure, limits, f"theorem2 design ({exc})") from None
