import os

import numpy as np
import pytest
from hypothesis import settings

# every command the suite runs (in process or not) fails if it drops an option it was given (ReadOptions)
os.environ.setdefault("VFCERT_CHECK_OPTIONS", "1")

# CI runs the same examples every time; locally hypothesis explores
settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")

PAPER_PD = np.array([0.0, 0.0, 1.0])
# Section 6 of the paper: (K_c, K_e, the gamma the paper reports)
PAPER_GAINS = [(24.0, 2.4, 0.61), (72.0, 24.0, 0.21)]


def random_rotation(rng):
    from scipy.spatial.transform import Rotation
    return Rotation.random(random_state=rng).as_matrix()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def chromium():
    """Headless Chromium's path: skipped locally without it, a failure in CI (.ci/run installs it)."""
    import shutil
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI"):
        pytest.fail("Chromium is required in CI (.ci/run installs Debian's chromium)")
    pytest.skip("no Chromium on this machine")


# What a page measures of itself once loaded: horizontal overflow of the body and of every table, MathJax's output,
# the width the content takes, text that overflows its box, and each gain set's card: its first element and the rows
# its verdict line takes
_PROBE = """<script>window.addEventListener('load', function () { setTimeout(function () {
  var doc = document.documentElement, wide = [], over = [], cards = [];
  document.querySelectorAll('table, pre, .table-wrap').forEach(function (t) {
    if (t.scrollWidth > t.clientWidth + 1 || t.getBoundingClientRect().right > window.innerWidth + 1)
      wide.push(t.id || t.tagName); });
  document.querySelectorAll('td, th, dt, dd, p, li, h1, h2, h3, figcaption, .v').forEach(function (e) {
    var r = e.getBoundingClientRect();
    if (getComputedStyle(e).overflowX === 'visible' && (e.scrollWidth > e.clientWidth + 1 || r.right > window.innerWidth + 1))
      over.push(e.tagName + ': ' + e.textContent.slice(0, 40)); });
  document.querySelectorAll('section.verdict').forEach(function (c) {
    var first = c.firstElementChild, tops = {}, top = Infinity;
    first.querySelectorAll('.v').forEach(function (v) { tops[Math.round(v.getBoundingClientRect().top)] = 1; });
    Array.prototype.forEach.call(c.querySelectorAll('*'), function (e) {
      if (e.textContent.trim() && !first.contains(e) && e !== first) top = Math.min(top, e.getBoundingClientRect().top); });
    cards.push({first: first.className, rows: Object.keys(tops).length, chips: first.querySelectorAll('.v').length,
                above: first.getBoundingClientRect().top <= top, text: first.textContent.replace(/\\s+/g, ' ').trim()}); });
  var out = document.createElement('pre'); out.id = 'vfcert-probe';
  out.textContent = JSON.stringify({body: doc.scrollWidth, window: window.innerWidth, wide: wide,
                                    math: document.querySelectorAll('mjx-container').length,
                                    content: document.body.getBoundingClientRect().width, overflow: over, cards: cards});
  document.body.appendChild(out); }, 1500); });</script>"""


def browser_probe(html_path, tmp_path, width=1280, height=1600):
    """Open a page in headless Chromium with no network and return what it measured of itself (dict)."""
    import json
    import re
    import subprocess
    src = open(html_path, encoding="utf-8").read()
    probe = os.path.join(os.path.dirname(os.path.abspath(html_path)), "_vfcert_probe.html")
    with open(probe, "w", encoding="utf-8") as f:
        f.write(src.replace("</body>", _PROBE + "</body>"))
    try:
        proc = subprocess.run(
            [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--proxy-server=127.0.0.1:9",  # no network: anything fetched from outside fails
             f"--user-data-dir={tmp_path / 'probe-profile'}", f"--window-size={width},{height}",
             "--virtual-time-budget=10000", "--dump-dom", f"file://{probe}"],
            capture_output=True, text=True, timeout=120)
    finally:
        os.remove(probe)
    m = re.search(r'<pre id="vfcert-probe">(.*?)</pre>', proc.stdout, re.S)
    assert m, proc.stderr[-2000:]
    return json.loads(m.group(1).replace("&quot;", '"'))


def pytest_collection_modifyitems(config, items):
    # Under pytest-xdist (--dist loadgroup), the tests that use a module-scoped fixture of their file run on one
    # worker, so that the fixture (a whole study, a proven gain file) is computed once, not once a worker.
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        if any(defs and defs[-1].scope == "module" for defs in info.name2fixturedefs.values()):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
