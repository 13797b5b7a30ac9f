"""The linear floor: the H-infinity norm of the loop linearised at ``e = 0``.

``e' = -K e + E0 w`` with output e; for symmetric positive definite K the norm is
reached at omega = 0 and equals ``sigma_max(K^-1 E0)`` (proof in ``docs/theory.rst``,
*The linear floor*).  Exact, and a floor no certificate of the nonlinear loop can beat:
not itself a certificate.
"""

from __future__ import annotations

import math

import numpy as np

from vfcert.errors import GainFileError, NotCertifiableError
from vfcert.certify.checks import sym
from vfcert.certify.model import E0
from vfcert.certify.kinds.base import Bound, CertificateKind

__all__ = ["Linear", "gamma_linear", "linearised_system", "sigma_response"]


# the signals in the paper's names: w = V_wo (translation first, (10)), e = [e_c; e_e] (39)
INPUT_NAMES = [f"V_wo[{a}]" for a in ("vx", "vy", "vz", "wx", "wy", "wz")]
ERROR_NAMES = [f"{e}[{a}]" for e in ("e_c", "e_e") for a in ("px", "py", "pz", "Rx", "Ry", "Rz")]


def linearised_system(K_mat):
    """The loop linearised at e = 0, ``e' = -K e + E0 w``, output e, as a named python-control system.

    Inputs ``V_wo[vx] ... V_wo[wz]``, states and outputs ``e_c[px] ... e_e[Rz]``.
    """
    import control
    return control.ss(-K_mat, E0(), np.eye(12), np.zeros((12, 6)), inputs=INPUT_NAMES, outputs=ERROR_NAMES,
                      states=[f"x_{n}" for n in ERROR_NAMES], name="vfcert linearised loop")


def sigma_response(K_mat, omegas):
    """Singular values (descending) of the linearised loop's frequency response, (len(omegas), 6)."""
    # H(jw) = (jw I + K)^-1 E0 of :func:`linearised_system` (output e, no feedthrough), every frequency in one
    # batched solve and SVD: a python-control call per frequency cost 1.4 s for the report's 120, and its import
    # another second in a worker that needs nothing else of it
    K_mat = np.asarray(K_mat, float)
    w = np.atleast_1d(np.asarray(omegas, float))
    H = np.linalg.solve(1j * w[:, None, None] * np.eye(K_mat.shape[0]) + K_mat,
                        np.broadcast_to(E0(), (len(w),) + E0().shape))
    return np.linalg.svd(H, compute_uv=False)


def gamma_linear(K_mat: np.ndarray) -> float:
    """H-infinity norm of the linearised loop ``e' = -K e + E0 w``: ``sigma_max(K^-1 E0)``.

    Parameters
    ----------
    K_mat : ndarray, shape (12, 12)
        The closed-loop matrix K of eq. (38), from :func:`vfcert.certify.model.K`.

    Raises
    ------
    NotCertifiableError
        When K is not positive definite (the linearised loop is not stable).
    """
    lam = np.linalg.eigvalsh(sym(K_mat))
    if not lam[0] > 0:
        raise NotCertifiableError(
            f"the linearised loop is not stable (lambda_min(K) = {lam[0]:.3g}); no finite gain")
    return float(np.linalg.svd(np.linalg.solve(K_mat, E0()), compute_uv=False)[0])


class Linear(CertificateKind):
    name = "linear"
    label = "γ linear"
    floor = True
    line_style = ":"
    resolution = 1e-6

    def compute(self, ctx, bounds):
        return Bound(self.name, gamma_linear(ctx.K_lin), None, "floor")

    def holds(self, ctx, gamma, data):
        return gamma >= gamma_linear(ctx.K_lin) * (1 - 1e-12)

    def verify_stored(self, ctx, stored, where):
        bound = super().verify_stored(ctx, stored, where)
        if not math.isclose(bound.gamma, gamma_linear(ctx.K_lin), rel_tol=1e-9):
            raise GainFileError(f"{where}: gamma = {bound.gamma!r} disagrees with the recomputed "
                                f"{gamma_linear(ctx.K_lin)!r}")
        return bound
