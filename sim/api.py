"""Run the loop: single runs, batches in lock-step, with results and a progress bar."""

import numpy as np

from certify.errors import InvalidInputError
from certify.model import as_gain
from .loop import LoopConfig, simulate_arrays
from .result import SimResult, summarise

__all__ = ["simulate", "simulate_batch", "PAPER_INITIAL"]

# Section 6: p_wc(0) = 0, R_wc(0) = I, p_bar(0) = [0, 0, 1], R_bar(0) = I
PAPER_INITIAL = {"p_wc": np.zeros(3), "R_wc": np.eye(3), "p_bar": np.array([0, 0, 1.0]),
                 "R_bar": np.eye(3)}


def _bar(progress, total_desc):
    if not progress:
        return None, None
    from tqdm import tqdm
    bar = tqdm(total=100, desc=total_desc, unit="%", leave=False)
    state = {"last": 0}

    def update(k, T):
        pct = int(100 * (k + 1) / T)
        if pct > state["last"]:
            bar.update(pct - state["last"])
            state["last"] = pct
    return update, bar


def simulate_batch(K_c, K_e, p_d, scenario, config=None, R_d=None, init=None, progress=False):
    """Run N loops in lock-step (vectorised over the leading axis of the gains).

    Parameters
    ----------
    K_c, K_e : array_like, shape (N, 6, 6)
    p_d : array_like, shape (3,) or (N, 3)
    scenario : sim.scenarios.Scenario (batched or broadcasting)
    config : LoopConfig
    init : dict, optional
        Initial ``p_wc, R_wc, p_bar, R_bar`` (default: the paper's).

    Returns
    -------
    list of SimResult
    """
    config = config or LoopConfig()
    K_c = np.asarray(K_c, dtype=float).reshape(-1, 6, 6)
    K_e = np.asarray(K_e, dtype=float).reshape(-1, 6, 6)
    if K_c.shape != K_e.shape:
        raise InvalidInputError("K_c and K_e batches must have the same length")
    for i in range(K_c.shape[0]):
        as_gain(K_c[i], "K_c"), as_gain(K_e[i], "K_e")
    update, bar = _bar(progress, f"simulate {scenario.name}")
    try:
        t, rec, integrals, stop = simulate_arrays(K_c, K_e, p_d, scenario, config, R_d,
                                                  init or PAPER_INITIAL, update)
    finally:
        if bar is not None:
            bar.close()
    out = []
    params = {"scenario": scenario.params(), "config": config.params()}
    for i in range(K_c.shape[0]):
        n = stop[i][0] + 1 if stop[i] else len(t)
        series = {k: v[i, :n] for k, v in rec.items()}
        series["integrals"] = integrals[i, :n]
        summary = summarise(t[:n], series, integrals[i, :n], scenario.moving_until)
        summary["stopped"] = stop[i][1] if stop[i] else None
        out.append(SimResult(t=t[:n].copy(), series=series, summary=summary,
                             status=stop[i][1] if stop[i] else "ok",
                             params={**params, "K_c": K_c[i].tolist(), "K_e": K_e[i].tolist(),
                                     "p_d": np.broadcast_to(p_d, (K_c.shape[0], 3))[i].tolist()}))
    return out


def simulate(K_c, K_e, p_d, scenario, config=None, R_d=None, init=None, progress=False):
    """One run; see :func:`simulate_batch`."""
    return simulate_batch(np.asarray(K_c)[None], np.asarray(K_e)[None], p_d, scenario, config,
                          R_d, init, progress)[0]
