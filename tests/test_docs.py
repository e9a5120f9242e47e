"""The HTML documentation builds with Sphinx -W (a broken docstring or cross-reference fails):
numpydoc API reference, docs/*.md through myst-parser, the notebooks rendered from an executed
run (the modern sample's chain, shared with test_notebooks.py) so their figures show."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import adcpkit

ROOT = Path(__file__).resolve().parents[1]


def _build_docs():
    spec = importlib.util.spec_from_file_location("build_docs", ROOT / "docs" / "build_docs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _api_pages():
    spec = importlib.util.spec_from_file_location("api_pages", ROOT / "docs" / "api_pages.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_api_pages_cover_every_subpackage(tmp_path):
    """Every public package of adcpkit has an API page, listed in the index, and every public
    module is on its package's page (the pages are generated from the package tree)."""
    api = _api_pages()
    pages = api.write_pages(tmp_path)
    index = pages[0].read_text()
    packages = api.subpackages()
    assert {"adcpkit.core", "adcpkit.io", "adcpkit.stages", "adcpkit.chain", "adcpkit.report", "adcpkit.ui",
            "adcpkit.simulate", "adcpkit.stages.heading", "adcpkit.stages.pings"} <= set(packages)
    for package in packages:
        assert f"\n{package}\n" in index, package
        text = (tmp_path / f"{package}.md").read_text()
        for module in api.modules_of(package):
            assert f".. automodule:: {module}" in text, module
    assert "adcpkit.core.geodesy" in (tmp_path / "adcpkit.core.md").read_text()
    assert "adcpkit.stages.offset" in (tmp_path / "adcpkit.stages.md").read_text()
    assert ".. automodule:: adcpkit.exceptions" in (tmp_path / "adcpkit.md").read_text()


def test_docs_build_with_warnings_as_errors(docs_site):
    """The site (built once per run with Sphinx ``-W``: any warning fails the build) links
    every page and notebook of the default chain, and the API pages every public module."""
    out, _, _ = docs_site
    index = (out / "index.html").read_text()
    for page in ("calibration", "configuration", "data-model", "api/index",
                 *(f"notebooks/{name}" for name in _build_docs().NOTEBOOKS)):
        assert f'href="{page}.html"' in index, page  # every notebook of the default chain
    api_pages = _api_pages()
    for package in api_pages.subpackages():  # one page per subpackage, every public module on it
        page = (out / "api" / f"{package}.html").read_text()
        for module in api_pages.modules_of(package):
            assert module in page, (package, module)
    api = (out / "api" / "adcpkit.stages.watertrack.html").read_text()
    assert "watertrack_calibration" in api and "Parameters" in api
    nb = (out / "notebooks" / "02_bottom_track.html").read_text()
    assert "<img" in nb  # the figures of the executed run
    nb = (out / "notebooks" / "05_offset_and_depth.html").read_text()
    assert "<img" in nb and "offset" in nb.lower()


def test_docs_site_reads_offline(docs_site):
    """The site needs no network: MathJax is copied into _static from the docs extra's
    jupyter-server-mathjax and every script of every page is local (no CDN, no require.js or
    widget manager); the notebook pages do not show papermill's injected parameters cell (the
    build's temporary run folder); the API pages carry no development tags ("issue 13 part 4",
    "[DERIVED]"); the version switcher lists the versions given, by relative links; Sphinx
    prints nothing but the warnings (none here) in quiet mode."""
    import re

    out, stdout, stderr = docs_site
    assert stdout.strip() == f"docs built: {out / 'index.html'}" and stderr.strip() == ""
    # the version switcher: a static list (no switcher.json to fetch), the other version in its
    # sibling folder by a relative link from every depth, this version to its own index
    index = (out / "index.html").read_text(encoding="utf-8")
    assert re.search(r'href="(\./)?\.\./0\.0\.9/index\.html"', index), "version link on the index"
    assert f"{adcpkit.__version__} (this version)" in index
    api = next((out / "api").glob("*.html")).read_text(encoding="utf-8")
    assert re.search(r'href="\.\./\.\./0\.0\.9/index\.html"', api) and "switcher.json" not in index + api
    assert (out / "_static" / "mathjax" / "MathJax.js").is_file()
    pages = sorted(out.rglob("*.html"))
    assert len(pages) > 20 and (out / "notebooks" / "03_water_track.html") in pages
    gallery = (out / "gallery.html").read_text(encoding="utf-8")  # the run's figures, with captions
    assert gallery.count("<img") >= 5 and "No error bars" in gallery
    for page in pages:
        html = page.read_text(encoding="utf-8")
        remote = re.findall(r"<(?:script|link)[^>]+(?:src|href)=\"((?:https?:)?//[^\"]+)\"", html)
        assert not remote, (page.name, remote)
        if page.parent.name == "notebooks":
            assert "injected-parameters" not in html and "adcpkit-docs-" not in html, page.name
            if page.stem == "03_water_track":  # a page with math: MathJax from the build
                assert "_static/mathjax/MathJax.js" in html
        if page.parent.name == "api":
            text = re.sub(r"<[^>]+>", "", html)
            assert not re.search(r"issue \d+ part \d+|\[DERIVED\]", text), page.name
