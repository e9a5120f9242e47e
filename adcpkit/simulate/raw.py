"""Raw-ping mode of the simulator: VmDas-style ENR pings in beam coordinates with N1R/N2R logs.

Entry point: :func:`write_raw_pings` → ``(files, truth)``. The truth is the truth Dataset of
:func:`adcpkit.simulate.cruise` for the same preset, seed and overrides (same ship track, gyro
error, ocean, attitude stream and gaps, GPS errors), kept apart from the files as always.

What is simulated (method notes §9, per ping instead of per ensemble)
--------------------------------------------------------------------
- **Pings** every `ping_interval_s` (1-2 s), on the kinematic grid of the ensemble simulator
  (:mod:`adcpkit.simulate.track`, :mod:`~adcpkit.simulate.gyro`, :mod:`~adcpkit.simulate.ocean`).
  The true water velocity relative to the ship in earth coordinates, ``U_rel(z) = U_ocean(z) −
  U_ship``, scaled by ``1/A``, is rotated into the instrument frame with the **true** attitude of
  the transducer (heading ``h_true + EA − φ``, the ping's pitch and roll) and from there into beam
  velocities (:func:`adcpkit.io.transform.beam_from_instrument`). A reader that rotates back
  with the gyro heading ``h_gyro + EA`` and the same tilts gets exactly eq. (2.1) of the notes,
  ``U = (1/A)·e^{−i(φ + ε)}·U_rel``. Independent beam noise gives ``ping_noise`` per horizontal
  component (σ_beam = ping_noise·√2·sin θ) and an error velocity of the same size.
- **Pitch and roll**: sums of two sinusoids (periods 7.3/11.1 s), amplitudes `pitch_deg`,
  `roll_deg`.
- **Range and bottom**: bins beyond `pg_range_m` (from the preset) are bad (−32768) with low
  correlation; where the bottom is within the bottom-track range, bins below ``depth·cos θ``
  (side-lobe layer) hold bottom-echo garbage with good correlation (only the side-lobe edit
  removes them), and bottom track holds ``−U_ship/A_bt`` (bottom relative to the instrument) in
  beam coordinates with the vertical range of each beam.
- **Bad pings**: a fraction `bad_ping_fraction` of pings with spikes of 1.5-4 m/s in one beam of
  20 % of their bins (caught by the error-velocity or spike test), and a fraction
  `weak_ping_fraction` with low correlation in every bin (caught by the correlation test).
- **Clocks**: the RTC field is the PC clock (UTC + `pc_clock_offset_s`), the Y2K field the
  instrument clock (UTC + 70 s); ENR files have no navigation block, so UTC comes from the
  ``$PADCP`` tags, one per ping in both logs (``$PADCP,ens,yyyymmdd,hhmmss.ss,PC−UTC``).
- **Logs** per ENR file, as VmDas writes them: ``.N1R`` with ``$GPGGA`` fixes every
  `fix_interval_s` (the simulator's AR(1) GPS error) and a ``$GPZDA`` per minute; ``.N2R`` with,
  per attitude sample, the attitude sentence (POS MV ``$PASHR`` or Ashtech ``$GPPAT`` with their
  QC fields; none in outages, where a ``$GPZDA`` takes its place) then ``$HEHDT`` (gyro, timed by
  the sentence before it), and a ``$GPZDA`` per minute. Checksums, CR LF.
- **Files**: `pings_per_file` pings per ENR file (``<stem>_000_000000.ENR``, ...); with
  `duplicate_boundary_pings` the first ping of each file repeats the last of the previous one;
  `drop_files` leaves files out (a missing file: a time gap).
- **Echo intensity** (`echo`, off by default): :mod:`adcpkit.simulate.echo` (the bottom echo,
  interference, a wire on station), from a random stream of its own.
- **Other layouts**: with `sink`, the simulated pings (:class:`SimulatedPings`) are handed to it
  instead of being written as VmDas files (:func:`adcpkit.simulate.uhdas.write_uhdas_cruise`).
"""

from __future__ import annotations

import gzip
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from adcpkit.core.timeutil import time_from_dday
from adcpkit.io.files import check_writable
from adcpkit.io.nmea_write import format_sentence
from adcpkit.io.pd0 import encode_pd0
from adcpkit.io.transform import beam_from_instrument, instrument_from_earth
from adcpkit.simulate.config import config_from_preset
from adcpkit.simulate.gyro import gyro_error
from adcpkit.simulate.ocean import ocean_along_track
from adcpkit.simulate.sensors import attitude_stream, bin_depths, ensembles_from_edges, gps_fixes
from adcpkit.simulate.track import ensemble_edges, kinematics

__all__ = ["write_raw_pings", "RAW_FAMILY", "SimulatedPings"]

_STREAMS = ("track", "gyro", "ocean", "adcp", "bt", "gps", "attitude")

#: Fixed-leader configuration written per instrument family (firmware, beam angle, frequency).
RAW_FAMILY = {
    "os": dict(firmware_version="23.17", beam_angle=30.0, profiling_mode=10),
    "wh": dict(firmware_version="51.42", beam_angle=20.0, profiling_mode=1),
}


def _tod(t_ns: np.ndarray) -> tuple[list[str], list[str]]:
    t = t_ns.astype("datetime64[ns]")
    day = t.astype("datetime64[D]")
    s = (t - day).astype(np.int64) / 1e9
    hh = (s // 3600).astype(int)
    mm = ((s % 3600) // 60).astype(int)
    ss = s % 60
    tods = [f"{h:02d}{m:02d}{x:05.2f}" for h, m, x in zip(hh, mm, np.round(ss, 2))]
    return [str(d) for d in day], tods


def _ddmm(value: np.ndarray, width: int) -> list[str]:
    a = np.abs(value)
    d = np.floor(a).astype(int)
    m = (a - d) * 60.0
    return [f"{dd:0{width}d}{mm:09.6f}" for dd, mm in zip(d, m)]


@dataclass
class SimulatedPings:
    """The pings of :func:`write_raw_pings` before they are written, for the writers of other
    layouts (``sink``). Times are UTC, int64 ns; arrays are per ping unless said.

    Attributes
    ----------
    cfg
        The :class:`~adcpkit.simulate.SimConfig`.
    utc : numpy.ndarray
        Ping times.
    ensemble_number, velocity, correlation, percent_good, echo_intensity, heading, pitch, roll,
    bt_velocity, bt_range, transducer_depth
        The PD0 variables of :func:`adcpkit.io.pd0.encode_pd0` (``echo_intensity`` None without
        `echo`; ``heading`` is the gyro heading of the ping, degrees).
    cell_distance : numpy.ndarray
        Bin-centre distance below the transducer, m.
    attrs : dict
        Fixed-leader attributes.
    fix_time, fix_lon, fix_lat : numpy.ndarray
        The GPS fixes (ns, degrees).
    attitude : dict
        :func:`adcpkit.simulate.sensors.attitude_stream` output with ``time_ns``.
    options : dict
        The keyword arguments of the call (``pings_per_file``, ``compress_logs``, ...).
    """

    cfg: object
    utc: np.ndarray
    ensemble_number: np.ndarray
    velocity: np.ndarray
    correlation: np.ndarray
    percent_good: np.ndarray
    echo_intensity: np.ndarray | None
    heading: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    bt_velocity: np.ndarray
    bt_range: np.ndarray
    transducer_depth: float
    cell_distance: np.ndarray
    attrs: dict
    fix_time: np.ndarray
    fix_lon: np.ndarray
    fix_lat: np.ndarray
    attitude: dict
    options: dict


def _frequency(instrument: str) -> int:
    digits = "".join(c for c in instrument if c.isdigit())
    return int(digits) if digits else 75


def write_raw_pings(directory: str | os.PathLike, preset: str = "modern", seed: int = 0, *,
                    stem: str = "rawsim", ping_interval_s: float = 2.0,
                    pings_per_file: int = 3600, alignment_deg: float = 45.0,
                    pitch_deg: float = 2.0, roll_deg: float = 4.0,
                    bad_ping_fraction: float = 0.01, weak_ping_fraction: float = 0.005,
                    pc_clock_offset_s: float = 2.5, fix_interval_s: float = 1.0,
                    duplicate_boundary_pings: bool = False, drop_files: Sequence[int] = (),
                    compress_logs: bool = False, overwrite: bool = False, echo: bool = False,
                    sink: Callable[[SimulatedPings], dict] | None = None,
                    **overrides) -> tuple[dict[str, list[Path]], xr.Dataset]:
    """Simulate a cruise as raw VmDas files: ENR pings (beam coordinates) with N1R/N2R logs.

    Parameters
    ----------
    directory : str or path-like
        Output folder (created if missing).
    preset : {"p10", "modern"}
        Simulator preset (the instrument, bins, noise, attitude kind come from it).
    seed : int
        Random seed (the same as for :func:`adcpkit.simulate.cruise`: same track and truth).
    stem : str, keyword-only
        File name stem; files are ``<stem>_<k:03d>_000000.ENR/.N1R/.N2R``.
    ping_interval_s : float, keyword-only
        Time between pings, s (1-2 s for shipboard ADCPs).
    pings_per_file : int, keyword-only
        Pings per ENR file, pings.
    alignment_deg : float, keyword-only
        Transducer alignment EA written to the fixed leader, degrees clockwise from the bow
        to beam 3 (the misalignment φ is on top of it).
    pitch_deg, roll_deg : float, keyword-only
        Amplitudes of the ship's pitch and roll, degrees.
    bad_ping_fraction : float, keyword-only
        Fraction of pings with velocity spikes (dimensionless).
    weak_ping_fraction : float, keyword-only
        Fraction of pings with low correlation throughout (dimensionless).
    pc_clock_offset_s : float, keyword-only
        PC clock minus UTC, s, in the RTC field and the ``$PADCP`` tags.
    fix_interval_s : float, keyword-only
        GGA fix interval, s.
    duplicate_boundary_pings : bool, keyword-only
        Repeat the last ping of each file at the start of the next one (as a restarted logger
        can), default False.
    drop_files : sequence of int, keyword-only
        Indices of files not written (a missing file in the cruise).
    compress_logs : bool, keyword-only
        Write the logs gzip-compressed (``.N1R.gz``, ``.N2R.gz``; reproducible, no time stamp in
        the gzip header), default False.
    overwrite : bool, keyword-only
        Replace existing files (default False: ``FileExistsError``).
    echo : bool, keyword-only
        Write echo intensity, with the bottom echo, interference and a wire on station
        (:mod:`adcpkit.simulate.echo`), default False.
    sink : callable, optional, keyword-only
        Hand the simulated pings (:class:`SimulatedPings`) to ``sink`` instead of writing VmDas
        files; its return value (a dict of file lists) is returned as `files`.
    **overrides
        :class:`~adcpkit.simulate.SimConfig` fields (e.g. ``duration_days=1``, ``n_bins=40``).

    Returns
    -------
    (files, truth) : (dict of str to list of pathlib.Path, xarray.Dataset)
        ``{"enr": [...], "n1r": [...], "n2r": [...]}`` in time order, and the truth Dataset of
        :func:`adcpkit.simulate.cruise` with the same arguments plus the attributes
        ``ping_interval_s``, ``alignment_deg``, ``n_pings``, ``n_bad_pings``, ``n_weak_pings``.
    """
    from adcpkit.simulate import cruise as simulate_cruise

    cfg = config_from_preset(preset, **overrides)
    if not 0.2 <= ping_interval_s <= 30.0:
        raise ValueError(f"ping_interval_s must be within [0.2, 30] s; found {ping_interval_s!r}")
    rngs = dict(zip(_STREAMS, (np.random.default_rng(s)
                               for s in np.random.SeedSequence(int(seed)).spawn(len(_STREAMS)))))
    kin = kinematics(cfg, rngs["track"])
    ens = ensembles_from_edges(ensemble_edges(cfg), cfg.dt)
    gy = gyro_error(cfg, kin.t, kin.heading, kin.u_ship, kin.lat, rngs["gyro"])
    oc = ocean_along_track(cfg, kin.t, kin.lon, kin.lat, kin.leg, rngs["ocean"])
    h_gyro = kin.heading + gy.total
    att = attitude_stream(cfg, kin, h_gyro, ens, rngs["attitude"])
    fix_t = np.arange(0.0, kin.t[-1], float(fix_interval_s))
    fix_lon, fix_lat = gps_fixes(cfg, kin, fix_t, rngs["gps"])
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 9]).generate_state(1)[0])
    _, truth = simulate_cruise(preset, seed, **overrides)

    t0 = time_from_dday(cfg.start_dday, cfg.yearbase).astype("datetime64[ns]").astype(np.int64)
    tp = np.arange(ping_interval_s, kin.t[-1] - 1.0, ping_interval_s)
    n = tp.size
    z = bin_depths(cfg)
    nc = z.size
    r0, r1 = cfg.reference_bins
    z_ref = z[r0 - 1:r1].mean()
    family = "os" if cfg.instrument.startswith("os") else "wh"
    fam = RAW_FAMILY[family]
    theta = np.deg2rad(fam["beam_angle"])

    def at(x):
        if np.iscomplexobj(x):
            return np.interp(tp, kin.t, x.real) + 1j * np.interp(tp, kin.t, x.imag)
        return np.interp(tp, kin.t, x)

    h_true, _eps, u_ship = at(kin.heading), at(gy.total), at(kin.u_ship)
    depth_b = at(kin.bottom_depth)
    pitch = pitch_deg * (0.7 * np.sin(2 * np.pi * tp / 7.3) + 0.3 * np.sin(2 * np.pi * tp / 19.7 + 1.0))
    roll = roll_deg * (0.8 * np.sin(2 * np.pi * tp / 11.1 + 0.5) + 0.2 * np.sin(2 * np.pi * tp / 5.3))
    h_xdcr = h_true + alignment_deg - cfg.transducer_phase_deg  # true heading of beam 3
    sigma_b = cfg.ping_noise * np.sqrt(2.0) * np.sin(theta)

    U = (at(oc.reference)[:, None] + at(oc.shear)[:, None] * (z - z_ref)[None, :]
         - u_ship[:, None]) / cfg.amplitude
    E = np.zeros((n, nc, 4))
    E[..., 0], E[..., 1] = U.real, U.imag
    inst = instrument_from_earth(E, h_xdcr, pitch, roll)
    inst[..., 3] = 0.0
    beam = beam_from_instrument(inst, fam["beam_angle"])
    beam += rng.normal(0.0, sigma_b, beam.shape)
    corr = np.clip(rng.normal(200.0, 8.0, beam.shape), 0, 255)
    rng_m = z - cfg.transducer_depth_m
    far = rng_m > cfg.pg_range_m
    beam[:, far, :] = np.nan
    corr[:, far, :] = 30.0
    # bottom: side-lobe garbage below depth cos(theta) where the bottom is within BT range
    lo, hi = cfg.bt_range_m
    dz = depth_b - cfg.transducer_depth_m
    bt_ok = (depth_b >= lo) & (depth_b <= hi)
    side = bt_ok[:, None] & (rng_m[None, :] + 0.5 * cfg.bin_m > dz[:, None] * np.cos(theta))
    beam[side] = rng.normal(0.0, 1.5, (int(side.sum()), 4))
    below = side & (rng_m[None, :] > dz[:, None])
    beam[below] = np.nan
    # bad pings: spikes in one beam of 20 % of the bins
    bad = rng.uniform(size=n) < bad_ping_fraction
    nb_bad = int(bad.sum())
    if nb_bad:
        rows = np.repeat(np.flatnonzero(bad), nc)
        cols = np.tile(np.arange(nc), nb_bad)
        hit = rng.uniform(size=rows.size) < 0.2
        rows, cols = rows[hit], cols[hit]
        b = rng.integers(0, 4, rows.size)
        beam[rows, cols, b] += rng.uniform(1.5, 4.0, rows.size) * rng.choice([-1.0, 1.0], rows.size)
    weak = (rng.uniform(size=n) < weak_ping_fraction) & ~bad
    corr[weak] = rng.uniform(20.0, 60.0, corr[weak].shape)
    pg = np.where(np.isfinite(beam), 100, 0).astype(np.uint8)
    amp, echo_counts = None, {}
    if echo:  # its own random stream: the rest of the simulation is the same without it
        from adcpkit.simulate.echo import echo_intensity
        erng = np.random.default_rng(np.random.SeedSequence([int(seed), 11]).generate_state(1)[0])
        amp, beam, echo_counts = echo_intensity(erng, beam, rng_m, float(cfg.bin_m), dz, far, np.abs(u_ship),
                                                fam["beam_angle"])

    # bottom track: bottom relative to the instrument, beam coordinates
    Ub = -u_ship / (cfg.amplitude * cfg.amplitude_bt_ratio)
    Eb = np.zeros((n, 4))
    Eb[:, 0], Eb[:, 1] = Ub.real, Ub.imag
    ib = instrument_from_earth(Eb, h_xdcr, pitch, roll)
    ib[:, 3] = 0.0
    bbt = beam_from_instrument(ib, fam["beam_angle"]) + rng.normal(0.0, cfg.bt_ping_noise * np.sqrt(2) * np.sin(theta), (n, 4))
    bbt[~bt_ok] = np.nan
    brange = np.repeat(dz[:, None], 4, axis=1) + rng.normal(0.0, 0.5, (n, 4))
    brange[~bt_ok] = np.nan

    utc = t0 + np.rint(tp * 1e9).astype(np.int64)
    pc = utc + int(round(pc_clock_offset_s * 1e9))
    inst_clock = utc + 70 * 10**9
    gyro_p = np.mod(np.round(np.mod(at(h_gyro), 360.0), 2), 360.0)  # 0.01 degree, as the leader
    ens_no = np.arange(1, n + 1)

    truth = truth.copy()
    truth.attrs.update(ping_interval_s=float(ping_interval_s), alignment_deg=float(alignment_deg),
                       n_pings=int(n), n_bad_pings=nb_bad, n_weak_pings=int(weak.sum()),
                       raw_pitch_deg=float(pitch_deg), raw_roll_deg=float(roll_deg), **echo_counts)
    dist = z - cfg.transducer_depth_m
    attrs = dict(fam, frequency=_frequency(cfg.instrument), coordinate_system="beam",
                 beam_pattern="convex", orientation="down", cell_size=float(cfg.bin_m),
                 bin1_distance=float(dist[0]), blank=float(cfg.blank_m),
                 transmit_pulse_length=float(cfg.bin_m), heading_alignment=float(alignment_deg),
                 pings_per_ensemble=1, time_between_pings=float(ping_interval_s),
                 coordinate_transform=0x07)
    if sink is not None:
        att_ns = dict(att, time_ns=t0 + np.rint(att["time"] * 1e9).astype(np.int64))
        sim = SimulatedPings(cfg, utc, ens_no, beam, corr.astype(np.uint8), pg, amp, gyro_p, pitch, roll, bbt,
                             brange, float(cfg.transducer_depth_m), dist, attrs,
                             t0 + np.rint(fix_t * 1e9).astype(np.int64), fix_lon, fix_lat, att_ns,
                             dict(directory=directory, preset=preset, seed=seed, stem=stem,
                                  ping_interval_s=ping_interval_s, pings_per_file=pings_per_file,
                                  compress_logs=compress_logs, overwrite=overwrite, drop_files=tuple(drop_files)))
        return sink(sim), truth
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    n_files = int(np.ceil(n / pings_per_file))
    files: dict[str, list[Path]] = {"enr": [], "n1r": [], "n2r": []}
    ts_att = t0 + np.rint(att["time"] * 1e9).astype(np.int64)
    ts_fix = t0 + np.rint(fix_t * 1e9).astype(np.int64)
    for k in range(n_files):
        a = k * pings_per_file
        b = min(n, a + pings_per_file)
        if duplicate_boundary_pings and k > 0:
            a -= 1
        if k in set(drop_files):
            continue
        sl = slice(a, b)
        ds = xr.Dataset(
            {
                "velocity": (("time", "depth_cell", "beam"), beam[sl]),
                "correlation": (("time", "depth_cell", "beam"), corr[sl].astype(np.uint8)),
                "percent_good": (("time", "depth_cell", "beam"), pg[sl]),
                "heading": ("time", gyro_p[sl]),
                "pitch": ("time", pitch[sl]),
                "roll": ("time", roll[sl]),
                "transducer_depth": ("time", np.full(b - a, cfg.transducer_depth_m)),
                "ensemble_number": ("time", ens_no[sl]),
                "rtc_time": ("time", pc[sl].astype("datetime64[ns]")),
                "bt_velocity": (("time", "beam"), bbt[sl]),
                "bt_range": (("time", "beam"), brange[sl]),
                **({} if amp is None else {"echo_intensity": (("time", "depth_cell", "beam"), amp[sl])}),
            },
            coords={"time": inst_clock[sl].astype("datetime64[ns]"),
                    "cell_distance": ("depth_cell", dist)})
        ds.attrs = attrs
        name = f"{stem}_{k:03d}_000000"
        gz = ".gz" if compress_logs else ""
        paths = [out_dir / f"{name}.{ext}" for ext in ("ENR", f"N1R{gz}", f"N2R{gz}")]
        for p in paths:
            check_writable(p, overwrite)
        paths[0].write_bytes(encode_pd0(ds))
        # the logs cover the file's time span
        lo_ns, hi_ns = utc[a] - int(ping_interval_s * 1e9), utc[b - 1]
        pday, ptod = _tod(pc[sl])
        tags = [(utc[i], 0, f"$PADCP,{ens_no[i]},{d.replace('-', '')},{h},{pc_clock_offset_s:.2f}")
                for i, d, h in zip(range(a, b), pday, ptod)]
        sel = (ts_fix > lo_ns) & (ts_fix <= hi_ns)
        ft, flon, flat = ts_fix[sel], fix_lon[sel], fix_lat[sel]
        _, gtod = _tod(ft)
        la, lo_ = _ddmm(flat, 2), _ddmm((flon + 180.0) % 360.0 - 180.0, 3)
        n1 = list(tags)
        n1 += [(t, 2, format_sentence(
            f"GPGGA,{h},{x},{'N' if y_ >= 0 else 'S'},{w},{'E' if e_ >= 0 else 'W'},2,10,0.9,12.0,M,-18.0,M,,"))
            for t, h, x, y_, w, e_ in zip(ft, gtod, la, flat, lo_, (flon + 180.0) % 360.0 - 180.0)]
        zsel = ft[(ft - t0) % (60 * 10**9) == 0]
        zd, zt = _tod(zsel)
        n1 += [(t, 1, format_sentence(f"GPZDA,{h},{d[8:10]},{d[5:7]},{d[0:4]},00,00"))
               for t, d, h in zip(zsel, zd, zt)]
        sa = (ts_att > lo_ns) & (ts_att <= hi_ns)
        at_t = ts_att[sa]
        ad, atod = _tod(at_t)
        gy_a = att["gyro_heading"][sa]
        pres = att["present"][sa]
        n2 = list(tags)
        # a dated sentence per minute, and per second where no attitude sentence times the HDT
        zda = ((at_t - t0) % (60 * 10**9) == 0) | ~pres
        n2 += [(t, 1, format_sentence(f"GPZDA,{h},{d[8:10]},{d[5:7]},{d[0:4]},00,00"))
               for t, d, h, z in zip(at_t, ad, atod, zda) if z]
        n2 += [(t, 4, format_sentence(f"HEHDT,{g % 360.0:.2f},T")) for t, g in zip(at_t, gy_a)]
        ah = att["heading"][sa]
        if cfg.attitude_kind == "posmv":
            acc, gams = att["acc_heading"][sa], att["gams"][sa]
            n2 += [(t, 3, format_sentence(
                f"PASHR,{h}0,{x % 360.0:.3f},T,0.000,0.000,0.00,0.010,0.010,{c:.5f},2,{int(g)}"))
                for t, h, x, c, g, p in zip(at_t, atod, ah, acc, gams, pres) if p]
        else:
            mr, br, rq = att["mrms"][sa], att["brms"][sa], att["reacq"][sa]
            plat = np.interp(at_t, ts_fix, fix_lat)
            plon = (np.interp(at_t, ts_fix, fix_lon) + 180.0) % 360.0 - 180.0
            pla, plo = _ddmm(plat, 2), _ddmm(plon, 3)
            n2 += [(t, 3, format_sentence(
                f"GPPAT,{h},{y_},{'N' if yy >= 0 else 'S'},{w},{'E' if ww >= 0 else 'W'},12.00,"
                f"{x % 360.0:.3f},0.00,0.00,{m:.4f},{bb:.4f},{int(r)}"))
                for t, h, y_, yy, w, ww, x, m, bb, r, p in zip(at_t, atod, pla, plat, plo, plon, ah, mr, br, rq, pres) if p]
        for path, lines in ((paths[1], n1), (paths[2], n2)):
            lines.sort(key=lambda r: (r[0], r[1]))
            text = ("\r\n".join(r[2] for r in lines) + "\r\n").encode("ascii")
            if compress_logs:
                with open(path, "wb") as raw_fh, gzip.GzipFile(filename=path.with_suffix("").name, mode="wb",
                                                               fileobj=raw_fh, mtime=0, compresslevel=9) as gzf:
                    gzf.write(text)
            else:
                path.write_bytes(text)
        for key, p in zip(("enr", "n1r", "n2r"), paths):
            files[key].append(p)
    return files, truth
