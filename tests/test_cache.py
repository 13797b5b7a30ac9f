"""The compiled kernel's cache lives in a per-user folder, never inside the installed package.

A cache inside ``site-packages/vfcert`` is in no installer's record: a later editable install
leaves it behind, and the leftover folder shadows the editable package (``vfcert`` then fails
to import).  These tests read where numba will write, in a fresh process each.
"""

import json
import os
import subprocess
import sys

import pytest

_PROBE = ("import json, os, vfcert.sim.kernel as k; "
          "print(json.dumps({'index': k.run_rkmk4._cache._cache_file._index_path, "
          "'package': os.path.dirname(os.path.dirname(os.path.abspath(k.__file__)))}))")


def _where(env_update):
    env = {k: v for k, v in os.environ.items()
           if k not in ("VFCERT_CACHE_DIR", "NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(env_update)
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _inside(path, folder):
    return os.path.commonpath([os.path.realpath(path), os.path.realpath(folder)]) == os.path.realpath(folder)


def test_the_default_cache_is_in_the_users_cache_folder(tmp_path):
    where = _where({"XDG_CACHE_HOME": str(tmp_path)})
    assert _inside(where["index"], tmp_path / "vfcert" / "numba")
    assert not _inside(where["index"], where["package"])


def test_vfcert_cache_dir_overrides(tmp_path):
    where = _where({"VFCERT_CACHE_DIR": str(tmp_path / "mine"), "NUMBA_CACHE_DIR": str(tmp_path / "numba")})
    assert _inside(where["index"], tmp_path / "mine" / "numba")


def test_numbas_own_override_is_honoured(tmp_path):
    where = _where({"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "XDG_CACHE_HOME": str(tmp_path / "xdg")})
    assert _inside(where["index"], tmp_path / "numba")


def test_an_unwritable_home_falls_back_to_the_temporary_folder(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes everywhere: a file where the folder should be stands in")
    (tmp_path / "ro").mkdir(mode=0o500)
    where = _where({"XDG_CACHE_HOME": str(tmp_path / "ro")})
    assert not _inside(where["index"], where["package"])


def test_a_file_where_the_cache_folder_should_be_falls_back(tmp_path):
    (tmp_path / "vfcert").write_text("not a folder")
    where = _where({"XDG_CACHE_HOME": str(tmp_path)})
    assert not _inside(where["index"], tmp_path)
    assert not _inside(where["index"], where["package"])


def test_numbas_setting_is_restored_after_the_kernel_is_decorated():
    from numba.core import config

    import vfcert.sim.kernel  # noqa: F401
    assert config.CACHE_DIR == (os.environ.get("NUMBA_CACHE_DIR") or "")
