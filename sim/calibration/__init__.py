"""A miscalibrated camera: the biased equilibrium, verdicts over a tolerance box, the search for a witness.

- :mod:`~vfcert.sim.calibration.equilibrium`: the biased equilibrium, its Jacobian, pixel noise;
- :mod:`~vfcert.sim.calibration.box`: the verdict of a box (a witness when unstable, the proof of
  :mod:`vfcert.certify.realloop.calibration` when stable);
- :mod:`~vfcert.sim.calibration.search`: the adversarial search for an unstable calibration error;
- :mod:`~vfcert.sim.calibration.continuation`: the equilibrium the loop reaches, followed from the reference.

Every name of :mod:`~vfcert.sim.calibration.equilibrium` (the module this package was before the tree was arranged by
topic) is importable from here too.
"""

from vfcert.sim.calibration.equilibrium import *  # noqa: F401,F403  (the room's entry point)
from vfcert.sim.calibration.equilibrium import __all__  # noqa: F401
from vfcert._reexport import names_of


__getattr__ = names_of("vfcert.sim.calibration.equilibrium", __name__)  # every name the module of this package's name had
