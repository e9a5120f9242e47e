"""Shared fixtures: simulated cruises are expensive, so each is made once per session."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest

import adcpkit


@pytest.fixture(scope="session")
def p10_sim():
    """The p10 preset, seed 0 (the same cruise as the p10 sample): (cruise, truth)."""
    return adcpkit.simulate.cruise("p10", seed=0)


@pytest.fixture(scope="session")
def modern_sim():
    """The modern preset, seed 0 (the same cruise as the modern sample): (cruise, truth)."""
    return adcpkit.simulate.cruise("modern", seed=0)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


@pytest.fixture(scope="session")
def modern_run(tmp_path_factory):
    """The notebook chain run once on the modern sample (one kernel, PNG and PDF figures, the
    figures inline in the executed notebooks for the docs): (summary, run folder, input sha256
    before the run)."""
    import hashlib
    from pathlib import Path

    from adcpkit.chain.runner import run_chain
    from adcpkit.io.sample import sample_path

    before = hashlib.sha256(sample_path("modern").read_bytes()).hexdigest()
    saved = os.environ.pop("MPLBACKEND", None)  # the kernel's inline backend keeps the figures
    try:
        summary = run_chain({"cruise": "sample:modern", "runs_dir": str(tmp_path_factory.mktemp("runs")),
                             "cell_timeout_s": 600, "figure_formats": ["png", "pdf"]})
    finally:
        if saved is not None:
            os.environ["MPLBACKEND"] = saved
    return summary, Path(summary["run_dir"]), before
