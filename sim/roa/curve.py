"""The proven local L2 gain of the real loop against the radius: given gains beside the real-loop design at each radius.

For each level c (as the pure translation [mm] and rotation [deg] it holds,
:func:`vfcert.certify.design.realloop.record.level_radii`)
up to the largest level with a finite proven bound inside the image, the proven bound ``rho(c)``
of ``|n| / |e_e|`` (gain-free) gives two numbers, both proven:

- the local gamma of the **given gains** on ``{V <= c}`` (:func:`vfcert.certify.realloop.lmi.local_gamma`,
  eigenvalues checked), None where it is not finite;
- the local gamma of the **real-loop design** at that level
  (:func:`vfcert.certify.design.realloop.design.realloop_design`, re-verified from its gains) under the
  given limits; by default (:func:`rate_limits`) every gain eigenvalue <= 100 1/s and the closed-loop
  rate ``lambda_max(K)`` of the given gains: the best gains as fast as these could do. None where no gains have one.

References
----------
.. [1] The paper, eqs. (32), (42), (46)-(48); docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math

import numpy as np

from vfcert.certify.design.realloop.design import RealLoop, _Rho, level_radii, realloop_design
from vfcert.certify.limits import Limits
from vfcert.certify.model import E0, K
from vfcert.certify.noise import E_n
from vfcert.certify.realloop.lmi import local_gamma
from vfcert.certify.realloop.proof import visibility_level
from vfcert.errors import SolverError, VfcertError

__all__ = ["gamma_curve", "rate_limits", "plot_curve", "CURVE_POINTS"]

CURVE_POINTS = 12
"""Levels on the curve (evenly in the radius, from a tenth of the top level's to it)."""


GAIN_MAX = 100.0
"""The default bound of every gain eigenvalue of the curve's designs [1/s] (the guide's design limits)."""


def rate_limits(K_c, K_e, p_d, gain_max=GAIN_MAX):
    """The curve's default limits: gain eigenvalues <= gain_max, ``lambda_max(K)`` <= that of the given gains."""
    rate = float(np.linalg.eigvalsh(K(K_c, K_e, p_d))[-1]) * (1 + 1e-9)
    return Limits(kc_max=gain_max, ke_max=gain_max, rate_max=rate)


def _top_level(rho_of, c_vis):
    """The largest level below c_vis with a finite proven bound (bisection on log c); c_vis when it is finite there."""
    def finite(c):
        r = rho_of(c)
        return math.isfinite(r.ratio) and r.e_bound < 1
    if finite(c_vis):
        return c_vis
    lo, hi = math.log(c_vis * 1e-6), math.log(c_vis)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if finite(math.exp(mid)) else (lo, mid)
    return math.exp(lo)


def gamma_curve(K_c, K_e, p_d, R_d, camera, structure="diagonal", limits=None, points=CURVE_POINTS):
    """The proven local gamma of the given gains and of the real-loop design, level by level (module docstring).

    Parameters
    ----------
    K_c, K_e : ndarray, shape (6, 6)
    p_d : ndarray, shape (3,)
    R_d : ndarray, shape (3, 3)
    camera : dict
        ``focal_length``, ``image_size`` (or None), ``min_depth``, ``features`` (as the roa result's).
    structure : str
        The design's gain structure.
    limits : Limits, optional
        The design's limits (default :func:`rate_limits`).
    points : int

    Returns
    -------
    dict
        ``structure``, ``limits`` and ``points``: a list of ``{"level", "radius_mm", "radius_deg",
        "rho", "gamma_gains", "gamma_gains_tau", "gamma_design"}`` (None where not finite), every
        gamma proven (the gains' at its multiplier by eigenvalues, the design's re-verified).
    """
    limits = rate_limits(K_c, K_e, p_d) if limits is None else limits
    po = np.asarray(camera["features"], dtype=float)
    size = None if camera["image_size"] is None else tuple(camera["image_size"])
    c_vis, _ = visibility_level(p_d, R_d, po, camera["min_depth"], camera["focal_length"], size)
    rho_of = _Rho(p_d, R_d, po)
    top = _top_level(rho_of, c_vis)
    K_mat, En = K(K_c, K_e, p_d, R_d), E_n(K_e)
    spec = {"focal_length": camera["focal_length"], "image_size": size, "min_depth": camera["min_depth"],
            "features": po}
    out = []
    for c in np.linspace(0.1 * math.sqrt(top), math.sqrt(top), points) ** 2:  # evenly in the radius
        c = float(c)
        r = rho_of(c)
        with np.errstate(invalid="ignore"):
            g, g_tau = local_gamma(K_mat, E0(), En, r.ratio)
        try:
            d = realloop_design(p_d, R_d, structure, limits, RealLoop(level=c, **spec))
            gd = d.real_loop["local_gamma"]
        except (VfcertError, SolverError):  # no gains within the limits have a finite local gamma here
            gd = None
        mm, deg = level_radii(c)
        out.append({"level": c, "radius_mm": mm, "radius_deg": deg, "rho": r.ratio, "gamma_gains": g,
                    "gamma_gains_tau": g_tau, "gamma_design": gd})
    return {"structure": structure, "limits": limits.to_dict(), "points": out,
            "label": "proven: each gamma from the proven bound rho(c), eigenvalues checked"}


def plot_curve(curve, ax=None):
    """Draw the curve: local gamma against the radius in mm (bottom axis) and degrees (top axis)."""
    import matplotlib.pyplot as plt
    ax = plt.gca() if ax is None else ax
    pts = curve["points"]
    mm = [p["radius_mm"] for p in pts]
    for key, label, style in (("gamma_gains", "these gains", "o-"), ("gamma_design", "real-loop design at each radius",
                                                                        "s--")):
        xs = [m for m, p in zip(mm, pts) if p[key] is not None]
        ys = [p[key] for p in pts if p[key] is not None]
        ax.plot(xs, ys, style, label=label)
    ax.set_xlabel("radius: pure translation [mm]")
    ax.set_ylabel("proven local L2 gain of the real loop")
    ax.set_yscale("log")
    top = ax.secondary_xaxis("top", functions=(_mm_to_deg, _deg_to_mm))
    top.set_xlabel("radius: pure rotation [deg]")
    ax.legend(title="no point: not finite")
    return ax


def _mm_to_deg(mm):
    c = (np.asarray(mm, dtype=float) / 1000.0) ** 2 / 2
    return np.degrees(np.arccos(np.clip(1 - c, -1, 1)))


def _deg_to_mm(deg):
    c = 1 - np.cos(np.radians(np.asarray(deg, dtype=float)))
    return 1000 * np.sqrt(2 * np.maximum(c, 0))
