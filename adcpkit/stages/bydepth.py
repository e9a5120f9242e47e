"""Scale factor and misalignment by depth: a water-track calibration per layer of bins.

A depends on depth when the sound speed at the transducer is wrong only partly, when the
beams are biased near the end of their range, or when bins are mapped to the wrong depths.
CODAS has this as "work in progress" (``plot_amp_refbins.py``, ``wt_cal_refbins.txt``).

Entry point: :func:`calibrate_by_depth` returns an :class:`xarray.Dataset` on ``depth`` (layer
centre, m) with ``amplitude``, ``amplitude_se``, ``phase_deg``, ``phase_se_deg`` and
``n_points``, and the test of "A and φ constant with depth" in its attributes.

Method
------
1. The reference-layer water-track calibration (:func:`adcpkit.stages.watertrack.watertrack_calibration`,
   same parameters) finds the events, their GPS jumps ``ΔU_GPS`` and the edited set.
2. For each layer (``bins_per_layer`` consecutive bins, 1-based, by default from bin 1 down to
   the last bin with percent good ≥ ``pg_min`` in half of the ensembles) the layer's ship
   velocity relative to the water ``U_R,layer`` replaces the reference layer's, with the same
   windows and set means: ``z_i(layer) = ΔU_GPS,i / ΔU_R,layer,i``. The same edited events are
   used (a layer missing in a set drops that event from the layer only).
3. Per layer: mean amplitude and phase (degrees counter-clockwise) of the edited events and
   their SEs ``s/√N``.

Constant-with-depth test. The layer SEs above contain the GPS noise of each event, which is
the same for every layer (one ``ΔU_GPS`` per event), so comparing layers with them would be far
too lenient. The test works per event instead, where that common part cancels: for each edited
event with every "test layer" present (layers holding at least ``test_fraction`` of the edited
events), the slope of ``A_i(z)/mean_z A_i(z)`` and of ``φ_i(z)`` against depth is fitted by least
squares; the reported slope is a robust (Huber, :func:`huber_location`) mean over events and
its SE the sandwich standard error (events are independent). The robust mean matters: an event
across which the ocean shear changes (a station arrival, where the after set is in a different
water column) carries a velocity jump linear in depth — exactly a slope — that the GPS does
not see; a plain mean lets those events dominate the SE.

``chi2_*`` is Hotelling's T² ``mᵀ(C/N)⁻¹m`` of the per-event deviations from each event's
depth mean (m their mean over events, C their sample covariance, last layer dropped; χ² on
k = L − 1 degrees of freedom for many events), with its exact p-value from
``T²·(N − k)/(k·(N − 1)) ~ F(k, N − k)``: small p means "not constant". It needs more events
than layers, and it is not robust: shear-change events count fully.

The slopes are per 100 m: ``amplitude_slope_per_100m`` is relative (0.003 = 0.3 % per 100 m,
the simulator's ``amplitude_slope_per_100m`` truth), ``phase_slope_deg_per_100m`` in degrees.

Per-ensemble cells (``depth`` on (time, depth_cell), adaptive river files): a layer of bins is
the depth range of those bins in the cruise's nominal cells
(:func:`adcpkit.core.reflayer.nominal_depth`), and each ensemble contributes the cells whose
centres lie in it (:func:`adcpkit.core.reflayer.layer_mask`).

Limits: vertical shear that changes between the before and after sets of an event (a front, a
new station) enters deep layers as a velocity jump the GPS does not see; it adds scatter, not
bias, when such changes are random. Layers near the end of the range have fewer pings (larger
SE) and layers below the side-lobe depth are empty.
"""

from __future__ import annotations

import warnings

import numpy as np
import xarray as xr

from adcpkit.core.averaging import average_ensembles
from adcpkit.core.missing import complex_from_uv, complex_valid
from adcpkit.core.reflayer import nominal_depth, reference_layer
from adcpkit.core.schema import CONVENTIONS
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.stages.watertrack import watertrack_calibration
from adcpkit.stages.watertrack.estimators import huber_location

__all__ = ["calibrate_by_depth", "default_layers", "huber_location"]


def default_layers(cruise: xr.Dataset, *, bins_per_layer: int = 4, pg_min: float = 30.0,
                   min_fraction: float = 0.5) -> list[tuple[int, int]]:
    """Consecutive layers of `bins_per_layer` bins (1-based, inclusive) from bin 1 down to the
    last bin with percent good ≥ `pg_min` (and a velocity) in at least `min_fraction` of the
    ensembles.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset.
    bins_per_layer : int, keyword-only
        Bins per layer (default 4).
    pg_min : float, keyword-only
        Percent-good threshold, percent (default 30).
    min_fraction : float, keyword-only
        Share of ensembles a bin must be good in (default 0.5).
    """
    good = complex_valid(complex_from_uv(cruise["u"].values, cruise["v"].values))
    if "pg" in cruise:
        good &= cruise["pg"].values >= pg_min
    frac = good.mean(axis=0)
    ok = np.flatnonzero(frac >= min_fraction)
    if ok.size == 0:
        raise InsufficientDataError(f"no bin has percent good >= {pg_min:g} in {min_fraction:.0%} of the ensembles")
    last = int(ok[-1]) + 1
    n = int(bins_per_layer)
    return [(b, b + n - 1) for b in range(1, last - n + 2, n)]


def _set_mean(UR, length, idx, a, b):
    """Length-weighted mean of U_R over window indices a..b of each event (NaN unless all valid)."""
    sel = idx[:, a:b + 1]
    u, w = UR[sel], length[sel]
    full = np.isfinite(u).all(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.nansum(np.where(np.isfinite(u), u * w, 0), axis=1) / w.sum(axis=1)
    return np.where(full, m, np.nan)


def _hotelling(dev: np.ndarray):
    """Hotelling T² = m'(C/N)^-1 m of per-event deviations (N, L), last column dropped, and its
    exact p-value: T²·(N − k)/(k·(N − 1)) ~ F(k, N − k) (χ²(k) only for large N)."""
    d = dev[:, :-1]
    n, k = d.shape
    if n <= k + 1 or k < 1:
        return float("nan"), k, float("nan")
    m = d.mean(axis=0)
    C = np.cov(d, rowvar=False).reshape(k, k) / n
    t2 = float(m @ np.linalg.pinv(C) @ m)
    from scipy.special import fdtrc  # scipy.stats.f.sf's own function: no scipy.stats import

    return t2, k, float(fdtrc(k, n - k, t2 * (n - k) / (k * (n - 1))))


def calibrate_by_depth(cruise: xr.Dataset, *, layers: list[tuple[int, int]] | None = None,
                       bins_per_layer: int = 4, reference_bins: tuple[int, int] = (5, 20),
                       pg_min: float = 30.0, average_seconds: float | None = 300.0,
                       min_points: int = 5, test_fraction: float = 0.8,
                       **watertrack_params) -> xr.Dataset:
    """Water-track A and φ per depth layer, and a test of "constant with depth" (module docstring).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset, heading-corrected as for the water track
        (:func:`adcpkit.core.rotation.rotate` with the heading correction); not modified.
    layers : list of (int, int), keyword-only
        Layers as 1-based inclusive bin ranges (default :func:`default_layers`).
    bins_per_layer : int, keyword-only
        Bins per default layer (default 4).
    reference_bins : (int, int), keyword-only
        The reference layer of the event search and editing, 1-based bins (default 5–20).
    pg_min : float, keyword-only
        Percent-good threshold, percent (default 30), for the reference layer and every layer.
    average_seconds : float or None, keyword-only
        Average shorter ensembles to this length first, s (default 300).
    min_points : int, keyword-only
        A layer with fewer edited events than this gets NaN estimates (default 5).
    test_fraction : float, keyword-only
        Layers with at least this share of the edited events enter the constancy test
        (default 0.8).
    **watertrack_params
        Event search and editing options of :func:`adcpkit.stages.watertrack.watertrack_calibration`
        (``n_refs``, ``clip_var``, ...), as in the reference-layer calibration.

    Returns
    -------
    xarray.Dataset
        On ``depth`` (layer centre, m): ``amplitude``, ``amplitude_se`` (1), ``phase_deg``,
        ``phase_se_deg`` (degrees counter-clockwise), ``n_points``, ``first_bin``, ``last_bin``,
        ``depth_top``, ``depth_bottom`` (m), ``in_test``. Attributes: ``reference_depth_top``,
        ``reference_depth_bottom`` (m), ``amplitude_slope_per_100m`` and ``_se`` (relative),
        ``phase_slope_deg_per_100m`` and ``_se``, ``chi2_amplitude``, ``chi2_phase``,
        ``chi2_dof``, ``p_amplitude``, ``p_phase``, ``n_events_test``, ``n_events``.

    Raises
    ------
    InsufficientDataError
        When the reference-layer water track finds no events.
    """
    ens = average_ensembles(cruise, average_seconds) if average_seconds is not None else cruise
    wt = watertrack_calibration(ens, average_seconds=None, reference_bins=tuple(reference_bins),
                                pg_min=pg_min, **watertrack_params)
    ev = wt.events.isel(event=np.flatnonzero(wt.events["edited"].values))
    if ev.sizes["event"] < 2:
        raise InsufficientDataError(f"the reference-layer water track kept {ev.sizes['event']} point(s); "
                                    "a calibration by depth needs at least 2")
    layers = default_layers(ens, bins_per_layer=bins_per_layer, pg_min=pg_min) if layers is None else [
        (int(a), int(b)) for a, b in layers]
    if not layers:
        raise InsufficientDataError("no depth layers: fewer good bins than bins_per_layer")
    n = int(wt.parameters["n_refs"])
    l0, l1, r0, r1 = (int(x) for x in np.asarray(wt.parameters["i_ref"]))
    idx = ev["i_start"].values[:, None] + np.arange(n)
    t_ns = ens["time"].values.astype("datetime64[ns]").astype("int64")
    length = (t_ns - ens["time_start"].values.astype("datetime64[ns]").astype("int64")) / 1e9
    dU_G = ev["du_gps"].values + 1j * ev["dv_gps"].values
    prior = float(wt.parameters.get("phase_prior_deg", 0.0))
    depth = nominal_depth(ens)  # per-ensemble cells: each layer is the depth range of its bins
    L, E = len(layers), ev.sizes["event"]
    amp = np.full((E, L), np.nan)
    ph = np.full((E, L), np.nan)
    for j, (a, b) in enumerate(layers):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CalibrationQualityWarning)
            try:
                ref = reference_layer(ens, bins=(a, b), pg_min=pg_min)
            except InsufficientDataError:
                continue
        UR = ref["u_ship_water"].values + 1j * ref["v_ship_water"].values
        dU_R = _set_mean(UR, length, idx, r0, r1) - _set_mean(UR, length, idx, l0, l1)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = dU_G / dU_R
        amp[:, j] = np.abs(z)
        ph[:, j] = prior + (np.rad2deg(np.angle(z * np.exp(-1j * np.deg2rad(prior)))))
    npts = np.isfinite(amp).sum(axis=0)
    usable = npts >= max(int(min_points), 2)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        a_mean = np.where(usable, np.nanmean(amp, axis=0), np.nan)
        a_se = np.where(usable, np.nanstd(amp, axis=0, ddof=1) / np.sqrt(npts), np.nan)
        p_mean = np.where(usable, np.nanmean(ph, axis=0), np.nan)
        p_se = np.where(usable, np.nanstd(ph, axis=0, ddof=1) / np.sqrt(npts), np.nan)
    in_test = usable & (npts >= test_fraction * E)
    zc = np.array([0.5 * (depth[a - 1] + depth[b - 1]) for a, b in layers])
    test = dict(amplitude_slope_per_100m=np.nan, amplitude_slope_per_100m_se=np.nan,
                phase_slope_deg_per_100m=np.nan, phase_slope_deg_per_100m_se=np.nan,
                chi2_amplitude=np.nan, chi2_phase=np.nan, chi2_dof=0, p_amplitude=np.nan,
                p_phase=np.nan, n_events_test=0)
    cols = np.flatnonzero(in_test)
    ev_slope_a = np.full(E, np.nan)
    ev_slope_p = np.full(E, np.nan)
    if cols.size >= 2:
        complete = np.isfinite(amp[:, cols]).all(axis=1)
        A_rel = amp[complete][:, cols]
        A_rel = A_rel / A_rel.mean(axis=1, keepdims=True)
        P = ph[complete][:, cols]
        zz = (zc[cols] - zc[cols].mean()) / 100.0
        sa = (A_rel - A_rel.mean(axis=1, keepdims=True)) @ zz / (zz @ zz)
        sp = (P - P.mean(axis=1, keepdims=True)) @ zz / (zz @ zz)
        N = int(complete.sum())
        ev_slope_a[complete], ev_slope_p[complete] = sa, sp
        if N >= 3:
            ca, dof, pa = _hotelling(A_rel - A_rel.mean(axis=1, keepdims=True))
            cp, _, pp = _hotelling(P - P.mean(axis=1, keepdims=True))
            a_loc, a_loc_se = huber_location(sa)
            p_loc, p_loc_se = huber_location(sp)
            test.update(amplitude_slope_per_100m=a_loc, amplitude_slope_per_100m_se=a_loc_se,
                        phase_slope_deg_per_100m=p_loc, phase_slope_deg_per_100m_se=p_loc_se,
                        chi2_amplitude=ca, chi2_phase=cp, chi2_dof=int(dof), p_amplitude=pa,
                        p_phase=pp, n_events_test=N)
    if test["n_events_test"] == 0:
        warnings.warn("calibration by depth: too few layers or events for the constant-with-depth test",
                      CalibrationQualityWarning, stacklevel=2)
    first = np.array([a for a, _ in layers], np.int32)
    last = np.array([b for _, b in layers], np.int32)
    ds = xr.Dataset(
        {
            "amplitude": ("depth", a_mean, {"units": "1", "long_name": "water-track scale factor A of the layer (multiplier)"}),
            "amplitude_se": ("depth", a_se, {"units": "1", "long_name": "standard error of the layer scale factor"}),
            "phase_deg": ("depth", p_mean, {"units": "degree", "long_name": "water-track misalignment of the layer, counter-clockwise"}),
            "phase_se_deg": ("depth", p_se, {"units": "degree", "long_name": "standard error of the layer misalignment"}),
            "n_points": ("depth", npts.astype(np.int32), {"units": "1", "long_name": "edited water-track events with the layer present"}),
            "first_bin": ("depth", first, {"units": "1", "long_name": "first bin of the layer (1-based)"}),
            "last_bin": ("depth", last, {"units": "1", "long_name": "last bin of the layer (1-based)"}),
            "depth_top": ("depth", depth[first - 1], {"units": "m", "long_name": "centre depth of the first bin of the layer", "positive": "down"}),
            "depth_bottom": ("depth", depth[last - 1], {"units": "m", "long_name": "centre depth of the last bin of the layer", "positive": "down"}),
            "in_test": ("depth", in_test, {"long_name": "layer used in the constant-with-depth test"}),
            "event_updn": ("event", ev["updn"].values, {"units": "1", "long_name": "event type: +1 acceleration, -1 deceleration, +2/-2 turn right/left"}),
            "event_amplitude_slope": ("event", ev_slope_a, {"units": "(100 m)-1", "long_name": "relative amplitude slope of the event against depth, per 100 m"}),
            "event_phase_slope": ("event", ev_slope_p, {"units": "degree (100 m)-1", "long_name": "phase slope of the event against depth, per 100 m"}),
        },
        coords={"event_time": ("event", ev["time"].values, {"long_name": "time of the water-track event (middle ensemble end, UTC)"}),
                "depth": ("depth", zc, {"units": "m", "long_name": "layer centre depth", "standard_name": "depth", "positive": "down"})},
    )
    ds.attrs = {
        "title": "water-track calibration by depth layer (adcpkit.stages.bydepth)",
        "Conventions": CONVENTIONS,
        "cruise_id": str(cruise.attrs.get("cruise_id", "")),
        "reference_bins": f"{reference_bins[0]}-{reference_bins[1]}",
        "reference_depth_top": float(depth[reference_bins[0] - 1]),
        "reference_depth_bottom": float(depth[reference_bins[1] - 1]),
        "reference_amplitude": float(wt.amplitude), "reference_phase_deg": float(wt.phase_deg),
        "n_events": int(E), "pg_min": float(pg_min), "min_points": int(min_points),
        "test_fraction": float(test_fraction),
        "test_method": "robust mean of per-event slopes against depth (GPS noise cancels); Hotelling T2 "
                       "of per-event deviations from the event's depth mean with its exact F p-value",
        **{k: (float(v) if k != "chi2_dof" and k != "n_events_test" else int(v)) for k, v in test.items()},
    }
    return ds
