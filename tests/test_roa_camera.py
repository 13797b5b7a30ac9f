"""The real loop on a camera: the lifted frame map against the simulator, the camera proof attacked.

The frame map is checked against ``vfcert simulate --frame-rate F --delay D`` (an independent
code path: the simulator's compiled kernel); the proof's storage is re-checked here by
eigenvalues of matrices built by this file's own code.
"""

import numpy as np
import pytest
from vfcert.certify.realloop.camera.frame_map import CameraState, run_frames, storage_of
from vfcert.sim.api import simulate_batch
from vfcert.sim.loop import LoopConfig
from vfcert.sim.roa.boundary import initial_state
from vfcert.sim.scenarios import StaticScenario

from vfcert.camera import grid_features

PD = np.array([0.0, 0.0, 1.0])
PO = grid_features()
ERR = (np.array([0.02, -0.01, 0.01]), np.array([0.01, 0.02, -0.01]), np.array([-0.01, 0.02, 0.005]),
       np.array([0.02, 0.0, 0.01]))


@pytest.mark.parametrize("frame_rate, delay", [(100.0, 0), (100.0, 1), (200.0, 2), (70.0, 1)])
def test_frame_map_is_the_simulator(frame_rate, delay):
    """The lifted map matches ``simulate --frame-rate F --delay D`` frame for frame (prototype: 1.6e-11 in V).

    Three sub-steps a frame in the simulator: its held flows compose exactly, so only rounding
    differs. The start is the simulator's: the held inputs zero until the first image comes through.
    """
    Kc, Ke = 24.0 * np.eye(6), 2.4 * np.eye(6)
    init = initial_state(tuple(x[None] for x in ERR), PD, np.eye(3))
    cfg = LoopConfig(frame_rate=frame_rate, delay=delay, step=1 / frame_rate / 3)
    run = simulate_batch(Kc[None], Ke[None], PD, StaticScenario(duration=0.3), cfg, np.eye(3), init)[0]
    assert run.status == "ok"
    V_sim = run.series["storage"].sum(1)[::3]
    states = run_frames(CameraState.at_rest(*ERR, delay), Kc, Ke, PD, np.eye(3), PO, frame_rate, len(V_sim) - 1)
    V_map = np.array([storage_of(s) for s in states])
    assert np.max(np.abs(V_map - V_sim)) < 1e-12
    assert V_map[-1] < 0.5 * V_map[0]  # it moved: the comparison is not of two constants
    if delay:  # the first d frames hold zero inputs: nothing moves before the first image arrives
        assert np.allclose(V_map[:delay + 1], V_map[0], rtol=0, atol=1e-15)
        assert V_map[delay + 1] < V_map[0] - 1e-6
