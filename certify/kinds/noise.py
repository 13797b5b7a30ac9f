"""The measurement channel as a kind: gamma_n, the L2-gain from the measurement error n to e.

At ``gamma_w`` twice the best certified gain from the target's motion, the smallest gamma_n
for which the two-channel LMI holds with the storage of a kind that certified a gain from w
(Theorem 2's, the weighted one: closed forms, :mod:`vfcert.certify.noise`), so that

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
from vfcert.certify.noise import lambda_min_lmi, noise_floor, verified_noise_gain
from vfcert.certify.kinds.base import Bound, CertificateKind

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
        kinds = self.registry
        w = {n: b for n, b in bounds.items() if kinds[n].storage and kinds[n].channel == "w" and b.gamma is not None}
        if not w:
            return Bound(self.name, None, None, "unavailable: no certified gain from w to pair it with")
        gw = GAMMA_W_FACTOR * min(b.gamma for b in w.values())
        best, seen = None, set()  # the storages the gains from w were proved with, each in closed form (no SDP)
        try:
            for n, b in w.items():
                alpha = np.asarray(kinds[n].storage_weights(b), dtype=float)
                if tuple(alpha) in seen:  # the same storage twice (e.g. the weighted one at alpha = 1)
                    continue
                seen.add(tuple(alpha))
                got = verified_noise_gain(ctx.K_c, ctx.K_e, ctx.p_d, alpha, gw, with_margin=True)
                if got is not None and (best is None or got[0] < best[0]):
                    best = (*got, alpha, n)
            floor = noise_floor(ctx.K_cert, ctx.K_e, gw)
        except VfcertError as exc:
            return Bound(self.name, None, None, f"unavailable: {' '.join(str(exc).split())}")
        if best is None:
            return Bound(self.name, None, None, f"unavailable: no finite gamma_n at gamma_w = {gw:.6g}")
        g, margin, alpha, storage = best
        data = {"gamma_w": gw, "alpha": alpha.tolist(), "storage": storage,
                "gamma_n_linear": None if not np.isfinite(floor) else float(floor),
                "rule": f"gamma_w = {GAMMA_W_FACTOR:g} x the best certified gain from w; the storage of that "
                        "gain's kind (the SDP over the weights: vfcert gamma --gamma-w)"}
        return Bound(self.name, g, margin, "verified", data)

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
