"""The sample cruises shipped with adcpkit (``data/sample``; see its README.md)."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # xarray is imported when a sample is opened, not for its path
    import xarray as xr

__all__ = ["open_sample", "sample_path", "SAMPLES"]

SAMPLES = ("p10", "modern")


def sample_dir() -> Path:
    env = os.environ.get("ADCPKIT_SAMPLE_DIR")
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parents[2] / "data" / "sample"
    if checkout.is_dir():
        return checkout
    return installed_data_dir("adcpkit._sample")


def installed_data_dir(package: str) -> Path:
    """Folder of a data-only package installed with adcpkit (``adcpkit._sample``,
    ``adcpkit._notebooks``; namespace packages without ``__init__.py``)."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(f"{package} is not installed; run from a checkout or reinstall adcpkit")
    return Path(list(spec.submodule_search_locations)[0])


def sample_path(name: str, *, truth: bool = False) -> Path:
    """Path of a sample cruise file (or of its truth file).

    Parameters
    ----------
    name : {"p10", "modern"}
        Sample name.
    truth : bool, keyword-only
        Return the truth file instead.
    """
    if name not in SAMPLES:
        raise ValueError(f"unknown sample {name!r}; choose one of {SAMPLES}")
    path = sample_dir() / (f"{name}_truth.nc" if truth else f"{name}.nc")
    if not path.exists():
        raise FileNotFoundError(
            f"sample file {path} is missing; regenerate it with the command in "
            "data/sample/README.md")
    return path


def open_sample(name: str, *, truth: bool = False) -> xr.Dataset:
    """Open a sample cruise, or its truth Dataset.

    Parameters
    ----------
    name : {"p10", "modern"}
        ``p10``: 30-day P10-like NB150 cruise; ``modern``: 2.5-day OS75 cruise.
    truth : bool, keyword-only
        Return the truth Dataset (true A, φ, β, gyro error, dh, ...) instead of the cruise.
    """
    from adcpkit.io import open_cruise

    path = sample_path(name, truth=truth)
    return open_cruise(path, check=not truth)
