"""The region of attraction on a camera: the proven level (:mod:`vfcert.certify.realloop.camera`) beside the sampled basin.

:func:`camera_region` turns the continuous-time result of the same gains into the camera's:
``level_proven``, its radii, ``binding`` and ``level_sampled`` (the camera simulator's basin,
:mod:`vfcert.sim.roa.camera_basin`) are the camera loop's; ``camera`` gains ``frame_rate`` and
``delay``; ``continuous`` keeps the continuous record for comparison; ``storage_camera`` holds the
lifted storage and its multipliers, every number the eigenvalue check needs.

References
----------
.. [1] The paper, eqs. (32), (42), (46), (47); docs/theory.rst *The real loop on a camera*.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from vfcert.certify.realloop.camera import camera_proof
from vfcert.sim.roa.camera_basin import STARTS, camera_basin

__all__ = ["LOCAL_GAMMA_REASON", "camera_region"]

LOCAL_GAMMA_REASON = ("not derived for the camera loop (the energy between frames is not bounded yet); the "
                      "continuous loop's is in continuous.local_gamma")


def camera_region(cont, frame_rate, delay, R_d=None, starts=None, progress=None, derivs=None, search=None):
    """The camera loop's region of attraction, from the continuous result of the same gains and camera.

    Parameters
    ----------
    cont : vfcert.sim.roa.analysis.RegionOfAttraction
        ``region_of_attraction`` without a frame rate.
    frame_rate : float
        F [Hz].
    delay : int
        d [frames].
    R_d : ndarray (3, 3), optional
    starts : int, optional
        Starts a level for the sampled basin (default :data:`vfcert.sim.roa.camera_basin.STARTS`; 0: none).
    progress : callable, optional
        Called with a line of text as the proof goes.
    derivs : optional
        The reference's derivatives (``vfcert.certify.realloop.proof._jacobian_derivatives`` of the same
        pose and features), when the caller has them; default computed (and cached) when first needed, so that
        below F_min they are not computed at all.
    search : dict, optional
        The level search's options (:func:`vfcert.certify.realloop.camera.proof.camera_proof`'s ``bisections``,
        ``first_step``, ``tolerances``; e.g. :data:`vfcert.certify.realloop.camera.proof.COARSE_SEARCH`),
        recorded in ``proof["search"]``; default the full search.

    Returns
    -------
    vfcert.sim.roa.analysis.RegionOfAttraction
        Its radii are still the continuous ones: the caller sets them from the levels.
    """
    starts = STARTS if starts is None else int(starts)
    K_c, K_e, p_d = np.asarray(cont.K_c), np.asarray(cont.K_e), np.asarray(cont.p_d)
    R_d = np.eye(3) if R_d is None else np.asarray(R_d, float)
    po = np.asarray(cont.camera["features"], float)
    c_vis, vis_binding = cont.proof["visibility_level"], cont.proof["visibility_binding"]
    proof = camera_proof(K_c, K_e, p_d, R_d, po, frame_rate, delay, c_vis, vis_binding, derivs,
                         c_hint=cont.level_proven or None, progress=progress, **(search or {}))
    c = proof.level
    st = proof.storage
    camera = {**cont.camera, "frame_rate": float(frame_rate), "delay": int(delay)}
    if st is not None:
        rec = {"n_bound": st["n_bound"], "visibility_level": c_vis, "visibility_binding": vis_binding,
               "tau": st["tau_n"], "decay_min_eigenvalue": st["lambda_min_L"], "frame_level": proof.frame_level,
               "between_level": proof.between_level, "theta": st["theta"], "f_min": proof.f_min,
               "seconds": proof.seconds}
    else:
        rec = {"n_bound": None, "visibility_level": c_vis, "visibility_binding": vis_binding, "tau": None,
               "decay_min_eigenvalue": None, "f_min": proof.f_min, "seconds": proof.seconds}
    if st is not None:  # the sampled supremum at the frame level, beside the proven bound (not a proof)
        from vfcert.sim.roa.sampled import sampled_n_ratio
        rec["sampled_ratio_at_level"] = sampled_n_ratio(proof.frame_level, p_d, R_d, po, cont.sampled["samples"],
                                                        cont.sampled["seed"])[0]
    if c > 0 and starts:
        basin = camera_basin(K_c, K_e, p_d, R_d, camera, frame_rate, delay, c, starts, cont.sampled["seed"])
    else:
        basin = {"level": 0.0, "first_failure": None, "failure": None, "starts": 0, "seed": cont.sampled["seed"],
                 "levels_tried": [], "label": "sampled, not proven: " + ("no start tried" if c > 0 else
                                                                          "no proven level to start from")}
    if search:
        rec["search"] = {k: list(v) if isinstance(v, tuple) else v for k, v in search.items()}
    storage = None
    if st is not None:
        storage = {**st, "frame_rate": float(frame_rate), "delay": int(delay), "f_min": proof.f_min,
                   "construction": "vfcert.certify.realloop.camera.storage.condition_matrix",
                   "tried": proof.tried}
    init = cont.init
    if init is not None:
        init = {**init, "inside": bool(init["V0"] <= c)}
    return dataclasses.replace(
        cont, camera=camera, level_proven=c, binding=proof.binding, proof=rec, level_sampled=basin["level"],
        binding_sampled=basin["failure"] or "none found", sampled=basin,
        local_gamma=None, local_gamma_tau=None,
        local_gamma_reason=LOCAL_GAMMA_REASON if c > 0 else proof.reason, local_gamma_level=None,
        local_gamma_at_level=None, local_gamma_curve=[], disturbance_energy=None,
        paper_scenario_inside=bool(cont.paper_scenario_V0 <= c), reason=proof.reason, init=init, frame=None,
        continuous=cont.to_dict(), storage_camera=storage)

