"""Tests of adcpkit.io.vmdas (read_vmdas) and adcpkit.io.raw_sample (write_raw_cruise).

Round trip: a simulated cruise -> VmDas-style LTA + N2R files -> read_vmdas gives back the cruise
to the PD0/NMEA resolution (1 mm/s, 0.01 degree heading, 1 cm range, 180/2**31 degree positions,
1e-4 s nav times, 0.001 degree attitude headings) and the same reference layer, bottom-track fit
and calibration. The real file vmdas01_wh.ENX (../shared/data, see its SOURCES.md) checks the
clock, positions and configuration; tests needing it skip with a reason when it is absent.
"""

from __future__ import annotations

import gzip
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from _damage import BINARY_KINDS, KINDS, damage_binary, damage_text
from _shared_data import shared
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import adcpkit
from adcpkit.core.navigation import ship_velocity_from_fixes
from adcpkit.exceptions import AdcpkitError, CruiseQualityWarning
from adcpkit.io.nmea_write import format_sentence
from adcpkit.io.raw_sample import RawSampleError, write_raw_cruise
from adcpkit.io.vmdas import VmDasError, instrument_name, read_vmdas

SAMPLE_RAW = Path(__file__).resolve().parents[1] / "data" / "sample" / "raw"


def circ(a, b):
    return (np.asarray(a, float) - np.asarray(b, float) + 180.0) % 360.0 - 180.0


@pytest.fixture(scope="module")
def sim12():
    """The first 12 hours of the modern preset (the cruise of the shipped raw sample)."""
    return adcpkit.simulate.cruise("modern", seed=0, duration_days=0.5)


@pytest.fixture(scope="module")
def raw12(sim12, tmp_path_factory):
    cruise, _ = sim12
    d = tmp_path_factory.mktemp("raw12")
    files = write_raw_cruise(cruise, d, stem="modern_raw", compress=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CruiseQualityWarning)
        back = read_vmdas(files["pd0"], files["nmea"])
    return files, back


def test_round_trip_ensembles(sim12, raw12):
    cruise, _ = sim12
    _, back = raw12
    assert back.sizes["time"] == cruise.sizes["time"]
    np.testing.assert_array_equal(back["time"].values, cruise["time"].values)
    np.testing.assert_array_equal(back["time_start"].values, cruise["time_start"].values)
    for name in ("u", "v", "bt_u", "bt_v"):
        a, b = cruise[name].values.astype(float), back[name].values
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        assert np.nanmax(np.abs(a - b)) <= 0.0005 + 1e-6, name
    assert np.nanmax(np.abs(circ(cruise["heading"], back["heading"]))) <= 0.005 + 1e-6
    assert np.nanmax(np.abs(cruise["bt_depth"].values - back["bt_depth"].values)) <= 0.005 + 1e-6
    for name in ("lon", "lat", "lon_start", "lat_start"):
        assert np.nanmax(np.abs(cruise[name].values - back[name].values)) < 1e-7, name
    np.testing.assert_array_equal(back["pg"].values, cruise["pg"].values)
    np.testing.assert_allclose(back["depth"].values, cruise["depth"].values, atol=0.006)
    assert back.attrs["instrument"] == "os75nb"
    assert back.attrs["yearbase"] == 2024
    assert back.attrs["ensemble_seconds"] == pytest.approx(300.0)
    assert "end" in back.attrs["time_stamp_rule"]
    assert back.attrs["pc_clock_offset_s"] == pytest.approx(2.5)
    # BT sign: read back as ship over ground, in the direction of the GPS track
    ok = np.isfinite(back["bt_u"].values)
    assert ok.sum() > 10
    gps = ship_velocity_from_fixes(back)
    ratio = ((back["bt_u"].values + 1j * back["bt_v"].values)
             / (gps["u_ship"].values + 1j * gps["v_ship"].values))[ok]
    assert abs(np.nanmedian(np.abs(ratio)) - 1) < 0.05
    assert abs(np.rad2deg(np.nanmedian(np.angle(ratio)))) < 5.0


def test_round_trip_streams(sim12, raw12):
    cruise, _ = sim12
    _, back = raw12
    np.testing.assert_array_equal(back["fix_time"].values, cruise["fix_time"].values)
    assert np.max(np.abs(back["fix_lon"].values - cruise["fix_lon"].values)) < 1e-7
    assert np.max(np.abs(back["fix_lat"].values - cruise["fix_lat"].values)) < 1e-7
    np.testing.assert_array_equal(back["attitude_time"].values, cruise["attitude_time"].values)
    assert np.max(np.abs(circ(back["attitude_heading"], cruise["attitude_heading"]))) <= 0.0005 + 1e-5
    assert np.max(np.abs(circ(back["attitude_gyro_heading"], cruise["attitude_gyro_heading"]))) <= 0.005 + 1e-5
    assert np.max(np.abs(back["attitude_acc_heading"].values - cruise["attitude_acc_heading"].values)) < 1e-5
    np.testing.assert_array_equal(back["attitude_gams"].values, cruise["attitude_gams"].values)
    a, b = cruise["heading_attitude"].values, back["heading_attitude"].values
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    assert np.nanmax(np.abs(circ(a, b))) < 1e-3


def test_reference_layer_and_bt_fit_agree(sim12, raw12):
    from adcpkit.core.reflayer import reference_layer
    from adcpkit.stages.bottomtrack import fit_displacement

    cruise, _ = sim12
    _, back = raw12
    r0, r1 = reference_layer(cruise), reference_layer(back)
    for name in ("u_ship_water", "v_ship_water"):
        assert np.nanmax(np.abs(r0[name].values - r1[name].values)) < 5e-4
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f0, f1 = fit_displacement(cruise), fit_displacement(back)
    # the BT fit is so precise (SE ~1e-4) that the PD0 resolution itself shows: 1 mm/s of ~6 m/s
    # and 0.01 degree of heading bound the difference
    assert abs(f0.amplitude - f1.amplitude) < max(0.1 * f0.amplitude_se, 2e-4)
    assert abs(f0.phase_deg - f1.phase_deg) < max(0.1 * f0.phase_se_deg, 0.01)


def test_calibration_agrees(sim12, raw12):
    """The raw cruise read back calibrates to the same A and phi as its Dataset (0.1 SE; for A
    at least 2e-4, the PD0 resolution bound of test_reference_layer_and_bt_fit_agree: 12 hours have too few
    water-track points for an amplitude SE, so A comes from the bottom track)."""
    cruise, truth = sim12
    _, back = raw12
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r0, r1 = adcpkit.calibrate(cruise), adcpkit.calibrate(back)
    a0, a1, sa = r0.amplitude, r1.amplitude, r0.amplitude_se
    p0, p1, sp = r0.phase_deg, r1.phase_deg, r0.phase_se_deg
    assert np.isfinite(sa) and np.isfinite(sp)
    assert abs(a0 - a1) < max(0.1 * sa, 2e-4)
    assert abs(p0 - p1) < 0.1 * sp
    assert abs(a1 - truth.attrs["amplitude"]) < 4 * sa + 0.003


def test_start_stamped_sta_and_pc_clock(tmp_path):
    cruise, _ = adcpkit.simulate.cruise("modern", seed=1, duration_days=0.15)
    files = write_raw_cruise(cruise, tmp_path, stem="s", kind="STA", stamp="start",
                             pc_clock_offset_s=-25200.0, nmea=False)
    assert set(files) == {"pd0"} and files["pd0"].suffix == ".STA"
    back = read_vmdas(files["pd0"])
    assert "start" in back.attrs["time_stamp_rule"]
    np.testing.assert_array_equal(back["time"].values, cruise["time"].values)
    np.testing.assert_array_equal(back["time_start"].values, cruise["time_start"].values)
    assert back.attrs["pc_clock_offset_s"] == -25200.0
    # forcing the wrong rule shifts every ensemble by one averaging interval
    wrong = read_vmdas(files["pd0"], stamp="end")
    assert (wrong["time"].values < cruise["time"].values).all()


def test_ashtech_stream_and_att_sentences(tmp_path):
    cruise, _ = adcpkit.simulate.cruise("modern", seed=2, duration_days=0.1, attitude_kind="ashtech")
    files = write_raw_cruise(cruise, tmp_path, stem="a")
    back = read_vmdas(*files.values())
    for name in ("attitude_mrms", "attitude_brms"):
        assert np.max(np.abs(back[name].values - cruise[name].values)) < 1e-4
    np.testing.assert_array_equal(back["attitude_reacq"].values, cruise["attitude_reacq"].values)
    assert np.max(np.abs(circ(back["attitude_heading"], cruise["attitude_heading"]))) < 1e-3
    # an Ashtech $PASHR,ATT log (GPS seconds of week; 18 leap seconds in 2024) is dated from GGA
    t0 = cruise["time"].values[0]
    day = np.datetime64(t0, "D")
    sec = (t0 - day.astype("datetime64[ns]")).astype(np.int64) // 10**9
    gps_epoch = np.datetime64("1980-01-06", "s")
    lines = []
    for k in range(5):
        s = int(sec) + k
        hh, mm, ss = s // 3600, s // 60 % 60, s % 60
        lines.append(format_sentence(f"GPGGA,{hh:02d}{mm:02d}{ss:02d}.00,2100.000000,N,15800.000000,W,2,10,0.9,1.0,M,0.0,M,,"))
        lines.append(format_sentence(f"GPZDA,{hh:02d}{mm:02d}{ss:02d}.00,{str(day)[8:10]},{str(day)[5:7]},{str(day)[:4]},00,00"))
        utc = np.datetime64(day, "s") + np.timedelta64(s, "s")
        sow = ((utc - gps_epoch).astype(np.int64) + 18) % 604800
        lines.append(format_sentence(f"PASHR,ATT,{sow:.3f},{10 + k:.3f},0.1,0.2,0.0010,0.0100,0"))
    log = tmp_path / "att.N1R"
    log.write_text("\r\n".join(lines) + "\r\n")
    back2 = read_vmdas(files["pd0"], log)
    expect = day.astype("datetime64[ns]") + (sec + np.arange(5)).astype("timedelta64[s]")
    np.testing.assert_array_equal(back2["attitude_time"].values, expect)
    np.testing.assert_allclose(back2["attitude_heading"].values, 10 + np.arange(5))


def test_gzip_log_equals_plain(tmp_path, sim12):
    cruise, _ = sim12
    small = cruise.isel(time=slice(0, 12))
    small = small.sel(fix_time=slice(None, small["time"].values[-1]),
                      attitude_time=slice(None, small["time"].values[-1]))
    plain = write_raw_cruise(small, tmp_path, stem="p")
    gz = write_raw_cruise(small, tmp_path, stem="g", compress=True)
    assert gzip.decompress(gz["nmea"].read_bytes()) == plain["nmea"].read_bytes()
    assert plain["pd0"].read_bytes() == gz["pd0"].read_bytes()
    a = read_vmdas(*plain.values())
    b = read_vmdas(*gz.values())
    for name in ("u", "v", "lon", "heading_attitude", "attitude_heading", "fix_lat"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    np.testing.assert_array_equal(a["time"].values, b["time"].values)


def test_writer_refuses_overwrite_and_keeps_input(tmp_path, sim12):
    cruise, _ = sim12
    small = cruise.isel(time=slice(0, 6)).drop_dims(["fix_time", "attitude_time"])
    before = small.copy(deep=True)
    files = write_raw_cruise(small, tmp_path, stem="x")
    xr.testing.assert_identical(small, before)
    with pytest.raises(FileExistsError):
        write_raw_cruise(small, tmp_path, stem="x")
    stat = files["pd0"].stat().st_mtime_ns
    write_raw_cruise(small, tmp_path, stem="x", overwrite=True)
    assert files["pd0"].stat().st_mtime_ns >= stat
    # no 1-s fixes: the log carries GGA at ensemble starts and ends, HDT at the ensembles
    back = read_vmdas(*files.values())
    assert back.sizes["fix_time"] == 7
    np.testing.assert_allclose(back["lat"].values, small["lat"].values, atol=1e-7)
    with pytest.raises(RawSampleError):
        write_raw_cruise(small.assign_attrs(instrument="adcp"), tmp_path, stem="y")


def test_errors_are_value_errors(tmp_path, raw12):
    files, _ = raw12
    with pytest.raises(VmDasError):
        read_vmdas()
    with pytest.raises(VmDasError):
        read_vmdas(files["nmea"])
    with pytest.raises(FileNotFoundError):
        read_vmdas(tmp_path / "missing.LTA")
    assert issubclass(VmDasError, ValueError) and issubclass(VmDasError, AdcpkitError)
    assert issubclass(RawSampleError, ValueError)
    with pytest.raises(ValueError):
        read_vmdas(files["pd0"], stamp="middle")


def test_instrument_names():
    assert instrument_name({"firmware_version": "51.42", "frequency": 300}) == "wh300"
    assert instrument_name({"firmware_version": "23.17", "frequency": 75, "profiling_mode": 10}) == "os75nb"
    assert instrument_name({"firmware_version": "23.17", "frequency": 75, "profiling_mode": 1}) == "os75bb"
    assert instrument_name({"firmware_version": "5.59", "frequency": 150}) == "bb150"


def test_real_enx_alone():
    path = shared("vmdas01_wh.ENX")
    with pytest.warns(CruiseQualityWarning, match="truncated"):
        ds = read_vmdas(path)
    assert ds.sizes["time"] == 3713 and ds.sizes["depth_cell"] == 28
    assert ds.attrs["instrument"] == "wh300" and ds.attrs["yearbase"] == 2020
    assert ds.attrs["pc_clock_offset_s"] == -25200.0  # PC clock at UTC - 7 h
    assert "single-ping" in ds.attrs["time_stamp_rule"]
    t = ds["time"].values
    assert np.datetime64("2020-08-19T13:57") <= t[0] < np.datetime64("2020-08-19T13:58")
    assert (t[-1] - t[0]) / np.timedelta64(1, "m") == pytest.approx(61.9, abs=0.5)
    assert 48.0785 - 1e-4 <= np.nanmin(ds["lat"].values) and np.nanmax(ds["lat"].values) <= 48.0809 + 1e-4
    assert -123.0446 - 1e-4 <= np.nanmin(ds["lon"].values) and np.nanmax(ds["lon"].values) <= -123.0426 + 1e-4
    assert np.all(ds["time_start"].values < t)
    assert "bt_u" not in ds  # no bottom track in this file
    np.testing.assert_allclose(ds["depth"].values[:2] - ds.attrs["transducer_depth_m"], [2.42, 2.92])
    assert ds["pg"].max() <= 100
    adcpkit.check_cruise(ds)


def test_shipped_raw_sample_matches_the_simulator(sim12):
    """data/sample/raw was made by the command in its README and is up to date."""
    pd0, log = SAMPLE_RAW / "modern_raw.LTA", SAMPLE_RAW / "modern_raw.N2R.gz"
    assert pd0.is_file() and log.is_file(), f"raw sample files missing from {SAMPLE_RAW}"
    assert pd0.stat().st_size + log.stat().st_size < 3_000_000
    cruise, _ = sim12
    back = read_vmdas(pd0, log)
    np.testing.assert_array_equal(back["time"].values, cruise["time"].values)
    assert np.nanmax(np.abs(back["u"].values - cruise["u"].values)) <= 0.0005 + 1e-6
    assert np.nanmax(np.abs(back["lat"].values - cruise["lat"].values)) < 1e-7
    assert back.sizes["fix_time"] == cruise.sizes["fix_time"]
    assert back.sizes["attitude_time"] == cruise.sizes["attitude_time"]


def test_several_lta_files_and_logs(tmp_path, sim12):
    cruise, _ = sim12
    t_mid = cruise["time"].values[20]
    a = cruise.isel(time=slice(0, 21)).sel(fix_time=slice(None, t_mid), attitude_time=slice(None, t_mid))
    b = cruise.isel(time=slice(21, 40)).sel(fix_time=slice(t_mid + np.timedelta64(1, "s"), cruise["time"].values[39]),
                                            attitude_time=slice(t_mid + np.timedelta64(1, "s"), cruise["time"].values[39]))
    fa = write_raw_cruise(a, tmp_path, stem="cruise_001")
    fb = write_raw_cruise(b, tmp_path, stem="cruise_002")
    back = read_vmdas(fb["pd0"], fa["pd0"], fa["nmea"], fb["nmea"])  # any order
    np.testing.assert_array_equal(back["time"].values, cruise["time"].values[:40])
    np.testing.assert_array_equal(back["time_start"].values, cruise["time_start"].values[:40])
    assert np.nanmax(np.abs(back["u"].values - cruise["u"].values[:40])) <= 0.0005 + 1e-6
    assert back.sizes["fix_time"] == a.sizes["fix_time"] + b.sizes["fix_time"]
    other = cruise.isel(time=slice(0, 5), depth_cell=slice(0, 40)).drop_dims(["fix_time", "attitude_time"])
    fo = write_raw_cruise(other, tmp_path, stem="other", nmea=False)
    with pytest.raises(VmDasError, match="n_cells"):
        read_vmdas(fa["pd0"], fo["pd0"])


# ---------------------------------------------------------------------------------------------
# Ocean Surveyor ENR (beam coordinates, single pings)


def test_real_os_enr_without_logs_is_a_cruise_without_positions():
    """vmdas02_os.ENR alone: 690 pings in one series, earth velocities from the beam velocities
    with the TRDI formulas (tests/_rdi_reference.py; heading 0 as recorded), a warning that
    there are no positions, and NaN positions."""
    from _rdi_reference import earth_from_beam_rdi

    from adcpkit.io.pd0 import read_pd0
    path = shared("vmdas02_os.ENR")
    with pytest.warns(CruiseQualityWarning) as rec:
        ds = read_vmdas(path)
    text = " ".join(str(w.message) for w in rec)
    assert "no positions" in text and "heading is 0" in text
    assert ds.sizes == {"time": 690, "depth_cell": 80} and ds.attrs["instrument"] == "os75bb"
    assert np.isnan(ds["lon"].values).all() and ds.attrs["position_source"] == "none"
    raw = read_pd0(path)
    ref = earth_from_beam_rdi(raw.velocity.values, raw["heading"].values, raw["pitch"].values,
                              raw["roll"].values, 30.0)
    order = np.argsort(raw.rtc_time.values, kind="stable")
    np.testing.assert_allclose(ds["u"].values, ref[order, :, 0], atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(ds["v"].values, ref[order, :, 1], atol=1e-6, equal_nan=True)
    bt = earth_from_beam_rdi(raw.bt_velocity.values[:, None, :], raw["heading"].values,
                             raw["pitch"].values, raw["roll"].values, 30.0)[:, 0]
    np.testing.assert_allclose(ds["bt_u"].values, -bt[order, 0], atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(ds["bt_v"].values, -bt[order, 1], atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(ds["depth"].values[:2], 4.5 + np.array([13.70, 18.70]), atol=1e-9)


def test_real_os_enr_with_n1r_n2r_logs(tmp_path):
    """vmdas02_os.ENR with N1R (GGA, ZDA) and N2R (HDT) logs written for its ensembles: the
    positions come from the fixes, the PC clock offset from the $PADCP tags, and the rotation
    uses the gyro heading (checked against the TRDI formulas with that heading)."""
    from _rdi_reference import earth_from_beam_rdi

    from adcpkit.io.nmea_write import write_n2r
    from adcpkit.io.pd0 import read_pd0
    path = shared("vmdas02_os.ENR")
    raw = read_pd0(path)
    n = raw.sizes["time"]
    offset = 2.5  # PC clock 2.5 s ahead of UTC
    pc = raw.rtc_time.values
    utc = pc - np.timedelta64(2500, "ms")
    hdg = (40.0 + 0.05 * np.arange(n)) % 360.0
    lat = 21.3 + 1e-5 * np.arange(n)
    lon = -158.0 + 2e-5 * np.arange(n)
    ens = raw.ensemble_number.values
    n1r = write_n2r(tmp_path / "os.N1R", ens, pc, offset, utc, lon, lat, sentences=("GGA", "ZDA"))
    n2r = write_n2r(tmp_path / "os.N2R", ens, pc, offset, utc, lon, lat, heading=hdg,
                    sentences=("HDT",))
    with warnings.catch_warnings():
        warnings.simplefilter("error", CruiseQualityWarning)
        ds = read_vmdas(path, n1r, n2r)
    assert ds.sizes["time"] == 690
    np.testing.assert_array_equal(ds["time"].values, np.sort(utc))
    assert "$PADCP" in ds.attrs["pc_clock_offset_source"] and ds.attrs["pc_clock_offset_s"] == 2.5
    np.testing.assert_allclose(ds["lat"].values, lat, atol=1e-6)
    np.testing.assert_allclose(ds["lon"].values, lon, atol=1e-6)
    np.testing.assert_allclose(circ(ds["heading"].values, hdg), 0, atol=0.006)
    ref = earth_from_beam_rdi(raw.velocity.values, np.round(hdg, 2), raw["pitch"].values,
                              raw["roll"].values, 30.0)
    np.testing.assert_allclose(ds["u"].values, ref[..., 0], atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(ds["v"].values, ref[..., 1], atol=1e-6, equal_nan=True)


def test_os_nb_bb_interleave_defaults_to_broadband(tmp_path):
    """Alternating narrowband (mode 10) and broadband (mode 1) Ocean Surveyor pings are two
    ping types: ping= chooses, the default is broadband with a warning."""
    from test_io_pd0 import make_ensembles

    from adcpkit.io.pd0 import encode_pd0_ensembles
    parts = []
    for mode, cell, first in ((10, 8.0, 1), (1, 4.0, 1001)):
        ds = make_ensembles(n=6, nc=5, seed=mode, first_ensemble=first)
        for name in ("nav_lat_first", "nav_lat_last", "nav_lon_first", "nav_lon_last"):
            ds[name] = ds[name] * 0 + (48.0 if "lat" in name else -123.0)  # a ship at rest
        ds.attrs.update(firmware_version="23.17", frequency=75, beam_angle=30.0,
                        profiling_mode=mode, cell_size=cell, bin1_distance=2 * cell)
        parts.append(encode_pd0_ensembles(ds))
    path = tmp_path / "os.ENX"
    path.write_bytes(b"".join(a + b for a, b in zip(*parts)))
    with pytest.warns(CruiseQualityWarning, match="narrowband and broadband.*ping='nb'"):
        bb = read_vmdas(path)
    assert bb.attrs["instrument"] == "os75bb" and bb.sizes["depth_cell"] == 5
    np.testing.assert_allclose(np.diff(bb["depth"].values), 4.0)
    nb = read_vmdas(path, ping="nb")
    assert nb.attrs["instrument"] == "os75nb"
    np.testing.assert_allclose(np.diff(nb["depth"].values), 8.0)


def _simulated_enr_set(tmp_path, n=120, nc=20, offset=3.2, ea=45.0, seed=11):
    """A synthetic VmDas ENR + N1R + N2R set from adcpkit's writers: 1-s Ocean Surveyor pings in
    beam coordinates (no navigation block, leader heading 0 as VmDas ENR files have it), the
    PC clock `offset` s ahead of UTC, GGA + ZDA in the N1R and HDT in the N2R, each ensemble
    tagged with $PADCP. Returns the paths and the truth (earth velocities, positions)."""
    from adcpkit.io.nmea_write import write_n2r
    from adcpkit.io.pd0 import write_pd0
    from adcpkit.io.transform import beam_from_instrument, instrument_from_earth
    rng = np.random.default_rng(seed)
    utc = np.datetime64("2021-06-01T23:59:00", "ns") + np.arange(n) * np.timedelta64(1, "s")
    gyro = (350.0 + 0.2 * np.arange(n) + rng.normal(0, 0.3, n)) % 360.0  # crosses north
    gyro = np.round(gyro, 2) % 360.0
    pitch, roll = np.round(rng.normal(0, 1.5, n), 2), np.round(rng.normal(0, 2.5, n), 2)
    ship = np.stack([4.0 * np.sin(np.deg2rad(gyro)), 4.0 * np.cos(np.deg2rad(gyro))], axis=1)
    lat0, lon0 = 21.3, -158.05
    north = np.concatenate([[0.0], np.cumsum(ship[1:, 1])])
    east = np.concatenate([[0.0], np.cumsum(ship[1:, 0])])
    lat = lat0 + north / 111_132.0
    lon = lon0 + east / (111_320.0 * np.cos(np.deg2rad(lat0)))
    current = np.stack([0.3 + 0.02 * np.arange(nc), -0.1 + 0.01 * np.arange(nc)], axis=1)
    earth = np.zeros((n, nc, 4))
    earth[..., :2] = current[None] - ship[:, None, :]  # water relative to the ship
    bt_earth = np.zeros((n, 4))
    bt_earth[:, :2] = -ship  # RDI bottom track: the bottom relative to the instrument
    def to_beam(e):
        inst = instrument_from_earth(e, gyro, pitch, roll, alignment=ea)
        inst[..., 3] = 0.0
        return np.round(beam_from_instrument(inst, 30.0), 3)
    pc = utc + np.timedelta64(int(offset * 1e9), "ns")
    ds = xr.Dataset(
        {"velocity": (("time", "depth_cell", "beam"), to_beam(earth)),
         "bt_velocity": (("time", "beam"), to_beam(bt_earth)),
         "bt_range": (("time", "beam"), np.full((n, 4), 800.0)),
         "heading": ("time", np.zeros(n)), "pitch": ("time", pitch), "roll": ("time", roll),
         "rtc_time": ("time", pc), "ensemble_number": ("time", np.arange(501, 501 + n)),
         "transducer_depth": ("time", np.full(n, 5.0))},
        coords={"time": pc, "depth_cell": np.arange(1, nc + 1), "beam": np.arange(1, 5)})
    ds.attrs = {"firmware_version": "23.17", "frequency": 75, "beam_angle": 30.0,
                "coordinate_system": "beam", "cell_size": 8.0, "blank": 8.0,
                "bin1_distance": 16.0, "heading_alignment": ea, "profiling_mode": 1}
    enr = write_pd0(tmp_path / "sim001_000000.ENR", ds)
    ens = ds.ensemble_number.values
    n1r = write_n2r(tmp_path / "sim001_000000.N1R", ens, pc, offset, utc, lon, lat,
                    sentences=("GGA", "ZDA"))
    n2r = write_n2r(tmp_path / "sim001_000000.N2R", ens, pc, offset, utc, lon, lat, heading=gyro,
                    sentences=("HDT",))
    truth = {"time": utc, "u": earth[..., 0], "v": earth[..., 1], "bt_u": ship[:, 0],
             "bt_v": ship[:, 1], "lon": lon, "lat": lat, "heading": gyro}
    return (enr, n1r, n2r), truth


def test_synthetic_enr_n1r_n2r_round_trip(tmp_path):
    """read_vmdas on the synthetic ENR + N1R + N2R set recovers the simulated earth velocities,
    ship velocity over ground and positions. Tolerance from the format: beam velocities to
    1 mm/s (rounding 0.5 mm/s per beam gives at most 1 mm/s on X or Y for a 30-degree head,
    sqrt(2) mm/s after rotation, plus < 0.6 mm/s of Z through the tilts), HDT to 0.01 degree
    (0.005 degree x 4.3 m/s = 0.4 mm/s): 2.5 mm/s; positions to the GGA's 1e-6 minute."""
    paths, truth = _simulated_enr_set(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CruiseQualityWarning)
        ds = read_vmdas(*paths)
    assert ds.sizes == {"time": 120, "depth_cell": 20, "fix_time": 120, "attitude_time": 120}
    np.testing.assert_array_equal(ds["time"].values, truth["time"])
    assert ds.attrs["pc_clock_offset_s"] == pytest.approx(3.2)
    assert "$PADCP" in ds.attrs["pc_clock_offset_source"] and "HDT" in ds.attrs["heading_source"]
    for name in ("u", "v", "bt_u", "bt_v"):
        np.testing.assert_allclose(ds[name].values, truth[name], atol=2.5e-3, rtol=0, err_msg=name)
    np.testing.assert_allclose(ds["lat"].values, truth["lat"], atol=2e-8, rtol=0)
    np.testing.assert_allclose(ds["lon"].values, truth["lon"], atol=2e-8, rtol=0)
    np.testing.assert_allclose(circ(ds["heading"].values, truth["heading"]), 0, atol=1e-9)
    np.testing.assert_allclose(ds["depth"].values[:2], [21.0, 29.0])
    adcpkit.check_cruise(ds)


@pytest.fixture(scope="module")
def small_enr_set(tmp_path_factory):
    d = tmp_path_factory.mktemp("enr_set")
    paths, _ = _simulated_enr_set(d, n=20, nc=6)
    return [p.read_bytes() for p in paths]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pd0_ops=st.lists(st.tuples(st.sampled_from(BINARY_KINDS), st.integers(0, 1000), st.integers(0, 255)),
                        max_size=5),
       log_ops=st.lists(st.tuples(st.sampled_from(KINDS), st.integers(0, 1000), st.integers(0, 255)),
                        max_size=5))
def test_fuzz_damaged_enr_set(tmp_path, small_enr_set, pd0_ops, log_ops):
    """A damaged ENR with damaged N1R/N2R logs: read_vmdas returns a checked cruise or raises
    one of adcpkit's documented ValueError subclasses, never anything else (40 examples here;
    benchmarks/bench_nmea.py --readers runs thousands)."""
    enr, n1r, n2r = small_enr_set
    (tmp_path / "x.ENR").write_bytes(damage_binary(enr, [(k, f / 1000, a) for k, f, a in pd0_ops]))
    (tmp_path / "x.N1R").write_bytes(damage_text(n1r, [(k, f / 1000, a) for k, f, a in log_ops]))
    (tmp_path / "x.N2R").write_bytes(damage_text(n2r, [(k, f / 1000, a) for k, f, a in log_ops[::-1]]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ds = read_vmdas(tmp_path / "x.ENR", tmp_path / "x.N1R", tmp_path / "x.N2R")
        except AdcpkitError:
            return
        adcpkit.check_cruise(ds)
    assert ds.sizes["time"] <= 20


def test_adaptive_cells_in_vmdas_file(tmp_path):
    """A VmDas ENX of an instrument that adapts its cells (synthetic RiverPro, tests/_river.py,
    with a VmDas navigation block): read_vmdas keeps the cells per ensemble (``depth`` on
    (time, depth_cell)), the cruise checks, and calibrate(ds, bottomtrack=dict(min_speed=0.3,
    min_ensembles=10)) gives Table 3 with A and φ within 3 of their SEs of the truth."""
    from _river import write_river_survey

    from adcpkit.report.tables import table3

    truth = write_river_survey(tmp_path / "river.ENX", family="riverpro", flavor="vmdas", n_crossings=3,
                               ensemble_seconds=2.0, seed=2)
    ds = read_vmdas(truth["path"])
    assert ds["depth"].dims == ("time", "depth_cell") and ds.attrs["cell_geometry"].startswith("per ensemble")
    assert ds.attrs["instrument"] == "rp1200" and ds.attrs["pc_clock_offset_s"] == pytest.approx(2.0)
    adcpkit.check_cruise(ds)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adcpkit.exceptions.AdcpkitWarning)
        res = adcpkit.calibrate(ds, bottomtrack=dict(min_speed=0.3, min_ensembles=10))
    assert len(table3(res.bottomtrack)) >= 2
    assert abs(res.amplitude - truth["amplitude_bt"]) < 3 * res.amplitude_se
    assert abs(res.phase_deg - truth["phase_deg"]) < 3 * res.phase_se_deg


def test_instrument_names_of_river_and_dvl_families():
    """River instruments and the Explorer DVL get their own model prefix (CODAS has none), and
    the fixed leader names the Explorer family (firmware 34)."""
    from adcpkit.io.pd0.layouts import attrs_from_fixed_leader

    for fw, freq, name in (("31.12", 2400, "sp2400"), ("56.02", 1200, "rp1200"), ("44.15", 600, "rr600"),
                           ("34.17", 600, "ex600"), ("10.16", 1200, "wh1200")):
        assert instrument_name({"firmware_version": fw, "frequency": freq}) == name
    fl = bytearray(59)
    fl[2], fl[3] = 34, 17
    assert attrs_from_fixed_leader(bytes(fl))["instrument_family"] == "Explorer"
    fl[2] = 99
    assert attrs_from_fixed_leader(bytes(fl))["instrument_family"] == "unknown (firmware 99.17)"
