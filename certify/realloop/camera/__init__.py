"""The real loop on a camera (frame rate F, latency d frames, inputs held): a proven region of attraction.

- :mod:`~vfcert.certify.realloop.camera.frame_map`: the lifted one-frame map, exactly as the simulator runs it;
- :mod:`~vfcert.certify.realloop.camera.bounds`: the held flow against its linear part, in closed form;
- :mod:`~vfcert.certify.realloop.camera.storage`: the storage's S-procedure LMI and its eigenvalue check;
- :mod:`~vfcert.certify.realloop.camera.proof`: the proven level from the simulator's start;
- :mod:`~vfcert.certify.realloop.camera.record`: a stored storage re-derived from the gains, without a solver.
"""

from vfcert.certify.realloop.camera.proof import UNSTABLE, CameraProof, camera_proof

__all__ = ["UNSTABLE", "CameraProof", "camera_proof"]
