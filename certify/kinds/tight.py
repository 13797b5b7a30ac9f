"""The weighted-storage certificate: an SDP in ``(alpha, gamma^2)`` for fixed gains.

``V_alpha = alpha_1 |p_ec|^2/2 + alpha_2 phi(R_ec) + alpha_3 |p_ee|^2/2 + alpha_4 phi(R_ee)``
gives the LMI ``[[sym(W K) - I/2, -W E0/2], [-E0^T W/2, gamma^2/2 I6]] >= 0``
(``docs/theory.rst``, *Weighted storage*); ``alpha = 1`` is Theorem 2.  The solver's
alpha is kept only if its closed-form gamma (a Schur complement) beats Theorem 2;
the printed gamma is verified by the eigenvalues of the 18x18 LMI.  Optional: when
the SDP fails, the bound is "unavailable" with the reason and the others stand.
"""

import numpy as np

from vfcert.errors import SolverError
from vfcert.certify.checks import lambda_min, round_up_verified, sym
from vfcert.certify.lmi import tight_lmi_constraints
from vfcert.certify.model import E0, storage_weights
from vfcert.certify.solver import solve_clarabel, status_error
from vfcert.certify.kinds.base import Bound, CertificateKind

__all__ = ["Tight", "tight_lmi", "gamma_tight_for_alpha", "solve_tight", "best_scaled_storage"]


def tight_lmi(K_mat, alpha, gamma):
    """The weighted-storage LMI as a numeric 18x18 matrix (PSD: L2-gain <= gamma)."""
    W = storage_weights(alpha)
    WE = W @ E0()
    out = np.zeros((18, 18))
    out[:12, :12] = sym(W @ K_mat) - 0.5 * np.eye(12)
    out[:12, 12:] = -0.5 * WE
    out[12:, :12] = -0.5 * WE.T
    out[12:, 12:] = 0.5 * gamma ** 2 * np.eye(6)
    return out


def gamma_tight_for_alpha(K_mat, alpha):
    """Exact minimum gamma of the weighted LMI for fixed ``alpha`` (Schur complement).

    Returns ``inf`` when ``sym(W K) - I/2`` is not positive definite.
    """
    W = storage_weights(alpha)
    S = sym(W @ K_mat) - 0.5 * np.eye(12)
    if np.linalg.eigvalsh(S)[0] <= 0:
        return float("inf")
    WE = W @ E0()
    g2 = 0.5 * np.linalg.eigvalsh(sym(WE.T @ np.linalg.solve(S, WE)))[-1]
    return float(np.sqrt(g2))


def solve_tight(K_mat, tie_rotation=False):
    """Minimise gamma^2 over the storage weights alpha for fixed gains (Clarabel).

    Returns ``(alpha, solver_info)``; raises SolverError on any status but OPTIMAL.
    """
    import cvxpy as cp
    alpha = cp.Variable(4)
    g2 = cp.Variable()
    prob = cp.Problem(cp.Minimize(g2), tight_lmi_constraints(K_mat, alpha, g2, tie_rotation))
    info = solve_clarabel(prob, "tight certificate")
    if info["status"] != cp.OPTIMAL:
        raise status_error(info["status"], "tight certificate")
    return np.asarray(alpha.value, dtype=float), info


def best_scaled_storage(K_mat, reference):
    """The best multiple ``c * reference`` of a storage's weights, by a golden section on log c.

    Cheap and sound (every candidate is the closed form of :func:`gamma_tight_for_alpha`):
    with ``reference = 1`` it certifies a finite gamma for every K > 0, since
    ``sym(c K) - I/2 > 0`` once ``c > 1 / (2 lambda_min(K))``.  Returns ``(alpha, gamma)``.
    """
    lam = float(np.linalg.eigvalsh(sym(storage_weights(reference) @ K_mat))[0])
    if not lam > 0:
        return reference, float("inf")
    c0 = 1.0 / lam  # sym(c0 W K) - I/2 >= I/2
    f = lambda t: gamma_tight_for_alpha(K_mat, np.exp(t) * c0 * reference)  # noqa: E731
    a, b = np.log(0.5) + 1e-9, np.log(1e6)
    g = (np.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = b - g * (b - a), a + g * (b - a)
    f1, f2 = f(x1), f(x2)
    for _ in range(60):
        if f1 <= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - g * (b - a)
            f1 = f(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + g * (b - a)
            f2 = f(x2)
    t = x1 if f1 <= f2 else x2
    return np.exp(t) * c0 * np.asarray(reference, dtype=float), float(min(f1, f2))


class Tight(CertificateKind):
    name = "tight"
    label = "γ tight"
    optional = True
    storage = True
    line_style = "-."

    def compute(self, ctx, bounds):
        """The weighted storage on its own: it does not need Theorem 2's storage to certify."""
        K_cert, ones = ctx.K_cert, np.ones(4)
        t2 = bounds.get("theorem2")
        t2_gamma = None if t2 is None else t2.gamma
        info, reason = {}, None
        alpha_sdp = None
        if ctx.solve_sdp:
            try:
                alpha_sdp, info = solve_tight(K_cert, tie_rotation=(ctx.invariance != "exact"))
            except SolverError as exc:
                if t2_gamma is not None:  # Theorem 2 stands; this kind says why it has nothing more
                    return Bound(self.name, None, None, f"unavailable: {exc}", {})
                reason = str(exc)
        if alpha_sdp is not None and ctx.invariance != "exact":
            # the isotropic floor is sound only with the two rotation weights exactly equal;
            # the solver meets alpha_2 == alpha_4 to its tolerance
            alpha_sdp = np.array(alpha_sdp, dtype=float)
            alpha_sdp[1] = alpha_sdp[3] = 0.5 * (alpha_sdp[1] + alpha_sdp[3])
        # the reference storage: Theorem 2's (alpha = 1) when it certifies, else its best multiple
        if t2_gamma is not None:
            ref, ref_exact = ones, t2.data["exact"]
        else:
            ref, ref_exact = best_scaled_storage(K_cert, ones)
            if not np.isfinite(ref_exact):
                why = reason or "no storage weights give sym(W K) - I/2 > 0"
                return Bound(self.name, None, None, f"unavailable: {why}", {}, info)
        alpha, exact = ref, ref_exact
        if alpha_sdp is not None:
            S1 = lambda_min(sym(storage_weights(ref) @ K_cert) - 0.5 * np.eye(12))
            Sa = lambda_min(sym(storage_weights(alpha_sdp) @ K_cert) - 0.5 * np.eye(12))
            if Sa <= 0 < S1:
                # the solver's alpha sits a hair outside the cone: move it towards the reference
                # (strictly feasible); lambda_min is concave along the segment
                t = min(1.0, 1.01 * (1e-12 - Sa) / (S1 - Sa))
                alpha_sdp = (1 - t) * alpha_sdp + t * ref
            g_sdp = gamma_tight_for_alpha(K_cert, alpha_sdp)
            if g_sdp < exact:
                alpha, exact = alpha_sdp, g_sdp
        try:
            g, m = round_up_verified(exact, lambda x: tight_lmi(K_cert, alpha, x))
        except SolverError as exc:
            return Bound(self.name, None, None, f"unavailable: {exc}", {}, info)
        if t2_gamma is not None and g > t2_gamma:  # only through rounding at alpha = 1
            g, m = t2_gamma, lambda_min(tight_lmi(K_cert, alpha, t2_gamma))
        status = "verified" if reason is None else f"verified (a multiple of Theorem 2's storage; the SDP: {reason})"
        return Bound(self.name, g, m, status, {"alpha": [float(a) for a in alpha]}, info)

    def _alpha(self, ctx, data):
        alpha = np.asarray(data["alpha"], dtype=float)
        if alpha.shape != (4,) or not np.all(np.isfinite(alpha)) or np.any(alpha < 0):
            raise ValueError("alpha must be four finite numbers >= 0")
        if ctx.invariance != "exact" and alpha[1] != alpha[3]:
            raise ValueError("with an anisotropic rotation block alpha_2 must equal alpha_4")
        return alpha

    def holds(self, ctx, gamma, data):
        return lambda_min(tight_lmi(ctx.K_cert, self._alpha(ctx, data), gamma)) >= 0

    def margin_at(self, ctx, gamma, data):
        return lambda_min(tight_lmi(ctx.K_cert, self._alpha(ctx, data), gamma))

    def storage_weights(self, bound):
        return np.asarray(bound.data["alpha"], dtype=float)
