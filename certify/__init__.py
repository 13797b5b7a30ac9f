"""vfcert.certify: L2-gain certificates and gain design for passivity-based visual feedback.

Knows nothing of the simulator or the reports (DESIGN §6).
"""

from .errors import (VfcertError, InvalidInputError, NotCertifiableError, SolverError,
                     InfeasibleLimitsError, GainFileError)
from .model import hat, vee, B, M, K, P, E0, storage_weights
from .certificate import Certificate, certify_gains, gamma_theorem2, gamma_linear

__all__ = [
    "VfcertError", "InvalidInputError", "NotCertifiableError", "SolverError",
    "InfeasibleLimitsError", "GainFileError",
    "hat", "vee", "B", "M", "K", "P", "E0", "storage_weights",
    "Certificate", "certify_gains", "gamma_theorem2", "gamma_linear",
]
