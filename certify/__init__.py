"""vfcert.certify: L2-gain certificates and gain design for passivity-based visual feedback.

Knows nothing of the simulator or the reports (``docs/guide.rst``, *Layout*).
"""

from vfcert.errors import (VfcertError, InvalidInputError, NotCertifiableError, SolverError,
                           InfeasibleLimitsError, GainFileError)
from vfcert.certify.model import B, M, K, P, E0, storage_weights
from vfcert.certify.certificate import Certificate, certify_gains, gamma_theorem2, gamma_linear
from vfcert.certify.limits import Limits, check_limits
from vfcert.certify.design.result import Design
from vfcert.certify.design.gains import design
from vfcert.certify.files.gainset import GainSet, load_gainset, save_gainset

__all__ = [
    "VfcertError", "InvalidInputError", "NotCertifiableError", "SolverError",
    "InfeasibleLimitsError", "GainFileError",
    "B", "M", "K", "P", "E0", "storage_weights",
    "Certificate", "certify_gains", "gamma_theorem2", "gamma_linear",
    "Limits", "check_limits", "Design", "design", "GainSet", "load_gainset", "save_gainset",
]
