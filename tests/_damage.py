"""Real sentence mixes and damage operations shared by the NMEA/VmDas/WinRiver robustness tests
(hypothesis) and benchmarks/bench_nmea.py (seeded numpy). The sentences are of the kinds the
readers meet in VmDas N1R/N2R, UHDAS and plain logs, with their real checksums."""

from __future__ import annotations

import numpy as np

from adcpkit.io.nmea_write import format_sentence as F

SENTENCES = [
    "$PADCP,1234,20220314,192910.08,2.50",
    F("GPGGA,192907.58,2118.0000,N,15800.0000,W,2,9,0.9,10.0,M,-18.0,M,,"),
    F("GPGGA,235959.99,4804.7124,N,12302.6751,W,1,08,1.1,12.3,M,-18.0,M,3.0,0133"),
    F("GPGGA,000001.00,,,,,0,00,,,M,,M,,"),
    F("GPZDA,192907.58,14,03,2022,00,00"),
    F("HEHDT,40.00,T"),
    F("INHDT,359.99,T"),
    F("GPRMC,120000.00,A,4804.7124,N,12302.6751,W,10.5,45.2,180820,15.8,E"),
    F("GPVTG,45.2,T,30.1,M,10.5,N,19.4,K"),
    F("HCHDG,123.4,0.0,E,15.8,E"),
    F("PASHR,ATT,345600.5,123.4,-1.2,0.5,0.0012,0.0345,0"),
    F("GPPAT,120000.00,4804.7124,N,12302.6751,W,12.3,123.4,-1.2,0.5,0.0012,0.0345,0"),
    F("PASHR,120000.000,123.45,T,0.12,-0.34,0.01,0.02,0.03,0.015,1,1"),
    F("PSXN,20,0,0,0,0"),
    F("PSXN,23,0.1,-0.2,123.4,0.05"),
    "$UNIXD,1597838400.123,0",
    "1597838400.456 " + F("HEHDT,41.00,T"),
    F("GPGSV,3,1,11,03,03,111,00,04,15,270,00,06,01,010,00,13,06,292,00"),
]
EOLS = [b"\r\n", b"\n", b"\r"]
TOKENS = [b"$", b",", b"*", b"\x00", b"\r", b"\n", b"*zz", b"*4", b"*4a", b"$HEHDT,", b"\xff",
          b"\xc3\xa9", b"$GP", b"$GPGGA,", b",,,,", b"\t", b"*00"]


def damage_text(data: bytes, ops) -> bytes:
    """Apply the text damage `ops` of :func:`damage_bytes` to existing bytes."""
    data = bytearray(data)
    _apply(data, ops)
    return bytes(data)


def damage_bytes(lines_idx, eols, ops) -> bytes:
    """Join SENTENCES[i] with EOLS[e], then apply `ops`: tuples (kind, position fraction, arg)
    with kind "flip" (xor arg), "cut" (truncate), "insert" (TOKENS[arg]), "junk" (arg random-ish
    bytes), "delete" (arg bytes) or "dup" (repeat the 40 bytes before)."""
    data = bytearray(b"".join(SENTENCES[i].encode("latin-1") + EOLS[e] for i, e in zip(lines_idx, eols)))
    _apply(data, ops)
    return bytes(data)


def _apply(data: bytearray, ops) -> None:
    for kind, frac, arg in ops:
        i = int(frac * len(data)) if data else 0
        if kind == "flip" and data:
            data[min(i, len(data) - 1)] ^= (arg % 255) + 1
        elif kind == "cut":
            del data[i:]
        elif kind == "insert":
            data[i:i] = TOKENS[arg % len(TOKENS)]
        elif kind == "junk":
            data[i:i] = bytes((arg * 37 + k * 101) % 256 for k in range(1 + arg % 12))
        elif kind == "delete":
            del data[i:i + 1 + arg % 20]
        elif kind == "dup":
            data[i:i] = data[max(0, i - 40):i]


KINDS = ("flip", "cut", "insert", "junk", "delete", "dup")


def random_damage(rng: np.random.Generator) -> bytes:
    """One damaged log from a seeded generator (the benchmark's source)."""
    n = int(rng.integers(0, 40))
    idx = rng.integers(0, len(SENTENCES), n).tolist()
    eols = [int(rng.integers(0, 3)) if rng.random() < 0.2 else 0 for _ in range(n)]
    ops = [(KINDS[int(rng.integers(0, len(KINDS)))], float(rng.random()), int(rng.integers(0, 256)))
           for _ in range(int(rng.integers(0, 7)))]
    return damage_bytes(idx, eols, ops)


def damage_binary(data: bytes, ops) -> bytes:
    """Apply `ops` (kind, position fraction, arg) to a binary file: "flip" (xor arg), "zero"
    (arg bytes), "insert" (arg pseudo-random bytes), "delete" (arg bytes), "cut" (truncate),
    "dup" (repeat the 300 bytes before)."""
    data = bytearray(data)
    for kind, frac, arg in ops:
        if not data:
            break
        i = min(int(frac * len(data)), len(data) - 1)
        if kind == "flip":
            data[i] ^= (arg % 255) + 1
        elif kind == "zero":
            data[i:i + 1 + arg % 64] = bytes(len(data[i:i + 1 + arg % 64]))
        elif kind == "insert":
            data[i:i] = bytes((arg * 53 + k * 29) % 256 for k in range(1 + arg % 80))
        elif kind == "delete":
            del data[i:i + 1 + arg]
        elif kind == "cut":
            del data[i:]
        elif kind == "dup":
            data[i:i] = data[max(0, i - 300):i]
    return bytes(data)


BINARY_KINDS = ("flip", "zero", "insert", "delete", "cut", "dup")
