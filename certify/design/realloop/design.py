"""Design for the real loop: the least proven local L2 gain on a required level, or the largest level for a gain.

Theorem 2's storage V does not depend on the gains, so neither does the proven bound ``rho(c)``
of ``|n| / |e_e|`` on ``S_c = {V <= c}`` (:func:`vfcert.certify.realloop.proof.n_ratio_bound`; its
level-independent constants are cached per pose and layout). At a given level the local-gain
condition is one LMI in the gains, the multiplier and ``gamma^2``
(:func:`vfcert.certify.design.realloop.builder.realloop_lmi`), so

- **at a required level** (``level`` or the pure translation and rotation it must contain,
  ``radius``): one SDP minimises the local gamma;
- **for a target** ``G``: the least local gamma grows with the level (``rho(c)`` grows with c, and
  a larger rho only tightens the LMI), so the largest level with a local gamma <= G is a bisection
  over c, each step one SDP and its re-verification.

The answer is never the solver's: the gains are tidied, their limits checked, and the record is
re-derived from them by :func:`vfcert.certify.design.realloop.record.verify_real_loop` with the proof of
``vfcert roa``: the visibility
and depth level, the rank of J and the bound rho(c) at the level, the decay condition and the
local-gain condition checked by eigenvalues at that rho. A level outside the image-limited level,
a G below what any gains reach, and an infeasible SDP are refused in one line with the reason
and the nearest feasible value.

References
----------
.. [1] The paper, eqs. (32), (42), (46)-(48); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import numpy as np

from vfcert.errors import InfeasibleLimitsError, InvalidInputError, SolverError
from vfcert.certify.limits import check_limits, effort
from vfcert.certify.model import B, K
from vfcert.certify.design.realloop.record import (RealLoop, _camera, level_of_radius, level_radii,
                                                   verify_real_loop)

__all__ = ["realloop_design", "largest_level", "least_gamma", "RealLoop", "verify_real_loop", "level_radii",
           "level_of_radius"]

LEVEL_MIN = 1e-12
"""The smallest level a real-loop design is asked for (a pure translation of 1.4 um)."""

_BISECTION_RTOL = 1e-5  # relative width of the level bracket of a --target-gamma design
_LEVEL_FLOOR = 1e-12  # the least level a bisection tries


@lru_cache(maxsize=16)
def _problem(structure, limits):
    """The real-loop SDP for (structure, limits), compiled once: ``B(p_d)`` and ``rho^2`` are parameters."""
    import cvxpy as cp
    from vfcert.certify.design.realloop.builder import realloop_lmi
    B_param = cp.Parameter((6, 6), name="B_pd", value=np.eye(6))
    rho2 = cp.Parameter(name="rho2", nonneg=True, value=0.0)
    variables, cons = realloop_lmi(B_param, rho2, structure, limits)
    prob = cp.Problem(cp.Minimize(variables["gamma2"]), cons)
    assert prob.is_dcp(dpp=True)
    return prob, B_param, rho2, variables


def _solve(p_d, rho, structure, limits):
    """The least gamma^2 at this rho: ``(K_c, K_e, gamma_solver, info)``; ``(None,) * 3 + (info,)`` if not OPTIMAL."""
    import cvxpy as cp
    from vfcert.certify.solver import solve_clarabel
    prob, B_param, rho2, v = _problem(structure, limits)
    B_param.value, rho2.value = B(p_d), float(rho) ** 2
    info = solve_clarabel(prob, "real-loop design")
    if info["status"] != cp.OPTIMAL or v["gamma2"].value is None:
        return None, None, None, info
    info["tau"] = float(v["tau"].value)
    return (np.asarray(v["K_c"].value, dtype=float), np.asarray(v["K_e"].value, dtype=float),
            math.sqrt(max(float(v["gamma2"].value), 0.0)), info)


class _Rho:
    """``rho(c)`` per level for one pose and layout, each computed once (the bound's constants are cached in proof)."""

    def __init__(self, p_d, R_d, po):
        from vfcert.certify.realloop.proof import _jacobian_derivatives
        self.p_d, self.R_d, self.po = p_d, R_d, po
        self.derivs = _jacobian_derivatives(p_d, R_d, po)
        self._memo: dict = {}

    def __call__(self, c):
        from vfcert.certify.realloop.proof import n_ratio_bound
        c = float(c)
        if c not in self._memo:
            self._memo[c] = n_ratio_bound(c, self.p_d, self.R_d, self.po, self.derivs)
        return self._memo[c]

def least_gamma(p_d, rho, structure, limits):
    """The least local gamma of any gains within the limits at the bound rho (unverified); inf: none."""
    _, _, g, _ = _solve(p_d, rho, structure, limits)
    return math.inf if g is None else g


def largest_level(ok, lo, hi, rtol=_BISECTION_RTOL):
    """Bisection on log c: the largest level in ``[lo, hi]`` where the monotone predicate ``ok`` holds (it holds at lo).

    Returns ``(level, value)`` with ``value = ok(level)``'s truthy result.
    """
    val_hi = ok(hi)
    if val_hi:
        return hi, val_hi
    val_lo = ok(lo)
    a, b = math.log(lo), math.log(hi)
    while b - a > rtol:
        mid = 0.5 * (a + b)
        v = ok(math.exp(mid))
        if v:
            a, val_lo = mid, v
        else:
            b = mid
    return math.exp(a), val_lo


def _binding_limits(p_d, rho, structure, limits):
    """The limits without which some gains have a finite local gamma at rho, named."""
    names = []
    for n in limits.active():
        relaxed = limits.without(n)
        try:
            if math.isfinite(least_gamma(p_d, rho, structure, relaxed)):
                names.append(f"{n} = {getattr(limits, n):g}")
        except SolverError:
            continue
    if names:
        return ", ".join(names)
    from vfcert.certify.limits import Limits
    try:
        free = math.isfinite(least_gamma(p_d, rho, structure, Limits()))
    except SolverError:
        free = True  # unknown: say nothing more than the limits
    return ("the limits together (relaxing any one of them alone does not give one)" if free else
            f"no limit: no {structure} gains at all have a finite local gamma at this rho (the proven bound is too "
            "large for the structure)")


def _finite_limit(p_d, R_d, cam, rho_of, structure, limits, hi):
    """The largest level below hi at which a design within the limits has a verified finite local gamma (0 if none)."""
    def ok(c):
        r = rho_of(c)
        if not (math.isfinite(r.ratio) and r.e_bound < 1):
            return False
        try:
            return _design_at(p_d, R_d, cam, c, rho_of, structure, limits)[0] is not None
        except SolverError:
            return False
    if not ok(_LEVEL_FLOOR):
        return 0.0
    return largest_level(ok, _LEVEL_FLOOR, hi, 1e-4)[0]


def _where(c):
    mm, deg = level_radii(c)
    return f"{c:.6g} ({mm:.3g} mm or {deg:.3g} deg)"


def _design_at(p_d, R_d, cam, c, rho_of, structure, limits):
    """The min-gamma gains at level c, tidied, checked, re-verified: ``((K_c, K_e, record, info, slacks), info)``.

    ``(None, info)`` when the SDP is not OPTIMAL.
    """
    from vfcert.certify.design.verify import tidy_gains
    r = rho_of(c)
    Kc, Ke, g_solver, info = _solve(p_d, r.ratio, structure, limits)
    if Kc is None:
        return None, info
    Kc, Ke = tidy_gains(Kc, Ke, structure, limits)
    slacks = check_limits(Kc, Ke, p_d, limits)
    rec = verify_real_loop(Kc, Ke, p_d, R_d, cam.record(), c, info.get("tau"))
    rec["solver_gamma"] = g_solver
    return (Kc, Ke, rec, info, slacks), info


def realloop_design(p_d, R_d, structure, limits, spec):
    """Gains for the real loop (module docstring), re-verified from the gains: a Design.

    Parameters
    ----------
    p_d : ndarray, shape (3,)
    R_d : ndarray (3, 3) or None
    structure : str
    limits : vfcert.certify.limits.Limits
    spec : RealLoop or dict

    Returns
    -------
    Design
        ``real_loop`` holds the record of :func:`verify_real_loop` with ``mode``, ``required``,
        ``binding`` (what stops the level: the required level itself, ``"gamma"`` or the
        visibility's binding) and ``solver_gamma`` (the SDP's value, beside the verified one).

    Raises
    ------
    InvalidInputError
        A level outside the image-limited level or where the bound is not finite; a G below reach.
    InfeasibleLimitsError
        No gains within the limits have a finite local gamma on the required level.
    """
    from vfcert.certify.certificate import certify_gains
    from vfcert.certify.design.result import Design
    from vfcert.certify.realloop.proof import visibility_level
    spec = RealLoop.coerce(spec)
    mode = spec.mode()
    R_d = np.eye(3) if R_d is None else np.asarray(R_d, dtype=float)
    cam = _camera(spec, p_d, R_d)
    c_vis, vis_binding = visibility_level(p_d, R_d, cam.po, cam.z_min, cam.lam, cam.size)
    if not c_vis > 0:
        raise InvalidInputError(f"the target does not fit in the image at p_d = {np.asarray(p_d).tolist()}: move p_d, "
                                "or give a larger image or a smaller focal length")
    rho_of = _Rho(p_d, R_d, cam.po)
    if mode in ("level", "radius"):
        if mode == "radius":
            mm, deg = (spec.radius if isinstance(spec.radius, (tuple, list)) and len(spec.radius) == 2
                       else (None, None))
            if mm is None:
                raise InvalidInputError("radius must be two numbers: a translation [mm] and a rotation [deg]")
            c = level_of_radius(mm, deg)
            required: Any = {"radius_mm": float(mm), "radius_deg": float(deg), "level": c}
        else:
            c = spec.level
            if isinstance(c, bool) or not isinstance(c, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(c) or not 0 < c < 1:
                raise InvalidInputError(f"the required level must be a number in (0, 1), got {c!r}")
            c = float(c)
            required = {"level": c}
        if c < LEVEL_MIN:  # 1e-300: the proof's bounds divide by the level's square root and by itself
            raise InvalidInputError(f"the required level {c:g} is below {LEVEL_MIN:g} (a translation of "
                                    f"{1000 * math.sqrt(2 * LEVEL_MIN) * 1000:.2g} um): give a larger level or radius")
        if c > c_vis:
            top = _finite_limit(p_d, R_d, cam, rho_of, structure, limits, c_vis)
            raise InvalidInputError(f"the required level {_where(c)} is outside the image-limited level "
                                    f"{_where(c_vis)}: "
                                    f"beyond it a feature may leave the image or come nearer than {cam.z_min:g} m "
                                    f"({vis_binding} binds); the largest level with a finite local gamma within the "
                                    f"limits is {_where(top)}")
        r = rho_of(c)
        if not (math.isfinite(r.ratio) and r.e_bound < 1):
            top = _finite_limit(p_d, R_d, cam, rho_of, structure, limits, c)
            raise InvalidInputError(f"the proven bound of |n|/|e_e| is not finite at the level {_where(c)} (J may lose "
                                    f"its rank: |J0^+ (J - J0)| <= {r.e_bound:.3g}); the largest level with a finite "
                                    f"local gamma within the limits is {_where(top)}")
        out, info = _design_at(p_d, R_d, cam, c, rho_of, structure, limits)
        if out is None:
            if info["status"] not in ("infeasible", "infeasible_inaccurate"):
                from vfcert.certify.solver import status_error
                raise status_error(info["status"], "real-loop design")
            top = _finite_limit(p_d, R_d, cam, rho_of, structure, limits, c)
            raise InfeasibleLimitsError(
                f"real-loop design: no gains within the limits have a finite local gamma on the level {_where(c)} "
                f"(proven rho = {r.ratio:.4g} there); binds: {_binding_limits(p_d, r.ratio, structure, limits)}; the "
                f"largest level with one is {_where(top)}")
        binding = "required level"
    else:
        G = spec.target_gamma
        if isinstance(G, bool) or not isinstance(G, (int, float, np.integer, np.floating)) \
                or not math.isfinite(G) or not G > 0:
            raise InvalidInputError(f"the target gamma must be a finite positive number, got {G!r}")
        G = float(G)
        required = {"target_gamma": G}
        floor = least_gamma(p_d, 0.0, structure, limits)
        if not math.isfinite(floor):
            raise InfeasibleLimitsError(f"real-loop design: no gains within the limits have a finite local gamma at "
                                        f"any level; binds: {_binding_limits(p_d, 0.0, structure, limits)}")

        def ok(c):
            r = rho_of(c)
            if not (math.isfinite(r.ratio) and r.e_bound < 1):
                return None
            try:
                got, _ = _design_at(p_d, R_d, cam, c, rho_of, structure, limits)
            except SolverError:
                return None
            return got if got is not None and got[2]["local_gamma"] <= G else None
        if not ok(_LEVEL_FLOOR):
            raise InvalidInputError(f"--target-gamma {G:g} is below what any gains within the limits reach: the least "
                                    f"local gamma is {floor:.6g} (as the level shrinks to 0, Theorem 2's best gamma); "
                                    f"give G >= {floor * (1 + 1e-6):.6g}")
        c, out = largest_level(ok, _LEVEL_FLOOR, c_vis)
        binding = vis_binding if c >= c_vis else "gamma"
        info = out[3]
    Kc, Ke, rec, info, slacks = out
    rec = {"mode": mode, "required": required, "binding": binding, **rec}
    cert = certify_gains(Kc, Ke, p_d, R_d)
    return Design(certificate=cert, structure=structure, limits=limits, objective="local gamma of the real loop",
                  certificate_kind="theorem2", target_gamma=None, effort=effort(Kc, Ke, limits),
                  rate=float(np.linalg.eigvalsh(K(Kc, Ke, p_d))[-1]), limit_slacks=slacks, solver=info,
                  real_loop=rec)
