"""The checks behind the damaged-input corpus (issue 20), one at a time: NMEA field and checksum
checks, the dating of logs without dates, clock outliers, damaged $PADCP tags, check_cruise's
span and gap limits, atomic JSON writes. tests/test_damage.py runs them together on the raw
sample."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

import adcpkit
from adcpkit.exceptions import CruiseQualityWarning, TimeSpanError
from adcpkit.io.nmea import read_nmea
from adcpkit.io.nmea.streams import nmea_streams, open_nmea, times_from_time_of_day
from adcpkit.io.nmea_write import format_sentence as F
from adcpkit.stages.pings._helpers import NAT, NS
from adcpkit.stages.pings.clock import clock_outliers, tag_offset_outliers
from adcpkit.stages.pings.logs import merge_streams

GGA = "GPGGA,000001.00,2100.003518,N,15800.000013,W,2,10,0.9,12.0,M,-18.0,M,,"
POSMV = "PASHR,000001.000,13.410,T,0.000,0.000,0.00,0.010,0.010,0.00929,2,1"
PAT = "GPPAT,000001.00,4804.7124,N,12302.6751,W,12.3,223.4,-1.2,0.5,0.0012,0.0345,1"


def _read(tmp_path: Path, lines: list[str]) -> dict:
    p = tmp_path / "log.txt"
    p.write_bytes(("\r\n".join(lines) + "\r\n").encode("latin-1"))
    return read_nmea(p)


# (family, damaged sentence with a valid checksum (or none: $PADCP), what is wrong with it)
DAMAGED = [
    ("HDT", F("HEHDT,14"), "cut: too few fields"),
    ("HDT", F("HEHDT,414.74,T"), "heading out of range"),
    ("HDT", F("HEHDT,1a.74,T"), "text in the heading"),
    ("GGA", F(GGA[:52]), "cut: too few fields"),
    ("GGA", F(GGA.replace("2100.003518", "2160.003518")), "60 minutes of latitude"),
    ("GGA", F(GGA.replace("15800.000013", "18100.000013")), "longitude beyond 180"),
    ("GGA", F(GGA.replace(",N,", ",X,")), "no hemisphere"),
    ("GGA", F(GGA.replace("000001.00", "246001.00")), "time of day out of range"),
    ("GGA", F(GGA.replace(",2,10,", ",2.5,10,")), "fractional fix quality"),
    ("POSMV", F(POSMV.rsplit(",", 1)[0]), "cut: the GAMS flag lost"),
    ("POSMV", F(POSMV.replace("0.000,0.000", "95.000,0.000")), "roll beyond 90"),
    ("POSMV", F(POSMV.replace(",2,1", ",2,,,,,1")), "',,,,' inserted (the checksum holds): too many fields"),
    ("GGA", F(GGA.replace(",M,-18.0", ",,,M,-18.0")), "',,' inserted (the checksum holds): too many fields"),
    ("HDT", F("HEHDT,,,14.74,T"), "',,' inserted (the checksum holds): too many fields"),
    ("PAT", F(PAT.rsplit(",", 1)[0] + ","), "cut: the reacquisition flag lost"),
    ("ZDA", F("GPZDA,000001.00,32,05,2024,00,00"), "day 32"),
    ("PADCP", "$PADCP,1,20240530,000004.50", "cut: no offset"),
    ("PADCP", "$PADCP,1,20241330,000004.50,2.50", "month 13"),
    ("PADCP", "$PADCP,1.5,20240530,000004.50,2.50", "fractional ensemble number"),
]
GOOD = {"HDT": F("HEHDT,14.74,T"), "GGA": F(GGA), "POSMV": F(POSMV), "PAT": F(PAT),
        "ZDA": F("GPZDA,000001.00,30,05,2024,00,00"), "PADCP": "$PADCP,1,20240530,000004.50,2.50"}


@pytest.mark.parametrize("family, line, why", DAMAGED, ids=[f"{d[0]}: {d[2]}" for d in DAMAGED])
def test_damaged_sentence_dropped_and_counted(tmp_path, family, line, why):
    """A sentence with a valid checksum (or none, as VmDas tags) but damaged fields is dropped
    and counted as malformed with its line number; its intact neighbours are kept."""
    out = _read(tmp_path, [GOOD[family], line, GOOD[family]])[family]
    assert out.sizes["record"] == 2 and out.line.values.tolist() == [1, 3], why
    assert out.attrs["n_malformed"] == 1 and out.attrs["dropped_lines"].tolist() == [2], why


def test_empty_fields_are_not_damage(tmp_path):
    """A GGA without a fix (empty position, quality 0) and empty optional fields are legal."""
    out = _read(tmp_path, [F("GPGGA,000001.00,,,,,0,00,,,M,,M,,"), F(GGA)])["GGA"]
    assert out.sizes["record"] == 2 and out.attrs["n_malformed"] == 0
    assert np.isnan(out.lat.values[0]) and out.quality.values[0] == 0


def test_checksum_rule_is_per_family(tmp_path):
    """In one log HDT carries checksums and $PADCP none (VmDas): an HDT without one is damaged,
    the tags are not."""
    lines = [GOOD["PADCP"], F("HEHDT,14.74,T"), "$HEHDT,14.75,T", F("HEHDT,14.76,T"),
             "$PADCP,2,20240530,000006.50,2.50"]
    out = _read(tmp_path, lines)
    assert out["HDT"].heading.values.tolist() == [14.74, 14.76]
    assert out["HDT"].attrs["n_missing_checksum"] == 1 and out["HDT"].attrs["dropped_lines"].tolist() == [3]
    assert out["PADCP"].sizes["record"] == 2 and out["PADCP"].attrs["n_bad_checksum"] == 0


# ---------------------------------------------------------------------------------------------
# logs without dates


def test_times_from_time_of_day_cross_midnight():
    """The first time within 12 h of the reference, then a day added at midnight."""
    ref = int(np.datetime64("2024-05-30T22:00", "ns").astype(np.int64))
    tod = np.array([23 * 3600 + 59 * 60 + 59.0, np.nan, 1.0, 3600.0])
    t = times_from_time_of_day(tod, ref).astype("datetime64[ns]")
    assert str(t[0]) == "2024-05-30T23:59:59.000000000" and np.isnat(t[1])
    assert str(t[2]) == "2024-05-31T00:00:01.000000000" and str(t[3]) == "2024-05-31T01:00:00.000000000"
    ref_after = int(np.datetime64("2024-05-31T06:00", "ns").astype(np.int64))  # 6 h after, the day before
    assert str(times_from_time_of_day(tod[:1], ref_after).astype("datetime64[ns]")[0]).startswith("2024-05-30T23:59")


def _logs(tmp_path: Path, n1r_name: str = "rec_000_000000.N1R"):
    """An N1R with GGA only (no date) and an N2R with $PADCP and ZDA, 23:59:58 to 00:00:02."""
    n1r = tmp_path / n1r_name
    n2r = tmp_path / "rec_000_000000.N2R"
    gga = [F(f"GPGGA,{h},2100.0000,N,15800.0000,W,2,10,0.9,12.0,M,-18.0,M,,")
           for h in ("235958.00", "235959.00", "000000.00", "000001.00", "000002.00")]
    n1r.write_text("\r\n".join(gga) + "\r\n")
    n2r.write_text("\r\n".join(["$PADCP,1,20240530,235959.50,2.50", F("GPZDA,235957.00,30,05,2024,00,00"),
                                F("HEHDT,10.00,T")]) + "\r\n")
    return n1r, n2r


def test_undated_log_dated_from_its_partner(tmp_path):
    """Case 2 of issue 20: the N1R's GGA (no ZDA, no $PADCP) dated from the N2R of the same
    recording, across midnight; nothing undated."""
    n1r, n2r = _logs(tmp_path)
    assert np.isnat(read_nmea(n1r)["GGA"].time.values).all()
    st = nmea_streams(open_nmea([n1r, n2r]))
    t = st["fix"][0].astype("datetime64[ns]")
    assert str(t[0]) == "2024-05-30T23:59:58.000000000" and str(t[-1]) == "2024-05-31T00:00:02.000000000"
    assert "undated" not in st


def test_undated_log_without_partner_is_counted(tmp_path):
    """The same N1R beside an N2R of another recording and no reference: its fixes are not used
    and counted per log; a reference (the ENR clock) dates them."""
    n1r, n2r = _logs(tmp_path, "other_001_000000.N1R")
    st = nmea_streams(open_nmea([n1r, n2r]))
    assert "fix" not in st and st["undated"] == {str(n1r): {"GGA": 5}}
    ref = int(np.datetime64("2024-05-30T23:00", "ns").astype(np.int64))
    st = nmea_streams(open_nmea([n1r, n2r]), date_references=[ref, None])
    assert st["fix"][0].size == 5 and "undated" not in st


def test_read_vmdas_names_the_undated_log(tmp_path, modern_sim):
    """read_vmdas with 17 h of LTA and its N2R stripped of its dates: the LTA of the same
    recording dates it; under another name (a set longer than 12 h, nothing to date it by) the
    warning names the log and the count, the fixes are not used, and the positions come from
    the navigation block."""
    from adcpkit.io.raw_sample import write_raw_cruise

    cruise, _ = modern_sim
    part = cruise.isel(time=slice(0, 200))
    t0, t1 = part["time_start"].values[0], part["time"].values[-1]
    part = part.sel(fix_time=slice(t0, t1), attitude_time=slice(t0, t1))
    written = write_raw_cruise(part, tmp_path, stem="rec")
    lta, n2r = written["pd0"], written["nmea"]
    text = n2r.read_bytes().decode()
    n2r.write_text("\r\n".join(ln for ln in text.split("\r\n") if not ln.startswith(("$GPZDA", "$PADCP"))))
    with warnings.catch_warnings():
        warnings.simplefilter("error", CruiseQualityWarning)
        ok = adcpkit.io.vmdas.read_vmdas(lta, n2r)
    assert ok.sizes["fix_time"] == part.sizes["fix_time"]
    other = n2r.rename(tmp_path / "other.N2R")
    with pytest.warns(CruiseQualityWarning, match=r"other.N2R: \d+ GGA.* have a time of day but no date"):
        ds = adcpkit.io.vmdas.read_vmdas(lta, other)
    assert "fix_time" not in ds.dims and np.isfinite(ds["lon"].values).all()


# ---------------------------------------------------------------------------------------------
# clock outliers and damaged tags


def _pings(n=400, dt=2.0):
    return (np.int64(1_717_000_000) * NS + (np.arange(n) * dt * NS).astype(np.int64)), np.arange(1, n + 1, dtype=np.int64)


def test_clock_outliers_single_pings_only():
    """A ping stamped 1999, one an hour early and one with a far-off ensemble number are
    outliers; a clock step, an ensemble-number reset, NaT and ten bad pings in a row are not
    mistaken (the ten are outvoted by the 21-ping median)."""
    t, en = _pings()
    t[50] -= np.int64(25 * 365 * 86400) * NS
    t[120] -= 3600 * NS
    en[200] += 5000
    t[250:] += 30 * NS  # the PC clock set forward
    en[300:] = np.arange(1, 101)  # a new deployment
    t[10] = NAT
    got = np.flatnonzero(clock_outliers(t, en))
    assert got.tolist() == [50, 120, 200]
    t, en = _pings()
    t[100:110] += 600 * NS
    assert np.flatnonzero(clock_outliers(t, en)).tolist() == list(range(100, 110))
    assert not clock_outliers(t[:2], en[:2]).any()
    t, en = _pings(dt=1.0)
    t[100] += 8 * NS  # within the 10 s tolerance: kept
    assert not clock_outliers(t, en).any()


def test_damaged_tags():
    """N1R and N2R copies of a tag that disagree leave its offset unknown (and are listed); an
    offset more than 1 s off its neighbours' is an outlier."""
    a = {"padcp": (np.array([1, 2, 3]), np.array([2.5, 2.5, 2.5]))}
    b = {"padcp": (np.array([1, 2, 3]), np.array([2.5, 2.8, 2.5]))}
    st = merge_streams([a, b])
    assert st["padcp"][0].tolist() == [1, 2, 3] and np.isnan(st["padcp"][1][1])
    assert st["padcp_conflicts"].tolist() == [2]
    off = np.full(50, 2.5)
    off[20] = 5.5
    off[30:] = 3.2  # a PC clock set: a step, not an outlier
    off[5] = np.nan
    assert np.flatnonzero(tag_offset_outliers(off)).tolist() == [20]


# ---------------------------------------------------------------------------------------------
# check_cruise's limits; atomic JSON


def test_check_cruise_refuses_implausible_span_and_gap(modern_sim):
    """A span over 366 days or a gap over 31 days is refused naming where, unless told
    otherwise by keyword or by the Dataset's attribute; a 2-day gap still only warns."""
    cruise, _ = modern_sim
    t = cruise["time"].values.copy()
    for shift_days, what in ((400, "spans 40[0-9].[0-9]+ days"), (40, "has a gap of 40.00 days")):
        tt = t.copy()
        tt[-1] = tt[-1] + np.timedelta64(shift_days, "D")
        ds = cruise.assign_coords(time=tt)
        with pytest.raises(TimeSpanError, match=what):
            adcpkit.check_cruise(ds)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CruiseQualityWarning)
            adcpkit.check_cruise(ds, max_span_days=1000, max_gap_days=1000)
            adcpkit.check_cruise(ds.assign_attrs(max_span_days=1000, max_gap_days=1000))


def test_save_json_is_whole_or_nothing(tmp_path, monkeypatch):
    """summary.json through RunFolder.save_json: a write that fails (a full disk) leaves the old
    file as it was and no temporary file; the error names the file."""
    from adcpkit.chain import manifest
    from adcpkit.chain.runfolder import RunFolder

    rf = RunFolder(tmp_path / "run")
    rf.save_json("summary", {"amplitude": 1.0})
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full on this system")
    real = manifest.tempfile.mkstemp

    def full(*args, **kw):
        fd, name = real(*args, **kw)
        os.close(fd)
        return os.open("/dev/full", os.O_WRONLY), name

    monkeypatch.setattr(manifest.tempfile, "mkstemp", full)
    with pytest.raises(OSError, match=r"No space left on device: '.*summary.json'"):
        rf.save_json("summary", {"amplitude": 2.0})
    assert rf.load_json("summary") == {"amplitude": 1.0}
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["codas", "data", "figures", "summary.json",
                                                                     "tables"]


def test_save_dataset_names_the_file_on_a_netcdf_error(tmp_path, monkeypatch):
    """The netCDF library reports a full disk while writing as ``RuntimeError: NetCDF: HDF
    error``, naming no file: RunFolder.save_dataset adds the file it was writing."""
    import xarray as xr

    from adcpkit.chain import runfolder
    from adcpkit.chain.runfolder import RunFolder

    def hdf_error(ds, path, **kw):
        raise RuntimeError("NetCDF: HDF error")

    monkeypatch.setattr(runfolder, "save_cruise", hdf_error)
    rf = RunFolder(tmp_path / "run")
    with pytest.raises(RuntimeError, match=r"^NetCDF: HDF error \(writing .*data/rotated\.nc\)$"):
        rf.save_dataset("rotated", xr.Dataset())
