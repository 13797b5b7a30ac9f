"""Engineering limits on the gains, and the check of a gain set against them.

References
----------
.. [1] The paper, eq. (47) for the closed-loop matrix K whose largest eigenvalue
   the rate limit bounds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from vfcert.errors import InvalidInputError, SolverError
from vfcert.validate import as_limit, as_positive
from vfcert.certify.model import K

__all__ = ["Limits", "check_limits", "effort", "LIMIT_NAMES"]

LIMIT_NAMES = ("kc_min", "kc_max", "ke_min", "ke_max", "rate_max", "budget")
_LIMIT_RTOL = 1e-6


@dataclass(frozen=True)
class Limits:
    """Engineering limits on the gains.

    Attributes
    ----------
    kc_min, kc_max, ke_min, ke_max : float | None
        Eigenvalue bounds ``kc_min I <= K_c <= kc_max I`` (entry bounds for the
        scalar and diagonal structures); likewise for K_e.
    rate_max : float | None
        Closed-loop rate limit ``lambda_max(K) <= rate_max`` [1/s].
    budget : float | None
        Effort budget ``w_c tr(K_c) + w_e tr(K_e) <= budget``.
    budget_weights : (float, float)
        The weights ``(w_c, w_e)``, also the effort objective's.
    """

    kc_min: float | None = None
    kc_max: float | None = None
    ke_min: float | None = None
    ke_max: float | None = None
    rate_max: float | None = None
    budget: float | None = None
    budget_weights: tuple = (1.0, 1.0)

    def __post_init__(self):
        for name in LIMIT_NAMES:
            object.__setattr__(self, name, as_limit(getattr(self, name), f"limit {name}"))
        try:
            w = tuple(as_positive(x, "budget_weights") for x in self.budget_weights)
        except TypeError:
            w = ()
        if len(w) != 2:
            raise InvalidInputError(f"budget_weights must be two positive numbers, got {self.budget_weights!r}")
        object.__setattr__(self, "budget_weights", w)
        for lo, hi in (("kc_min", "kc_max"), ("ke_min", "ke_max")):
            a, b = getattr(self, lo), getattr(self, hi)
            if a is not None and b is not None and a > b:
                raise InvalidInputError(f"limits are contradictory: {lo} = {a:g} > {hi} = {b:g}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["budget_weights"] = list(self.budget_weights)
        return d

    @classmethod
    def from_dict(cls, d: dict | None) -> Limits:
        """Limits from :meth:`to_dict`'s form; unknown or malformed fields are refused.

        Parameters
        ----------
        d : dict | None
            Named limits, as :meth:`to_dict` gives; None for no limits.
        """
        if d is None:
            return cls()
        if not isinstance(d, dict):
            raise InvalidInputError(f"limits must be an object of named limits, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InvalidInputError(f"unknown limit(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        d = dict(d)
        if "budget_weights" in d:
            if not isinstance(d["budget_weights"], (list, tuple)):
                raise InvalidInputError("limit budget_weights must be a list of two numbers")
            d["budget_weights"] = tuple(d["budget_weights"])
        return cls(**d)

    def without(self, name: str) -> Limits:
        """These limits with one of them dropped (for diagnosing infeasibility).

        Parameters
        ----------
        name : str
            One of the attribute names, ``"kc_max"`` for instance.
        """
        d = asdict(self)
        d[name] = None
        return Limits(**d)

    def capped_rate(self, bound: float) -> Limits:
        """These limits with ``rate_max`` at most ``bound`` (a camera's rate bound).

        Parameters
        ----------
        bound : float
            [1/s].
        """
        rate = bound if self.rate_max is None else min(bound, self.rate_max)
        return Limits(**{**self.to_dict(), "rate_max": rate, "budget_weights": self.budget_weights})

    def active(self) -> list[str]:
        return [n for n in LIMIT_NAMES if getattr(self, n) is not None]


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
            raise SolverError(f"the gains violate {name}: {value:.9g} against {bound:.9g}")
        slacks[name] = float(slack)
    return slacks


def effort(K_c, K_e, limits):
    """``w_c tr K_c + w_e tr K_e`` with the limits' weights (the effort a budget bounds)."""
    wc, we = limits.budget_weights
    return float(wc * np.trace(K_c) + we * np.trace(K_e))
