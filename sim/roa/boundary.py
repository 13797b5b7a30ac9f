"""The simulator against a certified region of attraction: runs from its boundary, and how far out the loop still converges.

Runs start on the boundary ``V = c`` of the proven level (seeded random directions of the four
lengths of :mod:`vfcert.sim.roa.sampled`, plus the worst point found for n), with the target at
rest and the reference at p_d, in the real nonlinear loop with the certified camera's image.
Each run is counted as converged when it ends with ``V <= 1e-3 V(0)`` without a stop. Along a
few directions the start is scaled outwards until the loop no longer converges: the ratio of
that distance to the boundary's is the gap between the proven and the true basin in that
direction (a lower bound of the true ratio when every scale tried converged).

References
----------
.. [1] The paper, Section 6; docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math

import numpy as np

from vfcert.lie import exp
from vfcert.sim.api import simulate_batch
from vfcert.sim.loop import LoopConfig
from vfcert.sim.roa.sampled import errors_to_lengths, lengths_to_errors
from vfcert.sim.scenarios import StaticScenario

__all__ = ["boundary_errors", "initial_state", "simulate_boundary", "SCALES"]

SCALES = tuple(1.5 ** k for k in range(18))
"""Distance factors tried outwards of the proven boundary, per direction."""
_CHUNK = 16


def boundary_errors(c, N, seed=0, worst=None):
    """N errors on the boundary ``V = c``: the worst point (scaled onto it) first, then seeded random directions."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(N, 12))
    if worst is not None and N:
        x[0] = errors_to_lengths(*(np.asarray(w, float) for w in worst))
    x /= np.linalg.norm(x, axis=1)[:, None]
    return x * math.sqrt(2 * c)


def initial_state(errors, p_d, R_d):
    """The simulator's initial state for errors ``(p_ec, w_ec, p_ee, w_ee)`` with the target at rest (static scenario)."""
    p_ec, w_ec, p_ee, w_ee = errors
    R_bar = exp(w_ec) @ R_d
    p_bar = p_d + p_ec
    R = R_bar @ exp(w_ee)
    p = p_bar + p_ee
    p_o, R_o, _ = StaticScenario().state(0.0)
    R_wc = R_o @ np.swapaxes(R, -1, -2)
    p_wc = p_o - np.einsum("nij,nj->ni", R_wc, p)
    return {"R_wc": R_wc, "p_wc": p_wc, "R_bar": R_bar, "p_bar": p_bar}


def _runs(result, lengths, duration, step, progress=False):
    """Simulate each row of lengths: (converged, max V, V non-increasing, V0) per row."""
    Kc, Ke = np.asarray(result.K_c), np.asarray(result.K_e)
    p_d = np.asarray(result.p_d, float)
    R_d = np.eye(3) if getattr(result, "R_d", None) is None else np.asarray(result.R_d, float)
    cam = result.camera
    cfg = LoopConfig(step=step, focal_length=cam["focal_length"], features=np.asarray(cam["features"], float),
                     image_size=tuple(cam["image_size"]) if cam["image_size"] else None)
    out = []
    for a in range(0, len(lengths), _CHUNK):
        x = lengths[a:a + _CHUNK]
        init = initial_state(lengths_to_errors(x), p_d, R_d)
        n = x.shape[0]
        runs = simulate_batch(np.broadcast_to(Kc, (n, 6, 6)), np.broadcast_to(Ke, (n, 6, 6)), p_d,
                              StaticScenario(duration=duration), cfg, R_d, init, progress=progress)
        for r in runs:
            V = r.series["storage"].sum(1)
            V0 = float(V[0])
            conv = r.status == "ok" and float(V[-1]) <= 1e-3 * V0
            dec = bool(np.all(np.diff(V) <= 1e-9 * V0 + 1e-15))
            out.append((conv, float(V.max()), dec, V0, r))
    return out


def simulate_boundary(result, N=16, seed=0, directions=4, duration=None, step=2e-3, slice_points=8,
                      progress=False):
    """Run the real loop from the proven level's boundary, and outwards along a few directions.

    Parameters
    ----------
    result : RegionOfAttraction
        A certified region (``level_proven > 0``).
    N : int
        Runs from the boundary (the worst point for n first).
    seed : int
        Seed of the directions.
    directions : int
        Directions (the first ones of the boundary's) scaled outwards by :data:`SCALES`.
    duration : float, optional
        Seconds a run (default ``10 / lambda_min`` of the closed loop's K, from 8 to 60 s).
    step : float
        Integration step [s].
    slice_points : int
        Runs from each of the two levels in the figure's plane.
    progress : bool
        A progress bar per batch of runs.

    Returns
    -------
    dict
        ``runs, converged, max_V, level, decreasing, factors, factor_bounded``, and ``slices``:
        for the figure, runs from eight points of the proven and of the sampled level in the
        plane of the estimate's x translation and its rotation about y (the target's tilt).
    """
    from vfcert.certify.model import K as K_of
    c = result.level_proven
    if not c > 0:
        return {"runs": 0, "converged": 0, "max_V": 0.0, "level": c, "decreasing": 0, "factors": [],
                "factor_bounded": [], "trajectories": []}
    if duration is None:
        lmin = float(np.linalg.eigvalsh(K_of(np.asarray(result.K_c), np.asarray(result.K_e),
                                             np.asarray(result.p_d)))[0])
        duration = float(np.clip(10.0 / max(lmin, 1e-9), 8.0, 60.0))
    worst = result.proof.get("worst_point")
    x = boundary_errors(c, N, seed, worst)
    base = _runs(result, x, duration, step, progress)
    k = min(directions, N)
    scales = [s for s in SCALES[1:] if s * math.sqrt(2 * c) < math.sqrt(2) * 0.99]
    outward = np.concatenate([x[:k] * s for s in scales]) if scales and k else np.zeros((0, 12))
    far = _runs(result, outward, duration, step, progress) if len(outward) else []
    factors, bounded = [], []
    for d in range(k):
        f, fail = 1.0 if base[d][0] else 0.0, not base[d][0]
        for j, s in enumerate(scales):
            if fail:
                break
            if far[j * k + d][0]:
                f = s
            else:
                fail = True
        factors.append(f)
        bounded.append(fail)
    slices = {}
    for name, level in (("proven", c), ("sampled", result.level_sampled)):
        if not 0 < level < 1:
            continue
        phi = np.linspace(0, 2 * np.pi, slice_points, endpoint=False)
        xs = np.zeros((slice_points, 12))
        xs[:, 6], xs[:, 10] = np.cos(phi), np.sin(phi)  # p_ee x and the estimate's rotation about y
        runs = _runs(result, xs * math.sqrt(2 * level), duration, step, progress)
        slices[name] = {"level": level, "converged": [bool(r[0]) for r in runs],
                        "trajectories": [{"p_ee_x_mm": (1000 * r[4].series["e_e"][::10, 0]).tolist(),
                                          "theta_y_deg": np.degrees(np.arcsin(np.clip(
                                              r[4].series["e_e"][::10, 4], -1, 1))).tolist()} for r in runs]}
    return {"runs": len(base), "converged": sum(b[0] for b in base), "max_V": max(b[1] for b in base),
            "level": c, "decreasing": sum(b[2] for b in base), "duration": duration, "seed": seed,
            "factors": factors, "factor_bounded": bounded, "scales": list(scales), "slices": slices}
