"""The documentation as a reader offline sees it: Sphinx builds it, its maths renders with no network."""

import subprocess
import sys

import pytest


@pytest.mark.slow
def test_the_theory_pages_maths_renders_offline(tmp_path):
    pytest.importorskip("sphinx")
    pytest.importorskip("numpydoc")
    from conftest import browser_probe
    import os
    docs = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs")
    out = tmp_path / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-q", "-n", "-W", "--keep-going", "-b", "html", docs, str(out)],
                          capture_output=True,
                          text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    html = (out / "theory.html").read_text(encoding="utf-8")
    assert "cdn.jsdelivr" not in html and "_static/mathjax/tex-chtml.js" in html
    got = browser_probe(out / "theory.html", tmp_path, 1400)
    assert got["math"] > 50, got  # MathJax typeset the page from the bundled copy
    assert got["body"] <= got["window"] and not [w for w in got["wide"] if w == "PRE"], got
