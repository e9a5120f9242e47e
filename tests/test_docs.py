"""The HTML documentation builds with Sphinx -W (a broken docstring or cross-reference fails):
numpydoc API reference, docs/*.md through myst-parser, the notebooks rendered from an executed
run (the modern sample's chain, shared with test_notebooks.py) so their figures show."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _build_docs():
    spec = importlib.util.spec_from_file_location("build_docs", ROOT / "docs" / "build_docs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_docs_build_with_warnings_as_errors(modern_run, tmp_path):
    _, run_dir, _ = modern_run
    out = _build_docs().build(tmp_path / "html", run_dir=run_dir, quiet=True)
    index = (out / "index.html").read_text()
    for page in ("calibration", "configuration", "data-model", "api/index",
                 *(f"notebooks/{name}" for name in _build_docs().NOTEBOOKS)):
        assert f'href="{page}.html"' in index, page  # every notebook of the default chain
    api = (out / "api" / "adcpkit.stages.watertrack.html").read_text()
    assert "watertrack_calibration" in api and "Parameters" in api
    nb = (out / "notebooks" / "02_bottom_track.html").read_text()
    assert "<img" in nb  # the figures of the executed run
    nb = (out / "notebooks" / "05_offset_and_depth.html").read_text()
    assert "<img" in nb and "offset" in nb.lower()
