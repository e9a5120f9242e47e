"""A UHDAS cruise directory opened for reading: the layout, the clock of every file base, and per
base the sensor streams and the ping times.

:func:`open_uhdas` scans the directory (:func:`~adcpkit.io.uhdas.layout.scan_uhdas`) and fits the
clock (:mod:`adcpkit.io.uhdas.clock`) in two passes that each hold at most one segment piece (six
files) of position records: first the first and last monotonic times of every base (from the
ends of the position device's files and of the ping index, without reading them whole), which
give the segments; then, piece by piece, the position records and the fit.

Times of the streams (as ``gbin.py`` grids them): GGA positions, POS MV, Ashtech ``$GPPAT`` and
Seapath attitude at the UTC time in the sentence (``dday``); the gyro (HDT, no time in the
sentence) and Ashtech ``$PASHR,ATT`` (GPS week seconds) at the fitted UTC of their monotonic
stamp; pings at the fitted UTC of the monotonic stamp of the ping index.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adcpkit.io.assemble import sort_unique, unwrap_lon
from adcpkit.io.uhdas.binfile import read_binfile_ends
from adcpkit.io.uhdas.clock import (
    FileClock,
    clock_segments,
    fit_monotonic_clock,
    infer_yearbase,
    yearbase_days,
)
from adcpkit.io.uhdas.layout import UhdasLayout, scan_uhdas
from adcpkit.io.uhdas.pingindex import read_ping_index, read_ping_index_ends
from adcpkit.io.uhdas.records import Records, records_from_rbin, records_from_text, text_tag_ends

__all__ = ["UhdasCruise", "open_uhdas", "ATTITUDE_QC", "base_records", "streams_from_records"]

NAT = np.iinfo(np.int64).min

#: The attitude QC of each message (UHDAS ``qc_rbin.py`` with the UHDAS POS MV cutoff; the same
#: thresholds as the VmDas path): POS MV heading accuracy <= 0.02 degree and aiding status
#: (``flag_GAMS``) >= 0.5; Ashtech mrms <= 0.015 m, brms <= 0.2 m, no reacquisition; Seapath
#: heading quality 0.
ATTITUDE_QC = {"acc_heading_max": 0.02, "gams_min": 0.5, "mrms_max": 0.015, "brms_max": 0.2}
_KIND = {"pmv": "posmv", "paq": "ashtech", "pat": "ashtech", "adu": "ashtech", "sea": "seapath"}


def base_records(layout: UhdasLayout, base: str, wanted: dict) -> tuple[dict, int, dict]:
    """The records of each (device, message) of `wanted` for one base.

    Parameters
    ----------
    layout : UhdasLayout
        The directory.
    base : str
        The file base.
    wanted : dict of str to (str, str)
        Role -> (device, message).

    Returns
    -------
    (dict, int, dict)
        Role -> :class:`~adcpkit.io.uhdas.records.Records`, the damaged lines and records, and
        role -> ``"rbin"``/``"text"``/``"none"`` (where the records came from).
    """
    by_file: dict[Path, set[str]] = {}
    got: dict[tuple[str, str], list[Records]] = {}
    kind: dict[str, str] = {}
    bad = 0
    for role, (dev, msg) in wanted.items():
        srcs = layout.sources(dev, msg, base)
        kind[role] = srcs[0][0] if srcs else "none"
        for k, p in srcs:
            if k == "rbin":
                r = records_from_rbin(p, msg)
                got.setdefault((dev, msg), []).append(r)
                bad += r.n_damaged
            else:
                by_file.setdefault(p, set()).add(msg)
    year = layout.names[base].year
    for p, msgs in by_file.items():  # each text log read once for all the messages it gives
        recs, other = records_from_text(p, sorted(msgs), yearbase_hint=year)
        bad += other
        dev = p.parent.name
        for m, r in recs.items():
            got.setdefault((dev, m), []).append(r)
            bad += r.n_damaged
    out = {}
    for role, (dev, msg) in wanted.items():
        parts = got.get((dev, msg), [])
        if not parts:
            out[role] = Records(msg, {})
            continue
        cols = {c: np.concatenate([r.columns[c] for r in parts]) for c in parts[0].columns}
        out[role] = Records(msg, cols, parts[0].yearbase)
    return out, bad, kind


def _valid_attitude(msg: str, c: dict) -> np.ndarray:
    h = c["heading"]
    ok = np.isfinite(h)
    q = ATTITUDE_QC
    with np.errstate(invalid="ignore"):
        if msg == "pmv":
            ok &= (c["acc_heading"] <= q["acc_heading_max"]) & (c["flag_GAMS"] >= q["gams_min"])
        elif msg in ("paq", "pat", "adu"):
            ok &= (c["mrms"] <= q["mrms_max"]) & (c["brms"] <= q["brms_max"]) & (np.nan_to_num(c["reacq"]) == 0)
        elif msg == "sea":
            ok &= c["head_qual"] == 0
    return ok


def streams_from_records(recs: dict, clock: FileClock) -> dict:
    """The streams of :func:`adcpkit.stages.pings.logs.log_streams` form from the records of one
    base: ``"fix"`` (time ns, unwrapped longitude, latitude), ``"hdt"`` (time ns, gyro heading),
    ``"attitude"`` (``kind``, ``t``, ``heading``, ``valid``), each sorted with repeated times
    dropped; only those with data."""
    out: dict = {}
    pos = recs.get("position")
    if pos is not None and pos.n:
        c = pos.columns
        t = clock.ns_from_dday(c["dday"])
        ok = np.isfinite(c["lon"]) & np.isfinite(c["lat"]) & (np.nan_to_num(c["quality"], nan=1.0) > 0)
        t, (lon, lat) = sort_unique(np.where(ok, t, NAT), c["lon"], c["lat"])
        if t.size:
            out["fix"] = (t, unwrap_lon(lon), lat)
    hdg = recs.get("heading")
    if hdg is not None and hdg.n:
        c = hdg.columns
        t = clock.ns_from_monotonic(c["m_dday"])
        t, (h,) = sort_unique(np.where(np.isfinite(c["heading"]), t, NAT), c["heading"])
        if t.size:
            out["hdt"] = (t, h % 360.0)
    att = recs.get("attitude")
    if att is not None and att.n:
        c, msg = att.columns, att.message
        t = clock.ns_from_monotonic(c["m_dday"]) if msg == "adu" else clock.ns_from_dday(c["dday"])
        valid = _valid_attitude(msg, c)
        t, (h, v) = sort_unique(np.where(np.isfinite(c["heading"]), t, NAT), c["heading"], valid)
        if t.size:
            out["attitude"] = {"kind": _KIND[msg], "t": t, "heading": h % 360.0, "valid": v.astype(bool)}
    return out


@dataclass
class UhdasCruise:
    """A UHDAS cruise directory with its clock (:func:`open_uhdas`).

    Attributes
    ----------
    layout : UhdasLayout
        The files.
    clocks : dict of str to FileClock
        The clock of each base.
    yearbase : int
        Year base of the cruise (the year of its first file).
    first_m, last_m : dict of str to float
        First and last monotonic time of each base, days.
    notes : list of str
        What was left out and why (layout notes and clock notes).
    """

    layout: UhdasLayout
    clocks: dict
    yearbase: int
    first_m: dict
    last_m: dict
    notes: list = field(default_factory=list)

    @property
    def bases(self) -> list[str]:
        """The file bases, in time order."""
        return self.layout.bases

    def streams(self, base: str) -> tuple[dict, int]:
        """The sensor streams of one base (:func:`streams_from_records`) and its damaged lines
        and records."""
        wanted = {r: dm for r, dm in self.layout.devices.items() if dm is not None}
        recs, bad, _ = base_records(self.layout, base, wanted)
        return streams_from_records(recs, self.clocks[base]), bad

    def span_ns(self, base: str, pad_s: float = 120.0) -> tuple[int | None, int | None]:
        """UTC span of a base (from its first and last monotonic times), widened by `pad_s`, ns;
        (None, None) without a clock."""
        clk = self.clocks[base]
        a, b = self.first_m.get(base, np.nan), self.last_m.get(base, np.nan)
        if not clk.fit.ok or not (np.isfinite(a) and np.isfinite(b)):
            return None, None
        t = clk.ns_from_monotonic(np.array([a, b]))
        pad = int(pad_s * 1e9)
        return int(t[0]) - pad, int(t[1]) + pad

    def ping_times(self, base: str) -> dict:
        """The ping index of a base with its times: ``utc`` (fitted UTC, int64 ns; the int64
        minimum without a fit), ``pc`` (PC realtime clock, int64 ns), the index columns, and
        ``n_damaged``."""
        idx = read_ping_index(self.layout.index[base])
        clk = self.clocks[base]
        c = dict(idx.columns)
        c["utc"] = clk.ns_from_monotonic(c["monotonic_dday"])
        c["pc"] = clk.ns_from_dday(c["unix_dday"])
        c["n_damaged"] = idx.n_damaged
        return c


def _ends_m(layout: UhdasLayout, base: str) -> tuple[float, float, float]:
    """(first monotonic, last monotonic, first PC dday) of a base, from the ends of the position
    device's files and of the ping index."""
    firsts, lasts, u0 = [], [], []
    dev, msg = layout.devices["position"]
    for kind, p in layout.sources(dev, msg, base):
        try:
            if kind == "rbin":
                bf = read_binfile_ends(p, 1)
                if bf.data.shape[0]:
                    firsts.append(bf.column("m_dday")[0])
                    lasts.append(bf.column("m_dday")[-1])
                    u0.append(bf.column("u_dday")[0])
            else:
                a, b = text_tag_ends(p)
                if a is not None:
                    firsts.append(a[1])
                    u0.append(a[0])
                if b is not None:
                    lasts.append(b[1])
        except (OSError, ValueError):
            continue
    try:
        pi = read_ping_index_ends(layout.index[base])
        m = pi.columns["monotonic_dday"]
        if m.size:
            firsts.append(m[0])
            lasts.append(m[-1])
            u0.append(pi.columns["unix_dday"][0])
    except (OSError, ValueError):
        pass
    f = [x for x in firsts if np.isfinite(x)]
    la = [x for x in lasts if np.isfinite(x)]
    u = [x for x in u0 if np.isfinite(x)]
    return (min(f) if f else np.nan, max(la) if la else np.nan, u[0] if u else np.nan)


def open_uhdas(root: str | os.PathLike, instrument: str | None = None, devices: dict | None = None) -> UhdasCruise:
    """Open a UHDAS cruise directory: its files and the clock of every file base.

    Parameters
    ----------
    root : str or path-like
        The cruise directory.
    instrument : str, optional
        The ADCP's ``raw/`` folder (default: the only one).
    devices : dict, optional
        Role -> device (:func:`~adcpkit.io.uhdas.layout.scan_uhdas`).

    Returns
    -------
    UhdasCruise

    Raises
    ------
    UhdasError
        See :func:`~adcpkit.io.uhdas.layout.scan_uhdas`.
    """
    layout = scan_uhdas(root, instrument, devices)
    bases = layout.bases
    y0 = layout.names[bases[0]].year
    ends = [_ends_m(layout, b) for b in bases]
    first_m = np.array([e[0] for e in ends])
    last_m = np.array([e[1] for e in ends])
    years = {b: infer_yearbase(e[2], layout.names[b].time_ns, layout.names[b].year) for b, e in zip(bases, ends)}
    y0 = min(y0, min(years.values()))
    pieces, starts = clock_segments(first_m, last_m)
    seg = np.cumsum(starts) - 1
    clocks, notes = {}, list(layout.notes)
    dev, msg = layout.devices["position"]
    for i0, i1 in pieces:
        ms, ds = [], []
        for b in bases[i0:i1]:
            recs, _, _ = base_records(layout, b, {"position": (dev, msg)})
            c = recs["position"].columns
            if c:
                ms.append(c["m_dday"])
                ds.append(c["dday"] + yearbase_days(years[b], y0))
        fit = fit_monotonic_clock(np.concatenate(ms) if ms else np.zeros(0),
                                  np.concatenate(ds) if ds else np.zeros(0))
        if not fit.ok:
            notes.append(f"{bases[i0]}..{bases[i1 - 1]}: no GPS fixes from {dev}:{msg}: no ping times "
                         "(their pings are dropped)")
        for k in range(i0, i1):
            clocks[bases[k]] = FileClock(years[bases[k]], y0, fit, int(seg[k]))
    return UhdasCruise(layout, clocks, y0, dict(zip(bases, first_m)), dict(zip(bases, last_m)), notes)

