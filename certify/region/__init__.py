"""Reference positions beyond one point: regions, gain schedules, sweeps.

- :mod:`~vfcert.certify.region.polytope`: one gain set certified over a polytope of reference positions;
- :mod:`~vfcert.certify.region.schedule`: certified gain schedules (an octree of boxes, one gain set a leaf);
- :mod:`~vfcert.certify.region.sweep` and :mod:`~vfcert.certify.region.sweep_dataset`: the best gamma over a
  grid of reference positions, as a CSV or as a dataset.

Every name of :mod:`~vfcert.certify.region.polytope` (the module this package was before the tree was arranged by
topic) is importable from here too.
"""

from vfcert.certify.region.polytope import *  # noqa: F401,F403  (the room's entry point)
from vfcert.certify.region.polytope import __all__  # noqa: F401
from vfcert._reexport import names_of


__getattr__ = names_of("vfcert.certify.region.polytope", __name__)  # every name the module of this package's name had
