"""Shared fixtures: simulated cruises are expensive, so each is made once per session (the
sample presets' cruises and the notebook chain once for all the pytest-xdist workers)."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest

import adcpkit
from adcpkit.chain.runner import quick_notebook_imports

# jsonschema (nbformat's, imported by the notebook tests at collection) without building the
# RFC 3987 grammars, as the command line does: ~1.5 CPU s per worker; pytest's nbval plugin,
# which would import nbformat before this file, is off here (pyproject addopts) and on in the
# nbval run of tests/test_notebooks.py
quick_notebook_imports()


@pytest.fixture(scope="session")
def p10_sim(tmp_path_factory):
    """The p10 preset, seed 0 (the same cruise as the p10 sample): (cruise, truth). Simulated
    once for all the workers (:func:`_simulated_once`: ~4.6 CPU s)."""
    return _simulated_once(tmp_path_factory, "p10")


@pytest.fixture(scope="session")
def modern_sim(tmp_path_factory):
    """The modern preset, seed 0 (the same cruise as the modern sample): (cruise, truth).
    Simulated once for all the workers (:func:`_simulated_once`)."""
    return _simulated_once(tmp_path_factory, "modern")


@pytest.fixture(scope="session")
def p10_one_minute_sim(tmp_path_factory):
    """The p10 preset, seed 0, with 1-min ensembles (30 days, ~43,000 ensembles): (cruise,
    truth). Simulated once for the workers' heading, bottom- and water-track tests of that size
    (:func:`_simulated_once`: ~5 CPU s, where each of the three simulated its own)."""
    return _simulated_once(tmp_path_factory, "p10", ensemble_seconds=60.0)


def _simulated_once(tmp_path_factory, preset: str, **options):
    """``adcpkit.simulate.cruise(preset, seed=0, **options)`` simulated once for the whole run
    and pickled into the workers' shared folder (:func:`_built_once`); each caller, the builder
    included, unpickles its own copy (a pickled Dataset is identical to the simulated one:
    values, dtypes, coordinates and attributes)."""
    import pickle

    name = "_".join([f"{preset}_seed0"] + [f"{k}{v}" for k, v in sorted(options.items())])

    def build(folder: Path) -> dict:
        path = folder / f"{name}.pickle"
        path.write_bytes(pickle.dumps(adcpkit.simulate.cruise(preset, seed=0, **options),
                                      protocol=pickle.HIGHEST_PROTOCOL))
        return {"path": str(path)}

    got = _built_once(tmp_path_factory, f"{name}_sim", build)
    return pickle.loads(Path(got["path"]).read_bytes())


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


def _shared_dir(tmp_path_factory) -> Path:
    """A folder shared by the pytest-xdist workers of this run (the run's own base folder
    without xdist)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@contextlib.contextmanager
def _file_lock(path: Path):
    """An exclusive lock on `path` across the xdist workers (fcntl; without it, no lock: each
    worker then builds its own copy)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield False
        return
    with open(path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _built_once(tmp_path_factory, name: str, build) -> dict:
    """What `build(folder)` returns (a JSON-able dict), built once for the whole run: under
    pytest-xdist the first worker that needs it builds it into a shared folder under a file
    lock and the others read the recorded result (tests only read what it wrote); without a
    lock each caller builds into a folder of its own."""
    import json

    shared = _shared_dir(tmp_path_factory)
    with _file_lock(shared / f"{name}.lock") as locked:
        done = shared / name / "done.json"
        if locked and done.exists():
            return json.loads(done.read_text())
        folder = shared / name if locked else tmp_path_factory.mktemp(name)
        folder.mkdir(parents=True, exist_ok=True)
        got = build(folder)
        if locked:
            done.write_text(json.dumps(got))
    return got


@pytest.fixture(scope="session")
def modern_run(tmp_path_factory):
    """The notebook chain run once on the modern sample (one kernel, PNG and PDF figures, the
    figures inline in the executed notebooks for the docs): (summary, run folder, input sha256
    before the run). Under pytest-xdist the first worker that needs it runs it, under a file
    lock, and the others read the same run folder (tests only read it)."""
    import hashlib

    from adcpkit.chain.runner import run_chain
    from adcpkit.io.sample import sample_path

    def build(folder: Path) -> dict:
        before = hashlib.sha256(sample_path("modern").read_bytes()).hexdigest()
        saved = os.environ.pop("MPLBACKEND", None)  # the kernel's inline backend keeps the figures
        try:
            summary = run_chain({"cruise": "sample:modern", "runs_dir": str(folder / "runs"),
                                 "cell_timeout_s": 600, "figure_formats": ["png", "pdf"]})
        finally:
            if saved is not None:
                os.environ["MPLBACKEND"] = saved
        return {"summary": summary, "run_dir": summary["run_dir"], "before": before}

    got = _built_once(tmp_path_factory, "modern_run", build)
    return got["summary"], Path(got["run_dir"]), got["before"]


@pytest.fixture(scope="session")
def docs_site(modern_run, tmp_path_factory):
    """The HTML docs built once for the whole run, from the session's modern run, by the
    command line a user types (``docs/build_docs.py --versions 0.0.9 <this version>``; Sphinx
    with ``-W``): (site folder, the command's stdout, its stderr). Built once for all the
    workers (:func:`_built_once`): one build instead of one per test module (~100 CPU s each)."""
    import subprocess
    import sys

    import adcpkit

    root = Path(__file__).resolve().parents[1]
    _, run_dir, _ = modern_run

    def build(folder: Path) -> dict:
        out = folder / "html"
        proc = subprocess.run([sys.executable, str(root / "docs" / "build_docs.py"), "--out", str(out),
                               "--run-dir", str(run_dir), "--versions", "0.0.9", adcpkit.__version__],
                              capture_output=True, text=True, cwd=str(root))
        if proc.returncode:
            raise AssertionError(f"docs/build_docs.py failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
        return {"out": str(out), "stdout": proc.stdout, "stderr": proc.stderr}

    got = _built_once(tmp_path_factory, "docs_site", build)
    return Path(got["out"]), got["stdout"], got["stderr"]
