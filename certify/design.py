"""Gain design: the gains that certify the smallest gamma, or the least effort for a target.

The Theorem 2 design is one SDP, convex in ``(K_c, K_e, s)`` with ``s = 1 + 1/gamma^2``
(DESIGN §3).  It is compiled once per (structure, limits, objective) with the
reference position entering through a ``cp.Parameter`` holding ``B(p_d)``: the
product ``B^T K_c B`` is written ``B^T Y`` with the linear constraint
``Y = K_c B`` so that the problem stays DPP and repeated solves skip
recompilation.  The weighted-storage (``tight``) design alternates gain SDPs at
fixed storage weights with the weight SDP at fixed gains (DESIGN §4, in
:mod:`certify.codesign`), starting
from the Theorem 2 design, so it is never worse than that design tightened.

Every returned design is re-certified by :func:`certify.certify_gains` from the
gains alone; the solver's own gamma is never reported.

References
----------
.. [1] The paper, Theorem 2, eqs. (46)-(48).
"""

from dataclasses import asdict, dataclass, field
from functools import lru_cache
import math

import numpy as np

from .certificate import Certificate, certify_gains, classify_invariance, gamma_theorem2, round_up_verified
from .errors import (InfeasibleLimitsError, InvalidInputError, NotCertifiableError,
                     SolverError)
from .model import B, K, P, as_pose_position, s_from_gamma

__all__ = [
    "STRUCTURES", "OBJECTIVES", "CERTIFICATES",
    "Limits", "Design", "theorem2_lmi", "design", "check_limits", "verify_theorem2",
    "compiled_theorem2_problem", "solve_theorem2",
]

STRUCTURES = ("scalar", "diagonal", "block", "full")
OBJECTIVES = ("gamma", "effort")
CERTIFICATES = ("theorem2", "tight")
_LIMIT_RTOL = 1e-6


@dataclass(frozen=True)
class Limits:
    """Engineering limits on the gains.

    Attributes
    ----------
    kc_min, kc_max, ke_min, ke_max : float or None
        Eigenvalue bounds ``kc_min I <= K_c <= kc_max I`` (entry bounds for the
        scalar and diagonal structures); likewise for K_e.
    rate_max : float or None
        Closed-loop rate limit ``lambda_max(K) <= rate_max`` [1/s].
    budget : float or None
        Effort budget ``w_c tr(K_c) + w_e tr(K_e) <= budget``.
    budget_weights : (float, float)
        The weights ``(w_c, w_e)``, also the effort objective's.
    """

    kc_min: float = None
    kc_max: float = None
    ke_min: float = None
    ke_max: float = None
    rate_max: float = None
    budget: float = None
    budget_weights: tuple = (1.0, 1.0)

    def __post_init__(self):
        for name in ("kc_min", "kc_max", "ke_min", "ke_max", "rate_max", "budget"):
            v = getattr(self, name)
            if v is None:
                continue
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InvalidInputError(f"limit {name} must be a finite positive number, got {v!r}")
            object.__setattr__(self, name, float(v))
        w = tuple(float(x) for x in self.budget_weights)
        if len(w) != 2 or not all(math.isfinite(x) and x > 0 for x in w):
            raise InvalidInputError(f"budget_weights must be two positive numbers, got {self.budget_weights!r}")
        object.__setattr__(self, "budget_weights", w)
        for lo, hi in (("kc_min", "kc_max"), ("ke_min", "ke_max")):
            a, b = getattr(self, lo), getattr(self, hi)
            if a is not None and b is not None and a > b:
                raise InvalidInputError(f"limits are contradictory: {lo} = {a:g} > {hi} = {b:g}")

    def to_dict(self):
        d = asdict(self)
        d["budget_weights"] = list(self.budget_weights)
        return d

    @classmethod
    def from_dict(cls, d):
        d = dict(d or {})
        if "budget_weights" in d:
            d["budget_weights"] = tuple(d["budget_weights"])
        return cls(**d)

    def without(self, name):
        """These limits with one of them dropped (for diagnosing infeasibility)."""
        d = asdict(self)
        d[name] = None
        return Limits(**d)

    def active(self):
        return [n for n in ("kc_min", "kc_max", "ke_min", "ke_max", "rate_max", "budget")
                if getattr(self, n) is not None]


@dataclass(frozen=True, eq=False)
class Design:
    """A designed, verified gain set and how it was obtained."""

    certificate: Certificate
    structure: str
    limits: Limits
    objective: str
    certificate_kind: str
    target_gamma: float
    effort: float
    rate: float
    limit_slacks: dict
    solver: dict
    iterations: int = 1
    history: tuple = field(default_factory=tuple)

    @property
    def gamma(self):
        """The verified gamma of the requested certificate kind."""
        c = self.certificate
        return c.gamma_tight if self.certificate_kind == "tight" else c.gamma_theorem2


# --- builders -------------------------------------------------------------------

def _gain_variables(structure):
    """cvxpy expressions of K_c and K_e for a gain structure, with their free variables.

    Returns ``(variables, K_c, K_e)`` where ``variables = {"c": [...], "e": [...]}``
    lists the free parameters of each gain (each appears once, so bounds on them
    are not repeated: repeated constraints make the SDP degenerate).
    """
    import cvxpy as cp
    I3, Z3 = np.eye(3), np.zeros((3, 3))
    if structure == "scalar":
        kc, ke = cp.Variable(name="k_c"), cp.Variable(name="k_e")
        return {"c": [kc], "e": [ke]}, kc * np.eye(6), ke * np.eye(6)
    if structure not in STRUCTURES:
        raise InvalidInputError(f"unknown structure {structure!r}; choose one of {', '.join(STRUCTURES)}")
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


def _bound_constraints(free, lo, hi):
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
    """Constraints of the engineering limits on the gains (shared by every design SDP)."""
    cons = _bound_constraints(gains["c"], limits.kc_min, limits.kc_max)
    cons += _bound_constraints(gains["e"], limits.ke_min, limits.ke_max)
    if limits.rate_max is not None:
        cons.append(limits.rate_max * np.eye(12) - 0.5 * (K_expr + K_expr.T) >> 0)
    if limits.budget is not None:
        cons.append(effort <= limits.budget)
    return cons


def _closed_loop_K(A, K_e):
    """``K`` at R_bar = I from ``A = B^T K_c B`` (exact for admissible K_e, DESIGN §3)."""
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
    gains, Kc, Ke = _gain_variables(structure)
    s = cp.Variable(name="s")
    Y = cp.Variable((6, 6), name="Y")  # Y = K_c B keeps B^T K_c B DPP
    A = B_param.T @ Y
    A = 0.5 * (A + A.T)
    Kmat = _closed_loop_K(A, Ke)
    P = cp.bmat([[A + Ke - 0.5 * np.eye(6), -Ke], [-Ke, Ke - 0.5 * s * np.eye(6)]])
    wc, we = limits.budget_weights
    effort = wc * cp.trace(Kc) + we * cp.trace(Ke)
    # s >= 1: below it no finite gamma exists, and with it infeasible limits are
    # detected as such instead of driving s to -inf
    cons = [Y == Kc @ B_param, 0.5 * (P + P.T) >> 0, s >= 1]
    cons += limit_constraints(gains, Kmat, effort, limits)
    return {"K_c": Kc, "K_e": Ke, "K": Kmat, "s": s, "effort": effort, "gains": gains}, cons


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
    """The cached :class:`certify.dpp.PoseSolver` of a compiled design problem."""
    from .dpp import PoseSolver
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


# --- verification of a solver's gains -------------------------------------------

def _clip_eigs(G, lo, hi):
    w, V = np.linalg.eigh(G)
    out = (V * np.clip(w, lo, hi)) @ V.T
    return 0.5 * (out + out.T)


def _tidy(Kc, Ke, structure, limits):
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


def check_limits(K_c, K_e, p_d, limits, rtol=_LIMIT_RTOL):
    """Slack of every active limit at the given gains (>= 0 when it holds).

    Raises
    ------
    SolverError
        When a limit is violated by more than ``rtol`` relative.
    """
    lc, le = np.linalg.eigvalsh(K_c), np.linalg.eigvalsh(K_e)
    Kmat = K(K_c, K_e, p_d)
    wc, we = limits.budget_weights
    measured = {"kc_min": (lc[0], limits.kc_min, +1), "kc_max": (lc[-1], limits.kc_max, -1),
                "ke_min": (le[0], limits.ke_min, +1), "ke_max": (le[-1], limits.ke_max, -1),
                "rate_max": (np.linalg.eigvalsh(Kmat)[-1], limits.rate_max, -1),
                "budget": (wc * np.trace(K_c) + we * np.trace(K_e), limits.budget, -1)}
    slacks = {}
    for name, (value, bound, sign) in measured.items():
        if bound is None:
            continue
        slack = sign * (value - bound)
        if slack < -rtol * max(1.0, abs(bound)):
            raise SolverError(f"the solver's gains violate {name}: {value:.9g} against {bound:.9g}")
        slacks[name] = float(slack)
    return slacks


def verify_theorem2(K_c, K_e, p_d):
    """Closed-form gamma of Theorem 2, rounded up until ``P`` passes its eigenvalue check.

    Returns ``(gamma, margin)``.
    """
    kind, Ke_cert = classify_invariance(K_e)
    g = gamma_theorem2(K_c, Ke_cert, p_d)
    return round_up_verified(g, lambda x: P(K_c, Ke_cert, p_d, x))


def _effort(K_c, K_e, limits):
    wc, we = limits.budget_weights
    return float(wc * np.trace(K_c) + we * np.trace(K_e))


def _diagnose(p_d, structure, limits, what):
    """Name the limits whose removal restores a finite gamma (re-solves without each)."""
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


def _verified_design(Kc, Ke, p_d, R_d, structure, limits, objective, kind, target, info,
                     iterations=1, history=()):
    Kc, Ke = _tidy(Kc, Ke, structure, limits)
    slacks = check_limits(Kc, Ke, p_d, limits)
    cert = certify_gains(Kc, Ke, p_d, R_d)
    gamma = cert.gamma_tight if kind == "tight" else cert.gamma_theorem2
    if target is not None and gamma > target:
        raise SolverError(f"the designed gains certify gamma = {gamma:.10g}, above the target "
                          f"{target:.10g}; nothing certified")
    return Design(certificate=cert, structure=structure, limits=limits, objective=objective,
                  certificate_kind=kind, target_gamma=target, effort=_effort(Kc, Ke, limits),
                  rate=float(np.linalg.eigvalsh(K(Kc, Ke, p_d))[-1]), limit_slacks=slacks,
                  solver=info, iterations=iterations, history=tuple(history))


def _theorem2_design(p_d, R_d, structure, limits, objective, target):
    try:
        Kc, Ke, s, info = solve_theorem2(p_d, structure, limits, objective, target)
    except InfeasibleLimitsError:
        if objective == "effort":
            try:
                best = _theorem2_design(p_d, R_d, structure, limits, "gamma", None)
                raise InfeasibleLimitsError(
                    f"no gains within the limits certify gamma <= {target:g}: the best "
                    f"Theorem 2 gamma under them is {best.gamma:.6g}") from None
            except NotCertifiableError:
                pass
        raise _diagnose(p_d, structure, limits, "theorem2 design") from None
    if objective == "gamma" and s <= 1.0:
        raise _diagnose(p_d, structure, limits, "theorem2 design")
    try:
        return _verified_design(Kc, Ke, p_d, R_d, structure, limits, objective, "theorem2",
                                target, info)
    except NotCertifiableError as exc:
        raise _diagnose(p_d, structure, limits, f"theorem2 design ({exc})") from None


def design(p_d, structure="scalar", limits=None, objective="gamma", target_gamma=None,
           certificate="theorem2", R_d=None):
    """Design gains that certify the smallest gamma, or the least effort for a target gamma.

    Parameters
    ----------
    p_d : array_like, shape (3,)
        Reference position, z > 0.
    structure : {"scalar", "diagonal", "block", "full"}
        ``scalar``: ``k_c I6, k_e I6``; ``diagonal``: six entries each, K_e's rotation
        entries tied; ``block``: ``K_c = diag(SPD3, SPD3)``, ``K_e = diag(SPD3, k I3)``;
        ``full``: K_c SPD 6x6, K_e as in ``block``.
    limits : Limits
    objective : {"gamma", "effort"}
        Minimise gamma, or minimise ``w_c tr K_c + w_e tr K_e`` subject to
        ``gamma <= target_gamma``.
    certificate : {"theorem2", "tight"}
        Which certificate the design optimises (``tight``: alternating SDPs).
    R_d : array_like, shape (3, 3), optional

    Returns
    -------
    Design
        With a :class:`certify.Certificate` re-derived from the gains alone.

    Raises
    ------
    InvalidInputError, InfeasibleLimitsError, SolverError

    References
    ----------
    Theorem 2, eq. (48); DESIGN §3-4.
    """
    p_d = as_pose_position(p_d)
    limits = Limits() if limits is None else limits
    if structure not in STRUCTURES:
        raise InvalidInputError(f"unknown structure {structure!r}; choose one of {', '.join(STRUCTURES)}")
    if objective not in OBJECTIVES:
        raise InvalidInputError(f"unknown objective {objective!r}; choose gamma or effort")
    if certificate not in CERTIFICATES:
        raise InvalidInputError(f"unknown certificate {certificate!r}; choose theorem2 or tight")
    if objective == "effort":
        if target_gamma is None or not math.isfinite(target_gamma) or target_gamma <= 0:
            raise InvalidInputError("objective 'effort' needs a finite positive target gamma")
    elif target_gamma is not None:
        raise InvalidInputError("a target gamma goes with objective 'effort'")
    if certificate == "tight":
        from .codesign import tight_design
        return tight_design(p_d, R_d, structure, limits, objective, target_gamma)
    return _theorem2_design(p_d, R_d, structure, limits, objective, target_gamma)
