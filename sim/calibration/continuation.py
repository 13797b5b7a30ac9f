"""The equilibrium the loop reaches: followed from the reference along the ray of a calibration error.

Newton's method from the reference pose solves the equilibrium's equations for one calibration
error, but on a large error it can land on a distant solution the loop never comes near
(861 mm and 110 deg away on a +-5 % / +-5 mm box). The equilibrium that matters is the one
**continued** from exact calibration: for the error ``(eps, delta)`` follow ``t (eps, delta)``
from ``t = 0`` (the reference, exactly) to ``t = 1``, each Newton solve started from the last
equilibrium (a secant predictor), with the step halved whenever Newton fails or lands farther
from the prediction than the step allows. Where the step collapses the continued equilibrium
**ceases to exist** (a fold: it meets another branch and both vanish); beyond that the loop
has no equilibrium near where it was.

With gains, the continued equilibrium's growth rate is followed too (the eigenvalues of the
closed loop's Jacobian, and the frame map's spectral radius with a camera): the first ``t``
where it turns positive is bracketed and bisected. This is sampled along one ray: exact at
every point evaluated (Newton to 1e-13, eigenvalues), not a proof between them.

References
----------
.. [1] The paper, eqs. (32), (46); docs/theory.rst *Calibration errors*.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from vfcert.sim.calibration.equilibrium import Equilibrium, biased_equilibrium

from vfcert.errors import InvalidInputError, NotCertifiableError
from vfcert.lie import exp, log

__all__ = ["ContinuedRay", "continue_equilibrium", "pose_distance"]

_MIN_STEP = 2.0 ** -14   # a step below this (of t) ends the branch: the equilibrium ceases to exist
_MAX_STEP = 0.125


def pose_distance(a: Equilibrium, b: Equilibrium) -> tuple[float, float]:
    """``(mm, deg)`` between the true poses of two equilibria."""
    return (float(1e3 * np.linalg.norm(a.p - b.p)), float(np.degrees(np.linalg.norm(log(a.R @ b.R.T)))))


@dataclass(frozen=True)
class ContinuedRay:
    """The equilibrium continued from the reference along ``t (eps, delta)``, ``0 <= t <= t_end``.

    Attributes
    ----------
    t_end : float
        How far along the ray it was followed: 1 when it reaches the error itself; less when the
        continued equilibrium ceases to exist there (``exists`` False) or turns unstable there.
    exists : bool
        The continued equilibrium exists up to ``t_end`` (False: it ends at ``t_end``, a fold).
    equilibrium : Equilibrium | None
        The continued equilibrium at ``t_end`` (the last one found, when it ceases to exist).
    unstable_at : float | None
        The first t (bisected to ``tol``) at which the continued equilibrium is unstable (gains
        given), None if it stays stable up to ``t_end``.
    unstable_record : dict | None
        The growth-rate record there (the continued equilibrium, its eigenvalue, spectral radius).
    steps : int
        Newton solves spent.
    """

    t_end: float
    exists: bool
    equilibrium: Equilibrium | None
    unstable_at: float | None
    unstable_record: dict | None
    steps: int


def _solve(p_d, R_d, po, focal_error, layout_error, start, max_step):
    try:
        return biased_equilibrium(p_d, R_d, po, focal_error, layout_error, start=start, max_step=max_step)
    except (NotCertifiableError, InvalidInputError):
        return None


def continue_equilibrium(p_d, R_d, features, focal_error, layout_error, growth=None, t_max=1.0, tol=1e-3):
    """Follow the equilibrium from the reference along ``t (focal_error, layout_error)``, ``0 <= t <= t_max``.

    Parameters
    ----------
    p_d : array_like, shape (3,)
    R_d : array_like, shape (3, 3) | None
    features : ndarray, shape (n, 3)
    focal_error : float
    layout_error : ndarray, shape (n, 3)
    growth : callable | None
        ``growth(t, eq) -> record`` with ``record["unstable"]`` (bool): the stability of the
        continued equilibrium ``eq`` at ``t``; with it the ray stops at the first unstable t.
    t_max : float
        Follow the ray up to this multiple of the error.
    tol : float
        Relative accuracy of the first unstable t.

    Returns
    -------
    ContinuedRay
    """
    p_d = np.asarray(p_d, float)
    R_d = np.eye(3) if R_d is None else np.asarray(R_d, float)
    po = np.asarray(features, float)
    lay = np.zeros(po.shape) if layout_error is None else np.asarray(layout_error, float).reshape(po.shape)
    eps = float(focal_error)
    steps = 0

    def at(t, start, limit):
        nonlocal steps
        steps += 1
        return _solve(p_d, R_d, po, t * eps, t * lay, start, limit)

    t, eq = 0.0, at(0.0, None, 10.0)
    prev = None  # (t, eq) before the last, for the secant predictor
    h = min(_MAX_STEP, t_max)
    last_stable = 0.0
    while t < t_max:
        h = min(h, t_max - t)
        if prev is not None and t > prev[0]:
            w = h / (t - prev[0])
            p_pred = eq.p + w * (eq.p - prev[1].p)
            R_pred = exp(w * log(eq.R @ prev[1].R.T)) @ eq.R
        else:
            p_pred, R_pred = eq.p, eq.R
        # a step may move the pose by a few times the last step's move, never across to another branch
        moved = 0.0 if prev is None else _move(eq, prev[1])
        limit = max(0.05, 4.0 * moved * h / max(t - (prev[0] if prev else 0.0), 1e-300))
        nxt = at(t + h, (p_pred, R_pred), limit)
        ok = nxt is not None and _move(nxt, (p_pred, R_pred)) <= limit
        if not ok:
            h /= 2
            if h < _MIN_STEP:
                return ContinuedRay(t, False, eq, None, None, steps)
            continue
        if growth is not None:
            rec = growth(t + h, nxt)
            if rec["unstable"]:
                return _bisect(at, growth, last_stable, eq, t + h, nxt, rec, tol, steps_of=lambda: steps)
            last_stable = t + h
        prev, t, eq = (t, eq), t + h, nxt
        h = min(2 * h, _MAX_STEP)
    return ContinuedRay(t, True, eq, None, None, steps)


def _move(a, b):
    """``|p_a - p_b| + |log(R_a R_b^T)|`` (m + rad) of two equilibria (or an equilibrium and a ``(p, R)``)."""
    pb, Rb = (b.p, b.R) if isinstance(b, Equilibrium) else b
    return float(np.linalg.norm(a.p - pb) + np.linalg.norm(log(a.R @ Rb.T)))


def _bisect(at, growth, t_lo, eq_lo, t_hi, eq_hi, rec_hi, tol, steps_of):
    """The first unstable t between a stable ``t_lo`` and an unstable ``t_hi``, each solve from the stable side."""
    while t_hi - t_lo > tol * t_hi:
        mid = 0.5 * (t_lo + t_hi)
        limit = 2 * _move(eq_lo, eq_hi) + 1e-6
        eq = at(mid, (eq_lo.p, eq_lo.R), limit)
        if eq is None or _move(eq, eq_lo) > limit:
            break  # no equilibrium between the two near the branch: t_hi stands (its own equilibrium is continued)
        rec = growth(mid, eq)
        if rec["unstable"]:
            t_hi, eq_hi, rec_hi = mid, eq, rec
        else:
            t_lo, eq_lo = mid, eq
    return ContinuedRay(t_hi, True, eq_hi, t_hi, rec_hi, steps_of())
