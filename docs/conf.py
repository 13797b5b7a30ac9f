"""Sphinx configuration: autodoc + numpydoc over the installed vfcert package."""

import vfcert

project = "vfcert"
author = "the vfcert developers"
copyright = "the vfcert developers, BSD-3-Clause"
release = version = vfcert.__version__

extensions = ["sphinx.ext.autodoc", "sphinx.ext.mathjax", "numpydoc"]
autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
exclude_patterns = ["_build", "examples/.ipynb_checkpoints"]
html_theme = "alabaster"
nitpicky = False
suppress_warnings = ["ref.citation"]  # the References sections cite the paper, not a page
