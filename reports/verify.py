"""A saved study (``results.json``) re-derived before ``report --load`` renders it: nothing forged shown as proven.

Every certified number a report renders is computed again from the gains beside it, with the study's own
camera and parameters, and must equal what the file holds: each row's certificate (every kind's gamma,
margins, weights; the solver's timings aside), its gamma_w - gamma_n frontier, Theorem 2 over its box,
its calibration verdict and box, its region of attraction of the real loop (the proof, the sampled level
with its samples, and the runs from its boundary with their fixed seed), that region on the study's camera
(the camera proof again, with the report's search: its storage, multipliers and level), and the sweep's
gammas.  A file
whose numbers differ anywhere is refused in one line naming the row and the first key.

The paper and worst-case runs (the ``paper``, ``worst``, ``camera`` and ``series`` records) are re-run by
:mod:`vfcert.reports.verify_runs`, beside these proofs; here each run's check of (52) must be for the gammas of
the gains beside it (a run copied from another gain set is refused).
"""

from __future__ import annotations

import json
import math

import numpy as np

from vfcert.errors import InvalidInputError, VfcertError
from vfcert.io import first_difference

__all__ = ["verify_study"]

_TIMINGS = ("solve_time", "wall_time")


def _plain(value):
    """JSON-equal form (tuples as lists, NaN as None), the solver's timings left out."""
    def drop(v):
        if isinstance(v, dict):
            return {k: drop(x) for k, x in v.items() if k not in _TIMINGS}
        if isinstance(v, list):
            return [drop(x) for x in v]
        return v
    from vfcert.io import json_safe
    return drop(json.loads(json.dumps(json_safe(value))))


def _same(stored, fresh, source, row, part):
    hit = first_difference(_plain(stored), _plain(fresh), name_keys=True)
    if hit:
        raise InvalidInputError(f"{source}: row {row!r}: {part}.{hit} is not what its gains give: the file was edited "
                                "or written for other gains; re-run vfcert report without --load")


def _arrays(cert, source, row):
    from vfcert.readers import real_array
    try:
        return tuple(real_array(cert[k], f"row {row!r} certificate.{k}", source, InvalidInputError)
                     for k in ("K_c", "K_e", "p_d", "R_d"))
    except (KeyError, TypeError) as exc:
        raise InvalidInputError(f"{source}: row {row!r}: malformed certificate ({exc})") from None


_SOLVER_NUMBERS = ("P", "tau_n", "sigma", "kappa", "theta", "lambda_min_L", "lambda_min_W", "tau",
                   "decay_min_eigenvalue", "level_proven", "radius_translation_mm", "radius_rotation_deg", "level")
"""A camera record's numbers that are the SDP's point (its storage, multipliers and least theta) or follow from it:
an interior-point solution in a face of optima, which another machine's last bits may move by more than 1e-9."""


def _without(value, keys):
    if isinstance(value, dict):
        return {k: _without(v, keys) for k, v in value.items() if k not in keys}
    if isinstance(value, list):
        return [_without(v, keys) for v in value]
    return value


def _same_camera_region(stored, cont, camera, R_d, source, row):
    """The row's region on the study's camera, re-derived: the proof again from its continuous region (the same
    bounds, levels tried and verdicts, the proof's seconds aside), and the stored level proven by its own stored
    storage without a solver (every bound recomputed, the LMI checked by eigenvalues at the stored numbers)."""
    from vfcert.certify.realloop.camera.record import verify_camera_storage
    from vfcert.reports.camera_study import real_loop_camera_record
    from vfcert.sim.roa.analysis import _without_timings, level_radii

    from vfcert.errors import GainFileError
    if camera is None:
        raise InvalidInputError(f"{source}: row {row!r}: a region on the camera, but the study names no camera; "
                                "re-run vfcert report without --load")
    fresh = _without_timings(real_loop_camera_record(cont, camera, R_d))
    stored = _without_timings(stored)
    _same(_without(stored, _SOLVER_NUMBERS), _without(fresh, _SOLVER_NUMBERS), source, row, "real_loop_camera")
    _same(stored.get("continuous"), fresh.get("continuous"), source, row, "real_loop_camera.continuous")
    if "level_proven" not in fresh:
        return
    refuse = (f"{source}: row {row!r}: real_loop_camera.level_proven is not what its gains give: the file was edited "
              "or written for other gains; re-run vfcert report without --load")
    st, c = stored.get("storage_camera"), stored["level_proven"]
    if st is None:  # no level: the fresh proof found none either (compared above), and the stored says 0
        if c != 0 or fresh["level_proven"] != 0:
            raise InvalidInputError(refuse)
        return
    cam = fresh["camera"]
    try:
        proven = verify_camera_storage(st, cont.K_c, cont.K_e, cont.p_d, R_d, cam["features"], cam["focal_length"],
                                       cam["image_size"], cam["min_depth"], "real_loop_camera.storage_camera")
    except GainFileError as exc:
        raise InvalidInputError(f"{source}: row {row!r}: {' '.join(str(exc).split())}; re-run vfcert report "
                                "without --load") from None
    rt, rr = level_radii(proven)
    if not (math.isclose(c, proven, rel_tol=1e-9) and math.isclose(stored["radius_translation_mm"], rt, rel_tol=1e-9)
            and math.isclose(stored["radius_rotation_deg"], rr, rel_tol=1e-9)
            and math.isclose(c, fresh["level_proven"], rel_tol=1e-6)):
        raise InvalidInputError(refuse)


def verify_study(d, source):
    """Re-derive every certified number of a study's content ``d``, or raise InvalidInputError (one line).

    Parameters
    ----------
    d : dict
        A ``results.json`` content, its schema already validated.
    source : str
        Named in the refusal.
    """
    import dataclasses

    from vfcert.certify.certificate import certify_gains
    from vfcert.certify.limits import Limits
    from vfcert.certify.region.polytope import box_region, certify_region
    from vfcert.certify.region.sweep import sweep
    from vfcert.certify.sampled.bracket import Camera
    from vfcert.sim.calibration.box import calibration_analysis
    from vfcert.sim.roa.analysis import region_of_attraction
    from vfcert.sim.roa.boundary import simulate_boundary
    cam = d["params"].get("camera") or {}
    try:
        camera = Camera(cam["frame_rate"], cam["delay"], cam.get("jitter")) if cam else None
        for row in d["rows"]:
            name = row.get("name")
            K_c, K_e, p_d, R_d = _arrays(row["certificate"], source, name)
            cert = certify_gains(K_c, K_e, p_d, R_d, camera=camera)
            _same(row["certificate"], cert.to_dict(), source, name, "certificate")
            try:
                frontier = [p.to_dict() for p in cert.frontier()]
            except VfcertError:
                frontier = None
            _same(row["noise"], frontier, source, name, "noise")
            if row["region"].get("gamma_theorem2_region") is not None:
                _same(row["region"], certify_region(K_c, K_e, box_region(row["region"]["region"]["box"])).to_dict(),
                      source, name, "region")
            if "reason" not in row["calibration"]:
                _same(row["calibration"], calibration_analysis(K_c, K_e, p_d, frame_rate=camera.frame_rate,
                                                               delay=camera.delay, R_d=R_d).to_dict(),
                      source, name, "calibration")
            for run in ("paper", "worst"):  # a run's check of (52) is for these gains' gammas, not another set's
                for kind, rec in (row[run].get("l2") or {}).items():
                    if kind not in cert.bounds or not math.isclose(float(rec["gamma"]), cert.gamma(kind),
                                                                   rel_tol=1e-9):
                        raise InvalidInputError(f"{source}: row {name!r}: the {run} run was checked with gamma_{kind} "
                                                f"= {rec['gamma']!r}, not its gains' {cert.gamma(kind)!r}: a "
                                                "simulation of other gains; re-run vfcert report without --load")
            cont = row["real_loop"]
            if row["real_loop"].get("kind") == "vfcert-roa":  # else the reason no region was certified
                res = cont = region_of_attraction(K_c, K_e, p_d, R_d=R_d,
                                                  samples=row["real_loop"]["sampled"]["samples"])
                if row["real_loop"].get("simulation") is not None:
                    res = dataclasses.replace(res, simulation=simulate_boundary(res, N=4, directions=1,
                                                                                slice_points=6))
                _same(row["real_loop"], res.to_dict(), source, name, "real_loop")
            if row.get("real_loop_camera") is not None:  # a study from before the camera proof has none
                _same_camera_region(row["real_loop_camera"], cont, camera, R_d, source, name)
        sw = d["params"].get("sweep")
        if sw:
            fresh = sweep(np.array(sw["x"]), np.array(sw["y"]), np.array(sw["z"]), sw["structure"],
                          Limits(**sw["limits"]))
            gam = [g if math.isfinite(g) else None for g in fresh.gamma_theorem2.tolist()]
            _same(d["sweep"], {"x": fresh.positions[:, 0].tolist(), "z": fresh.positions[:, 2].tolist(),
                               "gamma": gam}, source, "sweep", "sweep")
    except InvalidInputError:
        raise
    except VfcertError as exc:
        raise InvalidInputError(f"{source}: does not re-derive from its gains ({' '.join(str(exc).split())})") \
            from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise InvalidInputError(f"{source}: malformed study ({type(exc).__name__}: {exc}); re-run vfcert report "
                                "without --load") from None
