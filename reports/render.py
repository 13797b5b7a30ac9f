"""Renderers of a :class:`vfcert.reports.study.Study`: self-contained HTML (Jinja2) and PDF (matplotlib)."""

from __future__ import annotations

import io
import os
import re
import textwrap
from typing import TYPE_CHECKING

import numpy as np

from vfcert.io import atomic_write
from vfcert.reports.figures import all_figures
from vfcert.reports.fmt import (SUMMARY_GROUPS, calibration_note, calibration_table, fmt, montecarlo_table, real_loop_note,
                  real_loop_table, summary_table, verdict, verdict_lines)

if TYPE_CHECKING:
    from vfcert.reports.study import Study

__all__ = ["render_html", "render_pdf", "render_both", "html_text", "pdf_bytes", "render_terminal"]


def _svg(fig):
    buf = io.StringIO()
    fig.savefig(buf, format="svg")
    text = buf.getvalue()
    text = re.sub(r"<metadata>.*?</metadata>", "", text, flags=re.S)  # RDF boilerplate
    return text[text.index("<svg"):]


def _camera_text(cam):
    if not cam:
        return "none"
    return f"{cam['frame_rate']:g} Hz, {cam['delay']} frame(s) of latency"


def _split(headers, rows):
    """The summary as two narrower tables (certified, simulated) that fit a 1280 px page."""
    out = {}
    for name, keep in SUMMARY_GROUPS.items():
        idx = [i for i, h in enumerate(headers) if keep(h)]
        out[name] = ([headers[i] for i in idx], [[r[i] for i in idx] for r in rows])
    return out


def _context(study, figures):
    headers, rows = summary_table(study)
    cfg = dict(study.params["config"])
    cfg.pop("features", None)
    return {
        "p_d": study.params["p_d"], "eps": fmt(study.params["eps"]), "duration": fmt(study.params["duration"]),
        "camera": _camera_text(study.params.get("camera")),
        "headers": headers, "rows": rows, "summary_parts": _split(headers, rows),
        "verdict_blocks": [(r["name"], verdict_lines(r)) for r in study.rows], "calibration": calibration_table(study),
        "calibration_note": calibration_note(study), "real_loop": real_loop_table(study),
        "real_loop_note": real_loop_note(study), "montecarlo": montecarlo_table(study), "verdicts": [(r["name"], verdict(r)) for r in study.rows],
        "gainsets": [(r["name"], r["origin"],
                      ", ".join(fmt(v) for v in np.diag(r["certificate"]["K_c"])),
                      ", ".join(fmt(v) for v in np.diag(r["certificate"]["K_e"]))) for r in study.rows],
        "figures": figures, "command": study.provenance.get("command", "vfcert report"),
        "created": study.provenance.get("created"),
        "versions": ", ".join(f"{k} {'not installed' if v is None else v}"
                              for k, v in study.provenance.get("versions", {}).items()),
        "config": ", ".join(f"{k} = {'none' if v is None else v}" for k, v in cfg.items())
                  + "; features: 3x3 grid, pitch 0.1 m",
        "assumptions": study.provenance.get("assumptions", []),
    }


def html_text(study: Study) -> str:
    """The HTML report's text (:func:`render_html` writes it)."""
    import jinja2
    from markupsafe import Markup
    figures = [(k, cap, Markup(_svg(f))) for k, cap, f in all_figures(study)]  # our own SVG
    env = jinja2.Environment(loader=jinja2.PackageLoader("vfcert.reports", "templates"),
                             autoescape=jinja2.select_autoescape(["html"]))
    return env.get_template("report.html").render(**_context(study, figures))


def render_html(study: Study, path: str | os.PathLike) -> str | os.PathLike:
    """One self-contained HTML file: inline SVG figures, no network access.

    Parameters
    ----------
    study : Study
    path : str or path-like
        Written atomically.
    """
    atomic_write(path, html_text(study))
    return path


def _wrap_header(h, width=12):
    return "\n".join(textwrap.wrap(h, width)) if len(h) > width else h


def _summary_page(ctx):
    """Page 1: the summary table across the page, with the meaning of its columns."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(11.69, 8.27))
    fig.text(0.03, 0.95, "vfcert report: certified against simulated L2-gain", fontsize=15, weight="bold")
    fig.text(0.03, 0.91, f"p_d = {ctx['p_d']} m; paper scenario (Section 6) and worst-case target "
             f"(eps = {ctx['eps']}); camera: {ctx['camera']}", fontsize=9)
    ax = fig.add_axes([0.02, 0.40, 0.96, 0.48])
    ax.axis("off")
    headers = [_wrap_header(h) for h in ctx["headers"]]
    cells = [[textwrap.fill(c, 16) for c in row] for row in ctx["rows"]]
    # column widths in proportion to their longest line, filling the page's width
    longest = [max(max(len(x) for x in str(v).split("\n")) for v in [h] + [r[j] for r in cells])
               for j, h in enumerate(headers)]
    widths = [w / sum(longest) for w in longest]
    _table(ax, cells, headers, 8, 3.2, widths=widths)
    fig.text(0.03, 0.08, "\n".join(textwrap.wrap(
        "γ Theorem 2: smallest γ with P(γ) ⪰ 0 (48). γ tight: weighted storage certificate (vfcert "
        "documentation, Theory). γ linear: H∞ norm of the linearised loop (a floor). Empirical gain: "
        "√(∫|e|²/∫|V_wo|²) on the paper scenario. Min slack: smallest γ²∫|V_wo|² + 2V(0) − ∫|e|² over T > 0 (52). "
        "F_min: slowest frame rate at which the linearised sampled loop is stable (d = 0 / 1 frame of latency). "
        "On the camera: the verdict on the study's camera; γ_s is the L2-gain of the linearised sampled loop, "
        "exact for it and a floor for the nonlinear loop, not a certificate of it.", 190)), fontsize=8, va="bottom")
    return fig


def _table(ax, cells, headers, font_size, row_scale, widths=None, align="right"):
    """A table of the PDF pages: shaded header, the first column left-aligned."""
    tab = ax.table(cellText=cells, colLabels=headers, colWidths=widths, loc="upper center", cellLoc=align)
    tab.auto_set_font_size(False)
    tab.set_fontsize(font_size)
    tab.scale(1, row_scale)
    for (r, c), cell in tab.get_celld().items():
        if r == 0:
            cell.set_facecolor("#f2f4f7")
        if c == 0:
            cell.get_text().set_horizontalalignment("left")
    return tab


def _calibration_page(ctx, key="calibration", title="Calibration errors"):
    """A table on its own page (the calibration errors, the real loop), with what it means."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(11.69, 8.27))
    fig.text(0.03, 0.95, title, fontsize=13, weight="bold")
    headers, rows = ctx[key]
    ax = fig.add_axes([0.02, 0.45, 0.96, 0.45])
    ax.axis("off")
    _table(ax, [[textwrap.fill(c, 28) for c in r] for r in rows], [_wrap_header(h, 22) for h in headers], 8, 2.6)
    fig.text(0.03, 0.08, "\n".join(textwrap.wrap(ctx[f"{key}_note"], 190)), fontsize=8, va="bottom")
    return fig


def _montecarlo_page(ctx):
    """The Monte-Carlo table on its own page."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(11.69, 8.27))
    headers, rows = ctx["montecarlo"]
    fig.text(0.03, 0.95, headers[0], fontsize=13, weight="bold")
    ax = fig.add_axes([0.02, 0.3, 0.96, 0.6])
    ax.axis("off")
    _table(ax, [[textwrap.fill(r[0], 40), textwrap.fill(r[1], 110)] for r in rows], ["quantity", "value"], 8.5, 2.2,
           widths=[0.3, 0.7], align="left")
    return fig


def _verdict_page(ctx):
    """Page 2: one verdict per gain set, and the gain sets themselves."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(11.69, 8.27))
    fig.text(0.03, 0.95, "Verdicts and gain sets", fontsize=13, weight="bold")
    lines = []
    for name, v in ctx["verdicts"]:
        lines += textwrap.wrap(f"{name}: {v}", 170, subsequent_indent="    ") + [""]
    for g in ctx["gainsets"]:
        lines += textwrap.wrap(f"{g[0]}: {g[1]}", 170, subsequent_indent="    ")
        lines += textwrap.wrap(f"diag K_c = {g[2]};  diag K_e = {g[3]}", 170, initial_indent="    ",
                               subsequent_indent="    ") + [""]
    fig.text(0.03, 0.91, "\n".join(lines), fontsize=8.5, va="top", linespacing=1.35)
    return fig


def render_pdf(study: Study, path: str | os.PathLike) -> str | os.PathLike:
    """Paginated PDF: summary page with the table and verdicts, one page per figure, provenance.

    Parameters
    ----------
    study : Study
    path : str or path-like
        Written atomically.
    """
    atomic_write(path, pdf_bytes(study), mode="wb")
    return path


def render_both(study: Study, formats=("html", "pdf"), workers: int | None = None) -> dict:
    """``{"html": text, "pdf": bytes}`` for the formats asked, drawn side by side on two processes.

    The two are independent drawings of the same study (:func:`vfcert.parallel.run_tasks`: the PDF in a
    forked helper while this process draws the HTML; one after the other where there is one core).
    """
    from vfcert.parallel import Task, run_tasks
    makers = {"pdf": pdf_bytes, "html": html_text}  # the longer first
    return run_tasks([Task(f, makers[f], (study,)) for f in makers if f in formats], workers)


def pdf_bytes(study: Study) -> bytes:
    """The PDF report's bytes (:func:`render_pdf` writes them)."""
    import matplotlib
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure
    ctx = _context(study, [])
    buf = io.BytesIO()
    # TrueType fonts keep the text extractable; rc_context leaves the user's settings alone
    metadata = {"Title": "vfcert report: certified and simulated L2-gain of visual feedback control",
                "Subject": "Passivity-based 3-D visual feedback control, Theorem 2 and beyond",
                "Creator": f"vfcert {study.provenance.get('versions', {}).get('vfcert') or ''}".strip()}
    with matplotlib.rc_context({"pdf.fonttype": 42}), PdfPages(buf, metadata=metadata) as pdf:
        pdf.savefig(_summary_page(ctx))
        pdf.savefig(_verdict_page(ctx))
        if ctx["calibration"][1]:
            pdf.savefig(_calibration_page(ctx))
        if ctx["real_loop"][1]:
            pdf.savefig(_calibration_page(ctx, "real_loop", "The real loop: region of attraction and local gain"))
        if ctx["montecarlo"][1]:
            pdf.savefig(_montecarlo_page(ctx))
        # A4 landscape pages; the figures are drawn at that size with larger text
        for i, (key, cap, f) in enumerate(all_figures(study, font_size=13), 1):
            f.set_size_inches(11.69, 8.27)
            f.suptitle(f"Figure {i}. {cap}", fontsize=11)
            pdf.savefig(f)
        fig = Figure(figsize=(11.69, 8.27))
        lines = ["Provenance", f"Command: {ctx['command']}", f"Created: {ctx['created']}",
                 f"Versions: {ctx['versions']}", f"Loop: {ctx['config']}"] + \
                [f"Assumption: {a}" for a in ctx["assumptions"]]
        y = 0.94
        for i, line in enumerate(lines):
            fig.text(0.04, y, line, fontsize=12 if i == 0 else 8.5, weight="bold" if i == 0 else None, wrap=True)
            y -= 0.06
        pdf.savefig(fig)
    return buf.getvalue()


def render_terminal(study):
    """The summary table as plain text."""
    from vfcert.table import format_table
    headers, rows = summary_table(study)
    cal_headers, cal_rows = calibration_table(study)
    text = format_table(rows, headers) + "\n\n" + format_table(cal_rows, cal_headers)
    rl_headers, rl_rows = real_loop_table(study)
    text += "\n\n" + format_table(rl_rows, rl_headers)
    mc_headers, mc_rows = montecarlo_table(study)
    if mc_rows:
        text += "\n\n" + format_table(mc_rows, mc_headers)
    return text
