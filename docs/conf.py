"""Sphinx configuration of the adcpkit documentation (build: python docs/build_docs.py)."""

from __future__ import annotations

import re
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
exclude_patterns = ["_build", "_templates", "build_docs.py", "api_pages.py", "**.ipynb_checkpoints"]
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

html_theme = "pydata_sphinx_theme"  # the theme of xarray's and MetPy's docs
# the version switcher is a static list (_templates/version-switcher-static.html): the theme's
# own fetches switcher.json, which fails from file://; build_docs.py --versions sets the list
templates_path = ["_templates"]
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2, "navbar_align": "left",
                      "navbar_end": ["version-switcher-static", "theme-switcher", "navbar-icon-links"],
                      "footer_start": ["copyright"], "footer_end": ["sphinx-version"]}
html_context = {"default_mode": "light",  # a set mode: the theme's script has nothing to reset
                "adcpkit_versions": release}  # -A adcpkit_versions=0.1.0,0.2.0 (build_docs.py --versions)
html_title = f"adcpkit {release}"
html_static_path: list[str] = []

# ---- the site reads offline (a ship's network often is): MathJax from the build, no CDN ----
# MathJax 2.7 comes from the PyPI package jupyter-server-mathjax (the docs extra); its tree is
# copied into _static/mathjax at the end of the build. Relative to _static:
mathjax_path = "mathjax/MathJax.js?config=TeX-AMS-MML_HTMLorMML-full"
# HTML-CSS output with the browser's own Unicode fonts: a page opened from disk (file://) may
# not load web fonts (CORS), and the package has no image fonts
mathjax2_config = {"tex2jax": {"inlineMath": [["\\(", "\\)"]], "displayMath": [["\\[", "\\]"]],
                               "processEscapes": True,
                               "processClass": "tex2jax_process|mathjax_process|math|output_area"},
                   "HTML-CSS": {"availableFonts": [], "preferredFont": None, "webFont": None, "imageFont": None},
                   "showMathMenu": False, "messageStyle": "none"}
myst_update_mathjax = False  # the configuration above is MathJax 2's; myst's is for MathJax 3
nb_ipywidgets_js = {}  # no require.js / widget manager from a CDN: the notebooks hold no widget state


def mathjax_static_dir() -> Path:
    """The MathJax 2 tree of the jupyter-server-mathjax package (``MathJax.js``, ``config/``, ...)."""
    try:
        import jupyter_server_mathjax
    except ImportError:
        raise RuntimeError("the docs need the jupyter-server-mathjax package (a local MathJax): "
                           "pip install -e '.[docs]'") from None
    return Path(jupyter_server_mathjax.__file__).parent / "static"


def _copy_mathjax(app, exception):
    if exception is None and app.builder.format == "html":
        import shutil

        shutil.copytree(mathjax_static_dir(), Path(app.outdir) / "_static" / "mathjax", dirs_exist_ok=True)


_DEV_TAGS = re.compile(r"(?<=\S) \(issues? \d+[^)]*\)|\(issues? \d+[^)]*\) ?|(?<=\S) \[(DERIVED|INFERRED)[^\]]*\]"
                       r"|\[(DERIVED|INFERRED)[^\]]*\] ?|;\s*issues? \d+(?: part \d+| §\d+)?(?=\))")


def _without_development_tags(app, what, name, obj, options, lines):
    """Docstrings carry the project's issue numbers ("(issue 13 part 4)") and the method notes'
    "[DERIVED]" marks for developers; the API pages are for users: drop them."""
    lines[:] = [_DEV_TAGS.sub("", line) for line in lines]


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


def _numpydoc_with_one_template() -> None:
    """numpydoc (1.11) compiles its docstring template anew for every docstring (a new jinja2
    environment in each ``get_doc_object`` call, twice per documented object: ~1900 compiles,
    ~5 CPU s of the build). Give it the template compiled once per loader (the builder's, or the
    plain one of its signature pass): the same template, the same pages. Left alone if numpydoc's
    internals differ."""
    import os

    import numpydoc.docscrape_sphinx as ds
    import numpydoc.numpydoc as nd

    needed = ("get_doc_object_orig", "BuiltinTemplateLoader", "FileSystemLoader", "SandboxedEnvironment",
              "SphinxClassDoc", "SphinxFunctionDoc", "SphinxObjDoc")
    if nd.get_doc_object is not ds.get_doc_object or not all(hasattr(ds, n) for n in needed):
        return
    templates = {}

    def get_doc_object(obj, what=None, doc=None, config=None, builder=None):
        config = {} if config is None else config
        key = id(builder)
        if key not in templates:
            dirs = [os.path.join(os.path.dirname(ds.__file__), "templates")]
            if builder is not None:
                loader = ds.BuiltinTemplateLoader()
                loader.init(builder, dirs=dirs)
            else:
                loader = ds.FileSystemLoader(dirs)
            templates[key] = (builder, ds.SandboxedEnvironment(loader=loader).get_template("numpydoc_docstring.rst"))
        config["template"] = templates[key][1]
        return ds.get_doc_object_orig(obj, what=what, doc=doc, config=config, class_doc=ds.SphinxClassDoc,
                                      func_doc=ds.SphinxFunctionDoc, obj_doc=ds.SphinxObjDoc)

    nd.get_doc_object = get_doc_object


def setup(app):
    _numpydoc_with_one_template()
    app.connect("autodoc-process-docstring", _module_headings_to_paragraphs, priority=100)
    app.connect("autodoc-process-docstring", _without_development_tags, priority=90)
    app.connect("build-finished", _copy_mathjax)
