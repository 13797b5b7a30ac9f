"""The linearised sampled loop on a camera: frame rate F, latency d (see :mod:`vfcert.certify.sampled`).

Its gamma is the upper end of ``gamma_sampled``'s bracket, proved by the storage
test of the hybrid loop; below ``F_min(d)`` the bound is "unstable" with the frame
rate the gains need.  Exact for the linearised sampled loop and a floor for the
nonlinear one: not a certificate of the nonlinear sampled loop.
"""

import math

from vfcert.errors import GainFileError
from ..sampled import Camera, _GammaTest, gamma_sampled, min_frame_rate, spectral_radius
from .base import Bound, CertificateKind
from .linear import gamma_linear

__all__ = ["Sampled"]


class Sampled(CertificateKind):
    name = "sampled"
    label = "γ sampled (linearised, camera)"
    needs_camera = True
    line_style = (0, (5, 1, 1, 1))
    resolution = 1e-4

    def compute(self, ctx, bounds):
        cam = ctx.camera
        g = gamma_sampled(ctx.K_lin, cam.frame_rate, cam.delay)
        data = {"frame_rate": cam.frame_rate, "delay": cam.delay, "lower": g.lower,
                "min_frame_rate": g.min_frame_rate, "stable": g.stable}
        if not g.stable:
            return Bound(self.name, None, None,
                         f"unstable: the gains need F >= {g.min_frame_rate:.6g} Hz at delay {cam.delay}", data)
        return Bound(self.name, g.upper, None, "verified (linearised sampled loop)", data)

    def holds(self, ctx, gamma, data):
        cam = Camera(data["frame_rate"], data["delay"])
        return _GammaTest(ctx.K_lin, cam.period, cam.delay).passes(gamma)

    def summary_rows(self, bound):
        d = bound.data
        rows = [("camera", f"{d.get('frame_rate', 0):g} Hz, delay {d.get('delay')} frame(s)"),
                ("F_min at this delay [Hz]", f"{d.get('min_frame_rate', float('nan')):.6g}")]
        if bound.gamma is None:
            return rows + [("gamma_sampled", bound.status)]
        return rows + [("gamma_sampled [lower, upper]", f"[{d['lower']:.10g}, {bound.gamma:.10g}]")]

    def verify_stored(self, ctx, stored, where):
        data = stored.get("data") if isinstance(stored, dict) else None
        if not isinstance(data, dict):
            raise GainFileError(f"{where}: field 'data' must be an object")
        try:
            cam = Camera(data["frame_rate"], data["delay"])
        except (KeyError, TypeError, ValueError) as exc:
            raise GainFileError(f"{where}: the bound's camera: {exc}") from None
        if ctx.camera is not None and (cam.frame_rate, cam.delay) != (ctx.camera.frame_rate, ctx.camera.delay):
            raise GainFileError(f"{where}: computed for {cam.frame_rate:g} Hz / delay {cam.delay}, but the "
                                f"file's camera is {ctx.camera.frame_rate:g} Hz / delay {ctx.camera.delay}")
        F_min = min_frame_rate(ctx.K_lin, cam.delay)
        stored_F = data.get("min_frame_rate")
        if not (isinstance(stored_F, float) and math.isclose(stored_F, F_min, rel_tol=1e-9)):
            raise GainFileError(f"{where}: min_frame_rate = {stored_F!r} disagrees with the recomputed {F_min!r}")
        stable = spectral_radius(ctx.K_lin, cam.frame_rate, cam.delay) < 1.0
        if data.get("stable") is not stable:
            raise GainFileError(f"{where}: 'stable' disagrees with the recomputed spectral radius")
        bound = super().verify_stored(ctx, stored, where)
        lo = data.get("lower")
        if stable and (bound.gamma is None or not (
                isinstance(lo, float) and gamma_linear(ctx.K_lin) * (1 - 1e-12) <= lo <= bound.gamma)):
            raise GainFileError(f"{where}: the bracket [{lo!r}, {bound.gamma!r}] is not ordered above the linear floor")
        if not stable and bound.gamma is not None:
            raise GainFileError(f"{where}: a gamma for a camera on which the loop is unstable")
        return bound
