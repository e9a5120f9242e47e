"""Profiles of a PD0 file: which ensembles form one, the Dataset of one, and the text that names
what tells several apart.

A profile is a real second ping type (the interleaved Ocean Surveyor narrowband/broadband
pings, or alternating ensembles of different profiling mode) or a genuine mid-file
reconfiguration; fields that drift without a change of configuration never split a file (see
:mod:`adcpkit.io.pd0`).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.io.pd0._helpers import _attrs, _u16
from adcpkit.io.pd0.arrays import ProfileArrays
from adcpkit.io.pd0.decode import (
    BlockDecoder,
    CellGeometry,
    decode_bottom_track,
    decode_cell_geometry,
    decode_profile_blocks,
    decode_variable_leader,
    variables_from_geometry,
)
from adcpkit.io.pd0.layouts import INSTRUMENT_FAMILIES, UP_BIT, attrs_from_fixed_leader
from adcpkit.io.pd0.nmea_blocks import decode_navigation, decode_raw_nmea, decode_winriver_nmea

__all__ = ["SPLIT_FIELDS", "dataset_from_arrays", "decode_profile", "decode_profile_arrays", "describe_profiles",
           "number_profiles"]

# What splits a file into profiles (a real second ping type or a reconfiguration): the system
# configuration word without its beam-facing bit (frequency, beam pattern, sensor configuration,
# beam angle, beam configuration), the beam count, the profiling mode and the coordinate
# transform (fixed-leader bytes below), the bandwidth (bytes 50-51) and the beam-angle byte (58),
# and the cell geometry (cells, cell size) unless it is adaptive. The beam-facing bit, the bin-1
# distance and the blank drift from ping to ping and become per-ensemble variables.
_HARD_BYTES = np.array([4, 5, 8, 16, 25], np.int64)
_GEOM_BYTES = np.array([9, 12, 13], np.int64)
#: Instrument families that adapt the number of cells and the cell size to the depth.
RIVER_FAMILIES = frozenset({"Rio Grande", "StreamPro", "RiverRay", "RiverPro"})
#: Other instruments count as adaptive when the geometry changes this often, among at least
#: three distinct geometries (a reconfiguration changes it once or twice; an interleave of two
#: ping types alternates between two).
ADAPTIVE_MIN_CHANGES = 10
ADAPTIVE_MIN_GEOMETRIES = 3
#: Configuration fields compared when naming what differs between profiles.
SPLIT_FIELDS = ("frequency", "beam_pattern", "beam_angle", "n_beams", "profiling_mode",
                "coordinate_system", "coordinate_transform", "bandwidth", "n_cells", "cell_size",
                "sensor_configuration")
_FIELD_UNITS = {"frequency": " kHz", "beam_angle": " degrees", "cell_size": " m"}


# ---------------------------------------------------------------------------------------------
# which ensembles form a profile


def _group_ids(keys: np.ndarray) -> np.ndarray:
    """Group number of each row of `keys` (n, k), numbered by first appearance."""
    if keys.shape[0] == 0 or np.all(keys == keys[0]):
        return np.zeros(keys.shape[0], np.int64)
    _, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[inv.reshape(-1)]


def _split_fields(fl: bytes) -> dict:
    """The configuration fields that define a profile, from one fixed leader."""
    a = attrs_from_fixed_leader(fl)
    out = {k: a[k] for k in SPLIT_FIELDS if k in a}
    out["sensor_configuration"] = f"0x{a['system_configuration'] & 0xFC70:04X}"
    out["coordinate_transform"] = f"0x{a['coordinate_transform']:02X}"
    return out


def _fmt_bytes(x: int) -> str:
    return f"{int(x):,}".replace(",", " ")


def _keys_from_fixed_leaders(b: np.ndarray, fla: np.ndarray, fll: np.ndarray) -> tuple[np.ndarray, int]:
    """The fixed-leader fields that split profiles, one row per ensemble (the cell geometry in
    the last columns), and the number of geometry columns."""
    hard = b[fla[:, None] + _HARD_BYTES].astype(np.int32)
    hard[:, 0] &= 0xFF ^ UP_BIT
    bw = np.where(fll >= 52, _u16(b, np.minimum(fla + 50, b.size - 2)), -1).astype(np.int32)
    ang = np.where(fll >= 59, b[np.minimum(fla + 58, b.size - 1)], -1).astype(np.int32)
    geom = b[fla[:, None] + _GEOM_BYTES].astype(np.int32)
    return np.concatenate([hard, bw[:, None], ang[:, None], geom], axis=1), geom.shape[1]


def _ignore_adaptive_geometry(keys: np.ndarray, ngeom: int, family: str) -> None:
    """Blank (in place) the geometry columns of `keys` where the cells are adaptive: a river
    instrument, or a geometry that changes often among several values."""
    hid = _group_ids(keys[:, :-ngeom])
    geom = keys[:, -ngeom:].copy()
    for h in range(int(hid.max()) + 1):
        sel = np.flatnonzero(hid == h)
        g = geom[sel]
        if np.all(g == g[0]):
            continue
        n_changes = int(np.count_nonzero(np.any(g[1:] != g[:-1], axis=1)))
        n_geom = np.unique(g, axis=0).shape[0]
        if family in RIVER_FAMILIES or (n_changes >= ADAPTIVE_MIN_CHANGES
                                        and n_geom >= ADAPTIVE_MIN_GEOMETRIES):
            keys[sel, -ngeom:] = -1  # adaptive cells: per-ensemble variables


def _describe_changes(b: np.ndarray, starts: np.ndarray, e: np.ndarray, fla: np.ndarray, fll: np.ndarray,
                  vla: np.ndarray, id_add: int, gid: np.ndarray) -> list[str]:
    """What changes where, for the first four distinct changes of profile, then a count."""
    at = np.flatnonzero(gid[1:] != gid[:-1]) + 1
    text = []
    seen: set = set()
    for i in at.tolist():
        pair = (int(gid[i - 1]), int(gid[i]))
        if pair in seen:
            continue
        seen.add(pair)
        a = _split_fields(bytes(b[fla[i - 1]:fla[i - 1] + min(int(fll[i - 1]), 59)]))
        c = _split_fields(bytes(b[fla[i]:fla[i] + min(int(fll[i]), 59)]))
        diff = ", ".join(f"{k} {a[k]}{_FIELD_UNITS.get(k, '')} → {c[k]}{_FIELD_UNITS.get(k, '')}"
                         for k in a if a[k] != c.get(k))
        ens_no = int(_u16(b, vla[i:i + 1] + 2)[0]) + 65536 * int(b[vla[i] + 11])
        text.append(f"{diff} at ensemble {ens_no}, byte {_fmt_bytes(starts[e[i]])}"
                    + (f" (blocks 0x{id_add:04X})" if id_add else ""))
        if len(text) == 4:
            break
    if at.size > len(text):
        text.append(f"{at.size} changes in all")
    return text


def number_profiles(b: np.ndarray, starts: np.ndarray, e: np.ndarray, fla: np.ndarray, fll: np.ndarray,
                    vla: np.ndarray, id_add: int) -> tuple[np.ndarray, list[str]]:
    """Profile number (by first appearance) of each ensemble of one block-ID set, and the text
    naming what changes where ("cell_size 4.0 m -> 8.0 m at ensemble 1987, byte 1 908 000").

    Parameters
    ----------
    b : numpy.ndarray
        The file as uint8.
    starts : numpy.ndarray
        Byte offsets of all the file's valid ensembles.
    e : numpy.ndarray
        The ensembles (indices into `starts`) of the block-ID set `id_add` (0, or 1 for the
        second ping type of interleaved Ocean Surveyor ensembles).
    fla, fll, vla : numpy.ndarray
        Their fixed-leader addresses and lengths and variable-leader addresses.
    """
    keys, ngeom = _keys_from_fixed_leaders(b, fla, fll)
    if np.all(keys == keys[0]):  # the common case: one configuration
        return np.zeros(e.size, np.int64), []
    family = INSTRUMENT_FAMILIES.get(int(b[fla[0] + 2]), "")
    _ignore_adaptive_geometry(keys, ngeom, family)
    gid = _group_ids(keys)
    return gid, _describe_changes(b, starts, e, fla, fll, vla, id_add, gid)


def describe_profiles(decoded: list, changes: list[str]) -> str:
    """Which fields tell the profiles apart, with their values, and where the file changes."""
    fields = [k for k in SPLIT_FIELDS if k != "sensor_configuration"
              and len({str(ds.attrs.get(k)) for ds in decoded}) > 1]
    parts = []
    for k, ds in enumerate(decoded):
        what = [f"{f} {ds.attrs.get(f)}{_FIELD_UNITS.get(f, '')}" for f in fields]
        if ds.attrs["block_id_set"] != "0x0000":
            what.append(f"blocks {ds.attrs['block_id_set']} family (second ping type of "
                        "interleaved Ocean Surveyor ensembles)")
        parts.append(f"profile {k}: {ds.attrs['n_ensembles']} ensembles"
                     + (f", {', '.join(what)}" if what else ""))
    text = "; ".join(parts)
    if changes:
        text += "; changes: " + "; ".join(changes)
    return text


# ---------------------------------------------------------------------------------------------
# the Dataset of one profile


def _coords_from_geometry(geom: CellGeometry, time: np.ndarray, clock: str) -> dict:
    """``time``, ``depth_cell``, ``beam`` and ``cell_distance`` (of the reference ensemble)."""
    nc, k0 = geom.max_cells, geom.k0
    dist = geom.bin1_distance[k0] + geom.cell_size[k0] * np.arange(nc)
    dist_desc = "distance from the transducer to the cell centre along the instrument axis"
    if geom.varying:
        dist_desc += (f" (ensemble {k0 + 1} of the profile; {', '.join(geom.varying)} vary: see the "
                      f"per-ensemble variables)")
    return {
        "time": ("time", time, _attrs("", f"ensemble time: {clock}; not necessarily UTC", "time")),
        "depth_cell": ("depth_cell", np.arange(1, nc + 1), _attrs("1", "depth cell (bin) number, 1-based")),
        "beam": ("beam", np.arange(1, geom.n_beams + 1), _attrs("1", "beam number (or velocity component)")),
        "cell_distance": ("depth_cell", dist, _attrs("m", dist_desc)),
    }


def decode_profile_arrays(dec: BlockDecoder, ens: np.ndarray, fl_addr: np.ndarray, vl_addr: np.ndarray,
                          vl_len: np.ndarray, id_add: int, path: str) -> ProfileArrays:
    """The variables, coordinates and attributes of one profile as plain arrays (those of
    :func:`decode_profile`'s Dataset).

    Parameters
    ----------
    dec : BlockDecoder
        The file's blocks.
    ens : numpy.ndarray
        The profile's ensembles (indices of the header walk).
    fl_addr, vl_addr, vl_len : numpy.ndarray
        Their fixed-leader addresses, variable-leader addresses and lengths.
    id_add : int
        Block-ID set (1: the second ping type of interleaved Ocean Surveyor ensembles).
    path : str
        The file (``source_file`` attribute).
    """
    geom = decode_cell_geometry(dec, ens, fl_addr, id_add)
    leader = decode_variable_leader(dec, vl_addr, vl_len)
    data = dict(leader.variables)
    data.update(decode_profile_blocks(dec, ens, id_add, geom))
    data.update(decode_bottom_track(dec, ens, geom.n_beams))
    source = "unknown"
    nav = decode_navigation(dec, ens, leader.rtc_time)
    if nav:
        source = "VmDas"
        data.update(nav)
    if id_add == 0:
        day0 = leader.time.astype("datetime64[D]").astype("datetime64[ns]")
        nmea = decode_winriver_nmea(dec, ens, day0)
        nmea.update(decode_raw_nmea(dec, ens, day0))
        if nmea:
            source = "WinRiver II"
            data.update(nmea)
    data.update(variables_from_geometry(geom))
    coords = _coords_from_geometry(geom, leader.time, leader.clock)
    attrs = dict(geom.cfg)
    attrs.update({
        "source_file": path,
        "source_program": source,
        "time_clock": leader.clock,
        "block_id_set": f"0x{id_add:04X}",
        "n_ensembles": ens.size,
        "per_ensemble_fields": ", ".join(geom.varying) if geom.varying else "none",
    })
    return ProfileArrays(data, coords, attrs)


def dataset_from_arrays(arrays: ProfileArrays) -> xr.Dataset:
    """The Dataset of a decoded profile (the arrays shared, not copied)."""
    ds = xr.Dataset({k: xr.Variable(*v) for k, v in arrays.variables.items()},
                    coords={k: xr.Variable(*v) for k, v in arrays.coords.items()})
    ds.attrs = arrays.attrs
    return ds


def decode_profile(dec: BlockDecoder, ens: np.ndarray, fl_addr: np.ndarray, vl_addr: np.ndarray,
                   vl_len: np.ndarray, id_add: int, path: str) -> xr.Dataset:
    """The Dataset of one profile (see :func:`adcpkit.io.pd0.read_pd0` for its layout; the
    parameters are those of :func:`decode_profile_arrays`)."""
    return dataset_from_arrays(decode_profile_arrays(dec, ens, fl_addr, vl_addr, vl_len, id_add, path))
