"""Monte-Carlo robustness of certified gains: many perturbed runs of the real loop.

Each run draws, from one seed and its own index (so the results do not depend on the
number of workers or the chunk size):

* initial estimation error (p_bar(0), R_bar(0) off the truth) and control error (the
  camera's starting pose off the reference);
* a target motion from the family "constant twist for half the run, then at rest"
  (random direction, size up to ``twist_max``);
* with a camera: pixel noise, latency (fixed) and frame jitter;
* calibration errors: the observer's focal length and feature layout differ from the
  camera's.

Per run: the empirical gain ``sqrt(int|e|^2 / int|V_wo|^2)``, whether (52) held with
the certificate's storage, the largest share of the (52) budget used, the settling
time after the target stops, and the stop reason.  The summary gives quantiles, the
share of runs where (52) held and the share that stopped (with Wilson 95 % intervals)
and the stop reasons.
"""

import math
import re

import numpy as np

from vfcert.dataset import ROW_VERIFIERS, fill
from vfcert.errors import InvalidInputError, VfcertError

__all__ = ["montecarlo_rows", "montecarlo_spec", "run_inputs", "montecarlo_chunk", "run_montecarlo", "summarise_montecarlo", "wilson"]

DEFAULTS = {"duration": 4.0, "frame_rate": None, "delay": 0, "jitter": None, "noise_px": 0.0,
            "init_position": 0.02, "init_rotation": 0.05, "init_camera": 0.02, "focal_error": 0.02,
            "layout_error": 0.002, "twist_max": 0.1, "step": 4e-3}


# options a spec holds only when given (so the specs, and the datasets, of studies without them stay as they were)
OPTIONAL = ("max_memory",)


MAX_RUNS = 100_000
"""The most runs of one study: about 11 hours on one core (``SECONDS_PER_RUN``); more is several studies."""
MAX_OFFSET_M = 10.0
"""The largest initial offset of a draw [m] (the camera a metre from its target: 10 m is far beyond any view)."""
MAX_TWIST = 100.0
"""The largest target twist of a draw [m/s, rad/s]."""
MAX_DURATION_S = 86_400.0
"""The longest run [s]."""
SECONDS_PER_RUN = 0.4
"""CPU seconds of one default run (4 s of the loop), measured on the two-core development machine."""


def montecarlo_spec(content, runs, seed=0, **options):
    """The spec of a Monte-Carlo study of one gain-set file's content."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise InvalidInputError(f"--runs must be a whole number >= 1, got {runs!r}")
    if runs > MAX_RUNS:
        said = f"{runs:,}" if runs < 10**30 else f"of {len(str(runs))} digits"  # 10**400: no float, no screenful
        hours = f"{runs * SECONDS_PER_RUN / 3600:,.0f} hours" if runs < 10**30 else "more years than the universe has"
        raise InvalidInputError(f"--runs {said} is above the limit of {MAX_RUNS:,} (about {hours} on one core at "
                                f"{SECONDS_PER_RUN:g} s a run of the default 4 s); split the study into seeds")
    spec = {**DEFAULTS, **{k: v for k, v in options.items() if v is not None}}
    unknown = sorted(set(spec) - set(DEFAULTS) - set(OPTIONAL))
    if unknown:
        raise InvalidInputError(f"unknown Monte-Carlo option(s) {', '.join(unknown)}")
    for key in ("init_position", "init_rotation", "init_camera", "focal_error", "layout_error", "twist_max",
                "noise_px"):
        v = spec[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise InvalidInputError(f"--{key.replace('_', '-')} must be a finite number >= 0, got {v!r}")
    if spec["focal_error"] >= 0.5:
        raise InvalidInputError("--focal-error must be below 0.5 (a relative error of the focal length)")
    # ranges beyond which a draw means nothing physical (and overflows in the draws: warnings, not answers)
    for key, top, what in (("init_position", MAX_OFFSET_M, "m"), ("init_camera", MAX_OFFSET_M, "m"),
                           ("init_rotation", math.pi, "rad (a rotation of more than pi is one of less)"),
                           ("layout_error", 0.05, "m (0.002 is 2 mm)"), ("twist_max", MAX_TWIST, "m/s or rad/s"),
                           ("noise_px", 1e4, "px")):
        if spec[key] > top:
            raise InvalidInputError(f"--{key.replace('_', '-')} {spec[key]:g} is above {top:g} {what}")
    T = spec["duration"]
    if isinstance(T, bool) or not isinstance(T, (int, float)) or not (math.isfinite(T) and 0 < T <= MAX_DURATION_S):
        raise InvalidInputError(f"--duration must be a number of seconds above 0 and at most {MAX_DURATION_S:g} "
                                f"(a day), got {T!r}")
    spec.update({"runs": int(runs), "seed": int(seed), "gains_sha256": content["sha256"],
                 "K_c": content["K_c"], "K_e": content["K_e"], "p_d": content["p_d"]})
    return spec


def _unit(rng, n):
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)


def run_inputs(spec, i):
    """The draws of run ``i``: ``(p_d, scenario, config, init, twist)``, as :func:`montecarlo_chunk` runs them.

    Parameters
    ----------
    spec : dict
        As :func:`montecarlo_spec` gives.
    i : int
        The run's index (its draws derive from the spec's seed and i alone).
    """
    from vfcert.lie import exp, se3_exp
    from vfcert.camera import grid_features
    from vfcert.sim.loop import LoopConfig
    from vfcert.sim.scenarios import TrajectoryScenario
    rng = np.random.default_rng([spec["seed"], i])
    p_d = np.array(spec["p_d"])
    T = spec["duration"]
    twist = _unit(rng, 6) * rng.uniform(0, spec["twist_max"])
    # the target: constant twist for T/2 from the reference pose, then at rest
    dR, dp = se3_exp(0.5 * T * twist)
    sc = TrajectoryScenario(np.array([0.0, 0.5 * T, T]), np.array([p_d, p_d + dp, p_d + dp]),
                            np.array([np.eye(3), dR, dR]), source="monte-carlo")
    sc.moving_until = 0.5 * T
    init = {"p_wc": _unit(rng, 3) * rng.uniform(0, spec["init_camera"]), "R_wc": np.eye(3),
            "p_bar": p_d + _unit(rng, 3) * rng.uniform(0, spec["init_position"]),
            "R_bar": exp(_unit(rng, 3) * rng.uniform(0, spec["init_rotation"]))}
    features = grid_features()
    model = features + rng.normal(scale=spec["layout_error"], size=features.shape) * (spec["layout_error"] > 0)
    lam_model = 800.0 * (1 + rng.uniform(-spec["focal_error"], spec["focal_error"]))
    jitter = spec["jitter"]
    cfg = LoopConfig(features=features, model_features=model, model_focal_length=lam_model,
                     step=spec["step"], frame_rate=spec["frame_rate"], delay=spec["delay"] if spec["frame_rate"] else 0,
                     jitter=jitter if spec["frame_rate"] else None,
                     noise_px=spec["noise_px"] if spec["frame_rate"] else 0.0, seed=int(rng.integers(2 ** 31)),
                     max_memory=spec.get("max_memory", 8.0))
    return p_d, sc, cfg, init, twist


def _run(spec, i, cert):
    from vfcert.sim.api import simulate
    from vfcert.sim.result import check_l2, check_l2_two_channel, storage_kinds
    p_d, sc, cfg, init, twist = run_inputs(spec, i)
    features, model, lam_model = cfg.features, cfg.model_features, cfg.model_focal_length
    run = simulate(cert.K_c, cert.K_e, p_d, sc, cfg, init=init)
    s = run.summary
    row = {"row": i, "run": i, "status": run.status, "stop_reason": None if run.ok else re.sub(r" at t = .*", "", run.status),
           "empirical_gain": s["empirical_gain"], "settling_time": s["settling_time"],
           "final_error": s["final_error"], "twist_size": float(np.linalg.norm(twist)),
           "focal_error": lam_model / 800.0 - 1.0}
    row["settled"] = s.get("settled")
    row["outcome"] = "stopped" if not run.ok else "did not settle" if s.get("settled") is False else "ok"
    row.update(_predicted_final_pose(p_d, features, lam_model / 800.0 - 1.0, model - features, run))
    for kind in storage_kinds(cert):
        l2 = check_l2(run, cert, kind)
        row[f"l2_held_{kind}"] = l2.holds
        row[f"max_budget_used_{kind}"] = l2.max_budget_used
        if run.ok:  # (52'): the measurement error as an input
            try:
                two = check_l2_two_channel(run, cert, _gamma_w(cert, kind), kind)
            except VfcertError:  # no measurement channel for these gains (an anisotropic K_e)
                continue
            row[f"two_channel_held_{kind}"] = two.holds
            row[f"two_channel_budget_used_{kind}"] = two.max_budget_used
    return row


def _predicted_final_pose(p_d, features, focal_error, layout_error, run):
    """The run's final pose error as the biased equilibrium predicts it, and how far the run ended from it."""
    from vfcert.lie import e_R
    from vfcert.sim.calibration.equilibrium import biased_equilibrium
    try:
        eq = biased_equilibrium(p_d, None, features, focal_error, layout_error)
    except VfcertError:
        return {"predicted_final_translation_mm": None, "predicted_final_rotation_deg": None,
                "final_pose_prediction_error": None}
    star = np.concatenate([eq.p - p_d, e_R(eq.R)])
    final = run.series["e_r"][-1]
    scale = max(float(np.linalg.norm(star)), 1e-9)
    return {"predicted_final_translation_mm": eq.translation_error_mm,
            "predicted_final_rotation_deg": eq.rotation_error_deg,
            "final_pose_prediction_error": float(np.linalg.norm(final - star)) / scale if run.ok else None}


def _gamma_w(cert, kind):
    """The gamma_w at which (52') is checked with a storage: twice that storage's own gamma (any
    gamma_w above it gives a valid pair; this one is a fixed rule, recorded in the summary)."""
    return 2.0 * cert.gamma(kind)


ROWS_RE_RUN = 1
"""Rows of every adopted chunk that resume, ``read_dataset`` and ``report --montecarlo`` run again (chosen at
random at each read, so a forger cannot know which): a chunk with m forged rows of n passes one read with
probability 1 - m/n; ``vfcert check DIR --full`` runs every row again."""


def _same_row(stored, fresh):
    """The first key at which a stored row differs from the row the run gives again (floats to 1e-6), or None."""
    for key in sorted(set(stored) | set(fresh)):
        a, b = stored.get(key, "<missing>"), fresh.get(key, "<missing>")
        if isinstance(b, float) and isinstance(a, (int, float)) and not isinstance(a, bool):
            if (math.isnan(b) and math.isnan(a)) or math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-12):
                continue
            return key
        if a != b and not (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)):
            return key
    return None


def verify_montecarlo_rows(rows, spec, index, where, full=False):
    """Run again ``ROWS_RE_RUN`` rows of a Monte-Carlo chunk (every row with ``full``), chosen at random; each must
    be the row its seeded run gives (every measured number: the empirical gain, the budgets, the outcome).

    Raises
    ------
    InvalidInputError
        Naming the row and the first key that differs: the chunk was edited (or another vfcert wrote it).
    """
    import secrets
    from vfcert.certify.certificate import certify_gains
    if not rows:
        return
    picked = list(rows) if full else secrets.SystemRandom().sample(list(rows), min(ROWS_RE_RUN, len(rows)))
    cert = certify_gains(spec["K_c"], spec["K_e"], spec["p_d"])
    for row in picked:
        i = row.get("row")
        if isinstance(i, bool) or not isinstance(i, int) or row.get("run") != i:
            raise InvalidInputError(f"{where}: a row without its run index: not a chunk vfcert wrote")
        try:
            fresh = _run(spec, i, cert)
        except VfcertError as exc:
            fresh = {"row": i, "run": i, "status": f"error: {' '.join(str(exc).split())}", "stop_reason": "error"}
        key = _same_row(row, fresh)
        if key is not None:
            raise InvalidInputError(f"{where} row {i}: {key} = {row.get(key)!r} is not what the seeded run gives "
                                    f"({fresh.get(key)!r}): the chunk was edited")


ROW_VERIFIERS["montecarlo"] = verify_montecarlo_rows


def montecarlo_chunk(chunk):
    """One task: the runs ``[start, stop)`` of a Monte-Carlo spec."""
    from vfcert.certify.certificate import certify_gains
    spec = chunk["spec"]
    cert = certify_gains(spec["K_c"], spec["K_e"], spec["p_d"])
    rows = []
    for i in range(chunk["start"], chunk["stop"]):
        try:
            rows.append(_run(spec, i, cert))
        except VfcertError as exc:  # recorded with its run index (the inputs follow from it); the rest goes on
            rows.append({"row": i, "run": i, "status": f"error: {' '.join(str(exc).split())}", "stop_reason": "error"})
    return rows


def run_montecarlo(folder, spec, chunk_size=50, workers=None, scheduler=None, progress=True,
                   cluster_timeout=None):
    """Run (or resume) a Monte-Carlo study into a dataset folder."""
    return fill(folder, "montecarlo", spec, spec["runs"], chunk_size, montecarlo_chunk, workers, scheduler,
                progress, cluster_timeout)


def wilson(k, n, z=1.96):
    """Wilson score interval of a share k/n (95 % by default)."""
    if n == 0:
        return (None, None)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def _quantiles(values):
    v = np.array([x for x in values if x is not None and math.isfinite(x)])
    if v.size == 0:
        return None
    q = np.quantile(v, [0.05, 0.5, 0.95])
    return {"n": int(v.size), "q05": float(q[0]), "median": float(q[1]), "q95": float(q[2]), "max": float(v.max())}


def montecarlo_rows(result):
    """The Monte-Carlo table's rows (terminal and report alike) from :func:`summarise_montecarlo`'s result.

    (52') leads: it is the certificate's check with the measurement error as an input;
    (52)'s share depends on the run length with calibration errors and is labelled so.
    """
    from vfcert.certify.kinds import KINDS
    n = result["runs"]
    rows = [("runs", str(n))]
    k, of = result.get("two_channel_held", 0), result.get("two_channel_checked", 0)
    if of:
        lo, hi = wilson(k, of)
        rows.append(("(52') held: the certificate's check", f"{k}/{of} ({100 * k / of:.1f} %, 95 % CI "
                                                          f"{100 * lo:.1f}-{100 * hi:.1f} %; gamma_w = 2 gamma)"))
        used = result.get("two_channel_budget_used_theorem2")
        if used:
            rows.append(("(52') budget used median / max", f"{used['median']:.3g} / {used['max']:.3g} (<= 1 holds)"))
    rows.append(("did not settle", str(result.get("not_settled", 0))))
    st = result["stopped"]
    rows.append(("stopped", f"{st['count']}" + (f" ({st['reasons']})" if st["count"] else "")))
    g = result.get("empirical_gain")
    if g:
        rows.append(("empirical gain q05 / median / q95 / max",
                     f"{g['q05']:.4g} / {g['median']:.4g} / {g['q95']:.4g} / {g['max']:.4g} (sqrt(int|e|^2/int|w|^2): "
                     "its budget is (52'), which adds the measurement error)"))
    for kind in (name for name, kd in KINDS.items() if kd.storage):
        h = result.get(f"l2_held_{kind}")
        if h:
            rows.append((f"(52) held, {kind} (run-length dependent)",
                         f"{h['count']}/{h['of']} ({100 * h['share']:.1f} %): no input for calibration errors"))
    return rows


def summarise_montecarlo(ds, rows=None):
    """Quantiles, shares with Wilson intervals and stop reasons, from the dataset's rows (or ``rows``, read already)."""
    rows = list(ds.all_rows()) if rows is None else list(rows)
    n = len(rows)
    stopped = [r for r in rows if r.get("status") != "ok"]
    reasons = {}
    for r in stopped:
        reasons[r.get("stop_reason")] = reasons.get(r.get("stop_reason"), 0) + 1
    out = {"runs": n, "spec": {k: v for k, v in ds.manifest["spec"].items() if k not in ("K_c", "K_e")},
           "empirical_gain": _quantiles(r.get("empirical_gain") for r in rows),
           "settling_time": _quantiles(r.get("settling_time") for r in rows),
           "stopped": {"count": len(stopped), "share": len(stopped) / n if n else None,
                       "ci95": wilson(len(stopped), n), "reasons": reasons},
           "not_settled": sum(1 for r in rows if r.get("outcome") == "did not settle"),
           "l2_held_label": ("(52) has no input for what the camera gets wrong: with calibration errors its share "
                             "falls as the runs get longer; (52') is the bound that holds")}
    two = [r for r in rows if any(k.startswith("two_channel_held_") for k in r if r.get(k) is not None)]
    failed = [r.get("run") for r in two if not all(r[k] for k in r if k.startswith("two_channel_held_")
                                                   and r.get(k) is not None)]
    out["two_channel_held"] = len(two) - len(failed)
    out["two_channel_gamma_w"] = "twice each storage's own gamma"
    out["two_channel_checked"] = len(two)
    out["two_channel_failed_runs"] = failed  # a theorem: any entry here is a defect of vfcert
    if failed:
        import logging
        logging.getLogger("vfcert").error("(52') FAILED in runs %s: that is a defect of vfcert, please report it", failed)
    from vfcert.certify.kinds import KINDS
    for kind in (n for n, k in KINDS.items() if k.storage):
        used = [r.get(f"two_channel_budget_used_{kind}") for r in rows]
        if any(u is not None for u in used):
            out[f"two_channel_budget_used_{kind}"] = _quantiles(used)
    dev = [r.get("final_pose_prediction_error") for r in rows if r.get("outcome") == "ok"]
    dev = [d for d in dev if d is not None]
    if dev:
        out["final_pose_prediction"] = {
            "runs": len(dev), "max_relative_error": max(dev),
            "label": "settled runs: |e_r(T) - e_r*| / |e_r*| with e_r* the biased equilibrium of the run's calibration "
                     "error (vfcert calibration), solved exactly"}
    for kind in (n for n, k in KINDS.items() if k.storage):
        key = f"l2_held_{kind}"
        held = [r[key] for r in rows if r.get(key) is not None]
        if held:
            k = int(sum(held))
            out[f"l2_held_{kind}"] = {"count": k, "of": len(held), "share": k / len(held), "ci95": wilson(k, len(held))}
            out[f"max_budget_used_{kind}"] = _quantiles(r.get(f"max_budget_used_{kind}") for r in rows)
    return out
