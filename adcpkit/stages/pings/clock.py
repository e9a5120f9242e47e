"""UTC of the pings: the PC clock VmDas writes minus the PC−UTC offset, from the navigation
block, else the ``$PADCP`` tags of the logs, else the given offset, else interpolated between
known offsets, else none (the PC clock taken as UTC)."""

from __future__ import annotations

import numpy as np

from adcpkit.stages.pings._helpers import NAT, WIDE
from adcpkit.stages.pings.logs import LogWindow

__all__ = ["utc_from_pc_clock"]


def utc_from_pc_clock(pc: np.ndarray, en: np.ndarray, nav_offset: np.ndarray, window: LogWindow,
                      pc_clock_offset: float | None, *,
                      offset_source: str = "navigation block") -> tuple[np.ndarray, np.ndarray, set[str]]:
    """UTC of the pings of one file.

    Parameters
    ----------
    pc : numpy.ndarray of int64
        PC clock of each ping, ns (NaT: none).
    en : numpy.ndarray of int64
        Ensemble number of each ping.
    nav_offset : numpy.ndarray
        PC clock minus UTC from the navigation block, s (NaN where none).
    window : LogWindow
        The logs; those with the ``$PADCP`` tags of these ensembles are loaded if needed.
    pc_clock_offset : float or None
        PC clock minus UTC, s, for the pings that have neither.
    offset_source : str, keyword-only
        Where `nav_offset` comes from, as noted ("navigation block"; UHDAS: its clock fit).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, set of str)
        UTC of each ping (int64 ns, NaT without a PC clock), the offset used (s), and where the
        offsets came from.
    """
    notes = set()
    offset = nav_offset
    n = pc.size
    if np.isfinite(offset).any():
        notes.add(offset_source)
    if np.isnan(offset).any() and n:
        good_pc = pc[pc != NAT]
        window.ensure_ens(int(en.min()), int(en.max()), int(good_pc.min()) if good_pc.size else -WIDE,
                          int(good_pc.max()) if good_pc.size else WIDE)
        padcp = window.streams().get("padcp")
        if padcp is not None and padcp[0].size:
            i = np.clip(np.searchsorted(padcp[0], en), 0, padcp[0].size - 1)
            hit = padcp[0][i] == en
            fill = np.where(hit, padcp[1][i], np.nan)
            took = np.isnan(offset) & np.isfinite(fill)
            if took.any():
                offset = np.where(took, fill, offset)
                notes.add("$PADCP tags")
    if np.isnan(offset).any() and pc_clock_offset is not None:
        offset = np.where(np.isnan(offset), float(pc_clock_offset), offset)
        notes.add("pc_clock_offset argument")
    if np.isnan(offset).any():
        known = np.isfinite(offset)
        if known.any():
            offset = np.interp(np.arange(n), np.flatnonzero(known), offset[known])
            notes.add("interpolated between known offsets")
        else:
            offset = np.zeros(n)
            notes.add("none known: PC clock taken as UTC")
    utc = np.where(pc == NAT, NAT, pc - np.rint(offset * 1e9).astype(np.int64))
    return utc, offset, notes
