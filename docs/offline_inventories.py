"""Intersphinx inventories for the outside names the documentation links, written offline.

The documentation builds without a network (CI reaches package registries only), so the
inventories of numpy, scipy, python-control, cvxpy and Python cannot be downloaded at build
time. This table holds the objects our pages name, each with its page on the project's
documentation site; ``conf.py`` writes them as ``objects.inv`` files (Sphinx's version 2
format) and ``intersphinx_mapping`` reads those first and the site's own inventory only
when they lack a name. Add a row when a docstring names a new outside object.
"""

import os
import zlib

SITES = {
    "python": ("https://docs.python.org/3/", [
        ("os.PathLike", "py:class", "library/os.html#os.PathLike"),
        ("logging", "py:module", "library/logging.html#module-logging"),
    ]),
    "numpy": ("https://numpy.org/doc/stable/", [
        ("numpy.ndarray", "py:class", "reference/generated/numpy.ndarray.html#numpy.ndarray"),
        ("numpy.dtype", "py:class", "reference/generated/numpy.dtype.html#numpy.dtype"),
        ("numpy.typing.ArrayLike", "py:data", "reference/typing.html#numpy.typing.ArrayLike"),
        ("numpy.typing.ArrayLike", "py:class", "reference/typing.html#numpy.typing.ArrayLike"),
        ("numpy.linalg.eigvalsh", "py:function", "reference/generated/numpy.linalg.eigvalsh.html"),
    ]),
    "scipy": ("https://docs.scipy.org/doc/scipy/", [
        ("scipy.linalg.solve_discrete_lyapunov", "py:function",
         "reference/generated/scipy.linalg.solve_discrete_lyapunov.html"),
        ("scipy.linalg.expm", "py:function", "reference/generated/scipy.linalg.expm.html"),
        ("scipy.io.loadmat", "py:function", "reference/generated/scipy.io.loadmat.html"),
    ]),
    "control": ("https://python-control.readthedocs.io/en/latest/", [
        ("control.StateSpace", "py:class", "generated/control.StateSpace.html"),
        ("control.norm", "py:function", "generated/control.norm.html"),
    ]),
    "cvxpy": ("https://www.cvxpy.org/", [
        ("cvxpy.Parameter", "py:class", "api_reference/cvxpy.expressions.html#parameter"),
        ("cvxpy.Variable", "py:class", "api_reference/cvxpy.expressions.html#variable"),
        ("cvxpy.Problem", "py:class", "api_reference/cvxpy.problems.html#problem"),
    ]),
}


def write_inventories(folder):
    """Write ``<folder>/<site>.inv`` for every site; returns Sphinx's ``intersphinx_mapping``."""
    os.makedirs(folder, exist_ok=True)
    mapping = {}
    for site, (url, rows) in SITES.items():
        path = os.path.join(folder, f"{site}.inv")
        header = (f"# Sphinx inventory version 2\n# Project: {site}\n# Version: \n"
                  "# The remainder of this file is compressed using zlib.\n").encode()
        body = "".join(f"{name} {role} 1 {uri} -\n" for name, role, uri in rows).encode()
        with open(path, "wb") as fh:
            fh.write(header + zlib.compress(body))
        mapping[site] = (url, (path, None))  # the offline table first, the site's inventory if reachable
    return mapping
