"""Gain design: the SDPs that choose gains, and the verification of what they return.

- :mod:`~vfcert.certify.design.gains`: the entry point, :func:`~vfcert.certify.design.gains.design` (smallest gamma, or least effort);
- :mod:`~vfcert.certify.design.theorem2`: Theorem 2's design SDP; :mod:`~vfcert.certify.design.dpp` the same
  at many poses at the solver's speed; :mod:`~vfcert.certify.design.codesign`: gains with storage weights;
- :mod:`~vfcert.certify.design.noise`: noise-aware design; :mod:`~vfcert.certify.design.region`: one gain
  set for a region of reference positions;
- :mod:`~vfcert.certify.design.realloop.design`: design for the real loop (the local L2 gain on a proven
  level), its SDP built by :mod:`~vfcert.certify.design.realloop.builder` and its record re-derived by
  :mod:`~vfcert.certify.design.realloop.record`;
- :mod:`~vfcert.certify.design.verify`: from a solver's gains to a verified design, whose result is
  :mod:`~vfcert.certify.design.result`.

Every name of :mod:`~vfcert.certify.design.gains` (the module this package was before the tree was arranged by
topic) is importable from here too.
"""

from vfcert.certify.design.gains import *  # noqa: F401,F403  (the room's entry point)
from vfcert.certify.design.gains import __all__  # noqa: F401
from vfcert._reexport import names_of


__getattr__ = names_of("vfcert.certify.design.gains", __name__)  # every name the module of this package's name had
