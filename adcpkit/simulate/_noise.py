"""Random processes and block averages shared by the simulator modules."""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

__all__ = ["ou_process", "random_walk", "block_mean", "circular_mean_deg"]


def ou_process(n: int, dt: float, sigma: float, tau: float, rng: np.random.Generator,
               *, complex_valued: bool = False) -> np.ndarray:
    """Stationary Ornstein-Uhlenbeck (AR(1)) series on a regular grid.

    Parameters
    ----------
    n : int
        Number of samples.
    dt : float
        Grid step, s.
    sigma : float
        Standard deviation of each (real) component, in the units of the result.
    tau : float
        e-folding time, s.
    rng : numpy.random.Generator
        Source of randomness.
    complex_valued : bool, keyword-only
        Return independent real and imaginary components, each with std `sigma`.
    """
    if sigma == 0 or n == 0:
        return np.zeros(n, dtype=complex if complex_valued else float)
    rho = np.exp(-dt / tau)
    m = 2 if complex_valued else 1
    e = rng.standard_normal((m, n)) * sigma * np.sqrt(1 - rho**2)
    x0 = rng.standard_normal(m) * sigma
    out = np.empty((m, n))
    for j in range(m):
        out[j] = lfilter([1.0], [1.0, -rho], e[j], zi=[rho * x0[j]])[0]
    return out[0] + 1j * out[1] if complex_valued else out[0]


def random_walk(n: int, dt: float, sigma_per_sqrt_hour: float, rng: np.random.Generator) -> np.ndarray:
    """Random walk from 0 on a regular grid: variance ``σ²·t/1 h`` at time t.

    Parameters
    ----------
    n : int
        Number of samples.
    dt : float
        Grid step, s.
    sigma_per_sqrt_hour : float
        Standard deviation after one hour, units of the result per √h.
    rng : numpy.random.Generator
        Source of randomness.
    """
    if sigma_per_sqrt_hour == 0 or n == 0:
        return np.zeros(n)
    steps = rng.standard_normal(n) * sigma_per_sqrt_hour * np.sqrt(dt / 3600.0)
    steps[0] = 0.0
    return np.cumsum(steps)


def block_mean(values: np.ndarray, starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Means of contiguous blocks ``values[starts[k] : starts[k] + counts[k]]``.

    The blocks must tile ``values[starts[0] : starts[-1] + counts[-1]]`` without gaps.
    """
    stop = starts[-1] + counts[-1]
    sums = np.add.reduceat(values[: stop], starts, axis=0)
    return sums / counts.reshape((-1,) + (1,) * (np.ndim(values) - 1))


def circular_mean_deg(h_deg: np.ndarray, starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Block circular means of headings in degrees, returned in [0, 360)."""
    z = np.exp(1j * np.deg2rad(h_deg))
    m = block_mean(z, starts, counts)
    return np.rad2deg(np.angle(m)) % 360.0
