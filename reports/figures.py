"""Matplotlib figures of a study; each function takes the Study and returns a Figure."""

import numpy as np

from vfcert.certify.kinds import KINDS
from vfcert.reports.fmt import continuous_kinds, fmt

__all__ = ["all_figures"]

_COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"]


def _fig(h=3.4):
    # a bare Figure (Agg canvas), not pyplot: the user's backend is never touched
    from matplotlib.figure import Figure
    return Figure(figsize=(7.5, h), layout="constrained")


def fig_relative_errors(study):
    """Fig. 5/6: components of p_er and e_R(R_er) for the paper's gain sets."""
    rows = [r for r in study.rows if r["name"].startswith("paper")]
    fig = _fig(2.6 * len(rows) + 0.4)
    axes = fig.subplots(len(rows), 2, squeeze=False, sharex=True)
    for i, r in enumerate(rows):
        t, er = np.array(r["series"]["t"]), np.array(r["series"]["e_r"])
        g = r["certificate"]["gamma_theorem2"]
        for j, (lab, sl) in enumerate((("p_er [m]", slice(0, 3)), ("e_R(R_er)", slice(3, 6)))):
            ax = axes[i, j]
            for k, comp in enumerate("xyz"):
                ax.plot(t, er[:, sl][:, k], label=comp, lw=1)
            ax.set_title(f"{lab}: {r['name']} (Theorem 2: {fmt(g, 3)})", fontsize="medium")
            ax.grid(alpha=0.3)
            ax.legend(fontsize="x-small", loc="upper right")
        axes[i, 0].set_ylabel("error")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    return fig


def fig_error_norm(study):
    """Fig. 7: ||e|| over time for every gain set."""
    fig = _fig()
    ax = fig.subplots()
    for i, r in enumerate(study.rows):
        ax.plot(r["series"]["t"], r["series"]["e_norm"], color=_COLORS[i % 5], lw=1,
                label=f"{r['name']} (γ_Th2 = {fmt(r['certificate']['gamma_theorem2'], 3)})")
    ax.set_xlabel("t [s]"), ax.set_ylabel("‖e‖"), ax.grid(alpha=0.3), ax.legend(fontsize="small")
    ax.set_title("Norm of the error e = [e_c; e_e] on the paper scenario", fontsize="medium")
    return fig


def fig_l2_budget(study):
    """(52) over time: ∫|e|² against γ²∫|V_wo|² + 2V(0) for both certificates."""
    fig = _fig(3.8)
    ax = fig.subplots()
    for i, r in enumerate(study.rows):
        s, c = r["series"], _COLORS[i % 5]
        ax.plot(s["t"], s["int_e2"], color=c, lw=1.6, label=f"∫|e|², {r['name']}")
        for k, kind in KINDS.items():
            if f"budget_{k}" in s:
                ax.plot(s["t"], s[f"budget_{k}"], color=c, ls=kind.line_style, lw=1,
                        label=f"budget, {kind.label.replace('γ ', '')}")
    ax.set_yscale("log"), ax.set_xlabel("T [s]"), ax.set_ylabel("[m² s and rad² s]")
    ax.set_title("L2 budget (52): ∫₀ᵀ|e|² ≤ γ²∫₀ᵀ|V_wo|² + 2V(0)", fontsize="medium")
    ax.grid(alpha=0.3, which="both"), ax.legend(fontsize="x-small", ncol=3)
    return fig


def fig_worst_case(study):
    """Running ratio √(∫|e|²/∫|w|²) under the worst-case target, with the γ levels."""
    fig = _fig()
    ax = fig.subplots()
    for i, r in enumerate(study.rows):
        c, col = r["certificate"], _COLORS[i % 5]
        ax.plot(r["series"]["t_worst"], r["series"]["ratio_worst"], color=col, lw=1.4, label=r["name"])
        ax.axhline(c["gamma_linear"], color=col, ls=":", lw=0.9)
        if c["gamma_theorem2"] is not None:  # None: the paper's storage certifies no finite gamma
            ax.axhline(c["gamma_theorem2"], color=col, ls="--", lw=0.9)
    ax.set_yscale("log"), ax.set_xlabel("T [s]"), ax.set_ylabel("√(∫|e|² / ∫|V_wo|²)")
    ax.set_title("Worst-case target: running ratio (solid), γ_linear (dotted), γ_Theorem 2 (dashed)", fontsize="medium")
    ax.grid(alpha=0.3, which="both"), ax.legend(fontsize="small")
    return fig


def fig_sigma(study):
    """Singular values of the linearised closed loop over frequency, with the three γ."""
    fig = _fig()
    ax = fig.subplots()
    for i, r in enumerate(study.rows):
        s, c, col = r["series"], r["certificate"], _COLORS[i % 5]
        sig = np.array(s["sigma"])
        ax.loglog(s["omega"], sig[:, 0], color=col, lw=1.4, label=f"σ_max, {r['name']}")
        ax.loglog(s["omega"], sig[:, 1:], color=col, lw=0.5, alpha=0.5)
        for k in (k for k in continuous_kinds() if KINDS[k].channel == "w"):  # gains from w, as sigma is
            if c.get(f"gamma_{k}") is not None:
                ax.axhline(c[f"gamma_{k}"], color=col, ls=KINDS[k].line_style, lw=0.8)
    ax.set_xlabel("ω [rad/s]"), ax.set_ylabel("σ(G(jω))")
    ax.set_title("Linearised loop e' = -K e + E0 w: singular values; γ Theorem 2 (--), tight (-.), linear (:)", fontsize="small")
    ax.grid(alpha=0.3, which="both"), ax.legend(fontsize="small")
    return fig


def fig_sweep(study):
    """Best Theorem 2 γ over reference positions (x, z), y = 0, scalar gains ≤ (24, 2.4)."""
    fig = _fig(3.6)
    ax = fig.subplots()
    sw = study.sweep
    x, z = np.array(sw["x"]), np.array(sw["z"])
    g = np.array([np.nan if v is None else v for v in sw["gamma"]])
    xs, zs = np.unique(x), np.unique(z)
    G = np.full((len(zs), len(xs)), np.nan)
    for xi, zi, gi in zip(x, z, g):
        G[np.searchsorted(zs, zi), np.searchsorted(xs, xi)] = gi
    im = ax.pcolormesh(xs, zs, G, shading="nearest", cmap="viridis")
    fig.colorbar(im, ax=ax, label="best γ (Theorem 2)")
    ax.set_xlabel("x_d [m]"), ax.set_ylabel("z_d [m]")
    ax.set_title("Best certified γ over reference positions (y_d = 0; K_c ≤ 24 I, K_e ≤ 2.4 I)", fontsize="medium")
    return fig


def fig_image_plane(study):
    """Image-plane trajectories of the feature points (paper scenario)."""
    rows = study.rows[:2]
    fig = _fig(3.6)
    axes = fig.subplots(1, len(rows), squeeze=False)[0]
    for ax, r in zip(axes, rows):
        f = np.array(r["series"]["f"])
        for k in range(f.shape[1] // 2):
            ax.plot(f[:, 2 * k], f[:, 2 * k + 1], lw=0.7)
            ax.plot(f[0, 2 * k], f[0, 2 * k + 1], "k.", ms=3)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("f_x [px]"), ax.set_ylabel("f_y [px]"), ax.grid(alpha=0.3)
        ax.set_title(f"features, {r['name']} (dots: t = 0)", fontsize="small")
    return fig


def fig_measurement(study):
    """What Assumption 1 costs: |e_e measured − e_e true| over time."""
    fig = _fig()
    ax = fig.subplots()
    for i, r in enumerate(study.rows):
        ax.semilogy(r["series"]["t"], np.maximum(r["series"]["measurement_error"], 1e-16),
                    color=_COLORS[i % 5], lw=1, label=r["name"])
    ax.set_xlabel("t [s]"), ax.set_ylabel("‖e_e measured − e_e true‖")
    ax.set_title("Measured (32) against true estimation error: the cost of Assumption 1", fontsize="medium")
    ax.grid(alpha=0.3, which="both"), ax.legend(fontsize="small")
    return fig


def fig_frame_rate(study):
    """γ of the linearised sampled loop against the frame rate, F_min marked, nonlinear points."""
    fig = _fig(3.8)
    ax = fig.subplots()
    cam = study.params.get("camera") or {}
    for i, r in enumerate(study.rows):
        c, col, rc = r["certificate"], _COLORS[i % 5], r.get("camera")
        if not rc:
            continue
        F, up = np.array(rc["curve"]["F"]), np.array([np.nan if u is None else u for u in rc["curve"]["upper"]])
        ax.loglog(F, up, color=col, lw=1.4, marker=".", label=f"γ sampled, {r['name']}")
        ax.axvline(rc["verdict"]["min_frame_rate"], color=col, ls=":", lw=0.9)
        ax.axhline(c["gamma_linear"], color=col, ls=KINDS["linear"].line_style, lw=0.6, alpha=0.6)
        pts = [(f, g) for f, g in zip(rc["points"]["F"], rc["points"]["ratio"]) if g is not None]
        if pts:
            ax.loglog(*zip(*pts), color=col, ls="none", marker="o", mfc="none", ms=5)
    if cam:
        ax.axvline(cam["frame_rate"], color="k", lw=1.2, alpha=0.5)
        ax.text(cam["frame_rate"], ax.get_ylim()[1], f" camera {cam['frame_rate']:g} Hz, d = {cam['delay']}",
                va="top", fontsize="small")
    ax.set_xlabel("frame rate F [Hz]"), ax.set_ylabel("γ")
    ax.set_title(f"Linearised sampled loop (d = {cam.get('delay', 0)}): γ sampled (lines), F_min (dotted), "
                 "γ linear (faint); nonlinear worst-case gain (circles)", fontsize="small")
    ax.grid(alpha=0.3, which="both"), ax.legend(fontsize="x-small")
    return fig


def fig_montecarlo(study):
    """Monte-Carlo robustness: the empirical gains' histogram, and budget used against the target twist."""
    mc = study.params.get("montecarlo")
    if not mc:
        return None
    fig = _fig(3.4)
    a, b = fig.subplots(1, 2)
    g = np.array([x for x in mc["empirical_gain"] if x is not None])
    if g.size:
        bins = min(40, max(5, g.size // 10))
        if g.min() > 0 and g.max() / g.min() > 20:  # a heavy tail: bins even in log
            bins = np.geomspace(g.min(), g.max(), bins + 1)
            a.set_xscale("log")
        a.hist(g, bins=bins, color="tab:blue", alpha=0.8)
    a.set_xlabel("empirical gain √(∫|e|²/∫|V_wo|²)"), a.set_ylabel("runs"), a.grid(alpha=0.3)
    s = mc["summary"]
    title = f"{s['runs']} runs of {mc['name']}"
    if s.get("two_channel_checked"):
        title += f": (52') held in {s['two_channel_held']}/{s['two_channel_checked']}"
    title += f", did not settle: {s.get('not_settled', 0)}"
    if mc.get("complete") is False:
        title = f"INCOMPLETE: {mc['summary']['runs']} of {mc.get('runs_planned')} runs of {mc['name']}"
    if mc.get("complete") is False:  # matplotlib >= 3.10 refuses color=None
        a.set_title(title, fontsize="small", color="tab:red")
    else:
        a.set_title(title, fontsize="small")
    tw = np.array(mc["twist_size"], dtype=float)
    two = mc.get("two_channel_budget_used")
    if two is not None and any(x is not None for x in two):  # (52'): the check with the measurement error as an input
        used = np.array([np.nan if x is None else x for x in two], dtype=float)
        what, fail = "(52')", "(52') FAILED: a defect of vfcert"
    else:
        used = np.array([np.nan if x is None else x for x in mc["max_budget_used"]], dtype=float)
        what, fail = "(52) (its share depends on the run length)", "(52) failed"
    held = used <= 1
    b.semilogy(tw[held], used[held], "o", ms=3, color="tab:green", label=f"{what} held")
    if np.any(used > 1):
        b.semilogy(tw[used > 1], used[used > 1], "x", ms=4, color="tab:red", label=fail)
    b.axhline(1.0, color="k", lw=0.8, ls="--")
    b.set_xlabel("target twist size"), b.set_ylabel(f"largest share of the {what.split()[0]} budget used")
    b.grid(alpha=0.3, which="both"), b.legend(fontsize="x-small")
    return fig


def fig_frontier(study):
    """The measurement channel: gamma_n against gamma_w for every gain set, both storages and the floor."""
    rows = [r for r in study.rows if r.get("noise")]
    if not rows:
        return None
    fig = _fig(3.6)
    ax = fig.subplots()
    for i, r in enumerate(rows):
        col = _COLORS[i % 5]
        pts = r["noise"]
        for key, ls, what in (("gamma_n_tight", "-", "weighted"), ("gamma_n_theorem2", "--", "Theorem 2"),
                              ("gamma_n_linear", ":", "floor")):
            xy = [(p["gamma_w"], p[key]) for p in pts if p.get(key) is not None]
            if xy:
                ax.loglog(*zip(*xy), ls=ls, color=col, lw=1.2 if ls == "-" else 0.8,
                          label=f"{r['name']} ({what})" if ls != ":" else None)
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel("γ_w (target motion)"), ax.set_ylabel("γ_n (measurement error)")
    ax.set_title("(52'): ∫|e|² ≤ γ_w²∫|w|² + γ_n²∫|n|² + 2V(0); weighted (solid), Theorem 2 (dashed), "
                 "floor (dotted)", fontsize="small")
    ax.grid(alpha=0.3, which="both"), ax.legend(fontsize="x-small", ncol=2)
    return fig


def fig_schedule(study):
    """A gain schedule: its leaves cut through the box's centre (x-z and y-z), coloured by gamma; uncertifiable hatched."""
    sch = study.params.get("schedule")
    if not sch:
        return None
    import matplotlib
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.patches import Rectangle
    fig = _fig(3.8)
    axes = fig.subplots(1, 2)
    B = sch["box"]
    gammas = [lf["gamma"] for lf in sch["leaves"] if lf["certified"]]
    norm = None
    if gammas:
        lo, hi = min(gammas), max(gammas)
        norm = LogNorm(lo, hi) if hi > 1.5 * lo else Normalize(lo * 0.99, max(hi, lo * 1.01))
    cmap = matplotlib.colormaps["viridis"]
    pad = 0.05 * max(B[1] - B[0], B[3] - B[2], B[5] - B[4])  # a flat axis is drawn this wide
    for ax, (i, j, k, what) in zip(axes, ((0, 2, 1, "y"), (1, 2, 0, "x"))):
        cut = 0.5 * (B[2 * k] + B[2 * k + 1])  # the leaves that the plane through the centre meets
        for lf in sch["leaves"]:
            b = lf["box"]
            if not b[2 * k] <= cut <= b[2 * k + 1]:
                continue
            lo_i, hi_i = (b[2 * i], b[2 * i + 1]) if b[2 * i + 1] > b[2 * i] else (b[2 * i] - pad, b[2 * i] + pad)
            xy, w, h = (lo_i, b[2 * j]), hi_i - lo_i, b[2 * j + 1] - b[2 * j]
            if lf["certified"]:
                ax.add_patch(Rectangle(xy, w, h, facecolor=cmap(norm(lf["gamma"])), edgecolor="k", lw=0.5))
            else:
                ax.add_patch(Rectangle(xy, w, h, facecolor="white", edgecolor="tab:red", hatch="xx", lw=0.5))
        ax.set_xlim(B[2 * i] - (0 if B[2 * i + 1] > B[2 * i] else pad), B[2 * i + 1] + (0 if B[2 * i + 1] > B[2 * i] else pad))
        ax.set_ylim(B[2 * j], B[2 * j + 1])
        ax.set_xlabel(f"{'xyz'[i]}_d [m]"), ax.set_ylabel(f"{'xyz'[j]}_d [m]")
        ax.set_title(f"cut at {what}_d = {cut:.3g} m", fontsize="small")
    n_bad = sum(1 for lf in sch["leaves"] if not lf["certified"])
    fig.suptitle(f"{sch['name']}: {len(sch['leaves'])} leaves for γ ≤ {sch['target_gamma']:g}, {n_bad} uncertifiable "
                 "(hatched)", fontsize="small")
    if norm is not None:
        from matplotlib.cm import ScalarMappable
        fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=list(axes), label="Theorem 2's γ over the leaf")
    return fig


def fig_real_loop(study):
    """A slice of each gain set's proven and sampled region of attraction, with runs of the real loop."""
    from vfcert.sim.roa.analysis import RegionOfAttraction
    rows = [r for r in study.rows if (r.get("real_loop") or {}).get("kind") == "vfcert-roa"]
    if not rows:
        return None
    from matplotlib.figure import Figure
    n = len(rows)
    cols = min(n, 2)
    fig = Figure(figsize=(10, 3.6 * ((n + 1) // 2)), layout="constrained")
    for i, r in enumerate(rows):
        ax = fig.add_subplot((n + 1) // 2, cols, i + 1)
        RegionOfAttraction(**r["real_loop"]).plot(ax)
        ax.set_title(r["name"], fontsize="medium")
    return fig


FIGURES = [
    ("relative-errors", "Fig. 5/6 reproduced: p_er and e_R(R_er), paper gain sets", fig_relative_errors),
    ("error-norm", "Fig. 7 reproduced: ‖e‖ over 0–8 s", fig_error_norm),
    ("l2-budget", "The L2 budget (52) over time", fig_l2_budget),
    ("worst-case", "Worst-case experiment: running ratio against the γ levels", fig_worst_case),
    ("sigma", "Singular values of the linearised closed loop", fig_sigma),
    ("frontier", "The measurement channel: the γ_w–γ_n frontier of every gain set", fig_frontier),
    ("sweep", "Best certified γ over reference positions", fig_sweep),
    ("image-plane", "Image-plane trajectories of the feature points", fig_image_plane),
    ("measurement", "Measured against true estimation error", fig_measurement),
    ("frame-rate", "The camera: γ of the linearised sampled loop against the frame rate", fig_frame_rate),
    ("real-loop", "The real loop: a slice of the proven and the sampled level of Theorem 2's storage (estimate's "
     "x translation against its rotation about y), with runs of the real loop from each; the proven level is the small "
     "solid curve at the centre", fig_real_loop),
    ("montecarlo", "Monte-Carlo robustness of a gain set (vfcert montecarlo)", fig_montecarlo),
    ("schedule", "A certified gain schedule (vfcert schedule): Theorem 2's γ of each leaf", fig_schedule),
]


def all_figures(study, font_size=9.0):
    """``[(key, caption, Figure)]`` in report order, text at ``font_size`` points."""
    import matplotlib
    with matplotlib.rc_context({"font.size": font_size}):
        figures = [(k, cap, f(study)) for k, cap, f in FIGURES]
    return [(k, cap, fig) for k, cap, fig in figures if fig is not None]  # a figure without data is left out
