"""Sphinx configuration of the flume-segregation documentation.

Build (offline, warnings as errors), from the repository root::

    python -m sphinx -W -b html docs docs/_build/html

The gallery (``docs/gallery/plot_*.py``) runs during the build on small synthetic recordings; its
pages go to ``docs/auto_examples/`` (not versioned). No extension fetches anything from the
network: intersphinx is not used, and math is shown as text (``docs/_ext/offline.py``) instead of
by a JavaScript library loaded from a CDN.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
# The packages are used from the checkout (the project need not be installed to build the docs).
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")

import flume

project = "flume-segregation"
author = "the flume-segregation developers"
copyright = "the flume-segregation developers, BSD-3-Clause"
release = version = flume.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "offline",  # docs/_ext/offline.py: math as text, no CDN
    "apipages",  # docs/_ext/apipages.py: the API pages from the packages' __all__
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "gallery", "auto_examples/*.ipynb", "auto_examples/*.py", "**.zip"]
myst_heading_anchors = 3  # the existing Markdown pages link to their own sections
suppress_warnings = ["myst.header"]  # validation.md etc. start at level-2 headings in places

# --- autodoc / numpydoc: the API reference from the docstrings ---
autodoc_default_options = {"members": False}
autodoc_typehints = "none"  # the numpydoc sections carry the types and units
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()
html_math_renderer = "text"  # docs/_ext/offline.py

# --- sphinx-gallery: each example runs in the build and writes its figures ---
sphinx_gallery_conf = {
    "examples_dirs": str(DOCS / "gallery"),
    "gallery_dirs": str(DOCS / "auto_examples"),
    "filename_pattern": r"/plot_",
    "abort_on_example_error": True,
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "show_memory": False,
    "min_reported_time": 0,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "capture_repr": (),
    # The timing pages load jQuery and DataTables from a CDN: not written (each example's page
    # states its own running time, which docs/check_site.py reads).
    "write_computation_times": False,
}

# --- HTML ---
html_theme = "pydata_sphinx_theme"
html_title = "flume-segregation"
html_theme_options = {
    "navbar_align": "left",
    "show_toc_level": 2,
    "navigation_with_keys": False,
    "use_edit_page_button": False,
    "icon_links": [],
}
# Without a default the theme's script logs a console error on a first visit (empty mode).
html_context = {"default_mode": "light"}
html_show_sourcelink = True
html_copy_source = True
html_last_updated_fmt = None
