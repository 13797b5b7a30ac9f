"""vfcert: certify, design and validate the L2-gain of passivity-based 3-D visual feedback control.

The notebook API is at the top::

    import vfcert
    cert = vfcert.certify_gains(24, 2.4, [0, 0, 1])     # gains: k, six numbers or 6x6
    d = vfcert.design([0, 0, 1], "diagonal", vfcert.Limits(kc_max=100, ke_max=100, rate_max=60))
    d.save("gains.json")                               # .json .yaml .mat .csv .npz
    run = vfcert.simulate(d.certificate.K_c, d.certificate.K_e, [0, 0, 1])  # paper scenario
    run.plot()

Subpackages: :mod:`vfcert.certify` (certificates, design, gain-set files),
:mod:`vfcert.sim` (the nonlinear loop with the real camera), :mod:`vfcert.reports`
(the study, figures, HTML and PDF); the bottom layer that both use is
:mod:`vfcert.lie`, :mod:`vfcert.errors`, :mod:`vfcert.io` and :mod:`vfcert.validate`.
Names are imported on first use, so ``import vfcert`` stays fast.
"""

import sys as _sys


def _as_the_command_line():
    """Is this import the start of the ``vfcert`` command (its script, or ``python -m vfcert``), not a library use?"""
    orig = list(getattr(_sys, "orig_argv", ()))
    by_module = "-m" in orig[:-1] and orig[orig.index("-m") + 1] == "vfcert"
    return by_module or _sys.argv[:1] != [] and _sys.argv[0].rsplit("/", 1)[-1] == "vfcert"


if _as_the_command_line():  # the command's first instruction: a SIGTERM from here on is one line and exit 143
    import signal as _signal

    from vfcert._sigterm import on_sigterm as _on_sigterm
    _signal.signal(_signal.SIGTERM, _on_sigterm)

from importlib import import_module
import os as _os
from typing import TYPE_CHECKING

# Run from a source checkout (the repository root on sys.path, as `python -m vfcert` there
# does), the subpackages are the folders beside this one: map them into the namespace as
# the wheel's layout (vfcert/certify, ...) and the editable install's finder do.
_root = _os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))
if not _os.path.isdir(_os.path.join(_os.path.dirname(__file__), "certify")) \
        and _os.path.isfile(_os.path.join(_root, "certify", "__init__.py")):
    __path__.append(_root)  # noqa: F821 - a package's __path__

from vfcert._version import __version__
from vfcert.errors import (GainFileError, InfeasibleLimitsError, InvalidInputError,
                           MissingDependencyError, NotCertifiableError, SolverError, VfcertError)

# name -> module that defines it (imported lazily, PEP 562)
_LAZY = {
    "certify_gains": "vfcert.certify.certificate",
    "Certificate": "vfcert.certify.certificate",
    "gamma_theorem2": "vfcert.certify.closed_forms",
    "gamma_linear": "vfcert.certify.closed_forms",
    "design": "vfcert.certify.design.gains",
    "Design": "vfcert.certify.design.result",
    "Limits": "vfcert.certify.limits",
    "GainSet": "vfcert.certify.files.gainset",
    "load_gainset": "vfcert.certify.files.gainset",
    "save_gainset": "vfcert.certify.files.gainset",
    "sweep": "vfcert.certify.region.sweep",
    "simulate": "vfcert.sim.api",
    "simulate_batch": "vfcert.sim.api",
    "LoopConfig": "vfcert.sim.loop",
    "SimResult": "vfcert.sim.result",
    "check_l2": "vfcert.sim.result",
    "SCENARIOS": "vfcert.sim.scenarios",
    "make_scenario": "vfcert.sim.scenarios",
    "PaperScenario": "vfcert.sim.scenarios",
    "ConstantTwistScenario": "vfcert.sim.scenarios",
    "SinusoidScenario": "vfcert.sim.scenarios",
    "StaticScenario": "vfcert.sim.scenarios",
    "worst_case": "vfcert.sim.scenarios",
    "load_trajectory_csv": "vfcert.sim.scenarios",
    "calibration_analysis": "vfcert.sim.calibration.box",
    "region_of_attraction": "vfcert.sim.roa.analysis",
    "RegionOfAttraction": "vfcert.sim.roa.analysis",
    "biased_equilibrium": "vfcert.sim.calibration.equilibrium",
    "read_dataset": "vfcert.dataset",
    "Study": "vfcert.reports.study",
    "run_study": "vfcert.reports.study",
    "render_html": "vfcert.reports.render",
    "render_pdf": "vfcert.reports.render",
}

if TYPE_CHECKING:  # what the lazy names are, for type checkers and IDEs (kept equal to _LAZY by a test)
    from vfcert.certify.certificate import certify_gains, Certificate
    from vfcert.certify.closed_forms import gamma_theorem2, gamma_linear
    from vfcert.certify.design.gains import design
    from vfcert.certify.design.result import Design
    from vfcert.certify.limits import Limits
    from vfcert.certify.files.gainset import GainSet, load_gainset, save_gainset
    from vfcert.certify.region.sweep import sweep
    from vfcert.sim.api import simulate, simulate_batch
    from vfcert.sim.loop import LoopConfig
    from vfcert.sim.result import SimResult, check_l2
    from vfcert.sim.scenarios import SCENARIOS, make_scenario, PaperScenario, ConstantTwistScenario, SinusoidScenario, StaticScenario, worst_case, load_trajectory_csv
    from vfcert.sim.calibration.equilibrium import biased_equilibrium
    from vfcert.sim.calibration.box import calibration_analysis
    from vfcert.sim.roa.analysis import RegionOfAttraction, region_of_attraction
    from vfcert.dataset import read_dataset
    from vfcert.reports.study import Study, run_study
    from vfcert.reports.render import render_html, render_pdf

__all__ = ["__version__", "VfcertError", "InvalidInputError", "NotCertifiableError", "SolverError",
           "InfeasibleLimitsError", "GainFileError", "MissingDependencyError", *_LAZY]


_SUBMODULES = ("schedule",)  # imported on first use: vfcert.schedule.gains_at(p_d, DIR)


def __getattr__(name):
    if name in _SUBMODULES:
        value = import_module(f"vfcert.{name}")
        globals()[name] = value
        return value
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'vfcert' has no attribute {name!r}")
    if name == "read_dataset":  # every kind's row verifier registered: no row is read unverified
        import vfcert.certify.region.schedule
        import vfcert.certify.region.sweep_dataset
        import vfcert.sim.montecarlo  # noqa: F401
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY) | set(_SUBMODULES))
