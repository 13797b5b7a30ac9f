"""The camera loop's sampled basin: the largest level from which every start tried on the camera simulator converged.

Starts from rest (the simulator's own start: target still, held inputs zero until the first
image comes through the latency) on the boundary ``V = c`` of Theorem 2's storage, seeded random
directions of the four lengths (:func:`vfcert.sim.roa.boundary.boundary_errors`), run by
``vfcert simulate --frame-rate F --delay D`` with the certified camera's image. A run converges when
it ends without a stop (image, depth, rank, divergence) with ``V <= 1e-3 V(0)``. The level grows
by 1.5 from the proven one until a start fails, then is bisected. Sampled, not proven: a start that
was not tried may fail below it.

References
----------
.. [1] The paper, Section 6; docs/theory.rst *The real loop on a camera*.
"""

from __future__ import annotations

import math

import numpy as np
from vfcert.sim.api import simulate_batch
from vfcert.sim.loop import LoopConfig
from vfcert.sim.roa.boundary import boundary_errors, initial_state
from vfcert.sim.roa.sampled import lengths_to_errors
from vfcert.sim.scenarios import StaticScenario

__all__ = ["STARTS", "camera_basin", "camera_runs"]

STARTS = 16
"""Starts per level tried."""
_BISECT = 4
_SUBSTEPS = 4  # records a frame: the image is checked between frames too


def camera_runs(K_c, K_e, p_d, R_d, camera, frame_rate, delay, errors, duration):
    """Run the camera loop from rest at the errors ``(p_ec, w_ec, p_ee, w_ee)`` (rows): ``[(converged, status, V), ...]``."""
    cfg = LoopConfig(frame_rate=float(frame_rate), delay=int(delay), step=1.0 / (_SUBSTEPS * float(frame_rate)),
                     focal_length=camera["focal_length"], features=np.asarray(camera["features"], float),
                     image_size=tuple(camera["image_size"]) if camera["image_size"] else None)
    init = initial_state(errors, p_d, R_d)
    n = errors[0].shape[0]
    runs = simulate_batch(np.broadcast_to(K_c, (n, 6, 6)), np.broadcast_to(K_e, (n, 6, 6)), p_d,
                          StaticScenario(duration=duration), cfg, R_d, init)
    out = []
    for r in runs:
        V = r.series["storage"].sum(1)
        out.append((r.status == "ok" and float(V[-1]) <= 1e-3 * float(V[0]), r.status, V))
    return out


def _duration(K_c, K_e, p_d, R_d):
    from vfcert.certify.model import K
    lmin = float(np.linalg.eigvalsh(K(K_c, K_e, p_d, R_d))[0])
    return float(np.clip(10.0 / max(lmin, 1e-9), 4.0, 30.0))


def camera_basin(K_c, K_e, p_d, R_d, camera, frame_rate, delay, start_level, starts=STARTS, seed=0):
    """The sampled camera basin (module docstring).

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    p_d : ndarray, shape (3,)
    R_d : ndarray, shape (3, 3)
    camera : dict
        ``focal_length``, ``image_size``, ``features`` (a region's camera record).
    frame_rate : float
    delay : int
    start_level : float
        The first level tried (the proven one).
    starts : int
        Starts per level.
    seed : int
        Seed of the directions (the same directions at every level).

    Returns
    -------
    dict
        ``level`` (every start converged; 0 when the first level failed), ``first_failure`` (the
        lowest level where a start failed, None if none up to 0.999), ``failure`` (its status),
        ``starts``, ``seed``, ``levels_tried``, ``label``.
    """
    K_c, K_e = np.asarray(K_c, float), np.asarray(K_e, float)
    p_d, R_d = np.asarray(p_d, float), np.asarray(R_d, float)
    duration = _duration(K_c, K_e, p_d, R_d)
    unit = boundary_errors(0.5, starts, seed)  # unit directions of the four lengths
    tried = []

    def ok(c):
        x = unit * math.sqrt(2 * c)
        runs = camera_runs(K_c, K_e, p_d, R_d, camera, frame_rate, delay, lengths_to_errors(x), duration)
        bad = [s if s != "ok" else "did not converge" for conv, s, _ in runs if not conv]
        tried.append({"level": c, "converged": len(runs) - len(bad)})
        return not bad, (bad[0] if bad else None)
    c = max(float(start_level), 1e-6)
    good, why = ok(c)
    lo, hi, failure = (c, None, None) if good else (0.0, c, why)
    while good and hi is None:
        c = min(c * 1.5, 0.999)
        good, why = ok(c)
        if good:
            lo = c
            if c >= 0.999:
                break
        else:
            hi, failure = c, why
    if hi is not None and lo > 0:
        for _ in range(_BISECT):
            mid = math.sqrt(lo * hi)
            good, why = ok(mid)
            if good:
                lo = mid
            else:
                hi, failure = mid, why
    return {"level": lo, "first_failure": hi, "failure": failure, "starts": int(starts), "seed": int(seed),
            "duration": duration, "levels_tried": tried,
            "label": "sampled, not proven: starts from rest on V = c run on the camera simulator"}
