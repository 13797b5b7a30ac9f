"""Design for the real loop: gains with a proven local L2 gain on a level of Theorem 2's storage.

- :mod:`~vfcert.certify.design.realloop.builder`: the SDP as a pure builder (data to cvxpy variables
  and constraints), ``rho(c)^2`` and ``B(p_d)`` as parameters;
- :mod:`~vfcert.certify.design.realloop.design`: the least local gamma on a required level, or the
  largest level for a target, solved and re-verified;
- :mod:`~vfcert.certify.design.realloop.record`: what is asked (``RealLoop``),
  the proof of ``vfcert roa`` at one level from the gains, and the gain file's record re-derived.

References
----------
.. [1] The paper, eqs. (32), (42), (46)-(48); docs/theory.rst *The real loop*.
"""

from vfcert.certify.design.realloop.builder import realloop_lmi
from vfcert.certify.design.realloop.design import largest_level, least_gamma, realloop_design
from vfcert.certify.design.realloop.record import (RealLoop, level_of_radius, level_radii, verify_real_loop,
                                                   verify_real_loop_record)

__all__ = ["realloop_lmi", "realloop_design", "largest_level", "least_gamma", "RealLoop", "level_of_radius",
           "level_radii", "verify_real_loop", "verify_real_loop_record"]
