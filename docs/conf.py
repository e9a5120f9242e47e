"""Sphinx configuration of the adcpkit documentation (build: python docs/build_docs.py)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import adcpkit  # noqa: E402

project = "adcpkit"
author = "adcpkit developers"
release = version = adcpkit.__version__
copyright = "adcpkit developers"

extensions = [
    "myst_nb",  # Markdown (myst-parser) and executed notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "numpydoc",
]

source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "build_docs.py", "api_pages.py", "**.ipynb_checkpoints"]
master_doc = "index"

# notebooks are rendered from an executed run (build_docs.py copies them into notebooks/);
# they are never executed by Sphinx
nb_execution_mode = "off"
nb_merge_streams = True

myst_enable_extensions = ["dollarmath", "colon_fence"]

autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc shows the documented types
numpydoc_show_class_members = False
numpydoc_xref_param_type = False
numpydoc_validation_checks = set()

html_theme = "alabaster"
html_title = f"adcpkit {release}"
html_static_path: list[str] = []


def _module_headings_to_paragraphs(app, what, name, obj, options, lines):
    """Module docstrings use underlined headings ("Entry points" / "-----") as plain-text
    structure; several modules share them, which would be duplicate section labels. Render them
    as bold paragraphs (before numpydoc reads the docstring)."""
    if what != "module":
        return
    i = 0
    while i < len(lines) - 1:
        title, rule = lines[i].strip(), lines[i + 1].strip()
        if title and len(rule) >= 3 and set(rule) <= set("-=~^") and len(rule) >= len(title) // 2:
            lines[i:i + 2] = [f"**{title}**", ""]
        i += 1


def setup(app):
    app.connect("autodoc-process-docstring", _module_headings_to_paragraphs, priority=100)
