"""A saved study's measured part re-run before ``report --load`` renders it: nothing forged shown as measured.

:func:`vfcert.reports.verify.verify_study` re-derives every certified number of a ``results.json``. This module
adds the simulated numbers: each row's paper-scenario and worst-case runs of the continuous loop (Section 6,
the check of (52) on both), the same runs and the frame-rate points on the study's camera, and the series the
figures draw (with the singular values of the linearised loop). The simulator is deterministic, so the runs
are made again from what the study was run from (each row's ``run_from`` record: gains, p_d, scenario, eps,
duration, loop configuration, camera, and a hash of those) and every number must agree with the file's to
1e-9 relative (:func:`vfcert.io.first_difference`): a bit-identical re-run passes, a forged number is refused
in one line naming the row and the first differing key.

A row's ``run_from`` must be what the row's gains and the study's parameters give (an older file without it is
re-run from the study's parameters). The proofs and the runs are independent pieces, run side by side on the
report's processes (:func:`vfcert.parallel.run_tasks`), so ``report --load`` takes about as long as the study.
A Monte-Carlo dataset's or a schedule's numbers saved in the file are refused unless their folder is given
again (``--montecarlo DIR``, ``--schedule DIR``): they are read and checked from there.
"""

from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np

from vfcert.errors import InvalidInputError
from vfcert.io import first_difference

__all__ = ["compare_measured", "loop_config", "measured_again", "verify_report"]

_AGAIN = "re-run vfcert report without --load"


def loop_config(params, source):
    """The :class:`vfcert.sim.loop.LoopConfig` whose ``params()`` is ``params`` (a saved study's ``config``), or refuse.

    Parameters
    ----------
    params : dict
        ``LoopConfig.params()`` as saved.
    source : str
        Named in the refusal.
    """
    from vfcert.reports.verify import _plain
    from vfcert.sim import LoopConfig
    try:
        size = params["image_size"]
        cfg = LoopConfig(features=np.array(params["features"], dtype=float), focal_length=params["focal_length"],
                         model_focal_length=params["model_focal_length"],
                         model_features=None if params["model_features"] is None
                         else np.array(params["model_features"], dtype=float),
                         step=params["step"], frame_rate=params["frame_rate"], noise_px=params["noise_px"],
                         image_size=None if size is None else tuple(size), cond_max=params["cond_max"],
                         error_max=params["error_max"], delay=params["delay"], jitter=params["jitter"],
                         seed=params["seed"], compiled="(numpy)" not in str(params["integrator"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidInputError(f"{source}: params.config is not a loop configuration ({type(exc).__name__}: "
                                f"{exc}); {_AGAIN}") from None
    hit = first_difference(_plain(params), _plain(cfg.params()), "params.config", name_keys=True)
    if hit:
        raise InvalidInputError(f"{source}: {hit} is not a loop configuration vfcert writes; {_AGAIN}")
    return cfg


def _proofs(d, source):
    """verify_study's refusal as a value (None when every certified number re-derives): a task's result."""
    from vfcert.reports.verify import verify_study
    try:
        verify_study(d, source)
    except InvalidInputError as exc:
        return str(exc)
    return None


def _certificate(K_c, K_e, p_d, R_d, camera):
    """A row's certificate as the study builds it (with the study camera's bound)."""
    from vfcert.certify.certificate import certify_gains, with_camera

    from vfcert.errors import VfcertError
    try:
        cert = certify_gains(K_c, K_e, p_d, R_d)
    except VfcertError as exc:  # the proofs' task says so too, in its own words: this is its stand-in
        return " ".join(str(exc).split())
    return cert if "sampled" in cert.bounds else with_camera(cert, camera)


def _measured(fresh_runs, camera_runs, curves, sigma, i):
    """Row ``i``'s measured part as :func:`vfcert.reports.study.run_study` records it."""
    from vfcert.reports.camera_study import camera_record
    runs = fresh_runs[i]
    return {"paper": runs["paper"], "worst": runs["worst"], "camera": camera_record(curves[i], camera_runs[i]),
            "series": {**runs["series"], **sigma[i]}}


def _value_at(d, path):
    """The value at a first_difference path (``a.b[2].c``), or None."""
    import re
    cur = d
    try:
        for name, index in re.findall(r"([^.\[\]]+)|\[(\d+)\]", path.split(" (keys")[0]):
            cur = cur[int(index)] if index else cur[name]
    except (KeyError, IndexError, TypeError):
        return None
    return cur if isinstance(cur, (int, float, str, bool)) or cur is None else None


def verify_report(d, source, workers=None, given=()):
    """Re-derive every certified number and re-run every simulation of a study's content ``d``, or refuse.

    Parameters
    ----------
    d : dict
        A ``results.json`` content, its schema validated.
    source : str
        Named in the refusal.
    workers : int | None
        Processes (:func:`vfcert.parallel.run_tasks`; the same numbers on one or several).
    given : collection of str
        The saved datasets replaced by a folder given now (``"montecarlo"``, ``"schedule"``).

    Raises
    ------
    InvalidInputError
        One line: the row and the first key whose number is not what its gains (proofs) or a re-run
        (simulations) give.
    """
    params = d["params"]
    for key, option in (("montecarlo", "--montecarlo"), ("schedule", "--schedule")):
        if key in params and key not in given:
            raise InvalidInputError(f"{source} holds a {key} dataset's numbers, which --load cannot check: give its "
                                    f"folder again with {option} DIR (it is read and checked from there)")
    compare_measured(d, measured_again(_with_r_d(d), source, workers), source)


def _with_r_d(d):
    """``d`` with R_d = I in each region of attraction saved before the region recorded it (the study's R_d)."""
    import copy

    def old(row):
        rl = row.get("real_loop")
        return isinstance(rl, dict) and rl.get("kind") == "vfcert-roa" and "R_d" not in rl
    if not any(old(row) for row in d["rows"]):
        return d
    d = copy.deepcopy(d)
    for row in d["rows"]:
        if old(row):
            row["real_loop"]["R_d"] = np.eye(3).tolist()
    return d


def measured_again(d, source, workers=None):
    """Each row's measured part (``paper``, ``worst``, ``camera``, ``series``) made again from what it was run from.

    The rows' ``run_from`` records are checked first (they must be what the row's gains and the study's
    parameters give); the proofs (:func:`vfcert.reports.verify.verify_study`) run beside the simulations and
    a refusal of theirs is raised here.

    Parameters
    ----------
    d : dict
        A ``results.json`` content, its schema validated.
    source : str
        Named in a refusal.
    workers : int | None
        Processes (:func:`vfcert.parallel.run_tasks`).

    Returns
    -------
    list of dict
        One per row, as :func:`compare_measured` takes them.
    """
    from vfcert.certify.sampled.bracket import Camera
    from vfcert.reports.study import run_record
    from vfcert.reports.verify import _arrays
    params = d["params"]
    try:
        config = loop_config(params["config"], source)
        cam = params["camera"]
        camera = Camera(cam["frame_rate"], cam["delay"])
        p_d = np.array(params["p_d"], dtype=float)
        eps, duration = float(params["eps"]), float(params["duration"])
        rows = d["rows"]
        gains = [_arrays(row["certificate"], source, row.get("name")) for row in rows]
        for row, (K_c, K_e, _, _) in zip(rows, gains):  # what the runs are made from, before any is made
            fresh = run_record(SimpleNamespace(K_c=K_c, K_e=K_e), p_d, camera, eps, duration, config)
            if "run_from" in row:
                hit = first_difference(row["run_from"], fresh, "run_from", name_keys=True)
                if hit:
                    raise InvalidInputError(f"{source}: row {row.get('name')!r}: {hit} is not what its gains and "
                                            f"the study's parameters give: runs of other inputs; {_AGAIN}")
    except InvalidInputError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise InvalidInputError(f"{source}: malformed study ({type(exc).__name__}: {exc}); {_AGAIN}") from None
    return _run_again(d, source, gains, p_d, camera, eps, duration, config, workers)


def _run_again(d, source, gains, p_d, camera, eps, duration, config, workers):
    """The proofs (verify_study, refused here) and each row's measured part made again, side by side."""
    from vfcert.reports.camera_study import camera_curve, camera_runs
    from vfcert.reports.study import _continuous_runs, _sigma_all

    from vfcert.parallel import Task, run_tasks
    n = len(gains)
    joined: dict = {}
    lock = threading.Lock()

    def then(i):
        def add(cert):
            with lock:
                joined[i] = cert
                if len(joined) < n or any(isinstance(c, str) for c in joined.values()):
                    return []
            certs = [joined[j] for j in range(n)]
            return [Task("camera runs", camera_runs, (certs, p_d, camera, eps, duration, config)),
                    Task("runs", _continuous_runs, (certs, p_d, duration, config, eps, False)),
                    *[Task(("curve", j), camera_curve, (c, p_d, camera)) for j, c in enumerate(certs)],
                    Task("sigma", _sigma_all, (certs,))]
        return add
    tasks = [Task("proofs", _proofs, (d, source))]
    tasks += [Task(("cert", i), _certificate, (K_c, K_e, p_d, R_d, camera), then(i))
              for i, (K_c, K_e, _, R_d) in enumerate(gains)]
    done = run_tasks(tasks, workers)
    if done["proofs"]:
        raise InvalidInputError(done["proofs"])
    failed = [c for c in (done[("cert", i)] for i in range(n)) if isinstance(c, str)]
    if failed:
        raise InvalidInputError(f"{source}: does not re-derive from its gains ({failed[0]})")
    curves = [done[("curve", i)] for i in range(n)]
    return [_measured(done["runs"], done["camera runs"], curves, done["sigma"], i) for i in range(n)]


def compare_measured(d, fresh, source):
    """Refuse (one line, the row and the first differing key with both numbers) a measured part not re-run.

    Parameters
    ----------
    d : dict
        A ``results.json`` content.
    fresh : list of dict
        Each row's ``paper``, ``worst``, ``camera`` and ``series`` as the re-run gives them.
    source : str
        Named in the refusal.
    """
    from vfcert.reports.verify import _plain
    for row, again_row in zip(d["rows"], fresh):
        for part, value in again_row.items():
            if part not in row and part == "camera":
                continue  # an older file without the camera's record: nothing of it is shown
            stored, again = _plain(row.get(part)), _plain(value)
            hit = first_difference(stored, again, part, name_keys=True)
            if hit:
                a, b = _value_at({part: stored}, hit), _value_at({part: again}, hit)
                said = f" ({a!r} in the file, {b!r} re-run)" if a is not None or b is not None else ""
                raise InvalidInputError(f"{source}: row {row.get('name')!r}: {hit}{said} is not what a re-run of "
                                        f"its simulations gives: the file was edited or its runs are not these "
                                        f"gains'; {_AGAIN}")
