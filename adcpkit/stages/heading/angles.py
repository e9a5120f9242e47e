"""Angles in degrees: the (−180, 180] wrap and the circular mean (method notes §3, pitfall 7)."""

from __future__ import annotations

import numpy as np

__all__ = ["wrap_deg", "circular_mean_deg"]


def wrap_deg(angle):
    """Wrap angles to (−180, 180] degrees.

    Parameters
    ----------
    angle : array-like
        Angles, degrees (any sign convention; the wrap does not change it).

    Returns
    -------
    numpy.ndarray
        Angles in (−180, 180], degrees; NaN stays NaN.

    Examples
    --------
    >>> round(float(wrap_deg(359.9 - 0.1)), 6)
    -0.2
    >>> float(wrap_deg(-180.0))
    180.0
    """
    a = np.asarray(angle, dtype=float)
    return 180.0 - np.mod(180.0 - a, 360.0)


def circular_mean_deg(a: np.ndarray) -> float:
    """Circular mean of angles, degrees in (−180, 180] (the direction of the mean unit vector).

    Parameters
    ----------
    a : numpy.ndarray
        Angles, degrees (any sign convention; the mean keeps it).

    Returns
    -------
    float
        Circular mean, degrees.
    """
    z = np.exp(1j * np.deg2rad(a))
    return float(np.rad2deg(np.angle(z.mean())))
