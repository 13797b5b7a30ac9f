"""The default study: certified against simulated for three gain sets (the expensive part).

A :class:`Study` holds every number and (down-sampled) series the renderers
need, and saves to / loads from JSON so that a report re-renders without
recomputing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, timezone
import json
import math
import os
import sys
import threading

from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from vfcert.certify import K, Limits, certify_gains, design
from vfcert.certify.certificate import sigma_response, with_camera
from vfcert.certify.files.gainset import load_gainset
from vfcert.certify.sampled.bracket import Camera
from vfcert.certify.region.sweep import sweep
from vfcert.errors import InvalidInputError
from vfcert.io import atomic_write, json_safe, package_versions, validate_schema
from vfcert.progress import log
from vfcert.sim import LoopConfig, PaperScenario, check_l2, simulate_batch, worst_case
from vfcert.sim.result import storage_kinds
from vfcert.parallel import Task, default_workers, run_tasks
from vfcert.reports.camera_study import camera_curve, camera_record, camera_runs, real_loop_camera_record

__all__ = ["Study", "run_study", "run_record", "DEFAULT_LIMITS", "DEFAULT_CAMERA", "PAPER_SETS"]

PAPER_SETS = [("paper, γ = 0.61", 24.0, 2.4), ("paper, γ = 0.21", 72.0, 24.0)]
DEFAULT_LIMITS = Limits(kc_max=100.0, ke_max=100.0, rate_max=60.0)
DEFAULT_CAMERA = Camera(30.0, 1)
SCHEMA = "vfcert.study/1"
_KEEP = 600  # points kept per series for the figures


def _thin(t, *arrays):
    idx = np.unique(np.linspace(0, len(t) - 1, min(_KEEP, len(t))).round().astype(int))
    return [np.asarray(t)[idx].tolist()] + [np.asarray(a)[idx].tolist() for a in arrays]


@dataclass(frozen=True)
class Study:
    """All results of a report, JSON-serialisable (rows are the JSON records of each gain set).

    Attributes
    ----------
    rows : list of dict
        One record per gain set: certificate, camera verdict, region, simulations.
    sweep : dict
        The best certified gamma over the report's grid of reference positions.
    params : dict
        The study's inputs (pose, limits, camera, loop configuration).
    provenance : dict
        Versions, platform and time of the run.
    """

    rows: list
    sweep: dict
    params: dict
    provenance: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The ``results.json`` content (strict JSON: a non-finite number becomes null)."""
        return json_safe({"schema": SCHEMA, "rows": self.rows, "sweep": self.sweep,
                          "params": self.params, "provenance": self.provenance})

    @classmethod
    def from_dict(cls, d: dict, source: str = "<dict>") -> Study:
        """A Study from :meth:`to_dict`'s form, checked against ``study.schema.json``.

        Parameters
        ----------
        d : dict
            A ``results.json`` content.
        source : str
            Named in error messages.
        """
        if not isinstance(d, dict) or d.get("schema") != SCHEMA:
            raise InvalidInputError(f"{source} is not a vfcert study results file (schema {SCHEMA})")
        validate_schema(d, "study", source)
        return cls(rows=d["rows"], sweep=d["sweep"], params=d["params"], provenance=d["provenance"])

    def save(self, path: str | os.PathLike) -> None:
        """Write ``results.json`` atomically.

        Parameters
        ----------
        path : str or path-like
        """
        atomic_write(path, json.dumps(self.to_dict(), allow_nan=False) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> Study:
        """A study saved by :meth:`save`, checked against its schema.

        Parameters
        ----------
        path : str or path-like
        """
        from vfcert.io import check_set, read_bounded, strict_json_loads
        data = read_bounded(path, "results file")  # a FIFO or a device is refused, not waited on
        try:
            d = strict_json_loads(data)
        except (ValueError, RecursionError) as exc:
            raise InvalidInputError(f"cannot load results {path}: {exc}") from None
        check_set(path)  # results.json of a report folder: the set's own, not a half-written set's
        return cls.from_dict(d, str(path))

    def __repr__(self):
        return f"Study({len(self.rows)} gain sets: {', '.join(r['name'] for r in self.rows)})"


def _noise_record(cert):
    """The gamma_w - gamma_n frontier of a gain set (None when its K_e has no measurement channel)."""
    from vfcert.errors import VfcertError
    try:
        return [p.to_dict() for p in cert.frontier()]
    except VfcertError:
        return None


def _calibration_record(cert, camera):
    """The calibration table's row: the default box (2 % focal, 2 mm layout) on the study's camera."""
    from vfcert.errors import VfcertError
    from vfcert.sim.calibration.box import calibration_analysis
    try:
        return calibration_analysis(cert.K_c, cert.K_e, cert.p_d, frame_rate=camera.frame_rate, delay=camera.delay,
                                    R_d=cert.R_d).to_dict()
    except VfcertError as exc:
        return {"reason": str(exc)}


def _region_record(cert):
    """Theorem 2 over the default box around p_d: x, y within 0.2 m, z from 0.8 to 1.25 times z_d."""
    from vfcert.certify.region.polytope import box_region, certify_region
    from vfcert.errors import VfcertError
    x, y, z = cert.p_d
    box = [x - 0.2, x + 0.2, y - 0.2, y + 0.2, 0.8 * z, 1.25 * z]
    try:
        return certify_region(cert.K_c, cert.K_e, box_region(box)).to_dict()
    except VfcertError as exc:
        return {"region": {"box": box}, "gamma_theorem2_region": None, "reason": str(exc)}


def _region_of_attraction(cert):
    """``("done", record)``, or ``("boundary", region)`` when the region's boundary is to be simulated."""
    from vfcert.errors import VfcertError
    from vfcert.sim.roa.analysis import region_of_attraction
    try:
        res = region_of_attraction(cert.K_c, cert.K_e, cert.p_d, R_d=cert.R_d, samples=1500)
    except VfcertError as exc:
        return "done", {"reason": str(exc)}
    return ("boundary", res) if res.level_proven > 0 else ("done", res.to_dict())


def _regions_of_attraction(certs):
    """:func:`_region_of_attraction` of every gain set, in one process: they share the pose's proofs and samples."""
    return [_region_of_attraction(c) for c in certs]


def _boundary_record(res):
    """The region's record with a few runs from its boundary."""
    import dataclasses
    from vfcert.errors import VfcertError
    from vfcert.sim.roa.boundary import simulate_boundary
    try:
        return dataclasses.replace(res, simulation=simulate_boundary(res, N=4, directions=1, slice_points=6)).to_dict()
    except VfcertError as exc:
        return {"reason": str(exc)}


def _real_loop_record(cert):
    """vfcert roa for the gain set on the default camera (640 x 480 px, 800 px), with a few runs from its boundary."""
    what, value = _region_of_attraction(cert)
    return _boundary_record(value) if what == "boundary" else value


def _run_parts(cert, paper_run, worst_run, eps):
    """A row's simulated part in continuous time: the check of (52) on both runs and the figures' series."""
    kinds = storage_kinds(cert)
    l2 = {k: check_l2(paper_run, cert, k).to_dict() for k in kinds}
    lw = {k: check_l2(worst_run, cert, k).to_dict() for k in kinds}
    s, w = paper_run.series, worst_run.series
    I = w["integrals"]
    ratio = np.sqrt(np.divide(I[:, 0], I[:, 1], out=np.zeros(len(I)), where=I[:, 1] > 0))
    e_norm = np.linalg.norm(np.concatenate([s["e_c"], s["e_e"]], 1), axis=1)
    budgets = {k: cert.gamma(k) ** 2 * s["integrals"][:, 1] + 2 * l2[k]["V0"] for k in kinds}
    meas_err = np.linalg.norm(s["e_e_meas"] - s["e_e"], axis=1)
    t, e_r, en, ie, me, fx, *bs = _thin(paper_run.t, s["e_r"], e_norm, s["integrals"][:, 0],
                                        meas_err, s["f"], *budgets.values())
    tw, rw = _thin(worst_run.t, ratio)
    return {"paper": {"summary": paper_run.summary, "status": paper_run.status, "l2": l2},
            "worst": {"summary": worst_run.summary, "status": worst_run.status, "l2": lw, "eps": eps,
                      "ratio_final": float(ratio[-1])},
            "series": {"t": t, "e_r": e_r, "e_norm": en, "int_e2": ie,
                       **{f"budget_{k}": b for k, b in zip(budgets, bs)}, "measurement_error": me, "f": fx,
                       "t_worst": tw, "ratio_worst": rw}}


def run_record(cert, p_d, camera, eps, duration, config):
    """What a row's simulations were run from, and a hash of it: the record a re-run starts from.

    The paper scenario (Section 6) and the worst case of the continuous loop, the same two and the
    frame-rate points on the study's camera are all run from these inputs (the simulator is
    deterministic: the same inputs give the same runs, bit for bit).

    Parameters
    ----------
    cert : Certificate
        The row's gain set (K_c, K_e of (22)-(23)).
    p_d : array_like, shape (3,)
        The reference position of the runs (R_d = I).
    camera : Camera
        The study's camera.
    eps : float
        Size of the worst-case target twist.
    duration : float
        Length of each run [s].
    config : vfcert.sim.LoopConfig
        The continuous loop's configuration (the camera's runs derive theirs from it).

    Returns
    -------
    dict
        ``K_c``, ``K_e``, ``p_d``, ``R_d``, ``scenario``, ``eps``, ``duration``, ``config``, ``camera``,
        ``camera_rates`` and ``sha256`` (of the others, as canonical JSON).
    """
    import hashlib
    from vfcert.reports.camera_study import DEFAULT_CAMERA_RATES
    rec = {"K_c": np.asarray(cert.K_c, dtype=float).tolist(), "K_e": np.asarray(cert.K_e, dtype=float).tolist(),
           "p_d": np.asarray(p_d, dtype=float).tolist(), "R_d": np.eye(3).tolist(),
           "scenario": PaperScenario(duration=duration).params(), "eps": float(eps), "duration": float(duration),
           "config": config.params(), "camera": {"frame_rate": camera.frame_rate, "delay": camera.delay},
           "camera_rates": list(DEFAULT_CAMERA_RATES)}
    rec = json_safe(rec)
    rec["sha256"] = hashlib.sha256(json.dumps(rec, sort_keys=True, allow_nan=False).encode()).hexdigest()
    return rec


def _sigma_series(cert):
    """The singular values of the linearised loop over frequency (the figure's)."""
    omegas = np.logspace(-1, 3, 120)
    sig = sigma_response(K(cert.K_c, cert.K_e_certified, cert.p_d), omegas)
    return {"omega": omegas.tolist(), "sigma": sig[:, :6].tolist()}


def _row(name, cert, origin, extras, runs, camera_record, sigma):
    """One gain set's record, its keys in the order results.json has always had them."""
    return {
        "name": name, "origin": origin, "certificate": cert.to_dict(),
        "noise": extras["noise"], "region": extras["region"], "calibration": extras["calibration"],
        "real_loop": extras["real_loop"], "real_loop_camera": extras["real_loop_camera"],
        "paper": runs["paper"], "worst": runs["worst"], "camera": camera_record,
        "series": {**runs["series"], **sigma},
    }


def _continuous_runs(certs, p_d, duration, config, eps, progress):
    """The paper scenario and the worst case in continuous time, as each row's simulated part."""
    Kc = np.stack([c.K_c for c in certs])
    Ke = np.stack([c.K_e for c in certs])
    paper_runs = simulate_batch(Kc, Ke, p_d, PaperScenario(duration=duration), config, progress=progress)
    Ks = np.stack([K(c.K_c, c.K_e, p_d) for c in certs])
    worst_runs = simulate_batch(Kc, Ke, p_d, worst_case(Ks, eps=eps, duration=duration), config,
                                init={"p_wc": np.zeros(3), "R_wc": np.eye(3), "p_bar": p_d, "R_bar": np.eye(3)},
                                progress=progress)
    return [_run_parts(c, pr, wr, eps) for c, pr, wr in zip(certs, paper_runs, worst_runs)]


def _sweep_record(xs, zs):
    sw = sweep(xs, [0.0], zs, "scalar", Limits(kc_max=24.0, ke_max=2.4))
    return {"x": sw.positions[:, 0].tolist(), "z": sw.positions[:, 2].tolist(),
            "gamma": [g if math.isfinite(g) else None for g in sw.gamma_theorem2.tolist()]}


def _sigma_all(certs):
    return [_sigma_series(c) for c in certs]


def _small_record(cert):
    return {"noise": _noise_record(cert), "region": _region_record(cert)}


def _then_boundaries(found):
    """The boundary runs of each region that has one, as tasks of their own (the longest pieces of the study)."""
    return [Task(("real_loop", i), _boundary_record, (v,)) for i, (what, v) in enumerate(found) if what == "boundary"]


def _then_real_loop(certs, camera):
    """After the regions: each set's proof on the study's camera from its continuous region (the longer pieces,
    first; below F_min nothing to do), then the boundary runs (:func:`_then_boundaries`)."""
    def then(found):
        return [Task(("real_loop_camera", i), real_loop_camera_record, (v, camera, c.R_d))
                for i, ((_, v), c) in enumerate(zip(found, certs))] + _then_boundaries(found)
    return then


def _certify_paper(kc, ke, p_d):
    return certify_gains(kc * np.eye(6), ke * np.eye(6), p_d)


def _design_rate_limited(p_d, limits):
    return design(p_d, "diagonal", limits, certificate="tight").certificate


def _design_for_camera(p_d, limits, camera):
    """The set designed for the study's camera, and its camera record (a design for a camera always has one)."""
    dc = design(p_d, "diagonal", Limits(kc_max=limits.kc_max, ke_max=limits.ke_max), certificate="tight",
                camera=camera)
    return dc.certificate, dc.camera or {}


def _study_tasks(certs, p_d, camera, eps, duration, config, bars, xs, zs):
    """The study's independent pieces, the longest first (run_tasks hands them out in this order); each returns
    what its rows need, so the numbers are the same on one process or several."""
    tasks = [Task("regions", _regions_of_attraction, (certs,), _then_real_loop(certs, camera))]  # one pose's proofs
    tasks += [Task(("calibration", i), _calibration_record, (c, camera)) for i, c in enumerate(certs)]
    tasks += [Task(("curve", i), camera_curve, (c, p_d, camera)) for i, c in enumerate(certs)]
    tasks += [Task("camera runs", camera_runs, (certs, p_d, camera, eps, duration, config, bars)),
              Task("runs", _continuous_runs, (certs, p_d, duration, config, eps, bars)),
              Task("sigma", _sigma_all, (certs,))]
    tasks += [Task(("small", i), _small_record, (c,)) for i, c in enumerate(certs)]
    tasks += [Task("sweep", _sweep_record, (xs, zs))]
    return tasks


def _compile_first(config, camera, progress):
    """On an install's first run, compile the simulator's kernels here once, before the helpers fork."""
    from vfcert.sim.kernel import needs_compiling
    from vfcert.sim.scenarios import StaticScenario
    from vfcert.reports.camera_study import _sampled_config
    if not (config.uses_kernel and needs_compiling()):
        return
    if progress:
        log.info("preparing the compiled simulator (compiled once per install)...")
    K1 = np.eye(6)[None]
    for cfg in (config, _sampled_config(config, camera.frame_rate, camera.delay)):
        simulate_batch(K1, K1, (0.0, 0.0, 1.0), StaticScenario(duration=4 * cfg.step if cfg.frame_rate is None
                                                                     else 2.0 / cfg.frame_rate), cfg)


def run_study(gain_files: Sequence[str] = (), p_d: ArrayLike = (0.0, 0.0, 1.0), limits: Limits = DEFAULT_LIMITS,
              config: LoopConfig | None = None, eps: float = 0.02, duration: float = 8.0, progress: bool = True,
              sweep_grid: tuple[int, int] = (7, 6), camera: Camera = DEFAULT_CAMERA,
              workers: int | None = None) -> Study:
    """Certify, design and simulate the report's gain sets.

    Parameters
    ----------
    gain_files : sequence of paths
        Extra (or, when given, replacing the designed) gain sets from files.
    p_d : array_like, shape (3,)
        Reference position [m].
    limits : Limits
        Limits of the designed gain sets.
    config : vfcert.sim.LoopConfig
    eps : float
        Size of the worst-case target twist.
    duration : float
        Length of each simulated run [s].
    progress : bool
        Progress on stderr.
    sweep_grid : (int, int)
        Points in x and z of the sweep of reference positions.
    camera : vfcert.certify.sampled.bracket.Camera
        The study's camera (default 30 Hz, one frame of latency): every gain set gets
        its verdict on it, a set designed for it joins the study, and the paper
        scenario and the worst case are simulated with it too.
    workers : int | None
        Processes the study runs on (:func:`vfcert.parallel.run_tasks`: this one and forked
        helpers, the same numbers as one process); default 2 on a machine of 2 cores or more.
    """
    config = config or LoopConfig(step=4e-3)
    p_d = np.asarray(p_d, dtype=float)  # type: ignore[assignment]  # ArrayLike in, an array from here
    steps = ["certify and design", "simulate and certify: paper scenario, worst case, camera, sweep, calibration, "
             "region, frontier, real loop"]

    def say(i, processes=1):
        if progress:
            log.info("[%d/%d] %s%s...", i + 1, len(steps), steps[i],
                     f" (on {processes} processes)" if processes > 1 else "")

    n_proc = default_workers(workers)
    bars = progress and n_proc == 1  # progress bars from one process only
    file_sets = []  # read and checked before any work: a file at another p_d is refused at once
    for path in gain_files or ():
        content, cert = load_gainset(path)
        if not np.allclose(cert.p_d, p_d):
            raise InvalidInputError(f"{path} is certified at p_d = {cert.p_d.tolist()}, the report uses {p_d.tolist()}")
        file_sets.append((f"file {path}", cert, f"gain set from {path}"))
    say(0, n_proc)
    xs = np.linspace(-0.6, 0.6, sweep_grid[0])
    zs = np.linspace(0.4, 2.0, sweep_grid[1])
    first = [Task(("paper", i), _certify_paper, (kc, ke, p_d)) for i, (_, kc, ke) in enumerate(PAPER_SETS)]
    if not gain_files:
        first.append(Task("designed", _design_rate_limited, (p_d, limits)))
    first.append(Task("designed for the camera", _design_for_camera, (p_d, limits, camera)))
    # the certificates and designs first, side by side; once the last is in, the rest of the study
    joined: dict = {}
    lock = threading.Lock()

    def then(key):
        def add(value):
            with lock:
                joined[key] = value
                if len(joined) < len(first):
                    return []
            sets = [(name, joined[("paper", i)], f"K_c = {kc:g} I, K_e = {ke:g} I (Section 6)")
                    for i, (name, kc, ke) in enumerate(PAPER_SETS)]
            if gain_files:
                sets += file_sets
            else:
                sets.append(("designed (rate ≤ 60 1/s)", joined["designed"],
                             f"vfcert design: diagonal, tight certificate, kc_max = {limits.kc_max:g}, "
                             f"ke_max = {limits.ke_max:g}, rate_max = {limits.rate_max:g} 1/s"))
            cert, record = joined["designed for the camera"]
            sets.append((f"designed for {camera.frame_rate:g} Hz, d = {camera.delay}", cert,
                         f"vfcert design: diagonal, tight certificate, kc_max = {limits.kc_max:g}, "
                         f"ke_max = {limits.ke_max:g}, camera {camera.frame_rate:g} Hz with {camera.delay} frame(s) "
                         f"of latency (lambda_max(K) <= {record['rate_bound']:.4g} 1/s, mu = "
                         f"{record['stability_margin']:g})"))
            joined["sets"] = [(n, c if "sampled" in c.bounds else with_camera(c, camera), o) for n, c, o in sets]
            say(1, n_proc)
            return _study_tasks([c for _, c, _ in joined["sets"]], p_d, camera, eps, duration, config, bars, xs, zs)
        return add
    first = [Task(t.key, t.fn, t.args, then(t.key)) for t in first]
    if n_proc > 1:
        _compile_first(config, camera, progress)
    done = run_tasks(first, n_proc)
    sets = joined["sets"]
    real_loop = [done[("real_loop", i)] if what == "boundary" else v for i, (what, v) in enumerate(done["regions"])]
    rows = [_row(n, c, o, {**done[("small", i)], "calibration": done[("calibration", i)], "real_loop": real_loop[i],
                  "real_loop_camera": done[("real_loop_camera", i)]},
                 done["runs"][i], camera_record(done[("curve", i)], done["camera runs"][i]), done["sigma"][i])
            for i, (n, c, o) in enumerate(sets)]
    rows = [{**r, "run_from": run_record(c, p_d, camera, eps, duration, config)} for r, (_, c, _) in zip(rows, sets)]
    params = {"p_d": p_d.tolist(), "R_d": np.eye(3).tolist(), "limits": limits.to_dict(),
              "config": config.params(), "eps": eps, "duration": duration,
              "camera": {"frame_rate": camera.frame_rate, "delay": camera.delay},
              "scenario": PaperScenario(duration=duration).params(),
              "sweep": {"x": xs.tolist(), "y": [0.0], "z": zs.tolist(), "structure": "scalar",
                        "limits": {"kc_max": 24.0, "ke_max": 2.4}}}
    argv = " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith("vfcert") else "report"
    prov = {"versions": package_versions(), "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "command": "vfcert " + (argv or "report"),
            "assumptions": [
                "Fig. 4 (the nine feature points) is not in the paper's text: a planar 3x3 grid, "
                "pitch 0.1 m, in the object's x-y plane, centred on the object origin.",
                "The image Jacobian uses the corrected L_i of (31) (vfcert docs, theory: the closed loop).",
                "The target's body velocity is computed from the closed-form pose, "
                "omega_wo = J_r(xi) xi_dot.",
                "The paper's continuous-time loop, and beside it the loop with the study's camera "
                f"({camera.frame_rate:g} Hz, {camera.delay} frame(s) of latency: inputs held over a frame, "
                "computed from the image that many frames earlier, zero until the first image arrives); "
                "no pixel noise.",
                "gamma sampled is the L2-gain of the linearised sampled loop: exact for it, a floor for "
                "the nonlinear sampled loop, not a certificate of it.",
                "The worst-case target moves with the constant body twist eps*v1, v1 the top right "
                "singular vector of K^-1 E0, from e(0) = 0."]}
    return Study(rows=rows, sweep=done["sweep"], params=params, provenance=prov)
