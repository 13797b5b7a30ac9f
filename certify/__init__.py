"""vfcert.certify: L2-gain certificates and gain design for passivity-based visual feedback.

Knows nothing of the simulator or the reports (``docs/guide.rst``, *Layout*).
"""

from vfcert.errors import (VfcertError, InvalidInputError, NotCertifiableError, SolverError,
                           InfeasibleLimitsError, GainFileError)
from .model import B, M, K, P, E0, storage_weights
from .certificate import Certificate, certify_gains, gamma_theorem2, gamma_linear
from .limits import Limits, check_limits
from .design_result import Design
from .design import design
from .gainfile import GainSet, load_gainset, save_gainset

__all__ = [
    "VfcertError", "InvalidInputError", "NotCertifiableError", "SolverError",
    "InfeasibleLimitsError", "GainFileError",
    "B", "M", "K", "P", "E0", "storage_weights",
    "Certificate", "certify_gains", "gamma_theorem2", "gamma_linear",
    "Limits", "check_limits", "Design", "design", "GainSet", "load_gainset", "save_gainset",
]
