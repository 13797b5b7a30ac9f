"""What a reader sees of a report's layout, measured: text boxes of PDF pages, ink, legends of figures.

Used by tests/test_reports.py; each check returns the list of what it found wrong (empty: fine),
so that a test can also show that a check catches a bad layout.
"""

import itertools

import numpy as np

TOL = 0.6  # points: two glyph boxes that share less than this in x or y merely touch


def page_chars(page):
    """The glyphs of a pdfplumber page as an (n, 4) array x0, top, x1, bottom [pt] and their text."""
    chars = [c for c in page.chars if c["text"].strip()]
    box = np.array([[c["x0"], c["top"], c["x1"], c["bottom"]] for c in chars], dtype=float).reshape(-1, 4)
    return box, [c["text"] for c in chars]


def outside_page(page):
    """Glyphs of the page that are not wholly inside it."""
    box, text = page_chars(page)
    bad = (box[:, 0] < -TOL) | (box[:, 1] < -TOL) | (box[:, 2] > page.width + TOL) | (box[:, 3] > page.height + TOL)
    return [text[i] for i in np.flatnonzero(bad)]


def overlapping_glyphs(page):
    """Pairs of glyphs of the page whose boxes overlap (not merely touch): text drawn over text."""
    box, text = page_chars(page)
    out = []
    n = len(box)
    for i0 in range(0, n, 512):
        a = box[i0:i0 + 512, None, :]
        dx = np.minimum(a[..., 2], box[None, :, 2]) - np.maximum(a[..., 0], box[None, :, 0])
        dy = np.minimum(a[..., 3], box[None, :, 3]) - np.maximum(a[..., 1], box[None, :, 1])
        w = np.minimum(a[..., 2] - a[..., 0], box[None, :, 2] - box[None, :, 0])
        h = np.minimum(a[..., 3] - a[..., 1], box[None, :, 3] - box[None, :, 1])
        # neighbours in a word touch or kern by a fraction of a point; overlapping text shares a good part of a glyph
        hit = (dx > np.maximum(TOL, 0.3 * w)) & (dy > np.maximum(TOL, 0.3 * h))
        for i, j in zip(*np.nonzero(hit)):
            if j == i0 + i + 1 and abs(box[j, 1] - box[i0 + i, 1]) < 0.1:
                continue  # the next glyph of the same line: a kerning pair ("r," in bold) tucks in by design
            if i0 + i < j:
                out.append((text[i0 + i], text[j], tuple(np.round(box[i0 + i], 1)), tuple(np.round(box[j], 1))))
    return out


def text_across_cells(page):
    """Glyphs that cross the border of a table cell (a rectangle of the page they partly cover)."""
    box, text = page_chars(page)
    out = []
    for r in page.rects:
        x0, top, x1, bottom = r["x0"], r["top"], r["x1"], r["bottom"]
        if x1 - x0 < 2 or bottom - top < 2:
            continue  # a rule, not a cell
        dx = np.minimum(box[:, 2], x1) - np.maximum(box[:, 0], x0)
        dy = np.minimum(box[:, 3], bottom) - np.maximum(box[:, 1], top)
        touches = (dx > TOL) & (dy > TOL)
        inside = (box[:, 0] >= x0 - TOL) & (box[:, 2] <= x1 + TOL) & (box[:, 1] >= top - TOL) & (box[:, 3] <= bottom + TOL)
        out += [(text[i], (round(x0), round(top), round(x1), round(bottom))) for i in np.flatnonzero(touches & ~inside)]
    return out


def largest_blank_band(page, resolution=36):
    """The tallest horizontal band of the page without ink, as a share of the page's height (pypdfium2 render)."""
    img = np.asarray(page.to_image(resolution=resolution).original.convert("L"), dtype=float) / 255
    inked = (img < 0.85).any(axis=1)
    best = run = 0
    for v in inked:
        run = 0 if v else run + 1
        best = max(best, run)
    return best / len(inked)


def legends(fig):
    """Every legend of a matplotlib Figure: the figure's own and each axes'."""
    from matplotlib.legend import Legend
    out = list(fig.legends)
    for ax in fig.axes:
        out += [a for a in ax.artists if isinstance(a, Legend)]  # earlier legends of an axes with two
        leg = ax.get_legend()
        if leg is not None:
            out.append(leg)
    return out


def _style(handle):
    from matplotlib.lines import Line2D
    if isinstance(handle, Line2D):
        ls = handle.get_linestyle() if handle.get_linewidth() > 0 else "None"
        return ("line", ls, str(handle.get_marker()) if handle.get_marker() not in (None, "", " ", "None", "none")
                else "none")
    return (type(handle).__name__, getattr(handle, "get_hatch", lambda: None)())


def colour_only_legends(fig, limit=6):
    """Legends of more than ``limit`` entries of which two differ by colour alone (same line style and marker)."""
    bad = []
    for leg in legends(fig):
        handles = leg.legend_handles
        if len(handles) <= limit:
            continue
        styles = [_style(h) for h in handles]
        same = [(a.get_text(), b.get_text()) for (a, sa), (b, sb) in itertools.combinations(zip(leg.get_texts(), styles), 2)
                if sa == sb]
        if same:
            bad.append((len(handles), same[:3]))
    return bad


def _display_pieces(line):
    xy = line.get_transform().transform(np.asarray(line.get_xydata(), dtype=float))
    ok = np.all(np.isfinite(xy), axis=1)
    pieces, start = [], None
    for i, v in enumerate(list(ok) + [False]):
        if v and start is None:
            start = i
        elif not v and start is not None:
            pieces.append(xy[start:i])
            start = None
    return pieces


def covered_lines(fig):
    """Legends and texts inside an axes that lie on one of its data lines (drawn over a curve)."""
    from matplotlib.path import Path
    from matplotlib.transforms import Bbox
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    bad = []
    for ax in fig.axes:
        frame = ax.get_window_extent(renderer)
        from matplotlib.legend import Legend
        covers = [("legend", a.get_window_extent(renderer)) for a in ax.artists if isinstance(a, Legend)]
        leg = ax.get_legend()
        if leg is not None:
            covers.append(("legend", leg.get_window_extent(renderer)))
        covers += [(f"text {t.get_text()!r}", t.get_window_extent(renderer)) for t in ax.texts if t.get_visible()
                   and t.get_text().strip()]
        for what, bb in covers:
            both = Bbox.intersection(bb, frame)
            if both is None or both.width < 1 or both.height < 1:
                continue  # outside the axes: it covers nothing of its data
            inner = both.padded(-1)
            for line in ax.get_lines():
                if not line.get_visible():
                    continue
                for piece in _display_pieces(line):
                    if line.get_linestyle() in ("None", "none", " ", "") or line.get_linewidth() == 0:
                        hit = bool(np.any((piece[:, 0] > inner.x0) & (piece[:, 0] < inner.x1) & (piece[:, 1] > inner.y0)
                                          & (piece[:, 1] < inner.y1)))
                    else:
                        hit = Path(piece).intersects_bbox(inner, filled=False) if len(piece) > 1 else bool(
                            inner.contains(*piece[0]))
                    if hit:
                        bad.append((ax.get_title()[:40], what, line.get_label()))
                        break
    return bad


def axes_without_units(fig):
    """Axes labels of a matplotlib Figure that name no unit in brackets, on every axis that shows tick labels.

    An inset (an axes inside another) shares its parent's units and labels.
    """
    import re
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    insets = {id(c) for ax in fig.axes for c in getattr(ax, "child_axes", [])}
    bad = []
    for ax in fig.axes:
        if id(ax) in insets:
            continue
        for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            shown = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text().strip()]
            if shown and not re.search(r"\[[^\]]+\]", axis.get_label_text()):
                bad.append((ax.get_title()[:40] or fig.get_suptitle()[:40], name, axis.get_label_text()))
    return bad
