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
nitpicky = True
# no intersphinx: the documentation builds without a network (CI reaches package registries
# only), so the types of numpy and the standard library that annotations name are not linked
nitpick_ignore_regex = [(r"py:class", r"(numpy|os|np)\..*"), (r"py:class", r"ArrayLike|callable|optional|array_like")]
# the References sections cite the paper, not a page; a class re-exported by its package
# (Context, Bound) has two names, and an annotation naming it is ambiguous, not broken
suppress_warnings = ["ref.citation", "ref.python"]
