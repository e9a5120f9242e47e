"""Field columns of lines that share a layout, by fixed byte positions (the fast path's parse).

A logger writes each sentence of a family with the same format, so in a chunk most of its lines
have the same length and their commas at the same places: one *layout*. :func:`columns_from_layouts`
groups a family's lines by length and field count, takes each group's field text as one 2-D
block of bytes (rows: lines) through a strided view, checks that every line of the group has a
digit, a letter or the very same byte (comma, point, sign) where the group's first line has one
(the lines that do not are grouped again, after their own first line), and converts each used field at its fixed columns: digits to an integer mantissa by one
matrix-vector product (exact: at most 15 digits, below 2**53), divided by the power of ten of the
decimals (one correctly rounded division, as pandas' precise converter and Python's float() give
it). Single letters (hemispheres, status, units) and the sentence ID become object strings.

Anything else (a sign that is not leading, a number of more than 15 digits, ``-0`` without a
decimal point, text in a numeric field, a field that is a number on some lines and text on others,
too many distinct layouts) returns None: the caller then parses the lines with pandas' CSV
tokenizer (:func:`adcpkit.io.nmea.fields.split_fields`), which gives the same columns
(tests/test_io_nmea.py compares the two on clean and damaged logs).
"""

from __future__ import annotations

import numpy as np

__all__ = ["classes_from_bytes", "columns_from_layouts"]

_MIN_ROWS = 200  # fewer lines are split in Python (fields.split_fields)
_MAX_DIGITS = 15  # 10**15 < 2**53: the mantissa is an exact float64
_POW10 = 10.0 ** np.arange(_MAX_DIGITS + 1)
_CLASS_TABLE = bytes(48 if 48 <= i < 58 else 65 if 65 <= i < 91 or 97 <= i < 123 else i for i in range(256))
_CHR = np.array([chr(i) for i in range(256)], dtype=object)  # byte -> one-character str


def _is_digit(x: np.ndarray) -> np.ndarray:
    """Bytes that are ASCII digits."""
    return (x - np.uint8(48)) < 10


def _is_letter(x: np.ndarray) -> np.ndarray:
    """Bytes that are ASCII letters."""
    return ((x | np.uint8(32)) - np.uint8(97)) < 26


def _group_by_length(dpos: np.ndarray, seg_end: np.ndarray, nf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, bounds) of lines grouped by field-text length and field count: `order` sorts
    the lines by group, ``bounds`` are the group bounds in it (ending with the line count).
    Lines of one group may still differ in where their commas are (:func:`_same_classes`
    splits them)."""
    key = (seg_end - dpos).astype(np.int64) * 1024 + nf
    if (key == key[0]).all():
        return np.arange(key.size), np.array([0, key.size])
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.concatenate([[True], ks[1:] != ks[:-1]]))
    return order, np.append(starts, key.size)


def _block(b: np.ndarray, start: np.ndarray, width: int) -> np.ndarray:
    """b[start:start+width] of each line as the rows of one (lines, width) uint8 array."""
    if width == 0:
        return np.zeros((start.size, 0), np.uint8)
    view = np.lib.stride_tricks.as_strided(b, shape=(b.size - width + 1, width), strides=(1, 1),
                                           writeable=False)
    return view[start]


def classes_from_bytes(b: np.ndarray) -> np.ndarray:
    """The class of each byte of `b` (uint8): ``0`` for a digit, ``A`` for a letter, the byte
    itself otherwise (one pass of :meth:`bytes.translate`)."""
    return np.frombuffer(b.tobytes().translate(_CLASS_TABLE), np.uint8)


def _same_classes(classes: np.ndarray) -> np.ndarray:
    """Rows of the class block `classes` (lines, bytes) equal to row 0: a digit where the first
    line has a digit, a letter where it has a letter and its very byte elsewhere."""
    eq = classes == classes[0]
    if eq.all():
        return np.ones(classes.shape[0], bool)
    return eq.all(axis=1)


def _number_from_field(block: np.ndarray, values: np.ndarray, s: int, e: int) -> np.ndarray | None:
    """Field text block[:, s:e] (the same digit, sign and point positions on every row) as
    float64, or None when it is not ``[-]digits[.digits]`` of at most 15 digits. `values`:
    `block` as float64 (its columns times their powers of ten, one matrix-vector product)."""
    row0 = block[0, s:e]
    neg = row0[0] == 45
    body = row0[1:] if neg else row0
    dig = _is_digit(body)
    nd = int(dig.sum())
    point = np.flatnonzero(body == 46)
    if not body.size or point.size > 1 or nd + point.size != body.size or nd > _MAX_DIGITS:
        return None
    if point.size and (point[0] == 0 or point[0] == body.size - 1):
        return None  # ".5" and "5.": left to the general parser
    # the weight of each byte: its power of ten among the digits, 0 for the sign and the point
    weights = np.zeros(e - s)
    weights[int(neg) + np.flatnonzero(dig)] = _POW10[nd - 1::-1]
    # exact: the digit bytes (48 + digit) times their powers sum below 58 * 10**15 / 9 < 2**53
    mant = values[:, s:e] @ weights - 48.0 * weights.sum()
    decimals = int(body.size - 1 - point[0]) if point.size else 0
    val = mant / _POW10[decimals] if decimals else mant
    if neg:
        if not point.size and (mant == 0).any():
            return None  # "-0": pandas reads an integer column (0), a float column (-0.0)
        val = -val
    return val


def _strings_from_field(block: np.ndarray, s: int, e: int) -> np.ndarray:
    """Field text block[:, s:e] as object strings."""
    if e - s == 1:
        return _CHR[block[:, s]]
    raw = np.ascontiguousarray(block[:, s:e]).view(f"S{e - s}")[:, 0]
    return raw.astype(f"U{e - s}").astype(object)


def columns_from_layouts(b: np.ndarray, dpos: np.ndarray, seg_end: np.ndarray, commas: np.ndarray,
                         ci: np.ndarray, nf: np.ndarray, used: tuple, classes: np.ndarray | None = None) -> dict | None:
    """The columns `used` of one family's lines, by the fixed field positions of each layout.

    Parameters
    ----------
    b : numpy.ndarray
        The chunk (uint8).
    dpos, seg_end : numpy.ndarray
        Per line, the byte position of its '$' and the exclusive end of its field text (the
        '*' of the checksum or the line end).
    commas : numpy.ndarray
        Byte positions of the chunk's commas, sorted.
    ci, nf : numpy.ndarray
        Per line, the index in `commas` of its first comma and its number of fields (the
        sentence ID included).
    used : tuple of int
        Field numbers to convert (0: the sentence ID).
    classes : numpy.ndarray, optional
        :func:`classes_from_bytes` of `b` (computed when not given; the chunk's families share it).

    Returns
    -------
    dict or None
        Column number -> float64 (NaN where empty or absent) or object strings (NaN where
        empty), for the used columns below the most fields of a line: the columns pandas'
        parser gives (an integer column as float64: the decoders read it as float). None when
        the lines are too few or any line falls outside the layouts handled here (module
        docstring): the caller parses them in general.
    """
    n = dpos.size
    if n < _MIN_ROWS:
        return None
    order, bounds = _group_by_length(dpos, seg_end, nf)
    if classes is None:
        classes = classes_from_bytes(b)
    if bounds.size - 1 > max(16, n // 64):
        return None  # many layouts (free-width fields): the tokenizer is cheaper
    width = int(nf.max())
    cols = [c for c in used if c < width]
    num = {c: np.full(n, np.nan) for c in cols}
    text: dict = {}
    numeric: set = set()
    todo = [order[bounds[g]:bounds[g + 1]] for g in range(bounds.size - 1)]
    n_parts = 0
    while todo:
        rows = todo.pop()
        n_parts += 1
        if n_parts > 2 * (bounds.size - 1) + 16:
            return None
        length = int(seg_end[rows[0]] - dpos[rows[0]]) - 1  # field text after the '$'
        block = _block(b, dpos[rows] + 1, length)
        same = _same_classes(_block(classes, dpos[rows] + 1, length))  # commas, points, signs as line 0
        if not same.all():
            todo.append(rows[~same])
            rows, block = rows[same], block[same]
        ends = np.append(np.flatnonzero(block[0] == 44), length)  # field ends in the block
        k = ends.size
        values = None
        begins = np.concatenate([[0], ends[:-1] + 1])
        for c in cols:
            if c >= k or begins[c] == ends[c]:
                continue  # absent or empty: NaN
            s, e = int(begins[c]), int(ends[c])
            if _is_letter(block[0, s:e]).all():
                if c in numeric or (e - s > 1 and c != 0):
                    return None
                if c not in text:
                    text[c] = np.full(n, np.nan, dtype=object)
                text[c][rows] = _strings_from_field(block, s, e)
                continue
            if c in text:
                return None
            if values is None:
                values = block.astype(np.float64)
            v = _number_from_field(block, values, s, e)
            if v is None:
                return None
            numeric.add(c)
            num[c][rows] = v
    return {c: text[c] if c in text else num[c] for c in cols}
