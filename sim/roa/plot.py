"""The figure of a region of attraction: a slice of the proven and sampled levels, with runs of the real loop.

The slice is the plane of the estimate's x translation error and its rotation error about y
(the target's tilt, the pose pair the nine features observe worst), every other error zero.
There ``V = |p|^2/2 + 1 - cos(theta)``.

References
----------
.. [1] docs/theory.rst *The real loop*.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["plot_region", "level_curve"]


def level_curve(c, n=200):
    """The curve ``V = c`` in the slice: ``(p_ee_x [mm], theta_y [deg])``."""
    phi = np.linspace(0, 2 * np.pi, n)
    s = math.sqrt(2 * c)
    u = s * np.sin(phi)  # u = 2 sin(theta/2)
    theta = 2 * np.arcsin(np.clip(u / 2, -1, 1))
    return 1000 * s * np.cos(phi), np.degrees(theta)


def plot_region(result: Any, ax: Any = None) -> Any:
    """Draw the proven level (solid) and the sampled one (dashed), and the runs of ``result.simulation``.

    Parameters
    ----------
    result : RegionOfAttraction
    ax : matplotlib Axes | None
        Where to draw (default the current axes).

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        import matplotlib.pyplot as plt
        ax = plt.gca()
    sim = (result.simulation or {}).get("slices", {})
    for name, style, color in (("sampled", "--", "tab:orange"), ("proven", "-", "tab:blue")):
        c = result.level_proven if name == "proven" else result.level_sampled
        if not 0 < c < 1:
            continue
        x, y = level_curve(c)
        label = f"proven V = {c:.3g}" if name == "proven" else f"sampled V = {c:.3g} (not proven)"
        ax.plot(x, y, style, color=color, lw=1.5, label=label)
        for k, tr in enumerate(sim.get(name, {}).get("trajectories", [])):
            ok = sim[name]["converged"][k]
            ax.plot(tr["p_ee_x_mm"], tr["theta_y_deg"], lw=0.7, color=color if ok else "tab:red", alpha=0.8)
    c, cs = result.level_proven, result.level_sampled
    if 0 < c < 0.05 * cs < 1:  # the proven level is too small to see at the sampled one's scale: a zoom
        ins = ax.inset_axes([0.67, 0.05, 0.3, 0.3])
        x, y = level_curve(c)
        ins.plot(x, y, "-", color="tab:blue", lw=1.2)
        for k, tr in enumerate(sim.get("proven", {}).get("trajectories", [])):
            ins.plot(tr["p_ee_x_mm"], tr["theta_y_deg"], lw=0.6,
                     color="tab:blue" if sim["proven"]["converged"][k] else "tab:red")
        ins.set_title("proven level, zoomed", fontsize="x-small")
        ins.tick_params(labelsize="x-small")
    ax.plot([0], [0], "k+")
    ax.set_xlabel("estimate's x translation error [mm]")
    ax.set_ylabel("estimate's rotation error about y [deg]")
    rate = result.camera.get("frame_rate")
    where = f" on a {rate:g} Hz camera, d = {result.camera['delay']}" if rate else ""
    ax.set_title(f"region of attraction{where} (slice); runs of the real loop", fontsize="medium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="upper right")
    return ax
