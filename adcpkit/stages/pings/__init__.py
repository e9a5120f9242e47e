"""From raw pings to ensembles: per-ping heading correction, ping editing and averaging, streamed.

Entry point: :func:`average_pings` (ENR files and their N1R/N2R or plain NMEA logs → a cruise
Dataset of ensembles that :func:`adcpkit.calibrate` accepts directly). Defaults:
:data:`EDIT_DEFAULTS`. The method and where it differs from UHDAS are in
``docs/calibration.md`` ("The ping-level path").

Per ping
--------
1. **Time.** UTC = PC clock (the RTC field VmDas writes) − PC−UTC offset: from the navigation
   block where the file has one (``time_utc`` of :func:`adcpkit.io.read_pd0`), else from the
   ``$PADCP`` tag with the ping's ensemble number in the logs, else `pc_clock_offset`, else
   interpolated between known offsets, else the PC clock is taken as UTC (with a warning).
2. **Gyro heading**: the N2R ``HDT`` gyro interpolated (circularly, gaps ≤ 5 s) to the ping,
   else the heading of the variable leader (`gyro` chooses).
3. **Accurate heading**: the attitude samples of the logs after the heading stage's QC
   (:func:`adcpkit.stages.heading.heading_correction` defaults: Ashtech mrms ≤ 0.015 m, brms ≤ 0.2 m,
   no reacquisition; POS MV accuracy ≤ 0.02°, GAMS ok; exact zeros missing; running-median
   despike of ``dh = gyro − accurate`` over 301 samples at 1°) give ``dh`` per sample, which is
   interpolated linearly in time to the ping where the bracketing valid samples are at most
   `attitude_max_gap_s` apart. That is ``dh`` **per ping**.
4. **Beam → instrument → earth** with the file's beam angle, pattern, orientation, EA
   (`alignment`), the ping's pitch and roll and the gyro heading (:mod:`adcpkit.io.transform`);
   earth-coordinate files are taken as recorded (rotated by the acquisition system's heading).
5. **Editing** (:data:`EDIT_DEFAULTS`, each a keyword): bad values (any beam missing), low
   correlation, low percent good, error velocity, the side-lobe layer above the bottom from the
   ping's own BT range (``range·cos θ``), bins near the transducer, weak profiles (too few good
   bins in the reference layer), and, per ensemble, a spike test of each bin's deviation from
   the ping's reference-layer mean against the ensemble median of that deviation (robust to the
   ship's own acceleration and turning within the ensemble). Bottom-track pings need four beams
   and a small BT error velocity.

Per ensemble (``ensemble_seconds``, boundaries at multiples of it since 00:00 UTC)
---------------------------------------------------------------------------------
``time`` is the last ping (CODAS: the end), ``time_start`` the previous ensemble's last ping
when contiguous (else the first ping minus one ping interval). ``u``, ``v`` are the mean of the
accepted pings; ``pg`` the percentage of pings accepted per bin; ``bt_u``, ``bt_v``, ``bt_depth``
the mean of the accepted BT pings (ship over ground, below the transducer). Positions at
``time`` and ``time_start`` are the N1R GGA fixes interpolated linearly (gaps ≤ `max_fix_gap_s`);
the fixes themselves go on ``fix_time``.

**No double heading correction, none lost.** The data model's ``u``, ``v`` are in the gyro frame
and ``calibrate`` rotates each ensemble by its ``dh`` from the heading stage. So the accurate
headings interpolated to the pings are kept as the attitude stream of the cruise (on
``attitude_time``: ``attitude_heading`` = gyro − dh, ``attitude_gyro_heading`` = gyro), the
heading stage is run on it (``heading_params``; the defaults of
:func:`adcpkit.stages.heading.heading_correction`) to get the per-ensemble ``dh_k`` with its gap
filling, and with ``heading="attitude"`` each ensemble is stored as
``u + i v = (e^{−i·dh_k}·Σ_valid e^{+i·dh_p}·U_p + Σ_rest U_p) / n``. ``calibrate`` computes the
same ``dh_k`` from the same stream and applies ``e^{+i·dh_k}``: the result is each ping rotated by
its own accurate heading where it had one, and by the heading stage's gap-filled ``dh_k`` where
not. ``ping_dh_reference`` records ``dh_k``; calling ``calibrate`` with other heading parameters
rotates by the difference only. ``heading="gyro"`` averages the gyro-rotated pings (the
ensemble-level correction of the existing chain, for comparison). ``heading_attitude_fraction``
is the fraction of pings with an accurate heading.

**Kept streams** (`stream_seconds`, 10 s): the attitude stream holds one sample per block of
`stream_seconds` of an ensemble (mean time, circular means of gyro and dh over the block's pings
with a dh, where at least half have one), ``fix_time`` the first fix of every `stream_seconds`;
both are a fixed multiple of the ensembles, not of the cruise's seconds. ``stream_seconds=0``
keeps one sample per ping and every fix.

Streaming, memory bounded by the chunk
--------------------------------------
A plan from each file's first and last 64 kB: the PC clock and ensemble numbers of every ENR
file, the UTC span and ``$PADCP`` range of every log. ENR files are read one at a time in clock
order (:func:`adcpkit.io.read_pd0`); for each, the logs holding its ``$PADCP`` tags and the logs
covering its pings (plus a pad for the fix, gyro and attitude interpolation) are read as compact
streams (:class:`_LogWindow`) and dropped once the pings have passed them. The attitude despike
runs on each window, widened until the samples used have half a despike window of samples on
both sides (or the window reaches the cruise's ends): identical to the despike of the whole
stream (:func:`despike_dh`). Within a file pings are processed in batches of `chunk_pings`, and
the pings of the last, incomplete ensemble are carried into the next batch (across file
boundaries). The per-ensemble results go into buffers sized once from the plan. Memory is one
file, one batch and one log window plus the per-ensemble results, not the cruise. Pings at or
before the last ping already processed (duplicated across file boundaries) are dropped and
counted; a time gap longer than `gap_warn_s` between pings (a missing file) gives a
:class:`~adcpkit.exceptions.CruiseQualityWarning` naming it. A progress bar (tqdm) runs when
`progress` is True, or by default in a terminal or notebook.

Over dask workers (`workers`, `scheduler`, `n_chunks`): the files are split into runs of
consecutive files at ensemble boundaries; each task averages the pings of its UTC range (reading
the neighbouring files that may hold some) with the logs of that window, and the chunks' rows are
joined before the whole-cruise steps (start times and positions, the heading stage): the serial
result.
"""

from __future__ import annotations

import os
import re
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import xarray as xr

from adcpkit._version import __version__
from adcpkit.core.interp import interp_circular_deg, interp_linear, stream_window
from adcpkit.core.schema import CONVENTIONS, append_history, cf_attrs, check_cruise, with_cf_attrs, with_dday
from adcpkit.exceptions import AdcpkitError, CruiseQualityWarning, InsufficientDataError
from adcpkit.io.pd0 import PD0ProfileError, read_pd0_profiles
from adcpkit.io.transform import beam_matrix, rotation_matrix
from adcpkit.io.vmdas import (
    classify_files,
    instrument_name,
    navigation_clock_offset,
    nmea_streams,
    open_nmea,
    unwrap_lon,
)
from adcpkit.stages import heading as heading_stage

__all__ = ["average_pings", "raw_files", "EDIT_DEFAULTS", "EDIT_TESTS", "PingAverageError",
           "edit_defaults", "RAW_SAMPLE"]

#: Stem of the raw-ping sample set in ``data/sample/raw`` (``raw_files("sample:raw")``).
RAW_SAMPLE = "modern_pings"
_RAW_EXT = (".enr", ".ens", ".enx", ".n1r", ".n2r", ".n1r.gz", ".n2r.gz", ".nmea", ".nmea.gz")

_NS = 1_000_000_000
_NAT = np.iinfo(np.int64).min

#: Names of the ping-editing tests, in the order they are applied; a rejected value is counted
#: under the first test it fails.
EDIT_TESTS = ("bad_value", "correlation", "percent_good", "error_velocity", "sidelobe",
              "top_bins", "weak_profile", "spike")

#: CODAS/UHDAS-style single-ping editing defaults (units in :func:`average_pings`).
#: ``correlation_min`` and ``error_velocity_max`` depend on the instrument family as in UHDAS
#: (pycurrents ``adcp_specs.ping_editparams``): Ocean Surveyor 120 counts and 0.8 m/s,
#: Workhorse/BroadBand 70 counts and 0.5 m/s, narrowband 0.5 m/s with no correlation test.
EDIT_DEFAULTS = {
    "correlation_min": {"os": 120.0, "wh": 70.0, "bb": 70.0, "nb": 0.0},
    "pg_min": 30.0,
    "error_velocity_max": {"os": 0.8, "wh": 0.5, "bb": 0.8, "nb": 0.5},
    "sidelobe": True,
    "top_bins": 1,
    "weak_profile_percent": 30.0,
    "reference_bins": (2, 20),
    "spike_max": 1.0,
    "bt_error_velocity_max": 0.5,
}


class PingAverageError(AdcpkitError):
    """Raw files that cannot be averaged (no ENR file, mixed configurations, no pings left)."""


def raw_files(source) -> list[Path]:
    """The raw files of a cruise: ``"sample:raw"`` (the sample set shipped in ``data/sample/raw``),
    a folder (its ENR/ENS/ENX and N1R/N2R/NMEA files, ``.gz`` allowed), a glob pattern, or a list
    of any of these.

    Parameters
    ----------
    source : str, path-like or list of them
        ``"sample:raw"``, a folder, a glob pattern or a file.

    Returns
    -------
    list of pathlib.Path
        Sorted by name (:func:`average_pings` sorts the pings by time anyway).
    """
    from adcpkit.io.sample import sample_dir

    if isinstance(source, (list, tuple)):
        return sorted({p for s in source for p in raw_files(s)})
    text = os.fspath(source)
    if Path(text).is_file():
        return [Path(text)]
    if text == "sample:raw":
        folder, pattern = sample_dir() / "raw", f"{RAW_SAMPLE}_*"
    elif Path(text).is_dir():
        folder, pattern = Path(text), "*"
    else:
        folder, pattern = Path(text).parent, Path(text).name
    found = sorted(p for p in folder.glob(pattern)
                   if p.is_file() and any(p.name.lower().endswith(e) for e in _RAW_EXT))
    if not found:
        raise FileNotFoundError(f"no raw ENR/N1R/N2R files for {text!r} (looked for {pattern!r} in {folder})")
    return found


def _family(attrs: dict) -> str:
    name = instrument_name(attrs)
    for fam in ("os", "wh", "bb", "nb"):
        if name.startswith(fam):
            return fam
    return "wh"


def edit_defaults(attrs: dict) -> dict:
    """The editing defaults for the instrument described by PD0 fixed-leader `attrs`.

    Parameters
    ----------
    attrs : dict
        Attributes of a :func:`adcpkit.io.read_pd0` Dataset (instrument family, frequency).

    Returns
    -------
    dict
        :data:`EDIT_DEFAULTS` with the family-dependent values resolved (counts, m/s).
    """
    fam = _family(attrs)
    out = dict(EDIT_DEFAULTS)
    out["correlation_min"] = EDIT_DEFAULTS["correlation_min"][fam]
    out["error_velocity_max"] = EDIT_DEFAULTS["error_velocity_max"][fam]
    return out


# ---------------------------------------------------------------------------------------------
# the plan: where each file lies in time, from its head and tail only

_WIDE = 1 << 62  # an "unbounded" time limit, ns
_SCAN_BYTES = 1 << 16
_SPAN_PAD_NS = 120 * _NS  # a log's span from its head and tail is widened by this


@dataclass(frozen=True)
class _LogSpan:
    """A log file and where it lies: UTC span (ns, None if its head and tail hold no dated
    sentence) and the range of ``$PADCP`` ensemble numbers (None without tags)."""

    path: Path
    t0: int | None
    t1: int | None
    e0: int | None
    e1: int | None


@dataclass(frozen=True)
class _PD0Span:
    """An ENR file: PC clock of its first and last valid ensembles (ns), their ensemble numbers,
    and the median PC-clock interval of the pings in its head (ns, 0 if unknown)."""

    path: Path
    pc0: int
    pc1: int
    e0: int
    e1: int
    dt: int


def _ens_clock(b: np.ndarray, i: int):
    """(PC clock ns, ensemble number) of the ensemble starting at byte `i` of `b`, or None when
    it is incomplete, fails its checksum or has no valid RTC."""
    if i + 6 > b.size:
        return None
    nbytes = int(b[i + 2]) | int(b[i + 3]) << 8
    if i + nbytes + 2 > b.size or nbytes < 20:
        return None
    cs = int(b[i + nbytes]) | int(b[i + nbytes + 1]) << 8
    if int(b[i:i + nbytes].sum(dtype=np.uint64) % 65536) != cs:
        return None
    ndt = int(b[i + 5])
    for k in range(ndt):
        if i + 7 + 2 * k >= b.size:
            return None
        off = int(b[i + 6 + 2 * k]) | int(b[i + 7 + 2 * k]) << 8
        a = i + off
        if a + 12 <= b.size and b[a] == 0x80 and b[a + 1] == 0x00:
            yy, mo, dd, hh, mi, ss, cc = (int(x) for x in b[a + 4:a + 11])
            year = 2000 + yy if yy < 80 else 1900 + yy
            try:
                t = np.datetime64(f"{year:04d}-{mo:02d}-{dd:02d}T{hh:02d}:{mi:02d}:{ss:02d}", "ns")
            except ValueError:
                return None
            en = int(b[a + 2]) | int(b[a + 3]) << 8 | int(b[a + 11]) << 16
            return int(t.astype(np.int64)) + cc * 10_000_000, en
    return None


def _scan_clocks(b: np.ndarray, from_end: bool, want: int) -> list:
    """Up to `want` valid ensembles of buffer `b`, from its start (or its end)."""
    cand = np.flatnonzero((b[:-1] == 0x7F) & (b[1:] == 0x7F))
    out = []
    for i in (cand[::-1] if from_end else cand):
        got = _ens_clock(b, int(i))
        if got is not None:
            out.append(got)
            if len(out) >= want:
                break
    return out[::-1] if from_end else out


def _pd0_span(path: Path) -> _PD0Span:
    """Where an ENR file lies, from its first and last 64 kB (the whole file when those hold
    no valid ensemble)."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = np.frombuffer(fh.read(_SCAN_BYTES), np.uint8)
        fh.seek(max(size - _SCAN_BYTES, 0))
        tail = np.frombuffer(fh.read(_SCAN_BYTES), np.uint8)
    first = _scan_clocks(head, False, 64)
    last = _scan_clocks(tail, True, 1)
    if first and last:
        pcs = np.array([c for c, _ in first], np.int64)
        dt = int(np.median(np.diff(pcs))) if pcs.size > 1 else 0
        return _PD0Span(path, first[0][0], last[-1][0], first[0][1], last[-1][1], max(dt, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        ds = read_pd0_profiles(path)[0]
    pc = (ds["rtc_time"] if "rtc_time" in ds else ds["time"]).values.astype("datetime64[ns]").astype(np.int64)
    en = ds["ensemble_number"].values.astype(np.int64) if "ensemble_number" in ds else np.zeros(pc.size, np.int64)
    good = pc != _NAT
    if not good.any():
        return _PD0Span(path, _WIDE, _WIDE, 0, 0, 0)
    pc, en = pc[good], en[good]
    dt = int(np.median(np.diff(pc[:64]))) if pc.size > 1 else 0
    return _PD0Span(path, int(pc[0]), int(pc[-1]), int(en[0]), int(en[-1]), max(dt, 0))


_PADCP_RE = re.compile(rb"\$PADCP,(\d+),(\d{8}),(\d{6}(?:\.\d*)?),(-?\d+(?:\.\d*)?)")
_ZDA_RE = re.compile(rb"\$..ZDA,(\d{6}(?:\.\d*)?),(\d\d),(\d\d),(\d{4})")


def _dated(text: bytes, keep: int = 4) -> tuple[list[int], list[int]]:
    """UTC times (ns) of the first and last `keep` dated sentences of each kind ($PADCP, $--ZDA)
    of a piece of log, and the ensemble numbers of those $PADCP tags."""
    times, ens = [], []

    def utc(ymd: str, hms: bytes) -> int | None:
        try:
            day = np.datetime64(ymd, "ns")
        except ValueError:
            return None
        s = float(hms[:2]) * 3600 + float(hms[2:4]) * 60 + float(hms[4:])
        return int(day.astype(np.int64)) + int(round(s * 1e9))

    def ends(it):
        got = list(it)
        return got if len(got) <= 2 * keep else got[:keep] + got[-keep:]

    for m in ends(_PADCP_RE.finditer(text)):
        d = m.group(2).decode()
        t = utc(f"{d[:4]}-{d[4:6]}-{d[6:]}", m.group(3))
        if t is not None:
            times.append(t - int(round(float(m.group(4)) * 1e9)))
            ens.append(int(m.group(1)))
    for m in ends(_ZDA_RE.finditer(text)):
        t = utc(f"{m.group(4).decode()}-{m.group(3).decode()}-{m.group(2).decode()}", m.group(1))
        if t is not None:
            times.append(t)
    return times, ens


def _log_span(path: Path) -> _LogSpan:
    """Where a log lies, from the dated sentences of its first and last 64 kB (gzip logs and logs
    without dated sentences there: unknown, and then read up front)."""
    if path.suffix.lower() == ".gz":
        return _LogSpan(path, None, None, None, None)
    size = path.stat().st_size
    for nbytes in (_SCAN_BYTES // 4, _SCAN_BYTES):
        with open(path, "rb") as fh:
            head = fh.read(nbytes)
            fh.seek(max(size - nbytes, 0))
            tail = fh.read(nbytes)
        th, eh = _dated(head)
        tt, et = _dated(tail)
        if th and tt:
            break
    else:
        return _LogSpan(path, None, None, None, None)
    e = eh + et
    return _LogSpan(path, min(th + tt) - _SPAN_PAD_NS, max(th + tt) + _SPAN_PAD_NS,
                    min(e) if e else None, max(e) if e else None)


# ---------------------------------------------------------------------------------------------
# the logs, read alongside the pings


def _log_streams(path: Path) -> tuple[dict, int]:
    """Compact streams of one log (fixes, HDT gyro, attitude with its QC verdict, $PADCP tags)
    and its count of damaged lines; the reader's Datasets are dropped at once."""
    fams = open_nmea([path])[0]
    bad = sum(int(f.attrs.get("n_bad_checksum", 0)) + int(f.attrs.get("n_malformed", 0))
              for f in fams.values())
    st = nmea_streams([fams])
    if "fix" in st:
        st["fix"] = st["fix"][:3]  # time, longitude, latitude (quality and HDOP unused)
    if "attitude" in st:
        a = st["attitude"]
        st["attitude"] = {"kind": a["kind"], "t": a["t"], "heading": a["heading"], "valid": a["valid"]}
    return st, bad


def _merge_streams(parts: list[dict]) -> dict:
    """The streams of the logs `parts` (in log order) in time order, duplicates (same time)
    dropped; longitudes unwrapped within the window."""
    def sort_unique(t, *arrays):
        if t.size > 1 and not (t[1:] >= t[:-1]).all():  # logs in time order: usually sorted already
            o = np.argsort(t, kind="stable")
            t = t[o]
            arrays = tuple(x[o] for x in arrays)
        keep = t[1:] != t[:-1]
        if keep.all():
            return (t,) + tuple(arrays)
        keep = np.r_[True, keep]
        return (t[keep],) + tuple(x[keep] for x in arrays)

    out: dict = {}
    for key in ("fix", "hdt"):
        got = [p[key] for p in parts if key in p]
        if got:
            cols = sort_unique(*(np.concatenate([g[k] for g in got]) for k in range(len(got[0]))))
            if key == "fix":
                cols = (cols[0], unwrap_lon(cols[1])) + cols[2:]
            out[key] = cols
    att = [p["attitude"] for p in parts if "attitude" in p]
    if att:
        t, h, v = sort_unique(*(np.concatenate([a[k] for a in att]) for k in ("t", "heading", "valid")))
        out["attitude"] = {"kind": att[0]["kind"], "t": t, "heading": h, "valid": v}
    tags = [p["padcp"] for p in parts if "padcp" in p]
    if tags:
        en = np.concatenate([g[0] for g in tags])
        off = np.concatenate([g[1] for g in tags])
        ok = np.isfinite(off)
        en, first = np.unique(en[ok], return_index=True)  # the same tag is in N1R and N2R
        out["padcp"] = (en, off[ok][first])
    return out


def _round_ref(deg: float) -> float:
    """A wrap reference for dh: the circular mean rounded to a multiple of 90° (0 for any
    ordinary gyro error), so that every window of the stream uses the same one."""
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
        ref = _round_ref(float(np.rad2deg(np.angle(np.exp(1j * np.deg2rad(dh)).mean())))) if dh.size else 0.0
    d = heading_stage.wrap_deg(dh - ref)
    from scipy.ndimage import median_filter
    med = median_filter(d, size=int(window), mode="nearest")
    return np.abs(d - med) >= tol_deg, ref


class _LogWindow:
    """The logs the pings currently need, read file by file in time order and dropped once the
    pings have passed them; logs of unknown span are read once and kept."""

    def __init__(self, spans: list[_LogSpan], pool=None):
        self.timed = sorted((s for s in spans if s.t0 is not None), key=lambda s: (s.t0, s.t1, str(s.path)))
        self.untimed = [s for s in spans if s.t0 is None]
        self.loaded: dict[int, dict] = {}
        self.fixed: list[dict] | None = None
        self.bad: dict[str, int] = {}
        self.pool = pool
        self.pending: dict[int, object] = {}
        self._merged = None
        self.n_reads = 0

    def _read(self, span: _LogSpan, fut=None) -> dict:
        st, bad = fut.result() if fut is not None else _log_streams(span.path)
        self.bad[str(span.path)] = int(bad)
        self.n_reads += 1
        return st

    def _load(self, idx) -> bool:
        new = [i for i in sorted(set(idx)) if i not in self.loaded]
        if self.pool is not None:
            for i in new:
                if i not in self.pending:
                    self.pending[i] = self.pool.submit(_log_streams, self.timed[i].path)
        for i in new:
            self.loaded[i] = self._read(self.timed[i], self.pending.pop(i, None))
        if new:
            self._merged = None
        if self.fixed is None:
            self.fixed = [self._read(s) for s in self.untimed]
            self._merged = None
        return bool(new)

    def _overlapping(self, lo: int, hi: int) -> list[int]:
        return [i for i, s in enumerate(self.timed) if s.t1 >= lo and s.t0 <= hi]

    def ensure_time(self, lo: int, hi: int) -> bool:
        """Load every log whose span overlaps [lo, hi] (ns)."""
        return self._load(self._overlapping(lo, hi))

    def ensure_ens(self, e0: int, e1: int, pc0: int, pc1: int) -> bool:
        """Load every log whose $PADCP tags overlap ensemble numbers [e0, e1] and whose span is
        within a day of the PC clocks [pc0, pc1] (ns; ensemble numbers restart with a new
        deployment)."""
        day = 86400 * _NS
        return self._load([i for i, s in enumerate(self.timed)
                           if s.e0 is not None and s.e1 >= e0 and s.e0 <= e1
                           and s.t1 >= pc0 - day and s.t0 <= pc1 + day])

    def prefetch(self, lo: int, hi: int, e0: int, e1: int) -> None:
        """Start reading (in the pool) the logs a coming file will need."""
        if self.pool is None:
            return
        day = 86400 * _NS
        want = set(self._overlapping(lo, hi)) | {i for i, s in enumerate(self.timed)
                                                 if s.e0 is not None and s.e1 >= e0 and s.e0 <= e1
                                                 and s.t1 >= lo - day and s.t0 <= hi + day}
        for i in sorted(want):
            if i not in self.loaded and i not in self.pending:
                self.pending[i] = self.pool.submit(_log_streams, self.timed[i].path)

    def release(self, before: int) -> None:
        """Drop the logs that end before `before` (ns)."""
        gone = [i for i in self.loaded if self.timed[i].t1 < before]
        for i in gone:
            del self.loaded[i]
        if gone:
            self._merged = None

    def streams(self) -> dict:
        if self._merged is None:
            if self.fixed is None:
                self._load([])
            self._merged = _merge_streams([self.loaded[i] for i in sorted(self.loaded)] + list(self.fixed))
            att, hdt = self._merged.get("attitude"), self._merged.get("hdt")
            if att is not None:  # the gyro at each attitude sample, once per window
                att["gyro"] = (interp_circular_deg(att["t"], hdt[0], hdt[1], max_gap_s=5.0) if hdt is not None
                               else np.full(att["t"].size, np.nan))
        return self._merged

    def _covers(self, end: bool) -> bool:
        if not self.timed:
            return True
        return (len(self.timed) - 1 if end else 0) in self.loaded

    def _extend(self, end: bool) -> bool:
        """Load the next log before (or after) the loaded ones, and those overlapping it."""
        if not self.loaded:
            return False
        i = max(self.loaded) + 1 if end else min(self.loaded) - 1
        if not 0 <= i < len(self.timed):
            return False
        s = self.timed[i]
        self._load([i] + self._overlapping(s.t0, s.t1))
        return True

    def counts(self, a: int, b: int) -> dict:
        """Counts of the loaded attitude samples with time in [a, b) (ns): all, failing QC,
        exact zeros, without a gyro heading within 5 s."""
        st = self.streams()
        att, _hdt = st.get("attitude"), st.get("hdt")
        out = {"attitude_samples": 0, "attitude_qc_rejected": 0, "attitude_zero": 0, "attitude_no_gyro": 0}
        if att is None or att["t"].size == 0 or b <= a:
            return out
        t = att["t"]
        w = slice(int(np.searchsorted(t, a, "left")), int(np.searchsorted(t, b, "left")))
        t, acc, valid, gyr = t[w], att["heading"][w], att["valid"][w], att["gyro"][w]
        out.update(attitude_samples=int(t.size), attitude_qc_rejected=int((~valid).sum()),
                   attitude_zero=int((acc == 0.0).sum()), attitude_no_gyro=int((~np.isfinite(gyr)).sum()))
        return out

    def despiked(self, lo: int, hi: int, own: tuple[int, int], window: int, tol: float,
                 gap_s: float) -> tuple[np.ndarray, np.ndarray, float, dict]:
        """Despiked dh of the attitude samples that can reach pings in [lo, hi] (ns): times,
        dh relative to the reference, the reference (degrees), and the counts of the samples in
        the owned range ``own`` = [a, b).

        Identical to the despike of the whole stream (:func:`despike_dh`): logs are added on
        either side until the samples used have ``window // 2`` QC-passing samples beyond them
        that are at least 5 s (the gyro interpolation) inside the loaded logs, or the loaded
        logs reach the start (end) of the cruise."""
        half = int(window) // 2
        gap = int(gap_s * _NS)
        counts = {"attitude_samples": 0, "attitude_qc_rejected": 0, "attitude_zero": 0,
                  "attitude_despiked": 0, "attitude_no_gyro": 0}
        empty = (np.zeros(0, np.int64), np.zeros(0), 0.0, counts)
        while True:
            st = self.streams()
            att, hdt = st.get("attitude"), st.get("hdt")
            if att is None or hdt is None or att["t"].size == 0:
                if (self._covers(False) or not self._extend(False)) and \
                        (self._covers(True) or not self._extend(True)):
                    return empty
                continue
            t, acc, gyr = att["t"], att["heading"], att["gyro"]
            dh = heading_stage.wrap_deg(gyr - acc)
            ok = att["valid"] & (acc != 0.0) & np.isfinite(dh)
            to = t[ok]
            i_lo = int(np.searchsorted(to, lo - gap, "left"))
            i_hi = int(np.searchsorted(to, hi + gap, "right"))
            edge_lo = max(int(t[0]), int(hdt[0][0])) + 5 * _NS
            edge_hi = min(int(t[-1]), int(hdt[0][-1])) - 5 * _NS
            short_lo = not self._covers(False) and i_lo - int(np.searchsorted(to, edge_lo, "left")) < half
            short_hi = not self._covers(True) and int(np.searchsorted(to, edge_hi, "right")) - i_hi < half
            grew = False
            if short_lo:
                grew |= self._extend(False)
            if short_hi:
                grew |= self._extend(True)
            if not grew:
                break
        a, b = own
        counts.update(self.counts(a, b))
        if i_hi <= i_lo:
            return empty[:3] + (counts,)
        s0, s1 = max(i_lo - half, 0), min(i_hi + half, to.size)
        dho = dh[ok]
        ref = _round_ref(float(np.rad2deg(np.angle(np.exp(1j * np.deg2rad(dho[i_lo:i_hi])).mean()))))
        spike, _ = despike_dh(to[s0:s1], dho[s0:s1], window, tol, ref=ref)
        spike = spike[i_lo - s0:i_hi - s0]
        tu = to[i_lo:i_hi]
        counts["attitude_despiked"] = int((spike & (tu >= a) & (tu < b)).sum())
        d = heading_stage.wrap_deg(dho[i_lo:i_hi] - ref)
        return tu[~spike], d[~spike], ref, counts


def _dh_at(tq: np.ndarray, ts: np.ndarray, dh_rel: np.ndarray, ref: float, max_gap_s: float):
    """dh (degrees) interpolated to `tq` (sorted) where the bracketing samples are ≤ max_gap_s
    apart."""
    w = stream_window(ts, tq, max_gap_s)
    ts, dh_rel = ts[w], dh_rel[w]
    out = np.full(tq.size, np.nan)
    if ts.size < 2:
        return out
    i = np.clip(np.searchsorted(ts, tq), 1, ts.size - 1)
    gap = ts[i] - ts[i - 1]
    ok = (gap <= max_gap_s * _NS) & (tq >= ts[0]) & (tq <= ts[-1])
    out[ok] = heading_stage.wrap_deg(np.interp(tq[ok] / 1e9, ts / 1e9, dh_rel) + ref)
    return out


# ---------------------------------------------------------------------------------------------
# per-batch processing


@dataclass
class _Batch:
    """Per-ping products of one batch (arrays on the ping axis)."""

    utc: np.ndarray  # int64 ns
    gyro: np.ndarray  # degrees
    dh: np.ndarray  # degrees, NaN where no accurate heading
    U: np.ndarray  # complex64 (n, nc): earth velocity, gyro heading (water relative to ship)
    code: np.ndarray  # int8 (n, nc): 0 accepted, k = 1 + index in EDIT_TESTS of the first failure
    bt: np.ndarray  # complex128 (n,): ship over ground, gyro heading; NaN where rejected
    bt_depth: np.ndarray  # m

    def take(self, sel) -> _Batch:
        return _Batch(*(getattr(self, f)[sel] for f in ("utc", "gyro", "dh", "U", "code", "bt", "bt_depth")))

    @staticmethod
    def cat(parts: list[_Batch]) -> _Batch:
        if len(parts) == 1:
            return parts[0]
        return _Batch(*(np.concatenate([getattr(p, f) for p in parts])
                        for f in ("utc", "gyro", "dh", "U", "code", "bt", "bt_depth")))


def _earth(v: np.ndarray, cs: str, attrs: dict, hdg, pitch, roll, align: float, use_tilts: bool):
    """(n, [nc,] 4) velocities to earth (east, north, up, error) with per-ping heading and tilts."""
    v = np.asarray(v, np.float32)
    if cs == "earth":
        return v
    if cs not in ("beam", "instrument"):
        raise PingAverageError(f"average_pings reads beam, instrument or earth coordinates; "
                               f"{attrs.get('source_file')} has {cs!r}")
    bm = (beam_matrix(float(attrs.get("beam_angle", 20.0)), attrs.get("beam_pattern", "convex"))
          if cs == "beam" else np.eye(4))
    m = rotation_matrix(np.asarray(hdg, float) + align, pitch if use_tilts else 0.0,
                        roll if use_tilts else 0.0, orientation=attrs.get("orientation", "down"),
                        gimbal_pitch=use_tilts)
    # beam → instrument → earth in one product per ping: (R_p · B[:3]) applied to the 4 beams;
    # the error velocity is B[3] of the beams (unrotated)
    M = np.matmul(m, bm[:3]).astype(np.float32)  # (n, 3, 4)
    out = np.empty(v.shape, np.float32)
    if v.ndim == 2:
        out[:, :3] = np.matmul(M, v[:, :, None])[..., 0]
    else:
        out[..., :3] = np.matmul(v, np.swapaxes(M, -1, -2))
    out[..., 3] = v @ bm[3].astype(np.float32)
    return out


def _beam_min(x: np.ndarray) -> np.ndarray:
    """Minimum over the last (beam) axis, elementwise (much faster than .min(axis=-1) for 4 beams)."""
    out = x[..., 0]
    for k in range(1, x.shape[-1]):
        out = np.minimum(out, x[..., k])
    return out


def _process(raw: dict, attrs: dict, edit: dict, dist: np.ndarray, align: float, use_tilts: bool,
             gyro_src: np.ndarray, dh: np.ndarray) -> _Batch:
    cs = attrs["coordinate_system"]
    vel = np.asarray(raw["velocity"], np.float32)
    n, nc = vel.shape[:2]
    e = _earth(vel, cs, attrs, gyro_src, raw["pitch"], raw["roll"], align, use_tilts)
    code = np.zeros((n, nc), np.int8)

    def flag(mask, name):
        code[(code == 0) & mask] = 1 + EDIT_TESTS.index(name)

    flag(~np.isfinite(vel[..., 0] + vel[..., 1] + vel[..., 2] + vel[..., 3] + e[..., 0] + e[..., 1]),
         "bad_value")
    if raw.get("correlation") is not None and edit["correlation_min"] > 0:
        flag(_beam_min(raw["correlation"]) < edit["correlation_min"], "correlation")
    if raw.get("percent_good") is not None and edit["pg_min"] > 0:
        pgr = raw["percent_good"]
        pgv = _beam_min(pgr) if cs == "beam" else pgr[..., 0].astype(np.int16) + pgr[..., 3]
        flag(pgv < edit["pg_min"], "percent_good")
    with np.errstate(invalid="ignore"):
        flag(np.abs(e[..., 3]) > edit["error_velocity_max"], "error_velocity")
    bt = np.full(n, np.nan + 1j * np.nan)
    btd = np.full(n, np.nan)
    if raw.get("bt_range") is not None:
        r = raw["bt_range"].astype(float)
        nvalid = np.isfinite(r).sum(axis=1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            rmin = np.nanmin(r, axis=1)
            btd = np.where(nvalid >= min(3, r.shape[1]), np.nanmean(r, axis=1), np.nan)
        if edit["sidelobe"]:
            cut = rmin * np.cos(np.deg2rad(float(attrs.get("beam_angle", 20.0))))
            reach = dist + 0.5 * float(attrs.get("cell_size", 0.0))
            flag(np.isfinite(cut)[:, None] & (reach[None, :] > cut[:, None]), "sidelobe")
    if edit["top_bins"] > 0:
        top = np.zeros(nc, bool)
        top[:int(edit["top_bins"])] = True
        flag(np.broadcast_to(top, (n, nc)), "top_bins")
    # weak profile: too few good bins in the reference layer
    r0, r1 = edit["reference_bins"]
    ref = slice(r0 - 1, min(r1, nc))
    good_ref = (code[:, ref] == 0).sum(axis=1)
    nref = max(ref.stop - ref.start, 1)
    weak = 100.0 * good_ref / nref < edit["weak_profile_percent"]
    flag(weak[:, None] & np.ones((1, nc), bool), "weak_profile")
    U = (e[..., 0] + 1j * e[..., 1]).astype(np.complex64)
    if raw.get("bt_velocity") is not None:
        bv = raw["bt_velocity"].astype(float)
        if bv.shape[1] == 4:
            be = _earth(bv, cs, attrs, gyro_src, raw["pitch"], raw["roll"], align, use_tilts)
            ok = np.isfinite(bv).all(axis=1) & np.isfinite(be[:, :2]).all(axis=1)
            with np.errstate(invalid="ignore"):
                ok &= ~(np.abs(be[:, 3]) > edit["bt_error_velocity_max"])
            bt = np.where(ok, -(be[:, 0] + 1j * be[:, 1]), np.nan + 1j * np.nan)
    return _Batch(utc=raw["utc"], gyro=raw["gyro"], dh=dh, U=U, code=code, bt=bt, bt_depth=btd)


# ---------------------------------------------------------------------------------------------
# ensemble aggregation


def _group_median(x: np.ndarray, g: np.ndarray, pos: np.ndarray, ne: int, m: int) -> np.ndarray:
    """Median over the pings of each ensemble, per bin, ignoring NaN: (ne, nc)."""
    P = np.full((ne, x.shape[1], m), np.inf, np.float32)  # pings last: the sort runs along memory
    P[g, :, pos] = np.where(np.isnan(x), np.inf, x)
    P.sort(axis=-1)
    cnt = np.isfinite(P).sum(axis=-1)
    lo = np.take_along_axis(P, np.maximum((cnt - 1) // 2, 0)[..., None], axis=-1)[..., 0]
    hi = np.take_along_axis(P, np.maximum(cnt // 2, 0)[..., None], axis=-1)[..., 0]
    hi = np.where(cnt % 2 == 1, lo, hi)
    return np.where(cnt > 0, 0.5 * (lo + hi), np.nan)


class _Grow:
    """A cruise-length result array, allocated once for the planned size (and doubled when that
    is exceeded), so that what accumulates over the cruise does not sit in small pieces between
    the per-file temporaries and pin the heap (memory that grows with the cruise)."""

    def __init__(self, capacity: int):
        self.cap = max(int(capacity), 16)
        self.buf = None
        self.n = 0

    def append(self, x) -> None:
        x = np.asarray(x)
        if self.buf is None:
            self.buf = np.empty((max(self.cap, x.shape[0]),) + x.shape[1:], x.dtype)
        need = self.n + x.shape[0]
        if need > self.buf.shape[0]:
            new = np.empty((max(need, 2 * self.buf.shape[0]),) + self.buf.shape[1:], self.buf.dtype)
            new[:self.n] = self.buf[:self.n]
            self.buf = new
        self.buf[self.n:need] = x
        self.n = need

    def get(self, dtype=None) -> np.ndarray:
        if self.buf is None:
            return np.zeros(0, dtype or float)
        return self.buf[:self.n].copy() if self.n < 0.9 * self.buf.shape[0] else self.buf[:self.n]


class _Rows(dict):
    """Per-ensemble rows: a :class:`_Grow` per key, created at the first append."""

    def __init__(self, capacity: int):
        super().__init__()
        self.capacity = capacity

    def __missing__(self, key):
        g = self[key] = _Grow(self.capacity)
        return g


class _Accumulator:
    """Per-ensemble sums of complete ensembles, their positions and the decimated streams."""

    def __init__(self, nc: int, ens_ns: int, mode: str, edit: dict, stream_ns: int, ping_dt: int,
                 max_fix_gap_s: float, n_ens_planned: int = 1024, n_stream_planned: int = 4096):
        self.nc, self.ens_ns, self.mode, self.edit = nc, ens_ns, mode, edit
        self.stream_ns, self.ping_dt, self.max_fix_gap_s = stream_ns, ping_dt, max_fix_gap_s
        self.rows = _Rows(n_ens_planned)
        self.att_t = _Grow(n_stream_planned)
        self.att_g = _Grow(n_stream_planned)
        self.att_dh = _Grow(n_stream_planned)

    def add(self, b: _Batch, k: np.ndarray, fix) -> None:
        """Aggregate the pings of `b` (sorted by time) into their ensembles `k`; `fix` (time,
        lon, lat) covers their positions."""
        if b.utc.size == 0:
            return
        nc = self.nc
        starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        counts = np.diff(np.r_[starts, k.size])
        ne = starts.size
        g = np.repeat(np.arange(ne), counts)
        pos = np.arange(k.size) - starts[g]
        m = int(counts.max())
        # spike test: each bin's deviation from the ping's reference-layer mean, against the
        # ensemble median of that deviation
        acc = b.code == 0
        r0, r1 = self.edit["reference_bins"]
        ref = slice(r0 - 1, min(r1, nc))
        Ua = np.where(acc, b.U, np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            uref = np.nanmean(Ua[:, ref].real, axis=1) + 1j * np.nanmean(Ua[:, ref].imag, axis=1)
            dev = Ua - uref[:, None]
            med_r = _group_median(dev.real, g, pos, ne, m)
            med_i = _group_median(dev.imag, g, pos, ne, m)
        d = np.abs(dev - (med_r[g] + 1j * med_i[g]))
        spike = acc & (d > self.edit["spike_max"])
        code = b.code.copy()
        code[spike] = 1 + EDIT_TESTS.index("spike")
        acc = code == 0
        hasdh = np.isfinite(b.dh)
        if self.mode == "attitude":
            rot = np.where(hasdh, np.exp(1j * np.deg2rad(np.nan_to_num(b.dh))), 1.0)
        else:
            rot = np.ones(k.size, complex)

        def per_ens(x):
            return np.add.reduceat(x, starts, axis=0)

        U0 = np.where(acc, b.U, np.complex64(0))
        w1 = hasdh[:, None] & acc
        S1 = per_ens(np.where(w1, U0 * rot.astype(np.complex64)[:, None], np.complex64(0)))
        S0 = per_ens(np.where(w1, np.complex64(0), U0))
        ngood = per_ens(acc.astype(np.int32))
        btok = np.isfinite(b.bt)
        rb = np.where(btok, b.bt, 0)
        bd = np.isfinite(b.bt_depth) & btok
        nbd = per_ens(bd.astype(float))
        h = np.deg2rad(b.gyro)
        ha = np.deg2rad(b.gyro - np.nan_to_num(b.dh))
        R = self.rows
        t_first, t_last = b.utc[starts], b.utc[starts + counts - 1]
        R["k"].append(k[starts])
        R["t_first"].append(t_first)
        R["t_last"].append(t_last)
        R["n"].append(counts)
        R["S1"].append(S1)
        R["S0"].append(S0)
        R["ngood"].append(ngood)
        R["bt1"].append(per_ens(np.where(hasdh, rb * rot, 0)))
        R["bt0"].append(per_ens(np.where(hasdh, 0, rb)))
        R["nbt"].append(per_ens(btok.astype(float)))
        with np.errstate(invalid="ignore", divide="ignore"):
            R["btd"].append(np.where(nbd > 0, per_ens(np.where(bd, b.bt_depth, 0.0)) / nbd, np.nan))
        R["hsin"].append(per_ens(np.sin(h)))
        R["hcos"].append(per_ens(np.cos(h)))
        R["asin"].append(per_ens(np.where(hasdh, np.sin(ha), 0.0)))
        R["acos"].append(per_ens(np.where(hasdh, np.cos(ha), 0.0)))
        R["natt"].append(per_ens(hasdh.astype(float)))
        R["dhsum"].append(per_ens(np.where(hasdh, b.dh, 0.0)))
        R["codes"].append(np.stack([per_ens((code == j).sum(axis=1)) for j in range(len(EDIT_TESTS) + 1)], axis=1))
        # positions at the last ping, and one ping interval before the first (the start of an
        # ensemble that does not follow its predecessor)
        if fix is not None:
            lo, la = interp_linear(t_last, fix[0], fix[1], fix[2], max_gap_s=self.max_fix_gap_s)
            lo1, la1 = interp_linear(t_first - self.ping_dt, fix[0], fix[1], fix[2], max_gap_s=self.max_fix_gap_s)
        else:
            lo = la = lo1 = la1 = np.full(ne, np.nan)
        R["lon"].append(lo)
        R["lat"].append(la)
        R["lon_first"].append(lo1)
        R["lat_first"].append(la1)
        # the attitude stream kept for the heading stage: per ping (stream_seconds 0) or the
        # means over blocks of stream_seconds within each ensemble with at least half their
        # pings having an accurate heading
        if self.stream_ns <= 0:
            self.att_t.append(b.utc[hasdh])
            self.att_g.append(b.gyro[hasdh])
            self.att_dh.append(b.dh[hasdh])
            return
        sub = (b.utc - k * self.ens_ns) // self.stream_ns
        bs = np.flatnonzero(np.r_[True, (k[1:] != k[:-1]) | (sub[1:] != sub[:-1])])
        nb = np.diff(np.r_[bs, k.size])
        nd = np.add.reduceat(hasdh.astype(np.int64), bs)
        keep = (nd > 0) & (2 * nd >= nb)
        if not keep.any():
            return
        t0 = b.utc[bs]
        dt_sum = np.add.reduceat(np.where(hasdh, b.utc - np.repeat(t0, nb), 0), bs)
        zg = np.add.reduceat(np.where(hasdh, np.exp(1j * h), 0), bs)
        zd = np.add.reduceat(np.where(hasdh, np.exp(1j * np.deg2rad(np.nan_to_num(b.dh))), 0), bs)
        nd, t0, dt_sum, zg, zd = nd[keep], t0[keep], dt_sum[keep], zg[keep], zd[keep]
        self.att_t.append(t0 + np.rint(dt_sum / nd).astype(np.int64))
        self.att_g.append(np.rad2deg(np.angle(zg)) % 360.0)
        self.att_dh.append(np.rad2deg(np.angle(zd)))

    def result(self) -> dict | None:
        if "k" not in self.rows or self.rows["k"].n == 0:
            return None
        out = {key: g.get() for key, g in self.rows.items()}
        for name in ("att_t", "att_g", "att_dh"):
            out[name] = getattr(self, name).get(np.int64 if name == "att_t" else float)
        self.rows = _Rows(0)
        return out


# ---------------------------------------------------------------------------------------------
# one chunk of the cruise: a time range, its ENR files and the logs of that window


def _decimated_fixes(fix, own: tuple[int, int], stream_ns: int):
    """The fixes of the owned range [a, b): all, or the first of each `stream_ns` interval."""
    t = fix[0]
    keep = (t >= own[0]) & (t < own[1])
    if stream_ns > 0 and t.size:
        bin_ = t // stream_ns
        keep &= np.r_[True, bin_[1:] != bin_[:-1]]
    return t[keep], fix[1][keep], fix[2][keep]


def _average_chunk(files: list[_PD0Span], own_files: list[bool], logs: list[_LogSpan],
                   lo: int, hi: int, p: dict) -> dict:
    """Average the pings with UTC in [lo, hi) (ns) of `files` (sorted by clock), reading the logs
    of that window as the pings advance. Returns the per-ensemble rows and what the whole-cruise
    step (:func:`_finish`) needs; `own_files` marks the files whose counts this chunk reports (a
    file read by two chunks is counted once)."""
    ens_ns = int(round(float(p["ensemble_seconds"]) * _NS))
    ping_dt = int(p["ping_dt"])
    stream_ns = int(round(float(p["stream_seconds"]) * _NS))
    gap_att = float(p["attitude_max_gap_s"])
    # the logs must reach this far beyond the pings (fix interpolation, the ensemble start one
    # ping interval before its first ping, HDT and attitude brackets)
    pad = int((max(float(p["max_fix_gap_s"]), gap_att, 5.0) + 60.0) * _NS) + 2 * ping_dt
    pool = None
    if int(p.get("log_workers", 1)) > 1:
        import multiprocessing
        import threading
        from concurrent.futures import ProcessPoolExecutor
        # fork (cheap: the workers share the imported modules) unless this process runs other
        # threads (notebook kernels, progress bars), which a fork must not copy mid-operation
        ctx = "fork" if threading.active_count() == 1 and os.name == "posix" else "forkserver"
        if ctx not in multiprocessing.get_all_start_methods():
            ctx = "spawn"
        pool = ProcessPoolExecutor(max_workers=int(p["log_workers"]), mp_context=multiprocessing.get_context(ctx))
    win = _LogWindow(logs, pool)
    # planned sizes of the cruise-length results (allocated once)
    span_ns = min(max((max(f.pc1 for f in files) - min(f.pc0 for f in files)) if files else 0, 0),
                  400 * 86400 * _NS)
    n_ens_planned = int(span_ns // ens_ns) + 2 * len(files) + 8
    step_ns = stream_ns if stream_ns > 0 else max(ping_dt, _NS)
    n_stream_planned = int(span_ns // step_ns) + n_ens_planned
    fixes_out = [_Grow(n_stream_planned) for _ in range(3)]
    bar = p.get("bar")
    ref_attrs = edit = acc = dist = None
    align = 0.0
    carry: list[_Batch] = []
    carry_k: list[np.ndarray] = []
    last_utc = lo - 1 if lo > -_WIDE else _NAT
    stats = dict(n_pings_read=0, n_duplicate_pings=0, n_no_clock_pings=0, n_damaged_pings=0,
                 n_leader_heading_pings=0, n_pings_used=0)
    att_counts = {"attitude_samples": 0, "attitude_qc_rejected": 0, "attitude_zero": 0,
                  "attitude_despiked": 0, "attitude_no_gyro": 0}
    gaps: list[tuple[int, int]] = []
    thr = int((p["gap_warn_s"] if p["gap_warn_s"] is not None else max(60.0, 10.0 * ping_dt / 1e9)) * _NS)
    clock_notes: set[str] = set()
    pos_notes: set[str] = set()
    td_values: list[float] = []
    nav_buf: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    has_bt = used_hdt = False
    first_utc = _NAT
    own_lo = lo
    cur_fix = None

    def flush(final: bool) -> None:
        nonlocal carry, carry_k
        if not carry:
            return
        b = _Batch.cat(carry)
        k = np.concatenate(carry_k)
        carry, carry_k = [], []
        if final:
            acc.add(b, k, cur_fix)
            return
        done = k < k[-1]
        if done.any():
            acc.add(b.take(done), k[done], cur_fix)
        rest = ~done
        carry, carry_k = [b.take(rest)], [k[rest]]

    try:
        for j, (span, mine) in enumerate(zip(files, own_files)):
            path = span.path
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", CruiseQualityWarning)
                profiles = read_pd0_profiles(path)
            for w in caught:
                if not issubclass(w.category, CruiseQualityWarning):
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            if len(profiles) == 1:
                ds = profiles[0]
            else:
                ping = p["ping"]
                cands = [d for d in profiles.values() if ping and instrument_name(d.attrs).endswith(ping)]
                if not cands:
                    raise PD0ProfileError(f"{path} holds {len(profiles)} profiles; pass ping='nb' or 'bb'")
                ds = cands[0]
            if mine:
                stats["n_damaged_pings"] += int(ds.attrs.get("n_bad_ensembles", 0))
            if ref_attrs is None:
                ref_attrs = dict(ds.attrs)
                edit = edit_defaults(ref_attrs)
                edit.update(pg_min=float(p["pg_min"]), sidelobe=bool(p["sidelobe"]), top_bins=int(p["top_bins"]),
                            weak_profile_percent=float(p["weak_profile_percent"]),
                            reference_bins=tuple(int(x) for x in p["reference_bins"]),
                            spike_max=float(p["spike_max"]), bt_error_velocity_max=float(p["bt_error_velocity_max"]))
                if p["correlation_min"] is not None:
                    edit["correlation_min"] = float(p["correlation_min"])
                if p["error_velocity_max"] is not None:
                    edit["error_velocity_max"] = float(p["error_velocity_max"])
                dist = ds["cell_distance"].values.astype(float)
                align = float(ref_attrs.get("heading_alignment", 0.0)) if p["alignment"] is None else float(p["alignment"])
                acc = _Accumulator(ds.sizes["depth_cell"], ens_ns, p["heading"], edit, stream_ns, ping_dt,
                                   float(p["max_fix_gap_s"]), n_ens_planned, n_stream_planned)
            else:
                diff = [k for k in _CONFIG_KEYS if ds.attrs.get(k) != ref_attrs.get(k)]
                if diff:
                    raise PingAverageError(
                        f"{path} differs from {ref_attrs.get('source_file')} in "
                        + ", ".join(f"{k} ({ds.attrs.get(k)!r} vs {ref_attrs.get(k)!r})" for k in diff)
                        + "; average files of one configuration together")
            n = ds.sizes["time"]
            if mine:
                stats["n_pings_read"] += n
                if "transducer_depth" in ds:
                    td = ds["transducer_depth"].values.astype(float)
                    td = td[np.isfinite(td)]
                    if td.size:
                        td_values.append(float(np.median(td)))
            # UTC of each ping
            pc = (ds["rtc_time"] if "rtc_time" in ds else ds["time"]).values.astype("datetime64[ns]").astype(np.int64)
            en = ds["ensemble_number"].values.astype(np.int64) if "ensemble_number" in ds else np.zeros(n, np.int64)
            offset = navigation_clock_offset(ds)
            if np.isfinite(offset).any():
                clock_notes.add("navigation block")
            if np.isnan(offset).any() and n:
                good_pc = pc[pc != _NAT]
                win.ensure_ens(int(en.min()), int(en.max()), int(good_pc.min()) if good_pc.size else -_WIDE,
                               int(good_pc.max()) if good_pc.size else _WIDE)
                padcp = win.streams().get("padcp")
                if padcp is not None and padcp[0].size:
                    i = np.clip(np.searchsorted(padcp[0], en), 0, padcp[0].size - 1)
                    hit = padcp[0][i] == en
                    fill = np.where(hit, padcp[1][i], np.nan)
                    took = np.isnan(offset) & np.isfinite(fill)
                    if took.any():
                        offset = np.where(took, fill, offset)
                        clock_notes.add("$PADCP tags")
            if np.isnan(offset).any() and p["pc_clock_offset"] is not None:
                offset = np.where(np.isnan(offset), float(p["pc_clock_offset"]), offset)
                clock_notes.add("pc_clock_offset argument")
            if np.isnan(offset).any():
                known = np.isfinite(offset)
                if known.any():
                    offset = np.interp(np.arange(n), np.flatnonzero(known), offset[known])
                    clock_notes.add("interpolated between known offsets")
                else:
                    offset = np.zeros(n)
                    clock_notes.add("none known: PC clock taken as UTC")
            utc = np.where(pc == _NAT, _NAT, pc - np.rint(offset * 1e9).astype(np.int64))
            if mine:
                stats["n_no_clock_pings"] += int((utc == _NAT).sum())
            inside = (utc != _NAT) & (utc >= lo) & (utc < hi)
            t_in = utc[inside]
            if t_in.size:
                t_lo, t_hi = int(t_in.min()), int(t_in.max())
                win.ensure_time(t_lo - pad, t_hi + pad)
            if j + 1 < len(files):
                nx = files[j + 1]
                o_est = float(np.nanmedian(offset)) if n else 0.0
                win.prefetch(nx.pc0 - int(o_est * _NS) - pad, nx.pc1 - int(o_est * _NS) + pad, nx.e0, nx.e1)
            if "nav_lat_last" in ds:
                nl = ds["nav_lat_last"].values.astype(float)
                no = ds["nav_lon_last"].values.astype(float)
                tl = ds["nav_time_last"].values.astype("datetime64[ns]").astype(np.int64)
                okn = np.isfinite(nl) & np.isfinite(no) & (tl != _NAT) & ~((nl == 0) & (no == 0))
                nav_buf.append((tl[okn], no[okn], nl[okn]))
            vel = ds["velocity"].transpose("time", "depth_cell", "beam").values
            corr = ds["correlation"].transpose("time", "depth_cell", "beam").values if "correlation" in ds else None
            pgr = ds["percent_good"].transpose("time", "depth_cell", "beam").values if "percent_good" in ds else None
            has_bt = has_bt or "bt_velocity" in ds
            btv = ds["bt_velocity"].transpose("time", "beam").values if "bt_velocity" in ds else None
            btr = ds["bt_range"].transpose("time", "beam").values if "bt_range" in ds else None
            hdg_leader = ds["heading"].values.astype(float)
            pitch = ds["pitch"].values.astype(float) if "pitch" in ds else np.zeros(n)
            roll = ds["roll"].values.astype(float) if "roll" in ds else np.zeros(n)
            attrs = dict(ds.attrs)
            del ds, profiles
            # the streams of the window
            st = win.streams()
            if p["gyro"] == "hdt" and "hdt" not in st and t_in.size:
                raise PingAverageError(f"gyro='hdt' but the NMEA logs given have no HDT sentences "
                                       f"for the pings of {path}")
            use_hdt = "hdt" in st and p["gyro"] in ("auto", "hdt")
            used_hdt |= use_hdt and bool(t_in.size)
            if "fix" in st:
                cur_fix = st["fix"]
                pos_notes.add("NMEA GGA fixes interpolated to time and time_start")
            elif nav_buf:
                ft = np.concatenate([f[0] for f in nav_buf])
                fo = np.argsort(ft, kind="stable")
                ft = ft[fo]
                u = np.r_[True, ft[1:] != ft[:-1]]
                cur_fix = (ft[u], unwrap_lon(np.concatenate([f[1] for f in nav_buf])[fo][u]),
                           np.concatenate([f[2] for f in nav_buf])[fo][u])
                pos_notes.add("navigation-block last fixes interpolated to time and time_start")
            else:
                cur_fix = None
            own_hi = max(int(t_in.max()) + 1, own_lo) if t_in.size else own_lo
            if t_in.size:
                att_t, att_dh, att_ref, cnt = win.despiked(t_lo, t_hi, (own_lo, own_hi),
                                                           p["attitude_despike_window"],
                                                           p["attitude_despike_tol_deg"], gap_att)
            else:
                att_t, att_dh, att_ref, cnt = np.zeros(0, np.int64), np.zeros(0), 0.0, {}
            for key, v in cnt.items():
                att_counts[key] += v
            if cur_fix is not None:
                for g, x in zip(fixes_out, _decimated_fixes(cur_fix, (own_lo, own_hi), stream_ns)):
                    g.append(x)
            own_lo = own_hi
            for a in range(0, n, int(p["chunk_pings"])):
                s = slice(a, min(n, a + int(p["chunk_pings"])))
                t = utc[s]
                o = np.argsort(t, kind="stable")
                t = t[o]
                keep = inside[s][o]
                newer = t > last_utc
                dup = np.zeros(t.size, bool)
                dup[1:] = t[1:] == t[:-1]
                stats["n_duplicate_pings"] += int((keep & (~newer | dup)).sum())
                keep &= newer & ~dup
                idx = np.arange(n)[s][o][keep]
                t = t[keep]
                if t.size == 0:
                    continue
                if first_utc == _NAT:
                    first_utc = int(t[0])
                if last_utc != _NAT and last_utc >= lo:
                    steps = np.diff(np.r_[last_utc, t])
                    big = np.flatnonzero(steps > thr)
                    prev = np.r_[last_utc, t[:-1]]
                    gaps.extend((int(prev[i]), int(t[i])) for i in big)
                else:
                    steps = np.diff(t)
                    big = np.flatnonzero(steps > thr)
                    gaps.extend((int(t[i]), int(t[i + 1])) for i in big)
                last_utc = int(t[-1])
                hl = hdg_leader[idx]
                if use_hdt:
                    g = interp_circular_deg(t, st["hdt"][0], st["hdt"][1], max_gap_s=5.0)
                    miss = ~np.isfinite(g)
                    stats["n_leader_heading_pings"] += int(miss.sum())
                    g = np.where(miss, hl, g) % 360.0
                else:
                    g = hl % 360.0
                    stats["n_leader_heading_pings"] += int(t.size)
                dh = _dh_at(t, att_t, att_dh, att_ref, gap_att)
                raw = {"velocity": vel[idx], "correlation": None if corr is None else corr[idx],
                       "percent_good": None if pgr is None else pgr[idx],
                       "bt_velocity": None if btv is None else btv[idx],
                       "bt_range": None if btr is None else btr[idx],
                       "pitch": pitch[idx], "roll": roll[idx], "utc": t, "gyro": g}
                b = _process(raw, attrs, edit, dist, align, bool(p["use_tilts"]), g, dh)
                stats["n_pings_used"] += int(t.size)
                carry.append(b)
                carry_k.append(t // ens_ns)
                flush(final=False)
            del vel, corr, pgr, btv, btr
            # what the pings have passed: keep what the carried ensemble and the next file's
            # first pings can still reach
            keep_from = (int(carry[0].utc[0]) if carry else (last_utc if last_utc != _NAT else lo)) - pad
            win.release(keep_from)
            if nav_buf:
                nav_buf = [(f[0][f[0] >= keep_from], f[1][f[0] >= keep_from], f[2][f[0] >= keep_from])
                           for f in nav_buf]
            if bar is not None:
                bar.update(path.stat().st_size)
        flush(final=True)
        # the attitude samples after the last ping, up to the end of the chunk
        for key, v in win.counts(own_lo, hi).items():
            att_counts[key] += v
        if cur_fix is not None:
            for g, x in zip(fixes_out, _decimated_fixes(cur_fix, (own_lo, hi), stream_ns)):
                g.append(x)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    R = acc.result() if acc is not None else None
    fixes = tuple(g.get(dt) for g, dt in zip(fixes_out, (np.int64, float, float))) if fixes_out[0].n else None
    return {"R": R, "ref_attrs": ref_attrs, "edit": edit, "dist": dist, "align": align,
            "nc": None if acc is None else acc.nc, "stats": stats, "att_counts": att_counts,
            "gaps": gaps, "first_utc": first_utc, "last_utc": last_utc if last_utc >= lo else _NAT,
            "clock_notes": clock_notes, "pos_notes": pos_notes, "td_values": td_values,
            "has_bt": has_bt, "used_hdt": used_hdt, "bad_logs": dict(win.bad), "fixes": fixes,
            "n_log_reads": win.n_reads}




# ---------------------------------------------------------------------------------------------
# the whole cruise: chunk plan and the Dataset


def _use_progress(progress: bool | None) -> bool:
    if progress is not None:
        return bool(progress)
    if "ipykernel" in sys.modules:
        return True
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


_CONFIG_KEYS = ("n_cells", "cell_size", "n_beams", "coordinate_system", "frequency", "beam_angle")


def _chunks(spans: list[_PD0Span], n_chunks: int, ens_ns: int, margin_ns: int):
    """Split the files (sorted by clock) into `n_chunks` runs of consecutive files; each chunk is
    the UTC range from an ensemble boundary at (or before) its first file's first clock to the
    next chunk's, with the files whose clock span, widened by `margin_ns` for the PC clock
    offset, overlaps it (the neighbours' are read but not counted)."""
    n_chunks = max(1, min(int(n_chunks), len(spans)))
    edges = np.linspace(0, len(spans), n_chunks + 1).round().astype(int)
    starts = [int(edges[i]) for i in range(n_chunks)]
    bounds = [-_WIDE] + [(spans[s].pc0 // ens_ns) * ens_ns for s in starts[1:]] + [_WIDE]
    out = []
    for c in range(n_chunks):
        lo, hi = bounds[c], bounds[c + 1]
        own = set(range(int(edges[c]), int(edges[c + 1])))
        sel = [i for i, s in enumerate(spans)
               if i in own or (s.pc1 + margin_ns >= lo and s.pc0 - margin_ns < hi)]
        out.append(([spans[i] for i in sel], [i in own for i in sel], lo, hi))
    return out


def _finish(parts: list[dict], *, order: list[Path], nmea_paths: list[Path], ensemble_seconds: float,
            heading: str, attitude_min_fraction: float, heading_params: dict | None, ping_dt: int,
            gap_warn_s: float | None, transducer_depth: float | None, cruise_id: str | None,
            instrument: str | None, ping: str | None, attitude_max_gap_s: float,
            attitude_despike_window: int, attitude_despike_tol_deg: float, stream_seconds: float,
            n_chunks: int) -> xr.Dataset:
    """The cruise Dataset from the chunks' results (in time order)."""
    got = [q for q in parts if q["ref_attrs"] is not None]
    if not got:
        raise PingAverageError("no PD0 file could be read")
    ref_attrs = got[0]["ref_attrs"]
    for q in got[1:]:
        diff = [k for k in _CONFIG_KEYS if q["ref_attrs"].get(k) != ref_attrs.get(k)]
        if diff:
            raise PingAverageError(
                f"{q['ref_attrs'].get('source_file')} differs from {ref_attrs.get('source_file')} in "
                + ", ".join(f"{k} ({q['ref_attrs'].get(k)!r} vs {ref_attrs.get(k)!r})" for k in diff)
                + "; average files of one configuration together")
    edit, dist, align, nc = got[0]["edit"], got[0]["dist"], got[0]["align"], got[0]["nc"]
    rows = [q["R"] for q in parts if q["R"] is not None]
    if not rows:
        raise PingAverageError("no pings left to average (all files empty, duplicated or "
                               "without a valid clock)")
    if len(rows) == 1:
        R = rows[0]
    else:  # joined key by key, each chunk's copy dropped at once
        R = {}
        for key in list(rows[0]):
            R[key] = np.concatenate([r.pop(key) for r in rows])
    del rows
    for q in parts:
        q["R"] = None
    stats = {key: sum(q["stats"][key] for q in parts) for key in parts[0]["stats"]}
    att_counts = {key: sum(q["att_counts"][key] for q in parts) for key in parts[0]["att_counts"]}
    bad_logs: dict[str, int] = {}
    for q in parts:
        bad_logs.update(q["bad_logs"])
    n_bad_log = int(sum(bad_logs.values()))
    clock_notes = set().union(*(q["clock_notes"] for q in parts))
    pos_notes = set().union(*(q["pos_notes"] for q in parts))
    td_values = [v for q in parts for v in q["td_values"]]
    has_bt = any(q["has_bt"] for q in parts)
    used_hdt = any(q["used_hdt"] for q in parts)
    thr = (gap_warn_s if gap_warn_s is not None else max(60.0, 10.0 * ping_dt / 1e9)) * _NS
    gaps = []
    prev_last = _NAT
    for q in parts:
        if q["first_utc"] == _NAT:
            continue
        if prev_last != _NAT and q["first_utc"] - prev_last > thr:
            gaps.append((prev_last, q["first_utc"]))
        gaps.extend(q["gaps"])
        prev_last = q["last_utc"]
    # the same ensemble split over two chunks cannot happen: chunk bounds are ensemble bounds
    if np.any(np.diff(R["k"]) <= 0):
        raise AssertionError("ensembles out of order across chunks")  # pragma: no cover

    # ------------------------------------------------------------------ warnings on the input
    if stats["n_damaged_pings"]:
        warnings.warn(f"{stats['n_damaged_pings']} damaged pings (bad checksum, truncated, bad "
                      "header) dropped by the PD0 reader", CruiseQualityWarning, stacklevel=3)
    if n_bad_log:
        warnings.warn(f"{n_bad_log} damaged NMEA log line(s) (bad checksum or malformed) dropped",
                      CruiseQualityWarning, stacklevel=3)
    if stats["n_duplicate_pings"]:
        warnings.warn(f"{stats['n_duplicate_pings']} pings at or before an earlier ping's time "
                      "(duplicated across file boundaries) dropped", CruiseQualityWarning, stacklevel=3)
    if stats["n_no_clock_pings"]:
        warnings.warn(f"{stats['n_no_clock_pings']} pings without a valid PC clock dropped",
                      CruiseQualityWarning, stacklevel=3)
    if "none known: PC clock taken as UTC" in clock_notes:
        warnings.warn("no PC clock offset from UTC for some pings (no navigation block, no $PADCP "
                      "tag, no pc_clock_offset): the PC clock is taken as UTC there",
                      CruiseQualityWarning, stacklevel=3)
    if gaps:
        desc = "; ".join(f"{np.datetime64(a, 'ns').astype('datetime64[s]')} to "
                         f"{np.datetime64(b, 'ns').astype('datetime64[s]')} ({(b - a) / 1e9:.0f} s)"
                         for a, b in gaps[:5])
        more = f" and {len(gaps) - 5} more" if len(gaps) > 5 else ""
        warnings.warn(f"{len(gaps)} time gap(s) between pings (a missing ENR file?): {desc}{more}",
                      CruiseQualityWarning, stacklevel=3)

    # ------------------------------------------------------------------ ensembles
    k, n_p = R["k"], R["n"]
    t_end = R["t_last"]
    contiguous = np.r_[False, k[1:] == k[:-1] + 1]
    t_start = np.where(contiguous, np.r_[0, t_end[:-1]], R["t_first"] - ping_dt)
    ne = k.size
    ngood = R["ngood"]
    heading_mean = np.rad2deg(np.arctan2(R["hsin"], R["hcos"])) % 360.0
    natt = R["natt"]
    frac = natt / n_p
    with np.errstate(invalid="ignore", divide="ignore"):
        h_att = np.rad2deg(np.arctan2(R["asin"], R["acos"])) % 360.0
        ping_dh = np.where(natt > 0, R["dhsum"] / natt, np.nan)
    h_att = np.where(frac >= attitude_min_fraction, h_att, np.nan)

    # navigation: per-ensemble positions (each chunk's window unwraps its own longitudes, so
    # the cruise is unwrapped again here)
    lon = unwrap_lon(R["lon"])
    lat = R["lat"]
    both = np.isfinite(lon) & np.isfinite(R["lon_first"])
    lon_first = R["lon_first"] + np.where(both, 360.0 * np.round((np.where(both, lon, 0.0)
                                                                  - np.where(both, R["lon_first"], 0.0)) / 360.0), 0.0)
    lon_s = np.where(contiguous, np.r_[np.nan, lon[:-1]], lon_first)
    lat_s = np.where(contiguous, np.r_[np.nan, lat[:-1]], R["lat_first"])
    fx = [q["fixes"] for q in parts if q["fixes"] is not None and q["fixes"][0].size]
    fix = None
    if fx:
        ft = np.concatenate([f[0] for f in fx])
        fo = np.argsort(ft, kind="stable")
        ft = ft[fo]
        u = np.r_[True, ft[1:] != ft[:-1]]
        flon = unwrap_lon(np.concatenate([f[1] for f in fx])[fo][u])
        flat = np.concatenate([f[2] for f in fx])[fo][u]
        ft = ft[u]
        good = np.isfinite(lon)
        if good.any():  # the same branch of the unwrapping as the ensemble positions
            i = int(np.flatnonzero(good)[0])
            ref = np.interp(t_end[i] / 1e9, ft / 1e9, flon)
            flon = flon + 360.0 * np.round((lon[i] - ref) / 360.0)
        fix = (ft, flon, flat)
    pos_desc = "; ".join(sorted(pos_notes)) if pos_notes else "none"
    if not np.isfinite(lon).any():
        pos_desc = "none"

    data = {
        "time_start": ("time", t_start.astype("datetime64[ns]"), cf_attrs(None, "start time of ensemble (UTC)")),
        "heading": ("time", heading_mean, cf_attrs(
            "degree", "gyro heading, ensemble circular mean, clockwise from true north",
            "platform_orientation", comment="circular mean of the pings' gyro headings")),
        "heading_attitude": ("time", h_att, cf_attrs(
            "degree", "GPS-attitude heading, ensemble circular mean, clockwise from true north",
            "platform_orientation", comment=f"circular mean over the pings with an accurate heading; "
                                            f"NaN where fewer than {attitude_min_fraction:.0%} have one")),
        "heading_attitude_fraction": ("time", frac, cf_attrs("1", "fraction of pings with an accurate heading")),
        "ping_dh": ("time", ping_dh, cf_attrs("degree", "mean per-ping heading correction dh = gyro - accurate heading over the pings that have one")),
        "n_pings": ("time", n_p.astype(np.int32), cf_attrs("1", "pings in the ensemble")),
        "n_bt_pings": ("time", R["nbt"].astype(np.int32), cf_attrs("1", "accepted bottom-track pings in the ensemble")),
        "n_accepted": ("time", R["codes"][:, 0].astype(np.int32), cf_attrs("1", "accepted ping-bins in the ensemble")),
    }
    for j, name in enumerate(EDIT_TESTS):
        data[f"n_rejected_{name}"] = ("time", R["codes"][:, j + 1].astype(np.int32), cf_attrs(
            "1", f"ping-bins rejected by the {name.replace('_', ' ')} test (first failing test)"))
    depth_td = float(transducer_depth) if transducer_depth is not None else (
        float(np.median(td_values)) if td_values else 0.0)
    coords = {
        "time": ("time", t_end.astype("datetime64[ns]"), cf_attrs(None, "end time of ensemble (UTC)", "time")),
        "depth_cell": ("depth_cell", np.arange(1, nc + 1, dtype=np.int32), cf_attrs("1", "depth cell (bin) number, 1-based")),
    }
    data["depth"] = ("depth_cell", depth_td + dist, cf_attrs("m", "depth of bin centre, positive down", "depth", positive="down"))
    for name, vals, long in (("lon", lon, "longitude at ensemble end (unwrapped)"),
                             ("lat", lat, "latitude at ensemble end"),
                             ("lon_start", lon_s, "longitude at ensemble start (unwrapped)"),
                             ("lat_start", lat_s, "latitude at ensemble start")):
        unit, std = ("degrees_east", "longitude") if name.startswith("lon") else ("degrees_north", "latitude")
        data[name] = ("time", vals, cf_attrs(unit, long, std))
    fix_note = ("every fix" if stream_seconds <= 0 else
                f"the first fix of every {stream_seconds:g} s (stream_seconds); lon/lat at time and "
                "time_start are interpolated from all fixes")
    if fix is not None:
        coords["fix_time"] = ("fix_time", fix[0].astype("datetime64[ns]"), cf_attrs(
            None, "time of GPS fix (UTC)", "time", comment=fix_note))
        data["fix_lon"] = ("fix_time", fix[1], cf_attrs("degrees_east", "longitude of GPS fix (unwrapped)", "longitude"))
        data["fix_lat"] = ("fix_time", fix[2], cf_attrs("degrees_north", "latitude of GPS fix", "latitude"))
    at_t = R["att_t"]
    if at_t.size:
        at_g, at_dh = R["att_g"], R["att_dh"]
        level = ("at each ping with a valid dh" if stream_seconds <= 0 else
                 f"mean over blocks of {stream_seconds:g} s of the pings of an ensemble, where at least "
                 "half the block's pings have a valid dh (stream_seconds)")
        coords["attitude_time"] = ("attitude_time", at_t.astype("datetime64[ns]"), cf_attrs(None, "time of heading sample (UTC)", "time"))
        data["attitude_heading"] = ("attitude_time", (at_g - at_dh) % 360.0, cf_attrs(
            "degree", "GPS-attitude heading at the ping, clockwise from true north", "platform_orientation",
            comment="QC-passing, despiked attitude dh interpolated to the ping time, subtracted from "
                    f"the ping's gyro heading; {level}"))
        data["attitude_gyro_heading"] = ("attitude_time", at_g, cf_attrs(
            "degree", "gyro heading of the ping, clockwise from true north", "platform_orientation"))
    first_year = int(t_end[0].astype("datetime64[ns]").astype("datetime64[Y]").astype(int) + 1970)
    name = instrument or instrument_name(ref_attrs, ping)
    sources = [str(pth) for pth in order + list(nmea_paths)]
    attrs = {
        "title": f"ping-averaged cruise {cruise_id or order[0].stem}",
        "cruise_id": cruise_id or order[0].stem,
        "instrument": name,
        "yearbase": first_year,
        "ensemble_seconds": float(ensemble_seconds),
        "transducer_depth_m": depth_td,
        "source": ", ".join(sources),
        "source_program": "VmDas (single pings)",
        "heading_correction_level": "ping" if heading == "attitude" else "ensemble",
        "gyro_source": "NMEA HDT interpolated to the pings" if used_hdt else "variable leader heading",
        "position_source": pos_desc,
        "pc_clock_offset_source": "; ".join(sorted(clock_notes)),
        "instrument_coordinate_system": str(ref_attrs.get("coordinate_system")),
        "heading_alignment_ea": align,
        "ping_interval_s": float(ping_dt / 1e9),
        "n_gaps": len(gaps),
        "n_bad_log_lines": int(n_bad_log),
        "stream_seconds": float(stream_seconds),
        "n_chunks": int(n_chunks),
        "n_log_reads": int(sum(q["n_log_reads"] for q in parts)),
        "Conventions": CONVENTIONS,
        "adcpkit_version": __version__,
    }
    attrs.update({k2: int(v) for k2, v in stats.items()})
    attrs.update({k2: int(v) for k2, v in att_counts.items()})
    for k2, v in edit.items():
        attrs[f"ping_edit_{k2}"] = list(v) if isinstance(v, tuple) else (int(v) if isinstance(v, bool) else v)
    attrs.update(ping_edit_attitude_max_gap_s=float(attitude_max_gap_s),
                 ping_edit_attitude_despike_window=int(attitude_despike_window),
                 ping_edit_attitude_despike_tol_deg=float(attitude_despike_tol_deg))

    # the heading stage on the kept attitude stream, then the stored velocities
    prov = xr.Dataset({kk: xr.Variable(*vv) for kk, vv in data.items()},
                      coords={kk: xr.Variable(*vv) for kk, vv in coords.items()})
    prov.attrs = attrs
    dh_k = np.zeros(ne)
    src = np.full(ne, heading_stage.SOURCE_NONE, np.int8)
    if at_t.size:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                hc = heading_stage.heading_correction(with_dday(prov), **(heading_params or {}))
            dh_k = np.where(np.isfinite(hc.dh.values), hc.dh.values, 0.0)
            src = hc.source.values.astype(np.int8)
        except InsufficientDataError:
            pass
    else:
        warnings.warn("no accurate heading at any ping (no attitude sentences with HDT in the logs, or "
                      "none passed QC): the ensembles are gyro-only", CruiseQualityWarning, stacklevel=3)
    del prov
    # u, v in blocks of ensembles (no cruise-length complex temporaries)
    u = np.empty((ne, nc), np.float32)
    v = np.empty((ne, nc), np.float32)
    rot_k = np.exp(-1j * np.deg2rad(dh_k)) if heading == "attitude" else np.ones(ne, complex)
    with np.errstate(invalid="ignore", divide="ignore"):
        for a in range(0, ne, 2048):
            s = slice(a, min(ne, a + 2048))
            W = rot_k[s, None] * R["S1"][s].astype(complex) + R["S0"][s]
            W = np.where(ngood[s] > 0, W / ngood[s], np.nan + 1j * np.nan)
            u[s], v[s] = W.real, W.imag
        Wb = rot_k * R["bt1"] + R["bt0"]
        bt_mean = np.where(R["nbt"] > 0, Wb / R["nbt"], np.nan + 1j * np.nan)
    del R["S1"], R["S0"]
    data["u"] = (("time", "depth_cell"), u, cf_attrs(
        "m s-1", "eastward water velocity relative to the ship (gyro heading)",
        comment="mean of the accepted pings; with heading_correction_level 'ping' each ping was rotated "
                "by its own dh and the ensemble by -ping_dh_reference (see adcpkit.stages.pings)"))
    data["v"] = (("time", "depth_cell"), v, cf_attrs(
        "m s-1", "northward water velocity relative to the ship (gyro heading)"))
    data["pg"] = (("time", "depth_cell"), np.round(100.0 * ngood / n_p[:, None]).astype(np.int8),
                  cf_attrs("percent", "percent good pings", comment="accepted pings / pings in the ensemble"))
    if has_bt:
        data["bt_u"] = ("time", bt_mean.real, cf_attrs("m s-1", "eastward ship velocity over ground from bottom track"))
        data["bt_v"] = ("time", bt_mean.imag, cf_attrs("m s-1", "northward ship velocity over ground from bottom track"))
        data["bt_depth"] = ("time", np.where(R["nbt"] > 0, R["btd"], np.nan), cf_attrs(
            "m", "water depth from bottom track, below transducer", "sea_floor_depth_below_sea_surface"))
    data["ping_dh_reference"] = ("time", dh_k, cf_attrs(
        "degree", "heading-stage dh per ensemble that the stored u, v are referred to"))
    data["ping_dh_source"] = ("time", src, cf_attrs(
        "1", "source of ping_dh_reference", flag_values=np.array([-1, 0, 1, 2], np.int8),
        flag_meanings="none attitude interpolated model"))
    ds = xr.Dataset({kk: xr.Variable(*vv) for kk, vv in data.items()},
                    coords={kk: xr.Variable(*vv) for kk, vv in coords.items()})
    ds.attrs = attrs
    ds = with_dday(with_cf_attrs(ds))
    ds = append_history(ds, f"adcpkit.stages.pings.average_pings({len(order)} PD0 file(s), {len(nmea_paths)} "
                            f"log(s), ensemble_seconds={float(ensemble_seconds)!r}, heading={heading!r}, "
                            f"stream_seconds={float(stream_seconds)!r}, chunks={int(n_chunks)})")
    if not np.isfinite(lon).any():
        warnings.warn("no navigation: no GGA fixes in the logs and no navigation block in the PD0 "
                      "files, so lon/lat are NaN; water track and bottom track need positions "
                      "(give the .N1R logs); the Dataset does not pass check_cruise until then",
                      CruiseQualityWarning, stacklevel=3)
        return ds
    return check_cruise(ds)


def average_pings(*paths: str | os.PathLike, ensemble_seconds: float = 300.0,
                  heading: Literal["attitude", "gyro"] = "attitude",
                  gyro: Literal["auto", "hdt", "leader"] = "auto",
                  ping: Literal["nb", "bb"] | None = None,
                  alignment: float | None = None, use_tilts: bool = True,
                  transducer_depth: float | None = None, pc_clock_offset: float | None = None,
                  correlation_min: float | None = None, pg_min: float = EDIT_DEFAULTS["pg_min"],
                  error_velocity_max: float | None = None,
                  sidelobe: bool = EDIT_DEFAULTS["sidelobe"], top_bins: int = EDIT_DEFAULTS["top_bins"],
                  weak_profile_percent: float = EDIT_DEFAULTS["weak_profile_percent"],
                  reference_bins: tuple[int, int] = EDIT_DEFAULTS["reference_bins"],
                  spike_max: float = EDIT_DEFAULTS["spike_max"],
                  bt_error_velocity_max: float = EDIT_DEFAULTS["bt_error_velocity_max"],
                  attitude_max_gap_s: float = 5.0, attitude_despike_window: int = 301,
                  attitude_despike_tol_deg: float = 1.0, attitude_min_fraction: float = 0.5,
                  heading_params: dict | None = None, max_fix_gap_s: float = 360.0,
                  gap_warn_s: float | None = None, chunk_pings: int = 20000,
                  stream_seconds: float = 10.0, log_workers: int | None = None, workers: int = 1,
                  scheduler: str | None = None, n_chunks: int | None = None,
                  clock_margin_s: float = 600.0, progress: bool | None = None,
                  cruise_id: str | None = None, instrument: str | None = None) -> xr.Dataset:
    """Average raw pings (VmDas ENR and its N1R/N2R logs) to a cruise Dataset of ensembles.

    Parameters
    ----------
    *paths : str or path-like
        ENR (or other single-ping PD0) files, any number, any order, and NMEA logs (``.N1R``,
        ``.N2R``, plain NMEA, ``.gz``); kind by extension, else by the first bytes. Never
        modified.
    ensemble_seconds : float, keyword-only
        Ensemble length, s (300; boundaries at multiples of it since 00:00 UTC of the first day).
    heading : {"attitude", "gyro"}, keyword-only
        "attitude" (default): each ping rotated by its own accurate heading where it has one
        (module docstring); "gyro": pings averaged with the gyro heading, the heading correction
        left to the ensemble level.
    gyro : {"auto", "hdt", "leader"}, keyword-only
        Gyro heading of the pings: N2R ``HDT`` interpolated to the ping ("auto" when the logs
        have HDT) or the variable leader's heading.
    ping : {"nb", "bb"}, optional, keyword-only
        Profile of dual-profile Ocean Surveyor files.
    alignment : float, optional, keyword-only
        Transducer alignment EA, degrees clockwise from the bow to beam 3 (default: the file's).
    use_tilts : bool, keyword-only
        Use each ping's pitch and roll in the rotation (default True).
    transducer_depth : float, optional, keyword-only
        Transducer depth, m (default: median of the variable leader's).
    pc_clock_offset : float, optional, keyword-only
        PC clock minus UTC, s, where neither a navigation block nor a ``$PADCP`` tag gives it.
    correlation_min : float, optional, keyword-only
        Lowest correlation of any beam, counts (default by family, :data:`EDIT_DEFAULTS`;
        0 disables).
    pg_min : float, keyword-only
        Lowest percent good (beam coordinates: of any beam), percent (30; 0 disables).
    error_velocity_max : float, optional, keyword-only
        Largest absolute error velocity, m/s (default by family: OS 0.8, WH/NB 0.5).
    sidelobe : bool, keyword-only
        Reject bins reaching below ``cos(beam angle)`` times the ping's shallowest BT range
        (the side-lobe layer above the bottom), default True.
    top_bins : int, keyword-only
        Bins next to the transducer rejected (ringing), bins (1).
    weak_profile_percent : float, keyword-only
        Reject a whole ping with fewer good bins than this in the reference layer, percent (30;
        UHDAS ``weakprof_percent``).
    reference_bins : (int, int), keyword-only
        1-based first and last bin of the reference layer for the weak-profile and spike tests
        (2, 20: UHDAS ``rl_startbin``, ``rl_endbin``).
    spike_max : float, keyword-only
        Reject a bin whose deviation from its ping's reference-layer mean differs from the
        ensemble median of that deviation by more than this, m/s (1.0; UHDAS
        ``refavg_valcutoff``).
    bt_error_velocity_max : float, keyword-only
        Largest absolute BT error velocity, m/s (0.5).
    attitude_max_gap_s : float, keyword-only
        Longest interval between valid attitude samples across which dh is interpolated to a
        ping, s (5).
    attitude_despike_window : int, keyword-only
        Running-median window of the attitude despike, samples (301, as the heading stage).
    attitude_despike_tol_deg : float, keyword-only
        Despike tolerance, degrees (1.0, as the heading stage).
    attitude_min_fraction : float, keyword-only
        Fraction of pings with an accurate heading for ``heading_attitude`` (0.5).
    heading_params : dict, optional, keyword-only
        Parameters of :func:`adcpkit.stages.heading.heading_correction` for the per-ensemble ``dh_k``
        (pass the same to ``calibrate(heading=...)``).
    max_fix_gap_s : float, keyword-only
        Longest fix gap across which positions are interpolated, s (360).
    gap_warn_s : float, optional, keyword-only
        Time gap between pings that gives a warning, s (default max(60, 10 ping intervals)).
    chunk_pings : int, keyword-only
        Pings per processing batch (bounds the memory with the size of one ENR file), pings
        (20000).
    stream_seconds : float, keyword-only
        Decimation of the streams kept for the downstream stages, s (10): the attitude stream
        (``attitude_time``) holds the mean over each block of this length within an ensemble
        (blocks where at least half the pings have an accurate heading) instead of one sample
        per ping, and ``fix_time`` the first fix of each such interval; 0 keeps every ping's
        sample and every fix (memory then grows with the cruise). The per-ensemble positions
        are interpolated from all fixes either way.
    log_workers : int, optional, keyword-only
        Processes reading the NMEA logs ahead of the pings (1: read in this process when the
        pings need them), processes. Default: 2 when the machine has at least 2 CPUs and the
        logs hold more than 32 MB, else 1 (a short run does not pay for the processes' start).
    workers : int, keyword-only
        Spread the files of the cruise over this many dask workers (1: serial, no dask; needs
        the ``dask`` extra). The cruise is split into `n_chunks` runs of consecutive files at
        ensemble boundaries; each worker averages its chunk (the pings with UTC in its range,
        from its files and the neighbouring files' overlap, and the logs of that window) and
        the chunks are concatenated: the same result as the serial run.
    scheduler : str, optional, keyword-only
        Dask scheduler for the chunks: "processes" (default when `workers` > 1), "threads",
        "synchronous" (in this process, for debugging and tests) or the address of a
        dask.distributed scheduler (``tcp://host:8786``).
    n_chunks : int, optional, keyword-only
        Number of chunks (default: 1 serial; 2 × `workers` with dask), chunks.
    clock_margin_s : float, keyword-only
        Largest PC clock offset from UTC assumed when deciding which files a chunk must read,
        s (600).
    progress : bool, optional, keyword-only
        Show a tqdm progress bar (default: in a terminal or notebook, not in batch runs).
    cruise_id : str, optional, keyword-only
        Cruise name (default: the first ENR file's stem).
    instrument : str, optional, keyword-only
        Sonar name as CODAS spells it (default from the fixed leader, e.g. ``os75nb``).

    Returns
    -------
    xarray.Dataset
        A cruise Dataset (docs/data-model.md) with ``u``, ``v``, ``pg``, ``heading``,
        ``heading_attitude``, ``bt_u``, ``bt_v``, ``bt_depth``, positions, the (decimated)
        fixes and attitude stream (`stream_seconds`), plus per ensemble ``n_pings``, ``n_bt_pings``,
        ``heading_attitude_fraction``, ``ping_dh`` (mean ping dh), ``ping_dh_reference`` and
        ``ping_dh_source`` (the heading stage's dh_k and source used), and
        ``n_rejected_<test>`` for each test of :data:`EDIT_TESTS` (ping-bins, counted under the
        first failing test) and ``n_accepted`` (ping-bins). Attributes record every threshold
        (``ping_edit_*``), the counts of duplicated, damaged and clock-less pings, the gaps and
        ``heading_correction_level`` ("ping" or "ensemble").

    Raises
    ------
    PingAverageError
        No PD0 file, files of different configurations, no pings left.
    FileNotFoundError
        A path is not a file.

    Warns
    -----
    CruiseQualityWarning
        No navigation (positions NaN: the Dataset then does not pass ``check_cruise``), no
        accurate heading, no UTC offset for the PC clock, duplicated pings dropped, time gaps
        (a missing file), damaged pings (from the PD0 reader) and damaged log lines (bad
        checksum or malformed, from the NMEA reader), all dropped and counted in the attributes.
    """
    if heading not in ("attitude", "gyro"):
        raise ValueError(f"heading must be 'attitude' or 'gyro'; found {heading!r}")
    if gyro not in ("auto", "hdt", "leader"):
        raise ValueError(f"gyro must be 'auto', 'hdt' or 'leader'; found {gyro!r}")
    if not ensemble_seconds > 0:
        raise ValueError(f"ensemble_seconds must be positive; found {ensemble_seconds!r}")
    if int(chunk_pings) < 100:
        raise ValueError(f"chunk_pings must be at least 100; found {chunk_pings!r}")
    if not float(stream_seconds) >= 0:
        raise ValueError(f"stream_seconds must be 0 or positive; found {stream_seconds!r}")
    if int(workers) < 1 or (n_chunks is not None and int(n_chunks) < 1):
        raise ValueError(f"workers and n_chunks must be at least 1; found {workers!r} and {n_chunks!r}")
    if not paths:
        raise PingAverageError("average_pings needs at least one ENR file (and its N1R/N2R logs)")
    pd0_paths, nmea_paths = classify_files(paths)
    if not pd0_paths:
        raise PingAverageError(f"no PD0 (ENR) file among {[str(p) for p in paths]}")

    # ------------------------------------------------------------------ the plan
    spans = sorted((_pd0_span(p) for p in pd0_paths), key=lambda s: (s.pc0, str(s.path)))
    order = [s.path for s in spans]
    logs = [_log_span(p) for p in nmea_paths]
    ens_ns = int(round(float(ensemble_seconds) * _NS))
    dts = [s.dt for s in spans if s.dt > 0]
    ping_dt = int(dts[0]) if dts else ens_ns
    use_dask = int(workers) > 1 or scheduler is not None
    if log_workers is None:
        big = sum(p.stat().st_size for p in nmea_paths) > 32_000_000
        lw = 2 if big and (os.cpu_count() or 1) >= 2 else 1
    else:
        lw = max(int(log_workers), 1)
    nch = int(n_chunks) if n_chunks is not None else (2 * int(workers) if use_dask else 1)
    jobs = _chunks(spans, nch, ens_ns, int(float(clock_margin_s) * _NS))
    params = dict(ensemble_seconds=ensemble_seconds, heading=heading, gyro=gyro, ping=ping,
                  alignment=alignment, use_tilts=use_tilts, pc_clock_offset=pc_clock_offset,
                  correlation_min=correlation_min, pg_min=pg_min, error_velocity_max=error_velocity_max,
                  sidelobe=sidelobe, top_bins=top_bins, weak_profile_percent=weak_profile_percent,
                  reference_bins=reference_bins, spike_max=spike_max,
                  bt_error_velocity_max=bt_error_velocity_max, attitude_max_gap_s=attitude_max_gap_s,
                  attitude_despike_window=int(attitude_despike_window),
                  attitude_despike_tol_deg=float(attitude_despike_tol_deg), max_fix_gap_s=max_fix_gap_s,
                  gap_warn_s=gap_warn_s, chunk_pings=int(chunk_pings), stream_seconds=float(stream_seconds),
                  ping_dt=ping_dt, log_workers=1 if use_dask else lw)
    if not use_dask:
        bar = None
        if _use_progress(progress):
            from tqdm.auto import tqdm
            bar = tqdm(total=sum(p.stat().st_size for p in order), unit="B", unit_scale=True,
                       desc="average_pings")
        try:
            parts = [_average_chunk(f, own, logs, lo, hi, {**params, "bar": bar}) for f, own, lo, hi in jobs]
        finally:
            if bar is not None:
                bar.close()
    else:
        parts = _run_dask(jobs, logs, params, int(workers), scheduler, _use_progress(progress))
    return _finish(parts, order=order, nmea_paths=nmea_paths, ensemble_seconds=ensemble_seconds,
                   heading=heading, attitude_min_fraction=attitude_min_fraction,
                   heading_params=heading_params, ping_dt=ping_dt, gap_warn_s=gap_warn_s,
                   transducer_depth=transducer_depth, cruise_id=cruise_id, instrument=instrument,
                   ping=ping, attitude_max_gap_s=attitude_max_gap_s,
                   attitude_despike_window=attitude_despike_window,
                   attitude_despike_tol_deg=attitude_despike_tol_deg, stream_seconds=float(stream_seconds),
                   n_chunks=len(jobs))


def _run_dask(jobs, logs, params, workers: int, scheduler: str | None, progress: bool) -> list[dict]:
    """The chunks on dask workers (results in chunk order)."""
    try:
        import dask
    except ImportError:
        raise PingAverageError("workers > 1 or a scheduler needs dask: pip install 'adcpkit[dask]'") from None
    tasks = [dask.delayed(_average_chunk, pure=False)(f, own, logs, lo, hi, params) for f, own, lo, hi in jobs]
    if scheduler not in (None, "processes", "threads", "synchronous", "sync", "single-threaded"):
        try:
            from distributed import Client
        except ImportError:
            raise PingAverageError("a scheduler address needs dask.distributed: pip install 'adcpkit[dask]'") from None
        with Client(scheduler) as client:
            return list(dask.compute(*tasks, scheduler=client))
    sched = scheduler or "processes"
    kw = {"num_workers": workers} if sched in ("processes", "threads") else {}
    if progress:
        from dask.diagnostics import ProgressBar
        with ProgressBar():
            return list(dask.compute(*tasks, scheduler=sched, **kw))
    return list(dask.compute(*tasks, scheduler=sched, **kw))
