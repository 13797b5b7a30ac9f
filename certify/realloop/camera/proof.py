"""A proven region of attraction of the real loop on a camera: frame rate F, latency d frames, inputs held.

The loop is the one :func:`vfcert.sim.loop.simulate_arrays` runs with a frame rate
(:mod:`vfcert.certify.realloop.camera.frame_map`): the image at ``t_k = k h``, the inputs of (46) from the
image of frame ``k - d`` held over ``[t_k, t_{k+1})``, exact flows between frames, zero inputs
until the first image comes through. The proof (docs/theory.rst *The real loop on a camera*):

1. **frame level** ``c_f``: at every frame instant ``V <= c_f``. There, ``|n| <= rho(c_f) |e_e|`` with the
   continuous proof's proven bound (:func:`vfcert.certify.realloop.proof.n_ratio_bound`), and the
   held inputs are bounded (:func:`vfcert.certify.realloop.camera.bounds.input_maxima`);
2. **one frame**: the storage ``W = V + zeta^T P zeta`` of :mod:`vfcert.certify.realloop.camera.storage`
   decreases by at least ``DELTA |zeta|^2``, by an LMI solved by Clarabel and re-checked by
   eigenvalues, with the flow's remainder bounded in closed form
   (:mod:`vfcert.certify.realloop.camera.bounds`);
3. **from rest**: the queue starts at zero, so ``W(0) = V(0)``; ``W >= (1 - 2 theta) V`` keeps every
   later frame in ``{V <= W(0) / (1 - 2 theta)}``: the proven level is ``c = c_f (1 - 2 theta)``;
4. **between frames**: ``V(tau) - V_k = f(tau) + R_V(tau)`` with f a convex quadratic in tau, so
   ``V(tau) <= max(V_k, V_{k+1}) + mu |a|^2 <= c_f + mu a_max^2 =: c_b``; ``c_b`` must be at or below
   the visibility level (every true and estimated feature in the image and deeper than ``z_min``),
   and J keeps its rank on ``{V <= c_b}``;
5. **convergence**: W decreases by ``DELTA |zeta_k|^2`` a frame, so ``zeta_k -> 0``, and with 4, ``e(t) -> 0``.

Below ``F_min`` (the linearised sampled loop unstable, :func:`vfcert.certify.sampled.hybrid.min_frame_rate`)
there is no region: the nonlinear loop is locally unstable there.

References
----------
.. [1] The paper, eqs. (32), (41), (42), (46), (47); docs/theory.rst *The real loop on a camera*.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
from vfcert.certify.realloop.camera.bounds import frame_bounds
from vfcert.certify.realloop.camera.storage import DELTA, lifted_matrices, solve_storage
from vfcert.certify.realloop.proof import n_ratio_bound
from vfcert.certify.sampled.hybrid import delay_constant

__all__ = ["COARSE_SEARCH", "UNSTABLE", "CameraProof", "between_level", "camera_proof"]

UNSTABLE = "no region: the loop is not stable at this frame rate"
"""The verdict below F_min (the linearised sampled loop is unstable, so the real loop is locally unstable)."""
_BISECTIONS = 6  # the frame level to 2 % (a bracket of 4 halved six times in log)
_FLOOR = 1e-10  # the search for a frame level goes no lower
COARSE_SEARCH = {"bisections": 1, "below": (1.25, 3.2, 1e4), "tolerances": (1e-8,)}
"""A cheaper search (the report's): below a failing first level, 1/1.25 of it first (a camera with latency
holds most of the continuous level), then a quarter, then far below; the frame level to 12 % (a bracket of
1.25 halved once in log; 4 % from a wider one); each storage LMI solved once, at Clarabel's default tolerance
(a level whose solve is not OPTIMAL there counts as failing). Three solves where the default search takes
eight, for the 30 Hz design at d = 1. The level it finds may be lower than the default search's; it is proven
the same way (only an OPTIMAL storage that passes the eigenvalue check)."""


@dataclass(frozen=True)
class CameraProof:
    """The proven region of attraction of the camera loop, from the simulator's start (held inputs zero).

    Attributes
    ----------
    frame_rate : float
        F [Hz].
    delay : int
        d [frames].
    level : float
        The proven level c of Theorem 2's storage: every start from rest with ``V(0) <= c`` stays in view and
        converges (0: none; see ``reason``).
    frame_level : float
        ``c_f``: every frame instant stays in ``{V <= c_f}``.
    between_level : float
        ``c_b``: every instant between frames stays in ``{V <= c_b}`` (at or below the visibility level).
    binding : str
        What stops the level from growing: ``"n"`` (the LMI with the bound of n), ``"image"``, ``"depth"``
        or ``"rank"``, or ``"unstable"``.
    f_min : float
        The slowest frame rate of a stable linearised loop [Hz].
    storage : dict
        The storage and multipliers (every number the eigenvalue check needs), None without a region.
    reason : str or None
        Why there is no region.
    seconds : float
        Time the proof took [s].
    tried : list of dict
        The frame levels tried, each with the level it proved or what failed there.
    """

    frame_rate: float
    delay: int
    level: float
    frame_level: float
    between_level: float
    binding: str
    f_min: float
    storage: dict | None = None
    reason: str | None = None
    seconds: float = 0.0
    tried: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def between_level(c_f, bounds, rho, mats):
    """``c_b = c_f + mu a_max^2``: the bound of V between frames (module docstring, 4).

    ``a_max = h (|K| + |N| rho) sqrt(2 c_f)`` bounds the displacement applied in a frame.
    """
    a_max = bounds.h * (np.linalg.norm(mats["K"], 2) + np.linalg.norm(mats["N"], 2) * rho) * math.sqrt(2 * c_f)
    return c_f + bounds.mu * float(a_max) ** 2 * (1 + 1e-9)


def _try(c_f, ctx):
    """The proof at the frame level c_f: ``(level or None, what failed, record)``."""
    K_c, K_e, p_d, R_d, po, derivs, c_vis, vis_binding, mats, h, tolerances = ctx
    b = n_ratio_bound(c_f, p_d, R_d, po, derivs)
    if not (math.isfinite(b.ratio) and b.e_bound < 1):
        return None, "rank" if not b.e_bound < 1 else "depth", None
    fb = frame_bounds(K_c, K_e, p_d, R_d, c_f, b.ratio, h)
    c_b = between_level(c_f, fb, b.ratio, mats)
    if c_b > c_vis:
        return None, vis_binding, None
    if not n_ratio_bound(c_b, p_d, R_d, po, derivs).e_bound < 1:
        return None, "rank", None
    sol = solve_storage(mats, b.ratio, fb, tolerances)
    if sol is None:
        return None, "n", None
    rec = {**sol, "rho": b.ratio, "frame_level": c_f, "between_level": c_b, "bounds": fb.to_dict(),
           "delta": DELTA, "h": h, "delay": mats["delay"], "n_bound": b.to_dict()}
    return c_f * (1 - 2 * sol["theta"]), None, rec


def camera_proof(K_c, K_e, p_d, R_d, features, frame_rate, delay, c_vis, vis_binding, derivs=None,
                 c_hint=None, progress=None, bisections=_BISECTIONS, below=(4.0, 1e4),
                 tolerances=None) -> CameraProof:
    """Prove a region of attraction of the camera loop (module docstring): the largest level found.

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    p_d : ndarray, shape (3,)
    R_d : ndarray, shape (3, 3)
    features : ndarray, shape (n, 3)
    frame_rate : float
        F [Hz].
    delay : int
        d, whole frames.
    c_vis : float
        The visibility level (:func:`vfcert.certify.realloop.proof.visibility_level`) and what binds it.
    vis_binding : str
    derivs : optional
        The reference's cached derivatives (``vfcert.certify.realloop.proof._jacobian_derivatives``).
    c_hint : float, optional
        Where to start the search (the continuous proven level).
    progress : callable, optional
        Called with a line of text per level tried.
    bisections : int
        Halvings (in log) of the bracket around the largest frame level (default 6: to 2 %).
    below : sequence of float
        Below a failing level, the next one tried is this many times lower, in turn, until one holds
        (default a quarter of the first, then 1e-4 of that); a bracket after the first one is bisected three
        times more.
    tolerances : sequence of float, optional
        Clarabel's tolerances for each storage LMI (default all of
        ``vfcert.certify.solver.SOLVER_TOLERANCES``). :data:`COARSE_SEARCH` holds the report's
        cheaper choice of these three.

    Returns
    -------
    CameraProof
    """
    t0 = time.perf_counter()
    K_c, K_e = np.asarray(K_c, float), np.asarray(K_e, float)
    p_d, R_d = np.asarray(p_d, float), np.asarray(R_d, float)
    h = 1.0 / float(frame_rate)
    d = int(delay)
    mats = lifted_matrices(K_c, K_e, p_d, R_d, h, d)
    lam_max = float(np.linalg.eigvalsh(mats["K"])[-1])
    f_min = lam_max / delay_constant(d)
    if not h * lam_max < delay_constant(d):
        return CameraProof(float(frame_rate), d, 0.0, 0.0, 0.0, "unstable", f_min, None, UNSTABLE,
                           time.perf_counter() - t0)
    ctx = (K_c, K_e, p_d, R_d, np.asarray(features, float), derivs, c_vis, vis_binding,
           mats, h, tolerances)
    tried = []
    best: tuple[float, dict | None] = (0.0, None)

    def attempt(c):
        nonlocal best
        lvl, why, rec = _try(c, ctx)
        tried.append({"frame_level": c, "level": lvl, "fails": why})
        if progress is not None:
            progress(f"camera proof: frame level {c:.4g}: " + (f"level {lvl:.4g}" if lvl else f"fails ({why})"))
        if lvl is not None and lvl > best[0]:
            best = (lvl, rec)
        return lvl is not None, why
    cap = min(c_vis, 0.999)
    hi = min(cap, c_hint) if c_hint else cap
    ok, why_hi = attempt(hi)
    if ok and hi < cap:  # the continuous level holds on the camera too: look above it
        ok_cap, why_cap = attempt(cap)
        if ok_cap:
            hi = cap
        else:
            lo, hi, why_hi = hi, cap, why_cap
    if ok and hi == cap:
        lo = None
        binding = vis_binding
    elif not ok:
        lo, steps = None, bisections
        for f in below:  # a quarter below, then far below: a level at all?
            c = max(hi / f, _FLOOR)
            good, _ = attempt(c)
            if good:
                lo = c
                break
            hi = c
            steps = bisections + 3  # the wider bracket, to about the same precision
        if lo is None:
            return CameraProof(float(frame_rate), d, 0.0, 0.0, 0.0, why_hi or "n", f_min, None,
                               f"the storage LMI has no solution at any level tried (down to {hi:.3g})",
                               time.perf_counter() - t0, tried)
    if lo is not None:
        for _ in range(steps if not ok else bisections):
            mid = math.sqrt(lo * hi)
            good, why = attempt(mid)
            if good:
                lo = mid
            else:
                hi, why_hi = mid, why
        binding = why_hi or "n"
    level, rec = best
    assert rec is not None  # a level held above: the bracket's low end was a success
    return CameraProof(float(frame_rate), d, level, rec["frame_level"], rec["between_level"], binding, f_min, rec,
                       None, time.perf_counter() - t0, tried)
