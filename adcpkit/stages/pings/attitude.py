"""Heading of single pings: the gyro heading of each ping and its ``dh = gyro − accurate`` from
the attitude samples (QC'd, despiked as the heading stage does, interpolated to the ping)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from adcpkit.core.interp import interp_circular_deg, stream_window
from adcpkit.stages.heading import wrap_deg
from adcpkit.stages.pings._helpers import NS

__all__ = ["HeadingOptions", "GYRO_MAX_GAP_S", "wrap_reference", "despike_dh", "dh_at_pings", "gyro_at_pings"]

#: Longest gap of the HDT gyro stream across which it is interpolated to a ping or an attitude
#: sample, s.
GYRO_MAX_GAP_S = 5.0


@dataclass(frozen=True)
class HeadingOptions:
    """How the pings get their heading (the heading keywords of :func:`average_pings`).

    Parameters
    ----------
    mode : {"attitude", "gyro"}
        "attitude": each ping rotated by its own accurate heading where it has one; "gyro": the
        pings averaged with the gyro heading, the correction left to the ensemble level.
    gyro : {"auto", "hdt", "leader"}
        Gyro heading of the pings: the N2R ``HDT`` interpolated to the ping ("auto" when the
        logs have HDT) or the variable leader's heading.
    attitude_max_gap_s : float
        Longest interval between valid attitude samples across which dh is interpolated to a
        ping, s (5).
    despike_window : int
        Running-median window of the attitude despike, samples (301, as the heading stage).
    despike_tol_deg : float
        Despike tolerance, degrees (1.0, as the heading stage).
    attitude_min_fraction : float
        Fraction of an ensemble's pings with an accurate heading for its ``heading_attitude``,
        1 (0.5).
    heading_params : dict or None
        Parameters of :func:`adcpkit.stages.heading.heading_correction` for the per-ensemble
        ``dh_k`` (None: its defaults).
    """

    mode: Literal["attitude", "gyro"] = "attitude"
    gyro: Literal["auto", "hdt", "leader"] = "auto"
    attitude_max_gap_s: float = 5.0
    despike_window: int = 301
    despike_tol_deg: float = 1.0
    attitude_min_fraction: float = 0.5
    heading_params: dict | None = None

    def __post_init__(self):
        object.__setattr__(self, "attitude_max_gap_s", float(self.attitude_max_gap_s))
        object.__setattr__(self, "despike_window", int(self.despike_window))
        object.__setattr__(self, "despike_tol_deg", float(self.despike_tol_deg))


def wrap_reference(dh: np.ndarray) -> float:
    """A wrap reference for `dh` (degrees): its circular mean rounded to a multiple of 90° (0 for
    any ordinary gyro error), so that every window of the stream uses the same one."""
    deg = float(np.rad2deg(np.angle(np.exp(1j * np.deg2rad(dh)).mean())))
    return float((np.round(deg / 90.0) * 90.0 + 180.0) % 360.0 - 180.0)


def despike_dh(t: np.ndarray, dh: np.ndarray, window: int = 301, tol_deg: float = 1.0, *,
               ref: float | None = None) -> tuple[np.ndarray, float]:
    """The heading stage's running-median despike of per-sample ``dh`` (whole stream).

    Parameters
    ----------
    t : numpy.ndarray
        Sample times, sorted (any unit; only the order is used).
    dh : numpy.ndarray
        Heading differences gyro − accurate of the QC-passing samples, degrees.
    window : int
        Running-median window, samples (301, as :func:`adcpkit.stages.heading.heading_correction`).
    tol_deg : float
        Samples with ``|dh − running median| >= tol_deg`` are spikes, degrees (1).
    ref : float, optional, keyword-only
        Wrap reference, degrees (default: the circular mean rounded to a multiple of 90°).

    Returns
    -------
    (numpy.ndarray, float)
        The spike mask and the reference the differences were wrapped about, degrees.
    """
    if ref is None:
        ref = wrap_reference(dh) if dh.size else 0.0
    d = wrap_deg(dh - ref)
    from scipy.ndimage import median_filter
    med = median_filter(d, size=int(window), mode="nearest")
    return np.abs(d - med) >= tol_deg, ref


def dh_at_pings(tq: np.ndarray, ts: np.ndarray, dh_rel: np.ndarray, ref: float, max_gap_s: float) -> np.ndarray:
    """dh interpolated linearly in time to the pings.

    Parameters
    ----------
    tq : numpy.ndarray of int64
        Ping times, ns, sorted.
    ts : numpy.ndarray of int64
        Times of the despiked attitude samples, ns, sorted.
    dh_rel : numpy.ndarray
        Their dh relative to `ref`, degrees.
    ref : float
        The wrap reference, degrees.
    max_gap_s : float
        Longest interval between the bracketing samples, s.

    Returns
    -------
    numpy.ndarray
        dh at each ping, degrees in (−180, 180]; NaN where the bracketing samples are more than
        `max_gap_s` apart or the ping is outside the samples.
    """
    w = stream_window(ts, tq, max_gap_s)
    ts, dh_rel = ts[w], dh_rel[w]
    out = np.full(tq.size, np.nan)
    if ts.size < 2:
        return out
    i = np.clip(np.searchsorted(ts, tq), 1, ts.size - 1)
    gap = ts[i] - ts[i - 1]
    ok = (gap <= max_gap_s * NS) & (tq >= ts[0]) & (tq <= ts[-1])
    out[ok] = wrap_deg(np.interp(tq[ok] / 1e9, ts / 1e9, dh_rel) + ref)
    return out


def gyro_at_pings(t: np.ndarray, leader: np.ndarray, hdt: tuple | None) -> tuple[np.ndarray, int]:
    """The gyro heading of each ping.

    Parameters
    ----------
    t : numpy.ndarray of int64
        Ping times, ns, sorted.
    leader : numpy.ndarray
        Heading of the pings' variable leaders, degrees clockwise from true north.
    hdt : (numpy.ndarray, numpy.ndarray) or None
        The HDT stream (times ns, headings degrees), interpolated circularly to the pings across
        gaps of at most :data:`GYRO_MAX_GAP_S`; None: the leader's heading.

    Returns
    -------
    (numpy.ndarray, int)
        Headings in [0, 360) degrees, and the number of pings that took the leader's heading.
    """
    if hdt is None:
        return leader % 360.0, int(t.size)
    g = interp_circular_deg(t, hdt[0], hdt[1], max_gap_s=GYRO_MAX_GAP_S)
    miss = ~np.isfinite(g)
    return np.where(miss, leader, g) % 360.0, int(miss.sum())
