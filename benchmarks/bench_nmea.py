"""Benchmark and fuzz of the NMEA reader (and of read_vmdas / read_winriver on damaged input).

Usage::

    python benchmarks/bench_nmea.py [--lines 1000000] [--fuzz 10000] [--readers 1000] [--seed 0]

- throughput: :func:`adcpkit.io.read_nmea` on a log of `--lines` lines of four families (GGA,
  HDT, PASHR ATT, ZDA), lines per second (target: 1e7 lines in about 20 s);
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
    print(f"read_nmea: {n} sentences from {path.stat().st_size / 1e6:.1f} MB in {dt:.2f} s = "
          f"{n / dt:,.0f} lines/s (1e7 lines would take {1e7 / (n / dt):.1f} s)")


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

    from adcpkit.io.pd0 import _walk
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
        wr = data[:int(_walk(np.frombuffer(data, np.uint8)).starts[40])]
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
