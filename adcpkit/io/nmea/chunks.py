"""One chunk of an NMEA log, vectorised: lines, sentence families, checksums and field columns.

:func:`split_chunk` takes a chunk of whole lines as uint8 and finds, with numpy only, each
line's ``$``, its family (from the 8 bytes after the ``$``, compared as one uint64), its
``*hh`` checksum (XOR-reduced with ``np.bitwise_xor.reduceat``), whether its field text is clean
(no control or non-ASCII bytes, not all fields empty), numeric time tags before the ``$``, and
the field columns of each family (:mod:`adcpkit.io.nmea.fields`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from adcpkit.io.nmea.fields import floats_from_column, gather_lines, split_fields, split_used_fields
from adcpkit.io.nmea.sentences import FAMILIES, MAX_FIELDS, MIN_FIELDS, USED_FIELDS

__all__ = ["TAG", "Chunk", "classify_ids", "has_lone_cr", "split_chunk"]

#: Family code of ``$UNIXD`` time-tag lines (the codes of :data:`FAMILIES` come first).
TAG = len(FAMILIES)
_NONE = -1  # family code of lines of no known family
_HEX = np.full(256, -1, np.int16)
for _i, _c in enumerate(b"0123456789ABCDEF"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    _HEX[_c] = 10 + _i


@dataclass
class Chunk:
    """What :func:`split_chunk` found in one chunk.

    Attributes
    ----------
    lines : numpy.ndarray
        Global line number (0-based) of each line with a ``$``.
    code : numpy.ndarray
        Its family code (index into :data:`FAMILIES`, :data:`TAG`, or -1).
    ok : numpy.ndarray
        Checksum valid or absent.
    frames : dict
        Family -> :class:`~adcpkit.io.nmea.fields.FieldColumns` of its accepted lines.
    frame_lines, frame_ok : dict
        Family -> global lines and checksum verdicts of the frame rows.
    tag_lines, tag_values : numpy.ndarray
        Lines and values of the time tags (``$UNIXD`` and numeric prefixes).
    n_unrecognised : int
        Non-empty lines of no known family (including lines without ``$``).
    unrecognised_lines : numpy.ndarray
        Their global line numbers, sorted.
    frame_checksum : dict
        Family -> whether each frame row's line carries a ``*hh`` checksum.
    """

    lines: np.ndarray
    code: np.ndarray
    ok: np.ndarray
    frames: dict
    frame_lines: dict
    frame_ok: dict
    tag_lines: np.ndarray
    tag_values: np.ndarray
    n_unrecognised: int
    unrecognised_lines: np.ndarray
    frame_checksum: dict = field(default_factory=dict)


def _key(text: bytes, start: int = 0) -> tuple[np.uint64, np.uint64]:
    """(value, mask) to match `text` at byte `start` of the packed 8-byte window."""
    val = mask = 0
    for i, c in enumerate(text):
        val |= c << (8 * (start + i))
        mask |= 0xFF << (8 * (start + i))
    return np.uint64(val), np.uint64(mask)


def classify_ids(win: np.ndarray) -> np.ndarray:
    """Family code for each line from the 8 bytes after its '$' (packed into one uint64).

    Parameters
    ----------
    win : numpy.ndarray
        (lines, 10) uint8: the bytes after each ``$``, zero beyond the line.
    """
    key = np.ascontiguousarray(win[:, :8]).view("<u8")[:, 0]

    def eq(text, start=0):
        val, mask = _key(text, start)
        return (key & mask) == val

    code = np.full(key.size, _NONE, np.int16)
    standard = ~eq(b"P")
    for k, name in enumerate(("GGA", "RMC", "VTG", "ZDA", "HDT", "HDG")):
        code[standard & eq(name.encode() + b",", 2)] = k
    code[standard & eq(b"PAT,", 2)] = FAMILIES.index("PAT")
    pashr = eq(b"PASHR,")
    code[pashr & (win[:, 6] >= ord("0")) & (win[:, 6] <= ord("9"))] = FAMILIES.index("POSMV")
    rest = np.ascontiguousarray(win[:, 6:10]).view("<u4")[:, 0]
    code[pashr & (rest == np.frombuffer(b"ATT,", "<u4")[0])] = FAMILIES.index("ATT")
    code[pashr & (rest == np.frombuffer(b"PAT,", "<u4")[0])] = FAMILIES.index("PAT")
    code[eq(b"PSXN,20,")] = FAMILIES.index("PSXN20")
    code[eq(b"PSXN,23,")] = FAMILIES.index("PSXN23")
    code[eq(b"PADCP,")] = FAMILIES.index("PADCP")
    code[eq(b"UNIXD,")] = TAG
    return code


def has_lone_cr(data: bytes) -> bool:
    """True when `data` holds a CR that is not the first byte of a CR LF pair."""
    a = np.frombuffer(data, np.uint8)
    if not a.size or not (a == 13).any():
        return False
    if a[-1] == 13:
        return True
    cr = a[:-1] == 13
    return bool(np.count_nonzero(cr) != np.count_nonzero(cr & (a[1:] == 10)))


@dataclass(frozen=True, slots=True)
class _Lines:
    """The non-empty lines of a chunk that hold a '$' (bounds exclusive of the line end)."""

    starts: np.ndarray
    ends: np.ndarray
    lines: np.ndarray
    dpos: np.ndarray  # position of the '$'
    n_nodollar: int
    nodollar_lines: np.ndarray


def _find_sentence_lines(b: np.ndarray, line0: int) -> _Lines:
    """Line bounds (a trailing CR stripped), global line numbers and '$' of each line."""
    n = b.size
    nl = np.flatnonzero(b == 10)
    starts = np.concatenate([[0], nl + 1])
    ends = np.concatenate([nl, [n]])  # exclusive, the newline position
    keep = ends > starts
    starts, ends = starts[keep], ends[keep]
    lines = line0 + np.flatnonzero(keep)
    # strip a trailing carriage return
    cr = b[np.maximum(ends - 1, 0)] == 13
    ends = np.where(cr & (ends > starts), ends - 1, ends)
    at_start = b[np.minimum(starts, n - 1)] == 36 if n else np.zeros(0, bool)  # '$' first: its first '$'
    if at_start.all():
        dpos, has = starts, ends > starts
    else:
        dollars = np.flatnonzero(b == ord("$"))
        di = np.searchsorted(dollars, starts)
        has = di < dollars.size
        dpos = np.where(has, dollars[np.minimum(di, max(dollars.size - 1, 0))] if dollars.size else 0, n)
        has &= dpos < ends
    sel = np.flatnonzero(has)
    n_nodollar = int(np.sum(~has & (ends > starts)))
    nodollar_lines = lines[~has & (ends > starts)]
    return _Lines(starts[sel], ends[sel], lines[sel], dpos[sel], n_nodollar, nodollar_lines)


def _read_id_window(b: np.ndarray, dpos: np.ndarray, ends: np.ndarray, fast: bool) -> np.ndarray:
    """The 10 bytes after each '$', zero beyond the line end."""
    n = b.size
    if fast:
        # the 10 bytes after each '$' through a strided view (rows of the view overlap)
        room = dpos + 11 <= n
        if n >= 10:
            view = np.lib.stride_tricks.as_strided(b, shape=(n - 9, 10), strides=(1, 1), writeable=False)
        if n >= 10 and room.all():
            win = view[dpos + 1]
        else:
            win = np.zeros((dpos.size, 10), np.uint8)
            if n >= 10:
                win[room] = view[dpos[room] + 1]
            edge = np.flatnonzero(~room)
            if edge.size:
                win[edge] = b[np.minimum(dpos[edge, None] + np.arange(1, 11), n - 1)]
        win *= np.arange(10) < (ends - dpos - 1)[:, None]  # zero beyond the line end
    else:
        win_idx = np.minimum(dpos[:, None] + np.arange(1, 11), n - 1)
        win = b[win_idx]
        win[dpos[:, None] + np.arange(1, 11) >= ends[:, None]] = 0
    return win


def _verify_checksums(b: np.ndarray, dpos: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(checksum valid or absent, exclusive end of the field text) of each line: the last '*'
    of the line, then exactly two hex digits (either case), then the end or white space."""
    n = b.size
    # most lines end "*hh": that '*' is their last unless one of the two bytes after it is one
    cand = ends - 3
    last = (cand > dpos) & (b[np.maximum(cand, 0)] == 42) & (b[np.maximum(cand + 1, 0)] != 42) \
        & (b[np.maximum(cand + 2, 0)] != 42)
    spos = np.where(last, cand, 0)
    has_star = last.copy()
    rest = np.flatnonzero(~last)
    if rest.size and np.count_nonzero(b == 42) > np.count_nonzero(last):  # the others: their last '*', if any
        stars = np.flatnonzero(b == ord("*"))
        if stars.size:
            si = np.searchsorted(stars, ends[rest]) - 1
            sp = stars[np.maximum(si, 0)]
            spos[rest] = sp
            has_star[rest] = (si >= 0) & (sp > dpos[rest])
    seg_end = np.where(has_star, spos, ends)  # exclusive end of the field text
    ok = np.ones(ends.size, bool)
    st = np.flatnonzero(has_star)
    if st.size:
        h1 = _HEX[b[np.minimum(spos[st] + 1, n - 1)]]
        h2 = _HEX[b[np.minimum(spos[st] + 2, n - 1)]]
        after = b[np.minimum(spos[st] + 3, n - 1)]
        # exactly two hex digits (either case), then the end of the line or white space
        valid_hex = ((spos[st] + 2 < ends[st]) & (h1 >= 0) & (h2 >= 0)
                     & ((spos[st] + 3 == ends[st]) | (after == 32) | (after == 9)))
        stored = h1 * 16 + h2
        nonempty = spos[st] > dpos[st] + 1
        idx = np.empty(2 * st.size, np.int64)
        idx[0::2] = np.where(nonempty, dpos[st] + 1, spos[st])
        idx[1::2] = spos[st]
        x = np.bitwise_xor.reduceat(b, idx)[0::2].astype(np.int16)
        ok[st] = valid_hex & nonempty & (x == stored)
    return ok, seg_end


def _find_fields(b: np.ndarray, dpos: np.ndarray, seg_end: np.ndarray, fast: bool):
    """(clean, commas, index of each line's first comma, fields per line): a line is clean when
    its field text holds no control or non-ASCII byte and not only empty fields."""
    # control or non-ASCII bytes inside the field text make the line unparseable
    if fast:  # a line's field text never holds its own line end: leave LF (and CR) out
        n_eol = np.count_nonzero(b == 10) + np.count_nonzero(b == 13)
        if np.count_nonzero((b - np.uint8(32)) > 94) > n_eol:  # below 32 or above 126 (uint8 wrap-around)
            badb = np.flatnonzero(((b < 32) | (b > 126)) & (b != 10) & (b != 13))
        else:
            badb = np.zeros(0, np.int64)
    else:
        badb = np.flatnonzero((b < 32) | (b > 126))
    if badb.size:
        nbad = np.searchsorted(badb, seg_end) - np.searchsorted(badb, dpos)
        clean = nbad == 0
    else:
        clean = np.ones(dpos.size, bool)
    commas = np.flatnonzero(b == ord(","))
    ci = np.searchsorted(commas, dpos)
    nf = np.searchsorted(commas, seg_end) - ci + 1
    # a sentence whose data fields are all empty ("$HEHDT,", a line cut after its first comma)
    # says nothing: drop it as malformed
    first_comma = commas[np.minimum(ci, commas.size - 1)] if commas.size else seg_end
    clean &= ~((nf >= 2) & (seg_end - first_comma - 1 == nf - 2))
    return clean, commas, ci, nf


def _read_prefix_tags(b: np.ndarray, ln: _Lines, clean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lines and values of the numeric time tags before the '$' ("<t> $GPGGA,...")."""
    pre = np.flatnonzero(clean & (ln.dpos > ln.starts))
    if not pre.size:
        return np.zeros(0, np.int64), np.zeros(0)
    text = gather_lines(b, ln.starts[pre], ln.dpos[pre])  # the '$' becomes the newline
    vals = pd.to_numeric(pd.Series(text.decode("latin-1").split("\n")[:-1]).str.strip(),
                         errors="coerce").to_numpy(float)
    good = np.isfinite(vals)
    return ln.lines[pre][good], vals[good]


def split_chunk(b: np.ndarray, line0: int, policy: str, fast: bool = False) -> Chunk:
    """Lines, families, checksums and field columns of one chunk of whole lines.

    `fast`: field text gathered with 32-bit indices, the sentence ID window read through a
    strided view, line ends left out of the bad-byte search, only the columns the family
    decoders use converted (pandas' TextReader). Else the reference path (64-bit index arrays,
    every column through read_csv). Both give the same result (tests/test_io_nmea.py checks it).

    Parameters
    ----------
    b : numpy.ndarray
        The chunk as uint8, whole lines each ending with a newline.
    line0 : int
        Global (0-based) number of its first line.
    policy : {"drop", "keep", "raise"}
        The checksum policy ("keep": lines with a bad checksum get field columns too).
    fast : bool
        The fast path.
    """
    ln = _find_sentence_lines(b, line0)
    lines, dpos = ln.lines, ln.dpos
    code = classify_ids(_read_id_window(b, dpos, ln.ends, fast))
    ok, seg_end = _verify_checksums(b, dpos, ln.ends)
    clean, commas, ci, nf = _find_fields(b, dpos, seg_end, fast)
    n_unrec = int(np.sum(code == _NONE)) + ln.n_nodollar
    unrec_lines = np.sort(np.concatenate([lines[code == _NONE], ln.nodollar_lines]))
    chunk = Chunk(lines, code, ok, {}, {}, {}, np.zeros(0, np.int64), np.zeros(0), n_unrec,
                  unrec_lines)
    pre_lines, pre_vals = _read_prefix_tags(b, ln, clean)
    tag_lines = [np.zeros(0, np.int64), pre_lines]
    tag_vals = [np.zeros(0), pre_vals]
    use = clean & ((ok) | (policy == "keep"))
    for k in range(len(FAMILIES) + 1):
        m = np.flatnonzero((code == k) & use)
        if not m.size:
            continue
        name = FAMILIES[k] if k < TAG else "UNIXD"
        if k < TAG:
            m = m[(nf[m] >= MIN_FIELDS[name]) & (nf[m] <= MAX_FIELDS[name])]
            if not m.size:
                continue
        if fast:
            df = split_used_fields(b, dpos[m], seg_end[m], commas, ci[m], nf[m], USED_FIELDS[name])
        else:
            text = gather_lines(b, dpos[m] + 1, seg_end[m])
            df = split_fields(text, int(nf[m].max()))
        if len(df) != m.size:  # cannot happen for sanitised lines; guard row alignment
            raise AssertionError(f"NMEA parser row mismatch for {name}: {len(df)} != {m.size}")
        if k == TAG:
            v = floats_from_column(df, 1)
            good = np.isfinite(v)
            tag_lines.append(lines[m][good])
            tag_vals.append(v[good])
        else:
            chunk.frames[name] = df
            chunk.frame_lines[name] = lines[m]
            chunk.frame_ok[name] = ok[m]
            chunk.frame_checksum[name] = seg_end[m] < ln.ends[m]
    chunk.tag_lines = np.concatenate(tag_lines)
    chunk.tag_values = np.concatenate(tag_vals)
    return chunk
