"""Sphinx configuration of kpbench's documentation site (Furo theme, MyST Markdown), as Gymnasium's
and Minari's are built. ``sphinx-build -W -b html docs docs/_build`` builds it offline; tests/test_docs.py
does so with warnings as errors, so a broken internal link fails the suite. Pages that would drift
from the code (the task table, the CLI reference, the detector table) are generated from it at build
time by the ``kpbench_docs`` extension in ``_ext/``."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))  # the kpbench beside this folder, also without an install

import kpbench  # noqa: E402

project = "kpbench"
author = "kpbench maintainers"
copyright = "2026, the kpbench maintainers (Apache-2.0)"
release = version = kpbench.__version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.viewcode", "kpbench_docs"]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3  # links to a section (page.md#a-heading) resolve, and are checked
suppress_warnings: list[str] = []
nitpicky = False  # autodoc's references to numpy/gymnasium types cannot resolve offline

autodoc_member_order = "bysource"
autodoc_inherit_docstrings = False  # Gymnasium's own docstrings are not reStructuredText
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": False}

html_theme = "furo"
html_title = f"kpbench {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
