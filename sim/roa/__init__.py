"""The region of attraction of the real loop: the analysis, sampled levels, runs from the boundary, the plot.

- :mod:`~vfcert.sim.roa.analysis`: :func:`region_of_attraction`, what is proven (from
  :mod:`vfcert.certify.realloop`) beside what is sampled;
- :mod:`~vfcert.sim.roa.sampled`: the linearisation error exactly and its sampled supremum (not a proof);
- :mod:`~vfcert.sim.roa.boundary`: runs of the simulator from the proven boundary and outwards;
- :mod:`~vfcert.sim.roa.plot`: a slice of the proven and sampled levels with those runs.

The names of :mod:`~vfcert.sim.roa.analysis` are importable from here too.
"""

from vfcert.sim.roa.analysis import *  # noqa: F401,F403  (the room's entry point)
from vfcert.sim.roa.analysis import __all__  # noqa: F401
