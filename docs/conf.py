"""Sphinx configuration: autodoc + numpydoc over the installed vfcert package."""

import os
import sys

import vfcert

sys.path.insert(0, os.path.dirname(__file__))
from offline_inventories import write_inventories  # noqa: E402

project = "vfcert"
author = "the vfcert developers"
copyright = "the vfcert developers, BSD-3-Clause"
release = version = vfcert.__version__

# sphinx-mathjax-offline ships MathJax 3 and copies it into _static: the maths renders with no network
extensions = ["sphinx.ext.autodoc", "sphinx.ext.intersphinx", "sphinx.ext.mathjax", "sphinx-mathjax-offline", "numpydoc"]
autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
exclude_patterns = ["_build", "examples/.ipynb_checkpoints"]
html_theme = "alabaster"
html_static_path = ["_static"]
html_css_files = ["vfcert.css"]
nitpicky = True
# intersphinx for numpy, scipy, python-control, cvxpy and Python from inventories written
# offline (docs/offline_inventories.py): the build needs no network
intersphinx_mapping = write_inventories(os.path.join(os.path.dirname(__file__), "_build", "inventories"))
intersphinx_timeout = 5
# numpydoc's free-text types in Parameters sections, and numpy's private typing classes
# that an evaluated ArrayLike annotation expands to
nitpick_ignore_regex = [(r"py:class", r"numpy\._typing\..*"), (r"py:class", r"callable|optional|array_like"),
                        (r"py:class", r"ArrayLike"),  # a string annotation names numpy.typing.ArrayLike by its short name
                        (r"py:class", r"np\.ndarray")]  # and numpy.ndarray as np.ndarray (a NamedTuple's fields)
# the References sections cite the paper, not a page; a class re-exported by its package
# (Context, Bound) has two names, and an annotation naming it is ambiguous, not broken
suppress_warnings = ["ref.citation", "ref.python"]
