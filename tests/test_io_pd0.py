"""Tests of adcpkit.io.pd0 (reader) and adcpkit.io.pd0.write (writer).

Synthetic files come from the writer (round trips, corruption cases, fuzzing); the real files in
../shared/data (see its SOURCES.md) check the reader against instruments. Tolerances are the
resolution of the PD0 fields: 1 mm/s, 0.01 degree, 0.01 s, 1 cm, 180/2**31 degree.
"""

from __future__ import annotations

import hashlib
import warnings

import numpy as np
import pytest
import xarray as xr
from _shared_data import shared
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adcpkit.exceptions import CruiseQualityWarning
from adcpkit.io.pd0 import (
    PD0EncodeError,
    PD0FormatError,
    PD0ProfileError,
    PD0Report,
    encode_pd0,
    encode_pd0_ensembles,
    read_pd0,
    read_pd0_arrays,
    read_pd0_profiles,
    scan_pd0,
    write_pd0,
)


def make_ensembles(n: int = 12, nc: int = 6, *, seed: int = 0, nav: bool = True,
                   bt: bool = True, first_ensemble: int = 1) -> xr.Dataset:
    """A seeded read_pd0-style Dataset with values on the PD0 grid (exact round trips)."""
    rng = np.random.default_rng(seed)
    t0 = np.datetime64("2020-08-19T23:59:50", "ns")
    time = t0 + (np.arange(n) * 2_010_000_000).astype("timedelta64[ns]")
    vel = np.round(rng.normal(0, 0.5, (n, nc, 4)), 3)
    vel[0, 0, 0] = np.nan
    data = {
        "velocity": (("time", "depth_cell", "beam"), vel),
        "correlation": (("time", "depth_cell", "beam"), rng.integers(0, 256, (n, nc, 4)).astype(np.uint8)),
        "echo_intensity": (("time", "depth_cell", "beam"), rng.integers(0, 256, (n, nc, 4)).astype(np.uint8)),
        "percent_good": (("time", "depth_cell", "beam"), rng.integers(0, 101, (n, nc, 4)).astype(np.uint8)),
        "heading": ("time", np.round(rng.uniform(0, 360, n), 2) % 360),
        "pitch": ("time", np.round(rng.normal(0, 3, n), 2)),
        "roll": ("time", np.round(rng.normal(0, 3, n), 2)),
        "temperature": ("time", np.round(rng.normal(12, 2, n), 2)),
        "sound_speed": ("time", np.full(n, 1500.0)),
        "ensemble_number": ("time", np.arange(first_ensemble, first_ensemble + n)),
        "rtc_time": ("time", time - np.timedelta64(7, "h") + np.timedelta64(70, "s")),
    }
    if bt:
        btv = np.round(rng.normal(0, 2, (n, 4)), 3)
        btr = np.round(rng.uniform(10, 900, (n, 4)), 2)
        btv[1, 2] = np.nan
        btr[1, 3] = np.nan
        data["bt_velocity"] = (("time", "beam"), btv)
        data["bt_range"] = (("time", "beam"), btr)
    if nav:
        lat = 48.08 + rng.normal(0, 1e-3, n)
        lon = -123.04 + rng.normal(0, 1e-3, n)
        data.update({
            "nav_time_first": ("time", time - np.timedelta64(3, "s")),
            "nav_time_last": ("time", time - np.timedelta64(1, "s")),
            "nav_lat_first": ("time", np.round(lat * 2**31 / 180) * 180 / 2**31),
            "nav_lon_first": ("time", np.round(lon * 2**31 / 180) * 180 / 2**31),
            "nav_lat_last": ("time", np.round((lat + 1e-5) * 2**31 / 180) * 180 / 2**31),
            "nav_lon_last": ("time", np.round((lon + 1e-5) * 2**31 / 180) * 180 / 2**31),
            "nav_pc_clock_offset": ("time", np.full(n, -25200.0 + 70.0)),
            "nav_speed_made_good": ("time", np.round(rng.uniform(0, 5, n), 3)),
            "nav_direction_made_good": ("time", np.round(rng.uniform(0, 360, n) * 2**15 / 180) * 180 / 2**15),
            "nav_heading": ("time", np.round(rng.uniform(0, 360, n) * 2**15 / 180) * 180 / 2**15),
            "nav_pitch": ("time", np.round(rng.normal(0, 3, n) * 2**15 / 180) * 180 / 2**15),
            "nav_roll": ("time", np.round(rng.normal(0, 3, n) * 2**15 / 180) * 180 / 2**15),
            "nav_flags": ("time", np.full(n, 1571)),
        })
    ds = xr.Dataset(data, coords={"time": time, "depth_cell": np.arange(1, nc + 1),
                                  "beam": np.arange(1, 5)})
    ds.attrs = {"frequency": 300, "beam_angle": 20.0, "beam_pattern": "convex",
                "orientation": "down", "cell_size": 0.5, "blank": 1.76, "bin1_distance": 2.42,
                "coordinate_system": "earth", "heading_alignment": 45.0, "heading_bias": 15.8,
                "firmware_version": "51.42", "serial_number": 18414}
    return ds


def read_quiet(path, **kw):
    """read_pd0 that must not warn (clean files)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", CruiseQualityWarning)
        return read_pd0(path, **kw)


def assert_same(ds: xr.Dataset, back: xr.Dataset) -> None:
    for name in ds.data_vars:
        a, b = ds[name].values, back[name].values
        if a.dtype.kind in "MUSO":
            np.testing.assert_array_equal(a, b, err_msg=name)
        else:
            np.testing.assert_allclose(b.astype(float), a.astype(float), atol=1e-6, rtol=0,
                                       err_msg=name)
    np.testing.assert_array_equal(ds.time.values, back.time.values)


# ---------------------------------------------------------------------------------------------
# round trips


def test_round_trip_all_blocks(tmp_path):
    ds = make_ensembles()
    path = write_pd0(tmp_path / "a.ENX", ds)
    back = read_quiet(path)
    assert_same(ds, back)
    assert back.attrs["coordinate_system"] == "earth"
    assert back.attrs["instrument_family"] == "Workhorse"
    assert back.attrs["n_cells"] == 6 and back.attrs["cell_size"] == 0.5
    assert back.attrs["heading_alignment"] == 45.0
    assert back.attrs["source_program"] == "VmDas"
    np.testing.assert_allclose(back.cell_distance, 2.42 + 0.5 * np.arange(6))
    assert back.depth_cell.values.tolist() == [1, 2, 3, 4, 5, 6]


def test_round_trip_minimal(tmp_path):
    ds = make_ensembles(nav=False, bt=False)[["velocity", "heading", "pitch", "roll"]]
    ds.attrs = {"coordinate_system": "beam", "orientation": "up", "frequency": 600}
    back = read_quiet(write_pd0(tmp_path / "b.000", ds))
    assert_same(ds, back)
    assert back.attrs["coordinate_system"] == "beam"
    assert back.attrs["orientation"] == "up"
    assert back.attrs["frequency"] == 600
    assert "bt_velocity" not in back and "nav_lat_last" not in back


def test_time_utc_and_nav_midnight(tmp_path):
    ds = make_ensembles()
    back = read_quiet(write_pd0(tmp_path / "c.ENX", ds))
    expect = ds.rtc_time.values - (ds.nav_pc_clock_offset.values * 1e9).astype("timedelta64[ns]")
    np.testing.assert_array_equal(back.time_utc.values, expect)
    # the ensembles straddle midnight UTC; fix times keep their own day
    days = back.nav_time_last.values.astype("datetime64[D]")
    assert np.unique(days).size == 2
    np.testing.assert_array_equal(back.nav_time_first.values, ds.nav_time_first.values)


def test_ensemble_number_msb_and_signed_nav(tmp_path):
    ds = make_ensembles(first_ensemble=65530)
    bam = 180 / 2**15
    ds["nav_pitch"][:] = -12.5
    ds["nav_roll"][:] = -3.25
    back = read_quiet(write_pd0(tmp_path / "d.ENX", ds))
    assert back.ensemble_number.values.tolist() == list(range(65530, 65542))
    np.testing.assert_allclose(back.nav_pitch.values, -12.5, atol=bam / 2)
    np.testing.assert_allclose(back.nav_roll.values, -3.25, atol=bam / 2)
    for name in ("nav_updated", "nav_position_valid", "nav_datetime_valid",
                 "nav_adcp_time_valid", "nav_clock_offset_valid"):
        assert back[name].values.all(), name
    assert not back.nav_heading_valid.values.any()


def test_bottom_track_missing_values(tmp_path):
    ds = make_ensembles()
    back = read_quiet(write_pd0(tmp_path / "e.ENX", ds))
    assert np.isnan(back.bt_velocity.values[1, 2]) and np.isnan(back.bt_range.values[1, 3])
    assert np.isfinite(back.bt_velocity.values[0]).all()
    # range beyond 655.35 m needs the MSB byte
    assert np.nanmax(back.bt_range.values) > 655.35
    np.testing.assert_allclose(back.bt_range.values, ds.bt_range.values, atol=1e-9)


def test_writer_refuses_wrong_units():
    ds = make_ensembles()
    ds["velocity"] = ds.velocity * 100  # cm/s
    with pytest.raises(PD0EncodeError, match="velocity"):
        encode_pd0(ds)


def test_writer_does_not_overwrite(tmp_path):
    path = write_pd0(tmp_path / "f.ENX", make_ensembles())
    with pytest.raises(FileExistsError):
        write_pd0(path, make_ensembles())


# ---------------------------------------------------------------------------------------------
# robustness


@pytest.fixture()
def ensembles():
    return encode_pd0_ensembles(make_ensembles(n=10))


def _read_damaged(path):
    with pytest.warns(CruiseQualityWarning):
        return read_pd0(path, return_report=True)


def test_clean_file_keeps_last_ensemble(tmp_path, ensembles):
    path = tmp_path / "clean.ENX"
    path.write_bytes(b"".join(ensembles))
    ds, rep = read_quiet(path, return_report=True)
    assert ds.sizes["time"] == 10 and rep.clean and rep.n_ensembles == 10
    assert ds.ensemble_number.values[-1] == 10


def test_junk_between_ensembles(tmp_path, ensembles):
    junk = bytes(range(256)) * 3 + b"\x7f\x7f\x10"
    data = b"".join(ensembles[:4]) + junk + b"".join(ensembles[4:])
    path = tmp_path / "junk.ENX"
    path.write_bytes(data)
    ds, rep = _read_damaged(path)
    assert ds.sizes["time"] == 10
    assert rep.n_junk_regions >= 1 and rep.n_bad_ensembles + rep.n_skipped <= 1
    assert rep.anomalies[0][0] == sum(len(e) for e in ensembles[:4])


def test_truncated_last_ensemble(tmp_path, ensembles):
    path = tmp_path / "trunc.ENX"
    path.write_bytes(b"".join(ensembles)[:-100])
    ds, rep = _read_damaged(path)
    assert ds.sizes["time"] == 9 and rep.n_truncated == 1
    assert rep.anomalies == ((sum(len(e) for e in ensembles[:9]), "truncated"),)
    assert ds.attrs["n_bad_ensembles"] == 1


@pytest.mark.parametrize("cut", [1, 2, 3, 5])
def test_file_ending_inside_a_header(tmp_path, ensembles, cut):
    path = tmp_path / "hdr.ENX"
    path.write_bytes(b"".join(ensembles) + ensembles[0][:cut])
    ds, rep = _read_damaged(path)
    assert ds.sizes["time"] == 10 and len(rep.anomalies) == 1


def test_bad_checksum_loses_one_ensemble(tmp_path, ensembles):
    bad = bytearray(ensembles[3])
    bad[200] ^= 0x55
    path = tmp_path / "cs.ENX"
    path.write_bytes(b"".join(ensembles[:3]) + bytes(bad) + b"".join(ensembles[4:]))
    ds, rep = _read_damaged(path)
    assert ds.sizes["time"] == 9 and rep.n_bad_checksum == 1
    assert 4 not in ds.ensemble_number.values
    assert rep.anomalies == ((sum(len(e) for e in ensembles[:3]), "bad_checksum"),)


def test_zeroed_header_loses_one_ensemble(tmp_path, ensembles):
    bad = bytearray(ensembles[5])
    bad[:40] = bytes(40)
    path = tmp_path / "zero.ENX"
    path.write_bytes(b"".join(ensembles[:5]) + bytes(bad) + b"".join(ensembles[6:]))
    ds, rep = _read_damaged(path)
    assert ds.sizes["time"] == 9
    assert ds.ensemble_number.values.tolist() == [1, 2, 3, 4, 5, 7, 8, 9, 10]
    assert rep.n_junk_regions == 1 and rep.n_junk_bytes == len(ensembles[5])
    scan = scan_pd0(path)  # the header walk alone counts the same junk (it said 0 before)
    assert (scan.n_junk_regions, scan.n_junk_bytes) == (1, len(ensembles[5]))


def test_scan_counts_the_junk_bytes_read_counts(tmp_path, ensembles):
    """scan_pd0 (headers only) and read_pd0 (decoded) agree on the junk: 771 bytes between
    ensembles 4 and 5."""
    junk = bytes(range(256)) * 3 + b"\x7f\x7f\x10"
    path = tmp_path / "junk.ENX"
    path.write_bytes(b"".join(ensembles[:4]) + junk + b"".join(ensembles[4:]))
    _, rep = _read_damaged(path)
    scan = scan_pd0(path)
    assert scan.n_junk_bytes == rep.n_junk_bytes and 0 < scan.n_junk_bytes <= len(junk)


def test_7f79_records_are_skipped(tmp_path, ensembles):
    body = bytes([0x7F, 0x79, 12, 0, 1, 2, 3, 4, 5, 6, 7, 8])
    rec = body + (sum(body) % 65536).to_bytes(2, "little")
    path = tmp_path / "7f79.000"
    path.write_bytes(rec + b"".join(e + rec for e in ensembles))
    ds, rep = read_quiet(path, return_report=True)
    assert ds.sizes["time"] == 10 and rep.n_7f79_records == 11 and rep.clean


def test_unknown_block_id_is_skipped(tmp_path, ensembles):
    out = []
    for e in ensembles:
        b = bytearray(e)
        ndt = b[5]
        last = int.from_bytes(b[6 + 2 * (ndt - 1):8 + 2 * (ndt - 1)], "little")
        assert b[last:last + 2] == b"\x00\x20"  # the nav block is last
        b[last:last + 2] = (0x30E8).to_bytes(2, "little")
        n = int.from_bytes(b[2:4], "little")
        b[n:n + 2] = (sum(b[:n]) % 65536).to_bytes(2, "little")
        out.append(bytes(b))
    path = tmp_path / "unknown.STA"
    path.write_bytes(b"".join(out))
    ds = read_quiet(path)
    assert ds.sizes["time"] == 10 and "nav_lat_last" not in ds and "velocity" in ds


def test_garbage_raises_format_error(tmp_path):
    path = tmp_path / "garbage.bin"
    path.write_bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(PD0FormatError):
        read_pd0(path)
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    with pytest.raises(PD0FormatError):
        read_pd0(empty)
    with pytest.raises(FileNotFoundError):
        read_pd0(tmp_path / "absent.pd0")


def test_dual_profile_split(tmp_path):
    """Two ping types alternating ensemble by ensemble (two geometries, not adaptive)."""
    a = encode_pd0_ensembles(make_ensembles(n=6, nc=5, seed=1))
    bds = make_ensembles(n=7, nc=9, seed=2, first_ensemble=101)
    bds.attrs["cell_size"] = 2.0
    b = encode_pd0_ensembles(bds)
    path = tmp_path / "dual.ENR"
    path.write_bytes(b"".join(x + y for x, y in zip(a, b)) + b[-1])
    with pytest.warns(CruiseQualityWarning, match=r"2 profiles.*cell_size 0.5 m → 2.0 m.*returning profile 1, the longest"):
        longest = read_pd0(path)
    assert longest.sizes["time"] == 7 and longest.attrs["cell_size"] == 2.0
    profiles = read_pd0_profiles(path)
    assert sorted(profiles) == [0, 1]
    assert profiles[0].sizes["depth_cell"] == 5 and profiles[1].sizes["depth_cell"] == 9
    assert profiles[1].attrs["cell_size"] == 2.0
    assert profiles[1].ensemble_number.values.tolist() == list(range(101, 108))
    assert_same(bds, read_quiet(path, profile=1))
    with pytest.raises(PD0ProfileError):
        read_pd0(path, profile=2)


def test_arrays_are_the_datasets_without_xarray(tmp_path):
    """read_pd0_arrays holds the variables, coordinates and attributes of read_pd0_profiles'
    Datasets: the same dims, dtypes, values (bit for bit) and attributes, for each profile."""
    a = encode_pd0_ensembles(make_ensembles(n=6, nc=5, seed=1))
    b = encode_pd0_ensembles(make_ensembles(n=7, nc=9, seed=2, first_ensemble=101))
    path = tmp_path / "dual.ENR"
    path.write_bytes(b"".join(x + y for x, y in zip(a, b)) + b[-1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        profiles = read_pd0_profiles(path)
        arrays = read_pd0_arrays(path)
    assert sorted(arrays) == sorted(profiles) == [0, 1]
    for k, ds in profiles.items():
        got = arrays[k]
        assert got.attrs == ds.attrs
        assert set(got.variables) | set(got.coords) == set(ds.variables)
        assert got.sizes == dict(ds.sizes)
        for name in ds.variables:
            var = ds.variables[name]
            x = got.values(name)
            assert got.dims(name) == var.dims, name
            assert x.dtype == var.dtype and x.shape == var.shape, name
            assert np.ascontiguousarray(x).tobytes() == np.ascontiguousarray(var.values).tobytes(), name
            assert (got.variables.get(name) or got.coords[name])[2] == var.attrs, name


def _runs(*parts: xr.Dataset) -> bytes:
    """Ensembles of several configurations, one after the other."""
    return b"".join(encode_pd0(p) for p in parts)


def test_bin1_drift_does_not_split(tmp_path):
    """The bin-1 distance moving by 1 cm with the sound speed is one series (as in real OS and
    Workhorse files), with a per-ensemble bin1_distance."""
    ds = make_ensembles(n=9, seed=4)
    ds["bin1_distance"] = ("time", np.array([2.42, 2.42, 2.43, 2.43, 2.41, 2.42, 2.43, 2.42, 2.41]))
    back = read_quiet(write_pd0(tmp_path / "b1.ENX", ds))
    assert back.attrs["n_profiles"] == 1 and back.sizes["time"] == 9
    np.testing.assert_allclose(back.bin1_distance, ds.bin1_distance, atol=1e-6)
    np.testing.assert_allclose(back.distance.values[:, 1], ds.bin1_distance.values + 0.5, atol=1e-5)
    assert back.attrs["per_ensemble_fields"] == "bin1_distance"


def test_orientation_flip_is_one_series(tmp_path):
    """The beam-facing bit flipping (instrument turned over) is a per-ensemble orientation, and
    each ensemble is rotated with its own orientation."""
    from adcpkit.io.transform import beam_from_instrument, earth_from_beam, instrument_from_earth
    n = 10
    ds = make_ensembles(n=n, nc=4, seed=5, nav=False, bt=False)
    orient = np.array(["down"] * 4 + ["up"] * 3 + ["down"] * 3)
    truth = np.zeros((n, 4, 4))
    truth[..., 0], truth[..., 1] = 0.3, -0.2  # the same earth current in every ensemble
    inst = np.stack([instrument_from_earth(truth[i], ds["heading"].values[i], ds["pitch"].values[i],
                                           ds["roll"].values[i], orientation=orient[i])
                     for i in range(n)])
    beam = np.round(beam_from_instrument(inst, 20.0), 3)
    ds["velocity"] = (("time", "depth_cell", "beam"), beam)
    ds["orientation"] = ("time", orient)
    ds.attrs["coordinate_system"] = "beam"
    back = read_quiet(write_pd0(tmp_path / "flip.000", ds))
    assert back.attrs["n_profiles"] == 1 and back.sizes["time"] == n
    assert back.orientation.values.tolist() == orient.tolist()
    assert back.attrs["orientation"] == "mixed"
    earth = earth_from_beam(back)
    np.testing.assert_allclose(earth.velocity.values[..., :2], truth[..., :2], atol=3e-3)


def test_adaptive_river_cells_are_one_series(tmp_path):
    """A river instrument changing its cell count and size on every ensemble: one series on the
    largest cell count, cells at their recorded index, NaN beyond each ensemble's own count."""
    n, ncmax = 14, 12
    rng = np.random.default_rng(6)
    used = rng.integers(4, ncmax + 1, n)
    used[3] = ncmax
    cell = np.round(rng.choice([0.1, 0.25, 0.5], n), 2)
    ds = make_ensembles(n=n, nc=ncmax, seed=6, nav=False)
    vel = ds.velocity.values.copy()
    for i in range(n):
        vel[i, used[i]:] = np.nan
    ds["velocity"] = (("time", "depth_cell", "beam"), vel)
    ds = ds.drop_vars(["correlation", "echo_intensity", "percent_good"])
    ds["n_cells_used"] = ("time", used)
    ds["cell_size"] = ("time", cell)
    ds["bin1_distance"] = ("time", np.round(0.25 + cell, 2))
    ds["blank"] = ("time", np.full(n, 0.25))
    ds.attrs["firmware_version"] = "56.02"  # RiverPro
    with warnings.catch_warnings():
        warnings.simplefilter("error", CruiseQualityWarning)
        back = read_pd0(write_pd0(tmp_path / "river.PD0", ds))
    assert back.attrs["n_profiles"] == 1 and back.attrs["instrument_family"] == "RiverPro"
    assert back.sizes == {"time": n, "depth_cell": ncmax, "beam": 4}
    assert back.n_cells_used.values.tolist() == used.tolist()
    np.testing.assert_allclose(back.cell_size, cell, atol=1e-6)
    np.testing.assert_array_equal(np.isnan(back.velocity.values), np.isnan(vel))
    np.testing.assert_allclose(back.velocity.values, vel, atol=1e-6)
    k = np.arange(ncmax)
    expect = np.where(k[None, :] < used[:, None], (0.25 + cell)[:, None] + cell[:, None] * k, np.nan)
    np.testing.assert_allclose(back.distance.values, expect, atol=1e-5)
    assert set(back.attrs["per_ensemble_fields"].split(", ")) >= {"n_cells", "cell_size", "bin1_distance"}
    assert_same(ds, back)


def test_true_cell_size_change_splits_and_names_it(tmp_path):
    """A mid-file change of cell size on a ship instrument is a real reconfiguration: two
    profiles, and the message names cell_size, its values, the ensemble and the byte offset."""
    a = make_ensembles(n=8, nc=6, seed=7)
    b = make_ensembles(n=5, nc=6, seed=8, first_ensemble=9)
    a.attrs["cell_size"], b.attrs["cell_size"] = 4.0, 8.0
    a.attrs["bin1_distance"], b.attrs["bin1_distance"] = 8.0, 12.0
    data = _runs(a, b)
    path = tmp_path / "reconf.ENX"
    path.write_bytes(data)
    at = len(encode_pd0(a))
    with pytest.warns(CruiseQualityWarning) as rec:
        ds = read_pd0(path)
    msg = str(rec[0].message)
    byte = f"{at:,}".replace(",", " ")
    assert f"cell_size 4.0 m → 8.0 m at ensemble 9, byte {byte}" in msg
    assert "bin1" not in msg.split("changes:")[1]  # the drifting field is not named
    assert ds.sizes["time"] == 8 and ds.attrs["cell_size"] == 4.0
    profiles = read_pd0_profiles(path)
    assert [p.sizes["time"] for p in profiles.values()] == [8, 5]
    assert "cell_size" in profiles[1].attrs["profile_description"]


def test_input_file_not_modified(tmp_path, ensembles):
    path = tmp_path / "ro.ENX"
    path.write_bytes(b"".join(ensembles))
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    read_quiet(path)
    scan_pd0(path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before


def test_report_is_frozen_and_summarised(tmp_path, ensembles):
    path = tmp_path / "r.ENX"
    path.write_bytes(b"".join(ensembles)[:-10])
    rep = scan_pd0(path)
    assert isinstance(rep, PD0Report) and rep.n_ensembles == 9 and rep.n_truncated == 1
    with pytest.raises(AttributeError):
        rep.n_ensembles = 3  # type: ignore[misc]
    assert "truncated@" in rep.summary()


# ---------------------------------------------------------------------------------------------
# fuzzing: no exception other than the documented ones, and damage loses only what it touches

_BASE = encode_pd0_ensembles(make_ensembles(n=5, nc=4, seed=3))
_FILE = b"".join(_BASE)


@st.composite
def mutated(draw):
    data = bytearray(_FILE)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "zero", "insert", "delete", "truncate", "dup", "7f"]))
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[i] ^= draw(st.integers(1, 255))
        elif op == "zero":
            k = draw(st.integers(1, 64))
            data[i:i + k] = bytes(len(data[i:i + k]))
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=80))
        elif op == "delete":
            del data[i:i + draw(st.integers(1, 80))]
        elif op == "truncate":
            del data[i:]
        elif op == "dup":
            data[i:i] = data[max(0, i - 300):i]
        else:
            data[i:i] = b"\x7f\x7f" + draw(st.binary(min_size=0, max_size=8))
    return bytes(data)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=mutated())
def test_fuzz_mutated_files(tmp_path, data):
    path = tmp_path / "fuzz.pd0"
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        try:
            profiles, rep = read_pd0_profiles(path, return_report=True)
        except PD0FormatError:
            return
    assert rep.n_ensembles == sum(p.sizes["time"] for p in profiles.values())
    for p in profiles.values():
        assert p.velocity.dims == ("time", "depth_cell", "beam")


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(k=st.integers(0, len(_BASE) - 1), start=st.integers(0, 10_000), length=st.integers(1, 200))
def test_fuzz_local_damage_loses_only_touched_ensembles(tmp_path, k, start, length):
    ens = bytearray(_BASE[k])
    s = start % len(ens)
    ens[s:s + length] = bytes(len(ens[s:s + length]))
    path = tmp_path / "local.pd0"
    path.write_bytes(b"".join(_BASE[:k]) + bytes(ens) + b"".join(_BASE[k + 1:]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        ds = read_pd0(path)
    kept = set(ds.ensemble_number.values.tolist())
    assert set(range(1, 6)) - {k + 1} <= kept


# ---------------------------------------------------------------------------------------------
# the fast path of a regular file (one layout, back to back) against the general walk


def _assert_same_walk(a, b) -> None:
    for name in ("starts", "nbytes", "blk_ens", "blk_addr", "blk_id", "blk_len", "record_starts"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    assert a.anomalies == b.anomalies and a.n_7f79 == b.n_7f79


def _tails():
    other = encode_pd0_ensembles(make_ensembles(n=2, nc=7, seed=5, nav=False))
    aux = b"\x7f\x79" + (8).to_bytes(2, "little") + bytes(4)
    aux += (sum(aux) % 65536).to_bytes(2, "little")
    return [b"", _BASE[0][:37], _BASE[0][:5], b"\x7f", b"\x7f\x7f", bytes(50), other[0], other[0] + other[1][:-3],
            aux + other[1], b"junk" + other[0], _BASE[1]]


@settings(max_examples=150, deadline=None)
@given(tail=st.sampled_from(_tails()), extra=st.binary(max_size=40), reps=st.integers(1, 4),
       damage=st.one_of(st.none(), mutated()))
def test_regular_walk_equals_general_walk(tail, extra, reps, damage):
    """The regular-file fast path of walk_headers gives exactly the general walk: on regular
    runs followed by any tail (truncated ensembles, junk, 0x7F79 records, another
    configuration) and on damaged files (where it must fall back)."""
    from adcpkit.io.pd0.scan import walk_headers
    data = damage if damage is not None else _FILE * reps + tail + extra
    b = np.frombuffer(data, np.uint8)
    fast = walk_headers(b)
    if damage is None:  # the fast path is taken, over at least the regular part
        assert fast.n_regular >= 5 * reps
    _assert_same_walk(fast, walk_headers(b, regular=False))


@pytest.mark.parametrize("name", ["vmdas01_wh.ENX", "vmdas02_os.ENR", "winriver01.PD0", "RDI_7f79.000",
                                  "RDI_test01.000", "repeated"])
def test_regular_fast_path_reads_identically(tmp_path, monkeypatch, name):
    """read_pd0_profiles is identical (values, dtypes, attributes, report) with and without the
    regular-file fast path, on the real files and a regular file of the real ENX's ensembles
    repeated (the bench's file, smaller)."""
    import functools

    import adcpkit.io.pd0.read as pd0_read
    from adcpkit.io.pd0.scan import walk_headers
    if name == "repeated":
        src = shared("vmdas01_wh.ENX")
        raw = src.read_bytes()
        path = tmp_path / "repeated.ENX"
        path.write_bytes(raw[:scan_pd0(src).anomalies[0][0]] * 3)
    else:
        path = shared(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        fast, rep_fast = read_pd0_profiles(path, return_report=True)
        monkeypatch.setattr(pd0_read, "walk_headers", functools.partial(walk_headers, regular=False))
        slow, rep_slow = read_pd0_profiles(path, return_report=True)
    assert rep_fast == rep_slow and fast.keys() == slow.keys()
    for k in fast:
        xr.testing.assert_identical(fast[k], slow[k])
        for v in fast[k].variables:
            assert fast[k][v].dtype == slow[k][v].dtype, v


# ---------------------------------------------------------------------------------------------
# the real files


def test_vmdas01_enx():
    with pytest.warns(CruiseQualityWarning, match="1 truncated"):
        ds, rep = read_pd0(shared("vmdas01_wh.ENX"), return_report=True)
    assert ds.sizes == {"time": 3713, "depth_cell": 28, "beam": 4}
    assert rep.n_truncated == 1 and rep.n_bad_checksum == 0 and rep.n_ensembles == 3713
    a = ds.attrs
    assert (a["instrument_family"], a["firmware_version"], a["frequency"]) == ("Workhorse", "51.42", 300)
    assert (a["beam_angle"], a["beam_pattern"], a["orientation"]) == (20.0, "convex", "down")
    assert a["coordinate_system"] == "earth" and a["cell_size"] == 0.5
    assert a["source_program"] == "VmDas" and "bt_velocity" not in ds
    assert ds.ensemble_number.values[[0, -1]].tolist() == [1, 3713]
    for name in ("nav_lat_first", "nav_lat_last"):
        assert 48.0785 <= float(ds[name].min()) and float(ds[name].max()) <= 48.0810
    for name in ("nav_lon_first", "nav_lon_last"):
        assert -123.0446 <= float(ds[name].min()) and float(ds[name].max()) <= -123.0426
    assert np.all(ds.nav_pc_clock_offset.values == -7 * 3600.0)
    assert ds.nav_flags.values[0] == 1571
    # two clocks: Y2K (time) and the PC clock in the RTC field, about 70 s apart
    lag = (ds.rtc_time - ds.time).values.astype("timedelta64[ms]").astype(float) / 1e3
    assert np.all(np.abs(lag - 70) < 5)
    # UTC from the PC clock agrees with the fix times within a few seconds
    dt = (ds.time_utc - ds.nav_time_last).values.astype("timedelta64[ms]").astype(float) / 1e3
    assert np.all((dt >= -1) & (dt < 10))
    assert str(ds.time_utc.values[0])[:19] == "2020-08-19T13:57:06"
    span = (ds.time.values[-1] - ds.time.values[0]).astype("timedelta64[s]").astype(int)
    assert 61 * 60 < span < 63 * 60
    np.testing.assert_allclose(ds.velocity.values[0, 0], [0.205, 0.178, -0.126, -0.369], atol=1e-6)
    assert float(ds.heading[0]) == 234.05


def test_winriver01():
    ds = read_quiet(shared("winriver01.PD0"))
    assert ds.sizes == {"time": 262, "depth_cell": 132, "beam": 4}
    assert ds.attrs["coordinate_system"] == "ship" and ds.attrs["firmware_version"] == "51.40"
    assert ds.attrs["cell_size"] == 1.0 and ds.attrs["source_program"] == "WinRiver II"
    assert np.isfinite(ds.bt_range).mean() > 0.9
    assert np.isfinite(ds.gga_lat).sum() == 34
    np.testing.assert_allclose(ds.gga_lat.mean(), 44.92, atol=0.01)
    np.testing.assert_allclose(ds.gga_lon.mean(), -66.99, atol=0.01)
    assert set(np.unique(ds.gga_quality.values[np.isfinite(ds.gga_quality.values)])) <= {1.0, 2.0, 4.0, 5.0}
    span = (ds.time.values[-1] - ds.time.values[0]).astype("timedelta64[s]").astype(int)
    assert 5 * 60 < span < 6.5 * 60
    assert str(ds.time.values[0])[:10] == "2017-04-05"


def test_rdi_7f79():
    with pytest.warns(CruiseQualityWarning):
        ds, rep = read_pd0(shared("RDI_7f79.000"), return_report=True)
    assert ds.sizes == {"time": 60, "depth_cell": 32, "beam": 4}
    assert rep.n_7f79_records > 0 and ds.attrs["coordinate_system"] == "beam"
    assert ds.attrs["orientation"] == "up" and ds.attrs["frequency"] == 600
    np.testing.assert_allclose(ds.attrs["cell_size"], 1.7)


def test_rdi_test01():
    with pytest.warns(CruiseQualityWarning):
        ds, rep = read_pd0(shared("RDI_test01.000"), return_report=True)
    assert ds.sizes == {"time": 22, "depth_cell": 36, "beam": 4}
    assert rep.n_truncated == 1 and rep.anomalies[-1][1] == "truncated"
    assert ds.attrs["coordinate_system"] == "beam" and ds.attrs["orientation"] == "up"
    assert ds.attrs["cell_size"] == 0.5 and ds.attrs["frequency"] == 600


@pytest.mark.parametrize("name", ["vmdas01_wh.ENX", "winriver01.PD0", "RDI_test01.000"])
def test_real_file_round_trip(tmp_path, name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        ds = read_pd0(shared(name))
    back = read_quiet(write_pd0(tmp_path / name, ds))
    assert_same(ds[[v for v in ds.data_vars if not v.startswith(("gga_", "nmea_"))]], back)


def test_vmdas02_os_enr_one_series_and_earth_velocities():
    """The only real Ocean Surveyor ENR: one series of 690 pings although the bin-1 distance
    moves by 1 cm; beam -> earth (30 degrees convex, EA, per-ping heading, pitch, roll) agrees
    with the TRDI formulas written out in tests/_rdi_reference.py to float rounding (1e-9 m/s
    on velocities stored to 1 mm/s). The file's own heading, pitch and roll are 0 (VmDas takes
    the heading from NMEA), so the rotation is also checked with a varying heading and tilts."""
    from _rdi_reference import earth_from_beam_rdi

    from adcpkit.io.transform import earth_from_beam
    ds, rep = read_quiet(shared("vmdas02_os.ENR"), return_report=True)
    assert rep.clean and rep.n_profiles == 1
    assert ds.sizes == {"time": 690, "depth_cell": 80, "beam": 4}
    a = ds.attrs
    assert (a["instrument_family"], a["firmware_version"], a["frequency"]) == ("Ocean Surveyor", "23.17", 75)
    assert (a["beam_angle"], a["beam_pattern"], a["coordinate_system"]) == (30.0, "convex", "beam")
    assert (a["cell_size"], a["blank"], a["n_cells"]) == (5.0, 8.0, 80)
    assert sorted(np.unique(np.round(ds.bin1_distance.values, 2)).tolist()) == [13.69, 13.7, 13.71]
    assert set(ds.orientation.values.tolist()) == {"down"}
    assert np.isfinite(ds.bt_velocity.values).all(axis=1).mean() > 0.99
    rng = np.random.default_rng(0)
    moved = ds.assign(heading=("time", rng.uniform(0, 360, 690)),
                      pitch=("time", rng.normal(0, 2, 690)), roll=("time", rng.normal(0, 3, 690)))
    for src in (ds, moved):
        earth = earth_from_beam(src)
        for name in ("velocity", "bt_velocity"):
            ref = earth_from_beam_rdi(src[name].values, src["heading"].values, src["pitch"].values,
                                      src["roll"].values, 30.0, ea=a["heading_alignment"])
            got = earth[name].values.astype(float)
            np.testing.assert_array_equal(np.isnan(got), np.isnan(ref))
            np.testing.assert_allclose(got, ref, atol=1e-6, rtol=0, equal_nan=True, err_msg=name)
