"""The study's camera: verdicts, sampled-loop gains over frame rate, and sampled runs.

For every gain set of a study: F_min at d = 0 and d = 1, the verdict and the
sampled-loop gain bracket on the study's camera (default 30 Hz, one frame of
latency), ``gamma_sampled`` over a range of frame rates above F_min, the paper
scenario and the worst case simulated with the real camera at the study's frame
rate, and the worst-case gain of the nonlinear sampled loop at a few frame rates.
"""

import numpy as np

from vfcert.certify.model import K
from vfcert.certify.sampled.bracket import camera_verdict, gamma_sampled, min_frame_rate
from vfcert.sim import LoopConfig, PaperScenario, check_l2, simulate_batch, worst_case
from vfcert.sim.result import storage_kinds

__all__ = ["DEFAULT_CAMERA_RATES", "camera_rows", "camera_runs", "camera_curve", "camera_record"]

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
