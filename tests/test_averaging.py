"""Re-averaging of ensembles to 5 min (method notes §5.9, pitfall 15)."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import adcpkit
from adcpkit.core.averaging import average_ensembles, ensemble_groups


def _tiny_cruise(lengths, *, headings=None, gap_after=None):
    """A hand-made cruise with ensembles of the given lengths (s), 3 bins, yearbase 2000."""
    lengths = np.asarray(lengths, float)
    ends = np.cumsum(lengths)
    starts = ends - lengths
    if gap_after is not None:  # shift everything after ensemble `gap_after` by 600 s
        ends[gap_after + 1:] += 600.0
        starts[gap_after + 1:] += 600.0
    t0 = np.datetime64("2000-03-01T00:00:00", "ns")
    to_t = lambda s: t0 + (s * 1e9).astype("int64").astype("timedelta64[ns]")
    n = lengths.size
    u = np.arange(n * 3, dtype=float).reshape(n, 3)
    ds = xr.Dataset(
        {
            "time_start": ("time", to_t(starts)),
            "depth": ("depth_cell", [10.0, 20.0, 30.0]),
            "u": (("time", "depth_cell"), u.astype(np.float32)),
            "v": (("time", "depth_cell"), (-u).astype(np.float32)),
            "pg": (("time", "depth_cell"), np.full((n, 3), 100, np.int8)),
            "heading": ("time", np.full(n, 10.0) if headings is None else np.asarray(headings, float)),
            "heading_correction_source": ("time", np.zeros(n, np.int8)),
            "lon": ("time", np.linspace(0, 1, n)),
            "lat": ("time", np.linspace(0, 0.5, n)),
            "lon_start": ("time", np.linspace(0, 1, n) - 0.01),
            "lat_start": ("time", np.linspace(0, 0.5, n) - 0.01),
        },
        coords={"time": to_t(ends), "depth_cell": [1, 2, 3]},
        attrs={"yearbase": 2000, "ensemble_seconds": 60.0, "history": "made by hand"},
    )
    return ds


def test_weighted_nan_aware_circular_and_flags():
    """Length weights, NaN-aware means, circular heading across north, worst source flag,
    boundary times and positions, all checked by hand on a 2-block cruise."""
    ds = _tiny_cruise([100, 200, 300], headings=[350.0, 20.0, 90.0])
    u = ds["u"].values.copy()
    u[1, 2] = np.nan
    src = np.array([0, 2, 0], np.int8)
    ds = ds.assign(u=(ds["u"].dims, u), heading_correction_source=("time", src))
    out = average_ensembles(ds, 300)
    assert out.sizes["time"] == 2
    np.testing.assert_allclose(out["u"].values[0, :2], (100 * u[0, :2] + 200 * u[1, :2]) / 300, rtol=1e-6)
    assert out["u"].values[0, 2] == u[0, 2]            # NaN-aware: only the first member
    # circular mean of 350 (w 100) and 20 (w 200): about 10, not 185
    h = np.rad2deg(np.arctan2(100 * np.sin(np.deg2rad(350)) + 200 * np.sin(np.deg2rad(20)),
                              100 * np.cos(np.deg2rad(350)) + 200 * np.cos(np.deg2rad(20))))
    assert out["heading"].values[0] == pytest.approx(h % 360)
    assert 5 < out["heading"].values[0] < 15
    assert out["heading_correction_source"].values.tolist() == [2, 0]
    assert out["time"].values[0] == ds["time"].values[1]
    assert out["time_start"].values[0] == ds["time_start"].values[0]
    assert out["lon"].values[0] == ds["lon"].values[1]
    assert out["lon_start"].values[0] == ds["lon_start"].values[0]
    # the 300-s ensemble is kept bit for bit
    for name in ("u", "v", "heading", "lon", "lat", "pg"):
        np.testing.assert_array_equal(out[name].values[1], ds[name].values[2])
    assert out.attrs["ensemble_seconds"] == 300.0
    assert "average_ensembles" in out.attrs["history"].splitlines()[-1]
    assert out.attrs["history"].startswith("made by hand")


def test_groups_respect_gaps_and_long_ensembles():
    """Runs of short ensembles break at a time gap and at a long ensemble; a run of 7 one-
    minute ensembles gives a 5-min block and a 2-min remainder."""
    ds = _tiny_cruise([60] * 7 + [300] + [60] * 3, gap_after=8)
    g = ensemble_groups(ds, 300)
    assert g.tolist() == [0, 0, 0, 0, 0, 1, 1, 2, 3, 4, 4]
    out = average_ensembles(ds, 300)
    lengths = ((out["time"] - out["time_start"]).values / 1e9).astype(float)
    assert lengths.tolist() == [300.0, 120.0, 300.0, 60.0, 120.0]


def test_input_not_mutated_and_long_ensembles_untouched():
    """The p10 sample: averaging changes only the 1-min bottom-track-run ensembles."""
    ds = adcpkit.open_sample("p10")
    before = ds.copy(deep=True)
    out = average_ensembles(ds, 300)
    xr.testing.assert_identical(ds, before)
    length = (ds["time"] - ds["time_start"]).values / 1e9
    long_ = length.astype(float) >= 299
    kept = np.isin(out["time"].values, ds["time"].values[long_])
    assert kept.sum() == long_.sum()
    sel = ds.isel(time=np.flatnonzero(long_))
    np.testing.assert_array_equal(out["u"].values[kept], sel["u"].values)
    np.testing.assert_array_equal(out["heading_attitude"].values[kept], sel["heading_attitude"].values)
    assert out.sizes["time"] < ds.sizes["time"]
    assert out.sizes["attitude_time"] == ds.sizes["attitude_time"]
    np.testing.assert_allclose(out["dday"].values,
                               adcpkit.core.schema.with_dday(out)["dday"].values)


def test_one_minute_average_equals_five_minute_means():
    """1-min ensembles averaged to 5 min equal the directly simulated 5-min ensembles within the
    ADCP noise. Both cruises share the kinematics, gyro and ocean; the ADCP noise differs: the
    per-bin 5-min noise is 0.30 m/s/sqrt(300/1.3) = 0.020 m/s per component, so the difference
    of two independent realisations has rms 0.028 m/s; we allow 0.04 for the rms and 0.004 for
    the mean (bias) over ~300 x 25 values. Headings are means of the same gyro samples
    (equal-weight 60-s circular means average to the 300-s mean within 1e-3 degree). With GPS
    noise off, positions and times match exactly."""
    kw = dict(duration_days=1.0, bt_runs=(), gps_sigma_m=0.0, attitude_online_dday=None)
    fine, _ = adcpkit.simulate.cruise("p10", seed=5, ensemble_seconds=60.0, **kw)
    coarse, _ = adcpkit.simulate.cruise("p10", seed=5, ensemble_seconds=300.0, **kw)
    out = average_ensembles(fine, 300)
    np.testing.assert_array_equal(out["time"].values, coarse["time"].values)
    np.testing.assert_array_equal(out["time_start"].values, coarse["time_start"].values)
    np.testing.assert_allclose(out["lat"].values, coarse["lat"].values, atol=1e-9)
    np.testing.assert_allclose(out["lon_start"].values, coarse["lon_start"].values, atol=1e-9)
    dh = ((out["heading"] - coarse["heading"] + 180) % 360 - 180).values
    assert np.abs(dh).max() < 1e-3
    d = (out["u"] - coarse["u"]).values[:, :25]
    d = d[np.isfinite(d)]
    assert np.sqrt(np.mean(d ** 2)) < 0.04
    assert abs(np.mean(d)) < 0.004


def test_bad_target_length():
    with pytest.raises(ValueError, match="seconds"):
        average_ensembles(_tiny_cruise([60, 60]), 0)


def test_cells_per_ensemble_never_mixed():
    """With ``depth`` on (time, depth_cell), ensembles whose cells differ are never averaged
    together (bin k of a block is one cell at one depth), and the block keeps its cells."""
    ds = _tiny_cruise([60.0] * 10)
    depth = np.tile([10.0, 20.0, 30.0], (10, 1))
    depth[5:] = [12.0, 24.0, np.nan]  # the instrument changed its cells after 5 minutes
    u = ds["u"].values.copy()
    u[5:, 2] = np.nan
    ds = ds.assign(depth=(("time", "depth_cell"), depth), u=(ds["u"].dims, u))
    out = average_ensembles(ds, 300.0)
    assert out.sizes["time"] == 2
    np.testing.assert_array_equal(out["depth"].values, depth[[4, 9]])
    np.testing.assert_allclose(out["u"].values[0], ds["u"].values[:5].mean(axis=0))
    # the same lengths with the change in the middle of a 5-min block: split there
    depth2 = np.tile([10.0, 20.0, 30.0], (10, 1))
    depth2[7:] = [12.0, 24.0, 36.0]
    out2 = average_ensembles(_tiny_cruise([60.0] * 10).assign(depth=(("time", "depth_cell"), depth2)), 300.0)
    assert out2.sizes["time"] == 3
    np.testing.assert_array_equal(out2["depth"].values, depth2[[4, 6, 9]])


def test_velocity_missing_in_one_part_is_missing_in_both():
    """An ensemble whose u is NaN but whose v is not (a half-missing velocity) is left out of
    both the u and the v mean of its block: the two components average the same ensembles."""
    ds = _tiny_cruise([60.0] * 5)
    u = ds["u"].values.copy()
    u[2, 1] = np.nan
    out = average_ensembles(ds.assign(u=(ds["u"].dims, u)), 300.0)
    keep = [0, 1, 3, 4]
    np.testing.assert_allclose(out["u"].values[0, 1], ds["u"].values[keep, 1].mean())
    np.testing.assert_allclose(out["v"].values[0, 1], ds["v"].values[keep, 1].mean())
