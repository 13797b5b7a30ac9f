"""The measurement channel as a kind: gamma_n, the L2-gain from the measurement error n to e.

At ``gamma_w`` twice the best certified gain from the target's motion (Theorem 2's or the
weighted storage's), the smallest gamma_n of either storage for which the two-channel LMI
holds (:mod:`vfcert.certify.noise`), so that

``int |e|^2 <= gamma_w^2 int |w|^2 + gamma_n^2 int |n|^2 + 2 V(0)`` for every T  (52').

The kind's test is the 24x24 LMI at ``(gamma_w, gamma_n)`` with the stored weights; its channel
is ``"n"``, so it is never compared with the gains from w. Offered for ``K_e = diag(K_ep, k I3)``
(exact for every rotation estimate); otherwise unavailable, with the reason.

References
----------
.. [1] The paper, eq. (52) and the proof of Theorem 2; (52') in docs/theory.rst *The measurement channel*.
"""

import numpy as np

from vfcert.errors import VfcertError
from ..noise import lambda_min_lmi, noise_gains
from .base import Bound, CertificateKind

__all__ = ["NoiseChannel", "GAMMA_W_FACTOR"]

GAMMA_W_FACTOR = 2.0
"""gamma_w is this multiple of the best certified gain from w (the Monte-Carlo's (52') check uses the same)."""


class NoiseChannel(CertificateKind):
    name = "noise"
    label = "γ_n (γ_w = 2γ)"
    optional = True
    channel = "n"
    line_style = (0, (1, 2))
    resolution = 1e-6

    def compute(self, ctx, bounds):
        w = [b.gamma for n in ("tight", "theorem2") if (b := bounds.get(n)) is not None and b.gamma is not None]
        if not w:
            return Bound(self.name, None, None, "unavailable: no certified gain from w to pair it with")
        gw = GAMMA_W_FACTOR * min(w)
        try:
            g = noise_gains(ctx.K_c, ctx.K_e, ctx.p_d, gw, tight=ctx.solve_sdp)
        except VfcertError as exc:
            return Bound(self.name, None, None, f"unavailable: {' '.join(str(exc).split())}")
        if g.tight is None:
            return Bound(self.name, None, None, f"unavailable: no finite gamma_n at gamma_w = {gw:.6g}")
        alpha = np.ones(4) if g.alpha is None else np.array(g.alpha)
        storage = "theorem2" if np.all(alpha == 1.0) else "tight"
        data = {"gamma_w": gw, "alpha": alpha.tolist(), "storage": storage, "gamma_n_theorem2": g.theorem2,
                "gamma_n_linear": g.linear,
                "rule": f"gamma_w = {GAMMA_W_FACTOR:g} x the best certified gain from w"}
        return Bound(self.name, g.tight, g.margins.get("tight"), "verified", data)

    def _margin(self, ctx, gamma, data):
        alpha = np.array(data["alpha"], dtype=float)
        gw = float(data["gamma_w"])
        if alpha.shape != (4,) or not np.all(np.isfinite(alpha)) or np.any(alpha <= 0) or not 0 < gw <= 1e8:
            raise ValueError("alpha must be four positive weights and gamma_w a positive number")
        return lambda_min_lmi(ctx.K_cert, ctx.K_e, alpha, gw, gamma)

    def holds(self, ctx, gamma, data):
        return self._margin(ctx, gamma, data) >= 0

    def margin_at(self, ctx, gamma, data):
        return self._margin(ctx, gamma, data)

    def summary_rows(self, bound):
        rows = super().summary_rows(bound)
        if bound.gamma is not None:
            rows.append(("noise channel", f"gamma_n at gamma_w = {bound.data['gamma_w']:.6g} ({bound.data['storage']} "
                                          f"storage; floor {bound.data['gamma_n_linear']:.6g})"))
        return rows
