"""The study's camera: verdicts, sampled-loop gains over frame rate, and sampled runs.

For every gain set of a study: F_min at d = 0 and d = 1, the verdict and the
sampled-loop gain bracket on the study's camera (default 30 Hz, one frame of
latency), ``gamma_sampled`` over a range of frame rates above F_min, the paper
scenario and the worst case simulated with the real camera at the study's frame
rate, and the worst-case gain of the nonlinear sampled loop at a few frame rates; and the proven region
of attraction of the real loop on the study's camera (:func:`real_loop_camera_record`).
"""

import numpy as np
from vfcert.certify.model import K
from vfcert.certify.sampled.bracket import camera_verdict, gamma_sampled, min_frame_rate
from vfcert.sim import LoopConfig, PaperScenario, check_l2, simulate_batch, worst_case
from vfcert.sim.result import storage_kinds

__all__ = [
    "DEFAULT_CAMERA_RATES",
    "camera_curve",
    "camera_record",
    "camera_rows",
    "camera_runs",
    "real_loop_camera_record",
]

# frame rates [Hz] at which the nonlinear sampled loop's worst-case gain is measured
DEFAULT_CAMERA_RATES = (30.0, 60.0, 120.0, 240.0)
_CURVE_FACTORS = (1.0001, 1.001, 1.01, 1.05, 1.25, 1.5, 2.0, 3.0, 5.0, 10.0)


def _sampled_config(config, frame_rate, delay):
    # the records at least 4 per frame, never coarser than the continuous study's step
    return LoopConfig(features=config.features, focal_length=config.focal_length,
                      step=min(config.step, 1.0 / (4 * frame_rate)), frame_rate=frame_rate, delay=delay)


def _ratio(run):
    s = run.summary
    return float(np.sqrt(s["int_e2"] / s["int_w2"])) if s["int_w2"] > 0 else None


def camera_runs(certs, p_d, camera, eps, duration, config, progress=False, rates=DEFAULT_CAMERA_RATES):
    """The simulated part of each certificate's camera record: the paper scenario, the worst case, the rates."""
    Ks = [K(c.K_c, c.K_e, p_d) for c in certs]
    Kc = np.stack([c.K_c for c in certs])
    Ke = np.stack([c.K_e for c in certs])
    cfg = _sampled_config(config, camera.frame_rate, camera.delay)
    init = {"p_wc": np.zeros(3), "R_wc": np.eye(3), "p_bar": np.asarray(p_d), "R_bar": np.eye(3)}
    paper = simulate_batch(Kc, Ke, p_d, PaperScenario(duration=duration), cfg, progress=progress)
    worst_sc = worst_case(np.stack(Ks), eps=eps, duration=duration)
    worst = simulate_batch(Kc, Ke, p_d, worst_sc, cfg, init=init, progress=progress)
    points = {F: simulate_batch(Kc, Ke, p_d, worst_sc, _sampled_config(config, F, camera.delay),
                                init=init, progress=progress) for F in rates}
    return [{"paper": {"summary": paper[i].summary, "status": paper[i].status,
                       "l2": {k: check_l2(paper[i], c, k).to_dict() for k in storage_kinds(c)}},
             "worst": {"summary": worst[i].summary, "status": worst[i].status, "ratio_final": _ratio(worst[i])},
             "points": {"F": list(rates), "ratio": [_ratio(points[F][i]) if points[F][i].ok else None for F in rates],
                        "status": [points[F][i].status for F in rates]}}
            for i, c in enumerate(certs)]


def camera_curve(cert, p_d, camera):
    """The proven part of one certificate's camera record: its verdict, and gamma_sampled over frame rates."""
    Km = K(cert.K_c, cert.K_e, p_d)
    F_min = min_frame_rate(Km, camera.delay)
    curve_F = [F_min * f for f in _CURVE_FACTORS]
    curve = [gamma_sampled(Km, F, camera.delay) for F in curve_F]
    return {"verdict": camera_verdict(Km, camera, cert.bounds["sampled"]),
            "curve": {"F": curve_F, "upper": [g.upper for g in curve], "lower": [g.lower for g in curve]}}


def camera_record(curve, runs):
    """One camera record from :func:`camera_curve` and its item of :func:`camera_runs`."""
    return {"verdict": curve["verdict"], "paper": runs["paper"], "worst": runs["worst"], "curve": curve["curve"],
            "points": runs["points"]}


def camera_rows(certs, p_d, camera, eps, duration, config, progress=False,
                rates=DEFAULT_CAMERA_RATES):
    """One camera record per certificate (the certificates carry the study camera's bound)."""
    runs = camera_runs(certs, p_d, camera, eps, duration, config, progress, rates)
    return [camera_record(camera_curve(c, p_d, camera), r) for c, r in zip(certs, runs)]


def real_loop_camera_record(cont, camera, R_d=None):
    """``vfcert roa --frame-rate F --delay D`` of one gain set on the study's camera, from its continuous result.

    The proven level of Theorem 2's storage (42) for the real loop the camera runs
    (:func:`vfcert.sim.roa.camera.camera_region`), with the report's cheaper level search
    (:data:`vfcert.certify.realloop.camera.proof.COARSE_SEARCH`: the frame level to 9 %, recorded in
    ``proof.search``) and no sampled camera basin (``sampled.starts`` = 0). Below F_min its level is 0 with
    the reason "no region: the loop is not stable at this frame rate", at no cost. The proof's time is left
    out (a study's record holds results only).

    Parameters
    ----------
    cont : vfcert.sim.roa.analysis.RegionOfAttraction or dict
        The gain set's continuous-time region (``region_of_attraction`` without a frame rate, before
        any runs from its boundary), or its JSON record, or ``{"reason"}`` when it has none.
    camera : vfcert.certify.sampled.bracket.Camera
        The study's camera (frame rate and latency).
    R_d : ndarray (3, 3), optional
        The reference rotation of the gain set (default the identity).

    Returns
    -------
    dict
        The camera loop's RegionOfAttraction as JSON, or ``{"reason"}``.
    """
    import dataclasses

    from vfcert.certify.realloop.camera.proof import COARSE_SEARCH
    from vfcert.sim.roa.analysis import RegionOfAttraction, level_radii
    from vfcert.sim.roa.camera import camera_region

    from vfcert.errors import VfcertError
    if isinstance(cont, dict):
        if cont.get("kind") != "vfcert-roa":
            return {"reason": "no continuous region to start from" + (f" ({cont['reason']})" if cont.get("reason")
                                                                       else "")}
        cont = RegionOfAttraction(**cont)
    if getattr(cont, "simulation", None) is not None:  # the record is the proof's, not the boundary runs'
        cont = dataclasses.replace(cont, simulation=None)
    try:
        res = camera_region(cont, camera.frame_rate, camera.delay, R_d, starts=0, search=COARSE_SEARCH)
    except VfcertError as exc:
        return {"reason": str(exc)}
    (rt, rr), (rts, rrs) = level_radii(res.level_proven), level_radii(res.level_sampled)
    rec = dataclasses.replace(res, radius_translation_mm=rt, radius_rotation_deg=rr,
                              radius_translation_mm_sampled=rts, radius_rotation_deg_sampled=rrs).to_dict()
    rec["proof"].pop("seconds", None)  # the machine's, not the gains': a study's numbers are the same on every run
    return rec
