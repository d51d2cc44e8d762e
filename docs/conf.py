"""Sphinx configuration of drumflow's documentation site (``make docs``: HTML in docs/_build/html).

The pages are the Markdown files of docs/ (MyST), the API reference from the docstrings, an
executed tutorial (docs/tutorial.md, a MyST notebook run by myst-nb at every build) and a gallery
of the figures the project's real runs made (docs/gallery.md).  Warnings are errors (-W).
"""

from __future__ import annotations

import os
import sys
from importlib.metadata import version as _version

sys.path.insert(0, os.path.abspath(".."))

project = "drumflow"
author = "the drumflow developers"
copyright = "2026, the drumflow developers"
release = _version("drumflow")
version = release

extensions = [
    "myst_nb",  # Markdown pages (MyST) and executed notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]
source_suffix = {".md": "myst-nb"}
root_doc = "index"
exclude_patterns = ["_build", "data", "figures/**/*.json", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# the tutorial is run at every build; a failing cell fails the build
nb_execution_mode = "force"
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_merge_streams = True

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}

html_theme = "alabaster"
html_static_path: list[str] = []
html_title = f"drumflow {release}"
html_theme_options = {"description": "Euler-like closure of a rotating-drum granular flow, end to end",
                      "fixed_sidebar": True}


def _docstring_verbatim(app, what, name, obj, options, lines):
    """drumflow's docstrings are plain text (one ``name : meaning (unit)`` per line, as the source
    reads), not reStructuredText: the API pages show them as written, in a literal block."""
    if lines:
        lines[:] = ["::", ""] + ["    " + line for line in lines] + [""]


def setup(app):
    app.connect("autodoc-process-docstring", _docstring_verbatim)
