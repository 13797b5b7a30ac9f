"""The loop a real camera runs: frame rate, latency, and the L2-gain of the sampled loop.

The camera takes the image at ``t_k = k h`` (``h = 1/F``) and the inputs of frame k,
computed from the image of frame ``k - d``, are held until the next frame (ZOH).
Linearised at ``e = 0`` the loop is ``e'(t) = -K e(t_{k-d}) + E0 w(t)`` on
``[t_k, t_{k+1})``, with the output e in continuous time (:mod:`vfcert.certify.sampled.hybrid`).

* **Stability.** The slowest stable frame rate is ``F_min(d) = lambda_max(K) / c_d``
  (:func:`min_frame_rate`), checked against the spectral radius of the loop over
  one frame (:func:`spectral_radius`).
* **L2-gain** (:func:`gamma_sampled`), continuous w to continuous e with the
  intersample behaviour, as a bracket whose two ends are both proven:

  - ``lower``: an attained gain, the lifted loop's response at one frequency with
    w a polynomial within each frame (:func:`vfcert.certify.sampled.lifting.lifted_peak`);
  - ``upper``: a gamma at which a storage function of the hybrid loop was found and
    checked by eigenvalues (:mod:`vfcert.certify.sampled.storage`), searched by
    continuation, never by assuming the test monotone.

  A failed storage test proves nothing and never becomes an end of the bracket.
* **Jitter.** With d = 0 and frame intervals ``h_k <= h_max``, every step
  ``I - h_k K`` is a 2-norm contraction when ``h_max lambda_max(K) < 2``: stability
  is certified for any frame intervals up to h_max.  The gain bracket is certified
  for periodic frames at F only.

The result is exact for the *linearised* sampled loop and a floor for the
nonlinear one, not a certificate of it.

References
----------
.. [1] B. Bamieh and J. B. Pearson, "A general framework for linear periodic systems
   with applications to H-infinity sampled-data control", IEEE Trans. Automatic
   Control 37(4), 1992 (the lifting and the gamma-test).
.. [2] T. Chen and B. Francis, "Optimal Sampled-Data Control Systems", Springer, 1995.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from vfcert.errors import InvalidInputError
from vfcert.certify.sampled.hybrid import delay_constant, hybrid_matrices, min_frame_rate, rate_bound, spectral_radius
from vfcert.certify.sampled.lifting import gamma_fast_sampling_lower, lifted_peak
from vfcert.certify.sampled.storage import StorageTest, prove_gain_below

__all__ = ["Camera", "camera_verdict", "delay_constant", "min_frame_rate", "spectral_radius", "SampledGain",
           "gamma_sampled", "gamma_fast_sampling_lower", "hybrid_matrices", "GAIN_CEILING",
           "PERIODIC_ONLY"]

_REL_GAP = 1e-4
GAIN_CEILING = 1e6
"""The storage search's range: up to this many times the lower end."""
PERIODIC_ONLY = ("gain certified for periodic frames at F only; stability certified for any frame "
                 "intervals up to h_max")


@dataclass(frozen=True)
class Camera:
    """A camera as the loop sees it.

    Attributes
    ----------
    frame_rate : float
        F [Hz], > 0.
    delay : int
        Latency d in whole frames (>= 0): the inputs of frame k use the image of frame k - d.
    jitter : float | None
        Largest frame interval h_max [s] (>= 1/F) when frames are aperiodic.
    """

    frame_rate: float
    delay: int = 0
    jitter: float | None = None

    def design_record(self, stability_margin: float) -> dict[str, Any]:
        """The ``camera`` record of a design for this camera, with its rate bound ``mu c_d F``."""
        return {"frame_rate": self.frame_rate, "delay": self.delay, "jitter": self.jitter,
                "stability_margin": float(stability_margin),
                "rate_bound": rate_bound(self.frame_rate, self.delay, stability_margin, self.jitter)}

    def __post_init__(self):
        F = self.frame_rate
        if isinstance(F, bool) or not isinstance(F, (int, float, np.floating, np.integer)) \
                or not math.isfinite(F) or F <= 0 or not 1e-3 <= F <= 1e6:
            raise InvalidInputError(f"frame rate must be a number of Hz from 0.001 to 1e6, got {F!r}")
        object.__setattr__(self, "frame_rate", float(F))
        d = self.delay
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0 or d > 10:
            raise InvalidInputError(f"delay must be a whole number of frames from 0 to 10, got {d!r}")
        object.__setattr__(self, "delay", int(d))
        if self.jitter is not None:
            from vfcert.validate import as_positive
            j = as_positive(self.jitter, "jitter (the largest frame interval) [s]")
            if j < 1.0 / F * (1 - 1e-12) or j > 1e3:
                raise InvalidInputError(f"jitter (the largest frame interval) must be >= 1/F = "
                                        f"{1.0 / F:.6g} s, got {self.jitter!r}")
            object.__setattr__(self, "jitter", j)

    @property
    def period(self):
        return 1.0 / self.frame_rate


@dataclass(frozen=True)
class SampledGain:
    """The L2-gain of the linearised sampled loop as a bracket whose two ends are proven.

    Attributes
    ----------
    frame_rate : float
    delay : int
    lower : float | None
        An attained gain: the lifted loop's ``sigma_max`` at ``lower_theta`` with
        inputs polynomial of degree ``lower_degree`` within a frame.
    upper : float | None
        A gamma at which a storage function was found and checked; None when none
        was found up to ``GAIN_CEILING`` times ``lower`` (``reason`` says so).
    stable : bool
        The linearised loop is stable on this camera (spectral radius < 1).
    min_frame_rate : float
        ``F_min`` at this delay [Hz].
    tests : int
        Storage tests run.
    lower_theta : float | None
        Frequency of the lower end [rad per frame].
    lower_degree : int | None
    reason : str | None
        Why ``upper`` is None.
    """

    frame_rate: float
    delay: int
    lower: float | None
    upper: float | None
    stable: bool
    min_frame_rate: float
    tests: int = 0
    lower_theta: float | None = None
    lower_degree: int | None = None
    reason: str | None = None

    def to_dict(self):
        return {"frame_rate": self.frame_rate, "delay": self.delay, "lower": self.lower,
                "upper": self.upper, "stable": self.stable, "min_frame_rate": self.min_frame_rate,
                "lower_theta": self.lower_theta, "lower_degree": self.lower_degree, "reason": self.reason}


def gamma_sampled(K_mat: np.ndarray, frame_rate: float, delay: int = 0, rel_gap: float = _REL_GAP) -> SampledGain:
    """Bracket ``[lower, upper]`` of the L2-gain of the linearised sampled loop, both ends proven.

    Parameters
    ----------
    K_mat : ndarray (12, 12)
        The closed-loop K of (47), symmetric positive definite.
    frame_rate : float
        F [Hz].
    delay : int
        Latency d in frames.
    rel_gap : float
        The storage is sought at ``lower (1 + rel_gap / 2)``: the bracket's relative
        width is at most ``rel_gap`` wherever the search reaches that gamma (away from
        F_min), wider close to F_min.

    Returns
    -------
    SampledGain
        ``lower = upper = None`` and ``stable = False`` below ``F_min(d)``; ``upper = None``
        with a ``reason`` when no storage was found within the search's range.

    Examples
    --------
    >>> import numpy as np
    >>> from vfcert.certify import K
    >>> g = gamma_sampled(K(24 * np.eye(6), 2.4 * np.eye(6), [0, 0, 1]), 60)
    >>> bool(g.lower <= g.upper <= g.lower * (1 + 1e-4))
    True
    """
    cam = Camera(frame_rate, delay)
    F_min = min_frame_rate(K_mat, cam.delay)
    rho = spectral_radius(K_mat, cam.frame_rate, cam.delay)
    if not rho < 1.0:
        return SampledGain(cam.frame_rate, cam.delay, None, None, False, F_min)
    peak = lifted_peak(K_mat, cam.frame_rate, cam.delay)
    lo = peak.gamma
    test = StorageTest(K_mat, cam.period, cam.delay)
    hi, n = prove_gain_below(test, lo * (1.0 + 0.5 * rel_gap), ceiling=GAIN_CEILING)
    reason = None if hi is not None else (
        f"no storage function found up to gamma = {lo * GAIN_CEILING:.6g} (the search's range); "
        f"the gain is at least {lo:.6g}")
    return SampledGain(cam.frame_rate, cam.delay, lo, hi, True, F_min, n, peak.theta, peak.degree, reason)


def camera_verdict(K_mat: np.ndarray, camera: Camera, bound: Any = None) -> dict[str, Any]:
    """Everything vfcert says about gains on a camera, as a JSON-ready dict.

    Keys: ``frame_rate``, ``delay``, ``jitter``, ``min_frame_rate`` (for this delay),
    ``min_frame_rate_d0``, ``min_frame_rate_d1``, ``min_frame_rate_ratio`` (``F_min / F``,
    < 1 when stable), ``stable_at_frame_rate``, ``gamma_sampled_lower``,
    ``gamma_sampled_upper`` (None when unstable, or when no storage was found: then
    ``gamma_sampled_reason`` says why), ``gamma_sampled_lower_theta``, ``gamma_certified_for``,
    ``jitter_certified``, ``jitter_note`` and ``verdict`` (one sentence).  ``bound``, the
    ``sampled`` kind's :class:`vfcert.certify.kinds.Bound` when it is already computed,
    saves the search.
    """
    if bound is None:
        g = gamma_sampled(K_mat, camera.frame_rate, camera.delay)
    else:
        d = bound.data
        g = SampledGain(d["frame_rate"], d["delay"], d.get("lower"), bound.gamma, d["stable"],
                        d["min_frame_rate"], 0, d.get("lower_theta"), d.get("lower_degree"), d.get("reason"))
    F_min = g.min_frame_rate
    out = {"frame_rate": camera.frame_rate, "delay": camera.delay, "jitter": camera.jitter,
           "min_frame_rate": F_min, "min_frame_rate_d0": min_frame_rate(K_mat, 0),
           "min_frame_rate_d1": min_frame_rate(K_mat, 1),
           "min_frame_rate_ratio": F_min / camera.frame_rate, "stable_at_frame_rate": g.stable,
           "gamma_sampled_lower": g.lower, "gamma_sampled_upper": g.upper,
           "gamma_sampled_lower_theta": g.lower_theta,
           "gamma_sampled_label": ("both ends proven for the linearised sampled loop (lower: attained, "
                                   "upper: a checked storage); a floor for the nonlinear one"),
           "gamma_certified_for": "periodic frames at F"}
    if g.reason is not None:
        out["gamma_sampled_reason"] = g.reason
    if not g.stable:
        out["verdict"] = (f"NOT stable on this camera: the linearised loop at {camera.frame_rate:g} Hz "
                          f"with {camera.delay} frame(s) of latency is unstable; these gains need "
                          f"F >= {F_min:.4g} Hz")
    elif g.upper is None:
        out["verdict"] = (f"stable at {camera.frame_rate:g} Hz with {camera.delay} frame(s) of latency "
                          f"(F_min = {F_min:.4g} Hz); sampled-loop gain >= {g.lower:.6g}, no upper "
                          f"bound: {g.reason}")
    else:
        out["verdict"] = (f"stable at {camera.frame_rate:g} Hz with {camera.delay} frame(s) of latency "
                          f"(F_min = {F_min:.4g} Hz); sampled-loop gain in [{g.lower:.6g}, {g.upper:.6g}]")
    if camera.jitter is not None:
        lam = float(np.linalg.eigvalsh(K_mat)[-1])
        out["gamma_certified_for"] = "periodic frames at F only"
        if camera.delay == 0:
            # each step I - h_k K is symmetric with spectrum in (-1, 1): a 2-norm contraction
            ok = camera.jitter * lam < 2.0
            out["jitter_certified"] = bool(ok)
            out["jitter_note"] = (f"h_max lambda_max(K) = {camera.jitter * lam:.4g} "
                                  + (f"< 2: {PERIODIC_ONLY} (contraction)" if ok
                                     else ">= 2: stability not certified under this jitter; the gain is "
                                          "certified for periodic frames at F only"))
        else:
            out["jitter_certified"] = False
            out["jitter_note"] = ("with latency d >= 1 neither stability nor the gain is certified under "
                                  "jitter: both hold for periodic frames at F only")
        if g.stable and g.upper is not None:
            out["verdict"] += "; " + out["jitter_note"].split(": ", 1)[-1]
    return out
