"""Reading an NMEA log: :func:`read_nmea` and its error :class:`NMEAChecksumError`.

The file is read in chunks of whole lines (:mod:`adcpkit.io.nmea.chunks`), the counts of
dropped and unrecognised lines are tallied, the decoded families are merged, and the sentences
that carry only a time of day are dated from the nearest preceding date-bearing sentence (see
:mod:`adcpkit.io.nmea`). ``_FAST`` chooses the fast path (True, the default) or the reference
path of the chunk split; the two give identical results (tests/test_io_nmea.py).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import xarray as xr

from adcpkit.exceptions import AdcpkitError
from adcpkit.io.nmea._helpers import _attrs, _dates, _seconds
from adcpkit.io.nmea.chunks import Chunk, has_lone_cr, split_chunk
from adcpkit.io.nmea.sentences import FAMILIES, decode_family

__all__ = ["FamilyColumns", "NMEAChecksumError", "read_nmea", "read_nmea_columns"]

_FAST = True  # the fast path of split_chunk; False runs the reference path (tests compare them)
_CHUNK = 1 << 25
_MAX_LISTED = 1000  # line numbers listed per attribute


class NMEAChecksumError(AdcpkitError):
    """A sentence's checksum does not match (raised only with ``checksum="raise"``)."""


def _listed(parts: list) -> np.ndarray:
    """1-based line numbers (at most the first _MAX_LISTED) as an int64 array attribute."""
    if not parts:
        return np.zeros(0, np.int64)
    return (np.sort(np.concatenate(parts))[:_MAX_LISTED] + 1).astype(np.int64)


def _nearest_ref(lines: np.ndarray, ref_lines: np.ndarray, ref_time: np.ndarray) -> np.ndarray:
    """Reference time of the nearest preceding reference line (following when none precedes)."""
    if not ref_lines.size:
        return np.full(lines.size, np.datetime64("NaT"), "datetime64[ns]")
    i = np.searchsorted(ref_lines, lines, side="right") - 1
    return ref_time[np.maximum(i, 0)]


def _date_tod(tod: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Time of day (s) on the day of `ref`, moved by a day to lie within 12 h of `ref`."""
    ok = np.isfinite(tod) & ~np.isnat(ref)
    day = ref.astype("datetime64[D]").astype("datetime64[ns]")
    t = day + _seconds(np.where(ok, tod, 0.0))
    diff = (t - ref).astype(np.int64) / 1e9
    shift = np.where(diff > 43200, -1, np.where(diff < -43200, 1, 0))
    t = t + shift.astype("timedelta64[D]").astype("timedelta64[ns]")
    t[~ok] = np.datetime64("NaT")
    return t


# ---------------------------------------------------------------------------------------------
# the chunked read


def _read_pieces(fh, fast: bool) -> Iterator[bytes]:
    """The file in pieces of whole lines, each ending with a newline (one is added after the
    last line of a file without a final newline). CR LF, LF and a lone CR all end a line: the
    reference path (and the fast path when a piece has a lone CR) rewrites them to LF; else the
    CR before each LF stays and is stripped per line."""
    rest = b""
    while True:
        block = fh.read(_CHUNK)
        data = rest + block
        if block and data.endswith(b"\r"):  # a CR LF pair may straddle the read
            data, hold = data[:-1], b"\r"
        else:
            hold = b""
        # CR LF, LF and a lone CR all end a line (mixed and CR-only logs)
        if not fast or has_lone_cr(data):
            data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        # else (fast path) only CR LF pairs: the CR before each LF is stripped per line
        if not block:
            if not data:
                return
            cut = len(data)
        else:
            cut = data.rfind(b"\n") + 1
            if cut == 0:
                rest = data + hold
                continue
        piece, rest = data[:cut], data[cut:] + hold
        if not piece.endswith(b"\n"):  # the last line of a file without a final newline
            piece += b"\n"
        yield piece
        if not block:
            return


class _Tally:
    """What the chunks of one file hold, family by family: decoded variables, their lines and
    checksum verdicts, and the counts and line numbers of dropped and unrecognised lines."""

    def __init__(self):
        self.frames: dict[str, list] = {f: [] for f in FAMILIES}
        self.flines: dict[str, list] = {f: [] for f in FAMILIES}
        self.fok: dict[str, list] = {f: [] for f in FAMILIES}
        self.n_bad = {f: 0 for f in FAMILIES}
        self.n_malformed = {f: 0 for f in FAMILIES}
        self.dropped: dict[str, list] = {f: [] for f in FAMILIES}
        self.unrec_lines: list = []
        self.tag_l: list = []
        self.tag_v: list = []
        self.fcs: dict[str, list] = {f: [] for f in FAMILIES}
        self.n_missing_cs = {f: 0 for f in FAMILIES}
        self.first_missing: tuple[int, str] | None = None
        self.n_lines = 0
        self.n_unrec = 0
        self.n_bad_total = 0

    def add(self, ch: Chunk, checksum: str) -> None:
        """Count and keep what chunk `ch` holds under the checksum policy `checksum`."""
        bad = ~ch.ok
        self.n_bad_total += int(bad.sum())
        self.n_unrec += ch.n_unrecognised
        if sum(x.size for x in self.unrec_lines) < _MAX_LISTED:
            self.unrec_lines.append(ch.unrecognised_lines)
        for k, name in enumerate(FAMILIES):
            is_k = ch.code == k
            if not is_k.any():
                continue
            if checksum == "drop":
                self.n_bad[name] += int(np.sum(is_k & bad))
            got = ch.frame_lines.get(name)
            considered = is_k & (ch.ok | (checksum == "keep"))
            self.n_malformed[name] += int(considered.sum()) - (0 if got is None else got.size)
            n_k = int(is_k.sum())
            if got is not None and got.size == n_k:  # every line kept (the frame lines are some of them)
                lost = got[:0]
            else:
                lost = np.setdiff1d(ch.lines[is_k], np.zeros(0, np.int64) if got is None else got,
                                    assume_unique=True)
            if lost.size and sum(x.size for x in self.dropped[name]) < _MAX_LISTED:
                self.dropped[name].append(lost)
            if got is not None:
                self.frames[name].append(decode_family(name, ch.frames[name]))
                self.flines[name].append(got)
                self.fok[name].append(ch.frame_ok[name])
                self.fcs[name].append(ch.frame_checksum[name])
        self.tag_l.append(ch.tag_lines)
        self.tag_v.append(ch.tag_values)

    def merged(self, checksum: str) -> dict:
        """Family -> (values, attrs, lines, checksum verdicts) over all chunks, the sentences
        that fail the checksum rule or their field checks (:meth:`_screen`) dropped and
        counted."""
        merged = {}
        for name in FAMILIES:
            if not self.frames[name]:
                continue
            parts = self.frames[name]
            vals = {k: np.concatenate([pt[k][0] if isinstance(pt[k], tuple) else pt[k] for pt in parts])
                    for k in parts[0]}
            attrs = {k: parts[0][k][1] for k in parts[0] if isinstance(parts[0][k], tuple)}
            lines, okf = np.concatenate(self.flines[name]), np.concatenate(self.fok[name])
            keep = self._screen(name, vals.pop("_valid"), np.concatenate(self.fcs[name]), lines, okf, checksum)
            if not keep.all():
                vals = {k: v[keep] for k, v in vals.items()}
                lines, okf = lines[keep], okf[keep]
            if lines.size:
                merged[name] = (vals, attrs, lines, okf)
        return merged

    def _screen(self, name: str, valid: np.ndarray, has_cs: np.ndarray, lines: np.ndarray, okf: np.ndarray,
                checksum: str) -> np.ndarray:
        """Which of one family's decoded sentences to keep. The checksum rule is per log and
        family: when most of the family's lines carry a checksum, a line without one has been
        damaged (cut, or joined to the next) and fails its checksum ("drop": dropped and counted
        with the bad checksums; "keep": kept with ``checksum_ok`` False; "raise": noted for the
        error). Sentences failing their field checks are dropped and counted as malformed.
        `okf` is updated in place."""
        missing = ~has_cs if 0 < 2 * int(has_cs.sum()) >= has_cs.size else np.zeros(has_cs.size, bool)
        drop = np.zeros(valid.size, bool)
        if missing.any():
            self.n_missing_cs[name] += int(missing.sum())
            if checksum == "keep":
                okf[missing] = False
            else:
                drop |= missing
                self.n_bad[name] += int(missing.sum())
                self.n_bad_total += int(missing.sum())
                first = int(lines[np.flatnonzero(missing)[0]])
                if self.first_missing is None or first < self.first_missing[0]:
                    self.first_missing = (first, name)
        bad = ~valid & ~drop
        self.n_malformed[name] += int(bad.sum())
        drop |= bad
        if drop.any() and sum(x.size for x in self.dropped[name]) < _MAX_LISTED:
            self.dropped[name].append(lines[drop])
        return ~drop


def _tally_file(p: Path, checksum: str) -> _Tally:
    """Read and tally the file at `p` chunk by chunk (``checksum="raise"`` raises on the first
    bad checksum)."""
    fast = _FAST
    tally = _Tally()
    with open(p, "rb") as fh:
        for piece in _read_pieces(fh, fast):
            n_here = int(np.count_nonzero(np.frombuffer(piece, np.uint8) == 10))
            tally.n_lines += n_here
            ch = split_chunk(np.frombuffer(piece, np.uint8), tally.n_lines - n_here, checksum, fast)
            bad = ~ch.ok
            if checksum == "raise" and bad.any():
                first = int(ch.lines[np.flatnonzero(bad)[0]]) + 1
                raise NMEAChecksumError(f"{p}: bad NMEA checksum on line {first}; use "
                                        f"checksum='drop' or 'keep' to read past it")
            tally.add(ch, checksum)
    return tally


# ---------------------------------------------------------------------------------------------
# dating and the Datasets


@dataclass(frozen=True, slots=True)
class _Tags:
    """The time tags of a file (``$UNIXD`` lines and numeric prefixes), sorted by line."""

    lines: np.ndarray
    values: np.ndarray
    time: np.ndarray | None  # unix tags (and with a yearbase dday tags) as datetime64[ns]

    @classmethod
    def of(cls, tally: _Tally, yearbase: int | None) -> _Tags:
        tag_lines = np.concatenate(tally.tag_l) if tally.tag_l else np.zeros(0, np.int64)
        tag_vals = np.concatenate(tally.tag_v) if tally.tag_l else np.zeros(0)
        order = np.argsort(tag_lines, kind="stable")
        tag_lines, tag_vals = tag_lines[order], tag_vals[order]
        tag_time = None
        if tag_vals.size:
            unix = tag_vals > 1e8
            tag_time = np.full(tag_vals.size, np.datetime64("NaT"), "datetime64[ns]")
            tag_time[unix] = np.datetime64("1970-01-01", "ns") + _seconds(tag_vals[unix])
            if yearbase is not None:
                origin = np.datetime64(f"{int(yearbase):04d}-01-01", "ns")
                tag_time[~unix] = origin + _seconds(tag_vals[~unix] * 86400.0)
        return cls(tag_lines, tag_vals, tag_time)

    def variables(self, lines: np.ndarray, yearbase: int | None) -> dict:
        """``tag_time`` (or ``tag_dday`` without a yearbase for dday tags) of the sentences at
        `lines`: the tag of the nearest preceding tag line."""
        if not self.values.size:
            return {}
        i = np.searchsorted(self.lines, lines, side="right") - 1
        has = i >= 0
        if self.time is not None and (yearbase is not None or np.all(self.values > 1e8)):
            tt = np.where(has, self.time[np.maximum(i, 0)], np.datetime64("NaT"))
            return {"tag_time": (("record",), tt.astype("datetime64[ns]"), _attrs(
                "", "logging-computer time tag of the sentence (UHDAS style)", "time"))}
        return {"tag_dday": (("record",), np.where(has, self.values[np.maximum(i, 0)], np.nan),
                             _attrs("days", "time tag of the sentence, decimal day (no yearbase given)"))}


def _find_date_references(merged: dict, tags: _Tags) -> tuple[np.ndarray, np.ndarray]:
    """Lines and times of the sentences that date the others, sorted by line: ZDA / RMC full
    times (set as their ``time`` in `merged`), else unix tags, else PADCP UTC."""
    ref_l, ref_t = [], []
    for name in ("ZDA", "RMC"):
        if name in merged:
            vals, _, lines, _ = merged[name]
            dd = vals["_date"]
            ok = np.isfinite(dd) & np.isfinite(vals["_tod"])
            dd_i = np.where(ok, dd, 10170).astype(np.int64)
            if name == "ZDA":
                yr = np.where(ok, vals["_year"], 1970).astype(np.int64)
            else:
                yy = dd_i % 100
                yr = np.where(yy < 80, 2000 + yy, 1900 + yy)
            d0 = _dates(yr, dd_i // 100 % 100, dd_i // 10000, ok)
            full = d0 + _seconds(np.where(ok, vals["_tod"], 0.0))
            full[np.isnat(d0)] = np.datetime64("NaT")
            vals["time"] = full
            good = ~np.isnat(full)
            ref_l.append(lines[good])
            ref_t.append(full[good])
    if not ref_l and tags.time is not None and np.any(~np.isnat(tags.time)):
        g = ~np.isnat(tags.time)
        ref_l.append(tags.lines[g])
        ref_t.append(tags.time[g])
    if not ref_l and "PADCP" in merged:
        vals, _, lines, _ = merged["PADCP"]
        g = ~np.isnat(vals["time"])
        ref_l.append(lines[g])
        ref_t.append(vals["time"][g])
    if not ref_l:
        return np.zeros(0, np.int64), np.zeros(0, "datetime64[ns]")
    rl = np.concatenate(ref_l)
    rt = np.concatenate(ref_t)
    o = np.argsort(rl, kind="stable")
    return rl[o], rt[o]


@dataclass(frozen=True, slots=True)
class _Context:
    """What every family's Dataset of one file needs besides its own values."""

    path: Path
    checksum: str
    yearbase: int | None
    ref_lines: np.ndarray
    ref_time: np.ndarray
    fallback: np.datetime64 | None
    tags: _Tags
    padcp: tuple | None
    tally: _Tally


def _date_sentences(name: str, vals: dict, lines: np.ndarray, ctx: _Context) -> dict:
    """``time`` (and ``time_of_day``) of one family's sentences."""
    data = {}
    if "_tod" in vals and name not in ("ZDA", "RMC"):
        ref = _nearest_ref(lines, ctx.ref_lines, ctx.ref_time)
        if ctx.fallback is not None:
            ref = np.where(np.isnat(ref), ctx.fallback + np.timedelta64(12, "h"), ref)
        t = _date_tod(vals["_tod"], ref)
        data["time"] = (("record",), t, _attrs("", "UTC time of the sentence", "time"))
        data["time_of_day"] = (("record",), vals["_tod"], _attrs("s", "UTC time of day in the sentence"))
    elif name in ("ZDA", "RMC"):
        data["time"] = (("record",), vals["time"], _attrs("", "UTC time of the sentence", "time"))
    return data


@dataclass(frozen=True, slots=True)
class FamilyColumns:
    """One family's sentences of a log as plain arrays: exactly what :func:`read_nmea`'s Dataset
    of the family holds, without building it (the ping path reads hundreds of logs and keeps
    only a few streams of them).

    Attributes
    ----------
    variables : dict
        ``name -> (values, attrs)``, every variable on the ``record`` dimension, in the order
        of the Dataset.
    line : numpy.ndarray
        1-based line number of each record (the Dataset's ``line`` coordinate).
    attrs : dict
        The Dataset's attributes.
    """

    variables: dict
    line: np.ndarray
    attrs: dict

    def __contains__(self, name: str) -> bool:
        return name == "line" or name in self.variables

    def values(self, name: str) -> np.ndarray:
        """The values of variable `name` (or of ``line``)."""
        return self.line if name == "line" else self.variables[name][0]

    def to_dataset(self) -> xr.Dataset:
        """The family's Dataset (dim ``record``, coordinate ``line``)."""
        ds = xr.Dataset({k: xr.Variable(("record",), v, a) for k, (v, a) in self.variables.items()},
                        coords={"line": ("record", self.line, _attrs("1", "line number in the file, 1-based"))})
        ds.attrs = dict(self.attrs)
        return ds


def _columns_of_family(name: str, vals: dict, attrs: dict, lines: np.ndarray, okf: np.ndarray,
                       ctx: _Context) -> FamilyColumns:
    """The variables, line numbers and attributes of one family."""
    data = _date_sentences(name, vals, lines, ctx)
    for k, arr in vals.items():
        if not k.startswith("_") and k not in data:
            data[k] = (("record",), arr, attrs[k])
    data.update(ctx.tags.variables(lines, ctx.yearbase))
    if ctx.padcp is not None and name != "PADCP":
        pv, _, pl, _ = ctx.padcp
        i = np.searchsorted(pl, lines, side="right") - 1
        data["adcp_ensemble"] = (("record",), np.where(
            i >= 0, pv["ensemble_number"][np.maximum(i, 0)], -1), _attrs(
            "1", "ensemble number of the preceding $PADCP tag (-1: none)"))
    if ctx.checksum == "keep":
        data["checksum_ok"] = (("record",), okf, _attrs("1", "checksum valid or absent"))
    tally = ctx.tally
    return FamilyColumns({k: (v[1], v[2]) for k, v in data.items()}, lines + 1, {
        "family": name,
        "source_file": str(ctx.path),
        "n_lines": tally.n_lines,
        "n_bad_checksum": tally.n_bad[name],
        "n_missing_checksum": tally.n_missing_cs[name],
        "n_malformed": tally.n_malformed[name],
        "n_bad_checksum_total": tally.n_bad_total if ctx.checksum == "drop" else 0,
        "n_unrecognised": tally.n_unrec,
        "dropped_lines": _listed(tally.dropped[name]),
        "unrecognised_lines": _listed(tally.unrec_lines),
        "checksum_policy": ctx.checksum,
    })


def read_nmea_columns(path: str | os.PathLike, *, checksum: Literal["drop", "keep", "raise"] = "drop",
                      date: str | np.datetime64 | None = None,
                      yearbase: int | None = None) -> dict[str, FamilyColumns]:
    """:func:`read_nmea` without the Datasets: one :class:`FamilyColumns` per family (the same
    arguments, values, attributes and errors; ``read_nmea(p)[k]`` is
    ``read_nmea_columns(p)[k].to_dataset()``)."""
    if checksum not in ("drop", "keep", "raise"):
        raise ValueError(f"checksum must be 'drop', 'keep' or 'raise'; found {checksum!r}")
    p = Path(os.fspath(path))
    if not p.is_file():
        raise FileNotFoundError(f"no NMEA file at {p}")
    tally = _tally_file(p, checksum)
    tags = _Tags.of(tally, yearbase)
    merged = tally.merged(checksum)
    if checksum == "raise" and tally.first_missing is not None:
        line, name = tally.first_missing
        raise NMEAChecksumError(f"{p}: line {line + 1} has no NMEA checksum although the log's other {name} "
                                "lines carry one (a cut or joined line); use checksum='drop' or 'keep' to "
                                "read past it")
    rl, rt = _find_date_references(merged, tags)
    fallback = None if date is None else np.datetime64(date, "D").astype("datetime64[ns]")
    ctx = _Context(p, checksum, yearbase, rl, rt, fallback, tags, merged.get("PADCP"), tally)
    return {name: _columns_of_family(name, vals, attrs, lines, okf, ctx)
            for name, (vals, attrs, lines, okf) in merged.items()}


def read_nmea(path: str | os.PathLike, *, checksum: Literal["drop", "keep", "raise"] = "drop",
              date: str | np.datetime64 | None = None,
              yearbase: int | None = None) -> dict[str, xr.Dataset]:
    """Read an NMEA log into one Dataset per sentence family.

    Parameters
    ----------
    path : str or path-like
        Text log: plain NMEA, VmDas N1R/N2R (with ``$PADCP`` tags) or UHDAS-style time-tagged
        (``$UNIXD`` lines or a leading time before each ``$``). Never modified.
    checksum : {"drop", "keep", "raise"}, keyword-only
        What to do with sentences whose ``*hh`` checksum is wrong: drop and count them (default),
        keep them with ``checksum_ok`` False, or raise :class:`NMEAChecksumError`.
    date : str or numpy.datetime64, optional, keyword-only
        UTC date (``"2020-08-19"``) for time-of-day sentences when the log has no ZDA/RMC,
        unix-time tags or ``$PADCP`` lines to date them.
    yearbase : int, optional, keyword-only
        Year base of decimal-day (dday) time tags; without it such tags are given as
        ``tag_dday`` (days) instead of ``tag_time``.

    Returns
    -------
    dict of str to xarray.Dataset
        Keyed by family (:data:`FAMILIES`), only families present. Each Dataset has dim
        ``record`` and coordinate ``line``; attributes ``n_lines`` (all lines of the file),
        ``n_bad_checksum`` (lines of this family dropped for a wrong checksum, or for none where
        the log's other lines of the family carry one: ``n_missing_checksum`` of them) and
        ``n_malformed`` (dropped for their fields: too few, or text or numbers out of range),
        ``dropped_lines`` (their 1-based line numbers, the first 1000),
        ``n_bad_checksum_total``, ``n_unrecognised`` (non-empty lines of no known family),
        ``unrecognised_lines`` and ``source_file``.

    Raises
    ------
    FileNotFoundError
        `path` is not a file.
    NMEAChecksumError
        A bad or missing checksum with ``checksum="raise"`` (the message gives the line number).
    ValueError
        An unknown `checksum` policy. No file content raises: damaged lines are dropped and
        counted.
    """
    return {name: fam.to_dataset()
            for name, fam in read_nmea_columns(path, checksum=checksum, date=date, yearbase=yearbase).items()}
