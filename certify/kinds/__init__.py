"""Certificate kinds: one module each, one entry in :data:`KINDS`.

The pattern of cvxpy's canonicaliser table: a certificate, a gain file, ``check``,
the L2 check of a run, the tables and the figures loop over this registry instead of
naming kinds.  Adding a kind is one module (a :class:`CertificateKind` subclass),
one entry here, and one instance of the generic test suite (``tests/test_kinds.py``).
Order matters: a kind may use the bounds of the kinds before it.
"""

from vfcert.certify.kinds.base import Bound, CertificateKind, Context
from vfcert.certify.kinds.linear import Linear
from vfcert.certify.kinds.noise import NoiseChannel
from vfcert.certify.kinds.sampled import Sampled
from vfcert.certify.kinds.theorem2 import Theorem2
from vfcert.certify.kinds.tight import Tight

__all__ = ["KINDS", "Bound", "CertificateKind", "Context"]

KINDS = {k.name: k for k in (Theorem2(), Tight(), Linear(), Sampled(), NoiseChannel())}
"""The registry: kind name -> :class:`vfcert.certify.kinds.base.CertificateKind`, in computing order."""
CertificateKind.registry = KINDS  # a kind that reads the others' attributes finds them here, without an import
