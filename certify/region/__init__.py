"""Reference positions beyond one point: regions, gain schedules, sweeps.

- :mod:`~vfcert.certify.region.polytope`: one gain set certified over a polytope of reference positions;
- :mod:`~vfcert.certify.region.schedule`: certified gain schedules (an octree of boxes, one gain set a leaf);
- :mod:`~vfcert.certify.region.sweep` and :mod:`~vfcert.certify.region.sweep_dataset`: the best gamma over a
  grid of reference positions, as a CSV or as a dataset.

The names of :mod:`~vfcert.certify.region.polytope` are importable from here too.
"""

from vfcert.certify.region.polytope import *  # noqa: F401,F403  (the room's entry point)
from vfcert.certify.region.polytope import __all__  # noqa: F401
