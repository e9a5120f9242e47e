"""The records of a UHDAS serial log, one table per message, from the ``.rbin`` file or from the
text log itself, with the same columns either way.

A message record is what ``asc2bin`` writes into ``rbin/<device>/<base>.<msg>.rbin``
(pycurrents ``pycurrents/data/nmea/msg.py`` ``field_dict1`` with ``m_dday`` appended by
``pycurrents/data/nmea/asc2bin.py``): the PC clock of the time tag (``u_dday``), the fields of
the sentence, and the monotonic clock of the tag (``m_dday``). In a text log
(``raw/<device>/<base>.<ext>``, written by the serial logger ``ser_asc``) every sentence follows
its time tag on the line before, ``$UNIXD,<PC dday>,<monotonic dday>`` (``serial_c/ser_subs.c``
``write_line``) or, in newer UHDAS, ``$PYRTM,<yearbase>,<PC dday>,<monotonic dday>`` (``msg.py``
``get_UNIX_dday``). The sentences are decoded by :func:`adcpkit.io.read_nmea` (checksums,
malformed lines, counts); a sentence whose previous line is not a valid tag is dropped and
counted, as ``asc2bin`` does.

Time of day to decimal day, as ``asc2bin``: the UTC time of day of a GGA, POS MV ``$PASHR`` or
``$GPPAT`` sentence is placed on the day nearest the tag's PC clock (``frac_to_dday``), and a
GGA or ``$PASHR`` repeating the previous record's time (within 1e-7 day) is dropped
(``check_gga_dday``). Ashtech ``$PASHR,ATT`` carries GPS seconds of week: its ``dday`` is the
time of day after the GPS-UTC leap seconds, placed the same way (``check_adu_dday``); the
streams time it by the monotonic clock anyway (:mod:`adcpkit.io.uhdas.streams`).
"""

from __future__ import annotations

import gzip
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adcpkit.io.nmea import read_nmea
from adcpkit.io.uhdas.binfile import read_binfile

__all__ = ["MESSAGE_COLUMNS", "MESSAGE_FAMILIES", "Records", "records_from_rbin", "records_from_text",
           "frac_to_dday", "messages_in_text", "text_tag_ends"]

#: Columns of each message read, in ``.rbin`` order (pycurrents ``msg.py`` ``field_dict1`` plus
#: ``m_dday``): ``gps`` (GGA), ``hdg`` (HDT gyro), ``pmv`` (POS MV ``$PASHR``), ``paq`` (Ashtech
#: ``$GPPAT``; ``pat`` the same), ``adu`` (Ashtech ``$PASHR,ATT``), ``sea`` (Seapath ``$PSXN,23`` with the quality
#: of the preceding ``$PSXN,20`` and the time of the preceding GGA).
MESSAGE_COLUMNS = {
    "gps": ("u_dday", "dday", "lon", "lat", "quality", "hdop", "m_dday"),
    "hdg": ("u_dday", "heading", "m_dday"),
    "pmv": ("u_dday", "dday", "heading", "roll", "pitch", "heave", "acc_roll", "acc_pitch", "acc_heading",
            "flag_GAMS", "flag_IMU", "m_dday"),
    "paq": ("u_dday", "dday", "lon", "lat", "alt", "heading", "pitch", "roll", "mrms", "brms", "reacq",
            "m_dday"),
    "adu": ("u_dday", "dday", "heading", "pitch", "roll", "mrms", "brms", "reacq", "m_dday"),
    "pat": ("u_dday", "dday", "lon", "lat", "alt", "heading", "pitch", "roll", "mrms", "brms", "reacq",
            "m_dday"),
    "sea": ("u_dday", "dday", "roll", "pitch", "heading", "heave", "height_qual", "head_qual", "rp_qual",
            "m_dday"),
}
#: The :func:`adcpkit.io.read_nmea` family each message is decoded from in a text log.
MESSAGE_FAMILIES = {"gps": "GGA", "hdg": "HDT", "pmv": "POSMV", "paq": "PAT", "pat": "PAT", "adu": "ATT",
                    "sea": "PSXN23"}

_SENTENCE_RE = {  # what a log's first bytes must hold for the message to be there
    "gps": re.compile(rb"\$..GGA,"), "hdg": re.compile(rb"\$..HDT,"),
    "pmv": re.compile(rb"\$PASHR,\d{6}"), "paq": re.compile(rb"\$(GPPAT|PASHR,PAT),"),
    "adu": re.compile(rb"\$PASHR,ATT,"), "sea": re.compile(rb"\$PSXN,23,"),
}
_DUP_DAYS = 1e-7  # asc2bin's "same time" for repeated GGA/PASHR records, days (about 0.01 s)
# GPS - UTC leap seconds (for $PASHR,ATT), from 2006 on, as msg.py gps_leapseconds
_LEAPS = ((np.datetime64("2006-01-01T23:59:59"), 14), (np.datetime64("2009-01-01T23:59:59"), 15),
          (np.datetime64("2012-07-01T23:59:59"), 16), (np.datetime64("2015-07-01T23:59:59"), 17),
          (np.datetime64("2016-12-31T23:59:59"), 18))


@dataclass
class Records:
    """The records of one message of one log file.

    Attributes
    ----------
    message : str
        ``gps``, ``hdg``, ``pmv``, ``paq``, ``adu`` or ``sea``.
    columns : dict of str to numpy.ndarray
        :data:`MESSAGE_COLUMNS` of the message (float64; NaN where a field is empty);
        ``u_dday`` and ``dday`` are decimal days of the log's year base.
    yearbase : int or None
        Year base of the ``$PYRTM`` tags (None: not given by the log; ``$UNIXD`` and ``.rbin``).
    n_damaged : int
        Records dropped as damaged: bad checksum, malformed sentence, sentence without a valid
        time tag before it, a partial record at the end of an ``.rbin``.
    """

    message: str
    columns: dict = field(default_factory=dict)
    yearbase: int | None = None
    n_damaged: int = 0

    @property
    def n(self) -> int:
        """Number of records."""
        return int(self.columns["m_dday"].size) if "m_dday" in self.columns else 0


def frac_to_dday(u_dday: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """The decimal day nearest the PC clock `u_dday` with day fraction `frac` (pycurrents
    ``msg.frac_to_dday``: ``round(u - frac) + frac``), days."""
    return np.round(u_dday - frac) + frac


def _empty(message: str) -> dict:
    return {c: np.zeros(0) for c in MESSAGE_COLUMNS[message]}


def records_from_rbin(path: str | os.PathLike, message: str) -> Records:
    """The records of an ``.rbin`` file of `message` (columns by name; one missing from the file
    is NaN, e.g. ``reacq`` of a ``pat`` rbin)."""
    bf = read_binfile(path)
    n = bf.data.shape[0]
    cols = {c: (bf.column(c).copy() if c in bf.columns else np.full(n, np.nan)) for c in MESSAGE_COLUMNS[message]}
    return Records(message, cols, None, bf.n_partial)


@dataclass
class _Tags:
    """The valid time tags of a text log: 0-based line numbers, PC dday, monotonic dday and the
    year base of ``$PYRTM`` tags (0 for ``$UNIXD``); the number of damaged tag lines."""

    line: np.ndarray
    u: np.ndarray
    m: np.ndarray
    year: np.ndarray
    n_bad: int
    n_complete: int  # lines ending with a newline (a cut last line is not read)


def _tag_values(body: list[bytes], n_fields: int) -> np.ndarray:
    """The numbers of tag lines (the text after ``$UNIXD,`` or ``$PYRTM,``), (n, n_fields); NaN
    rows for lines that are not `n_fields` numbers."""
    out = np.full((len(body), n_fields), np.nan)
    if not body:
        return out
    try:  # all well formed: one parse (the usual case)
        vals = np.array(b",".join(body).split(b","), dtype=float)
        if vals.size == len(body) * n_fields:
            return vals.reshape(-1, n_fields)
    except ValueError:
        pass
    for i, ln in enumerate(body):  # some damaged: line by line
        f = ln.split(b",")
        try:
            if len(f) == n_fields:
                out[i] = [float(x) for x in f]
        except ValueError:
            pass
    return out


def _scan_tags(data: bytes) -> _Tags:
    """The time tags of the text `data` (line ends normalised to LF; a last line without its
    newline, cut by a logger that stopped, is not read)."""
    arr = np.frombuffer(data, np.uint8)
    nl = np.flatnonzero(arr == 10)
    if not nl.size:
        z = np.zeros(0)
        return _Tags(np.zeros(0, np.int64), z, z, np.zeros(0, np.int64), 0, 0)
    starts = np.r_[0, nl[:-1] + 1]
    long = np.flatnonzero(nl - starts >= 8)
    pre = arr[starts[long][:, None] + np.arange(7)]
    lines, us, ms, ys = [], [], [], []
    bad = 0
    for prefix, n_fields in ((b"$UNIXD,", 2), (b"$PYRTM,", 3)):
        hit = long[(pre == np.frombuffer(prefix, np.uint8)).all(axis=1)]
        if not hit.size:
            continue
        body = [data[s + 7:e] for s, e in zip(starts[hit], nl[hit])]
        if prefix == b"$UNIXD,":  # the first and last fields (msg.py): an old one-field tag has
            # the PC clock for both
            body = [b if b.count(b",") == 1 else (b + b"," + b if b"," not in b
                                                   else b[:b.index(b",")] + b[b.rindex(b","):]) for b in body]
        v = _tag_values(body, n_fields)
        if n_fields == 2:
            u, m, y = v[:, 0], v[:, 1], np.zeros(hit.size, np.int64)
        else:
            y, u, m = np.nan_to_num(v[:, 0]).astype(np.int64), v[:, 1], v[:, 2]
        ok = np.isfinite(u) & np.isfinite(m)
        bad += int((~ok).sum())
        lines.append(hit[ok])
        us.append(u[ok])
        ms.append(m[ok])
        ys.append(y[ok])
    if not lines:
        z = np.zeros(0)
        return _Tags(np.zeros(0, np.int64), z, z, np.zeros(0, np.int64), bad, int(nl.size))
    line = np.concatenate(lines)
    o = np.argsort(line, kind="stable")
    return _Tags(line[o].astype(np.int64), np.concatenate(us)[o], np.concatenate(ms)[o],
                 np.concatenate(ys)[o], bad, int(nl.size))


def _normalised(path: Path) -> bytes:
    """The log's bytes with CR LF and lone CR as LF (gzip logs decompressed)."""
    opener = gzip.open if path.suffix.lower() == ".gz" else open
    with opener(path, "rb") as fh:
        data = fh.read()
    return data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")


def _plain_copy(path: Path, tmp: str, data: bytes) -> Path:
    """A plain copy of a gzip log for :func:`read_nmea` (the input is never modified)."""
    plain = Path(tmp) / path.with_suffix("").name
    plain.write_bytes(data)
    return plain


def text_tag_ends(path: str | os.PathLike) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
    """(PC dday, monotonic dday) of the first and last time tags of a text log, from its first
    and last 16 kB (a gzip log is read whole); None where there is none."""
    p = Path(os.fspath(path))
    if p.suffix.lower() == ".gz":
        head = tail = _normalised(p)
    else:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            head = fh.read(1 << 14)
            fh.seek(max(size - (1 << 14), 0))
            tail = fh.read(1 << 14)
        head = head.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        tail = tail.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        if size > (1 << 14):
            tail = tail[tail.find(b"\n") + 1:]  # from the first whole line
    th, tt = _scan_tags(head), _scan_tags(tail)
    first = (float(th.u[0]), float(th.m[0])) if th.u.size else None
    last = (float(tt.u[-1]), float(tt.m[-1])) if tt.u.size else None
    return first, last


def messages_in_text(head: bytes) -> set[str]:
    """The messages of :data:`MESSAGE_COLUMNS` whose sentences appear in `head` (a log's first
    bytes)."""
    return {m for m, rx in _SENTENCE_RE.items() if rx.search(head)}


def _gps_minus_utc_s(u_dday: np.ndarray, yearbase: int) -> np.ndarray:
    t = np.datetime64(f"{yearbase:04d}-01-01") + (u_dday * 86400).astype("timedelta64[s]")
    out = np.full(u_dday.size, 13.0)
    for when, s in _LEAPS:
        out[t > when] = s
    return out


def _drop_repeats(cols: dict) -> dict:
    """Drop records repeating the previous record's ``dday`` (asc2bin ``check_gga_dday``)."""
    d = cols["dday"]
    keep = np.ones(d.size, bool)
    keep[1:] = ~(np.abs(np.diff(d)) < _DUP_DAYS)
    return {k: v[keep] for k, v in cols.items()}


def _family_records(message: str, fams: dict, tags: _Tags, yearbase_hint: int) -> Records:
    """The records of `message` from the decoded families of one text log and its tags."""
    fam = fams.get(MESSAGE_FAMILIES[message])
    if fam is None:
        return Records(message, _empty(message))
    line0 = fam["line"].values.astype(np.int64) - 1  # 0-based line of each sentence
    prev = line0 - 1  # the tag is on the line before the sentence
    if tags.line.size:
        j = np.minimum(np.searchsorted(tags.line, prev), tags.line.size - 1)
        has = (tags.line[j] == prev) & (line0 < tags.n_complete)
    else:
        j, has = np.zeros(line0.size, np.int64), np.zeros(line0.size, bool)
    n_untagged = int((~has).sum())
    u, m = tags.u[j[has]], tags.m[j[has]]

    def col(name):
        return fam[name].values.astype(float)[has]

    c: dict = {"u_dday": u, "m_dday": m}
    if message in ("gps", "pmv", "paq", "pat"):
        c["dday"] = frac_to_dday(u, col("time_of_day") / 86400.0)
    if message == "gps":
        c.update(lon=col("lon"), lat=col("lat"), quality=col("quality"), hdop=col("hdop"))
    elif message == "hdg":
        c["heading"] = col("heading")
    elif message == "pmv":
        # field 10 of $PASHR is the aiding status (asc2bin's flag_GAMS), field 11 the IMU status
        c.update(heading=col("heading"), roll=col("roll"), pitch=col("pitch"), heave=col("heave"),
                 acc_roll=col("roll_accuracy"), acc_pitch=col("pitch_accuracy"),
                 acc_heading=col("heading_accuracy"), flag_GAMS=col("aiding_flag"), flag_IMU=col("gams_flag"))
    elif message in ("paq", "pat"):
        c.update(lon=col("lon"), lat=col("lat"), alt=col("altitude"), heading=col("heading"), pitch=col("pitch"),
                 roll=col("roll"), mrms=col("mrms"), brms=col("brms"), reacq=col("reacquisition"))
    elif message == "adu":
        sod = np.mod(col("seconds_of_week"), 86400.0) - _gps_minus_utc_s(u, yearbase_hint)
        c.update(dday=frac_to_dday(u, sod / 86400.0), heading=col("heading"), pitch=col("pitch"),
                 roll=col("roll"), mrms=col("mrms"), brms=col("brms"), reacq=col("reacquisition"))
    elif message == "sea":
        c.update(_sea_columns(fams, line0[has], u, col))
    cols = {k: np.asarray(c[k], float) for k in MESSAGE_COLUMNS[message]}
    if message in ("gps", "pmv"):
        cols = _drop_repeats(cols)
    bad = int(fam.attrs.get("n_bad_checksum", 0)) + int(fam.attrs.get("n_malformed", 0))
    year = int(tags.year[0]) if tags.year.size and tags.year[0] > 0 else None
    return Records(message, cols, year, bad + n_untagged)


def _sea_columns(fams: dict, lines: np.ndarray, u: np.ndarray, col) -> dict:
    """Seapath ``sea`` record: the ``$PSXN,23`` values, the quality of the preceding
    ``$PSXN,20`` and the time of the preceding GGA (asc2bin ``get_sea``)."""
    out = {"roll": col("roll"), "pitch": col("pitch"), "heading": col("heading"), "heave": col("heave")}

    def preceding(name, var):
        f = fams.get(name)
        if f is None:
            return np.full(lines.size, np.nan)
        fl = f["line"].values.astype(np.int64) - 1
        i = np.searchsorted(fl, lines) - 1
        v = f[var].values.astype(float)
        return np.where(i >= 0, v[np.maximum(i, 0)], np.nan)

    out["height_qual"] = preceding("PSXN20", "height_quality")
    out["head_qual"] = preceding("PSXN20", "heading_quality")
    out["rp_qual"] = preceding("PSXN20", "attitude_quality")
    out["dday"] = frac_to_dday(u, preceding("GGA", "time_of_day") / 86400.0)
    return out


def records_from_text(path: str | os.PathLike, messages, *, yearbase_hint: int) -> tuple[dict, int]:
    """The records of `messages` in one UHDAS text log.

    Parameters
    ----------
    path : str or path-like
        The log (``raw/<device>/<base>.<ext>``, plain or ``.gz``; never modified).
    messages : iterable of str
        Messages of :data:`MESSAGE_COLUMNS` wanted.
    yearbase_hint : int, keyword-only
        Year of the file name, for the GPS-UTC leap seconds of ``$PASHR,ATT`` (year).

    Returns
    -------
    (dict of str to Records, int)
        The records of each message asked for (empty where none), and the damaged lines of
        the log's other families. A damaged time tag is counted through the sentence it leaves
        without a tag, so that every lost record is counted once.
    """
    p = Path(os.fspath(path))
    if not p.is_file():
        raise FileNotFoundError(f"no UHDAS log at {p}")
    data = _normalised(p)
    tags = _scan_tags(data)
    if p.suffix.lower() == ".gz":  # read_nmea reads plain files; its line numbers are ours
        with tempfile.TemporaryDirectory(prefix="adcpkit_uhdas_") as tmp:
            fams = {k: v.load() for k, v in read_nmea(_plain_copy(p, tmp, data)).items()}
    else:
        fams = read_nmea(p)
    out = {m: _family_records(m, fams, tags, yearbase_hint) for m in messages}
    used = {MESSAGE_FAMILIES[m] for m in messages}
    other = sum(int(f.attrs.get("n_bad_checksum", 0)) + int(f.attrs.get("n_malformed", 0))
                for k, f in fams.items() if k not in used)
    return out, other
