"""vfcert.reports: the study (certified against simulated), its figures, HTML and PDF renderers."""

from vfcert.reports.render import render_html, render_pdf, render_terminal
from vfcert.reports.study import Study, run_study

__all__ = ["Study", "run_study", "render_html", "render_pdf", "render_terminal"]
