"""The linearised loop a real camera runs: frame rate F and latency d (one room of certify).

- :mod:`~vfcert.certify.sampled.hybrid`: the loop as a hybrid system, flow within a frame and jump at a frame;
- :mod:`~vfcert.certify.sampled.bracket`: the sampled-loop gain bracketed, the camera verdict, F_min;
- :mod:`~vfcert.certify.sampled.lifting`: the attained lower end (the lifted loop on a subspace of inputs);
- :mod:`~vfcert.certify.sampled.storage`: the proven upper end (a storage of the hybrid loop, checked).

Every name of :mod:`~vfcert.certify.sampled.bracket` (the module this package was before the tree was arranged by
topic) is importable from here too.
"""

from vfcert.certify.sampled.bracket import *  # noqa: F401,F403  (the room's entry point)
from vfcert.certify.sampled.bracket import __all__  # noqa: F401
from vfcert._reexport import names_of


__getattr__ = names_of("vfcert.certify.sampled.bracket", __name__)  # every name the module of this package's name had
