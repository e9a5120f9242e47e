"""Write minimal TRDI PD0 files: the inverse of :func:`adcpkit.io.pd0.read_pd0`.

Entry points: :func:`write_pd0`, :func:`encode_pd0`, :func:`encode_pd0_ensembles`, and the error
:class:`PD0EncodeError`.

Each ensemble holds a header, fixed leader (``0x0000``, 59 bytes, Workhorse layout), variable
leader (``0x0080``, 65 bytes with the Y2K clock), velocity (``0x0100``), and, when the Dataset
has them, correlation (``0x0200``), echo intensity (``0x0300``), percent good (``0x0400``),
bottom track (``0x0600``, 85 bytes with the range MSB), the VmDas navigation block
(``0x2000``, 78 bytes) and a WinRiver II raw NMEA text block (``0x2101``), then the checksum. The input is a Dataset in the layout that
:func:`~adcpkit.io.pd0.read_pd0` returns (same variable names, units and attributes), so that
``read_pd0(write_pd0(path, ds))`` gives back ``ds`` to the resolution of the format
(1 mm/s, 0.01 degree, 0.01 s, 1 cm; positions to 180/2**31 degree). The encoding is vectorised:
one structured array per block type, ensembles as rows of one byte matrix.

Used to make test files and simulated raw files; it is not a full VmDas emulator (no STA/LTA
averaging metadata, no 0x7F79 records).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import xarray as xr

from adcpkit.exceptions import AdcpkitError, MissingVariableError
from adcpkit.io.files import check_writable, write_atomically
from adcpkit.io.pd0.layouts import (
    BEAM_ANGLES,
    BOTTOM_TRACK,
    COORDS,
    CORRELATION,
    ECHO_INTENSITY,
    FIXED_LEADER,
    FREQ_KHZ,
    NAVIGATION,
    PERCENT_GOOD,
    RAW_NMEA_IDS,
    VARIABLE_LEADER,
    VELOCITY,
    WRITE_BOTTOM_TRACK,
    WRITE_FIXED_LEADER,
    WRITE_NAVIGATION,
    WRITE_VARIABLE_LEADER,
)

__all__ = ["PD0EncodeError", "encode_pd0", "encode_pd0_ensembles", "write_pd0"]


class PD0EncodeError(AdcpkitError):
    """A value cannot be represented in a PD0 field (out of range or wrong shape)."""


# the codes of the fixed leader (the inverses of the reader's tables)
_FREQ_CODE = {f: k for k, f in enumerate(FREQ_KHZ)}
_ANGLE_CODE = {a: k for k, a in enumerate(BEAM_ANGLES[:3])}
_COORD_CODE = {c: k for k, c in enumerate(COORDS)}


def _get(ds: xr.Dataset, name: str, default, n: int) -> np.ndarray:
    """Values of variable `name`, else `default` broadcast to `n` ensembles."""
    if name in ds:
        return np.asarray(ds[name].values)
    return np.broadcast_to(np.asarray(default), (n,))


def _int(x, lo: int, hi: int, name: str, fill: int | None = None) -> np.ndarray:
    """Round to integers in [lo, hi]; NaN -> `fill` (error when `fill` is None)."""
    x = np.asarray(x, dtype=float)
    bad = ~np.isfinite(x)
    if bad.any() and fill is None:
        raise PD0EncodeError(f"{name} has {int(bad.sum())} NaN values and no fill value in PD0")
    r = np.rint(np.where(bad, 0, x))
    if r.size and (r.min() < lo or r.max() > hi):
        raise PD0EncodeError(
            f"{name} out of the PD0 range [{lo}, {hi}] (found {r.min():g} to {r.max():g} in "
            f"field units); check the units")
    r = r.astype(np.int64)
    if fill is not None:
        r[bad] = fill
    return r


def _calendar(t: np.ndarray, name: str):
    """(year, month, day, hour, minute, second, hundredth) of times `t`; error on NaT."""
    t = np.asarray(t).astype("datetime64[ns]")
    if np.isnat(t).any():
        raise PD0EncodeError(f"{name} has NaT values; PD0 clocks need a time for every ensemble")
    day = t.astype("datetime64[D]")
    ym = day.astype("datetime64[M]")
    year = ym.astype(np.int64) // 12 + 1970
    month = ym.astype(np.int64) % 12 + 1
    dom = (day - ym.astype("datetime64[D]")).astype(np.int64) + 1
    ns = (t - day.astype("datetime64[ns]")).astype(np.int64)
    cs = np.rint(ns / 1e7).astype(np.int64)  # hundredths of a second
    sec = cs // 100
    return year, month, dom, sec // 3600, sec // 60 % 60, sec % 60, cs % 100


def _system_configuration(a: dict, freq: int, angle: float) -> int:
    """The system configuration word of the attributes `a` (frequency, beam pattern, facing,
    angle, and the fixed sensor and beam configuration bits)."""
    return (_FREQ_CODE[freq] | (8 if a.get("beam_pattern", "convex") == "convex" else 0)
            | (0x80 if a.get("orientation", "down") == "up" else 0) | 0x40
            | (_ANGLE_CODE.get(angle, 3) << 8) | (4 << 12))


def _cell_layout(ds: xr.Dataset, a: dict, nc: int) -> tuple[float, float]:
    """(cell size, bin-1 distance), m: from the attributes, else the ``cell_distance``
    coordinate, else the blank and 1 m cells."""
    if "cell_distance" in ds.coords and nc > 1:
        dist = ds["cell_distance"].values
        cell = float(a.get("cell_size", dist[1] - dist[0]))
        bin1 = float(a.get("bin1_distance", dist[0]))
    else:
        cell = float(a.get("cell_size", 1.0))
        bin1 = float(a.get("bin1_distance", float(a.get("blank", 1.0)) + cell))
    return cell, bin1


def _fixed_leader(ds: xr.Dataset, n: int, nc: int, nb: int) -> np.ndarray:
    """The fixed leaders (``0x0000``) of `n` ensembles, from the attributes and the
    per-ensemble ``orientation``, ``cell_size``, ``blank``, ``bin1_distance``."""
    a = ds.attrs
    fl = np.zeros(n, WRITE_FIXED_LEADER)
    fl["id"] = FIXED_LEADER
    fw, _, rev = str(a.get("firmware_version", "51.42")).partition(".")
    fl["fw"], fl["rev"] = int(fw), int(rev or 0)
    freq = int(a.get("frequency", 300))
    angle = float(a.get("beam_angle", 20.0))
    if freq not in _FREQ_CODE:
        raise PD0EncodeError(f"frequency {freq} kHz has no PD0 code; use one of {sorted(_FREQ_CODE)}")
    coord = str(a.get("coordinate_system", "earth"))
    if coord not in _COORD_CODE:
        raise PD0EncodeError(f"coordinate_system {coord!r} is not one of {list(_COORD_CODE)}")
    cfg = _system_configuration(a, freq, angle)
    if "orientation" in ds:  # per-ensemble beam facing
        up = np.asarray(ds["orientation"].values).astype(str) == "up"
        fl["cfg"] = (cfg & ~0x80) | np.where(up, 0x80, 0)
    else:
        fl["cfg"] = cfg
    fl["lag"] = 7
    fl["nbeams"], fl["ncells"] = nb, nc
    fl["pings"] = int(a.get("pings_per_ensemble", 1))
    cell, bin1 = _cell_layout(ds, a, nc)
    fl["cell"] = _int(_get(ds, "cell_size", cell, n) * 100, 1, 65535, "cell_size")
    fl["blank"] = _int(_get(ds, "blank", float(a.get("blank", 1.0)), n) * 100, 0, 65535, "blank")
    fl["mode"] = int(a.get("profiling_mode", 1))
    fl["corr_thr"] = int(a.get("correlation_threshold", 64))
    fl["err_max"] = _int(float(a.get("error_velocity_maximum", 2.0)) * 1000, 0, 65535,
                         "error_velocity_maximum")
    tpp = _int(float(a.get("time_between_pings", 1.0)) * 100, 0, 255 * 6000, "time_between_pings")
    fl["tpp"] = (tpp // 6000, tpp // 100 % 60, tpp % 100)
    ex = int(a.get("coordinate_transform", (4 if coord in ("ship", "earth") else 0) | 1))
    fl["ex"] = (ex & ~0x18) | (_COORD_CODE[coord] << 3)
    fl["ea"] = _int(float(a.get("heading_alignment", 0.0)) * 100, -18000, 18000, "heading_alignment")
    fl["eb"] = _int(float(a.get("heading_bias", 0.0)) * 100, -18000, 18000, "heading_bias")
    fl["ez"], fl["sensors"] = 0x7D, 0x3D
    fl["bin1"] = _int(_get(ds, "bin1_distance", bin1, n) * 100, 0, 65535, "bin1_distance")
    fl["xmit"] = _int(float(a.get("transmit_pulse_length", cell)) * 100, 0, 65535,
                      "transmit_pulse_length")
    fl["serial"] = int(a.get("serial_number", 0))
    fl["angle"] = int(round(angle))
    return fl


def _variable_leader(ds: xr.Dataset, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The variable leaders (``0x0080``) of `n` ensembles; with the ensemble numbers and the
    RTC times written (the navigation block repeats them)."""
    vl = np.zeros(n, WRITE_VARIABLE_LEADER)
    vl["id"] = VARIABLE_LEADER
    ensn = _int(_get(ds, "ensemble_number", np.arange(1, n + 1), n), 0, 2**24 - 1, "ensemble_number")
    vl["ens"], vl["ens_msb"] = ensn & 0xFFFF, ensn >> 16
    time = ds["time"].values
    rtc = ds["rtc_time"].values if "rtc_time" in ds else time
    y, mo, d, h, mi, s, c = _calendar(rtc, "rtc_time")
    vl["rtc"] = np.stack([y % 100, mo, d, h, mi, s, c], axis=1)
    y, mo, d, h, mi, s, c = _calendar(time, "time")
    vl["y2k"] = np.stack([y // 100, y % 100, mo, d, h, mi, s, c], axis=1)
    vl["c"] = _int(_get(ds, "sound_speed", 1500.0, n), 0, 65535, "sound_speed")
    vl["depth"] = _int(_get(ds, "transducer_depth", 0.0, n) * 10, 0, 65535, "transducer_depth")
    vl["heading"] = _int(np.mod(_get(ds, "heading", 0.0, n), 360.0) * 100 % 36000, 0, 35999, "heading")
    vl["pitch"] = _int(_get(ds, "pitch", 0.0, n) * 100, -32767, 32767, "pitch")
    vl["roll"] = _int(_get(ds, "roll", 0.0, n) * 100, -32767, 32767, "roll")
    vl["salinity"] = _int(_get(ds, "salinity", 35.0, n), 0, 65535, "salinity")
    vl["temp"] = _int(_get(ds, "temperature", 10.0, n) * 100, -32767, 32767, "temperature")
    vl["status"] = _int(_get(ds, "error_status", 0, n), 0, 2**32 - 1, "error_status")
    vl["pressure"] = _int(_get(ds, "pressure", 0.0, n) * 1000, -2**31, 2**31 - 1, "pressure")
    return vl, ensn, rtc


def _cell_block(bid: int, values, scale: float, dtype: str, fill: int, lo: int, hi: int,
                name: str) -> np.ndarray:
    """A cells x beams block of `values` (time, depth_cell, beam) times `scale`, as bytes."""
    n = values.shape[0]
    raw = _int(np.asarray(values, float) * scale, lo, hi, name, fill).astype(dtype)
    out = np.empty((n, 2 + raw[0].nbytes), np.uint8)
    out[:, 0], out[:, 1] = bid & 0xFF, bid >> 8
    out[:, 2:] = raw.reshape(n, -1).view(np.uint8)
    return out


def _bottom_track(ds: xr.Dataset, n: int) -> np.ndarray:
    """The bottom-track blocks (``0x0600``): RDI's sign, ranges with their MSB."""
    bt = np.zeros(n, WRITE_BOTTOM_TRACK)
    bt["id"], bt["pings"] = BOTTOM_TRACK, 1
    btv = ds["bt_velocity"].transpose("time", "beam").values
    btr = (ds["bt_range"].transpose("time", "beam").values if "bt_range" in ds
           else np.full(btv.shape, np.nan))
    k = min(4, btv.shape[1])
    bt["vel"][:, :k] = _int(btv[:, :k] * 1000, -32767, 32767, "bt_velocity (m/s)", -32768)
    bt["vel"][:, k:] = -32768
    rng = _int(btr[:, :k] * 100, 0, 2**24 - 1, "bt_range (m)", 0)
    bt["range"][:, :k], bt["range_msb"][:, :k] = rng & 0xFFFF, rng >> 16
    for f, name in (("corr", "bt_correlation"), ("amp", "bt_amplitude"), ("pg", "bt_percent_good")):
        if name in ds:
            bt[f][:, :k] = _int(ds[name].transpose("time", "beam").values[:, :k], 0, 255, name, 0)
    return bt


def _navigation(ds: xr.Dataset, n: int, ensn: np.ndarray, rtc: np.ndarray) -> np.ndarray:
    """The VmDas navigation blocks (``0x2000``) from the ``nav_*`` variables."""
    nav = np.zeros(n, WRITE_NAVIGATION)
    nav["id"] = NAVIGATION
    tl = ds["nav_time_last"].values.astype("datetime64[ns]")
    tf = ds["nav_time_first"].values.astype("datetime64[ns]") if "nav_time_first" in ds else tl
    y, mo, d, *_ = _calendar(tl, "nav_time_last")
    nav["year"], nav["month"], nav["day"] = y, mo, d
    day = tl.astype("datetime64[D]").astype("datetime64[ns]")
    for field, t in (("t_first", tf), ("t_last", tl)):
        tod = np.mod((t - day).astype(np.int64), 86_400 * 10**9)
        nav[field] = np.rint(tod / 1e5).astype(np.int64)
    off = _get(ds, "nav_pc_clock_offset", 0.0, n)
    nav["offset"] = _int(np.asarray(off, float) * 1000, -2**31, 2**31 - 1, "nav_pc_clock_offset")
    bam32 = 2**31 / 180.0
    for field, name in (("lat_first", "nav_lat_first"), ("lon_first", "nav_lon_first"),
                        ("lat_last", "nav_lat_last"), ("lon_last", "nav_lon_last")):
        src = name if name in ds else name.replace("_first", "_last")
        v = np.asarray(ds[src].values, float)
        v = np.where(v >= 180.0, v - 360.0, v) if field.startswith("lon") else v
        nav[field] = _int(v * bam32, -2**31, 2**31 - 1, name)
    bam16 = 2**15 / 180.0
    nav["avg_speed"] = _int(_get(ds, "nav_avg_speed", 0.0, n) * 1000, -32767, 32767, "nav_avg_speed")
    nav["smg"] = _int(_get(ds, "nav_speed_made_good", 0.0, n) * 1000, -32767, 32767,
                      "nav_speed_made_good")
    for field, name in (("avg_track", "nav_avg_track"), ("dmg", "nav_direction_made_good"),
                        ("heading", "nav_heading")):
        nav[field] = _int(np.mod(_get(ds, name, 0.0, n), 360.0) * bam16, 0, 65536, name) % 65536
    nav["pitch"] = _int(_get(ds, "nav_pitch", 0.0, n) * bam16, -32768, 32767, "nav_pitch")
    nav["roll"] = _int(_get(ds, "nav_roll", 0.0, n) * bam16, -32768, 32767, "nav_roll")
    nav["flags"] = _int(_get(ds, "nav_flags", 0x0623, n), 0, 65535, "nav_flags")
    nav["adcp_ens"] = ensn
    y, mo, d, h, mi, s, c = _calendar(rtc, "rtc_time")
    nav["adcp_year"], nav["adcp_month"], nav["adcp_day"] = y, mo, d
    nav["adcp_t"] = ((h * 60 + mi) * 60 + s) * 100 + c
    return nav


def _raw_nmea(text: np.ndarray) -> np.ndarray:
    """WinRiver II raw NMEA text blocks (``0x2101``: ID, 2-byte text length, the sentence), one
    per ensemble, padded with NUL to the longest (an empty text: a block without sentence)."""
    raw = [str(t).encode("ascii") if isinstance(t, str) else b"" for t in text]
    out = np.zeros((len(raw), 4 + max([len(r) for r in raw] + [1])), np.uint8)
    out[:, 0], out[:, 1] = RAW_NMEA_IDS[0] & 0xFF, RAW_NMEA_IDS[0] >> 8
    for i, r in enumerate(raw):
        out[i, 2], out[i, 3] = len(r) & 0xFF, len(r) >> 8
        out[i, 4:4 + len(r)] = np.frombuffer(r, np.uint8)
    return out


def _ensembles(blocks: list[np.ndarray]) -> list[bytes]:
    """Whole ensembles (header, the blocks in order, checksum) from per-ensemble byte rows."""
    n = blocks[0].shape[0]
    ndt = len(blocks)
    hlen = 6 + 2 * ndt
    sizes = [blk.shape[1] for blk in blocks]
    offsets = np.cumsum([hlen] + sizes[:-1])
    nbytes = hlen + sum(sizes)
    if nbytes + 2 > 65535:
        raise PD0EncodeError(f"an ensemble of {nbytes} bytes does not fit PD0's 16-bit byte count")
    header = np.zeros((n, hlen), np.uint8)
    header[:, 0] = header[:, 1] = 0x7F
    header[:, 2], header[:, 3] = nbytes & 0xFF, nbytes >> 8
    header[:, 5] = ndt
    header[:, 6:] = np.asarray(offsets, "<u2").view(np.uint8)
    ens = np.concatenate([header] + blocks + [np.zeros((n, 2), np.uint8)], axis=1)
    cs = ens[:, :nbytes].sum(axis=1, dtype=np.uint64) % 65536
    ens[:, nbytes], ens[:, nbytes + 1] = cs & 0xFF, cs >> 8
    return [row.tobytes() for row in ens]


def _by_cell_count(ds: xr.Dataset, used: np.ndarray) -> list[bytes]:
    """Adaptive cells: the ensembles of each cell count encoded with that count (the
    velocities beyond it dropped), back in time order."""
    out: list[bytes] = [b""] * used.size
    for k in np.unique(used).tolist():
        sel = np.flatnonzero(used == k)
        part = ds.isel(time=sel, depth_cell=slice(0, k)).drop_vars(
            ["n_cells_used", "distance"], errors="ignore")
        for i, e in zip(sel.tolist(), encode_pd0_ensembles(part)):
            out[i] = e
    return out


def encode_pd0_ensembles(ds: xr.Dataset) -> list[bytes]:
    """Encode each ensemble of a :func:`~adcpkit.io.pd0.read_pd0`-style Dataset as PD0 bytes.

    Parameters
    ----------
    ds : xarray.Dataset
        Ensembles on dim ``time`` with ``velocity`` (time, depth_cell, beam), m/s, and a
        ``time`` coordinate (written to both the RTC and the Y2K clock; ``rtc_time``, if present,
        goes to the RTC field instead). Optional: ``correlation``, ``echo_intensity``,
        ``percent_good`` (counts/percent, 0-255), ``heading``, ``pitch``, ``roll`` (degrees),
        ``temperature`` (degC), ``sound_speed`` (m/s), ``salinity`` (PSU),
        ``transducer_depth`` (m), ``ensemble_number``, the per-ensemble fixed-leader fields
        ``orientation`` ("up"/"down"), ``cell_size``, ``blank``, ``bin1_distance`` (m) and
        ``n_cells_used`` (adaptive cells: each ensemble written with its own cell count, the
        velocities beyond it dropped), ``bt_velocity`` (m/s) and ``bt_range``
        (m) per beam (writes a bottom-track block), ``nav_lat_last`` with the other ``nav_*``
        variables of :func:`~adcpkit.io.pd0.read_pd0` (writes a VmDas navigation block;
        ``nav_pc_clock_offset`` in s, PC - UTC), ``nmea_text`` (str per ensemble: a NMEA
        sentence written as a WinRiver II raw NMEA text block ``0x2101``; "" for none).
        Configuration from attributes with Workhorse
        defaults: ``frequency`` (kHz, 300), ``beam_angle`` (degrees, 20), ``beam_pattern``
        ("convex"), ``orientation`` ("down"), ``cell_size`` (m, from ``cell_distance`` or 1),
        ``blank`` (m, 1), ``bin1_distance`` (m), ``coordinate_system`` ("earth"),
        ``heading_alignment`` and ``heading_bias`` (degrees, 0), ``firmware_version``
        ("51.42"), ``serial_number``, ``pings_per_ensemble``, ``profiling_mode``. Not modified.

    Returns
    -------
    list of bytes
        One complete ensemble (header to checksum) per time step.

    Raises
    ------
    MissingVariableError
        No ``velocity``.
    PD0EncodeError
        A value does not fit its PD0 field (for example velocities in cm/s) or a clock is NaT.
    """
    if "velocity" not in ds:
        raise MissingVariableError("encode_pd0 needs a 'velocity' (time, depth_cell, beam) "
                                   "variable in m/s", "velocity")
    if "n_cells_used" in ds and ds.sizes["time"]:
        used = np.asarray(ds["n_cells_used"].values, np.int64)
        if np.any(used != ds.sizes["depth_cell"]):  # adaptive cells: one run per cell count
            return _by_cell_count(ds, used)
    vel = ds["velocity"].transpose("time", "depth_cell", "beam").values
    n, nc, nb = vel.shape
    if nc > 255 or nb > 255:
        raise PD0EncodeError(f"PD0 holds at most 255 cells and beams; found {nc} and {nb}")
    fl = _fixed_leader(ds, n, nc, nb)
    vl, ensn, rtc = _variable_leader(ds, n)
    blocks = [fl.view(np.uint8).reshape(n, -1), vl.view(np.uint8).reshape(n, -1),
              _cell_block(VELOCITY, vel, 1000.0, "<i2", -32768, -32767, 32767, "velocity (m/s)")]
    for bid, name in ((CORRELATION, "correlation"), (ECHO_INTENSITY, "echo_intensity"),
                      (PERCENT_GOOD, "percent_good")):
        if name in ds:
            vals = ds[name].transpose("time", "depth_cell", "beam").values
            blocks.append(_cell_block(bid, vals, 1.0, "u1", 0, 0, 255, name))
    if "bt_velocity" in ds:
        blocks.append(_bottom_track(ds, n).view(np.uint8).reshape(n, -1))
    if "nav_lat_last" in ds:
        blocks.append(_navigation(ds, n, ensn, rtc).view(np.uint8).reshape(n, -1))
    if "nmea_text" in ds:
        blocks.append(_raw_nmea(ds["nmea_text"].values))
    return _ensembles(blocks)


def encode_pd0(ds: xr.Dataset) -> bytes:
    """Encode a :func:`~adcpkit.io.pd0.read_pd0`-style Dataset as the bytes of a PD0 file.

    Parameters
    ----------
    ds : xarray.Dataset
        See :func:`encode_pd0_ensembles`; not modified.

    Returns
    -------
    bytes
        The ensembles, back to back.
    """
    return b"".join(encode_pd0_ensembles(ds))


def write_pd0(path: str | os.PathLike, ds: xr.Dataset, *, overwrite: bool = False) -> Path:
    """Write a :func:`~adcpkit.io.pd0.read_pd0`-style Dataset to a PD0 file.

    Parameters
    ----------
    path : str or path-like
        Output file.
    ds : xarray.Dataset
        See :func:`encode_pd0_ensembles`; not modified.
    overwrite : bool, keyword-only
        Replace an existing file (default False: raise ``FileExistsError``).

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = check_writable(path, overwrite)
    data = encode_pd0(ds)
    return write_atomically(path, lambda tmp: tmp.write_bytes(data), overwrite=overwrite)
