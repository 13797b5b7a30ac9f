"""vfcert.sim: the nonlinear visual feedback loop with the real camera, scenarios, L2 checks."""

from vfcert.sim.api import simulate, simulate_batch, PAPER_INITIAL
from vfcert.sim.loop import LoopConfig
from vfcert.sim.result import SimResult, check_l2
from vfcert.sim.scenarios import (SCENARIOS, make_scenario, PaperScenario, ConstantTwistScenario,
                        SinusoidScenario, StaticScenario, worst_case, load_trajectory_csv)

__all__ = ["simulate", "simulate_batch", "PAPER_INITIAL", "LoopConfig", "SimResult", "check_l2",
           "SCENARIOS", "make_scenario", "PaperScenario", "ConstantTwistScenario",
           "SinusoidScenario", "StaticScenario", "worst_case", "load_trajectory_csv"]
