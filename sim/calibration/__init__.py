"""A miscalibrated camera: the biased equilibrium, verdicts over a tolerance box, the search for a witness.

- :mod:`~vfcert.sim.calibration.equilibrium`: the biased equilibrium, its Jacobian, pixel noise;
- :mod:`~vfcert.sim.calibration.box`: the verdict of a box (a witness when unstable, the proof of
  :mod:`vfcert.certify.realloop.calibration` when stable);
- :mod:`~vfcert.sim.calibration.search`: the adversarial search for an unstable calibration error.

Every name of :mod:`~vfcert.sim.calibration.equilibrium` (the module this package was before the tree was arranged by
topic) is importable from here too.
"""

from vfcert.sim.calibration.equilibrium import *  # noqa: F401,F403  (the room's entry point)
from vfcert.sim.calibration.equilibrium import __all__  # noqa: F401


def __getattr__(name):  # every name the module of this package's name had, public or not, still resolves
    import importlib
    try:
        return getattr(importlib.import_module("vfcert.sim.calibration.equilibrium"), name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
