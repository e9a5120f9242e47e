"""Real sentence mixes and damage operations shared by the NMEA/VmDas/WinRiver robustness tests
(hypothesis) and benchmarks/bench_nmea.py (seeded numpy). The sentences are of the kinds the
readers meet in VmDas N1R/N2R, UHDAS and plain logs, with their real checksums.

The second half is the damaged-input corpus of a raw set (ENR pings with their N1R/N2R logs:
issue 20), used by tests/test_damage.py and benchmarks/fuzz_raw.py."""

from __future__ import annotations

import gzip
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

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


# ---------------------------------------------------------------------------------------------
# The damaged-input corpus of a raw set (issue 20): ENR pings with their N1R/N2R logs (the raw
# sample, data/sample/raw/modern_pings_*), copied with the logs decompressed, then mutated.
# Each mutation declares what it must end in (:class:`Expect`): a count, a warning that names
# what was wrong, a clear error, or an output identical to the clean set's; never a silent
# change. tests/test_damage.py asserts it; benchmarks/fuzz_raw.py tabulates the outcome classes
# of hundreds of random ones.


#: The attributes of average_pings that count what was dropped or noticed in the input.
COUNTERS = ("n_damaged_pings", "n_bad_log_lines", "n_duplicate_pings", "n_no_clock_pings",
            "n_clock_outlier_pings", "n_bad_tag_pings", "n_undated_log_lines", "n_gaps",
            "n_fix_gaps", "n_hdt_gaps", "n_attitude_gaps")
#: The outcome classes of a damaged set, from best to worst.
OUTCOMES = ("identical", "counted", "warned", "refused", "silent", "crash")


def copy_raw_set(files, dest: Path) -> dict[str, list[Path]]:
    """Copy a raw set (ENR files and their logs) into `dest`, the logs decompressed (the reader
    takes plain and gzip logs alike; plain text is what the mutations edit). Returns
    ``{"enr": [...], "n1r": [...], "n2r": [...]}`` (and any other extension, lower case), each
    sorted by name."""
    dest.mkdir(parents=True, exist_ok=True)
    out: dict[str, list[Path]] = {"enr": [], "n1r": [], "n2r": []}
    for p in map(Path, files):
        name = p.name[:-3] if p.name.lower().endswith(".gz") else p.name
        q = dest / name
        if p.name.lower().endswith(".gz"):
            with gzip.open(p, "rb") as src, open(q, "wb") as dst:
                shutil.copyfileobj(src, dst)
        else:
            shutil.copyfile(p, q)
        out.setdefault(q.suffix.lower().lstrip("."), []).append(q)
    return {k: sorted(v) for k, v in out.items()}


def pd0_ensembles(data: bytes) -> list[int]:
    """Byte offsets of the checksum-valid ensembles of a PD0 file, in file order."""
    b = np.frombuffer(data, np.uint8)
    starts, i = [], 0
    while i + 4 <= b.size:
        if b[i] == 0x7F and b[i + 1] == 0x7F:
            nbytes = int(b[i + 2]) | int(b[i + 3]) << 8
            end = i + nbytes
            if nbytes >= 20 and end + 2 <= b.size and \
                    int(b[i:end].sum(dtype=np.uint64) % 65536) == (int(b[end]) | int(b[end + 1]) << 8):
                starts.append(i)
                i = end + 2
                continue
        i += 1
    return starts


def _variable_leader(b: bytearray, i: int) -> int:
    ndt = b[i + 5]
    for k in range(ndt):
        off = b[i + 6 + 2 * k] | b[i + 7 + 2 * k] << 8
        if b[i + off] == 0x80 and b[i + off + 1] == 0x00:
            return i + off
    raise ValueError("no variable leader")


def _fix_checksum(b: bytearray, i: int) -> None:
    nbytes = b[i + 2] | b[i + 3] << 8
    cs = int(np.frombuffer(bytes(b[i:i + nbytes]), np.uint8).sum(dtype=np.uint64) % 65536)
    b[i + nbytes], b[i + nbytes + 1] = cs & 0xFF, cs >> 8


def shift_ping_clock(path: Path, index: int | slice, *, seconds: float | None = None,
                     year: int | None = None) -> None:
    """Move the RTC (the PC clock VmDas writes) of ensemble `index` of a PD0 file (an index or
    a slice of them) by `seconds`, or set its year, and recompute each ensemble checksum: a
    damaged clock the checksum cannot see. The file is scanned once, whatever the count."""
    import datetime as dt

    b = bytearray(path.read_bytes())
    starts = pd0_ensembles(bytes(b))
    for i in (starts[index] if isinstance(index, slice) else [starts[index]]):
        v = _variable_leader(b, i)
        yy, mo, dd, hh, mi, ss, cc = b[v + 4:v + 11]
        t = dt.datetime(2000 + yy if yy < 80 else 1900 + yy, mo, dd, hh, mi, ss, cc * 10_000)
        if seconds is not None:
            t += dt.timedelta(seconds=seconds)
        if year is not None:
            t = t.replace(year=year)
        b[v + 4:v + 11] = bytes([t.year % 100, t.month, t.day, t.hour, t.minute, t.second,
                                 t.microsecond // 10_000])
        _fix_checksum(b, i)
    path.write_bytes(bytes(b))


def set_ensemble_number(path: Path, index: int, number: int) -> None:
    """Set the ensemble number of ensemble `index` (checksum recomputed)."""
    b = bytearray(path.read_bytes())
    i = pd0_ensembles(bytes(b))[index]
    v = _variable_leader(b, i)
    b[v + 2], b[v + 3], b[v + 11] = number & 0xFF, (number >> 8) & 0xFF, (number >> 16) & 0xFF
    _fix_checksum(b, i)
    path.write_bytes(bytes(b))


def edit_lines(path: Path, edit: Callable[[list[str]], list[str]]) -> None:
    """Rewrite a log through `edit` (its lines without their CR LF)."""
    text = path.read_bytes().decode("latin-1")
    lines = text.split("\r\n")
    tail = lines.pop() if lines and lines[-1] == "" else None
    lines = edit(lines)
    path.write_bytes(("\r\n".join(lines) + ("\r\n" if tail is not None else "")).encode("latin-1"))


def cut_lines(lines: list[str], prefix: str, n: int, rng: np.random.Generator) -> list[str]:
    """Cut `n` lines starting with `prefix` (chosen at random) somewhere inside their text, as a
    serial line that loses the rest of a sentence does; returns the lines."""
    idx = [k for k, ln in enumerate(lines) if ln.startswith(prefix)]
    for k in rng.choice(idx, size=min(n, len(idx)), replace=False):
        ln = lines[k]
        lines[k] = ln[:int(rng.integers(len(prefix) + 1, len(ln)))]
    return lines


@dataclass(frozen=True)
class Expect:
    """What a damaged set must end in.

    kind : "identical" (the clean set's numbers, no warning), "count" (each of `counts` equal
        to its value, or at least it for a value given as ``(">=", n)``, and a warning matching
        `match`), "warning" (a CruiseQualityWarning matching `match`) or "error" (`error`
        raised, one line, matching `match`).
    """

    kind: str
    counts: dict = field(default_factory=dict)
    match: str = ""
    error: type | None = None


@dataclass(frozen=True)
class Mutation:
    """A named damage of a raw set: `apply(files, rng)` edits the copied files in place (and
    updates `files` for damage that removes or adds files). A mutation with a `recording` damages
    one recording (one ENR file and its two logs: :func:`recording_files`), averaged alone and
    compared with that recording's clean average."""

    name: str
    apply: Callable
    expect: Expect
    doc: str = ""
    recording: int | None = None  # damage of one recording: only its ENR, N1R and N2R are averaged


def _every_line(prefix):
    return lambda ln: ln.startswith(prefix)


def _drop(pred):
    return lambda lines: [ln for ln in lines if not pred(ln)]


def _cut_hdt(files, rng):
    edit_lines(files["n2r"][0], lambda lines: cut_lines(lines, "$HEHDT,", 200, rng))


def _undated_n1r(files, rng):
    for p in files["n1r"]:
        edit_lines(p, _drop(lambda ln: ln.startswith(("$GPZDA", "$PADCP"))))


def _n2r_stops_early(files, rng):
    for p in files["n2r"][1:]:
        p.unlink()
    files["n2r"] = files["n2r"][:1]


def _n2r_truncated(files, rng):
    p = files["n2r"][-1]
    data = p.read_bytes()
    p.write_bytes(data[:len(data) // 2 + 17])  # mid-line


def _ping_1999(files, rng):
    shift_ping_clock(files["enr"][1], 1800, year=1999)


def _ping_hour_early(files, rng):
    shift_ping_clock(files["enr"][1], 1800, seconds=-3600.0)


def _file_1999(files, rng):
    shift_ping_clock(files["enr"][-1], slice(None), year=1999)


def _ensemble_number(files, rng):
    set_ensemble_number(files["enr"][0], 1000, 901000)


def _tag_offset(new_offset: str, *, n2r_tags: bool):
    """Change the PC-UTC offset of the 778th $PADCP tag of the first N1R (the tags carry no
    checksum) to `new_offset`; without `n2r_tags` the N2R's copies of the tags are removed."""
    def apply(files, rng):
        def edit(lines):
            k = [i for i, ln in enumerate(lines) if ln.startswith("$PADCP")][777]
            lines[k] = lines[k].rsplit(",", 1)[0] + "," + new_offset
            return lines
        edit_lines(files["n1r"][0], edit)
        if not n2r_tags:
            edit_lines(files["n2r"][0], _drop(lambda ln: ln.startswith("$PADCP")))
    return apply


def _duplicate_file(files, rng):
    p = files["enr"][1]
    q = p.with_name(p.stem + "_copy.ENR")
    shutil.copyfile(p, q)
    files["enr"].append(q)


def _swap_log_names(files, rng):
    a, b = files["n1r"][0], files["n1r"][1]
    tmp = a.with_suffix(".tmp")
    a.rename(tmp)
    b.rename(a)
    tmp.rename(b)


def _split_enr(inside: int):
    """Split the middle ENR file in two, `inside` bytes into its 1501st ensemble (0: at its start)."""
    def apply(files, rng):
        p = files["enr"][1]
        data = p.read_bytes()
        cut = pd0_ensembles(data)[1500] + inside
        q = p.with_name(p.stem + "b.ENR")
        p.write_bytes(data[:cut])
        q.write_bytes(data[cut:])
        files["enr"].append(q)
    return apply


def _missing_enr(files, rng):
    files["enr"][1].unlink()
    files["enr"].pop(1)


def _no_n1r(files, rng):
    for p in files["n1r"]:
        p.unlink()
    files["n1r"] = []


def _lf_endings(files, rng):
    for p in files["n1r"] + files["n2r"]:
        p.write_bytes(p.read_bytes().replace(b"\r\n", b"\n"))


def _repeated_block(files, rng):
    def edit(lines):
        return lines[:5000] + lines[4000:5000] + lines[5000:]
    edit_lines(files["n1r"][0], edit)


def _deleted_lines(files, rng):
    def edit(lines):
        gone = set(rng.choice(len(lines), 50, replace=False).tolist())
        return [ln for k, ln in enumerate(lines) if k not in gone]
    edit_lines(files["n1r"][1], edit)


def _truncated_enr(files, rng):
    p = files["enr"][2]
    data = p.read_bytes()
    p.write_bytes(data[:len(data) - 311])


def _empty_n2r(files, rng):
    files["n2r"][1].write_bytes(b"")


def _joined_lines(files, rng):
    # 30 line ends lost: each sentence runs into the next
    def edit(lines):
        for k in sorted(rng.choice(np.arange(100, len(lines) - 100), 30, replace=False).tolist(), reverse=True):
            lines[k:k + 2] = [lines[k] + lines[k + 1]]
        return lines
    edit_lines(files["n2r"][2], edit)


def _heading_out_of_range(files, rng):
    # a valid checksum on an impossible heading (a device fault, not a transmission error)
    def edit(lines):
        k = [i for i, ln in enumerate(lines) if ln.startswith("$HEHDT,")][500]
        lines[k] = F("HEHDT,412.50,T")
        return lines
    edit_lines(files["n2r"][0], edit)


def _commas_in_pairs(files, rng):
    # ",,,," before the last field of 25 POS MV lines: the XOR checksum holds (the commas
    # cancel), the GAMS flag would be read empty and the lines then shifted (found by fuzz_raw)
    def edit(lines):
        idx = [i for i, ln in enumerate(lines) if ln.startswith("$PASHR,")]
        for k in rng.choice(idx, size=25, replace=False):
            head, tail = lines[k].rsplit(",", 1)
            lines[k] = head + ",,,," + "," + tail
        return lines
    edit_lines(files["n2r"][0], edit)


def named_mutations() -> list[Mutation]:
    """The mutations of issue 20's six cases and the others found on the raw sample."""
    return [
        Mutation("cut_hdt_lines", _cut_hdt, Expect("count", {"n_bad_log_lines": 200}, "200 damaged NMEA log line"),
                 "case 1: 200 $HEHDT lines cut short (their checksum lost)"),
        Mutation("n1r_without_dates", _undated_n1r, Expect("identical"),
                 "case 2: N1R with GGA but no ZDA or $PADCP: dated from the N2R of the same recording"),
        Mutation("n2r_stops_early", _n2r_stops_early,
                 Expect("warning", match=r"do not cover the pings.*HDT gyro missing.*66\.\d%"),
                 "case 3: the N2R ends a third of the way in"),
        Mutation("n2r_truncated", _n2r_truncated,
                 Expect("count", {"n_bad_log_lines": 1}, r"do not cover the pings.*HDT gyro missing"),
                 "case 3: the last N2R cut in the middle of a line, half-way"),
        Mutation("ping_stamped_1999", _ping_1999,
                 Expect("count", {"n_clock_outlier_pings": 1}, "1 ping.*clock disagrees"),
                 "case 4: one ping's (checksum-valid) clock says 1999"),
        Mutation("ping_an_hour_early", _ping_hour_early,
                 Expect("count", {"n_clock_outlier_pings": 1}, "1 ping.*clock disagrees"),
                 "case 5: one ping's clock an hour early"),
        Mutation("file_stamped_1999", _file_1999,
                 Expect("error", match=r"spans .* days", error=ValueError),
                 "case 4/5: every ping of the last file stamped 1999: check_cruise refuses the span"),
        Mutation("ensemble_number_damaged", _ensemble_number,
                 Expect("count", {"n_clock_outlier_pings": 1}, "clock disagrees"),
                 "one ping's ensemble number (checksum-valid) far off its neighbours'"),
        Mutation("padcp_digit", _tag_offset("2.80", n2r_tags=True), Expect("count", {"n_bad_tag_pings": 1}, "damaged \\$PADCP tag"),
                 "one $PADCP offset digit changed in the N1R (2.50 -> 2.80; no checksum): its N2R copy disagrees"),
        Mutation("padcp_digit_one_log", _tag_offset("5.50", n2r_tags=False),
                 Expect("count", {"n_bad_tag_pings": 1}, "damaged \\$PADCP tag"),
                 "an offset 3 s off its neighbours' ($PADCP 2.50 -> 5.50) with the N2R's tags removed"),
        Mutation("duplicate_enr_file", _duplicate_file,
                 Expect("count", {"n_duplicate_pings": 3600}, "duplicated across file boundaries"),
                 "an ENR file given twice"),
        Mutation("swapped_log_names", _swap_log_names, Expect("identical"),
                 "two N1R files with each other's names"),
        Mutation("split_enr_at_ensemble", _split_enr(0), Expect("identical"),
                 "an ENR file split in two at an ensemble boundary"),
        Mutation("split_enr_mid_ensemble", _split_enr(333),
                 Expect("count", {"n_damaged_pings": 1}, "damaged pings"),
                 "an ENR file split in two inside an ensemble"),
        Mutation("missing_enr_file", _missing_enr, Expect("count", {"n_gaps": 1}, "time gap"),
                 "the middle ENR file missing"),
        Mutation("no_n1r", _no_n1r, Expect("warning", match="no navigation"),
                 "no N1R at all (no fixes)"),
        Mutation("lf_line_ends", _lf_endings, Expect("identical"), "logs with LF line ends"),
        Mutation("repeated_log_block", _repeated_block, Expect("identical"),
                 "1000 N1R lines repeated"),
        Mutation("deleted_log_lines", _deleted_lines, Expect("count", {"n_fix_gaps": (">=", 1)}, ""),
                 "50 whole N1R lines deleted (a dropout: counted as gaps)"),
        Mutation("truncated_enr", _truncated_enr, Expect("count", {"n_damaged_pings": 1}, "damaged pings"),
                 "the last ENR file cut inside its last ensemble"),
        Mutation("empty_n2r", _empty_n2r, Expect("warning", match=r"do not cover the pings.*HDT gyro missing"),
                 "the middle N2R empty"),
        Mutation("joined_log_lines", _joined_lines, Expect("count", {"n_bad_log_lines": 30}, "30 damaged NMEA"),
                 "30 N2R line ends lost"),
        Mutation("heading_out_of_range", _heading_out_of_range,
                 Expect("count", {"n_bad_log_lines": 1}, "1 damaged NMEA log line"),
                 "an HDT heading of 412.5 degrees with a valid checksum"),
        Mutation("commas_in_pairs", _commas_in_pairs,
                 Expect("count", {"n_bad_log_lines": 25}, "25 damaged NMEA log line"),
                 "',,,,' inserted in 25 POS MV lines (the checksum holds: too many fields)"),
    ]


def recording_files(files, k: int) -> list[Path]:
    """The files of recording `k` of a raw set (its k-th ENR file, by name, and the logs of the
    same stem)."""
    files = sorted(map(Path, files))
    enr = [p for p in files if p.suffix.lower() == ".enr"][k]
    stem = enr.name.rsplit(".", 1)[0]
    return [p for p in files if p.name.split(".", 1)[0] == stem]


def random_mutation(rng: np.random.Generator, n_recordings: int = 3) -> Mutation:
    """A random damage of one file of one recording: 1-4 byte-level operations on its ENR file
    (:func:`damage_binary`) or on a log (:func:`damage_text`), or 1-40 whole lines of a log
    deleted, duplicated or cut. Expected: identical, or counted/warned (never silent)."""
    kind = ("enr", "n1r", "n2r")[int(rng.integers(0, 3))]
    which = 0
    recording = int(rng.integers(0, n_recordings))
    how = ("bytes", "bytes", "lines")[int(rng.integers(0, 3))] if kind != "enr" else "bytes"
    seed = int(rng.integers(0, 2**31))
    if how == "bytes":
        kinds = BINARY_KINDS if kind == "enr" else KINDS
        ops = [(kinds[int(rng.integers(0, len(kinds)))], float(rng.uniform(0.02, 0.98)), int(rng.integers(0, 256)))
               for _ in range(int(rng.integers(1, 5)))]

        def apply(files, _rng):
            p = files[kind][which]
            data = p.read_bytes()
            p.write_bytes(damage_binary(data, ops) if kind == "enr" else damage_text(data, ops))
        name = f"{kind}{recording}-" + "+".join(o[0] for o in ops)
    else:
        op = ("delete", "duplicate", "cut")[int(rng.integers(0, 3))]
        n = int(rng.integers(1, 41))

        def apply(files, _rng):
            r = np.random.default_rng(seed)

            def edit(lines):
                pick = sorted(r.choice(len(lines), min(n, len(lines)), replace=False).tolist())
                if op == "cut":
                    for k in pick:
                        if len(lines[k]) > 2:
                            lines[k] = lines[k][:int(r.integers(1, len(lines[k])))]
                    return lines
                out = []
                chosen = set(pick)
                for k, ln in enumerate(lines):
                    if k in chosen and op == "delete":
                        continue
                    out.append(ln)
                    if k in chosen and op == "duplicate":
                        out.append(ln)
                return out
            edit_lines(files[kind][which], edit)
        name = f"{kind}{recording}-lines-{op}{n}"
    return Mutation(name, apply, Expect("any"), "random", recording)


# ---------------------------------------------------------------------------------------------
# running a set and classifying what came out


@dataclass
class Outcome:
    """What averaging a (damaged) set gave: the Dataset, the warnings (text), or the error."""

    ds: object = None
    warnings: list = field(default_factory=list)
    error: BaseException | None = None
    seconds: float = 0.0


def run_set(files: dict[str, list[Path]], **kwargs) -> Outcome:
    """average_pings on the set's files, warnings recorded (all of them: a numpy RuntimeWarning
    is as much an outcome as an adcpkit one)."""
    import time
    import warnings

    import adcpkit

    paths = [p for k in ("enr", "n1r", "n2r") for p in files[k]]
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        try:
            ds = adcpkit.average_pings(*paths, progress=False, **kwargs)
        except Exception as err:  # noqa: BLE001 - classified, not hidden
            return Outcome(None, [f"{w.category.__name__}: {w.message}" for w in rec], err,
                           time.perf_counter() - t0)
    return Outcome(ds, [f"{w.category.__name__}: {w.message}" for w in rec], None, time.perf_counter() - t0)


def changed_ensembles(ds, clean) -> np.ndarray | None:
    """Which ensembles of `ds` differ from `clean` in any number (bit for bit, NaN equal to NaN);
    None when the ensembles themselves differ (other times or count)."""
    if ds.sizes["time"] != clean.sizes["time"] or not np.array_equal(ds["time"].values, clean["time"].values):
        return None
    out = np.zeros(ds.sizes["time"], bool)
    for name, var in clean.data_vars.items():
        if "time" not in var.dims or name not in ds:
            continue
        a, b = ds[name].values, var.values
        if a.shape != b.shape:
            return None
        same = (a == b) | ((a != a) & (b != b)) if a.dtype.kind in "fc" else (a == b)
        out |= ~same.reshape(same.shape[0], -1).all(axis=1)
    return out


def _same_streams(ds, clean) -> bool:
    for dim in ("fix_time", "attitude_time"):
        if (dim in ds.dims) != (dim in clean.dims):
            return False
        if dim in ds.dims:
            if ds.sizes[dim] != clean.sizes[dim]:
                return False
            for name, var in clean.data_vars.items():
                if var.dims == (dim,) and not np.array_equal(ds[name].values, var.values, equal_nan=True):
                    return False
            if not np.array_equal(ds[dim].values, clean[dim].values):
                return False
    return True


def raised_counters(ds, clean) -> dict:
    """The counters of :data:`COUNTERS` that rose above the clean set's: name -> (clean, damaged)."""
    return {k: (int(clean.attrs.get(k, 0)), int(ds.attrs.get(k, 0))) for k in COUNTERS
            if int(ds.attrs.get(k, 0)) > int(clean.attrs.get(k, 0))}


def classify(out: Outcome, clean) -> tuple[str, str]:
    """(outcome class of :data:`OUTCOMES`, detail). "identical": the clean numbers, counters
    and no warning; "counted": a counter rose; "warned": a CruiseQualityWarning (and no counter);
    "refused": a ValueError subclass (adcpkit's domain errors) with a one-line message;
    "silent": numbers changed with neither; "crash": any other exception."""
    if out.error is not None:
        msg = str(out.error)
        if isinstance(out.error, ValueError) and "\n" not in msg.strip():
            return "refused", f"{type(out.error).__name__}: {msg}"
        return "crash", f"{type(out.error).__name__}: {msg}"
    ds = out.ds
    changed = changed_ensembles(ds, clean)
    same = changed is not None and not changed.any() and _same_streams(ds, clean)
    quality = [w for w in out.warnings if w.startswith("CruiseQualityWarning")]
    raised = raised_counters(ds, clean)
    if same and not out.warnings and not raised:
        return "identical", ""
    if raised:
        return "counted", ", ".join(f"{k} {a}->{b}" for k, (a, b) in raised.items())
    if quality:
        return "warned", quality[0][:160]
    if same:  # other warnings (numpy) but the clean numbers
        return "warned", out.warnings[0][:160]
    n = "all ensembles re-cut" if changed is None else f"{int(changed.sum())} ensemble(s) changed"
    return "silent", n


def check_expectation(mut: Mutation, out: Outcome, clean) -> None:
    """Assert that `out` is what `mut` declares (AssertionError naming the difference)."""
    e = mut.expect
    cls, detail = classify(out, clean)
    assert cls not in ("silent", "crash"), f"{mut.name}: {cls} ({detail})"
    if e.kind == "identical":
        assert cls == "identical", f"{mut.name}: expected the clean numbers, got {cls} ({detail}; {out.warnings})"
        return
    if e.kind == "error":
        assert out.error is not None and isinstance(out.error, e.error), f"{mut.name}: no {e.error}: {cls} {detail}"
        assert re.search(e.match, str(out.error)), f"{mut.name}: error {out.error!s} does not match {e.match!r}"
        assert "\n" not in str(out.error).strip(), f"{mut.name}: the error is not one line"
        return
    assert out.error is None, f"{mut.name}: raised {out.error!r}"
    text = " | ".join(out.warnings)
    if e.match:
        assert re.search(e.match, text), f"{mut.name}: no warning matching {e.match!r} in {text!r}"
    for k, want in e.counts.items():
        got = int(out.ds.attrs.get(k, 0)) - int(clean.attrs.get(k, 0))
        if isinstance(want, tuple):
            assert got >= want[1], f"{mut.name}: {k} rose by {got}, expected at least {want[1]}"
        else:
            assert got == want, f"{mut.name}: {k} rose by {got}, expected {want}"
