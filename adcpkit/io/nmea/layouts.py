"""Field columns of lines that share a layout, by fixed byte positions (the fast path's parse).

A logger writes each sentence of a family with the same format, so in a chunk most of its lines
have the same length and their commas at the same places: one *layout*. :func:`columns_from_layouts`
groups a family's lines by length and field count, takes each group's field text as one 2-D
block of bytes (rows: lines) through a strided view, checks that every line of the group has a
digit, a letter or the very same byte (comma, point, sign) where the group's first line has one
(the lines that do not are grouped again, after their own first line), and converts each used
field at its fixed columns: digits to an integer mantissa by one matrix-vector product (exact:
at most 15 digits, below 2**53; over slabs of lines), divided by the power of ten of the decimals (one correctly rounded division, as pandas' precise converter and Python's float() give
it). Single letters (hemispheres, status, units) and the sentence ID become object strings.

Anything else (a sign that is not leading, a number of more than 15 digits, ``-0`` without a
decimal point, text in a numeric field, a field that is a number on some lines and text on others,
too many distinct layouts) returns None: the caller then parses the lines with pandas' CSV
tokenizer (:func:`adcpkit.io.nmea.fields.split_fields`), which gives the same columns
(tests/test_io_nmea.py compares the two on clean and damaged logs).
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["columns_from_layouts"]

_MIN_ROWS = 200  # fewer lines are split in Python (fields.split_fields)
_MAX_DIGITS = 15  # 10**15 < 2**53: the mantissa is an exact float64
_SLAB = 2048  # lines converted to float64 at a time (a slab of a layout block stays in cache)
_POW10 = 10.0 ** np.arange(_MAX_DIGITS + 1)
_CLASS_TABLE = bytes(  # byte -> its class: "0" for a digit, "A" for a letter, else itself
    48 if 48 <= i < 58 else 65 if 65 <= i < 91 or 97 <= i < 123 else i for i in range(256))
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


def _same_classes(block: np.ndarray) -> np.ndarray:
    """Rows of `block` (lines, bytes) with a digit where row 0 has a digit, a letter where it
    has a letter and row 0's very byte elsewhere (commas, points, signs)."""
    row0 = block[0]
    dig, let = _is_digit(row0), _is_letter(row0)
    other = ~dig & ~let
    same_digits = _is_digit(block) == dig
    if same_digits.all() and (block[:, other] == row0[other]).all() and _is_letter(block[:, let]).all():
        return np.ones(block.shape[0], bool)
    return (same_digits.all(axis=1) & (block[:, other] == row0[other]).all(axis=1)
            & _is_letter(block[:, let]).all(axis=1))


@functools.lru_cache(maxsize=4096)
def _kind_of_field(pattern: bytes) -> tuple | None:
    """What a field of byte classes `pattern` (``_CLASS_TABLE``: ``b"-00.000"``) is:
    ``("text",)`` for letters, ``("number", weights, offset, decimals, negative)`` for
    ``[-]digits[.digits]`` of at most 15 digits (`weights`: each byte's power of ten among the
    digits, 0 for the sign and the point; `offset`: 48 times their sum), else None."""
    if pattern and pattern.isalpha():
        return ("text",)
    neg = pattern[:1] == b"-"
    body = pattern[1:] if neg else pattern
    whole, point, frac = body.partition(b".")
    if not whole or (point and not frac) or whole.strip(b"0") or frac.strip(b"0"):
        return None  # empty, "5.", ".5", a second point, another byte: left to the general parser
    nd = len(whole) + len(frac)
    if nd > _MAX_DIGITS:
        return None
    weights = np.zeros(len(pattern))
    digit = [i for i, c in enumerate(pattern) if c == 48]
    weights[digit] = _POW10[nd - 1::-1]
    return ("number", weights, 48.0 * weights.sum(), len(frac), neg)


def _mantissas_from_fields(block: np.ndarray, fields: list) -> list:
    """The integer mantissas (float64, exact) of the numeric `fields` ``(s, e, kind)`` of
    `block` (lines, bytes): each field's bytes times their :func:`_kind_of_field` weights, less
    its offset, over slabs of lines that the float64 copy of the block keeps in cache."""
    out = [np.empty(block.shape[0]) for _ in fields]
    for i in range(0, block.shape[0], _SLAB):
        values = block[i:i + _SLAB].astype(np.float64)
        for (s, e, kind), m in zip(fields, out):
            # exact: the digit bytes (48 + digit) times their powers sum below 58 * 10**15 / 9 < 2**53
            np.subtract(values[:, s:e] @ kind[1], kind[2], out=m[i:i + _SLAB])
    return out


def _number_from_mantissa(mant: np.ndarray, kind: tuple) -> np.ndarray | None:
    """The numbers of a field of :func:`_kind_of_field` `kind` from their mantissas `mant`
    (divided by the power of ten of the decimals: correctly rounded); None for a ``-0``
    without a point (pandas reads an integer column: 0; a float column: -0.0)."""
    _, _, _, decimals, neg = kind
    val = mant / _POW10[decimals] if decimals else mant
    if neg:
        if not decimals and (mant == 0).any():
            return None
        val = -val
    return val


def _strings_from_field(block: np.ndarray, s: int, e: int) -> np.ndarray:
    """Field text block[:, s:e] as object strings."""
    if e - s == 1:
        return _CHR[block[:, s]]
    raw = np.ascontiguousarray(block[:, s:e]).view(f"S{e - s}")[:, 0]
    return raw.astype(f"U{e - s}").astype(object)


def columns_from_layouts(b: np.ndarray, dpos: np.ndarray, seg_end: np.ndarray, nf: np.ndarray,
                         used: tuple) -> dict | None:
    """The columns `used` of one family's lines, by the fixed field positions of each layout.

    Parameters
    ----------
    b : numpy.ndarray
        The chunk (uint8).
    dpos, seg_end : numpy.ndarray
        Per line, the byte position of its '$' and the exclusive end of its field text (the
        '*' of the checksum or the line end).
    nf : numpy.ndarray
        Per line, its number of fields (the sentence ID included).
    used : tuple of int
        Field numbers to convert (0: the sentence ID).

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
        same = _same_classes(block)  # the commas, points and signs of line 0
        if not same.all():
            todo.append(rows[~same])
            rows, block = rows[same], block[same]
        pattern = block[0].tobytes().translate(_CLASS_TABLE)  # b"GPGGA,000000.00,..." -> b"AAAAA,000000.00,..."
        whole = rows.size == n  # one layout: rows is every line, in order
        numbers = []
        begin = 0
        for c, field in enumerate(pattern.split(b",")):
            s, e, begin = begin, begin + len(field), begin + len(field) + 1
            if c not in num or s == e:
                continue  # not used, or empty: NaN
            kind = _kind_of_field(field)
            if kind is None:
                return None
            if kind[0] == "text":
                if c in numeric or (e - s > 1 and c != 0):
                    return None
                got = _strings_from_field(block, s, e)
                if whole:
                    text[c] = got
                else:
                    text.setdefault(c, np.full(n, np.nan, dtype=object))[rows] = got
                continue
            if c in text:
                return None
            numeric.add(c)
            numbers.append((c, s, e, kind))
        mants = _mantissas_from_fields(block, [f[1:] for f in numbers]) if numbers else []
        for (c, _, _, kind), mant in zip(numbers, mants):
            v = _number_from_mantissa(mant, kind)
            if v is None:
                return None
            if whole:
                num[c] = v
            else:
                num[c][rows] = v
    return {c: text[c] if c in text else num[c] for c in cols}
