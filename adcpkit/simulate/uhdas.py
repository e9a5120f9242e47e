"""Simulated UHDAS cruise directories: the pings of :func:`adcpkit.simulate.raw.write_raw_pings`
written as UHDAS logs them, with a logging PC whose clocks are not UTC.

Entry point: :func:`write_uhdas_cruise` → ``(files, truth)``.

What is written (the layout of :mod:`adcpkit.io.uhdas`; formats from the UHDAS loggers
``serial_c/ser_bin.c``, ``ser_asc.c``, ``ser_subs.c`` and pycurrents ``data/nmea/asc2bin.py``):

- ``raw/<instrument>/<base>.raw`` (PD0 ensembles in beam coordinates, the ADCP's own clock in
  the leader), ``.raw.log.bin`` (binfile ``6 8 ser_bin_log``, dtype line ``little``: PC clock,
  offset, bytes, ensemble number, ADCP clock, monotonic clock of each ensemble's arrival) and,
  with `text_index`, the text ``.raw.log``;
- ``raw/gpsnav/<base>.gps`` (``$GPGGA`` every `fix_interval_s`), ``raw/gyro/<base>.hdg``
  (``$HEHDT`` per attitude sample), ``raw/posmv/<base>.pmv`` (POS MV ``$PASHR``: field 10 the
  aiding status, 2 with GAMS and 0 without, field 11 the IMU status 0) or, for an Ashtech
  preset, ``raw/ashtech/<base>.adu`` (``$GPPAT``): each sentence after its
  ``$UNIXD,<PC dday>,<monotonic dday>`` tag (``%.7f``), lines ending in LF;
- with `rbin`, ``rbin/<device>/<base>.<msg>.rbin`` (``gps``, ``hdg``, ``pmv`` or ``paq``) as
  ``asc2bin`` would make them from those logs, computed here from the numbers themselves (not by
  reading the text back): the same quantisation as the text (7 decimals of a day for the
  clocks, 0.01 s for GGA times, 0.001 s for ``$PASHR``, the written decimals of every field).

The logging PC [ASSUMPTION: typical of a shipboard PC; the defaults make PC-as-UTC seconds off]:

- **realtime clock** (``u_dday``, the file names): UTC + `pc_clock_offset_s`, drifting at
  `pc_drift_ppm`, stepped back to UTC + `pc_clock_offset_s` every `pc_ntp_hours` (an NTP step),
  and stepped by each ``(hour, seconds)`` of `pc_jumps` (a person setting the clock) until the
  next NTP step;
- **monotonic clock** (``m_dday``): `uptime_s` at the start, running `monotonic_rate_ppm` fast
  with a daily wander of ±`monotonic_wander_s`; a reboot at `reboot_hours` stops logging for
  `reboot_gap_s` and restarts the monotonic clock at 60 s;
- **latency**: a ping's record is stamped `ping_latency_s` after the ping (the ensemble leaving
  the ADCP); a fix's line ``0.05 s + exponential(gps_latency_s)`` after the fix (at most 0.8 s);
  gyro and attitude lines 0.02 and 0.05 s after their sample.

Files are cut when the PC clock passes a multiple of `file_hours` (never reopened by a step
back), every stream at the same moment; a new logging session (the start, a reboot) names its
files from its start time. The truth Dataset gains per ping ``ping_time`` (UTC), ``ping_pc_time``
(the PC clock at its record) and ``ping_ensemble_number`` on dim ``ping``.
"""

from __future__ import annotations

import gzip
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from adcpkit.io.files import check_writable
from adcpkit.io.nmea_write import ddmm_text, format_sentences, time_text
from adcpkit.io.pd0.write import encode_pd0_ensembles
from adcpkit.io.uhdas.binfile import write_binfile
from adcpkit.io.uhdas.pingindex import PING_COLUMNS
from adcpkit.io.uhdas.records import MESSAGE_COLUMNS
from adcpkit.simulate.raw import SimulatedPings, write_raw_pings

__all__ = ["write_uhdas_cruise", "PcClock"]

_NS = 10**9
_DAY_NS = 86400 * _NS


@dataclass(frozen=True)
class PcClock:
    """The simulated logging PC's clocks (module docstring); times are UTC, int64 ns.

    Attributes
    ----------
    t0 : int
        Start of logging, ns.
    offset_s, drift_ppm, ntp_hours, jumps
        The realtime clock: offset from UTC at each NTP step, s; drift, 1e-6; NTP period, h (0:
        none); ``(hour, seconds)`` steps.
    uptime_s, rate_ppm, wander_s
        The monotonic clock: value at the start, s; rate error, 1e-6; daily wander, s.
    reboot : tuple of (int, int) or None
        UTC of the reboot and of the restart of logging, ns.
    """

    t0: int
    offset_s: float = 1.0
    drift_ppm: float = 100.0
    ntp_hours: float = 6.0
    jumps: tuple = ((9.0, 25.0),)
    uptime_s: float = 3 * 86400.0
    rate_ppm: float = 40.0
    wander_s: float = 0.02
    reboot: tuple | None = None

    def session(self, t: np.ndarray) -> np.ndarray:
        """Logging session of each time: 0, 1 after the reboot, -1 while the PC is down."""
        s = np.zeros(t.shape, np.int64)
        if self.reboot is not None:
            s[t >= self.reboot[0]] = -1
            s[t >= self.reboot[1]] = 1
        return s

    def pc_ns(self, t: np.ndarray) -> np.ndarray:
        """The realtime clock at UTC times `t`, ns."""
        rel = (np.asarray(t, np.int64) - self.t0) / 1e9
        since = rel if self.ntp_hours <= 0 else np.mod(rel, self.ntp_hours * 3600.0)
        off = self.offset_s + self.drift_ppm * 1e-6 * since
        for hour, jump in self.jumps:
            at = hour * 3600.0
            end = np.inf if self.ntp_hours <= 0 else (np.floor(at / (self.ntp_hours * 3600.0)) + 1) * self.ntp_hours * 3600.0
            off = off + np.where((rel >= at) & (rel < end), jump, 0.0)
        return np.asarray(t, np.int64) + np.rint(off * 1e9).astype(np.int64)

    def monotonic_s(self, t: np.ndarray) -> np.ndarray:
        """The monotonic clock at UTC times `t`, s."""
        t = np.asarray(t, np.int64)
        rel = (t - self.t0) / 1e9
        start = np.where(self.session(t) == 1, (self.reboot[1] - self.t0) / 1e9 if self.reboot else 0.0, 0.0)
        up = np.where(self.session(t) == 1, 60.0, self.uptime_s)
        return (up + (rel - start) * (1 + self.rate_ppm * 1e-6)
                + self.wander_s * np.sin(2 * np.pi * rel / 86400.0))


def _yearbase(t_ns: int) -> int:
    return int(np.datetime64(int(t_ns), "ns").astype("datetime64[Y]").astype(int) + 1970)


def _dday(t_ns, yearbase: int) -> np.ndarray:
    origin = np.datetime64(f"{yearbase:04d}-01-01", "ns").astype(np.int64)
    return (np.asarray(t_ns, np.int64) - origin) / _DAY_NS


def _r7(x):
    """Rounded as ``%.7f`` writes it."""
    return np.array([float(f"{v:.7f}") for v in np.asarray(x, float)])


def _base_name(prefix: str, pc_ns: int) -> str:
    t = np.datetime64(int(pc_ns), "ns").astype("datetime64[s]")
    year = t.astype("datetime64[Y]")
    yday = int((t.astype("datetime64[D]") - year.astype("datetime64[D]")).astype(int))
    sec = int((t - t.astype("datetime64[D]")).astype(int))
    return f"{prefix}{int(year.astype(int)) + 1970:04d}_{yday:03d}_{sec:05d}"


@dataclass
class _Files:
    """The files of the cruise: per session, the UTC times at which a new file starts, and the
    base name and log year base of each."""

    starts: np.ndarray  # int64 ns, sorted
    bases: list
    years: list

    def which(self, t: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.starts, t, "right") - 1


def _plan_files(clock: PcClock, t_end: int, prefix: str, file_hours: float) -> _Files:
    """File boundaries: a new file when the PC clock passes a multiple of `file_hours` (its
    running maximum: a step back does not reopen), and at the start of each session."""
    sessions = [(clock.t0, t_end if clock.reboot is None else clock.reboot[0])]
    if clock.reboot is not None:
        sessions.append((clock.reboot[1], t_end))
    period = int(round(file_hours * 3600)) * _NS
    starts, bases, years = [], [], []
    for a, b in sessions:
        grid = np.arange(a, b + _NS, _NS, dtype=np.int64)
        pc = np.maximum.accumulate(clock.pc_ns(grid))
        k = pc // period
        new = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        for j, i in enumerate(new):
            starts.append(int(grid[i]))
            bases.append(_base_name(prefix, int(pc[i]) if j == 0 else int(k[i] * period)))
            years.append(_yearbase(int(clock.pc_ns(np.array([a]))[0])))
    return _Files(np.array(starts, np.int64), bases, years)


class _Writer:
    """One cruise directory being written."""

    def __init__(self, sim: SimulatedPings, root: Path, clock: PcClock, files: _Files, *, instrument: str,
                 rbin: bool, text_index: bool, compress: bool, overwrite: bool):
        self.sim, self.root, self.clock, self.files = sim, root, clock, files
        self.instrument, self.rbin, self.text_index = instrument, rbin, text_index
        self.compress, self.overwrite = compress, overwrite
        self.out: dict[str, list[Path]] = {}

    def _path(self, key: str, rel: str) -> Path:
        p = check_writable(self.root / (rel + (".gz" if self.compress else "")), self.overwrite)
        p.parent.mkdir(parents=True, exist_ok=True)
        self.out.setdefault(key, []).append(p)
        return p

    def write(self, p: Path, blob: bytes) -> None:
        """Write `blob` to `p` (gzip-compressed, reproducibly, for ``.gz``)."""
        if p.suffix == ".gz":
            with open(p, "wb") as raw_fh, gzip.GzipFile(filename=p.with_suffix("").name, mode="wb",
                                                          fileobj=raw_fh, mtime=0, compresslevel=9) as gz:
                gz.write(blob)
        else:
            p.write_bytes(blob)

    def stamps(self, t_rx: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u_dday, m_dday) of records received at `t_rx` in files `k`, rounded as ``%.7f``."""
        years = np.array(self.files.years)[k]
        u = np.empty(t_rx.size)
        for y in np.unique(years):
            sel = years == y
            u[sel] = _dday(self.clock.pc_ns(t_rx[sel]), int(y))
        return _r7(u), _r7(self.clock.monotonic_s(t_rx) / 86400.0)

    def text_log(self, device: str, ext: str, t_rx: np.ndarray,
                 sentences: list[str]) -> tuple[dict, np.ndarray, np.ndarray]:
        """Write the text logs of one device; return per file (index) the records in it, and the
        records' (u_dday, m_dday) stamps."""
        k = self.files.which(t_rx)
        u, m = self.stamps(t_rx, k)
        keep = self.clock.session(t_rx) >= 0
        groups = {}
        for f in np.unique(k[keep]):
            sel = np.flatnonzero(keep & (k == f))
            groups[int(f)] = sel
            lines = "".join(f"$UNIXD,{u[i]:.7f},{m[i]:.7f}\n{sentences[i]}\n" for i in sel).encode("ascii")
            self.write(self._path(device, f"raw/{device}/{self.files.bases[f]}.{ext}"), lines)
        return groups, u, m

    def rbin_file(self, device: str, msg: str, groups: dict, cols: dict) -> None:
        if not self.rbin:
            return
        names = MESSAGE_COLUMNS[msg]
        for f, sel in groups.items():
            data = np.column_stack([np.asarray(cols[c], float)[sel] for c in names])
            write_binfile(self._path(f"rbin_{device}", f"rbin/{device}/{self.files.bases[f]}.{msg}.rbin"), names, data,
                          name=msg, dtype_line="<f8")


def _pd0_dataset(sim: SimulatedPings, sel: np.ndarray, inst_clock: np.ndarray) -> xr.Dataset:
    data = {
        "velocity": (("time", "depth_cell", "beam"), sim.velocity[sel]),
        "correlation": (("time", "depth_cell", "beam"), sim.correlation[sel]),
        "percent_good": (("time", "depth_cell", "beam"), sim.percent_good[sel]),
        "heading": ("time", sim.heading[sel]),
        "pitch": ("time", sim.pitch[sel]),
        "roll": ("time", sim.roll[sel]),
        "transducer_depth": ("time", np.full(sel.size, sim.transducer_depth)),
        "ensemble_number": ("time", sim.ensemble_number[sel]),
        "bt_velocity": (("time", "beam"), sim.bt_velocity[sel]),
        "bt_range": (("time", "beam"), sim.bt_range[sel]),
    }
    if sim.echo_intensity is not None:
        data["echo_intensity"] = (("time", "depth_cell", "beam"), sim.echo_intensity[sel])
    ds = xr.Dataset(data, coords={"time": inst_clock[sel].astype("datetime64[ns]"),
                                  "cell_distance": ("depth_cell", sim.cell_distance)})
    ds.attrs = dict(sim.attrs)
    return ds


def _write_pings(w: _Writer, sim: SimulatedPings, latency_s: float) -> dict:
    """The ``.raw`` files and their ping indexes; the truth per ping."""
    t_rx = sim.utc + int(round(latency_s * 1e9))
    k = w.files.which(t_rx)
    keep = w.clock.session(t_rx) >= 0
    rel = (sim.utc - w.clock.t0) / 1e9
    inst_clock = sim.utc + np.rint((3.0 + 1e-5 * rel) * 1e9).astype(np.int64)  # the ADCP's own clock
    u, m = w.stamps(t_rx, k)
    for f in np.unique(k[keep]):
        sel = np.flatnonzero(keep & (k == f))
        blobs = encode_pd0_ensembles(_pd0_dataset(sim, sel, inst_clock))
        nb = np.array([len(b) for b in blobs], float)
        off = np.r_[0.0, np.cumsum(nb)[:-1]]
        base = w.files.bases[f]
        w.write(w._path("raw", f"raw/{w.instrument}/{base}.raw"), b"".join(blobs))
        inst_dday = _dday(inst_clock[sel], w.files.years[f])
        rec = np.column_stack([_dday(w.clock.pc_ns(t_rx[sel]), w.files.years[f]), off, nb,
                               sim.ensemble_number[sel].astype(float), inst_dday,
                               w.clock.monotonic_s(t_rx[sel]) / 86400.0])
        write_binfile(w._path("raw_log_bin", f"raw/{w.instrument}/{base}.raw.log.bin"), PING_COLUMNS, rec,
                      name="ser_bin_log", dtype_line="little")
        if w.text_index:
            text = "".join(f"{r[0]:.7f} {int(r[1])} {int(r[2])} {int(r[3])} {r[4]:.7f} {r[5]:.7f}\n" for r in rec)
            w.write(w._path("raw_log", f"raw/{w.instrument}/{base}.raw.log"), text.encode("ascii"))
    return {"ping_time": sim.utc[keep], "ping_pc_time": w.clock.pc_ns(t_rx)[keep],
            "ping_ensemble_number": sim.ensemble_number[keep]}


def _write_gps(w: _Writer, sim: SimulatedPings, rng: np.random.Generator, latency_s: float) -> None:
    tf = sim.fix_time
    tf = tf[(tf >= w.clock.t0) & (tf <= sim.utc[-1])]
    i = np.searchsorted(sim.fix_time, tf)
    lon = (sim.fix_lon[i] + 180.0) % 360.0 - 180.0
    lat = sim.fix_lat[i]
    _, tods, sod = time_text(tf, 2)
    la, lad = ddmm_text(lat, 2)
    lo, lod = ddmm_text(lon, 3)
    sent = format_sentences(f"GPGGA,{h},{a},{'N' if y >= 0 else 'S'},{b},{'E' if x >= 0 else 'W'},2,10,0.9,12.0,M,"
                            "-18.0,M,," for h, a, y, b, x in zip(tods, la, lat, lo, lon))
    lat_s = np.where(lat >= 0, lad, -lad)
    lon_s = np.where(lon >= 0, lod, -lod)
    t_rx = tf + np.rint((0.05 + np.minimum(rng.exponential(latency_s, tf.size), 0.75)) * 1e9).astype(np.int64)
    groups, u, m = w.text_log("gpsnav", "gps", t_rx, sent)
    dday = np.round(u - sod / 86400.0) + sod / 86400.0
    w.rbin_file("gpsnav", "gps", groups, {"u_dday": u, "dday": dday, "lon": lon_s, "lat": lat_s,
                                          "quality": np.full(tf.size, 2.0), "hdop": np.full(tf.size, 0.9),
                                          "m_dday": m})


def _write_attitude(w: _Writer, sim: SimulatedPings) -> None:
    att = sim.attitude
    ta = att["time_ns"]
    sel = (ta >= w.clock.t0) & (ta <= sim.utc[-1])
    ta = ta[sel]
    gyro = np.round(att["gyro_heading"][sel] % 360.0, 2) % 360.0
    sent = format_sentences(f"HEHDT,{g:.2f},T" for g in gyro)
    groups, u, m = w.text_log("gyro", "hdg", ta + 20_000_000, sent)
    w.rbin_file("gyro", "hdg", groups, {"u_dday": u, "heading": gyro, "m_dday": m})
    pres = att["present"][sel]
    ta = ta[pres]
    h = np.round(att["heading"][sel][pres] % 360.0, 3) % 360.0
    if w.sim.cfg.attitude_kind == "posmv":
        acc = np.round(att["acc_heading"][sel][pres], 5)
        gams = np.where(att["gams"][sel][pres] > 0, 2.0, 0.0)
        _, tods, sod = time_text(ta, 3)
        sent = format_sentences(f"PASHR,{t},{x:.3f},T,0.000,0.000,0.00,0.010,0.010,{c:.5f},{int(g)},0"
                                for t, x, c, g in zip(tods, h, acc, gams))
        groups, u, m = w.text_log("posmv", "pmv", ta + 50_000_000, sent)
        z = np.zeros(ta.size)
        w.rbin_file("posmv", "pmv", groups, {
            "u_dday": u, "dday": np.round(u - sod / 86400.0) + sod / 86400.0, "heading": h, "roll": z,
            "pitch": z, "heave": z, "acc_roll": z + 0.01, "acc_pitch": z + 0.01, "acc_heading": acc,
            "flag_GAMS": gams, "flag_IMU": z, "m_dday": m})
    else:
        mrms = np.round(att["mrms"][sel][pres], 4)
        brms = np.round(att["brms"][sel][pres], 4)
        reacq = att["reacq"][sel][pres].astype(float)
        i = np.clip(np.searchsorted(sim.fix_time, ta), 0, sim.fix_time.size - 1)
        lat, lon = sim.fix_lat[i], (sim.fix_lon[i] + 180.0) % 360.0 - 180.0
        _, tods, sod = time_text(ta, 2)
        la, lad = ddmm_text(lat, 2)
        lo, lod = ddmm_text(lon, 3)
        sent = format_sentences(f"GPPAT,{t},{a},{'N' if y >= 0 else 'S'},{b},{'E' if x >= 0 else 'W'},12.00,"
                                f"{hh:.3f},0.00,0.00,{mr:.4f},{br:.4f},{int(r)}"
                                for t, a, y, b, x, hh, mr, br, r in zip(tods, la, lat, lo, lon, h, mrms, brms, reacq))
        groups, u, m = w.text_log("ashtech", "adu", ta + 50_000_000, sent)
        z = np.zeros(ta.size)
        w.rbin_file("ashtech", "paq", groups, {
            "u_dday": u, "dday": np.round(u - sod / 86400.0) + sod / 86400.0,
            "lon": np.where(lon >= 0, lod, -lod), "lat": np.where(lat >= 0, lad, -lad), "alt": z + 12.0,
            "heading": h, "pitch": z, "roll": z, "mrms": mrms, "brms": brms, "reacq": reacq, "m_dday": m})


def write_uhdas_cruise(directory: str | os.PathLike, preset: str = "modern", seed: int = 0, *,
                       instrument: str = "os75", prefix: str = "sm", file_hours: float = 2.0,
                       pc_clock_offset_s: float = 1.0, pc_drift_ppm: float = 100.0, pc_ntp_hours: float = 6.0,
                       pc_jumps: tuple = ((9.0, 25.0),), uptime_s: float = 3 * 86400.0,
                       monotonic_rate_ppm: float = 40.0, monotonic_wander_s: float = 0.02,
                       reboot_hours: float | None = None, reboot_gap_s: float = 300.0,
                       ping_latency_s: float = 0.15, gps_latency_s: float = 0.1, rbin: bool = True,
                       text_index: bool = True, compress: bool = False, echo: bool = True,
                       overwrite: bool = False, **raw_options) -> tuple[dict[str, list[Path]], xr.Dataset]:
    """Simulate a cruise as a UHDAS cruise directory (module docstring).

    Parameters
    ----------
    directory : str or path-like
        The cruise directory to write (created if missing).
    preset : {"p10", "modern"}
        Simulator preset (POS MV attitude for ``modern``, Ashtech for ``p10``).
    seed : int
        Random seed (the same track and truth as :func:`adcpkit.simulate.cruise`).
    instrument : str, keyword-only
        The ADCP's folder under ``raw/`` (``os75``).
    prefix : str, keyword-only
        The ship prefix of the file names.
    file_hours : float, keyword-only
        A new file when the PC clock passes a multiple of this, h (2).
    pc_clock_offset_s, pc_drift_ppm, pc_ntp_hours, pc_jumps : keyword-only
        The PC realtime clock: offset from UTC after each NTP step, s (1.0); drift, 1e-6
        (100: 8.6 s/day); NTP period, h (6; 0: none); ``(hour, seconds)`` steps (+25 s at 9 h).
    uptime_s, monotonic_rate_ppm, monotonic_wander_s : keyword-only
        The monotonic clock: at the start, s (3 days); rate error, 1e-6 (40); daily wander, s
        (0.02).
    reboot_hours : float, optional, keyword-only
        A reboot of the logging PC this long after the start, h (None: none).
    reboot_gap_s : float, keyword-only
        Time without logging at the reboot, s (300).
    ping_latency_s, gps_latency_s : float, keyword-only
        Latency of a ping's record, s (0.15); mean of the exponential part of a fix's line
        latency, s (0.1).
    rbin : bool, keyword-only
        Write ``rbin/`` (default True; False: text logs only).
    text_index : bool, keyword-only
        Write the text ``.raw.log`` beside ``.raw.log.bin`` (default True).
    compress : bool, keyword-only
        Write every file gzip-compressed (``.raw.gz``, ``.gps.gz``, ``.rbin.gz``, ...; as an
        archive may keep them, and the reader takes them; reproducible), default False.
    echo : bool, keyword-only
        Echo intensity with the bottom, interference and a wire on station (default True).
    overwrite : bool, keyword-only
        Replace existing files (default False: ``FileExistsError``).
    **raw_options
        :func:`adcpkit.simulate.raw.write_raw_pings` options (``ping_interval_s``,
        ``fix_interval_s``, ``alignment_deg``, ``pitch_deg``, ...; not its file options) and
        :class:`~adcpkit.simulate.SimConfig` fields (``duration_days``, ``n_bins``, ...).

    Returns
    -------
    (files, truth) : (dict of str to list of pathlib.Path, xarray.Dataset)
        The files written by kind (``raw``, ``raw_log_bin``, ``raw_log``, ``gpsnav``, ``gyro``,
        ``posmv`` or ``ashtech``, ``rbin_<device>``) and the truth of
        :func:`~adcpkit.simulate.raw.write_raw_pings` with ``ping_time``, ``ping_pc_time`` and
        ``ping_ensemble_number`` and the clock parameters in its attributes.
    """
    root = Path(os.fspath(directory))
    state: dict = {}

    def sink(sim: SimulatedPings) -> dict:
        t0 = int(min(sim.utc[0], sim.fix_time[0])) - _NS
        reboot = None
        if reboot_hours is not None:
            rb = t0 + int(reboot_hours * 3600 * _NS)
            reboot = (rb, rb + int(reboot_gap_s * _NS))
        clock = PcClock(t0, pc_clock_offset_s, pc_drift_ppm, pc_ntp_hours, tuple(pc_jumps), uptime_s,
                        monotonic_rate_ppm, monotonic_wander_s, reboot)
        files = _plan_files(clock, int(sim.utc[-1]) + 5 * _NS, prefix, file_hours)
        w = _Writer(sim, root, clock, files, instrument=instrument, rbin=rbin, text_index=text_index,
                    compress=compress, overwrite=overwrite)
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 23]).generate_state(1)[0])
        state["truth"] = _write_pings(w, sim, ping_latency_s)
        _write_gps(w, sim, rng, gps_latency_s)
        _write_attitude(w, sim)
        state["clock"] = clock
        return w.out

    for key in ("sink", "directory", "stem", "compress_logs"):
        if key in raw_options:
            raise TypeError(f"write_uhdas_cruise sets {key!r} itself (UHDAS names and compresses its own files)")
    for key in ("drop_files", "duplicate_boundary_pings"):
        if raw_options.get(key):
            raise TypeError(f"{key} is a VmDas-file option; a UHDAS directory has reboot_hours for a gap")
    raw_options.setdefault("pings_per_file", 10**9)
    files, truth = write_raw_pings(root, preset, seed, sink=sink, echo=echo, **raw_options)
    tr = state["truth"]
    truth = truth.assign({name: ("ping", vals.astype("datetime64[ns]") if "time" in name else vals)
                          for name, vals in tr.items()})
    c = state["clock"]
    truth.attrs.update(uhdas_instrument=instrument, pc_clock_offset_s=float(pc_clock_offset_s),
                       pc_drift_ppm=float(pc_drift_ppm), pc_ntp_hours=float(pc_ntp_hours),
                       monotonic_rate_ppm=float(monotonic_rate_ppm), ping_latency_s=float(ping_latency_s),
                       reboot=int(c.reboot is not None))
    return files, truth
