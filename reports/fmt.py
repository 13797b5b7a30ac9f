"""One formatting function for every number a report shows (HTML and PDF alike)."""

import math

import numpy as np

from vfcert.certify.checks import floor_significant
from vfcert.certify.kinds import KINDS

__all__ = ["camera_region_cell", "montecarlo_table", "calibration_table", "calibration_note", "real_loop_table", "real_loop_note", "fmt",
           "summary_table", "summary_headers", "summary_note", "verdict", "verdict_lines", "verdict_headline", "VERDICT_MARKS",
           "camera_verdict_text", "continuous_kinds", "REPORT_TITLE", "REAL_LOOP_TITLE",
           "re_run_note"]

REPORT_TITLE = "vfcert report: do the certified gains behave as certified?"
"""The report's one title: the HTML's <title> and heading, the PDF's first page and its metadata."""

REAL_LOOP_TITLE = "Proven region of attraction and local gain"
"""The heading of the region-of-attraction table (HTML and PDF): what is proven of the nonlinear loop."""

VERDICT_MARKS = {"pass": "✓", "fail": "✗", "open": "?", "n/a": "–"}
"""The mark printed before a verdict of each state; the words say it too (colour is never the only carrier)."""


def continuous_kinds():
    """The kinds of the continuous-time loop, in the registry's order (the camera has its own columns).

    Read from :data:`vfcert.certify.kinds.KINDS` at every call, so a kind registered later
    reaches the table and the figures.
    """
    return [n for n, k in KINDS.items() if not k.needs_camera]


def fmt(x, digits=4):
    """A number as the reports print it: ``digits`` significant digits, 'n/a' for None/NaN."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float) and math.isinf(x):
        return "not settled" if x > 0 else "-inf"
    if isinstance(x, (int, float)):
        return f"{x:.{digits}g}"
    return str(x)


def fmt_down(x, digits=3):
    """A proven extent (a box that is proven stable) printed without rounding it up: rounded down."""
    if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x) or x <= 0:
        return fmt(x, digits)
    return f"{floor_significant(float(x), digits):.{digits}g}"


def _held(l2):
    return all(v["holds"] for v in l2.values())


def _camera_verdict(row):
    """The study's camera row as (state, words, what it needs): stable, or NOT stable and the F the gains need.

    None without a camera row.
    """
    cam = row.get("camera")
    if not cam:
        return None
    v = cam["verdict"]
    if not v["stable_at_frame_rate"]:
        return "fail", "NOT stable", f" (needs F ≥ {fmt(v['min_frame_rate'], 4)} Hz)"
    return "pass", "stable", ""


def camera_verdict_text(row):
    """The camera column: stable with its sampled-loop gain, or NOT stable with the F it needs."""
    got = _camera_verdict(row)
    if got is None:
        return "n/a"
    if got[0] == "fail":
        return got[1] + got[2]
    return f"stable, γ_s ≤ {fmt(row['camera']['verdict']['gamma_sampled_upper'], 4)}"


_CALIBRATION = {"unstable": ("fail", "NOT stable"), "proven_stable": ("pass", "stable (proven)"),
                "not_found": ("open", "no instability found (not proven)")}
"""The calibration record's verdict as (state, words), for the cards and the calibration table alike."""


def _best_gamma(c):
    """The smallest certified γ from w of a certificate record (the kinds that are certificates, not floors)."""
    got = [c.get(f"gamma_{k}") for k in continuous_kinds() if not KINDS[k].floor and KINDS[k].channel == "w"]
    got = [g for g in got if g is not None]
    return min(got) if got else None


def _proven_region(rl, more=""):
    """The region-of-attraction record as (state, words): the proven level and its extent, or none."""
    if rl.get("reason"):
        return "fail", f"NOT proven ({rl['reason']})"
    return "pass", (f"V ≤ {fmt(rl['level_proven'], 3)} ({fmt(rl['radius_translation_mm'], 3)} mm or "
                    f"{fmt(rl['radius_rotation_deg'], 3)}°{more})")


def camera_region_cell(rlc, cont=None):
    """The proven region of the real loop on the study's camera in words (the table's camera column).

    Parameters
    ----------
    rlc : dict or None
        The row's ``real_loop_camera`` record (``vfcert roa --frame-rate F --delay D``).
    cont : dict, optional
        The row's continuous ``real_loop`` record, for the ratio of the two levels.
    """
    if not rlc:
        return "n/a"
    if "level_proven" not in rlc:
        return f"n/a ({rlc.get('reason', 'not analysed')})"
    if not rlc["level_proven"] > 0:
        f_min = (rlc.get("proof") or {}).get("f_min")
        return f"{rlc.get('reason') or 'none'}" + (f" (F_min {fmt(f_min, 4)} Hz)" if f_min else "")
    ratio = ""
    if cont and cont.get("level_proven"):
        ratio = f", {fmt(rlc['level_proven'] / cont['level_proven'], 2)}× the continuous"
    search = (rlc.get("proof") or {}).get("search")
    return (f"proven V ≤ {fmt(rlc['level_proven'], 3)} ({fmt(rlc['radius_translation_mm'], 3)} mm or "
            f"{fmt(rlc['radius_rotation_deg'], 3)}°{ratio}), binds: {rlc['binding']}"
            + ("; level searched to 12 %" if search else ""))


def _proven_extent(rl):
    """The headline's words of a proven region: how far it reaches (the translation or the rotation alone), or none."""
    state, words = _proven_region(rl)
    if state != "pass":
        return state, words
    return state, f"{fmt(rl['radius_translation_mm'], 3)} mm or {fmt(rl['radius_rotation_deg'], 3)}°"


def verdict_headline(row):
    """The first line of a gain set's card: four verdicts, each ``(label, words, state)``.

    The model's certificate (verified or not), the study's camera (stable or NOT stable, from its
    camera row), the calibration box (from the calibration record) and the proven region of
    attraction (from the region-of-attraction record). The words say the verdict as well as the
    state does, so that colour is never its only carrier.

    Parameters
    ----------
    row : dict
        One gain set's record of a :class:`vfcert.reports.study.Study`.

    Returns
    -------
    list of (str, str, str)
        ``state`` is ``"pass"``, ``"fail"``, ``"open"`` (nothing proven either way) or ``"n/a"``
        (the study has no such record).
    """
    c = row["certificate"]
    g = _best_gamma(c)
    out = [("model", f"certified, γ ≤ {fmt(g, 4)}" if c.get("verified") and g is not None else "NOT certified",
            "pass" if c.get("verified") and g is not None else "fail")]
    cam = _camera_verdict(row)
    if cam is None:
        out.append(("camera", "none in the study", "n/a"))
    else:
        v = row["camera"]["verdict"]
        out.append((f"{fmt(v['frame_rate'])} Hz camera, d = {v['delay']}", cam[1], cam[0]))  # F_min: in the card
    cal = row.get("calibration")
    if cal and "verdict" in cal:
        state, words = _CALIBRATION[cal["verdict"]]
        out.append((f"calibration ±{fmt(100 * cal['focal_tolerance'])} %, ±{fmt(1e3 * cal['layout_tolerance_m'])} mm",
                    words, state))
    else:
        out.append(("calibration", "not analysed" + (f" ({cal['reason']})" if cal and cal.get("reason") else ""),
                    "n/a"))
    rl = row.get("real_loop")
    if rl and "level_proven" in rl:
        state, words = _proven_extent(rl)
        out.append(("proven region of attraction", words, state))
    else:
        out.append(("proven region of attraction", "not analysed" + (f" ({rl['reason']})" if rl and rl.get("reason")
                                                                      else ""), "n/a"))
    return out


def verdict_lines(row):
    """One gain set's verdict as short labelled lines, after :func:`verdict_headline`'s line.

    The model's certificate, the simulations of the nonlinear loop, the camera, the measurement channel,
    the box of reference positions, the calibration box and the proven region of attraction.
    "Simulated" and "proven" never share a label: the simulations are of the nonlinear loop, the
    region of attraction is what is proven of it.
    """
    c, w, p = row["certificate"], row["worst"], row["paper"]
    lines = [("model certificate", f"γ = {fmt(c['gamma_tight'], 3)} (weighted storage; Theorem 2: "
                                   f"{fmt(c['gamma_theorem2'], 3)}, floor {fmt(c['gamma_linear'], 3)}), for the model: "
                                   "the loop without the image's linearisation error")]
    lines.append(("simulated (nonlinear loop)", ("(52) held" if _held(p["l2"]) else "(52) FAILED")
                  + " along the paper scenario, using at most "
                  + " and ".join(f"{fmt(100 * v['max_budget_used'], 3)} % of the "
                                 f"{KINDS[k].label.replace('γ ', '')} budget" for k, v in p["l2"].items())
                  + f"; the worst-case target attained {fmt(w['ratio_final'], 3)}"))
    cam = row.get("camera")
    if cam:
        v, cp = cam["verdict"], cam["paper"]
        where = f"{fmt(v['frame_rate'])} Hz, {v['delay']} frame(s) of latency"
        ran = "ran" if cp["status"] == "ok" else f"stopped: {cp['status']}"
        state, words, needs = _camera_verdict(row)
        words += needs
        lines.append(("camera", f"{where}: {words}, F_min = {fmt(v['min_frame_rate'], 4)} Hz, sampled-loop gain in "
                                f"[{fmt(v['gamma_sampled_lower'], 5)}, {fmt(v['gamma_sampled_upper'], 5)}]; the simulated "
                                f"paper scenario {ran}" if state == "pass" else
                      f"{where}: {words}; the simulated paper scenario " + ("ran anyway" if cp["status"] == "ok" else ran)))
    noise = row.get("noise")
    if noise:
        q = min(noise, key=lambda x: abs(x["gamma_w"] - 2 * (c.get("gamma_tight") or c["gamma_linear"])))
        lines.append(("measurement", f"at γ_w = {fmt(q['gamma_w'], 3)}: γ_n = {fmt(q['gamma_n_tight'], 4)} (weighted), "
                                     f"{fmt(q['gamma_n_theorem2'], 4)} (Theorem 2's), floor {fmt(q['gamma_n_linear'], 4)}"))
    reg = row.get("region")
    if reg:
        box = ", ".join(fmt(v, 3) for v in reg["region"]["box"])
        lines.append(("reference box", f"p_d in [{box}] m: " + (
            f"Theorem 2's γ = {fmt(reg['gamma_theorem2_region'], 4)} (exact, at the vertex "
            f"{[round(v, 3) for v in reg['gamma_theorem2_region_vertex']]}), F_min (d = 1) = "
            f"{fmt(reg['min_frame_rate_region']['1'], 4)} Hz" if reg.get("gamma_theorem2_region") is not None
            else f"none ({reg.get('reason')})")))
    cal = row.get("calibration")
    if cal and "verdict" in cal:
        pb = cal["proven_box"]
        lines.append(("calibration", _CALIBRATION[cal["verdict"]][1] + " over the box"
                      + (" (a witness)" if cal["verdict"] == "unstable" else "")
                      + (f"; proven stable within ±{fmt_down(100 * pb['focal'])} %, ±{fmt_down(1e3 * pb['layout'])} mm"
                         if pb["focal"] or pb["layout"] else "")))
    rl = row.get("real_loop")
    if rl and "level_proven" in rl:
        lines.append(("proven region of attraction", _real_loop_line(rl)))
    if row.get("real_loop_camera"):
        lines.append(("proven region on the camera", camera_region_cell(row["real_loop_camera"], rl)))
    return lines


def _real_loop_line(rl):
    state, words = _proven_region(rl, f", binds: {rl['binding']}")
    if state != "pass":
        return words
    g = (f"local γ {fmt(rl['local_gamma'], 3)}" if rl["local_gamma"] is not None else
         f"no finite local γ on it ({fmt(rl['local_gamma_at_level'], 3)} at V ≤ {fmt(rl['local_gamma_level'], 3)})"
         if rl["local_gamma_at_level"] is not None else "no finite local γ")
    return (f"{words}, {g}; sampled V ≤ {fmt(rl['level_sampled'], 3)} (not proven); "
            "the paper scenario starts " + ("inside" if rl["paper_scenario_inside"] else "outside"))


def verdict(row):
    """One gain set's verdict in one paragraph (the lines of :func:`verdict_lines`)."""
    return ". ".join(f"{k.capitalize()}: {v}" for k, v in verdict_lines(row))


def summary_headers():
    """The summary table's headers: the gain set, every continuous kind, the simulated columns."""
    return ["gain set"] + [KINDS[k].label for k in continuous_kinds()] + [
        "empirical gain (paper)", "worst-case ratio", "(52) held", "min slack (52)", "max ‖e‖ moving",
        "settling [s]", "F_min d=0 / d=1 [Hz]", "on the camera"]


SUMMARY_GROUPS = {"certified": lambda h: h == "gain set" or h.startswith("γ") or h.startswith("F_min")
                  or h == "on the camera",
                  "simulated": lambda h: not (h.startswith("γ") or h.startswith("F_min") or h == "on the camera")}
"""The summary's two halves for a narrow page: what is certified, and what the simulator measured."""


def summary_note(study):
    """What the summary table's columns are, in one paragraph (both renderers)."""
    return ("γ Theorem 2: smallest γ with P(γ) ⪰ 0 (48), closed form. γ tight: weighted storage certificate (vfcert "
            "documentation, Theory: Weighted storage). γ linear: H∞ norm of the linearised loop, a floor no certificate "
            "can beat. Every γ is of the model, the loop without the image's linearisation error. Empirical gain: "
            "√(∫|e|²/∫|V_wo|²) on the simulated paper scenario (nonlinear loop; true e, includes the initial-estimate "
            f"transient). Worst-case ratio: the same ratio at T = {fmt(study.params['duration'])} s under the simulated "
            "worst-case target from e(0) = 0. Min slack: smallest value over T > 0 of γ²∫₀ᵀ|V_wo|² + 2V(0) − ∫₀ᵀ|e|² "
            "(52), over both certificates. F_min: the slowest frame rate at which the linearised sampled loop is stable, "
            "without (d = 0) and with one frame of latency (d = 1). On the camera: the verdict on the study's camera; "
            "γ_s is the L2-gain of the linearised sampled loop (the upper end of its bracket), exact for that loop and a "
            "floor for the nonlinear one, not a certificate of it. Settling: time after the target stops until ‖e‖ "
            "stays below 10⁻³ + 2% of its value at t = 4 s.")


def summary_table(study):
    """Rows of the summary table as strings (the one source for both renderers)."""
    out = []
    for r in study.rows:
        c, p, w = r["certificate"], r["paper"], r["worst"]
        cam = r.get("camera")
        fmin = (f"{fmt(cam['verdict']['min_frame_rate_d0'], 4)} / {fmt(cam['verdict']['min_frame_rate_d1'], 4)}"
                if cam else "n/a")
        out.append([r["name"]] + [fmt(c.get(f"gamma_{k}")) for k in continuous_kinds()] + [
            fmt(p["summary"]["empirical_gain"]), fmt(w["ratio_final"]), fmt(_held(p["l2"])),
            fmt(min(v["min_slack"] for v in p["l2"].values())),
            fmt(p["summary"]["max_error_moving"]), fmt(p["summary"]["settling_time"], 3),
            fmin, camera_verdict_text(r)])
    return summary_headers(), out


def _calibration_evidence(c):
    """The witness or the proof of a calibration verdict, in one cell."""
    w, p = c.get("witness"), c.get("proof")
    if w is not None:
        where = ("zero error" if w["focal_error"] == 0 and not np.any(w["layout_error"]) else
                 f"focal {fmt(100 * w['focal_error'], 3)} %, layout up to "
                 f"{fmt(1e3 * float(np.abs(w['layout_error']).max()), 3)} mm")
        rho = f", ρ = {fmt(w['spectral_radius'], 5)}" if "spectral_radius" in w else ""
        return f"witness: {where}: max Re λ = {fmt(w['max_real_eigenvalue'], 3)}{rho}"
    if p is not None and "small_gain" in p:
        return "proof: small-gain index " + ", ".join(f"{fmt(v['gain_estimate'], 3)} ({k})"
                                                      for k, v in p["small_gain"].items()) + " < 1"
    s = c.get("search") or {}
    if s.get("evaluations"):
        return (f"search: {s['evaluations']} evaluations, largest growth rate {fmt(s['growth_rate'], 3)} 1/s "
                "(not a proof)")
    return s.get("note", "n/a")


def calibration_table(study):
    """Headers and rows of the calibration table (2 % focal, 2 mm layout by default), for both renderers."""
    cam = study.params.get("camera") or {}
    where = f"{fmt(cam.get('frame_rate'))} Hz, d = {cam.get('delay')}" if cam else "continuous"
    headers = ["gain set", f"verdict over the box ({where})", "witness or proof", "worst final error found",
               "proven stable box", "smallest unstable box"]
    out = []
    for r in study.rows:
        c = r.get("calibration")
        if not c or "verdict" not in c:
            out.append([r["name"]] + ["n/a"] * 4 + [(c or {}).get("reason", "n/a")])
            continue
        pb, su = c["proven_box"], c["scale_unstable"]
        out.append([r["name"], _CALIBRATION[c["verdict"]][1],
                    _calibration_evidence(c),
                    f"{fmt(c['worst']['translation_error_mm'], 4)} mm, {fmt(c['worst']['rotation_error_deg'], 4)} deg",
                    "none" if pb["focal"] == 0 and pb["layout"] == 0 else
                    f"±{fmt_down(100 * pb['focal'])} %, ±{fmt_down(1e3 * pb['layout'])} mm",
                    "none found" if su is None else "×0: unstable at exact calibration" if su == 0 else
                    f"×{fmt(su, 3)} (±{fmt(100 * su * c['focal_tolerance'], 3)} %, "
                    f"±{fmt(1e3 * su * c['layout_tolerance_m'], 3)} mm)"])
    return headers, out


def calibration_note(study):
    """What the calibration table is, in one paragraph."""
    c = next((r["calibration"] for r in study.rows if r.get("calibration") and "verdict" in r["calibration"]), None)
    if c is None:
        return ""
    return (f"Calibration errors: the observer's focal length within ±{fmt(100 * c['focal_tolerance'])} % and every "
            f"coordinate of its feature layout within ±{fmt(1e3 * c['layout_tolerance_m'])} mm. The loop rests at an "
            "equilibrium that each error moves (its pose error does not depend on the gains); whether it comes to rest "
            "there does (the eigenvalues of the closed loop's Jacobian, and the frame map on the study's camera). "
            "Verdicts: NOT stable comes with a witness, one calibration error of the box evaluated exactly "
            "('vfcert calibration --focal-error ... --layout-error FILE' reproduces it); stable (proven) comes with a "
            "proof (a unique equilibrium near the reference, a bound on how far the Jacobian moves, and a small-gain "
            "certificate checked by eigenvalues); otherwise no instability was found by search, which proves nothing. "
            "Proven stable box: the largest multiple of the box proven stable. Smallest unstable box: the smallest "
            "multiple with a witness.")


def re_run_note(mc):
    """What of a Monte-Carlo record was run again for this report: "k of n runs", the rest as the dataset holds them."""
    k, n = mc.get("runs_re_run"), mc["summary"]["runs"]
    if k is None:
        return f"none of {n}: shown as the dataset holds them (vfcert check DIR --full runs every one again)"
    if k >= n:
        return f"all {n}: every number below re-measured"
    return (f"{k} of {n} (one of every chunk, chosen at random; the others are shown as the dataset holds them: "
            "a spot check, not a proof; vfcert check DIR --full runs every one again)")


def montecarlo_table(study):
    """Headers and rows of the Monte-Carlo table (empty without a Monte-Carlo study), for every renderer."""
    mc = study.params.get("montecarlo")
    if not mc:
        return ["quantity", "value"], []
    from vfcert.sim.montecarlo import montecarlo_rows
    rows = [list(r) for r in montecarlo_rows(mc["summary"])]
    rows.insert(0, ["runs re-run for this report", re_run_note(mc)])
    if mc.get("complete") is False:
        rows.insert(0, ["WARNING", f"incomplete: {mc['summary']['runs']} of {mc.get('runs_planned')} runs"])
    return [f"Monte-Carlo study {mc['name']}", "value"], rows


def real_loop_table(study):
    """Headers and rows of the proven region of attraction's table (vfcert roa per gain set), for every renderer.

    The last column is what the simulations of the nonlinear loop from the proven level's boundary found.
    """
    cam = study.params.get("camera") or {}
    cam_head = (f"proven on the camera ({fmt(cam['frame_rate'])} Hz, d = {cam['delay']})" if cam
                else "proven on the camera")
    headers = ["gain set", "proven level (continuous)", cam_head, "binds (continuous)", "|n|/|e_e| proven / sampled",
               "sampled level (not proven)",
               "local γ (Theorem 2 without n)", "∫|w|² from rest", "paper start inside",
               "simulated runs (nonlinear loop) from the boundary"]
    out = []
    for r in study.rows:
        rl = r.get("real_loop")
        if not rl or "level_proven" not in rl:
            out.append([r["name"], "n/a", camera_region_cell(r.get("real_loop_camera"))] + ["n/a"] * 6
                       + [(rl or {}).get("reason", "n/a")])
            continue
        pr = rl["proof"]
        g = (fmt(rl["local_gamma"], 3) if rl["local_gamma"] is not None else
             f"none on it; {fmt(rl['local_gamma_at_level'], 3)} at c = {fmt(rl['local_gamma_level'], 3)}"
             if rl["local_gamma_at_level"] is not None else "none")
        sim = rl.get("simulation") or {}
        runs = (f"{sim['converged']} of {sim['runs']} converged, max V {fmt(sim['max_V'], 3)}; still converged at "
                + ", ".join(f"{fmt(f, 3)}×" for f in sim.get("factors", [])) + " the distance"
                if sim.get("runs") else "not run")
        out.append([r["name"], _proven_region(rl)[1], camera_region_cell(r.get("real_loop_camera"), rl), rl["binding"],
                    f"{fmt(pr['n_bound']['ratio'], 3)} / {fmt(pr.get('sampled_ratio_at_level'), 3)} (ρ* {fmt(rl['rho_star'], 4)})",
                    f"{fmt(rl['level_sampled'], 3)}: {fmt(rl['radius_translation_mm_sampled'], 3)} mm or "
                    f"{fmt(rl['radius_rotation_deg_sampled'], 3)}° ({rl['binding_sampled']})",
                    f"{g} ({fmt(rl['gamma_theorem2'], 3)})", fmt(rl["disturbance_energy"], 3),
                    "yes" if rl["paper_scenario_inside"] else f"no (V(0) = {fmt(rl['paper_scenario_V0'], 3)})", runs])
    return headers, out


def real_loop_note(study):
    """What the proven region of attraction's table is, in one paragraph."""
    rl = next((r["real_loop"] for r in study.rows if (r.get("real_loop") or {}).get("camera")), None)
    if rl is None:
        return ""
    cam = rl["camera"]
    size = "an unbounded image" if not cam["image_size"] else f"a {fmt(cam['image_size'][0])}×{fmt(cam['image_size'][1])} px image"
    return ("Proven region of attraction: every γ above is the gain of the model, the loop without the error n of "
            "the image's linearisation. In the nonlinear loop (exact calibration) n is part of the state, and Theorem 2's "
            "γ holds of it only inside a certified level set {V ≤ c} of its storage, and only where the local γ is "
            "finite. Proven level: on it "
            "|n| ≤ ρ|e_e| is proven with a ρ that makes V decrease (S-procedure, checked by eigenvalues), every true "
            f"and estimated feature stays in {size} at {fmt(cam['focal_length'])} px and deeper than "
            f"{fmt(cam['min_depth'])} m, and J keeps its rank; every run that starts there converges. The bound of "
            "|n|/|e_e| follows the residual's structure (an exact split of the pseudoinverse, the residual to third "
            "order and the estimate to second, each rest in closed form); it is still a few times the sampled "
            "supremum at the same level, which is why the proven level is below the sampled one. Sampled level: the same conditions checked on samples, an upper estimate, not proven. "
            "Simulated runs (nonlinear loop) from the boundary: simulations from points of the proven level's boundary, "
            "and how far out along a direction they still converged (simulated, not proven)." + _camera_note(study))


def _camera_note(study):
    """The camera column's sentence of :func:`real_loop_note` (empty when no row has the record)."""
    cam = study.params.get("camera") or {}
    if not cam or not any(r.get("real_loop_camera") for r in study.rows):
        return ""
    return (f" Proven on the camera: the same level of V proven for the loop the study's camera runs "
            f"({fmt(cam['frame_rate'])} Hz, {cam['delay']} frame(s) of latency, inputs held over a frame, from rest): "
            "every start from rest inside it stays in view and converges (vfcert roa --frame-rate "
            f"{fmt(cam['frame_rate'])} --delay {cam['delay']}; a storage LMI over one frame, checked by eigenvalues "
            "at the stored numbers). The report searches the level to 12 %, so vfcert roa may prove a slightly "
            "larger one. Below F_min the loop is not stable at this frame rate and no level is proven.")
