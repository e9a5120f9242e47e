"""Reading a PD0 file: :func:`read_pd0` (one profile as a Dataset) and
:func:`read_pd0_profiles` (every profile), with the errors :class:`PD0FormatError` and
:class:`PD0ProfileError`.

The steps: the header walk (:mod:`adcpkit.io.pd0.scan`), the ensembles that have both leaders
in each block-ID set, their split into profiles (:mod:`adcpkit.io.pd0.profiles`), the decode
of each profile, and the :class:`~adcpkit.io.pd0.scan.PD0Report` of what was skipped or
damaged.
"""

from __future__ import annotations

import os
import warnings
from typing import Literal, overload

import numpy as np
import xarray as xr

from adcpkit.exceptions import AdcpkitError, CruiseQualityWarning
from adcpkit.io.pd0._helpers import _read_bytes
from adcpkit.io.pd0.arrays import ProfileArrays
from adcpkit.io.pd0.decode import BlockDecoder
from adcpkit.io.pd0.layouts import FIXED_LEADER, VARIABLE_LEADER
from adcpkit.io.pd0.profiles import decode_profile, decode_profile_arrays, describe_profiles, number_profiles
from adcpkit.io.pd0.scan import HeaderWalk, PD0Report, count_junk_bytes, walk_headers

__all__ = ["PD0FormatError", "PD0ProfileError", "read_pd0", "read_pd0_arrays", "read_pd0_profiles"]


class PD0FormatError(AdcpkitError):
    """The file holds no valid PD0 ensemble at all (no header with a matching checksum)."""


class PD0ProfileError(AdcpkitError):
    """A profile was requested that the file does not hold, or a choice among several is needed."""


def _find_leader_sets(dec: BlockDecoder, anomalies: list) -> list[tuple]:
    """Per block-ID set (0, and 1 for the second ping type of interleaved Ocean Surveyor
    ensembles): ``(id_add, ensembles, fixed-leader addresses, variable-leader addresses and
    lengths)`` of the ensembles that have both leaders; ``no_leader`` anomalies for the rest."""
    walk = dec.w
    items = []
    has_any = np.zeros(walk.starts.size, bool)
    for id_add in (0, 1):
        fl, fl_len = dec.first_block(FIXED_LEADER + id_add)
        vl, vl_len = dec.first_block(VARIABLE_LEADER + id_add)
        if id_add:
            vl0, vl0_len = dec.first_block(VARIABLE_LEADER)
            vl = np.where(vl >= 0, vl, vl0)
            vl_len = np.where(vl >= 0, vl_len, vl0_len)
            if not (fl >= 0).any():
                continue
        ok = (fl >= 0) & (fl_len >= 50) & (vl >= 0) & (vl_len >= 34)
        has_any |= ok
        e = np.flatnonzero(ok)
        if e.size:
            items.append((id_add, e, fl[e], vl[e], vl_len[e]))
    for e in np.flatnonzero(~has_any):
        anomalies.append((int(walk.starts[e]), "no_leader"))
    return items


def _group_profiles(dec: BlockDecoder, items: list[tuple]) -> tuple[list[tuple], list[str]]:
    """The ensembles of each profile, ``(first ensemble, id_add, ensembles, fixed-leader
    addresses, variable-leader addresses and lengths)`` in order of first appearance, and the
    texts naming what changes where."""
    groups = []
    changes: list[str] = []
    for id_add, e, fla, vla, vll in items:
        fll = dec.first_block(FIXED_LEADER + id_add)[1][e]
        gid, text = number_profiles(dec.b, dec.w.starts, e, fla, fll, vla, id_add)
        changes += text
        for g in range(int(gid.max()) + 1):
            sel = np.flatnonzero(gid == g)
            groups.append((int(e[sel[0]]), id_add, e[sel], fla[sel], vla[sel], vll[sel]))
    groups.sort(key=lambda g: (g[0], g[1]))
    return groups, changes


def _make_report(name: str, size: int, walk: HeaderWalk, anomalies: list, n_dec: int, n_profiles: int) -> PD0Report:
    """The :class:`PD0Report` of a decoded file (`anomalies` sorted)."""
    kinds = [k for _, k in anomalies]
    return PD0Report(
        path=name, file_size=size, n_ensembles=int(n_dec), n_profiles=n_profiles,
        n_bad_checksum=kinds.count("bad_checksum"), n_truncated=kinds.count("truncated"),
        n_bad_header=kinds.count("bad_header"), n_skipped=kinds.count("no_leader"),
        n_junk_regions=kinds.count("junk"), n_junk_bytes=count_junk_bytes(anomalies, walk, size),
        n_short_blocks=kinds.count("short_block"), n_7f79_records=walk.n_7f79,
        anomalies=tuple(anomalies))


def _profiles(path, decode=decode_profile) -> tuple[list, PD0Report]:
    """Every profile of the file at `path` as a Dataset (as :class:`ProfileArrays` with
    ``decode=decode_profile_arrays``), and the report (warns when anything was skipped or
    damaged)."""
    name, raw = _read_bytes(path)
    b = np.frombuffer(raw, np.uint8)
    walk = walk_headers(b)
    anomalies = list(walk.anomalies)
    dec = BlockDecoder(raw, b, walk, anomalies)
    groups, changes = _group_profiles(dec, _find_leader_sets(dec, anomalies))
    n_dec = sum(g[2].size for g in groups)
    # decode (short blocks are added to the anomaly list while decoding)
    decoded = [decode(dec, e, fla, vla, vll, id_add, name)
               for _, id_add, e, fla, vla, vll in groups]
    anomalies.sort()
    report = _make_report(name, b.size, walk, anomalies, n_dec, len(decoded))
    if not decoded:
        raise PD0FormatError(
            f"{name}: no valid PD0 ensemble with fixed and variable leaders found in {b.size} "
            f"bytes ({report.summary()}); is this a TRDI PD0 file?")
    ra = report.to_attrs()
    descs = describe_profiles(decoded, changes)
    for k, ds in enumerate(decoded):
        ds.attrs.update(ra)
        ds.attrs["profile"] = k
        ds.attrs["n_profiles"] = len(decoded)
        if len(decoded) > 1:
            ds.attrs["profile_description"] = descs
    if not report.clean:
        warnings.warn(f"{name}: {report.summary()}", CruiseQualityWarning, stacklevel=3)
    return decoded, report


@overload
def read_pd0_profiles(path, *, return_report: Literal[False] = False) -> dict[int, xr.Dataset]: ...
@overload
def read_pd0_profiles(path, *, return_report: Literal[True]) -> tuple[dict[int, xr.Dataset], PD0Report]: ...


def read_pd0_profiles(path: str | os.PathLike, *, return_report: bool = False):
    """Read every profile of a PD0 file.

    Parameters
    ----------
    path : str or path-like
        PD0 file (never modified).
    return_report : bool, keyword-only
        Also return the :class:`PD0Report` (default False).

    Returns
    -------
    dict of int to xarray.Dataset
        One Dataset per profile (a real second ping type or a reconfiguration; see the module
        docstring), keyed 0, 1, ... in order of first appearance (see :func:`read_pd0` for the
        Dataset layout). With several, each has the attribute ``profile_description``: the
        fields that differ, their values, and where the file changes. ``(profiles, report)``
        with `return_report`.

    Raises
    ------
    FileNotFoundError
        `path` is not a file.
    PD0FormatError
        No valid ensemble at all.

    Warns
    -----
    CruiseQualityWarning
        Anything was skipped or damaged (the report lists kind and byte offset of each).
    """
    decoded, report = _profiles(path)
    profiles = dict(enumerate(decoded))
    return (profiles, report) if return_report else profiles


def read_pd0_arrays(path: str | os.PathLike) -> dict[int, ProfileArrays]:
    """Read every profile of a PD0 file as plain arrays: :func:`read_pd0_profiles` without the
    xarray Datasets (the same values, dims and attributes; for readers that take a few arrays of
    each of many files).

    Parameters
    ----------
    path : str or path-like
        PD0 file (never modified).

    Returns
    -------
    dict of int to ProfileArrays
        One per profile, keyed as :func:`read_pd0_profiles`.

    Raises
    ------
    FileNotFoundError
        `path` is not a file.
    PD0FormatError
        No valid ensemble at all.

    Warns
    -----
    CruiseQualityWarning
        As :func:`read_pd0_profiles`.
    """
    decoded, _ = _profiles(path, decode_profile_arrays)
    return dict(enumerate(decoded))


def read_pd0(path: str | os.PathLike, *, profile: int | None = None,
             return_report: bool = False):
    """Read a TRDI PD0 file (VmDas, WinRiver II, self-contained) into a Dataset, as recorded.

    Parameters
    ----------
    path : str or path-like
        PD0 file (never modified).
    profile : int or None, keyword-only
        Which profile of a multi-profile file to return (0-based, in order of first appearance).
        None (default): the only profile, or of several the longest, with a
        :class:`~adcpkit.exceptions.CruiseQualityWarning` naming what differs; see
        :func:`read_pd0_profiles` to get all of them.
    return_report : bool, keyword-only
        Also return the :class:`PD0Report` (default False).

    Returns
    -------
    xarray.Dataset
        Dims ``time`` (ensembles), ``depth_cell`` (1-based), ``beam``. Variables include
        ``velocity`` (time, depth_cell, beam), m/s, in the file's coordinate system
        (attribute ``coordinate_system``: beam / instrument / ship / earth; missing = NaN,
        float32); ``correlation``, ``echo_intensity`` (counts), ``percent_good`` (percent)
        as uint8 (float32 with NaN when some ensembles lack the block or the cell count
        varies); ``heading``, ``pitch``, ``roll`` (degrees; heading clockwise from north),
        ``temperature`` (degC),
        ``sound_speed`` (m/s), ``ensemble_number``, ``rtc_time``; bottom track
        ``bt_velocity`` (m/s) and ``bt_range`` (m) per beam (NaN where no detection); for VmDas
        files ``time_utc``, ``nav_time_first``/``_last`` (UTC), ``nav_lat_first``/``_last``
        (degrees north), ``nav_lon_first``/``_last`` (degrees east), ``nav_pc_clock_offset``
        (s, PC - UTC), speed and direction made good, ``nav_heading``, signed ``nav_pitch``
        and ``nav_roll`` (degrees), ``nav_flags`` and one boolean per documented bit; for
        WinRiver II files the GGA/VTG/HDT/DBT values of the ensemble's NMEA blocks (NaN where
        absent). Per-ensemble fixed-leader fields on ``time``: ``orientation``, ``cell_size``,
        ``bin1_distance`` and, for varying cells, ``blank``, ``n_cells_used`` and ``distance``
        (time, depth_cell) (see the module docstring). ``time`` is the instrument clock (Y2K RTC
        when present; see the module docstring), not necessarily UTC. Attributes give the configuration (``instrument_family``,
        ``firmware_version``, ``frequency`` kHz, ``beam_angle`` degrees, ``beam_pattern``,
        ``orientation``, ``cell_size``/``blank``/``bin1_distance`` m, ``n_cells``,
        ``heading_alignment`` EA degrees, ...) and the report counts (``n_bad_ensembles``,
        ``n_skipped_ensembles``, ``pd0_report``). ``(ds, report)`` with `return_report`.

    Raises
    ------
    FileNotFoundError
        `path` is not a file.
    PD0FormatError
        No valid ensemble at all.
    PD0ProfileError
        `profile` is out of range.

    Warns
    -----
    CruiseQualityWarning
        Anything was skipped or damaged (bad checksums, truncation, junk, missing leaders,
        short blocks); the report lists kind and byte offset of each. Several profiles and no
        `profile`: which fields differ, where, and which profile is returned.
    """
    decoded, report = _profiles(path)
    if profile is None:
        profile = 0
        if len(decoded) > 1:
            profile = int(np.argmax([ds.sizes["time"] for ds in decoded]))
            warnings.warn(
                f"{report.path} holds {len(decoded)} profiles ({decoded[0].attrs['profile_description']}"
                f"); returning profile {profile}, the longest; pass profile=k to read_pd0 or use "
                f"read_pd0_profiles for the others", CruiseQualityWarning, stacklevel=2)
    if not 0 <= profile < len(decoded):
        raise PD0ProfileError(
            f"profile={profile} requested but {report.path} holds {len(decoded)} profile(s)")
    ds = decoded[profile]
    return (ds, report) if return_report else ds


