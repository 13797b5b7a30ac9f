"""The linearised sampled loop on a camera: frame rate F, latency d (see :mod:`vfcert.certify.sampled.bracket`).

Its gamma is the upper end of ``gamma_sampled``'s bracket, proved by a storage
function of the hybrid loop; the lower end, an attained gain, is in its data.  Below
``F_min(d)`` the bound is "unstable" with the frame rate the gains need; when no
storage is found within the search's range it is "unavailable" with the reason and
the lower end.  Exact for the linearised sampled loop and a floor for the nonlinear
one: not a certificate of the nonlinear sampled loop.  The gain is certified for
periodic frames at F only.
"""

import math

from vfcert.errors import GainFileError
from vfcert.certify.sampled.bracket import Camera, gamma_sampled
from vfcert.certify.sampled.lifting import lifted_gain_at
from vfcert.certify.sampled.storage import StorageTest, prove_gain_below
from vfcert.certify.kinds.base import Bound, CertificateKind

__all__ = ["Sampled"]

_VERIFIED = "verified (linearised sampled loop, periodic frames)"


def _close(a, b):
    return isinstance(a, (int, float)) and not isinstance(a, bool) and math.isclose(a, b, rel_tol=1e-9,
                                                                                     abs_tol=1e-12)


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
                "lower_theta": g.lower_theta, "lower_degree": g.lower_degree,
                "min_frame_rate": g.min_frame_rate, "stable": g.stable}
        if not g.stable:
            return Bound(self.name, None, None,
                         f"unstable: the gains need F >= {g.min_frame_rate:.6g} Hz at delay {cam.delay}", data)
        if g.upper is None:
            return Bound(self.name, None, None, f"unavailable: {g.reason}", {**data, "reason": g.reason})
        return Bound(self.name, g.upper, None, _VERIFIED, data)

    def holds(self, ctx, gamma, data):
        cam = Camera(data["frame_rate"], data["delay"])
        proved, _ = prove_gain_below(StorageTest(ctx.K_lin, cam.period, cam.delay), gamma)
        return proved is not None and proved <= gamma

    def summary_rows(self, bound):
        d = bound.data
        rows = [("camera", f"{d.get('frame_rate', 0):g} Hz, delay {d.get('delay')} frame(s)"),
                ("F_min at this delay [Hz]", f"{d.get('min_frame_rate', float('nan')):.6g}")]
        if bound.gamma is None:
            if d.get("lower") is not None:
                rows.append(("gamma_sampled lower (attained)", f"{d['lower']:.10g}"))
            return rows + [("gamma_sampled", bound.status)]
        return rows + [("gamma_sampled [lower, upper]", f"[{d['lower']:.10g}, {bound.gamma:.10g}]"),
                       ("gamma_sampled holds for", "periodic frames at F")]

    def verify_stored(self, ctx, stored, where):
        """Re-derive every number of the record (both ends, F_min, stability, status) from the gains."""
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
        from dataclasses import replace
        fresh = self.compute(replace(ctx, camera=cam), {})
        gamma, status = stored.get("gamma"), stored.get("status")
        if status != fresh.status:
            raise GainFileError(f"{where}: status {status!r} disagrees with the recomputed {fresh.status!r}")
        for key in ("min_frame_rate", "lower", "lower_theta"):
            want, got = fresh.data.get(key), data.get(key)
            if (want is None) != (got is None) or (want is not None and not _close(got, want)):
                raise GainFileError(f"{where}: {key} = {got!r} disagrees with the recomputed {want!r}")
        for key in ("stable", "lower_degree"):
            if data.get(key) != fresh.data.get(key) or type(data.get(key)) is not type(fresh.data.get(key)):
                raise GainFileError(f"{where}: {key} = {data.get(key)!r} disagrees with the recomputed "
                                    f"{fresh.data.get(key)!r}")
        if (gamma is None) != (fresh.gamma is None) or (gamma is not None and not _close(gamma, fresh.gamma)):
            raise GainFileError(f"{where}: gamma = {gamma!r} disagrees with the recomputed upper end "
                                f"{fresh.gamma!r}")
        if fresh.data.get("lower") is not None:
            # the lower end is attained: its value at its own frequency, evaluated afresh
            again = lifted_gain_at(ctx.K_lin, cam.frame_rate, cam.delay, data["lower_theta"], data["lower_degree"])
            if not _close(data["lower"], again):
                raise GainFileError(f"{where}: the lower end {data['lower']!r} is not attained at its frequency "
                                    f"({again!r})")
        if gamma is not None:
            # the storage test at the stored gamma itself (the status was compared with the fresh one above)
            bound = super().verify_stored(ctx, {**stored, "status": "verified"}, where)
            if not data["lower"] <= bound.gamma:
                raise GainFileError(f"{where}: the bracket [{data['lower']!r}, {gamma!r}] is not ordered")
            return Bound(self.name, bound.gamma, None, fresh.status, fresh.data, bound.solver)
        if stored.get("margin") is not None:
            raise GainFileError(f"{where}: a margin without a gamma")
        return Bound(self.name, None, None, fresh.status, fresh.data)
