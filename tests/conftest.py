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
