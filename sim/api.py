"""Run the loop: single runs and batches in lock-step, with results and a progress bar."""


from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from vfcert.camera import check_camera
from vfcert.errors import InvalidInputError
from vfcert.progress import log, progress_bar
from vfcert.validate import as_gain, as_pose_position, as_real_array
from vfcert.sim.loop import LoopConfig, check_run_size, simulate_arrays
from vfcert.sim.result import SimResult, summarise

__all__ = ["simulate", "simulate_batch", "PAPER_INITIAL"]

# Section 6: p_wc(0) = 0, R_wc(0) = I, p_bar(0) = [0, 0, 1], R_bar(0) = I
PAPER_INITIAL = {"p_wc": np.zeros(3), "R_wc": np.eye(3), "p_bar": np.array([0, 0, 1.0]),
                 "R_bar": np.eye(3)}
_compile_announced = False


def _needs_compiling():
    from vfcert.sim.kernel import needs_compiling
    return needs_compiling()


def _bar(progress, desc, compiled):
    global _compile_announced
    if not progress:
        return None, None
    if compiled and not _compile_announced and _needs_compiling():
        # numba compiles the kernel on an install's first run (about 15 s) and loads
        # it from the per-user cache (vfcert.cache) afterwards: say so rather than show a bar that stalls
        log.info("preparing the compiled simulator (compiled once per install)...")
        _compile_announced = True
    bar = progress_bar(total=100, desc=desc, unit="%", leave=False)
    if bar is None:
        return None, None
    state = {"last": 0}

    def update(k, T):
        pct = int(100 * (k + 1) / T)
        if pct > state["last"]:
            bar.update(pct - state["last"])
            state["last"] = pct
    return update, bar


def _scenario(scenario, K_c, K_e, p_d, duration=None):
    if not isinstance(scenario, str):
        return scenario
    from vfcert.certify.model import K
    from vfcert.sim.scenarios import make_scenario
    Ks = np.stack([K(a, b, p) for a, b, p in zip(K_c, K_e, np.broadcast_to(p_d, (len(K_c), 3)))])
    return make_scenario(scenario, Ks, duration)


def _noise_rms(K_c, K_e, p_d, config):
    """The steady-state RMS of e that the pixel noise alone causes (the settling band's width), or None."""
    if not config.noise_px or config.frame_rate is None:
        return None
    from vfcert.errors import VfcertError
    from vfcert.sim.calibration.equilibrium import FOCAL_LENGTH, pixel_noise_rms
    try:  # the noise in pixels at the camera's focal length, as the calibration module's 800 px sees it
        return pixel_noise_rms(K_c, K_e, p_d, config.noise_px * FOCAL_LENGTH / config.focal_length,
                               config.frame_rate, config.delay)["rms_e"]
    except VfcertError:  # the linearised loop is unstable at this rate: no steady state, no band
        return None


def simulate_batch(K_c: ArrayLike, K_e: ArrayLike, p_d: ArrayLike = (0.0, 0.0, 1.0), scenario: Any = "paper",
                   config: LoopConfig | None = None, R_d: ArrayLike | None = None, init: dict | None = None,
                   progress: bool = False) -> list[SimResult]:
    """Run N loops in lock-step (vectorised over the leading axis of the gains).

    Parameters
    ----------
    K_c, K_e : array_like, shape (N, 6, 6)
    p_d : array_like, shape (3,) or (N, 3)
        Reference position [m] (default the paper's ``[0, 0, 1]``).
    scenario : str or vfcert.sim.scenarios.Scenario
        A name of :data:`vfcert.sim.scenarios.SCENARIOS` (default ``"paper"``) or
        a scenario object (batched or broadcasting).
    config : LoopConfig | None
    R_d : array_like (3, 3), optional
    init : dict, optional
        Initial ``p_wc, R_wc, p_bar, R_bar`` (default: the paper's).
    progress : bool
        A progress bar on a terminal or in a notebook (:func:`vfcert.progress.progress_bar`).

    Returns
    -------
    list of SimResult
    """
    config = config or LoopConfig()
    if not isinstance(config, LoopConfig):
        raise InvalidInputError(f"config must be a vfcert.LoopConfig, got {type(config).__name__}")
    p_arr = np.asarray(as_real_array(p_d, "p_d"))
    for p in p_arr.reshape(-1, 3) if p_arr.ndim == 2 and p_arr.shape[-1:] == (3,) else [p_arr]:
        # a target of a few pixels at the reference is a focal length in the wrong unit
        check_camera(config.focal_length, config.image_size, config.features, as_pose_position(p), R_d)
    try:
        K_c = np.asarray(K_c, dtype=float).reshape(-1, 6, 6)
        K_e = np.asarray(K_e, dtype=float).reshape(-1, 6, 6)
    except (TypeError, ValueError):
        raise InvalidInputError("K_c and K_e batches must have shape (N, 6, 6)") from None
    if K_c.shape != K_e.shape:
        raise InvalidInputError("K_c and K_e batches must have the same length")
    if p_arr.ndim == 2 and p_arr.shape[0] != K_c.shape[0]:
        raise InvalidInputError(f"p_d has {p_arr.shape[0]} rows for {K_c.shape[0]} gain sets")
    for i in range(K_c.shape[0]):
        as_gain(K_c[i], "K_c"), as_gain(K_e[i], "K_e")
    scenario = _scenario(scenario, K_c, K_e, p_d)
    # refused before any announcement or allocation
    check_run_size(K_c.shape[0], scenario.duration, config, np.asarray(config.features).shape[0],
                   scenario.breakpoints)
    compiled = config.frame_rate is None and config.compiled
    update, bar = _bar(progress, f"simulate {scenario.name}", compiled)
    try:
        final: dict = {}
        t, rec, integrals, stop = simulate_arrays(K_c, K_e, p_d, scenario, config, R_d,
                                                  init or PAPER_INITIAL, update, final=final)
    finally:
        if bar is not None:
            bar.close()
    out = []
    params = {"scenario": scenario.params(), "config": config.params()}
    for i in range(K_c.shape[0]):
        n = stop[i][0] + 1 if stop[i] else len(t)
        series = {k: v[i, :n] for k, v in rec.items()}
        series["integrals"] = integrals[i, :n]
        summary = summarise(t[:n], series, integrals[i, :n], scenario.moving_until,
                            _noise_rms(K_c[i], K_e[i], np.broadcast_to(p_d, (K_c.shape[0], 3))[i], config))
        summary["stopped"] = stop[i][1] if stop[i] else None
        summary["final_state"] = {k: v[i].tolist() for k, v in final.items()}  # the init of a run that goes on
        out.append(SimResult(t=t[:n].copy(), series=series, summary=summary,
                             status=stop[i][1] if stop[i] else "ok",
                             params={**params, "K_c": K_c[i].tolist(), "K_e": K_e[i].tolist(),
                                     "p_d": np.broadcast_to(p_d, (K_c.shape[0], 3))[i].tolist()}))
    return out


def simulate(K_c: ArrayLike, K_e: ArrayLike, p_d: ArrayLike = (0.0, 0.0, 1.0), scenario: Any = "paper",
             config: LoopConfig | None = None, R_d: ArrayLike | None = None, init: dict | None = None,
             progress: bool = False) -> SimResult:
    """One run of the nonlinear loop; see :func:`simulate_batch`.

    Parameters
    ----------
    K_c, K_e : float, six numbers or array_like (6, 6)
        Gains of the control law (46): ``k`` is ``k I6``, six numbers the diagonal.
    p_d : array_like, shape (3,)
        Reference position [m] (default the paper's ``[0, 0, 1]``).
    scenario : str or vfcert.sim.scenarios.Scenario
        A name of :data:`vfcert.sim.scenarios.SCENARIOS` or a scenario object.
    config : LoopConfig | None
        Camera and integration settings (default: the continuous loop).
    R_d : array_like (3, 3), optional
        Reference rotation (default the identity).
    init : dict, optional
        Initial ``p_wc, R_wc, p_bar, R_bar`` (default: the paper's).
    progress : bool
        A progress bar.

    Returns
    -------
    SimResult

    Examples
    --------
    >>> run = simulate(24, 2.4)                      # doctest: +SKIP
    >>> run.summary["empirical_gain"]                 # doctest: +SKIP
    """
    Kc, Ke = as_gain(K_c, "K_c"), as_gain(K_e, "K_e")
    return simulate_batch(Kc[None], Ke[None], p_d, scenario, config, R_d, init, progress)[0]
