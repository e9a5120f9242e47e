"""Tests of adcpkit.io.nmea (reader) and adcpkit.io.nmea_write (N2R writer).

Sentences are written with their checksums from :func:`format_sentence`; values are compared to
the text they came from (exact decimal parsing, so tolerances are 1e-9 degree / 1e-6 s).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from _damage import KINDS, SENTENCES, damage_bytes
from _shared_data import shared
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adcpkit.exceptions import CruiseQualityWarning
from adcpkit.io.nmea import FAMILIES, NMEAChecksumError, read_nmea
from adcpkit.io.nmea_write import format_sentence, format_sentences, nmea_checksum, write_n2r
from adcpkit.io.pd0 import read_pd0

F = format_sentence


def write_lines(path: Path, lines: list[str], eol: str = "\r\n") -> Path:
    path.write_text(eol.join(lines) + eol, encoding="latin-1")
    return path


def test_checksum_known_value():
    # the checksum of a published example sentence
    assert F("GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,") == \
        "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47"
    assert nmea_checksum("") == 0


def test_format_sentences_equals_format_sentence():
    """The checksums computed together (format_sentences) equal format_sentence's one by one,
    empty bodies (first, last, side by side) and non-ASCII (an error) included."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        bodies = ["".join(chr(c) for c in rng.integers(32, 127, int(rng.choice([0, 1, 2, 7, 66, 90]))))
                  for _ in range(int(rng.integers(0, 30)))]
        assert format_sentences(bodies) == [F(b) for b in bodies], bodies
    assert format_sentences(["", "HEHDT,1.00,T", "", ""]) == ["$*00", F("HEHDT,1.00,T"), "$*00", "$*00"]
    assert format_sentences([]) == []
    with pytest.raises(UnicodeEncodeError):
        format_sentences(["HEHDT,1.00,T", "GPGGA,\xe9"])


def test_every_family(tmp_path):
    lines = [
        F("GPZDA,235959.50,18,08,2020,00,00"),
        F("GPGGA,235959.00,4804.712400,N,12302.675100,W,2,9,0.9,12.3,M,-18.0,M,3.0,0133"),
        F("GNRMC,000002.00,A,4804.7124,S,12302.6751,E,10.0,123.4,190820,15.8,E,A"),
        F("GPVTG,123.4,T,110.2,M,10.0,N,18.5,K,A"),
        F("HEHDT,123.45,T"),
        F("HCHDG,101.1,1.5,E,15.8,W"),
        F("PASHR,ATT,345600.5,123.4,-1.2,0.5,0.0012,0.0345,1"),
        F("PASHR,PAT,000001.00,4804.7124,N,12302.6751,W,12.3,123.4,-1.2,0.5,0.0012,0.0345,0"),
        F("GPPAT,000001.00,4804.7124,N,12302.6751,W,12.3,223.4,-1.2,0.5,0.0012,0.0345,1"),
        F("PASHR,000001.000,224.19,T,+00.83,-00.82,+00.01,0.101,0.113,0.267,1,2"),
        F("PSXN,20,0,0,1,0"),
        F("PSXN,23,0.5,-1.2,123.4,0.1"),
        "$PADCP,17,20200819,065706.01,-25200.00",
        "not nmea at all",
    ]
    out = read_nmea(write_lines(tmp_path / "all.txt", lines))
    assert set(out) == set(FAMILIES)
    gga = out["GGA"]
    np.testing.assert_allclose(gga.lat, 48 + 4.7124 / 60, atol=1e-12)
    np.testing.assert_allclose(gga.lon, -(123 + 2.6751 / 60), atol=1e-12)
    assert gga.quality.item() == 2 and gga.n_satellites.item() == 9
    assert str(gga.time.values[0]) == "2020-08-18T23:59:59.000000000"
    rmc = out["RMC"]
    assert rmc.lat.item() < 0 and rmc.lon.item() > 0
    np.testing.assert_allclose(rmc.speed_over_ground, 10.0 * 1852 / 3600)
    assert str(rmc.time.values[0]) == "2020-08-19T00:00:02.000000000"
    assert str(out["ZDA"].time.values[0]) == "2020-08-18T23:59:59.500000000"
    np.testing.assert_allclose(out["VTG"].speed_over_ground, 10.0 * 1852 / 3600)
    assert out["HDT"].heading.item() == 123.45
    assert out["HDG"]["deviation"].item() == 1.5 and out["HDG"]["variation"].item() == -15.8
    att = out["ATT"]
    assert (att.seconds_of_week.item(), att.heading.item(), att.reacquisition.item()) == (345600.5, 123.4, 1)
    pat = out["PAT"]
    assert pat.sizes["record"] == 2 and pat.heading.values.tolist() == [123.4, 223.4]
    assert pat.reacquisition.values.tolist() == [0, 1] and pat.mrms.values[0] == 0.0012
    assert str(pat.time.values[1]) == "2020-08-19T00:00:01.000000000"  # across midnight
    posmv = out["POSMV"]
    assert (posmv.pitch.item(), posmv.heading_accuracy.item(), posmv.gams_flag.item()) == (-0.82, 0.267, 2)
    assert out["PSXN20"].heading_quality.item() == 1
    assert out["PSXN23"].heading.item() == 123.4 and out["PSXN23"]["roll"].item() == 0.5
    padcp = out["PADCP"]
    assert padcp.ensemble_number.item() == 17
    assert str(padcp.time.values[0]) == "2020-08-19T13:57:06.010000000"
    assert out["GGA"].attrs["n_unrecognised"] == 1 and out["GGA"].attrs["n_lines"] == len(lines)
    for ds in out.values():
        for name, var in ds.variables.items():
            assert "units" in var.attrs and "long_name" in var.attrs, (ds.attrs["family"], name)


def test_checksum_policies(tmp_path):
    good = F("HEHDT,10.00,T")
    bad = good[:-2] + ("00" if good[-2:] != "00" else "11")
    path = write_lines(tmp_path / "cs.txt", [good, bad, F("HEHDT,11.00,T"), "$HEHDT,12.00,T"])
    drop = read_nmea(path)["HDT"]
    # the log's HDT lines carry checksums: the one without (line 4) has been damaged (issue 20)
    assert drop.heading.values.tolist() == [10.0, 11.0]
    assert drop.attrs["n_bad_checksum"] == 2 and drop.attrs["n_missing_checksum"] == 1
    assert drop.line.values.tolist() == [1, 3] and drop.attrs["dropped_lines"].tolist() == [2, 4]
    keep = read_nmea(path, checksum="keep")["HDT"]
    assert keep.sizes["record"] == 4 and keep.checksum_ok.values.tolist() == [True, False, True, False]
    with pytest.raises(NMEAChecksumError, match="line 2"):
        read_nmea(path, checksum="raise")
    with pytest.raises(NMEAChecksumError, match="line 2 has no NMEA checksum although"):
        read_nmea(write_lines(tmp_path / "cs2.txt", [good, "$HEHDT,12.00,T"]), checksum="raise")
    # a log whose lines of a family carry no checksum (VmDas $PADCP; NMEA makes it optional)
    plain = read_nmea(write_lines(tmp_path / "plain.txt", ["$HEHDT,12.00,T", "$HEHDT,13.00,T", good]))["HDT"]
    assert plain.heading.values.tolist() == [12.0, 13.0, 10.0] and plain.attrs["n_bad_checksum"] == 0


def test_malformed_lines_are_dropped_and_counted(tmp_path):
    lines = [F("HEHDT,10.00,T"), "$HEHDT,\x01\x02garbage", F("GPGGA,1200"), "$GPGGA", "",
             F("HEHDT,abc,T")]
    out = read_nmea(write_lines(tmp_path / "bad.txt", lines))
    assert out["HDT"].heading.values.tolist() == [10.0]
    assert out["HDT"].attrs["n_malformed"] == 2  # the control bytes; text in the heading field
    assert "GGA" not in out  # too few fields / no field separator: nothing to return
    assert out["HDT"].attrs["n_unrecognised"] == 1  # "$GPGGA" without a comma


def test_date_from_rmc_and_fallback(tmp_path):
    lines = [F("GPGGA,235958.00,4804.7124,N,12302.6751,W,1,9,0.9,1,M,0,M,,"),
             F("GPRMC,235959.00,A,4804.7124,N,12302.6751,W,0.0,0.0,311220,,"),
             F("GPGGA,000000.50,4804.7124,N,12302.6751,W,1,9,0.9,1,M,0,M,,")]
    gga = read_nmea(write_lines(tmp_path / "rmc.txt", lines))["GGA"]
    # the first GGA precedes the RMC: dated from the following one; the second crosses New Year
    assert [str(t)[:22] for t in gga.time.values] == ["2020-12-31T23:59:58.00", "2021-01-01T00:00:00.50"]
    only = read_nmea(write_lines(tmp_path / "gga.txt", [lines[0]]), date="2019-05-01")["GGA"]
    assert str(only.time.values[0])[:19] == "2019-05-01T23:59:58"
    none = read_nmea(write_lines(tmp_path / "gga2.txt", [lines[0]]))["GGA"]
    assert np.isnat(none.time.values[0]) and none.time_of_day.values[0] == 86398.0


def test_uhdas_time_tags(tmp_path):
    lines = ["$UNIXD,1597881599.5,1597881599.5", F("HEHDT,1.00,T"),
             "$UNIXD,1597881600.5,1597881600.5", F("HEHDT,2.00,T"),
             "1597881601.25 " + F("GPGGA,000001.00,4804.7124,N,12302.6751,W,1,9,0.9,1,M,0,M,,")]
    out = read_nmea(write_lines(tmp_path / "uhdas.txt", lines, eol="\n"))
    hdt = out["HDT"]
    assert [str(t)[:22] for t in hdt.tag_time.values] == ["2020-08-19T23:59:59.50", "2020-08-20T00:00:00.50"]
    gga = out["GGA"]
    assert str(gga.tag_time.values[0])[:22] == "2020-08-20T00:00:01.25"
    assert str(gga.time.values[0])[:19] == "2020-08-20T00:00:01"  # dated from the unix tags
    # decimal-day tags need a yearbase
    dd = ["231.5 " + F("HEHDT,3.00,T")]
    raw = read_nmea(write_lines(tmp_path / "dd.txt", dd))["HDT"]
    assert raw.tag_dday.values[0] == 231.5
    based = read_nmea(tmp_path / "dd.txt", yearbase=2020)["HDT"]
    assert str(based.tag_time.values[0])[:19] == "2020-08-19T12:00:00"


def test_n2r_round_trip_from_vmdas_nav(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        ds = read_pd0(shared("vmdas01_wh.ENX"))
    path = write_n2r(tmp_path / "x.N2R", ds.ensemble_number.values, ds.rtc_time.values,
                     ds.nav_pc_clock_offset.values, ds.nav_time_last.values,
                     ds.nav_lon_last.values, ds.nav_lat_last.values, heading=ds.heading.values)
    out = read_nmea(path)
    gga = out["GGA"]
    assert gga.sizes["record"] == ds.sizes["time"] == 3713
    np.testing.assert_allclose(gga.lat, ds.nav_lat_last, atol=1e-7)
    np.testing.assert_allclose(gga.lon, ds.nav_lon_last, atol=1e-7)
    np.testing.assert_array_equal(gga.time.values, ds.nav_time_last.values)
    np.testing.assert_array_equal(gga.adcp_ensemble.values, ds.ensemble_number.values)
    np.testing.assert_array_equal(out["PADCP"].time.values, ds.time_utc.values)
    np.testing.assert_allclose(out["HDT"].heading, ds.heading, atol=0.005)
    assert gga.attrs["n_bad_checksum_total"] == 0


def test_synthetic_n2r_round_trip(tmp_path):
    n = 50
    t = np.datetime64("2021-03-01T23:59:30", "ns") + (np.arange(n) * 1_500_000_000).astype("timedelta64[ns]")
    lon = np.linspace(179.99, 180.01, n)  # crosses the dateline: written as -180..180
    lat = np.linspace(-10, -9.9, n)
    path = write_n2r(tmp_path / "s.N2R", np.arange(1, n + 1), t + np.timedelta64(3, "h"), 10800.0,
                     t, lon, lat)
    out = read_nmea(path)
    np.testing.assert_array_equal(out["GGA"].time.values, t)
    np.testing.assert_allclose(out["GGA"].lat, lat, atol=1e-7)
    np.testing.assert_allclose(np.mod(out["GGA"].lon, 360), np.mod(lon, 360), atol=1e-7)
    np.testing.assert_array_equal(out["PADCP"].time.values, t)
    assert "HDT" not in out


def test_bulk_read(tmp_path):
    """A large log of four families reads completely (its speed is benchmarks/bench_nmea.py's)."""
    block = [F("GPGGA,120000.00,4804.7124,N,12302.6751,W,2,9,0.9,12.3,M,-18.0,M,3.0,0133"),
             F("HEHDT,123.45,T"), F("PASHR,ATT,345600.5,123.4,-1.2,0.5,0.0012,0.0345,0"),
             F("GPZDA,120000.00,18,08,2020,00,00")]
    path = write_lines(tmp_path / "big.txt", block * 20_000)
    out = read_nmea(path)
    assert out["GGA"].sizes["record"] == 20_000 and out["ATT"].sizes["record"] == 20_000
    assert out["GGA"].attrs["n_lines"] == 80_000 and out["GGA"].attrs["n_malformed"] == 0


def test_bad_arguments(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_nmea(tmp_path / "absent.txt")
    path = write_lines(tmp_path / "x.txt", [F("HEHDT,1,T")])
    with pytest.raises(ValueError, match="checksum"):
        read_nmea(path, checksum="ignore")  # type: ignore[arg-type]
    empty = tmp_path / "empty.txt"
    empty.write_bytes(b"")
    assert read_nmea(empty) == {}


# ---------------------------------------------------------------------------------------------
# robustness: no content makes read_nmea raise


def test_seven_byte_hdt_and_cut_lines(tmp_path):
    """The crash of issue 8 ("$HEHDT," alone) and lines cut right after the talker/sentence ID
    or the first comma: dropped, counted, listed by line number."""
    p = tmp_path / "seven.txt"
    p.write_bytes(b"$HEHDT,")
    assert read_nmea(p) == {}
    lower = f"$HEHDT,17.25,T*{nmea_checksum('HEHDT,17.25,T'):02x}"
    assert any(c in "abcdef" for c in lower[-2:])
    lines = ["$HEHDT,", F("HEHDT,12.50,T"), "$HEHDT", "$HE", "$", F("HEHDT,13.50,T")[:-1],
             lower, "$HEHDT,,", "$HEHDT,1\x005.5,T", F("HEHDT,16.50,T") + "7",
             "$HEHDT,18.5\xe9,T", "junk\x00 " + F("HEHDT,19.50,T")]
    out = read_nmea(write_lines(tmp_path / "cut.txt", lines))["HDT"]
    assert out.heading.values.tolist() == [12.5, 17.25, 19.5]  # junk before a '$' is not the sentence
    assert out.line.values.tolist() == [2, 7, 12]
    assert out.attrs["dropped_lines"].tolist() == [1, 6, 8, 9, 10, 11]
    assert out.attrs["unrecognised_lines"].tolist() == [3, 4, 5]
    assert out.attrs["n_bad_checksum"] == 2 and out.attrs["n_malformed"] == 4


def test_cr_only_and_mixed_line_endings(tmp_path):
    """CR LF, LF and a lone CR all end a line; the lines are numbered the same way."""
    body = [F("HEHDT,1.00,T"), F("HEHDT,2.00,T"), F("HEHDT,3.00,T"), F("HEHDT,4.00,T")]
    for eols in (["\r"] * 4, ["\r\n", "\n", "\r", "\r\n"], ["\n", "\r", "\r", ""]):
        p = tmp_path / "eol.txt"
        p.write_bytes("".join(b + e for b, e in zip(body, eols)).encode())
        out = read_nmea(p)["HDT"]
        assert out.heading.values.tolist() == [1.0, 2.0, 3.0, 4.0], eols
        assert out.line.values.tolist() == [1, 2, 3, 4] and out.attrs["n_lines"] == 4


@st.composite
def damaged_logs(draw):
    """Up to 25 real sentences (one byte each picks the sentence and its line ending: mostly
    CR LF, some LF or CR alone), then up to 6 damage operations at arbitrary positions."""
    idx = draw(st.binary(max_size=25))
    eols = draw(st.binary(min_size=len(idx), max_size=len(idx)))
    ops = draw(st.lists(st.tuples(st.sampled_from(KINDS), st.integers(0, 1000), st.integers(0, 255)),
                        max_size=6))
    return damage_bytes([i % len(SENTENCES) for i in idx], [0 if e < 200 else e % 3 for e in eols],
                        [(k, f / 1000, a) for k, f, a in ops])


@settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(data=damaged_logs())
def test_fuzz_damaged_logs_never_raise(tmp_path, data):
    """Mixed real sentences with random truncation, insertion and byte flips: read_nmea never
    raises or warns (none of its documented errors apply to content with checksum="drop"), and
    the records, dropped and unrecognised lines add up."""
    p = tmp_path / "fuzz.nmea"
    p.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not even a numpy RuntimeWarning from damaged text
        out = read_nmea(p)
    for name, ds in out.items():
        a = ds.attrs
        assert name in FAMILIES and ds.sizes["record"] >= 1
        assert ds.sizes["record"] + a["n_bad_checksum"] + a["n_malformed"] <= a["n_lines"]
        assert np.all(np.diff(ds.line.values) > 0) and ds.line.values[-1] <= a["n_lines"]
        assert a["dropped_lines"].size == min(1000, a["n_bad_checksum"] + a["n_malformed"])


def test_small_and_large_logs_parse_the_same(tmp_path):
    """A family with few lines is split in Python, with many by pandas' C parser: the same
    sentences give the same values either way (exactly, NaN where empty)."""
    from adcpkit.io.nmea import fields
    small = write_lines(tmp_path / "small.txt", SENTENCES)
    big = write_lines(tmp_path / "big.txt", SENTENCES * (fields._SMALL + 1))
    a, b = read_nmea(small), read_nmea(big)
    assert sorted(a) == sorted(b)
    for name, ds in a.items():
        part = b[name].isel(record=slice(0, ds.sizes["record"]))
        assert b[name].sizes["record"] > fields._SMALL  # the pandas path
        for v in ds.data_vars:
            x, y = ds[v].values, part[v].values
            if x.dtype.kind == "M":
                np.testing.assert_array_equal(x, y, err_msg=f"{name}.{v}")
            else:
                np.testing.assert_array_equal(np.asarray(x, float), np.asarray(y, float), err_msg=f"{name}.{v}")


# --- the fast path of the reader against its reference path ------------------------------------

def _read_path(path: Path, monkeypatch, fast: bool, **kw):
    """read_nmea(path) through the fast path, or the reference path (adcpkit.io.nmea.read._FAST
    False): the result, or the exception type and message (compared: both paths must fail alike)."""
    from adcpkit.io.nmea import read as nmea_read
    monkeypatch.setattr(nmea_read, "_FAST", fast)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return read_nmea(path, **kw)
    except Exception as exc:
        return type(exc), str(exc)
    finally:
        monkeypatch.setattr(nmea_read, "_FAST", True)


def _both_paths(path: Path, monkeypatch, **kw) -> tuple:
    """read_nmea(path) through the fast path and the reference path (:func:`_read_path`)."""
    return _read_path(path, monkeypatch, True, **kw), _read_path(path, monkeypatch, False, **kw)


def _assert_same(fast, ref, label: str) -> None:
    """Exactly equal: the same families, variables, dtypes, values (NaN, NaT and the sign of
    zero included), coordinates and attributes (counts, dropped and unrecognised line numbers)."""
    if isinstance(ref, tuple) or isinstance(fast, tuple):
        assert fast == ref, label
        return
    assert sorted(fast) == sorted(ref), label
    for name in ref:
        a, b = fast[name], ref[name]
        assert sorted(a.variables) == sorted(b.variables), f"{label} {name}"
        for v in b.variables:
            x, y = a[v].values, b[v].values
            assert x.dtype == y.dtype and x.shape == y.shape, f"{label} {name}.{v}"
            if x.dtype.kind == "f":
                assert np.array_equal(x, y, equal_nan=True), f"{label} {name}.{v}"
                assert np.array_equal(np.signbit(x), np.signbit(y)), f"{label} {name}.{v} sign"
            elif x.dtype.kind in "mM":  # NaT included
                assert np.array_equal(x.view(np.int64), y.view(np.int64)), f"{label} {name}.{v}"
            else:
                assert np.array_equal(x, y), f"{label} {name}.{v}"
            assert a[v].attrs == b[v].attrs, f"{label} {name}.{v} attrs"
        assert sorted(a.attrs) == sorted(b.attrs), f"{label} {name}"
        for k, val in b.attrs.items():
            assert np.array_equal(a.attrs[k], val), f"{label} {name} attr {k}"


def _real_sentences() -> list[str]:
    """The NMEA sentences of real instruments: WinRiver II raw NMEA text blocks scraped from
    winriver01.PD0 (its 34 GGA fixes, as received, without checksums)."""
    import re
    blob = shared("winriver01.PD0").read_bytes()
    found = [m.decode("ascii") for m in re.findall(rb"\$[A-Z]{5},[ -~]*", blob)]
    assert len(found) >= 30
    return found


def test_fast_path_equals_reference_on_real_logs(tmp_path, monkeypatch):
    """Real sentences (winriver01.PD0's raw NMEA, an N2R of vmdas01_wh.ENX's navigation), as
    they are and repeated past the pandas threshold: the fast and reference paths agree
    exactly, under every checksum policy."""
    from adcpkit.io.nmea import fields
    real = _real_sentences()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        ds = read_pd0(shared("vmdas01_wh.ENX"))
    n2r = write_n2r(tmp_path / "x.N2R", ds.ensemble_number.values, ds.rtc_time.values,
                    ds.nav_pc_clock_offset.values, ds.nav_time_last.values,
                    ds.nav_lon_last.values, ds.nav_lat_last.values, heading=ds.heading.values)
    logs = [write_lines(tmp_path / "wr.nmea", real),
            write_lines(tmp_path / "wr_many.nmea", real * (fields._SMALL // 10 + 1), eol="\n"), n2r]
    for path in logs:
        for policy in ("drop", "keep", "raise"):
            fast, ref = _both_paths(path, monkeypatch, checksum=policy)
            _assert_same(fast, ref, f"{path.name} {policy}")
    assert "GGA" in fast and fast["GGA"].sizes["record"] > fields._SMALL


def test_fast_path_equals_reference_on_damaged_logs(tmp_path, monkeypatch):
    """Damaged synthetic logs, large enough that every family takes the pandas path (seeded
    random mixes of the real sentence kinds of tests/_damage.py, random line endings, then 40
    damage operations: byte flips, cuts, inserted tokens and junk, deletions, duplications),
    plus small damaged logs (the Python split): both paths agree exactly, counts and line
    numbers of dropped and unrecognised lines included."""
    rng = np.random.default_rng(9)
    path = tmp_path / "damaged.nmea"
    for case in range(60):
        big = case % 3 != 2
        n = int(rng.integers(2500, 4000)) if big else int(rng.integers(1, 30))
        idx = rng.integers(0, len(SENTENCES), n)
        p_crlf = (0.9, 0.999, 1.0)[case // 3 % 3]  # CR LF only: the fast path keeps the CRs
        eols = np.where(rng.random(n) < p_crlf, 0, rng.integers(1, 3, n))
        ops = [(KINDS[int(rng.integers(len(KINDS)))], float(rng.random()), int(rng.integers(256)))
               for _ in range(int(rng.integers(0, 40)))]
        ops = [op for op in ops if op[0] != "cut"] + [op for op in ops if op[0] == "cut"][:1]
        path.write_bytes(damage_bytes(idx.tolist(), eols.tolist(), ops))
        for policy in ("drop", "keep"):
            fast, ref = _both_paths(path, monkeypatch, checksum=policy)
            assert not isinstance(fast, tuple), f"case {case} {policy}: {fast}"  # never raises
            _assert_same(fast, ref, f"case {case} {policy}")


def _assert_same_streams(a, b, where: str) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _assert_same_streams(a[k], b[k], f"{where}/{k}")
    elif isinstance(a, tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same_streams(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), where
    else:
        assert a == b, where


def test_streams_from_columns_equal_streams_from_datasets(tmp_path):
    """nmea_streams gives exactly the same streams from the families as plain arrays
    (open_nmea(columns=True), the ping path) as from the Datasets of read_nmea, on damaged
    synthetic logs of every sentence kind, one and two files at a time; and read_nmea's Datasets
    are read_nmea_columns' families as Datasets."""
    import xarray as xr

    from adcpkit.io.nmea.read import read_nmea_columns
    from adcpkit.io.nmea.streams import nmea_streams, open_nmea
    rng = np.random.default_rng(19)
    paths = []
    for case in range(8):
        n = int(rng.integers(300, 3000))
        idx = rng.integers(0, len(SENTENCES), n)
        eols = np.where(rng.random(n) < 0.95, 0, rng.integers(1, 3, n))
        ops = [(KINDS[int(rng.integers(len(KINDS)))], float(rng.random()), int(rng.integers(256)))
               for _ in range(int(rng.integers(0, 20)))]
        ops = [op for op in ops if op[0] != "cut"]
        p = tmp_path / f"log{case}.nmea"
        p.write_bytes(damage_bytes(idx.tolist(), eols.tolist(), ops))
        paths.append(p)
        cols = read_nmea_columns(p)
        for k, ds in read_nmea(p).items():
            xr.testing.assert_identical(ds, cols[k].to_dataset())
    for group in [paths[:1], paths[1:3], paths[3:5], paths[5:]]:
        _assert_same_streams(nmea_streams(open_nmea(group)), nmea_streams(open_nmea(group, columns=True)),
                             ",".join(p.name for p in group))


def test_field_texts_carry_and_read_back(tmp_path):
    """The writers' time and position fields round first and then carry: 23:59:59.996 is
    00:00:00.00 of the next day (not 235960.00), 59.9999996 minutes are the next degree (not
    60.000000); and read_nmea reads every written value back to the field's resolution, over
    random times and positions (two implementations: the writer and the reader)."""
    from adcpkit.io.nmea_write import ddmm_text, format_sentence, time_text

    days, tods, sod = time_text(np.array(["2020-01-01T23:59:59.996", "2020-01-01T00:00:00.004"],
                                         dtype="datetime64[ns]"))
    assert days == ["2020-01-02", "2020-01-01"] and tods == ["000000.00", "000000.00"]
    assert list(sod) == [0.0, 0.0]
    assert time_text(np.array(["2020-01-01T10:20:30.1234"], dtype="datetime64[ns]"), 3)[1] == ["102030.123"]
    assert ddmm_text([12.9999999999], 2)[0] == ["1300.000000"] and ddmm_text([-0.5], 3)[0] == ["00030.000000"]
    rng = np.random.default_rng(7)
    t = np.datetime64("2020-03-01", "ns") + rng.integers(0, 86400 * 10**9, 500).astype("timedelta64[ns]")
    lat, lon = rng.uniform(-89.9, 89.9, 500), rng.uniform(-179.9, 179.9, 500)
    _, tt, said = time_text(t)
    la, lat_said = ddmm_text(lat, 2)
    lo, lon_said = ddmm_text(lon, 3)
    assert all(len(x) == 9 and x[6] == "." and int(x[2:4]) < 60 and float(x[4:]) < 60 for x in tt)
    assert all(float(x[2:]) < 60 for x in la) and all(float(x[3:]) < 60 for x in lo)
    lines = [format_sentence(f"GPGGA,{a},{b},{'N' if y >= 0 else 'S'},{c},{'E' if x >= 0 else 'W'},2,9,0.9,10.0,M,-18.0,M,,")
             for a, b, c, y, x in zip(tt, la, lo, lat, lon)]
    path = tmp_path / "gga.txt"
    path.write_text("\r\n".join(lines) + "\r\n")
    gga = read_nmea(path)["GGA"]
    np.testing.assert_allclose(gga["lat"].values, np.sign(lat) * lat_said, atol=1e-9)
    np.testing.assert_allclose(gga["lon"].values, np.sign(lon) * lon_said, atol=1e-9)
    np.testing.assert_allclose(np.abs(lat - np.sign(lat) * lat_said), 0, atol=1e-6 / 60 * 0.5 + 1e-12)
    exact = (t - t.astype("datetime64[D]")).astype(np.int64) / 1e9
    assert np.all(np.abs(((exact - said + 43200) % 86400) - 43200) <= 0.005 + 1e-9)


_ODD_FIELDS = ["-0", "-0.00", "+1.5", "1e5", "1E5", "inf", "Inf", "nan", "NaN", "infinity", ".50", "5.", "-.5",
               "1.5.2", "12a", " 12", "12 ", "--1", "1-2", "1234567890123456", "12345678901234567890",
               "0.1234567890123456", "-123456789012345", "123456789012345", "T", "TRUE", "True", "False", "ab",
               "N", "S", "E", "W", "", "-", ".", "0x1A", "1_0", "0000000000000001.5"]


def _layout_log(rng, family: str, n: int, n_layouts: int, p_odd: float) -> list[str]:
    """`n` sentences of `family` in `n_layouts` layouts (fixed field widths, signs and decimals
    per layout; the kind of each field mostly the same in all), some fields replaced by odd text (signs, exponents, words, long numbers)."""
    heads = {"GGA": ("GPGGA", 14), "HDT": ("HEHDT", 2), "PADCP": ("PADCP", 4), "POSMV": ("PASHR", 11),
             "PSXN23": ("PSXN,23", 4), "RMC": ("GPRMC", 11), "ZDA": ("GPZDA", 6), "ATT": ("PASHR,ATT", 7)}
    head, nfields = heads[family]
    kinds = rng.choice(["num", "num", "num", "int", "letter", "empty"], nfields)
    layouts = []
    for _ in range(n_layouts):  # the same kind of field, of other widths (and now and then another kind)
        spec = []
        for kind in kinds:
            kind = rng.choice(["num", "int", "letter", "empty"]) if rng.random() < 0.05 else kind
            spec.append((kind, int(rng.integers(1, 8)), int(rng.integers(0, 7)), bool(rng.random() < 0.3)))
        layouts.append(spec)
    out = []
    for _ in range(n):
        spec = layouts[int(rng.integers(n_layouts))]
        fields = []
        for kind, a, d, neg in spec:
            if rng.random() < p_odd:
                fields.append(_ODD_FIELDS[int(rng.integers(len(_ODD_FIELDS)))])
            elif kind == "empty":
                fields.append("")
            elif kind == "letter":
                fields.append("NSEWTAVM"[int(rng.integers(8))])
            else:
                digits = "".join(str(x) for x in rng.integers(0, 10, a))
                dec = "" if kind == "int" or d == 0 else "." + "".join(str(x) for x in rng.integers(0, 10, d))
                fields.append(("-" if neg else "") + digits + dec)
        text = head + "," + ",".join(fields)
        out.append(F(text) if rng.random() < 0.95 else "$" + text)
    return out


def test_layouts_equal_tokenizer_and_reference(tmp_path, monkeypatch):
    """Lines of a few fixed layouts, with odd field text here and there (signs, exponents, words,
    -0, numbers of more than 15 digits, a field that is text on some lines): the fast path read
    at fixed positions (adcpkit.io.nmea.layouts), the fast path through pandas' tokenizer
    (fields._LAYOUTS False) and the reference path give exactly the same families."""
    from adcpkit.io.nmea import fields, layouts
    rng = np.random.default_rng(20)
    path = tmp_path / "layouts.nmea"
    taken = 0
    calls = []
    original = layouts.columns_from_layouts

    def counted(*args):
        got = original(*args)
        calls.append(got is not None)
        return got

    monkeypatch.setattr(fields, "columns_from_layouts", counted)
    for case in range(48):
        family = ["GGA", "HDT", "PADCP", "POSMV", "PSXN23", "RMC", "ZDA", "ATT"][case % 8]
        p_odd = (0.0, 0.0005, 0.01)[case // 8 % 3]
        lines = _layout_log(rng, family, int(rng.integers(250, 1500)), int(rng.integers(1, 5)), p_odd)
        if case % 2:  # with real sentences of other families between them
            lines = [x for pair in zip(lines, [SENTENCES[int(i)] for i in rng.integers(0, len(SENTENCES), len(lines))])
                     for x in pair]
        write_lines(path, lines)
        for policy in ("drop", "keep"):
            calls.clear()
            fast, ref = _both_paths(path, monkeypatch, checksum=policy)
            taken += sum(calls)
            monkeypatch.setattr(fields, "_LAYOUTS", False)
            tokenized = _read_path(path, monkeypatch, True, checksum=policy)  # the reference read once, above
            monkeypatch.setattr(fields, "_LAYOUTS", True)
            _assert_same(fast, ref, f"case {case} {policy}")
            _assert_same(fast, tokenized, f"case {case} {policy} tokenizer")
    assert taken >= 24  # the layouts were read at fixed positions, not all left to the tokenizer
