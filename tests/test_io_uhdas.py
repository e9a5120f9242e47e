"""adcpkit.io.uhdas: UHDAS cruise directories (binfiles, layout, rbin and text records, the clock
fit, the ping index) and adcpkit.simulate.uhdas, which writes them.

The simulated directory (module fixture ``uhdas_dir``): 12 h of the ``modern`` preset (OS75,
30 bins, POS MV attitude, a bottom-track run) logged by a PC whose realtime clock is 1 s fast,
drifts at 100 ppm, is stepped back by NTP every 6 h and set 25 s wrong at 9 h, whose monotonic
clock runs 40 ppm fast with a daily wander of ±0.02 s, and which reboots at 7.3 h for 5 min;
pings stamped 0.15 s after the ping, fixes 0.05 s plus an exponential latency (mean 0.1 s).
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from _compare import assert_variables_close

from adcpkit.exceptions import CruiseQualityWarning
from adcpkit.io.uhdas import (
    BinfileError,
    UhdasError,
    fit_monotonic_clock,
    is_uhdas_dir,
    open_uhdas,
    parse_uhdas_name,
    read_binfile,
    scan_uhdas,
    write_binfile,
)
from adcpkit.io.uhdas.binfile import read_binfile_ends
from adcpkit.io.uhdas.clock import NWINDOW, clock_segments
from adcpkit.io.uhdas.pingindex import ensemble_numbers_at, match_ensembles, read_ping_index
from adcpkit.io.uhdas.records import frac_to_dday, records_from_rbin, records_from_text
from adcpkit.simulate.uhdas import write_uhdas_cruise
from adcpkit.stages.pings import average_pings

CLOCK = dict(reboot_hours=7.3, duration_days=0.5, n_bins=30)


@pytest.fixture(scope="module")
def uhdas_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("uhdas") / "sm2024"
    files, truth = write_uhdas_cruise(root, "modern", 0, **CLOCK)
    return root, files, truth


def _quiet_average(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        return average_pings(path, progress=False, **kw)


# ------------------------------------------------------------------------------ binfiles


@pytest.mark.parametrize("dtype_line", ["little", "<f8", "big"])
def test_binfile_round_trip(tmp_path, dtype_line):
    """Header ``<n> <n+2> <name>``, one column per line, the dtype line; records back exactly."""
    data = np.arange(12.0).reshape(4, 3) + 0.125
    p = write_binfile(tmp_path / "x.bin", ["a", "b", "c"], data, name="test", dtype_line=dtype_line)
    head = p.read_bytes().split(b"\n")[:5]
    assert head == [b"3 5 test", b"a", b"b", b"c", dtype_line.encode()]
    bf = read_binfile(p)
    assert bf.name == "test" and bf.columns == ("a", "b", "c") and bf.n_partial == 0
    np.testing.assert_array_equal(bf.data, data)
    np.testing.assert_array_equal(bf.column("b"), data[:, 1])
    ends = read_binfile_ends(p, 1)
    np.testing.assert_array_equal(ends.data, data[[0, -1]])
    with pytest.raises(KeyError, match="has no column 'z'; it has a, b, c"):
        bf.column("z")


def test_binfile_partial_record_and_bad_header(tmp_path):
    """A record cut by a stopped logger is counted, not read; a text file is no binfile."""
    p = write_binfile(tmp_path / "x.rbin", ["a", "b"], np.ones((3, 2)), name="gps")
    with open(p, "ab") as fh:
        fh.write(b"\x00" * 5)
    bf = read_binfile(p)
    assert bf.data.shape == (3, 2) and bf.n_partial == 1
    q = tmp_path / "y.rbin"
    q.write_text("$GPGGA,1,2,3\n")
    with pytest.raises(BinfileError, match="not a UHDAS binfile"):
        read_binfile(q)


# ------------------------------------------------------------------------------ names, clock


def test_parse_uhdas_name():
    n = parse_uhdas_name("km2024_150_07200.raw.log.bin")
    assert (n.prefix, n.year, n.yday, n.second, n.ext) == ("km", 2024, 150, 7200, ".raw.log.bin")
    assert n.base == "km2024_150_07200"
    assert str(np.datetime64(n.time_ns, "ns").astype("datetime64[s]")) == "2024-05-30T02:00:00"
    assert parse_uhdas_name("notes.txt") is None


def _running_max_reference(dt, w):
    """Running maximum of full windows, by a plain loop (the second implementation)."""
    return np.array([max(dt[i:i + w]) for i in range(dt.size - w + 1)])


def test_fit_monotonic_clock_recovers_the_line():
    """GPS UTC against a monotonic clock 40 ppm fast with latencies of 0.05 s plus an exponential:
    the fit gives UTC of a stamp to within the minimum latency plus the noise of the running
    maximum (a few ms), and its line is the least-squares line through the loop-computed running
    maxima (a second implementation)."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 7200.0 * 3, 1.0)  # UTC seconds of the fixes
    lat = 0.05 + rng.exponential(0.1, t.size)
    m = (1000.0 + (t + lat) * (1 + 40e-6)) / 86400.0  # monotonic of the stamp, days
    gps = (150 * 86400.0 + t) / 86400.0
    fit = fit_monotonic_clock(m, gps)
    assert fit.method == "line" and fit.n_fixes == t.size
    err_s = (fit.dday(m) - gps) * 86400.0 - lat  # fitted UTC of the stamp minus its true UTC
    assert np.abs(err_s + 0.05).max() < 0.02  # biased by the minimum latency, 0.05 s, as UHDAS is
    assert fit.p1 == pytest.approx(-40e-6 / (1 + 40e-6), abs=2e-7)
    dt = gps - m
    rmax = _running_max_reference(dt, NWINDOW)
    c = m[NWINDOW // 2: NWINDOW // 2 + rmax.size]
    p1, p0 = np.polyfit(c, rmax, 1)
    assert fit.p0 == pytest.approx(p0, abs=1e-10) and fit.p1 == pytest.approx(p1, rel=1e-6)
    short = fit_monotonic_clock(m[:100], gps[:100])  # fewer than 2 x 61 fixes: the maximum
    assert short.method == "max" and short.p1 == 0.0 and short.p0 == pytest.approx(dt[:100].max())
    assert not fit_monotonic_clock(np.zeros(0), np.zeros(0)).ok


def test_clock_segments():
    """A jump of the monotonic clock of more than 10 s between files starts a segment; a segment
    of more than 6 files is cut into equal pieces; a file of unknown range joins the segment
    before it, and the next file, which cannot be shown continuous, starts a new one."""
    f = np.arange(14) * 7200.0 / 86400.0
    first, last = f.copy(), f + 7199.0 / 86400.0
    first[9:], last[9:] = first[9:] - 5.0, last[9:] - 5.0  # a reboot before file 9
    first[4], last[4] = np.nan, np.nan
    pieces, starts = clock_segments(first, last)
    assert list(np.flatnonzero(starts)) == [0, 5, 9]
    assert pieces == [(0, 5), (5, 9), (9, 14)]
    pieces, starts = clock_segments(f, f + 7199.0 / 86400.0)
    assert list(np.flatnonzero(starts)) == [0] and pieces == [(0, 5), (5, 10), (10, 14)]
    assert max(b - a for a, b in pieces) <= 6
    assert frac_to_dday(np.array([150.999]), np.array([0.001]))[0] == pytest.approx(151.001)


# ------------------------------------------------------------------------------ the directory


def test_layout_and_devices(uhdas_dir):
    """The simulated directory is recognised; devices are found from what is present; a device
    choice the directory cannot meet is refused, naming what there is."""
    root, files, truth = uhdas_dir
    assert is_uhdas_dir(root) and not is_uhdas_dir(root / "raw") and not is_uhdas_dir(root / "nowhere")
    lay = scan_uhdas(root)
    assert lay.instrument == "os75"
    assert lay.devices == {"position": ("gpsnav", "gps"), "heading": ("gyro", "hdg"), "attitude": ("posmv", "pmv")}
    assert len(lay.bases) == len(files["raw"]) >= 7  # 12 h of 2-h files, a reboot between
    assert scan_uhdas(root, devices={"attitude": "none"}).devices["attitude"] is None
    with pytest.raises(UhdasError, match=r"no device 'seapath'.*gpsnav.*gyro.*posmv"):
        scan_uhdas(root, devices={"attitude": "seapath"})
    with pytest.raises(UhdasError, match="no raw/wh300"):
        scan_uhdas(root, instrument="wh300")
    with pytest.raises(UhdasError, match="unknown role"):
        scan_uhdas(root, devices={"gyro": "gyro"})
    with pytest.raises(UhdasError, match="not a UHDAS cruise directory"):
        scan_uhdas(root / "raw")


def test_ping_times_against_truth(uhdas_dir):
    """Every ping's UTC from the clock fit agrees with the simulated truth to within 0.2 s under
    the drifting, stepping PC clock and a reboot (worst case quoted: the ping's own stamp
    latency, 0.15 s, less the fixes' minimum, 0.05 s, leaves 0.10 s; the fit adds a few ms), while
    the PC clock taken as UTC is seconds off (over 20 s after the 25-s step)."""
    root, _, truth = uhdas_dir
    cruise = open_uhdas(root)
    te = truth["ping_ensemble_number"].values
    tt = truth["ping_time"].values.astype("datetime64[ns]").astype(np.int64)
    worst, pc_worst, n = 0.0, 0.0, 0
    for b in cruise.bases:
        pt = cruise.ping_times(b)
        i = np.searchsorted(te, pt["pingnum"].astype(np.int64))
        assert np.array_equal(te[i], pt["pingnum"].astype(np.int64))
        worst = max(worst, float(np.abs(pt["utc"] - tt[i]).max()) / 1e9)
        pc_worst = max(pc_worst, float(np.abs(pt["pc"] - tt[i]).max()) / 1e9)
        n += i.size
    assert n == te.size
    assert worst < 0.2, worst
    assert pc_worst > 20.0
    segs = {c.segment for c in cruise.clocks.values()}
    assert segs == {0, 1}  # the reboot starts a new segment


def test_rbin_and_text_logs_give_the_same_numbers(uhdas_dir, tmp_path):
    """The same directory without rbin/ (its text logs read instead) averages to the same
    Dataset: every variable to 1e-9 (the rbin was written from the numbers, the text from their
    formatted strings: two implementations of what asc2bin does)."""
    root, _, _ = uhdas_dir
    text_only = tmp_path / root.name
    shutil.copytree(root, text_only, ignore=shutil.ignore_patterns("rbin"))
    a = _quiet_average(root)
    b = _quiet_average(text_only)
    assert a.attrs["uhdas_log_source"] == "rbin" and b.attrs["uhdas_log_source"] == "text"
    assert list(a.data_vars) == list(b.data_vars)
    assert_variables_close(a, b, atol=1e-9)
    # and record by record, per message
    cruise = open_uhdas(root)
    base = cruise.bases[0]
    for dev, msg, ext in (("gpsnav", "gps", "gps"), ("gyro", "hdg", "hdg"), ("posmv", "pmv", "pmv")):
        rb = records_from_rbin(root / "rbin" / dev / f"{base}.{msg}.rbin", msg)
        tx = records_from_text(root / "raw" / dev / f"{base}.{ext}", [msg], yearbase_hint=2024)[0][msg]
        assert rb.n == tx.n > 3000
        for c in rb.columns:
            np.testing.assert_allclose(rb.columns[c], tx.columns[c], rtol=0, atol=1e-9, err_msg=f"{msg} {c}")


def test_text_ping_index_gives_the_same_times(uhdas_dir):
    """The text .raw.log gives the .raw.log.bin numbers to its %.7f resolution (4.3 ms)."""
    root, _, _ = uhdas_dir
    lay = scan_uhdas(root)
    b = lay.bases[1]
    binary = read_ping_index(lay.index[b]).columns
    text = read_ping_index(lay.raw[b].with_name(f"{b}.raw.log")).columns
    for c in binary:
        tol = 0.6e-7 if c in ("unix_dday", "instrument_dday", "monotonic_dday") else 0.0
        np.testing.assert_allclose(binary[c], text[c], rtol=0, atol=tol, err_msg=c)


def test_ensemble_matching(uhdas_dir):
    """Records are matched to ensembles by the ensemble number read at their offset: damaged
    bytes give -1, repeated numbers match in order."""
    root, _, _ = uhdas_dir
    lay = scan_uhdas(root)
    b = lay.bases[0]
    raw = np.fromfile(lay.raw[b], np.uint8)
    idx = read_ping_index(lay.index[b]).columns
    en = ensemble_numbers_at(raw, idx["offset"], idx["n_bytes"])
    np.testing.assert_array_equal(en, idx["pingnum"].astype(np.int64))
    bad = raw.copy()
    bad[int(idx["offset"][5]) + 40] ^= 0xFF
    en2 = ensemble_numbers_at(bad, idx["offset"], idx["n_bytes"])
    assert en2[5] == -1 and (np.delete(en2, 5) == np.delete(en, 5)).all()
    assert list(match_ensembles(np.array([7, 3, 3, 9]), np.array([3, -1, 3, 7, 8]))) == [3, 0, 2, -1]


def _flip(path: Path, at: int) -> None:
    b = bytearray(path.read_bytes())
    b[at] ^= 0x20
    path.write_bytes(bytes(b))


def test_damaged_input_dropped_and_counted(uhdas_dir, tmp_path):
    """A damaged PD0 ensemble, a GGA line with a bad checksum, a gyro line cut off at the end of
    its log, a damaged time tag and a partial rbin record are dropped, counted and warned about;
    the input files are not changed."""
    root, _, _ = uhdas_dir
    d = tmp_path / root.name
    shutil.copytree(root, d)
    lay = scan_uhdas(d)
    b = lay.bases[2]
    idx = read_ping_index(lay.index[b]).columns
    _flip(lay.raw[b], int(idx["offset"][100]) + 60)  # one ensemble's checksum fails
    shutil.rmtree(d / "rbin" / "gpsnav")  # the positions from the text logs
    gps = d / "raw" / "gpsnav" / f"{b}.gps"
    text = gps.read_bytes()
    line = text.index(b"$GPGGA", 5000)
    gps.write_bytes(text[:line + 20] + (b"9" if text[line + 20:line + 21] != b"9" else b"8") + text[line + 21:])
    tag = text.index(b"$UNIXD", 9000)
    gps_text = gps.read_bytes()
    gps.write_bytes(gps_text[:tag + 8] + b"x" + gps_text[tag + 9:])  # an unreadable tag
    shutil.rmtree(d / "rbin" / "gyro")
    hdg = d / "raw" / "gyro" / f"{lay.bases[-1]}.hdg"
    hdg.write_bytes(hdg.read_bytes()[:-9])  # the last HDT cut off
    rb = d / "rbin" / "posmv" / f"{b}.pmv.rbin"
    rb.write_bytes(rb.read_bytes()[:-40])  # a partial last record
    before = {p: p.read_bytes() for p in d.rglob("*") if p.is_file()}
    with pytest.warns(CruiseQualityWarning) as rec:
        ds = average_pings(d, progress=False)
    msgs = " ".join(str(w.message) for w in rec)
    assert "1 damaged pings" in msgs
    assert ds.attrs["n_damaged_pings"] == 1
    # the GGA with a bad checksum, the sentence after the broken tag, the cut HDT, the rbin record
    assert ds.attrs["n_bad_log_lines"] == 4, ds.attrs["n_bad_log_lines"]
    assert "damaged NMEA log line" in msgs
    assert all(p.read_bytes() == v for p, v in before.items())


def test_year_crossing(tmp_path):
    """A cruise across New Year: the logger keeps its year base, the file names roll over, and
    the times are continuous (the year base of each file's decimal days is inferred from its
    name)."""
    root = tmp_path / "ny"
    _, truth = write_uhdas_cruise(root, "modern", 1, duration_days=0.2, n_bins=30, start_dday=365.95,
                                  pc_jumps=())
    names = [p.name for p in sorted((root / "raw" / "os75").glob("*.raw"))]
    assert names[0].startswith("sm2024_365") and names[-1].startswith("sm2025_000")
    cruise = open_uhdas(root)
    assert {c.yearbase for c in cruise.clocks.values()} == {2024}
    tt = truth["ping_time"].values.astype("datetime64[ns]").astype(np.int64)
    got = np.concatenate([cruise.ping_times(b)["utc"] for b in cruise.bases])
    assert got.size == tt.size and np.abs(got - tt).max() / 1e9 < 0.2


def test_gps_outage_segment_has_no_times(uhdas_dir, tmp_path):
    """A segment without fixes gets no times: its pings are dropped and counted, never timed
    by the PC clock."""
    root, _, _ = uhdas_dir
    d = tmp_path / root.name
    shutil.copytree(root, d)
    lay = scan_uhdas(d)
    cr = open_uhdas(d)
    last_seg = [b for b in lay.bases if cr.clocks[b].segment == 1]
    for b in last_seg:
        for p in list((d / "rbin" / "gpsnav").glob(f"{b}.*")) + list((d / "raw" / "gpsnav").glob(f"{b}.*")):
            p.unlink()
    cr2 = open_uhdas(d)
    assert all(not cr2.clocks[b].fit.ok for b in last_seg)
    assert "no GPS fixes" in " ".join(cr2.notes)
    with pytest.warns(CruiseQualityWarning, match="without a valid PC clock dropped"):
        ds = average_pings(d, progress=False)
    assert ds.attrs["n_no_clock_pings"] > 0
    assert ds["time"].values.max() < np.datetime64("2024-05-30T07:20")


def test_resolve_input_recognises_a_uhdas_directory(uhdas_dir, tmp_path):
    """A UHDAS cruise directory is one raw input, the directory itself (not its files), as given,
    in a list, or as sample:uhdas (the shipped sample); a plain folder without ENR files still
    says what it looked for."""
    from adcpkit.io.inputs import raw_files, resolve_input

    root, _, _ = uhdas_dir
    assert raw_files(root) == [root] and raw_files([str(root)]) == [root]
    got = resolve_input("sample:uhdas", kind="raw")
    assert got.sample == "uhdas" and len(got.files) == 1 and is_uhdas_dir(got.files[0])
    assert scan_uhdas(got.files[0]).instrument == "os75"
    with pytest.raises(FileNotFoundError, match="no raw ENR/N1R/N2R files"):
        raw_files(tmp_path)
