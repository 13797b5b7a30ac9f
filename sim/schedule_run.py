"""A reference that moves across a gain schedule's leaves: one run in segments, (52) checked per segment.

The reference position steps through waypoints; on each segment the controller uses the gains
of the leaf that holds that waypoint (:meth:`vfcert.certify.region.schedule.Schedule.gains_at`,
re-verified), and the segment starts from the state where the last one ended. When the
reference moves, ``e_c`` jumps and Theorem 2's storage with it, so (52) is checked on each
segment from its own ``V(t_k+)`` (docs/theory.rst *Gain schedules*), with Theorem 2's gamma of
the leaf's gains at the segment's reference (at most the leaf's gamma, at most the target G).

References
----------
.. [1] The paper, eq. (52) and Theorem 2; the switching argument in docs/theory.rst.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vfcert.certify.certificate import certify_gains
from vfcert.certify.region.schedule import Schedule
from vfcert.errors import InvalidInputError
from vfcert.validate import as_positive
from vfcert.sim.api import PAPER_INITIAL, simulate
from vfcert.sim.loop import LoopConfig
from vfcert.sim.result import SimResult, check_l2
from vfcert.sim.scenarios import SCENARIOS, Scenario, make_scenario

__all__ = ["ShiftedScenario", "ScheduleRun", "simulate_schedule"]


class ShiftedScenario(Scenario):
    """A scenario seen from time ``t0`` on, for ``duration`` seconds.

    Parameters
    ----------
    base : Scenario
    t0 : float
        Where the segment starts in the base scenario's time [s].
    duration : float
        The segment's length [s].
    """

    def __init__(self, base, t0, duration):
        self.base, self.t0, self.duration = base, float(t0), float(duration)
        self.name = f"{base.name} from t = {self.t0:g} s"
        self.breakpoints = tuple(b - self.t0 for b in base.breakpoints if self.t0 < b < self.t0 + self.duration)
        mu = base.moving_until
        self.moving_until = None if mu is None or mu >= self.t0 + self.duration else max(mu - self.t0, 0.0)

    def state(self, t, left=False):
        return self.base.state(self.t0 + t, left)

    def states(self, ts, left=False):
        return self.base.states(self.t0 + np.asarray(ts, dtype=float), left)

    def params(self):
        return {"name": self.name, "duration": self.duration, "base": self.base.params(), "t0": self.t0}


@dataclass(frozen=True, eq=False)
class ScheduleRun:
    """The segments of a run across a schedule.

    Attributes
    ----------
    segments : list of dict
        Per segment: the reference, the leaf (row, box, gamma), the run's status and (52) on it.
    runs : list of SimResult
    holds : bool
        (52) held on every segment that ran to its end.
    """

    segments: list
    runs: list = field(repr=False)
    holds: bool = True

    def to_dict(self) -> dict:
        return {"segments": self.segments, "holds": self.holds}


def simulate_schedule(schedule, waypoints, segment_duration=4.0, scenario="paper", config=None,
                      progress=False) -> ScheduleRun:
    """Run the loop with the reference stepping through ``waypoints``, each segment on its leaf's gains.

    Parameters
    ----------
    schedule : Schedule or str
        A schedule, or its dataset folder.
    waypoints : array_like, shape (k, 3)
        The reference positions, one a segment [m].
    segment_duration : float
        Each segment's length [s].
    scenario : str or Scenario
        The target's motion over the whole run (a name of ``SCENARIOS`` or an object).
    config : LoopConfig | None
    progress : bool

    Returns
    -------
    ScheduleRun
    """
    sched = schedule if isinstance(schedule, Schedule) else Schedule(schedule)
    W = np.asarray(waypoints, dtype=float)
    if W.ndim != 2 or W.shape[1] != 3 or len(W) < 1 or not np.all(np.isfinite(W)):
        raise InvalidInputError(f"waypoints must be finite [x, y, z] rows, got shape {W.shape}")
    T = as_positive(segment_duration, "segment duration")
    total = T * len(W)
    if isinstance(scenario, str):
        if scenario not in SCENARIOS:
            raise InvalidInputError(f"unknown scenario {scenario!r}; choose one of {', '.join(SCENARIOS)}")
        base = make_scenario(scenario, duration=total)
    else:
        base = scenario
    config = config or LoopConfig()
    if config.frame_rate is not None and config.jitter is None and len(W) > 1:
        frames = T * config.frame_rate
        if abs(frames - round(frames)) > 1e-9 * max(1.0, frames):
            raise InvalidInputError(f"with a camera the segment duration must be a whole number of frames (it is "
                                    f"{frames:g} at {config.frame_rate:g} Hz), so that the frame clock, the held "
                                    "inputs and the frames in flight run on across the waypoints")
    state = dict(PAPER_INITIAL)  # the camera pipeline joins it after the first segment (vfcert.sim.loop)
    segments, runs, holds = [], [], True
    for k, p_d in enumerate(W):
        g = sched.gains_at(p_d)  # re-verified over its leaf's box; an uncertifiable leaf is refused
        cert = certify_gains(g.K_c, g.K_e, p_d, tight=False)
        run: SimResult = simulate(g.K_c, g.K_e, p_d, ShiftedScenario(base, k * T, T), config, init=state,
                                  progress=progress)
        runs.append(run)
        seg = {"segment": k, "t0": k * T, "p_d": p_d.tolist(), "row": g.row, "box": g.box,
               "gamma_leaf": g.gamma, "gamma_theorem2_at_p_d": cert.gamma_theorem2, "status": run.status}
        if run.ok:
            l2 = check_l2(run, cert, "theorem2")
            seg.update({"l2_holds": l2.holds, "l2_min_slack": l2.min_slack, "V0": l2.V0,
                        "l2_max_budget_used": l2.max_budget_used})
            holds = holds and l2.holds
            state = {key: np.array(v) for key, v in run.summary["final_state"].items()}
        segments.append(seg)
        if not run.ok:
            break
    return ScheduleRun(segments, runs, holds)
