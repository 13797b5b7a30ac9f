"""The region of attraction of the real loop: the analysis, sampled levels, runs from the boundary, the plot.

- :mod:`~vfcert.sim.roa.analysis`: :func:`~vfcert.sim.roa.analysis.region_of_attraction`, what is proven (from
  :mod:`vfcert.certify.realloop`) beside what is sampled;
- :mod:`~vfcert.sim.roa.sampled`: the linearisation error exactly and its sampled supremum (not a proof);
- :mod:`~vfcert.sim.roa.boundary`: runs of the simulator from the proven boundary and outwards;
- :mod:`~vfcert.sim.roa.plot`: a slice of the proven and sampled levels with those runs;
- :mod:`~vfcert.sim.roa.camera`: the region on a camera (the proof from :mod:`vfcert.certify.realloop.camera`),
  with :mod:`~vfcert.sim.roa.camera_basin`, the camera simulator's sampled basin.

Every name of :mod:`~vfcert.sim.roa.analysis` (the module this package was before the tree was arranged by
topic) is importable from here too.
"""

from vfcert.sim.roa.analysis import *  # noqa: F401,F403  (the room's entry point)
from vfcert.sim.roa.analysis import __all__  # noqa: F401
from vfcert._reexport import names_of


__getattr__ = names_of("vfcert.sim.roa.analysis", __name__)  # every name the module of this package's name had
