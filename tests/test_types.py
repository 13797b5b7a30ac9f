"""Types: mypy on the installed layout of the package (default strictness), and on a user's script.

The installed layout (``vfcert/``, ``vfcert/certify``, ``vfcert/sim``, ``vfcert/reports``) is
laid out with links to the source folders, as the wheel has it, so the check needs no build.
"""

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

pytest.importorskip("mypy")


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    top = tmp_path_factory.mktemp("typed")
    pkg = top / "vfcert"
    pkg.mkdir()
    for entry in os.listdir(os.path.join(ROOT, "vfcert")):
        if entry != "__pycache__":
            os.symlink(os.path.join(ROOT, "vfcert", entry), pkg / entry)
    for sub in ("certify", "sim", "reports"):
        os.symlink(os.path.join(ROOT, sub), pkg / sub)
    return top


def _mypy(cwd, *args):
    return subprocess.run([sys.executable, "-m", "mypy", "--config-file", os.path.join(ROOT, "pyproject.toml"),
                           "--cache-dir", str(cwd / ".mypy_cache"), *args], cwd=cwd, capture_output=True, text=True)


@pytest.mark.slow
def test_mypy_finds_no_error_in_the_package(layout):
    proc = _mypy(layout, "-p", "vfcert")
    assert proc.returncode == 0, proc.stdout[-3000:]


@pytest.mark.slow
def test_a_users_script_is_type_checked(layout):
    good = layout / "good.py"
    good.write_text(textwrap.dedent("""
        import vfcert
        cert = vfcert.certify_gains(24, 2.4, [0, 0, 1])
        g: float | None = cert.gamma_theorem2
        d = vfcert.design([0, 0, 1], "scalar", vfcert.Limits(kc_max=24, ke_max=2.4))
        c: vfcert.Certificate = d.certificate
        run: vfcert.SimResult = vfcert.simulate(24, 2.4, [0, 0, 1])
    """))
    assert _mypy(layout, str(good)).returncode == 0
    bad = layout / "bad.py"
    bad.write_text("import vfcert\ns: str = vfcert.certify_gains(24, 2.4, [0, 0, 1]).gamma_theorem2\n")
    proc = _mypy(layout, str(bad))
    assert proc.returncode == 1 and "Incompatible types in assignment" in proc.stdout, proc.stdout


def test_the_lazy_names_and_their_stubs_agree():
    import ast
    import vfcert
    tree = ast.parse(open(os.path.join(ROOT, "vfcert", "__init__.py")).read())
    stubbed = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for imp in node.body:
                for a in imp.names:
                    stubbed[a.name] = imp.module
    assert stubbed == vfcert._LAZY
