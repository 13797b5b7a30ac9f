"""Matplotlib figures of a study; each function takes the Study and returns a Figure."""

import numpy as np

from vfcert.certify.kinds import KINDS
from vfcert.reports.fmt import continuous_kinds, fmt

__all__ = ["all_figures"]

_COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"]
_MARKERS = ["o", "s", "^", "D", "v"]
"""Each gain set's colour and marker: a gain set is told apart by both, never by colour alone."""

LEGEND_LIMIT = 6
"""No legend has more entries told apart by colour alone: a figure with more splits its legend in two, one of the
gain sets (colour and marker) and one of the quantities (line style, in black)."""


def _set_style(i):
    """The colour and marker of the ``i``-th gain set."""
    return _COLORS[i % len(_COLORS)], _MARKERS[i % len(_MARKERS)]


def _marked(ax, x, y, i, n_marks=8, **kw):
    """A gain set's curve in its colour with a few of its markers along it (``n_marks`` of them)."""
    col, mk = _set_style(i)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    every = max(1, len(x) // n_marks)
    return ax.plot(x, y, color=col, marker=mk, markevery=(every // 2 + i * every // 5 % every, every), ms=4,
                   mfc="white", **kw)


def _gainset_handles(names):
    """Legend handles of the gain sets: colour, marker and a solid line."""
    from matplotlib.lines import Line2D
    return [Line2D([], [], color=_set_style(i)[0], marker=_set_style(i)[1], mfc="white", ms=4, lw=1.4, label=n)
            for i, n in enumerate(names)]


def _style_handles(styles):
    """Legend handles of the quantities a figure draws in each gain set's colour: line styles in black."""
    from matplotlib.lines import Line2D
    return [Line2D([], [], label=label, **{"color": "k", "lw": 1.0, **kw}) for label, kw in styles]


def _side_legends(ax, groups, fontsize="small"):
    """Legends beside the axes, on its right (they cover no curve, and the layout makes room for them).

    ``groups`` is ``[(title, handles)]``: the first at the top, the second at the bottom.
    """
    anchors = (("upper left", (1.02, 1.0)), ("lower left", (1.02, 0.0)))
    # the layout makes room for the axes' own legend only (ax.legend() replaces it; the others stay as artists):
    # the widest group is made last, the others fit in the room it is given
    order = sorted(range(len(groups)), key=lambda k: max(len(h.get_label()) for h in groups[k][1]))
    for n, k in enumerate(order):
        (title, handles), (loc, at) = groups[k], anchors[k]
        leg = ax.legend(handles=handles, loc=loc, bbox_to_anchor=at, title=title, fontsize=fontsize,
                        title_fontsize=fontsize, borderaxespad=0.0)
        if n < len(order) - 1:
            ax.add_artist(leg)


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
        for j, (lab, unit, sl) in enumerate((("p_er", "m", slice(0, 3)), ("e_R(R_er)", "rad", slice(3, 6)))):
            ax = axes[i, j]
            for k, (comp, ls) in enumerate(zip("xyz", ("-", "--", ":"))):
                ax.plot(t, er[:, sl][:, k], label=comp, lw=1, ls=ls)
            ax.set_title(f"{lab}: {r['name']} (Theorem 2: {fmt(g, 3)})", fontsize="medium")
            ax.set_ylabel(f"{lab} [{unit}]")
            ax.grid(alpha=0.3)
            ax.legend(fontsize="x-small", loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    return fig


def fig_error_norm(study):
    """Fig. 7: ||e|| over time for every gain set."""
    fig = _fig()
    ax = fig.subplots()
    for i, r in enumerate(study.rows):
        _marked(ax, r["series"]["t"], r["series"]["e_norm"], i, lw=1,
                label=f"{r['name']} (γ_Th2 = {fmt(r['certificate']['gamma_theorem2'], 3)})")
    ax.set_xlabel("t [s]"), ax.set_ylabel("‖e‖ [m and rad]"), ax.grid(alpha=0.3), ax.legend(fontsize="small")
    ax.set_title("Norm of the error e = [e_c; e_e] on the paper scenario", fontsize="medium")
    return fig


def fig_l2_budget(study):
    """(52) over time: ∫|e|² against γ²∫|V_wo|² + 2V(0) for both certificates."""
    fig = _fig(3.8)
    ax = fig.subplots()
    drawn = {}
    for i, r in enumerate(study.rows):
        s, c = r["series"], _set_style(i)[0]
        _marked(ax, s["t"], s["int_e2"], i, lw=1.6, label=f"∫|e|², {r['name']}")
        for k, kind in KINDS.items():
            if f"budget_{k}" in s:
                ax.plot(s["t"], s[f"budget_{k}"], color=c, ls=kind.line_style, lw=1,
                        label=f"budget, {kind.label.replace('γ ', '')}, {r['name']}")
                drawn[k] = kind
    ax.set_yscale("log"), ax.set_xlabel("T [s]"), ax.set_ylabel("∫|e|² and budget [m² s and rad² s]")
    ax.set_title("L2 budget (52): ∫₀ᵀ|e|² ≤ γ²∫₀ᵀ|V_wo|² + 2V(0)", fontsize="medium")
    ax.grid(alpha=0.3, which="both")
    _side_legends(ax, [("gain set", _gainset_handles([r["name"] for r in study.rows])),
                        ("quantity", _style_handles([("∫₀ᵀ|e|²", {"ls": "-", "lw": 1.6})] + [
                            (f"budget, {kind.label.replace('γ ', '')}", {"ls": kind.line_style})
                            for kind in drawn.values()]))], fontsize="x-small")
    return fig


def fig_worst_case(study):
    """Running ratio √(∫|e|²/∫|w|²) under the worst-case target, with the γ levels."""
    fig = _fig()
    ax = fig.subplots()
    for i, r in enumerate(study.rows):
        c, col = r["certificate"], _set_style(i)[0]
        _marked(ax, r["series"]["t_worst"], r["series"]["ratio_worst"], i, lw=1.4, label=r["name"])
        ax.axhline(c["gamma_linear"], color=col, ls=":", lw=0.9)
        if c["gamma_theorem2"] is not None:  # None: the paper's storage certifies no finite gamma
            ax.axhline(c["gamma_theorem2"], color=col, ls="--", lw=0.9)
    ax.set_yscale("log"), ax.set_xlabel("T [s]"), ax.set_ylabel("√(∫|e|² / ∫|V_wo|²) [s]")
    ax.set_title("Worst-case target: running ratio (solid), γ_linear (dotted), γ_Theorem 2 (dashed)", fontsize="medium")
    ax.grid(alpha=0.3, which="both"), ax.legend(fontsize="small")
    return fig


def fig_sigma(study):
    """Singular values of the linearised closed loop over frequency, with the three γ."""
    fig = _fig()
    ax = fig.subplots()
    for i, r in enumerate(study.rows):
        s, c, col = r["series"], r["certificate"], _set_style(i)[0]
        sig = np.array(s["sigma"])
        _marked(ax, s["omega"], sig[:, 0], i, lw=1.4, label=f"σ_max, {r['name']}")
        ax.set_xscale("log"), ax.set_yscale("log")
        ax.loglog(s["omega"], sig[:, 1:], color=col, lw=0.5, alpha=0.5)
        for k in (k for k in continuous_kinds() if KINDS[k].channel == "w"):  # gains from w, as sigma is
            if c.get(f"gamma_{k}") is not None:
                ax.axhline(c[f"gamma_{k}"], color=col, ls=KINDS[k].line_style, lw=0.8)
    ax.set_xlabel("ω [rad/s]"), ax.set_ylabel("σ(G(jω)) [s]")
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
    fig.colorbar(im, ax=ax, label="best γ (Theorem 2) [s]")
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
        _marked(ax, r["series"]["t"], np.maximum(r["series"]["measurement_error"], 1e-16), i, lw=1, label=r["name"])
        ax.set_yscale("log")
    ax.set_xlabel("t [s]"), ax.set_ylabel("‖e_e measured − e_e true‖ [m and rad]")
    ax.set_title("Measured (32) against true estimation error: the cost of Assumption 1", fontsize="medium")
    ax.grid(alpha=0.3, which="both"), ax.legend(fontsize="small")
    return fig


def fig_frame_rate(study):
    """γ of the linearised sampled loop against the frame rate, F_min marked, nonlinear points."""
    fig = _fig(3.8)
    ax = fig.subplots()
    cam = study.params.get("camera") or {}
    for i, r in enumerate(study.rows):
        c, col, rc = r["certificate"], _set_style(i)[0], r.get("camera")
        if not rc:
            continue
        F, up = np.array(rc["curve"]["F"]), np.array([np.nan if u is None else u for u in rc["curve"]["upper"]])
        ax.loglog(F, up, color=col, lw=1.4, marker=_set_style(i)[1], ms=3.5, mfc="white", label=f"γ sampled, {r['name']}")
        ax.axvline(rc["verdict"]["min_frame_rate"], color=col, ls=":", lw=0.9)
        ax.axhline(c["gamma_linear"], color=col, ls=KINDS["linear"].line_style, lw=0.6, alpha=0.6)
        pts = [(f, g) for f, g in zip(rc["points"]["F"], rc["points"]["ratio"]) if g is not None]
        if pts:
            ax.loglog(*zip(*pts), color=col, ls="none", marker="o", mfc="none", ms=5)
    if cam:  # a legend entry, not a label on the plot: it collides with no curve
        ax.axvline(cam["frame_rate"], color="k", lw=1.2, alpha=0.5, label=f"the study's camera: {fmt(cam['frame_rate'])} Hz, "
                                                                       f"d = {cam['delay']}")
    ax.set_xlabel("frame rate F [Hz]"), ax.set_ylabel("γ [s]")
    ax.set_title(f"Linearised sampled loop (d = {cam.get('delay', 0)}): γ sampled (lines), F_min (dotted),\n"
                 "γ linear (faint); nonlinear worst-case gain (circles)", fontsize="small")
    ax.grid(alpha=0.3, which="both")
    _side_legends(ax, [(None, ax.get_legend_handles_labels()[0])], fontsize="x-small")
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
    a.set_xlabel("empirical gain √(∫|e|²/∫|V_wo|²) [s]"), a.set_ylabel("runs [count]"), a.grid(alpha=0.3)
    s = mc["summary"]
    title = f"{s['runs']} runs of {mc['name']} ({mc.get('runs_re_run', 0)} re-run now)"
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
    b.set_xlabel("target twist size [m/s and rad/s]"), b.set_ylabel(f"largest share of the {what.split()[0]} budget used [-]")
    b.grid(alpha=0.3, which="both"), b.legend(fontsize="x-small")
    return fig


def fig_frontier(study):
    """The measurement channel: gamma_n against gamma_w for every gain set, both storages and the floor."""
    rows = [r for r in study.rows if r.get("noise")]
    if not rows:
        return None
    fig = _fig(3.6)
    ax = fig.subplots()
    styles = (("gamma_n_tight", "-", "weighted"), ("gamma_n_theorem2", "--", "Theorem 2"), ("gamma_n_linear", ":", "floor"))
    for i, r in enumerate(rows):
        col = _set_style(i)[0]
        pts = r["noise"]
        for key, ls, what in styles:
            xy = [(p["gamma_w"], p[key]) for p in pts if p.get(key) is not None]
            if xy:
                ax.loglog(*zip(*xy), ls=ls, color=col, lw=1.2 if ls == "-" else 0.8,
                          marker=_set_style(i)[1] if ls == "-" else None, ms=3.5, mfc="white",
                          label=f"{r['name']} ({what})")
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel("γ_w (target motion) [s]"), ax.set_ylabel("γ_n (measurement error) [-]")
    ax.set_title("(52'): ∫|e|² ≤ γ_w²∫|w|² + γ_n²∫|n|² + 2V(0)", fontsize="small")
    ax.grid(alpha=0.3, which="both")
    _side_legends(ax, [("gain set", _gainset_handles([r["name"] for r in rows])),
                        ("storage", _style_handles([(f"{what}" + (" (a floor)" if ls == ":" else ""),
                                                     {"ls": ls, "lw": 1.2 if ls == "-" else 0.8})
                                                    for _, ls, what in styles]))], fontsize="x-small")
    return fig


def fig_schedule(study):
    """A gain schedule: its leaves cut through the box's centre (x-z and y-z), coloured by gamma; uncertifiable hatched."""
    sch = study.params.get("schedule")
    if not sch:
        return None
    import matplotlib
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.patches import Rectangle
    from matplotlib.ticker import MaxNLocator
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
        ax.xaxis.set_major_locator(MaxNLocator(4)), ax.yaxis.set_major_locator(MaxNLocator(6))  # no tick on another
        ax.set_title(f"cut at {what}_d = {cut:.3g} m", fontsize="small")
    n_bad = sum(1 for lf in sch["leaves"] if not lf["certified"])
    fig.suptitle(f"{sch['name']}: {len(sch['leaves'])} leaves for γ ≤ {sch['target_gamma']:g}, {n_bad} uncertifiable "
                 "(hatched)", fontsize="small")
    if norm is not None:
        from matplotlib.cm import ScalarMappable
        fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=list(axes), label="Theorem 2's γ over the leaf [s]")
    return fig


def fig_real_loop(study):
    """A slice of each gain set's proven region of attraction and sampled level, with simulated runs from each.

    The levels are in each panel's title; one legend outside the panels says what each line is
    (a legend inside a panel would lie on a level or a run).
    """
    from vfcert.sim.roa.analysis import RegionOfAttraction
    rows = [r for r in study.rows if (r.get("real_loop") or {}).get("kind") == "vfcert-roa"]
    if not rows:
        return None
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    n = len(rows)
    cols = min(n, 2)
    fig = Figure(figsize=(10, 3.9 * ((n + 1) // 2) + 0.4), layout="constrained")
    failed = False
    for i, r in enumerate(rows):
        rl = r["real_loop"]
        ax = fig.add_subplot((n + 1) // 2, cols, i + 1)
        RegionOfAttraction(**rl).plot(ax)
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        failed |= any(not ok for part in ((rl.get("simulation") or {}).get("slices") or {}).values()
                      for ok in part.get("converged", []))
        ax.set_xlabel("x translation error of the estimate [mm]")
        ax.set_ylabel("its rotation error about y [deg]")
        ax.set_title(f"{r['name']}\nproven V ≤ {fmt(rl['level_proven'], 3)}; sampled V ≤ "
                     f"{fmt(rl['level_sampled'], 3)}, not proven", fontsize="small")
    handles = [Line2D([], [], color="tab:blue", lw=1.5, label="proven region of attraction (its level V ≤ c)"),
               Line2D([], [], color="tab:orange", ls="--", lw=1.5, label="sampled level (not proven)"),
               Line2D([], [], color="0.3", lw=0.7, label="simulated runs (nonlinear loop), in the colour of the "
                                                         "level they start from")]
    if failed:
        handles.append(Line2D([], [], color="tab:red", lw=0.7, label="a simulated run that did not converge"))
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize="small")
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
    ("real-loop", "Proven region of attraction: a slice of the proven and the sampled level of Theorem 2's storage "
     "(estimate's x translation against its rotation about y), with simulated runs (nonlinear loop) from each; the "
     "proven level is the solid curve", fig_real_loop),
    ("montecarlo", "Monte-Carlo robustness of a gain set (vfcert montecarlo)", fig_montecarlo),
    ("schedule", "A certified gain schedule (vfcert schedule): Theorem 2's γ of each leaf", fig_schedule),
]


def all_figures(study, font_size=9.0):
    """``[(key, caption, Figure)]`` in report order, text at ``font_size`` points."""
    import matplotlib
    with matplotlib.rc_context({"font.size": font_size}):
        figures = [(k, cap, f(study)) for k, cap, f in FIGURES]
    return [(k, cap, fig) for k, cap, fig in figures if fig is not None]  # a figure without data is left out
