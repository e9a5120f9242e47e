"""Benchmark and fuzz of the NMEA reader (and of read_vmdas / read_winriver on damaged input).

Usage::

    python benchmarks/bench_nmea.py [--lines 1000000] [--fuzz 10000] [--readers 1000] [--seed 0]

- throughput: :func:`adcpkit.io.read_nmea` on a log of `--lines` lines of four families (GGA,
  HDT, PASHR ATT, ZDA), lines per second and MB/s (target: 1e7 lines in about 20 s); then on
  12 VmDas-style N1R/N2R logs of ~1.5 MB each (the logs average_pings reads), MB/s of CPU time,
  through the reader's fast path and its reference path (``adcpkit.io.nmea.read._FAST``);
- ``--fuzz N``: N damaged logs (real sentence mixes from tests/_damage.py with random
  truncation, insertion, byte flips, line-ending changes) through read_nmea; prints the count
  of each outcome. The target is zero undocumented exceptions: with ``checksum="drop"`` no
  content may raise at all;
- ``--readers N``: N damaged synthetic ENR + N1R + N2R sets through read_vmdas and N damaged
  copies of the first 40 ensembles of ../shared/data/winriver01.PD0 through read_winriver
  (skipped with a message when that file is absent); outcomes counted, target zero exceptions
  other than adcpkit's documented ValueError subclasses.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from _damage import BINARY_KINDS, KINDS, damage_binary, damage_text, random_damage  # noqa: E402

from adcpkit.exceptions import AdcpkitError  # noqa: E402
from adcpkit.io.nmea import read_nmea  # noqa: E402
from adcpkit.io.nmea_write import format_sentence as F  # noqa: E402

SHARED = Path(os.environ.get("ADCPKIT_SHARED_DATA", HERE.parents[1] / "shared" / "data"))


def _read_all(paths: list[Path], reference: bool) -> tuple[int, float]:
    """Sentences read from `paths` and the best CPU time of 3 passes (the page cache is warm);
    `reference` runs the reader's reference path instead of its fast path."""
    from adcpkit.io.nmea import read as nmea_read
    nmea_read._FAST = not reference
    try:
        best, n = float("inf"), 0
        for _ in range(3):
            t0 = time.process_time()
            n = sum(ds.sizes["record"] for p in paths for ds in read_nmea(p).values())
            best = min(best, time.process_time() - t0)
    finally:
        nmea_read._FAST = True
    return n, best


def throughput(n_lines: int, directory: Path) -> None:
    block = [F("GPGGA,120000.00,4804.7124,N,12302.6751,W,2,9,0.9,12.3,M,-18.0,M,3.0,0133"),
             F("HEHDT,123.45,T"), F("PASHR,ATT,345600.5,123.4,-1.2,0.5,0.0012,0.0345,0"),
             F("GPZDA,120000.00,18,08,2020,00,00")]
    path = directory / "big.nmea"
    path.write_text("\r\n".join(block * (n_lines // 4)) + "\r\n", encoding="ascii")
    read_nmea(path)  # warm the page cache
    t0 = time.perf_counter()
    out = read_nmea(path)
    dt = time.perf_counter() - t0
    n = sum(ds.sizes["record"] for ds in out.values())
    mb = path.stat().st_size / 1e6
    print(f"read_nmea: {n} sentences from {mb:.1f} MB in {dt:.2f} s = "
          f"{n / dt:,.0f} lines/s, {mb / dt:.1f} MB/s (1e7 lines would take {1e7 / (n / dt):.1f} s)")
    # VmDas-style logs as average_pings reads them: files of ~1.5 MB, N1R (GGA each second,
    # $PADCP each 2 s ping) and N2R (POS MV $PASHR and HDT each second, $PADCP)
    n1r = [F("GPGGA,000001.00,2100.006101,N,15759.999656,W,2,10,0.9,12.0,M,-18.0,M,,"),
           "$PADCP,1,20240530,000004.50,2.50",
           F("GPGGA,000002.00,2100.009073,N,15759.999168,W,2,10,0.9,12.0,M,-18.0,M,,")]
    n2r = [F("PASHR,000001.000,13.410,T,0.000,0.000,0.00,0.010,0.010,0.01410,2,1"), F("HEHDT,14.83,T"),
           "$PADCP,1,20240530,000004.50,2.50",
           F("PASHR,000002.000,13.375,T,0.000,0.000,0.00,0.010,0.010,0.01007,2,1"), F("HEHDT,14.82,T")]
    logs = []
    for k in range(6):
        for ext, block in (("N1R", n1r), ("N2R", n2r)):
            q = directory / f"log{k}.{ext}"
            q.write_text("\r\n".join(block * (21600 // len(block))) + "\r\n", encoding="ascii")
            logs.append(q)
    mb = sum(q.stat().st_size for q in logs) / 1e6
    for label, ref in (("fast path", False), ("reference path", True)):
        n, dt = _read_all(logs, ref)
        print(f"read_nmea, {len(logs)} N1R/N2R-style logs ({mb:.1f} MB), {label}: {n} sentences in "
              f"{dt:.3f} s CPU = {mb / dt:.1f} MB/s")


def _outcome(counts: collections.Counter, first: dict, label: str, call) -> None:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            call()
        counts[f"{label}: ok"] += 1
    except AdcpkitError as exc:
        counts[f"{label}: {type(exc).__name__} (documented)"] += 1
    except Exception as exc:  # the failure this benchmark hunts for
        tb = traceback.extract_tb(exc.__traceback__)[-1]
        key = f"{label}: UNDOCUMENTED {type(exc).__name__} at {Path(tb.filename).name}:{tb.lineno}"
        counts[key] += 1
        first.setdefault(key, repr(exc)[:300])


def fuzz_nmea(n: int, seed: int, directory: Path) -> int:
    rng = np.random.default_rng(seed)
    counts: collections.Counter = collections.Counter()
    first: dict = {}
    path = directory / "fuzz.nmea"
    dropped = 0
    t0 = time.perf_counter()
    for _ in range(n):
        path.write_bytes(random_damage(rng))

        def call():
            nonlocal dropped
            out = read_nmea(path)
            for ds in out.values():
                dropped += ds.attrs["n_malformed"] + ds.attrs["n_bad_checksum"]
        _outcome(counts, first, "read_nmea", call)
    dt = time.perf_counter() - t0
    print(f"fuzz read_nmea: {n} damaged logs in {dt:.0f} s; {dropped} damaged lines dropped and "
          f"counted; outcomes {dict(counts)}")
    for k, v in first.items():
        print(f"  first {k}: {v}")
    return sum(v for k, v in counts.items() if "UNDOCUMENTED" in k)


def fuzz_readers(n: int, seed: int, directory: Path) -> int:
    from test_io_vmdas import _simulated_enr_set

    from adcpkit.io.pd0.scan import walk_headers
    from adcpkit.io.vmdas import read_vmdas
    from adcpkit.io.winriver import read_winriver
    rng = np.random.default_rng(seed)
    counts: collections.Counter = collections.Counter()
    first: dict = {}
    base = directory / "base"
    base.mkdir()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paths, _ = _simulated_enr_set(base, n=20, nc=6)
    enr, n1r, n2r = (p.read_bytes() for p in paths)
    wr_path = SHARED / "winriver01.PD0"
    if wr_path.is_file():
        data = wr_path.read_bytes()
        wr = data[:int(walk_headers(np.frombuffer(data, np.uint8)).starts[40])]
    else:
        wr = None
        print(f"read_winriver fuzz skipped: {wr_path} not found")

    def ops(kinds, k):
        return [(kinds[int(rng.integers(0, len(kinds)))], float(rng.random()),
                 int(rng.integers(0, 256))) for _ in range(int(rng.integers(0, k)))]
    t0 = time.perf_counter()
    for _ in range(n):
        (directory / "x.ENR").write_bytes(damage_binary(enr, ops(BINARY_KINDS, 6)))
        (directory / "x.N1R").write_bytes(damage_text(n1r, ops(KINDS, 6)))
        (directory / "x.N2R").write_bytes(damage_text(n2r, ops(KINDS, 6)))
        _outcome(counts, first, "read_vmdas", lambda: read_vmdas(
            directory / "x.ENR", directory / "x.N1R", directory / "x.N2R"))
        if wr is not None:
            (directory / "x.PD0").write_bytes(damage_binary(wr, ops(BINARY_KINDS, 7)))
            _outcome(counts, first, "read_winriver", lambda: read_winriver(directory / "x.PD0"))
    dt = time.perf_counter() - t0
    print(f"fuzz readers: {n} damaged ENR sets and {n if wr is not None else 0} damaged WinRiver "
          f"files in {dt:.0f} s; outcomes {dict(sorted(counts.items()))}")
    for k, v in first.items():
        print(f"  first {k}: {v}")
    return sum(v for k, v in counts.items() if "UNDOCUMENTED" in k)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--fuzz", type=int, default=0)
    ap.add_argument("--readers", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.lines:
            throughput(args.lines, tmp)
        if args.fuzz:
            bad += fuzz_nmea(args.fuzz, args.seed, tmp)
        if args.readers:
            bad += fuzz_readers(args.readers, args.seed, tmp)
    if args.fuzz or args.readers:
        print(f"undocumented exceptions: {bad}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
