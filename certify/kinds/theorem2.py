"""Theorem 2's certificate: the smallest gamma with ``P(gamma) >= 0`` (48), in closed form.

With ``A = B^T K_c B``, ``C = A - I/2`` and ``X = K_e`` (exact for every R_bar when
``K_e = diag(K_ep, k I3)``), ``P(gamma) >= 0`` iff ``C > 0`` and
``s = 1 + 1/gamma^2 <= 2 / lambda_max(X^-1 + C^-1)`` (``docs/theory.rst``, *Theorem 2
in closed form*): no solver.  Verified by the eigenvalues of P at the printed gamma.

References
----------
.. [1] The paper, Theorem 2 and eqs. (47), (48).
"""

from __future__ import annotations

import math

import numpy as np

from vfcert.errors import GainFileError, NotCertifiableError
from vfcert.certify.checks import lambda_min, round_up_verified, sym
from vfcert.certify.model import B, P, gamma_from_s
from vfcert.certify.kinds.base import Bound, CertificateKind

__all__ = ["Theorem2", "gamma_theorem2", "UNAVAILABLE"]

UNAVAILABLE = "no finite gamma with the paper's storage"


def gamma_theorem2(K_c: np.ndarray, K_e: np.ndarray, p_d: np.ndarray) -> float:
    """Smallest gamma with ``P(gamma) >= 0`` for R_bar-invariant gains, no solver.

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
        Validated gains, K_e of the form ``diag(K_ep, k I3)``.
    p_d : ndarray, shape (3,)

    Returns
    -------
    float
        The exact (unrounded) minimum gamma.

    Raises
    ------
    NotCertifiableError
        When no finite gamma exists, with the reason.

    References
    ----------
    Theorem 2 and eq. (48) of the paper.
    """
    Bd = B(p_d)
    C = sym(Bd.T @ K_c @ Bd) - 0.5 * np.eye(6)
    lam_A = np.linalg.eigvalsh(C)[0] + 0.5
    if lam_A <= 0.5:
        raise NotCertifiableError(
            f"no finite gamma: lambda_min(B^T K_c B) = {lam_A:.6g} <= 1/2; raise K_c "
            "(the weighted storage, kind 'tight', may still certify one)")
    lam = np.linalg.eigvalsh(sym(np.linalg.inv(K_e) + np.linalg.inv(C)))[-1]
    s = 2.0 / lam
    if s <= 1.0:
        raise NotCertifiableError(
            f"no finite gamma: lambda_max(K_e^-1 + (B^T K_c B - I/2)^-1) = {lam:.6g} >= 2; "
            "raise K_e or K_c (the weighted storage, kind 'tight', may still certify one)")
    return gamma_from_s(s)


class Theorem2(CertificateKind):
    name = "theorem2"
    label = "γ Theorem 2"
    storage = True
    line_style = "--"

    def _P(self, ctx, gamma):
        return P(ctx.K_c, ctx.K_e_certified, ctx.p_d, gamma)

    def compute(self, ctx, bounds):
        try:
            exact = gamma_theorem2(ctx.K_c, ctx.K_e_certified, ctx.p_d)
        except NotCertifiableError as exc:
            # only the paper's storage fails here: the weighted one may still certify a gamma
            why = str(exc).removeprefix("no finite gamma: ").split(" (the weighted")[0]
            return Bound(self.name, None, None, f"unavailable: {UNAVAILABLE} ({why})", {"exact": None})
        g, m = round_up_verified(exact, lambda x: self._P(ctx, x))
        return Bound(self.name, g, m, "verified", {"exact": exact})

    def holds(self, ctx, gamma, data):
        return lambda_min(self._P(ctx, gamma)) >= 0

    def margin_at(self, ctx, gamma, data):
        return lambda_min(self._P(ctx, gamma))

    def storage_weights(self, bound):
        return np.ones(4)

    def verify_stored(self, ctx, stored, where):
        fresh = self.compute(ctx, {})
        if fresh.gamma is None:
            if isinstance(stored, dict) and stored.get("gamma") is not None:
                raise GainFileError(f"{where}: a gamma where the paper's storage certifies none ({fresh.status})")
            if not isinstance(stored, dict) or stored.get("status") != fresh.status:
                raise GainFileError(f"{where}: status disagrees with the recomputed {fresh.status!r}")
            return fresh
        if isinstance(stored, dict) and stored.get("status") != "verified":
            raise GainFileError(f"{where}: status {stored.get('status')!r} disagrees with the recomputed 'verified'")
        bound = super().verify_stored(ctx, stored, where)
        exact = fresh.data["exact"]
        if not math.isclose(bound.gamma, round_up_verified(exact, lambda x: self._P(ctx, x))[0],
                            rel_tol=1e-9):
            raise GainFileError(f"{where}: gamma = {bound.gamma!r} is not Theorem 2's minimum "
                                f"{exact!r} for these gains")
        # the data come from the gains, not from the file
        return Bound(self.name, bound.gamma, bound.margin, bound.status, {"exact": exact}, bound.solver)
