"""Proofs about the real nonlinear loop, beyond its linearisation.

- the region of attraction and local L2 gain: :mod:`~vfcert.certify.realloop.proof` (what is proven on a level
  set of the storage), :mod:`~vfcert.certify.realloop.lmi` (the two S-procedure conditions), and the bound of
  the linearisation error, :mod:`~vfcert.certify.realloop.structured` with its pieces
  :mod:`~vfcert.certify.realloop.rank`, :mod:`~vfcert.certify.realloop.cubic`,
  :mod:`~vfcert.certify.realloop.hessian` and :mod:`~vfcert.certify.realloop.sos`;
- the camera: :mod:`~vfcert.certify.realloop.camera`, a proven region of attraction of the loop a camera runs (frame
  rate, latency, inputs held);
- calibration: :mod:`~vfcert.certify.realloop.calibration`, the proof that the loop is locally stable for every
  calibration error of a tolerance box; :mod:`~vfcert.certify.realloop.calibration_model`, the Jacobian over a box
  in structured form (exact first derivatives, proven rests) on first-order Taylor models,
  :mod:`~vfcert.certify.realloop.taylor`.

Sampled estimates of the same quantities (not proofs) are in :mod:`vfcert.sim.roa` and
:mod:`vfcert.sim.calibration`.
"""
