"""Tests of adcpkit.io.winriver (read_winriver).

The real file winriver01.PD0 (../shared/data, see its SOURCES.md: ship coordinates, bottom track,
GGA in 34 ensembles, 44.92 N 66.99 W; its userdata.json sidecar belongs to another site) checks
clock, positions and signs; synthetic PD0 files from adcpkit.io.pd0.write check the ship-to-earth
rotation. Tests needing the real file skip with a reason when it is absent.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import xarray as xr
from _damage import BINARY_KINDS, damage_binary
from _shared_data import shared
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import adcpkit
from adcpkit.core.navigation import displacement_m
from adcpkit.exceptions import AdcpkitError, CruiseQualityWarning
from adcpkit.io.pd0 import write_pd0
from adcpkit.io.winriver import WinRiverError, read_winriver


@pytest.fixture(scope="module")
def winriver():
    return read_winriver(shared("winriver01.PD0"))


def test_real_file_positions_from_gga(winriver):
    ds = winriver
    assert ds.sizes["time"] == 262 and ds.sizes["depth_cell"] == 132
    assert ds.sizes["fix_time"] == 34
    assert np.all(np.abs(ds["fix_lat"].values - 44.92) < 0.01)
    assert np.all(np.abs(ds["fix_lon"].values + 66.99) < 0.01)
    assert np.all(np.isfinite(ds["lat"].values))  # held within 30 s of the first and last fix
    assert np.all(np.abs(ds["lat"].values - 44.92) < 0.01)
    assert np.all(np.abs(ds["lon"].values + 66.99) < 0.01)
    # the sidecar json says another site: it must not have been used
    side = json.loads(shared("winriver01.userdata.json").read_text())
    assert abs(ds["lat"].values[0] - side["latlon"][0]) > 1.0
    assert ds.attrs["instrument"] == "wh300" and ds.attrs["yearbase"] == 2017
    assert ds.attrs["instrument_coordinate_system"] == "ship"
    adcpkit.check_cruise(ds)


def test_real_file_clock_is_utc_from_gga(winriver):
    ds = winriver
    # the ADCP clock is local time (UTC-4 h) with a 25-s error; GGA sets it
    assert ds.attrs["clock_offset_s"] == pytest.approx(4 * 3600 + 25.9, abs=1.0)
    t = ds["time"].values
    assert np.datetime64("2017-04-05T12:09") <= t[0] < np.datetime64("2017-04-05T12:10")
    assert (t[-1] - t[0]) / np.timedelta64(1, "s") == pytest.approx(5.7 * 60, abs=15)
    # each fix precedes (or coincides with) the ensemble it came with by less than 1.5 s
    fix_t = ds["fix_time"].values
    lag = [(t[np.searchsorted(t, f)] - f) / np.timedelta64(1, "s") for f in fix_t if f <= t[-1]]
    assert np.median(np.abs(lag)) < 1.5
    assert np.all(ds["time_start"].values < t)


def test_real_file_bottom_track_is_boat_over_ground(winriver):
    """BT (sign flipped from RDI) integrates to the GPS displacement, within the compass's
    magnetic declination (the file's heading is a magnetic compass with EB = 0)."""
    ds = winriver
    t = ds["time"].values
    ft, flon, flat = ds["fix_time"].values, ds["fix_lon"].values, ds["fix_lat"].values
    dx, dy = displacement_m(flon[0], flat[0], flon[-1], flat[-1])
    gps = complex(dx, dy)
    sel = (t > ft[0]) & (t <= ft[-1])
    dt = ((t - ds["time_start"].values) / np.timedelta64(1, "s"))[sel]
    bt = np.nan_to_num(ds["bt_u"].values[sel] + 1j * ds["bt_v"].values[sel])
    disp = np.sum(bt * dt) / np.mean(np.isfinite(ds["bt_u"].values[sel]))
    ratio = disp / gps
    assert 0.85 < abs(ratio) < 1.15
    angle = np.rad2deg(np.angle(ratio))
    assert abs(angle) < 30  # the local declination is about -17 degrees
    # the magnetic declination brings BT onto the GPS track
    decl = read_winriver(shared("winriver01.PD0"), declination=-17.0)
    bt2 = np.nan_to_num(decl["bt_u"].values[sel] + 1j * decl["bt_v"].values[sel])
    disp2 = np.sum(bt2 * dt) / np.mean(np.isfinite(decl["bt_u"].values[sel]))
    assert abs(np.rad2deg(np.angle(disp2 / gps))) < abs(angle)
    assert 30 < np.nanmedian(ds["bt_depth"].values) < 90  # ranges of 30-60 m in the file
    with pytest.raises(WinRiverError):
        read_winriver(shared("winriver01.PD0"), heading_source="hdt")


def _ship_file(path, heading):
    n, nc = 5, 4
    vel = np.zeros((n, nc, 4))
    vel[..., 1] = 1.0  # water moving forward relative to the boat... in ship coordinates
    bt = np.zeros((n, 4))
    bt[:, 1] = -2.0  # the bottom moves aft: the boat goes forward at 2 m/s
    t = np.datetime64("2021-06-01T10:00:00", "ns") + (np.arange(n) * 10**9).astype("timedelta64[ns]")
    ds = xr.Dataset(
        {"velocity": (("time", "depth_cell", "beam"), vel),
         "heading": ("time", np.full(n, heading)),
         "bt_velocity": (("time", "beam"), bt),
         "bt_range": (("time", "beam"), np.full((n, 4), 12.0)),
         "transducer_depth": ("time", np.full(n, 0.5))},
        coords={"time": t})
    ds.attrs = {"coordinate_system": "ship", "cell_size": 0.5, "bin1_distance": 1.0}
    write_pd0(path, ds)


def test_ship_coordinates_rotate_with_heading(tmp_path):
    path = tmp_path / "ship.PD0"
    _ship_file(path, 90.0)
    # no GGA: a survey without positions, with warnings (clock taken as UTC, no positions)
    with pytest.warns(CruiseQualityWarning) as rec:
        cruise = read_winriver(path)
    text = " ".join(str(w.message) for w in rec)
    assert "clock" in text and "no positions" in text
    assert np.isnan(cruise["lon"].values).all() and cruise.attrs["position_source"] == "none"
    from adcpkit.io.assemble import rotate_to_earth
    from adcpkit.io.pd0 import read_pd0

    raw = read_pd0(path)
    earth, how = rotate_to_earth(raw, raw["heading"].values, None, True)
    v = earth["velocity"].values
    np.testing.assert_allclose(v[..., 0], 1.0, atol=1e-9)  # forward = east at heading 90
    np.testing.assert_allclose(v[..., 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(earth["bt_velocity"].values[:, 0], -2.0, atol=1e-9)
    assert "heading + 0" in how
    earth2, _ = rotate_to_earth(raw, raw["heading"].values, 90.0, True)
    np.testing.assert_allclose(earth2["velocity"].values[..., 1], -1.0, atol=1e-9)  # heading 180


def test_raw_nmea_blocks_agree_with_binary_gga():
    """winriver01.PD0 carries each GGA twice: in the binary 0x2022 block and as text in the raw
    0x2101 block. The two agree to the text's resolution (1e-6 minute = 1.7e-8 degree; time
    exactly; quality, satellites; HDOP and altitude to their printed 0.1)."""
    from adcpkit.io.pd0 import read_pd0
    raw = read_pd0(shared("winriver01.PD0"))
    ok = np.isfinite(raw.gga_lat.values)
    np.testing.assert_array_equal(ok, np.isfinite(raw.nmea_gga_lat.values))
    assert ok.sum() == 34
    for k, tol in (("lat", 2e-8), ("lon", 2e-8), ("quality", 0), ("n_satellites", 0),
                   ("hdop", 0.05 + 1e-6), ("altitude", 0.05 + 1e-6)):
        np.testing.assert_allclose(raw["nmea_gga_" + k].values[ok], raw["gga_" + k].values[ok],
                                   atol=tol, rtol=0, err_msg=k)
    np.testing.assert_array_equal(raw.nmea_gga_time.values[ok], raw.gga_time.values[ok])


def test_file_with_only_raw_nmea_blocks_has_positions(tmp_path, winriver):
    """The same file with its binary 0x2022 blocks renamed to an unknown ID (skipped by the
    reader): the positions come from the raw text blocks and equal those of the original read
    to the text's resolution."""
    from adcpkit.io.pd0.scan import walk_headers
    data = bytearray(shared("winriver01.PD0").read_bytes())
    w = walk_headers(np.frombuffer(bytes(data), np.uint8))
    touched = set()
    for addr, e in zip(w.blk_addr[w.blk_id == 0x2022], w.blk_ens[w.blk_id == 0x2022]):
        data[addr:addr + 2] = (0x2F22).to_bytes(2, "little")
        touched.add(int(e))
    for e in touched:
        s0, nb = int(w.starts[e]), int(w.nbytes[e])
        data[s0 + nb:s0 + nb + 2] = (sum(data[s0:s0 + nb]) % 65536).to_bytes(2, "little")
    path = tmp_path / "raw_only.PD0"
    path.write_bytes(bytes(data))
    from adcpkit.io.pd0 import read_pd0
    assert "gga_lat" not in read_pd0(path)
    back = read_winriver(path)
    assert "raw text blocks" in back.attrs["nmea_source"]
    assert back.sizes["fix_time"] == winriver.sizes["fix_time"] == 34
    np.testing.assert_allclose(back["lat"].values, winriver["lat"].values, atol=2e-8, equal_nan=True)
    np.testing.assert_allclose(back["lon"].values, winriver["lon"].values, atol=2e-8, equal_nan=True)
    np.testing.assert_array_equal(back["time"].values, winriver["time"].values)


@pytest.fixture(scope="module")
def winriver_head():
    """The first 40 ensembles of winriver01.PD0 (binary and raw NMEA blocks in 6 of them)."""
    from adcpkit.io.pd0.scan import walk_headers
    data = shared("winriver01.PD0").read_bytes()
    w = walk_headers(np.frombuffer(data, np.uint8))
    return data[:int(w.starts[40])]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ops=st.lists(st.tuples(st.sampled_from(BINARY_KINDS), st.integers(0, 1000), st.integers(0, 255)),
                    max_size=6))
def test_fuzz_damaged_winriver_file(tmp_path, winriver_head, ops):
    """A damaged WinRiver file (bytes flipped, zeroed, inserted, deleted, duplicated, cut):
    read_winriver returns a checked survey or raises one of adcpkit's documented ValueError
    subclasses, never anything else (40 examples here; benchmarks/bench_nmea.py --readers
    runs thousands)."""
    path = tmp_path / "x.PD0"
    path.write_bytes(damage_binary(winriver_head, [(k, f / 1000, a) for k, f, a in ops]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ds = read_winriver(path)
        except AdcpkitError:
            return
        adcpkit.check_cruise(ds)
    assert ds.sizes["time"] <= 40


# ---------------------------------------------------------------------------------------------
# adaptive cells (issue 18 §4): synthetic RiverPro and StreamPro surveys, tests/_river.py


@pytest.fixture(scope="module", params=[("riverpro", 3, 2.0), ("streampro", 5, 1.0)], ids=["riverpro", "streampro"])
def river(request, tmp_path_factory):
    """A synthetic adaptive-cell survey written with adcpkit's PD0 writer, read back."""
    from _river import write_river_survey

    family, crossings, seconds = request.param
    path = tmp_path_factory.mktemp("river") / f"{family}.PD0"
    truth = write_river_survey(path, family=family, n_crossings=crossings, ensemble_seconds=seconds, seed=1)
    return truth, read_winriver(path)


def test_adaptive_cells_read_as_recorded(river):
    """The cells change from ensemble to ensemble (several sizes and counts): ``depth`` is each
    ensemble's cell centres on (time, depth_cell), NaN beyond its last cell, exactly the
    transducer depth plus the fixed leader's bin-1 distance and cell size (nothing re-binned),
    and the velocities are NaN where there is no cell."""
    from adcpkit.io.pd0 import read_pd0

    truth, ds = river
    raw = read_pd0(truth["path"])
    assert len(truth["cell_sizes"]) >= 2 and len(truth["cell_counts"]) >= 3
    assert ds["depth"].dims == ("time", "depth_cell")
    assert ds.attrs["cell_geometry"].startswith("per ensemble (adaptive")
    td = ds.attrs["transducer_depth_m"]
    n = raw["n_cells_used"].values
    j = np.arange(ds.sizes["depth_cell"])
    expect = td + raw["bin1_distance"].values[:, None] + raw["cell_size"].values[:, None] * j[None, :]
    expect[j[None, :] >= n[:, None]] = np.nan
    np.testing.assert_allclose(ds["depth"].values, expect, atol=1e-9, equal_nan=True)
    assert np.isnan(ds["u"].values[~np.isfinite(expect)]).all()
    assert np.isfinite(ds["u"].values).sum() > 0.5 * np.isfinite(expect).sum()
    adcpkit.check_cruise(ds)


def test_adaptive_side_lobe_cut_uses_each_ensembles_cells(river):
    """mask_below_bottom cuts, in each ensemble, the cells whose far edge reaches below the
    shallowest beam's range times cos(beam angle), from that ensemble's own cells."""
    from adcpkit.io.pd0 import read_pd0

    truth, ds = river
    raw = read_pd0(truth["path"])
    cut = raw["bt_range"].min("beam").values * np.cos(np.deg2rad(raw.attrs["beam_angle"]))
    reach = raw["distance"].values + 0.5 * raw["cell_size"].values[:, None]
    below = reach > cut[:, None]
    assert below.any() and (~below & np.isfinite(reach)).any()
    assert np.isnan(ds["u"].values[below]).all()
    unmasked = read_winriver(truth["path"], mask_below_bottom=False)
    assert np.isfinite(unmasked["u"].values[below]).any()


def test_adaptive_river_file_calibrates(river):
    """read_winriver → calibrate(ds, bottomtrack=dict(min_speed=0.3, min_ensembles=10)) gives
    Table 3 and recovers the survey's bottom-track A and φ: within 3 of the fit's SEs (white GPS
    noise of 0.1 m per fix, so the fit's SEs are honest; 3 SE fail in 0.3 % of seeds). The
    instrument name carries the river family, whose BT depth range admits the river's depths."""
    from adcpkit.report.tables import table3

    truth, ds = river
    assert ds.attrs["instrument"] in ("rp1200", "sp2400")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adcpkit.exceptions.AdcpkitWarning)
        res = adcpkit.calibrate(ds, bottomtrack=dict(min_speed=0.3, min_ensembles=10))
    t3 = table3(res.bottomtrack)
    assert len(t3) >= 2 and np.isfinite(t3.iloc[:, 4:8].to_numpy(float)).all()
    assert abs(res.amplitude - truth["amplitude_bt"]) < 3 * res.amplitude_se
    assert abs(res.phase_deg - truth["phase_deg"]) < 3 * res.phase_se_deg
    assert res.phase_se_deg < 0.5 and res.amplitude_se < 0.01
    assert res.watertrack is None  # no water-track events in a river crossing: said in a note
    assert any("water track" in note for note in res.notes)


REAL_PD0 = ("winriver01.PD0", "vmdas01_wh.ENX", "vmdas02_os.ENR", "RDI_7f79.000", "RDI_test01.000")


@pytest.mark.parametrize("name", REAL_PD0)
def test_every_real_file_reads_or_refuses_clearly(name):
    """Every real instrument file of ../shared/data through read_winriver and read_vmdas, then
    calibrate(ds, bottomtrack=dict(min_speed=0.3, min_ensembles=10)): a cruise and a Table 3
    where the file has bottom track and positions (winriver01.PD0), otherwise one of adcpkit's
    documented errors naming why (moored up-looking instruments are no shipboard ADCP; no
    positions, no bottom track, no water-track event) — never another exception."""
    from adcpkit.io.vmdas import read_vmdas
    from adcpkit.report.tables import table3

    path = shared(name)
    outcomes = {}
    for reader in (read_winriver, read_vmdas):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", adcpkit.exceptions.AdcpkitWarning)
            try:
                ds = reader(path)
            except AdcpkitError as err:
                outcomes[reader.__name__] = f"refused: {err}"
                continue
            adcpkit.check_cruise(ds)
            try:
                res = adcpkit.calibrate(ds, bottomtrack=dict(min_speed=0.3, min_ensembles=10))
            except AdcpkitError as err:
                outcomes[reader.__name__] = f"no calibration: {err}"
                continue
        t3 = table3(res.bottomtrack) if res.bottomtrack is not None else None
        outcomes[reader.__name__] = f"Table 3 with {0 if t3 is None else len(t3)} rows"
    if name == "winriver01.PD0":
        assert outcomes["read_winriver"].startswith("Table 3") and "0 rows" not in outcomes["read_winriver"]
    if name.startswith("RDI_"):  # moored, up-looking
        assert all("up-looking" in v for v in outcomes.values()), outcomes
    for v in outcomes.values():
        assert v.startswith("Table 3") or (v.startswith(("refused", "no calibration")) and len(v) > 40), outcomes
