"""Sphinx configuration of the lmicoop documentation site (``make docs``).

Built offline: no intersphinx, no remote images, no theme downloads (the built-in
``alabaster`` theme).  The gallery (``examples/gallery/plot_*.py``) is executed at build
time by sphinx-gallery; the API reference is generated from every namespace's ``__all__``
(``docs/_ext/lmicoop_api.py``), so a name added to ``__all__`` gets its page without
editing the docs.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import lmicoop_api  # noqa: E402

import lmicoop  # noqa: E402

project = "lmicoop"
author = "lmicoop developers"
copyright = "2026, lmicoop developers"  # noqa: A001
release = version = lmicoop.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "Thumbs.db", ".DS_Store", "gallery/*.ipynb",
                    "gallery/*.py", "gallery/*.zip", "gallery/*.json", "gallery/*.md5"]
templates_path = ["_templates"]

# --- offline: nothing is fetched at build time ----------------------------------------
# (no sphinx.ext.intersphinx; mathjax is the one script the browser loads when a page shows
# a formula -- the site builds and reads without it)
html_theme = "alabaster"
html_theme_options = {"description": "Certified LMI/SDP designs for cooperative output "
                                     "regulation", "page_width": "1100px",
                      "sidebar_width": "230px"}
html_static_path = []
html_title = f"lmicoop {release}"
html_show_sourcelink = False

# --- API reference ----------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"           # numpydoc sections carry the types
numpydoc_show_class_members = False  # one page per public name; members stay on that page
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
myst_heading_anchors = 3

lmicoop_api.write_api_pages(HERE / "api")

# --- gallery ----------------------------------------------------------------------------
# LMICOOP_DOCS_GALLERY: a regular expression of the examples to execute (default: all); the
# others are rendered without output.  `.ci/run` uses it only when the full gallery does not
# fit the CI budget (see README, "Documentation").
sphinx_gallery_conf = {
    "examples_dirs": [str(ROOT / "examples" / "gallery")],
    "gallery_dirs": ["gallery"],
    "filename_pattern": os.environ.get("LMICOOP_DOCS_GALLERY", r"/plot_"),
    "image_scrapers": ("matplotlib", "lmicoop_scraper.png_scraper"),
    "reset_modules": ("matplotlib", "lmicoop_scraper.reset"),
    "capture_repr": ("_repr_html_", "__repr__"),
    "download_all_examples": True,
    "remove_config_comments": True,
    "abort_on_example_error": False,
    "only_warn_on_example_error": False,
    "show_memory": False,
    "within_subsection_order": "FileNameSortKey",
    "min_reported_time": 1,
    "matplotlib_animations": False,
    "thumbnail_size": (320, 200),
}
