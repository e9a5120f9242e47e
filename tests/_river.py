"""Synthetic river surveys with adaptive cells, written with adcpkit's PD0 writer (issue 18 §4).

:func:`write_river_survey` writes one PD0 file of a boat crossing a river back and forth over a
channel whose depth varies across it; the instrument adapts its cell size and count to the depth
on every ensemble, as StreamPro, RiverPro and RiverRay do. Two flavours:

- ``"winriver"``: ship coordinates, the variable-leader heading, the ADCP clock on local time
  (UTC − 4 h), a GGA sentence per ensemble in a WinRiver II raw NMEA text block (0x2101);
- ``"vmdas"``: the same ensembles with a VmDas navigation block (fix times and positions, the PC
  clock offset) instead of the NMEA blocks (for ``read_vmdas``, ``.ENX``).

Measurement model (method notes eq. 2.1 with a perfect compass): in ship coordinates the water
relative to the boat is ``(1/A)·e^{−iφ}·U_rel·e^{+ih}`` and RDI's bottom track ``−(1/A_bt)·
e^{−iφ}·U_boat·e^{+ih}`` (starboard + i·forward), so a bottom-track calibration must return
``A_bt`` and ``φ``. GPS fixes carry white noise of ``gps_sigma_m`` per component.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from adcpkit.io.pd0 import write_pd0

#: Instruments: firmware, frequency code (kHz), transducer depth (m), cell sizes by depth
#: ((largest depth, cell size) pairs, m), the deepest water (m), the channel width (m).
FAMILIES = {
    "streampro": dict(firmware_version="31.12", frequency=2400, transducer_depth=0.15,
                      cells=((1.5, 0.1), (3.0, 0.2), (99.0, 0.3)), depth_max=4.5, width=60.0),
    "riverpro": dict(firmware_version="56.02", frequency=1200, transducer_depth=0.25,
                     cells=((3.0, 0.25), (8.0, 0.5), (99.0, 1.0)), depth_max=14.0, width=200.0),
}


def _ddmm(x: float, width: int) -> str:
    a = abs(x)
    d = int(np.floor(a))
    return f"{d:0{width}d}{(a - d) * 60.0:09.6f}"


def _gga(t: np.datetime64, lat: float, lon: float) -> str:
    tod = (t - t.astype("datetime64[D]")).astype("timedelta64[ms]").astype(np.int64) / 1000.0
    hh, mm, ss = int(tod // 3600), int(tod % 3600 // 60), tod % 60
    body = (f"GPGGA,{hh:02d}{mm:02d}{ss:05.2f},{_ddmm(lat, 2)},{'N' if lat >= 0 else 'S'},"
            f"{_ddmm(lon, 3)},{'E' if lon >= 0 else 'W'},2,12,0.8,10.0,M,-20.0,M,,")
    cs = 0
    for c in body.encode():
        cs ^= c
    return f"${body}*{cs:02X}\r\n"


def write_river_survey(path, *, family: str = "riverpro", flavor: str = "winriver", seed: int = 0,
                       amplitude_bt: float = 1.004, phase_deg: float = 1.5, amplitude: float = 1.0,
                       n_crossings: int = 4, boat_speed: float = 1.2, gps_sigma_m: float = 0.1,
                       ensemble_seconds: float = 1.0) -> dict:
    """Write a synthetic adaptive-cell river survey (module docstring) to `path`.

    Parameters
    ----------
    path : path-like
        The PD0 file to write.
    family : {"riverpro", "streampro"}
        Instrument (:data:`FAMILIES`).
    flavor : {"winriver", "vmdas"}
        WinRiver II raw NMEA blocks or a VmDas navigation block.
    seed : int
        Random seed.
    amplitude_bt, phase_deg, amplitude : float
        Truth: bottom-track scale factor, misalignment (degrees counter-clockwise), water-track
        scale factor.
    n_crossings : int
        Bank-to-bank crossings.
    boat_speed : float
        Boat speed over ground across the river, m/s.
    gps_sigma_m : float
        GPS noise per component, m.
    ensemble_seconds : float
        Ensemble interval, s.

    Returns
    -------
    dict
        ``amplitude_bt``, ``phase_deg``, ``amplitude``, ``n_ensembles``, ``cell_sizes`` (the
        distinct cell sizes, m), ``cell_counts`` (the distinct counts), ``path``.
    """
    fam = FAMILIES[family]
    rng = np.random.default_rng(seed)
    W, td = fam["width"], fam["transducer_depth"]
    # crossings at boat_speed, 15-s turns of 180 degrees at each bank
    t_cross, t_turn = W / boat_speed, 15.0
    period = t_cross + t_turn
    n = int(n_crossings * period / ensemble_seconds)
    t = (np.arange(n) + 1) * ensemble_seconds
    phase = t % period
    k = (t // period).astype(int)
    going = phase < t_cross
    north = np.where(k % 2 == 0, 1.0, -1.0)
    turn = np.clip((phase - t_cross) / t_turn, 0.0, 1.0)  # 0..1 through a turn
    # heading: 0 (north) or 180, turning clockwise through east on odd turns
    h = np.where(going, np.where(north > 0, 0.0, 180.0),
                 np.where(north > 0, 180.0 * turn, 180.0 + 180.0 * turn)) % 360.0
    speed = np.where(going, boat_speed, 0.6 * boat_speed)
    U_boat = speed * np.exp(1j * np.deg2rad(90.0 - h)) + 0.05 * rng.standard_normal(n)
    # across-river position y (0 at the south bank), integrated; depth across the channel
    y = np.clip(np.cumsum(U_boat.imag) * ensemble_seconds, 0.0, W)
    depth = 0.6 + (fam["depth_max"] - 0.6) * np.sqrt(np.clip(1.0 - (2.0 * y / W - 1.0) ** 2, 0.0, 1.0))
    depth = depth * (1.0 + 0.03 * np.sin(2 * np.pi * t / 47.0))
    # adaptive cells: the size by depth, the count down to the bottom (the side-lobe cells
    # included, as the instrument records them)
    size = np.array([next(c for d, c in fam["cells"] if dd <= d) for dd in depth])
    blank = 0.5 * size
    bin1 = blank + 0.5 * size
    count = np.maximum(1, np.floor((depth - td - bin1) / size).astype(int))
    nc = int(count.max())
    j = np.arange(nc)
    dist = bin1[:, None] + size[:, None] * j[None, :]
    have = j[None, :] < count[:, None]
    z = td + dist
    # water: 0.8 m/s eastward (downstream), a 1/6-power profile, a little noise
    U_w = 0.8 * np.clip(1.0 - z / depth[:, None], 0.02, 1.0) ** (1 / 6) + 0.0j
    U_rel = U_w - U_boat[:, None]
    rot = np.exp(1j * np.deg2rad(h))[:, None]  # earth -> ship (starboard + i forward)
    S = np.exp(-1j * np.deg2rad(phase_deg)) * U_rel * rot / amplitude
    S = S + 0.03 * (rng.standard_normal(S.shape) + 1j * rng.standard_normal(S.shape))
    vel = np.full((n, nc, 4), np.nan)
    vel[..., 0], vel[..., 1] = S.real, S.imag
    vel[..., 2] = 0.01 * rng.standard_normal((n, nc))
    vel[..., 3] = 0.02 * rng.standard_normal((n, nc))
    vel[~have] = np.nan
    B = -np.exp(-1j * np.deg2rad(phase_deg)) * U_boat * rot[:, 0] / amplitude_bt
    B = B + 0.005 * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    bt = np.stack([B.real, B.imag, np.zeros(n), 0.005 * rng.standard_normal(n)], axis=1)
    brange = (depth - td)[:, None] + 0.02 * rng.standard_normal((n, 4))
    # positions: 45.5 N, 73.6 W, y north; x east from the boat's east velocity
    x = np.cumsum(U_boat.real) * ensemble_seconds
    lat0, lon0 = 45.5, -73.6
    m_lat, m_lon = 111132.0, 111320.0 * np.cos(np.deg2rad(lat0))
    lat = lat0 + (y + gps_sigma_m * rng.standard_normal(n)) / m_lat
    lon = lon0 + (x + gps_sigma_m * rng.standard_normal(n)) / m_lon
    utc = np.datetime64("2023-07-12T14:00:00", "ns") + (t * 1e9).astype("timedelta64[ns]")
    data = {
        "velocity": (("time", "depth_cell", "beam"), vel),
        "correlation": (("time", "depth_cell", "beam"), np.where(have[..., None], 120, 0) * np.ones((1, 1, 4))),
        "percent_good": (("time", "depth_cell", "beam"), np.stack(
            [np.zeros((n, nc)), np.zeros((n, nc)), np.zeros((n, nc)), np.where(have, 100.0, 0.0)], axis=-1)),
        "heading": ("time", h),
        "pitch": ("time", 0.5 * np.sin(2 * np.pi * t / 5.0)),
        "roll": ("time", 0.8 * np.sin(2 * np.pi * t / 3.7)),
        "transducer_depth": ("time", np.full(n, td)),
        "bt_velocity": (("time", "beam"), bt),
        "bt_range": (("time", "beam"), brange),
        "cell_size": ("time", size),
        "blank": ("time", blank),
        "bin1_distance": ("time", bin1),
        "n_cells_used": ("time", count),
    }
    if flavor == "winriver":
        clock = utc - np.timedelta64(4, "h")  # the laptop's local time
        data["nmea_text"] = ("time", np.array([_gga(ti, la, lo) for ti, la, lo in zip(utc, lat, lon)], object))
    elif flavor == "vmdas":
        clock = utc + np.timedelta64(2, "s")  # the PC clock, 2 s ahead of UTC
        data.update({
            "rtc_time": ("time", clock), "nav_time_first": ("time", utc), "nav_time_last": ("time", utc),
            "nav_lat_first": ("time", lat), "nav_lon_first": ("time", lon),
            "nav_lat_last": ("time", lat), "nav_lon_last": ("time", lon),
            "nav_pc_clock_offset": ("time", np.full(n, 2.0)),
        })
    else:
        raise ValueError(f"flavor must be 'winriver' or 'vmdas'; found {flavor!r}")
    ds = xr.Dataset(data, coords={"time": clock})
    ds.attrs = {"coordinate_system": "ship", "firmware_version": fam["firmware_version"],
                "frequency": fam["frequency"], "beam_angle": 20.0, "cell_size": float(size[0]),
                "blank": float(blank[0]), "bin1_distance": float(bin1[0]),
                "time_between_pings": float(ensemble_seconds), "coordinate_transform": 0x17}
    path = Path(path)
    write_pd0(path, ds)
    return {"amplitude_bt": amplitude_bt, "phase_deg": phase_deg, "amplitude": amplitude, "n_ensembles": n,
            "cell_sizes": np.unique(size), "cell_counts": np.unique(count), "path": path}
