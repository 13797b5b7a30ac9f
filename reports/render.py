"""Renderers of a :class:`vfcert.reports.study.Study`: self-contained HTML (Jinja2) and PDF (matplotlib)."""

from __future__ import annotations

import io
import os
import re
from typing import TYPE_CHECKING

import numpy as np

from vfcert.io import atomic_write
from vfcert.reports.figures import all_figures
from vfcert.reports.fmt import (REAL_LOOP_TITLE, REPORT_TITLE, SUMMARY_GROUPS, VERDICT_MARKS, calibration_note,
                                calibration_table, fmt, montecarlo_table, real_loop_note, real_loop_table, summary_note,
                                summary_table, verdict_headline, verdict_lines)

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
        "headers": headers, "rows": rows, "summary_parts": _split(headers, rows),
        "title": REPORT_TITLE, "real_loop_title": REAL_LOOP_TITLE, "summary_note": summary_note(study),
        "intro": (f"Reference p_d = {study.params['p_d']} m, R_d = I. Scenario: Section 6 of the paper (target moving "
                  "for 0 ≤ t < 4 s, static until 8 s), and a worst-case target with constant body twist ε·v₁ "
                  f"(ε = {fmt(study.params['eps'])}); both simulated (nonlinear loop), also with the study's camera "
                  f"({_camera_text(study.params.get('camera'))})."),
        "verdict_blocks": [(r["name"], _headline(r), verdict_lines(r)) for r in study.rows],
        "calibration": calibration_table(study),
        "calibration_note": calibration_note(study), "real_loop": real_loop_table(study),
        "real_loop_note": real_loop_note(study), "montecarlo": montecarlo_table(study),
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


# The PDF's pages: A4 landscape, filled from the top by a small layout of measured text (every line is wrapped to
# the width it is drawn in, every table cell holds its text, and a block that does not fit goes to the next page).
_PAGE = (11.69, 8.27)
_MARGIN = 0.45  # inches
_COLOURS = {"pass": ("#14532d", "#e3f2e7"), "fail": ("#8a1c12", "#fbe4e1"), "open": ("#6b4e00", "#fdf3d8"),
            "n/a": ("#444444", "#eeeeee")}
"""Text and background of a verdict of each state, as the HTML's (the mark and the words say it too)."""


class _Sheets:
    """Pages of measured text: paragraphs, tables and verdict rows, flowed from the top of a page to the next.

    Every line is wrapped to the width it is drawn in, every table cell holds its text, a table that
    does not fit goes on on the next page under its header again. ``pdf=None`` lays the pages out
    without keeping them (to measure how full the last one is). ``scale`` multiplies every font size;
    ``widths`` is the cache of text widths at 1 pt [in] the layouts of one PDF share (one font: the rc's).
    """

    def __init__(self, pdf, scale=1.0, widths=None):
        self.pdf, self.scale, self.fig, self.y, self.pages = pdf, scale, None, 0.0, 0
        self.fills = []  # how full each finished page was
        self._unit, self._drawn = 0, []  # the unit being drawn; (unit, artist) of the page
        self.width = _PAGE[0] - 2 * _MARGIN
        self._renderer, self._widths = None, {} if widths is None else widths

    # -- measuring
    def _measure(self, text, size, weight="normal"):
        """The width [in] of ``text`` at ``size`` points: measured once at 100 pt (unhinted, as the PDF's), scaled."""
        key = (text, weight)
        if key not in self._widths:
            from matplotlib.font_manager import FontProperties
            if self._renderer is None:
                from matplotlib.backends.backend_agg import FigureCanvasAgg
                from matplotlib.figure import Figure
                self._renderer = FigureCanvasAgg(Figure(figsize=_PAGE, dpi=100)).get_renderer()
            w, _, _ = self._renderer.get_text_width_height_descent(text, FontProperties(size=100, weight=weight),
                                                                   ismath=False)
            self._widths[key] = w / self._renderer.dpi / 100
        return 1.03 * self._widths[key] * size  # 3 % over: the kerning between words, the PDF's rounding

    def wrap(self, text, width, size, weight="normal"):
        """``text`` as lines no wider than ``width`` inches (a word wider than that is cut).

        A line's width is the sum of its words' and spaces' (each measured once); the 3 % that
        :meth:`_measure` adds covers the kerning between them.
        """
        space = self._measure(" ", size, weight)
        lines = []
        for para in str(text).split("\n"):
            cur, cur_w = "", 0.0
            for word in para.split(" "):
                w = self._measure(word, size, weight)
                while len(word) > 1 and w > width:  # a long path or command: cut where it fills the line
                    k = len(word) - 1
                    while k > 1 and self._measure(word[:k], size, weight) > width:
                        k -= 1
                    if cur:
                        lines.append(cur)
                    lines.append(word[:k])
                    cur, cur_w, word = "", 0.0, word[k:]
                    w = self._measure(word, size, weight)
                if cur and cur_w + space + w > width:
                    lines.append(cur)
                    cur, cur_w = word, w
                elif cur:
                    cur, cur_w = f"{cur} {word}", cur_w + space + w
                else:
                    cur, cur_w = word, w
            lines.append(cur)
        return lines

    @staticmethod
    def line_height(size):
        return 1.28 * size / 72

    # -- pages
    def unit(self):
        """Start a unit: what stays together (a heading and its table); a page that a unit leaves early is spread."""
        self._unit += 1

    def _spread(self):
        """Share the room a unit left at the page's foot between the page's units (when it is at most a third of
        the page; 0.3 in more between two units at most)."""
        units = sorted({u for u, _ in self._drawn})
        room = self.room()
        if len(units) < 2 or room <= 0 or room > _PAGE[1] / 3:
            return
        step = min(room / (len(units) - 1), 0.3) / _PAGE[1]  # at most 0.3 in more between two units
        rank = {u: k for k, u in enumerate(units)}
        for u, artist in self._drawn:
            if hasattr(artist, "get_xy"):
                x, y = artist.get_xy()
                artist.set_xy((x, y - rank[u] * step))
            else:
                x, y = artist.get_position()
                artist.set_position((x, y - rank[u] * step))

    def new_page(self):
        from matplotlib.figure import Figure
        if self.fig is not None:
            self.fills.append(self.filled())
            self._spread()
        self.close()
        self.fig, self.y = Figure(figsize=_PAGE) if self.pdf is not None else True, _MARGIN
        self.pages += 1

    def close(self):
        if self.fig is not None and self.pdf is not None:
            self.pdf.savefig(self.fig)
        self.fig, self._drawn = None, []

    def room(self):
        return _PAGE[1] - _MARGIN - self.y if self.fig is not None else 0.0

    def filled(self):
        """How much of the current page's height is used (0 to 1)."""
        return self.y / (_PAGE[1] - _MARGIN) if self.fig is not None else 0.0

    def need(self, height):
        """Start a new page unless ``height`` inches fit on this one."""
        if height > self.room():
            self.new_page()

    def _text(self, x, y, text, size, weight="normal", color="#1a1a1a", ha="left"):
        """One line at ``x`` inches from the left, its top ``y`` inches from the top of the page."""
        if self.pdf is None:
            return  # only measuring
        self._drawn.append((self._unit, self.fig.text(x / _PAGE[0], 1 - y / _PAGE[1], text, fontsize=size,
                                                      weight=weight, color=color, ha=ha, va="top", parse_math=False)))

    def _rect(self, x, y, w, h, face, edge="#c8c8c8"):
        from matplotlib.patches import Rectangle
        if self.pdf is None:
            return
        self._drawn.append((self._unit, self.fig.add_artist(Rectangle(
            (x / _PAGE[0], 1 - (y + h) / _PAGE[1]), w / _PAGE[0], h / _PAGE[1], transform=self.fig.transFigure,
            facecolor=face, edgecolor=edge, lw=0.5))))

    # -- blocks
    def paragraph(self, text, size=8.5, weight="normal", gap=0.1, keep=0.0):
        """Wrapped text across the page; ``keep``: inches of what follows that must fit on the same page."""
        size *= self.scale
        lines = self.wrap(text, self.width, size, weight)
        lh = self.line_height(size)
        self.need(min(len(lines), 2) * lh + keep)  # a long paragraph goes on on the next page
        for line in lines:
            self.need(lh)
            self._text(_MARGIN, self.y, line, size, weight)
            self.y += lh
        self.y += gap * self.scale

    def heading(self, text, size=13, keep=1.0):
        self.y += 0.05
        self.paragraph(text, size, "bold", gap=0.06, keep=keep)

    def columns(self, rows, size, pad=0.05, bold=()):
        """Column widths [in] that fill the page for ``rows`` (lists of cell texts), and the font size they need.

        Every column gets its longest word; what is left is shared in proportion to how much more each
        column's longest unwrapped cell needs. ``bold``: the row indices drawn in bold. A table whose longest
        words do not fit shrinks its font.
        """
        size *= self.scale
        n = len(rows[0])
        while True:
            weight = ["bold" if i in bold else "normal" for i in range(len(rows))]
            natural = [max(self._measure(r[j], size, w) for r, w in zip(rows, weight)) + 2 * pad for j in range(n)]
            least = [max(self._measure(word, size, w) for r, w in zip(rows, weight) for word in r[j].split(" "))
                     + 2 * pad for j in range(n)]
            if sum(least) <= self.width or size <= 5:
                break
            size -= 0.25
        if sum(natural) <= self.width:
            return [v * self.width / sum(natural) for v in natural], size
        t = (self.width - sum(least)) / (sum(natural) - sum(least))
        return [lo + t * (na - lo) for lo, na in zip(least, natural)], size

    def table(self, headers, rows, size=8, align=None, fills=None, pad=0.05, gap=0.15, layout=None, first_bold=False,
              measure=False):
        """A table across the page (``headers`` None: without a header row); ``measure``: only its height [in].

        ``align``: per column "left" or "right" (default: the first left, the others right); ``fills``: per
        cell ``(text colour, background)`` or None; ``layout``: ``(widths, size)`` of :meth:`columns` (tables
        that share their columns), else the table's own.
        """
        rows = [[str(c) for c in r] for r in rows]
        n = len(rows[0]) if rows else len(headers)
        align = align or ["left"] + ["right"] * (n - 1)
        cells = ([list(headers)] if headers is not None else []) + rows
        head = 1 if headers is not None else 0
        widths, size = layout or self.columns(cells, size, pad, bold=(0,) if head else ())
        lh = self.line_height(size)
        bold = [["bold"] * n] * head + [["bold" if first_bold and j == 0 else "normal" for j in range(n)] for _ in rows]
        wrapped = [[self.wrap(r[j], widths[j] - 2 * pad, size, b[j]) for j in range(n)] for r, b in zip(cells, bold)]
        heights = [max(len(c) for c in r) * lh + 2 * pad for r in wrapped]
        fills = [[None] * n] * head + [(fills[i] if fills else [None] * n) for i in range(len(rows))]
        if measure:
            return sum(heights) + gap * self.scale
        self.need(sum(heights[:head + 1]))
        for i, (r, h) in enumerate(zip(wrapped, heights)):
            if i >= head and h > self.room():  # the table goes on on the next page, under its header again
                self.new_page()
                if head:
                    self._row(wrapped[0], widths, heights[0], align, size, bold[0], pad, fills[0], lh, True)
            self._row(r, widths, h, align, size, bold[i], pad, fills[i], lh, i < head)
        self.y += gap * self.scale

    def _row(self, cells, widths, h, align, size, weights, pad, fills, lh, header):
        x = _MARGIN
        for lines, w, al, weight, fill in zip(cells, widths, align, weights, fills):
            color, face = fill or ("#1a1a1a", "#f2f4f7" if header else "white")
            self._rect(x, self.y, w, h, face)
            for k, line in enumerate(lines):
                self._text(x + pad if al == "left" else x + w - pad, self.y + pad + k * lh, line, size, weight,
                           color, ha=al)
            x += w
        self.y += h

    def labelled(self, lines, size=8, label_width=2.3, gap=0.16, measure=False):
        """``[(label, text)]`` as two columns: the label in bold, the text wrapped beside it.

        ``measure``: only return the height it takes [in].
        """
        size *= self.scale
        lh = self.line_height(size)
        wrapped = [(self.wrap(label, label_width - 0.1, size, "bold"), self.wrap(text, self.width - label_width, size))
                   for label, text in lines]
        if measure:
            return sum(max(len(a), len(b)) * lh + 0.02 for a, b in wrapped) + gap * self.scale
        for left, right in wrapped:
            self.need(max(len(left), len(right)) * lh)
            for k, line in enumerate(left):
                self._text(_MARGIN, self.y + k * lh, line, size, "bold", "#333333")
            for k, line in enumerate(right):
                self._text(_MARGIN + label_width, self.y + k * lh, line, size)
            self.y += max(len(left), len(right)) * lh + 0.02
        self.y += gap * self.scale


def _verdict_cells(headline, labels=True):
    """A verdict line as table cells (mark, label, words) and their colours (the mark and words say the state)."""
    cells = [f"{h['mark']} {h['label']}: {h['words']}" if labels else f"{h['mark']} {h['words']}" for h in headline]
    return cells, [_COLOURS[h["state"]] for h in headline]


def _text_pages(sh, ctx):
    """The PDF's text pages, flowed: title, the verdicts at a glance and the summary, the cards, the tables.

    Each :meth:`_Sheets.unit` is what stays together; the last page is not spread (its fill is what
    :func:`_best_scale` chooses the font scale for).
    """
    blocks = ctx["verdict_blocks"]
    sh.new_page()
    sh.unit()
    sh.paragraph(ctx["title"], 16, "bold", gap=0.06)
    sh.paragraph(ctx["intro"], 9, gap=0.12)
    sh.unit()
    sh.heading("At a glance: the verdicts of each gain set", 12)
    labels = [h["label"] for h in blocks[0][1]] if blocks else []
    same = all([h["label"] for h in b[1]] == labels for b in blocks)
    glance = [[name] + _verdict_cells(headline, labels=not same)[0] for name, headline, _ in blocks]
    sh.table(["gain set"] + (labels if same else ["verdict"] * len(labels)), glance, 8.5, align=["left"] * 5,
             fills=[[None] + _verdict_cells(h)[1] for _, h, _ in blocks], first_bold=True)
    sh.unit()
    sh.heading("Summary", 12)
    sh.table(ctx["headers"], ctx["rows"], 8)
    sh.paragraph(ctx["summary_note"], 8)
    # each card opens with its verdict line: one row, its columns shared by every card; a card is kept whole
    lines = [[name] + _verdict_cells(headline)[0] for name, headline, _ in blocks]
    layout = sh.columns(lines, 8) if lines else None
    for k, ((name, headline, details), line) in enumerate(zip(blocks, lines)):
        row = dict(align=["left"] * len(line), fills=[[None] + _verdict_cells(headline)[1]], layout=layout,
                   first_bold=True, gap=0.06)
        height = sh.table(None, [line], 8, measure=True, **row) + sh.labelled(details, measure=True)
        sh.unit()
        if k == 0:
            sh.heading("Verdicts of each gain set", 13, keep=height)
        sh.need(height)
        sh.table(None, [line], 8, **row)
        sh.labelled(details)
    for key, title in (("calibration", "Calibration errors"), ("real_loop", ctx["real_loop_title"])):
        headers, rows = ctx[key]
        if rows:
            sh.unit()
            sh.heading(title, 13)
            sh.table(headers, rows, 8, align=["left"] * len(headers))
            sh.paragraph(ctx[f"{key}_note"], 8)
    headers, rows = ctx["montecarlo"]
    if rows:
        sh.unit()
        sh.heading(headers[0], 13)
        sh.table(["quantity", "value"], rows, 8.5, align=["left", "left"])


_SCALES = tuple(round(0.9 + 0.02 * k, 2) for k in range(18))
"""The font scales the text pages are tried at, 0.9 to 1.24 (the tables' 8 pt at 1.0)."""


def _best_scale(ctx, widths):
    """The font scale that fills the last text page most, every other page at least two thirds full (they are
    spread to the foot); of equals (to 5 %), the nearest 1."""
    tried = []
    for scale in _SCALES:
        sh = _Sheets(None, scale, widths)
        _text_pages(sh, ctx)
        ok = all(f >= 2 / 3 for f in sh.fills)
        tried.append((ok, round(20 * sh.filled()) / 20, -abs(scale - 1), scale))
    return max(tried)[3]


def _headline(row):
    """The verdict line of a card as the renderers draw it: label, words, state, mark, CSS class."""
    return [{"label": label, "words": words, "state": state, "mark": VERDICT_MARKS[state],
             "css": "na" if state == "n/a" else state} for label, words, state in verdict_headline(row)]


def _figure_page(fig, caption, size=11):
    """A figure on an A4 landscape page under its caption, wrapped to the page (the figure's own title joins it)."""
    fig.set_size_inches(*_PAGE)
    own = getattr(fig, "_suptitle", None)
    if own is not None and own.get_text():
        caption = f"{caption} ({own.get_text()})"
        own.set_text("")
    sheets = _Sheets(None)
    lines = sheets.wrap(caption, _PAGE[0] - 2 * _MARGIN, size)
    band = _MARGIN * 0.6 + len(lines) * sheets.line_height(size) + 0.1
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.set(rect=(0.01, 0.01, 0.98, 1 - band / _PAGE[1] - 0.005))
    for k, line in enumerate(lines):
        fig.text(0.5, 1 - (_MARGIN * 0.6 + k * sheets.line_height(size)) / _PAGE[1], line, fontsize=size, ha="center",
                 va="top", parse_math=False)
    return fig


def render_pdf(study: Study, path: str | os.PathLike) -> str | os.PathLike:
    """Paginated PDF: the verdicts and the summary, the cards and tables, one page per figure, provenance.

    Every page is A4 landscape. The first page has the report's title (the HTML's), each gain set's
    verdict line and the summary table; the text pages after it flow the cards, the calibration
    table and the proven region of attraction's; a block that does not fit starts the next page.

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
    ctx = _context(study, [])
    buf = io.BytesIO()
    # TrueType fonts keep the text extractable; rc_context leaves the user's settings alone
    metadata = {"Title": REPORT_TITLE,
                "Subject": "Passivity-based 3-D visual feedback control, Theorem 2 and beyond",
                "Creator": f"vfcert {study.provenance.get('versions', {}).get('vfcert') or ''}".strip()}
    with matplotlib.rc_context({"pdf.fonttype": 42}), PdfPages(buf, metadata=metadata) as pdf:
        widths: dict = {}
        sh = _Sheets(pdf, _best_scale(ctx, widths), widths)
        _text_pages(sh, ctx)
        sh.close()
        for i, (key, cap, f) in enumerate(all_figures(study, font_size=13), 1):
            pdf.savefig(_figure_page(f, f"Figure {i}. {cap}"))
        sh = _Sheets(pdf, widths=widths)
        sh.new_page()
        sh.heading("Gain sets", 13)
        sh.table(["gain set", "origin", "diag K_c", "diag K_e"], [list(g) for g in ctx["gainsets"]], 9,
                 align=["left"] * 4, first_bold=True, gap=0.25)
        sh.heading("Provenance", 13)
        sh.table(None, [["Command", ctx["command"]], ["Created", ctx["created"] or "n/a"],
                        ["Versions", ctx["versions"]], ["Loop", ctx["config"]]]
                 + [["Assumption", a] for a in ctx["assumptions"]], 9, align=["left", "left"], pad=0.08,
                 first_bold=True)
        sh.close()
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
