"""One ENR file read for averaging: its pings as plain arrays and what the chunk needs of the
rest (clock, ensemble numbers, navigation block, transducer depth)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from adcpkit.exceptions import CruiseQualityWarning
from adcpkit.io.pd0 import PD0ProfileError, read_pd0_arrays
from adcpkit.io.pd0.arrays import ProfileArrays
from adcpkit.io.vmdas import instrument_name
from adcpkit.stages.pings._helpers import NAT

__all__ = ["PingArrays", "FilePings", "read_file_pings", "clock_of_pings"]


@dataclass
class PingArrays:
    """The recorded arrays of some pings (ping axis first, beams last)."""

    velocity: np.ndarray  # (n, nc, 4), m/s, in the file's coordinates
    correlation: np.ndarray | None  # (n, nc, 4), counts
    percent_good: np.ndarray | None  # (n, nc, 4), percent
    bt_velocity: np.ndarray | None  # (n, 4), m/s
    bt_range: np.ndarray | None  # (n, 4), m
    heading: np.ndarray  # variable leader heading, degrees
    pitch: np.ndarray  # degrees
    roll: np.ndarray  # degrees
    amplitude: np.ndarray | None = None  # (n, nc, 4) echo intensity, counts

    def take(self, idx) -> PingArrays:
        """The pings `idx` (an index array or mask on the ping axis)."""
        return PingArrays(*(None if (x := getattr(self, f.name)) is None else x[idx] for f in fields(self)))


@dataclass
class FilePings:
    """An ENR file's pings and what the averaging needs of its leaders."""

    path: Path
    attrs: dict  # fixed-leader attributes
    arrays: PingArrays
    pc: np.ndarray  # PC clock (RTC) of each ping, int64 ns (NaT: none)
    ensemble_number: np.ndarray  # int64
    nav_offset: np.ndarray  # PC clock minus UTC from the navigation block, s (NaN: none)
    nav_fixes: tuple | None  # valid last fixes of the navigation block (time ns, lon, lat)
    n_cells: int
    cell_distance: np.ndarray  # m
    transducer_depth: float | None  # median of the leaders', m
    n_bad: int  # damaged ensembles dropped by the reader
    has_bt: bool
    offset_source: str = "navigation block"  # where nav_offset (PC minus UTC) comes from

    @property
    def n(self) -> int:
        """Number of pings."""
        return int(self.pc.size)


def clock_of_pings(ds) -> tuple[np.ndarray, np.ndarray]:
    """PC clock (the RTC VmDas writes; else ``time``), int64 ns, and ensemble number (0 where the
    file has none) of each ping of a :func:`adcpkit.io.read_pd0` Dataset."""
    pc = (ds["rtc_time"] if "rtc_time" in ds else ds["time"]).values.astype("datetime64[ns]").astype(np.int64)
    en = (ds["ensemble_number"].values.astype(np.int64) if "ensemble_number" in ds
          else np.zeros(ds.sizes["time"], np.int64))
    return pc, en


def _clock_of_arrays(ds: ProfileArrays) -> tuple[np.ndarray, np.ndarray]:
    """:func:`clock_of_pings` of a profile's arrays."""
    pc = ds.values("rtc_time" if "rtc_time" in ds else "time").astype("datetime64[ns]").astype(np.int64)
    en = (ds.values("ensemble_number").astype(np.int64) if "ensemble_number" in ds
          else np.zeros(ds.sizes["time"], np.int64))
    return pc, en


def _navigation_clock_offset(ds: ProfileArrays) -> np.ndarray:
    """:func:`adcpkit.io.vmdas.navigation_clock_offset` of a profile's arrays, s (NaN: none)."""
    if "nav_pc_clock_offset" not in ds:
        return np.full(ds.sizes.get("time", 0), np.nan)
    off = ds.values("nav_pc_clock_offset").astype(float)
    valid = ds.values("nav_clock_offset_valid") if "nav_clock_offset_valid" in ds else np.isfinite(off)
    return np.where(valid, off, np.nan)


def _profile(path: Path, ping: str | None) -> ProfileArrays:
    """The arrays of the ENR file `path`, profile `ping` of a dual-profile file; the reader's
    quality warnings are dropped (its counts are in the attributes), others passed on."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CruiseQualityWarning)
        profiles = read_pd0_arrays(path)
    for w in caught:
        if not issubclass(w.category, CruiseQualityWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if len(profiles) == 1:
        return profiles[0]
    cands = [d for d in profiles.values() if ping and instrument_name(d.attrs).endswith(ping)]
    if not cands:
        raise PD0ProfileError(f"{path} holds {len(profiles)} profiles; pass ping='nb' or 'bb'")
    return cands[0]


def read_file_pings(path: Path, ping: str | None) -> FilePings:
    """Read the ENR file `path` (profile `ping` of a dual-profile Ocean Surveyor file).

    Parameters
    ----------
    path : pathlib.Path
        The ENR (single-ping PD0) file.
    ping : {"nb", "bb"} or None
        Profile of dual-profile files (needed there).

    Returns
    -------
    FilePings
    """
    if hasattr(path, "read_pings"):  # a file of another acquisition system (a UHDAS .raw)
        return path.read_pings(ping)
    ds = _profile(path, ping)
    n = ds.sizes["time"]
    td_median = None
    if "transducer_depth" in ds:
        td = ds.values("transducer_depth").astype(float)
        td = td[np.isfinite(td)]
        if td.size:
            td_median = float(np.median(td))
    nav_fixes = None
    if "nav_lat_last" in ds:
        nl = ds.values("nav_lat_last").astype(float)
        no = ds.values("nav_lon_last").astype(float)
        tl = ds.values("nav_time_last").astype("datetime64[ns]").astype(np.int64)
        okn = np.isfinite(nl) & np.isfinite(no) & (tl != NAT) & ~((nl == 0) & (no == 0))
        nav_fixes = (tl[okn], no[okn], nl[okn])

    def beams_last(name, dims=("time", "depth_cell", "beam")):
        # numpy's transpose of the variable's array (a view)
        if name not in ds:
            return None
        have = ds.dims(name)
        return np.transpose(ds.values(name), [have.index(d) for d in dims])

    arrays = PingArrays(
        velocity=beams_last("velocity"),
        correlation=beams_last("correlation"), percent_good=beams_last("percent_good"),
        bt_velocity=beams_last("bt_velocity", ("time", "beam")), bt_range=beams_last("bt_range", ("time", "beam")),
        heading=ds.values("heading").astype(float),
        pitch=ds.values("pitch").astype(float) if "pitch" in ds else np.zeros(n),
        roll=ds.values("roll").astype(float) if "roll" in ds else np.zeros(n),
        amplitude=beams_last("echo_intensity"))
    pc, en = _clock_of_arrays(ds)
    return FilePings(
        path=path, attrs=dict(ds.attrs), arrays=arrays, pc=pc, ensemble_number=en,
        nav_offset=_navigation_clock_offset(ds), nav_fixes=nav_fixes, n_cells=int(ds.sizes["depth_cell"]),
        cell_distance=ds.values("cell_distance").astype(float), transducer_depth=td_median,
        n_bad=int(ds.attrs.get("n_bad_ensembles", 0)), has_bt="bt_velocity" in ds)
