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
- **Range and bottom**: bins beyond each ping's profiling range are bad (−32768) with low
  correlation; the range is `pg_range_m` (from the preset) times ``1 + range_jitter·N(0, 1)``
  (sea state, scatterers), and over its last quarter the correlation falls by up to 120 counts
  and the beam noise grows up to threefold, so that the deep bins are rejected in a share of the
  pings (the tail of percent good in an ensemble); where the bottom is within the bottom-track range, bins below ``depth·cos θ``
  (side-lobe layer) hold bottom-echo garbage with good correlation (only the side-lobe edit
  removes them), and bottom track holds ``−U_ship/A_bt`` (bottom relative to the instrument) in
  beam coordinates with the vertical range of each beam.
- **Bad pings and bins**: a fraction `bad_ping_fraction` of pings with spikes of 1.5-4 m/s in one
  beam of 20 % of their bins (caught by the error-velocity or spike test); a fraction
  `weak_ping_fraction` with low correlation in every bin (caught by the correlation test); and
  **dropouts**: single ping-bins with one beam of low correlation and a noisy velocity
  (interference, bubbles; caught by the correlation test), each ping-bin with probability
  `dropout_fraction`, or U(0.1, 0.4) in a share `burst_ping_fraction` of the pings (a burst).
  Every ping then loses a different share of its reference layer, which is what exposed the
  ping editing's fill bug (issue 18 §1: rejected bins with a north part of 0): with the defaults
  about 4 % of the reference-layer ping-bins are rejected, in a share that varies from ping to
  ping. ``range_jitter=0, dropout_fraction=0, burst_ping_fraction=0`` is the simulator before
  those faults (same files).
- **Clocks**: the RTC field is the PC clock (UTC + `pc_clock_offset_s`), the Y2K field the
  instrument clock (UTC + 70 s); ENR files have no navigation block, so UTC comes from the
  ``$PADCP`` tags, one per ping in both logs (``$PADCP,ens,yyyymmdd,hhmmss.ss,PC−UTC``).
- **Logs** per ENR file, as VmDas writes them: ``.N1R`` with ``$GPGGA`` fixes every
  `fix_interval_s` (the simulator's AR(1) GPS error) and a ``$GPZDA`` per minute; ``.N2R`` with,
  per attitude sample, the attitude sentence (POS MV ``$PASHR`` or Ashtech ``$GPPAT`` with their
  QC fields; none in outages, where a ``$GPZDA`` takes its place) then ``$HEHDT`` (gyro, timed by
  the sentence before it), and a ``$GPZDA`` per minute. Checksums, CR LF.
- **World transforms** (`world`, :class:`adcpkit.simulate.world.WorldTransform`): the cruise
  rotated or mirrored as a whole world (track, currents, headings, gyro error, φ, β), with the
  same random draws; a mirror also negates the transducer alignment EA and the roll and swaps
  the labels of beams 1 and 2 (the athwartship pair) in every beam-coordinate noise and fault.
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
from adcpkit.io.nmea_write import ddmm_text, format_sentences, time_text
from adcpkit.io.pd0 import encode_pd0
from adcpkit.io.transform import beam_from_instrument, instrument_from_earth
from adcpkit.simulate.config import SimConfig, config_from_preset
from adcpkit.simulate.gyro import gyro_error
from adcpkit.simulate.ocean import ocean_along_track
from adcpkit.simulate.sensors import attitude_stream, bin_depths, ensembles_from_edges, gps_fixes
from adcpkit.simulate.track import ensemble_edges, kinematics
from adcpkit.simulate.world import (
    WorldTransform,
    attitude_stream_transformed,
    gps_fixes_transformed,
    transformed_world,
)

__all__ = ["write_raw_pings", "RAW_FAMILY", "RawFaults", "SimulatedPings"]

_STREAMS = ("track", "gyro", "ocean", "adcp", "bt", "gps", "attitude")

#: Fixed-leader configuration written per instrument family (firmware, beam angle, frequency).
RAW_FAMILY = {
    "os": dict(firmware_version="23.17", beam_angle=30.0, profiling_mode=10),
    "wh": dict(firmware_version="51.42", beam_angle=20.0, profiling_mode=1),
}


@dataclass(frozen=True)
class RawFaults:
    """What the ping editing has to reject (module docstring), as fractions (dimensionless).

    Attributes
    ----------
    bad_ping_fraction : float
        Pings with velocity spikes in one beam of 20 % of their bins.
    weak_ping_fraction : float
        Pings with low correlation in every bin.
    dropout_fraction : float
        Probability of a dropout (one beam of low correlation) per ping-bin outside bursts.
    burst_ping_fraction : float
        Pings in a burst, whose ping-bins drop out with a probability U(0.1, 0.4).
    range_jitter : float
        Relative standard deviation of each ping's profiling range (0: the fixed range
        ``pg_range_m`` with no fall-off of correlation before it).
    """

    bad_ping_fraction: float = 0.01
    weak_ping_fraction: float = 0.005
    dropout_fraction: float = 0.03
    burst_ping_fraction: float = 0.05
    range_jitter: float = 0.1


@dataclass(frozen=True)
class _Pings:
    """The pings' times and motion: times s since the start, UTC and clocks ns, the transducer's
    true heading (beam 3), the gyro heading, tilts, ship velocity and water depth."""

    t0: int
    t: np.ndarray
    utc: np.ndarray
    h_xdcr: np.ndarray
    gyro: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    u_ship: np.ndarray
    depth: np.ndarray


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


def _simulated_world(cfg: SimConfig, seed: int, world: WorldTransform | None, fix_interval_s: float):
    """The simulator's world for `cfg` and `seed` (the streams of :func:`adcpkit.simulate.cruise`),
    transformed by `world`: (cfg, kinematics, ocean, gyro heading, attitude stream, fixes)."""
    rngs = dict(zip(_STREAMS, (np.random.default_rng(s)
                               for s in np.random.SeedSequence(int(seed)).spawn(len(_STREAMS)))))
    kin = kinematics(cfg, rngs["track"])
    ens = ensembles_from_edges(ensemble_edges(cfg), cfg.dt)
    gy = gyro_error(cfg, kin.t, kin.heading, kin.u_ship, kin.lat, rngs["gyro"])
    oc = ocean_along_track(cfg, kin.t, kin.lon, kin.lat, kin.leg, rngs["ocean"])
    if world is not None:
        cfg, kin, gy, oc = transformed_world(world, cfg, kin, gy, oc)
    h_gyro = kin.heading + gy.total
    fix_t = np.arange(0.0, kin.t[-1], float(fix_interval_s))
    if world is None:
        att = attitude_stream(cfg, kin, h_gyro, ens, rngs["attitude"])
        fix_lon, fix_lat = gps_fixes(cfg, kin, fix_t, rngs["gps"])
    else:
        att = attitude_stream_transformed(world, cfg, kin, h_gyro, ens, rngs["attitude"])
        fix_lon, fix_lat = gps_fixes_transformed(world, cfg, kin, fix_t, rngs["gps"])
    return cfg, kin, oc, h_gyro, att, (fix_t, fix_lon, fix_lat)


def _ping_motion(cfg: SimConfig, kin, h_gyro, ping_interval_s: float, alignment_deg: float,
                 pitch_deg: float, roll_deg: float, sense: int) -> _Pings:
    """The pings every `ping_interval_s` with the world's motion interpolated to them."""
    t0 = time_from_dday(cfg.start_dday, cfg.yearbase).astype("datetime64[ns]").astype(np.int64)
    tp = np.arange(ping_interval_s, kin.t[-1] - 1.0, ping_interval_s)

    def at(x):
        if np.iscomplexobj(x):
            return np.interp(tp, kin.t, x.real) + 1j * np.interp(tp, kin.t, x.imag)
        return np.interp(tp, kin.t, x)

    pitch = pitch_deg * (0.7 * np.sin(2 * np.pi * tp / 7.3) + 0.3 * np.sin(2 * np.pi * tp / 19.7 + 1.0))
    roll = roll_deg * (0.8 * np.sin(2 * np.pi * tp / 11.1 + 0.5) + 0.2 * np.sin(2 * np.pi * tp / 5.3))
    return _Pings(t0=int(t0), t=tp, utc=t0 + np.rint(tp * 1e9).astype(np.int64),
                  h_xdcr=at(kin.heading) + alignment_deg - cfg.transducer_phase_deg,  # true heading of beam 3
                  gyro=np.mod(np.round(np.mod(at(h_gyro), 360.0), 2), 360.0),  # 0.01 degree, as the leader
                  pitch=pitch, roll=sense * roll, u_ship=at(kin.u_ship), depth=at(kin.bottom_depth))


def _profiling_range(cfg: SimConfig, n: int, faults: RawFaults, rng2) -> np.ndarray:
    """Each ping's profiling range, m from the transducer."""
    if faults.range_jitter <= 0:
        return np.full(n, float(cfg.pg_range_m))
    return cfg.pg_range_m * np.clip(1.0 + faults.range_jitter * rng2.standard_normal(n), 0.5, 1.5)


def _water_beams(cfg: SimConfig, fam: dict, p: _Pings, oc, kin, faults: RawFaults, rng, rng2,
                 perm: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict, np.ndarray]:
    """Beam velocities (n, nc, 4) m/s (NaN: bad) and correlations (counts) of the pings, with
    their faults, their counts, and the ping-bins beyond each ping's range (n, nc); beam-coordinate
    draws permuted by `perm` (a mirrored world's beam labels)."""
    n = p.t.size
    z = bin_depths(cfg)
    nc = z.size
    r0, r1 = cfg.reference_bins
    z_ref = z[r0 - 1:r1].mean()
    theta = np.deg2rad(fam["beam_angle"])
    sigma_b = cfg.ping_noise * np.sqrt(2.0) * np.sin(theta)

    def at(x):
        return np.interp(p.t, kin.t, x.real) + 1j * np.interp(p.t, kin.t, x.imag)

    U = (at(oc.reference)[:, None] + at(oc.shear)[:, None] * (z - z_ref)[None, :]
         - p.u_ship[:, None]) / cfg.amplitude
    E = np.zeros((n, nc, 4))
    E[..., 0], E[..., 1] = U.real, U.imag
    inst = instrument_from_earth(E, p.h_xdcr, p.pitch, p.roll)
    inst[..., 3] = 0.0
    beam = beam_from_instrument(inst, fam["beam_angle"])
    # the range of each ping: correlation falls and noise grows over its last quarter
    rng_m = z - cfg.transducer_depth_m
    reach = _profiling_range(cfg, n, faults, rng2)
    tail = np.clip((rng_m[None, :] - 0.75 * reach[:, None]) / (0.25 * reach[:, None]), 0.0, 1.0)
    if faults.range_jitter <= 0:
        tail[:] = 0.0
    beam += rng.normal(0.0, sigma_b, beam.shape)[..., perm] * (1.0 + 2.0 * tail ** 2)[..., None]
    corr = np.clip(rng.normal(200.0, 8.0, beam.shape)[..., perm] - 120.0 * tail[..., None], 0, 255)
    far = rng_m[None, :] > reach[:, None]
    beam[far] = np.nan
    corr[far] = 30.0
    # bottom: side-lobe garbage below depth cos(theta) where the bottom is within BT range
    lo, hi = cfg.bt_range_m
    dz = p.depth - cfg.transducer_depth_m
    bt_ok = (p.depth >= lo) & (p.depth <= hi)
    side = bt_ok[:, None] & (rng_m[None, :] + 0.5 * cfg.bin_m > dz[:, None] * np.cos(theta))
    beam[side] = rng.normal(0.0, 1.5, (int(side.sum()), 4))[:, perm]
    beam[side & (rng_m[None, :] > dz[:, None])] = np.nan
    # bad pings: spikes in one beam of 20 % of the bins
    bad = rng.uniform(size=n) < faults.bad_ping_fraction
    nb_bad = int(bad.sum())
    if nb_bad:
        rows = np.repeat(np.flatnonzero(bad), nc)
        cols = np.tile(np.arange(nc), nb_bad)
        hit = rng.uniform(size=rows.size) < 0.2
        rows, cols = rows[hit], cols[hit]
        b = perm[rng.integers(0, 4, rows.size)]
        beam[rows, cols, b] += rng.uniform(1.5, 4.0, rows.size) * rng.choice([-1.0, 1.0], rows.size)
    weak = (rng.uniform(size=n) < faults.weak_ping_fraction) & ~bad
    corr[weak] = rng.uniform(20.0, 60.0, corr[weak].shape)[..., perm]
    # dropouts: one beam of low correlation (and a noisy velocity) in single ping-bins
    n_drop = 0
    if faults.dropout_fraction > 0 or faults.burst_ping_fraction > 0:
        burst = rng2.uniform(size=n) < faults.burst_ping_fraction
        rate = np.where(burst, rng2.uniform(0.1, 0.4, n), faults.dropout_fraction)
        drop = (rng2.uniform(size=(n, nc)) < rate[:, None]) & ~far
        rows, cols = np.nonzero(drop)
        b = perm[rng2.integers(0, 4, rows.size)]
        corr[rows, cols, b] = rng2.uniform(20.0, 60.0, rows.size)
        beam[rows, cols, b] += rng2.normal(0.0, 1.0, rows.size)
        n_drop = int(rows.size)
    counts = {"n_bad_pings": nb_bad, "n_weak_pings": int(weak.sum()), "n_dropout_bins": n_drop}
    return beam, corr, counts, far


def _bottom_beams(cfg: SimConfig, fam: dict, p: _Pings, rng, perm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bottom track of the pings, beam coordinates (bottom relative to the instrument, m/s) and
    each beam's vertical range (m); NaN outside the bottom-track depth range."""
    n = p.t.size
    theta = np.deg2rad(fam["beam_angle"])
    lo, hi = cfg.bt_range_m
    bt_ok = (p.depth >= lo) & (p.depth <= hi)
    Ub = -p.u_ship / (cfg.amplitude * cfg.amplitude_bt_ratio)
    Eb = np.zeros((n, 4))
    Eb[:, 0], Eb[:, 1] = Ub.real, Ub.imag
    ib = instrument_from_earth(Eb, p.h_xdcr, p.pitch, p.roll)
    ib[:, 3] = 0.0
    noise = rng.normal(0.0, cfg.bt_ping_noise * np.sqrt(2) * np.sin(theta), (n, 4))[:, perm]
    bbt = beam_from_instrument(ib, fam["beam_angle"]) + noise
    bbt[~bt_ok] = np.nan
    dz = p.depth - cfg.transducer_depth_m
    brange = np.repeat(dz[:, None], 4, axis=1) + rng.normal(0.0, 0.5, (n, 4))[:, perm]
    brange[~bt_ok] = np.nan
    return bbt, brange


def _timed_sentences(order: int, timed) -> list:
    """Log lines ``(time ns, order, sentence)`` of ``(time ns, body)`` pairs, the checksums
    computed together (:func:`~adcpkit.io.nmea_write.format_sentences`)."""
    timed = list(timed)
    return [(t, order, s) for (t, _), s in zip(timed, format_sentences(b for _, b in timed))]


def _n1r_lines(tags: list, ft, flon, flat, t0: int) -> list:
    """The N1R log of one file: the tags, a GGA per fix, a ZDA per minute (time ns, order, text)."""
    _, gtod, _ = time_text(ft)
    la, lo_ = ddmm_text(flat, 2)[0], ddmm_text((flon + 180.0) % 360.0 - 180.0, 3)[0]
    lines = list(tags)
    lines += _timed_sentences(2, (
        (t, f"GPGGA,{h},{x},{'N' if y_ >= 0 else 'S'},{w},{'E' if e_ >= 0 else 'W'},2,10,0.9,12.0,M,-18.0,M,,")
        for t, h, x, y_, w, e_ in zip(ft, gtod, la, flat, lo_, (flon + 180.0) % 360.0 - 180.0)))
    zsel = ft[(ft - t0) % (60 * 10**9) == 0]
    zd, zt, _ = time_text(zsel)
    lines += _timed_sentences(1, ((t, f"GPZDA,{h},{d[8:10]},{d[5:7]},{d[0:4]},00,00")
                                  for t, d, h in zip(zsel, zd, zt)))
    return lines


def _n2r_lines(tags: list, att: dict, sa: np.ndarray, at_t: np.ndarray, kind: str, fixes_ns, t0: int) -> list:
    """The N2R log of one file: the tags, per attitude sample the attitude sentence (none in an
    outage) and the HDT, a ZDA per minute and wherever no attitude sentence times the HDT."""
    ad, atod, _ = time_text(at_t)
    pres = att["present"][sa]
    lines = list(tags)
    zda = ((at_t - t0) % (60 * 10**9) == 0) | ~pres
    lines += _timed_sentences(1, ((t, f"GPZDA,{h},{d[8:10]},{d[5:7]},{d[0:4]},00,00")
                                  for t, d, h, z in zip(at_t, ad, atod, zda) if z))
    lines += _timed_sentences(4, ((t, f"HEHDT,{g % 360.0:.2f},T") for t, g in zip(at_t, att["gyro_heading"][sa])))
    ah = att["heading"][sa]
    if kind == "posmv":
        acc, gams = att["acc_heading"][sa], att["gams"][sa]
        lines += _timed_sentences(3, (
            (t, f"PASHR,{h}0,{x % 360.0:.3f},T,0.000,0.000,0.00,0.010,0.010,{c:.5f},2,{int(g)}")
            for t, h, x, c, g, p in zip(at_t, atod, ah, acc, gams, pres) if p))
    else:
        ts_fix, fix_lon, fix_lat = fixes_ns
        mr, br, rq = att["mrms"][sa], att["brms"][sa], att["reacq"][sa]
        plat = np.interp(at_t, ts_fix, fix_lat)
        plon = (np.interp(at_t, ts_fix, fix_lon) + 180.0) % 360.0 - 180.0
        pla, plo = ddmm_text(plat, 2)[0], ddmm_text(plon, 3)[0]
        lines += _timed_sentences(3, (
            (t, f"GPPAT,{h},{y_},{'N' if yy >= 0 else 'S'},{w},{'E' if ww >= 0 else 'W'},12.00,"
                f"{x % 360.0:.3f},0.00,0.00,{m:.4f},{bb:.4f},{int(r)}")
            for t, h, y_, yy, w, ww, x, m, bb, r, p in zip(at_t, atod, pla, plat, plo, plon, ah, mr, br, rq, pres) if p))
    return lines


def _write_log(path: Path, lines: list, compress: bool) -> None:
    lines.sort(key=lambda r: (r[0], r[1]))
    text = ("\r\n".join(r[2] for r in lines) + "\r\n").encode("ascii")
    if compress:
        with open(path, "wb") as raw_fh, gzip.GzipFile(filename=path.with_suffix("").name, mode="wb",
                                                       fileobj=raw_fh, mtime=0, compresslevel=9) as gzf:
            gzf.write(text)
    else:
        path.write_bytes(text)


def _fixed_leader(cfg: SimConfig, fam: dict, ea: float, ping_interval_s: float) -> tuple[dict, np.ndarray]:
    """The fixed-leader attributes of the simulated instrument (alignment `ea`, degrees) and its
    bin-centre distances below the transducer (m)."""
    dist = bin_depths(cfg) - cfg.transducer_depth_m
    attrs = dict(fam, frequency=_frequency(cfg.instrument), coordinate_system="beam",
                 beam_pattern="convex", orientation="down", cell_size=float(cfg.bin_m),
                 bin1_distance=float(dist[0]), blank=float(cfg.blank_m),
                 transmit_pulse_length=float(cfg.bin_m), heading_alignment=ea,
                 pings_per_ensemble=1, time_between_pings=float(ping_interval_s),
                 coordinate_transform=0x07)
    return attrs, dist


def _write_files(out_dir: Path, stem: str, cfg: SimConfig, fam: dict, p: _Pings, arrays: tuple, att: dict,
                 fixes: tuple, ea: float, *, ping_interval_s: float, pings_per_file: int,
                 pc_clock_offset_s: float, duplicate_boundary_pings: bool, drop_files: Sequence[int],
                 compress_logs: bool, overwrite: bool) -> dict[str, list[Path]]:
    """The ENR files of the pings (`arrays`: beam velocity, correlation, percent good, bottom
    track, its ranges, echo intensity or None) with their N1R/N2R logs; the paths written, in time order."""
    beam, corr, pg, bbt, brange, amp = arrays
    fix_t, fix_lon, fix_lat = fixes
    n = p.t.size
    t0 = p.t0
    pc = p.utc + int(round(pc_clock_offset_s * 1e9))
    inst_clock = p.utc + 70 * 10**9
    ens_no = np.arange(1, n + 1)
    out_dir.mkdir(parents=True, exist_ok=True)
    files: dict[str, list[Path]] = {"enr": [], "n1r": [], "n2r": []}
    attrs, dist = _fixed_leader(cfg, fam, ea, ping_interval_s)
    ts_att = t0 + np.rint(att["time"] * 1e9).astype(np.int64)
    ts_fix = t0 + np.rint(fix_t * 1e9).astype(np.int64)
    for k in range(int(np.ceil(n / pings_per_file))):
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
                "heading": ("time", p.gyro[sl]),
                "pitch": ("time", p.pitch[sl]),
                "roll": ("time", p.roll[sl]),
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
        gz = ".gz" if compress_logs else ""
        paths = [out_dir / f"{stem}_{k:03d}_000000.{ext}" for ext in ("ENR", f"N1R{gz}", f"N2R{gz}")]
        for path in paths:
            check_writable(path, overwrite)
        paths[0].write_bytes(encode_pd0(ds))
        # the logs cover the file's time span
        lo_ns, hi_ns = p.utc[a] - int(ping_interval_s * 1e9), p.utc[b - 1]
        pday, ptod, _ = time_text(pc[sl])
        tags = [(p.utc[i], 0, f"$PADCP,{ens_no[i]},{d.replace('-', '')},{h},{pc_clock_offset_s:.2f}")
                for i, d, h in zip(range(a, b), pday, ptod)]
        sel = (ts_fix > lo_ns) & (ts_fix <= hi_ns)
        _write_log(paths[1], _n1r_lines(tags, ts_fix[sel], fix_lon[sel], fix_lat[sel], t0), compress_logs)
        sa = (ts_att > lo_ns) & (ts_att <= hi_ns)
        _write_log(paths[2], _n2r_lines(tags, att, sa, ts_att[sa], cfg.attitude_kind, (ts_fix, fix_lon, fix_lat), t0),
                   compress_logs)
        for key, path in zip(("enr", "n1r", "n2r"), paths):
            files[key].append(path)
    return files


def write_raw_pings(directory: str | os.PathLike, preset: str = "modern", seed: int = 0, *,
                    stem: str = "rawsim", ping_interval_s: float = 2.0,
                    pings_per_file: int = 3600, alignment_deg: float = 45.0,
                    pitch_deg: float = 2.0, roll_deg: float = 4.0,
                    bad_ping_fraction: float = 0.01, weak_ping_fraction: float = 0.005,
                    dropout_fraction: float = 0.03, burst_ping_fraction: float = 0.05,
                    range_jitter: float = 0.1, pc_clock_offset_s: float = 2.5, fix_interval_s: float = 1.0,
                    duplicate_boundary_pings: bool = False, drop_files: Sequence[int] = (),
                    compress_logs: bool = False, world: WorldTransform | None = None,
                    overwrite: bool = False, echo: bool = False,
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
        Fraction of pings with velocity spikes (dimensionless, 0.01).
    weak_ping_fraction : float, keyword-only
        Fraction of pings with low correlation throughout (dimensionless, 0.005).
    dropout_fraction : float, keyword-only
        Probability of a dropout (one beam of low correlation) per ping-bin outside bursts
        (dimensionless, 0.03).
    burst_ping_fraction : float, keyword-only
        Fraction of pings in a burst of dropouts (dimensionless, 0.05).
    range_jitter : float, keyword-only
        Relative standard deviation of each ping's profiling range (dimensionless, 0.1; 0: a
        fixed range with no fall-off before it).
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
    world : WorldTransform, optional, keyword-only
        Rotate or mirror the simulated world (module docstring); None (default): as simulated.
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
        ``ping_interval_s``, ``alignment_deg``, ``n_pings``, ``n_bad_pings``, ``n_weak_pings``,
        ``n_dropout_bins``.
    """
    from adcpkit.simulate import cruise as simulate_cruise

    if not 0.2 <= ping_interval_s <= 30.0:
        raise ValueError(f"ping_interval_s must be within [0.2, 30] s; found {ping_interval_s!r}")
    faults = RawFaults(bad_ping_fraction, weak_ping_fraction, dropout_fraction, burst_ping_fraction, range_jitter)
    cfg, kin, oc, h_gyro, att, (fix_t, fix_lon, fix_lat) = _simulated_world(
        config_from_preset(preset, **overrides), seed, world, fix_interval_s)
    _, truth = simulate_cruise(preset, seed, world=world, **overrides)
    w = world or WorldTransform()
    ea = float(w.angle(alignment_deg))
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 9]).generate_state(1)[0])
    rng2 = np.random.default_rng(np.random.SeedSequence([int(seed), 10]))
    family = "os" if cfg.instrument.startswith("os") else "wh"
    fam = RAW_FAMILY[family]
    p = _ping_motion(cfg, kin, h_gyro, ping_interval_s, ea, pitch_deg, roll_deg, w.sense)
    beam, corr, counts, far = _water_beams(cfg, fam, p, oc, kin, faults, rng, rng2, w.beams)
    pg = np.where(np.isfinite(beam), 100, 0).astype(np.uint8)
    amp, echo_counts = None, {}
    if echo:  # its own random stream: the rest of the simulation is the same without it
        from adcpkit.simulate.echo import echo_intensity
        erng = np.random.default_rng(np.random.SeedSequence([int(seed), 11]).generate_state(1)[0])
        amp, beam, echo_counts = echo_intensity(erng, beam, bin_depths(cfg) - cfg.transducer_depth_m,
                                                float(cfg.bin_m), p.depth - cfg.transducer_depth_m, far,
                                                np.abs(p.u_ship), fam["beam_angle"])
    bbt, brange = _bottom_beams(cfg, fam, p, rng, w.beams)
    n = p.t.size
    truth = truth.copy()
    truth.attrs.update(ping_interval_s=float(ping_interval_s), alignment_deg=ea, n_pings=int(n),
                       raw_pitch_deg=float(pitch_deg), raw_roll_deg=float(roll_deg), **counts, **echo_counts)
    if sink is not None:
        attrs, dist = _fixed_leader(cfg, fam, ea, ping_interval_s)
        att_ns = dict(att, time_ns=p.t0 + np.rint(att["time"] * 1e9).astype(np.int64))
        sim = SimulatedPings(cfg, p.utc, np.arange(1, n + 1), beam, corr.astype(np.uint8), pg, amp, p.gyro,
                             p.pitch, p.roll, bbt, brange, float(cfg.transducer_depth_m), dist, attrs,
                             p.t0 + np.rint(fix_t * 1e9).astype(np.int64), fix_lon, fix_lat, att_ns,
                             dict(directory=directory, preset=preset, seed=seed, stem=stem,
                                  ping_interval_s=ping_interval_s, pings_per_file=pings_per_file,
                                  compress_logs=compress_logs, overwrite=overwrite, drop_files=tuple(drop_files)))
        return sink(sim), truth
    files = _write_files(Path(directory), stem, cfg, fam, p, (beam, corr, pg, bbt, brange, amp), att,
                         (fix_t, fix_lon, fix_lat), ea, ping_interval_s=ping_interval_s,
                         pings_per_file=pings_per_file, pc_clock_offset_s=pc_clock_offset_s,
                         duplicate_boundary_pings=duplicate_boundary_pings, drop_files=drop_files,
                         compress_logs=compress_logs, overwrite=overwrite)
    return files, truth
