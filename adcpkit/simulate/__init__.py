"""Cruise simulator with known truth (method notes §9).

``cruise(preset="p10", seed=0, **overrides)`` returns ``(cruise, truth)``: a cruise Dataset that
follows the data model (docs/data-model.md) and a **separate** truth Dataset (true A, φ, β,
A_bt, gyro error, true dh, ocean reference-layer velocity, clock offset, lever arm, the schedule
of events and the attitude gaps). No calibration code can read the truth from the cruise.

Presets: ``p10`` (30-day P10-like NB150 cruise, SA-era GPS), ``modern`` (2.5-day OS75 cruise
with 1-s GPS and POSMV-like attitude) and ``lawnmower`` (the modern cruise with 2-min ensembles
and a turn-rich lawnmower survey over a slope, a 29-m lever arm and A varying with depth). Every
:class:`SimConfig` field can be overridden; error structures of other forms are options:
``gps_noise_model`` ("white+ar1", "powerlaw" on a 1-s grid), ``ocean_model="spectrum"``.
"""

from __future__ import annotations

import dataclasses
import json
from functools import partial
from pathlib import Path

import numpy as np
import xarray as xr

from adcpkit._version import __version__
from adcpkit.core.schema import CONVENTIONS, append_history, check_cruise, with_cf_attrs, with_dday
from adcpkit.core.timeutil import time_from_dday
from adcpkit.simulate.config import GYRO_FAMILY_FIELDS, PRESETS, SimConfig, config_from_preset
from adcpkit.simulate.gyro import gyro_error
from adcpkit.simulate.ocean import ocean_along_track
from adcpkit.simulate.sensors import (
    adcp_profiles,
    attitude_stream,
    bin_depths,
    bottom_track,
    ensembles_from_edges,
    gps_fixes,
    gyro_ensemble_heading,
)
from adcpkit.simulate.track import ensemble_edges, kinematics
from adcpkit.simulate.world import (
    WorldTransform,
    attitude_stream_transformed,
    gps_fixes_transformed,
    noise_transformed,
    transformed_world,
)

__all__ = ["cruise", "SimConfig", "PRESETS", "config_from_preset", "write_sample", "WorldTransform"]

_STREAMS = ("track", "gyro", "ocean", "adcp", "bt", "gps", "attitude")


def cruise(preset: str = "p10", seed: int = 0, *, world: WorldTransform | None = None,
           **overrides) -> tuple[xr.Dataset, xr.Dataset]:
    """Simulate a cruise with known truth.

    Parameters
    ----------
    preset : {"p10", "modern", "lawnmower"}
        Named set of defaults (see :data:`PRESETS`).
    seed : int
        Seed of the random generator; the same preset, seed and overrides give the same values.
    world : WorldTransform, optional, keyword-only
        Rotate or mirror the simulated world (track, currents, headings, gyro error, φ, β, lever
        arm and every sensor's noise; :mod:`adcpkit.simulate.world`); None (default): as
        simulated.
    **overrides
        Any :class:`SimConfig` field, e.g. ``duration_days=3``, ``gps_sigma_m=10``.

    Returns
    -------
    (cruise, truth) : tuple of xarray.Dataset
        The cruise Dataset (data model) and the truth Dataset.
    """
    cfg = config_from_preset(preset, **overrides)
    rngs = dict(zip(_STREAMS, (np.random.default_rng(s)
                               for s in np.random.SeedSequence(int(seed)).spawn(len(_STREAMS)))))
    kin = kinematics(cfg, rngs["track"])
    edges = ensemble_edges(cfg)
    ens = ensembles_from_edges(edges, cfg.dt)
    gy = gyro_error(cfg, kin.t, kin.heading, kin.u_ship, kin.lat, rngs["gyro"])
    oc = ocean_along_track(cfg, kin.t, kin.lon, kin.lat, kin.leg, rngs["ocean"])
    if world is not None:
        cfg, kin, gy, oc = transformed_world(world, cfg, kin, gy, oc)
    h_gyro = kin.heading + gy.total
    U, pg, depth_mean = _measured(world, lambda c, r: adcp_profiles(c, kin, oc, gy.total, ens, r), cfg,
                                  rngs["adcp"], ping_noise=0.0)
    U_bt, bt_depth = _measured(world, lambda c, r: bottom_track(c, kin, gy.total, ens, depth_mean, r), cfg,
                               rngs["bt"], bt_ping_noise=0.0)
    heading = gyro_ensemble_heading(h_gyro, ens)
    fixes_at = gps_fixes if world is None else partial(gps_fixes_transformed, world)

    if cfg.fix_interval_s is None:
        stamps = edges
        fix_lon, fix_lat = fixes_at(cfg, kin, stamps, rngs["gps"])
        lon_start, lat_start, lon, lat = fix_lon[:-1], fix_lat[:-1], fix_lon[1:], fix_lat[1:]
        fixes = None
    else:
        grid = np.arange(0.0, kin.t[-1] + 0.5 * cfg.dt, cfg.fix_interval_s)
        stamps = np.unique(np.concatenate([grid, edges]))
        all_lon, all_lat = fixes_at(cfg, kin, stamps, rngs["gps"])
        at = np.searchsorted(stamps, edges)
        lon_start, lat_start = all_lon[at[:-1]], all_lat[at[:-1]]
        lon, lat = all_lon[at[1:]], all_lat[at[1:]]
        on_grid = np.isin(stamps, grid)
        fixes = (stamps[on_grid], all_lon[on_grid], all_lat[on_grid])
    att = (attitude_stream(cfg, kin, h_gyro, ens, rngs["attitude"]) if world is None else
           attitude_stream_transformed(world, cfg, kin, h_gyro, ens, rngs["attitude"]))

    t0 = time_from_dday(cfg.start_dday, cfg.yearbase)
    def to_time(s):
        return t0 + np.round(np.asarray(s) * 1e9).astype("int64").astype("timedelta64[ns]")
    time = to_time(ens.t_end)
    depth = bin_depths(cfg)
    cell = np.arange(1, cfg.n_bins + 1, dtype=np.int32)
    ds = xr.Dataset(
        {
            "time_start": ("time", to_time(ens.t_start)),
            "depth": ("depth_cell", depth),
            "u": (("time", "depth_cell"), U.real.astype(np.float32)),
            "v": (("time", "depth_cell"), U.imag.astype(np.float32)),
            "pg": (("time", "depth_cell"), pg),
            "heading": ("time", heading),
            "heading_attitude": ("time", att["ensemble_mean"]),
            "bt_u": ("time", U_bt.real),
            "bt_v": ("time", U_bt.imag),
            "bt_depth": ("time", bt_depth),
            "lon": ("time", lon),
            "lat": ("time", lat),
            "lon_start": ("time", lon_start),
            "lat_start": ("time", lat_start),
        },
        coords={"time": time, "depth_cell": cell},
    )
    if fixes is not None:
        ds = ds.assign_coords(fix_time=to_time(fixes[0]))
        ds["fix_lon"] = ("fix_time", fixes[1])
        ds["fix_lat"] = ("fix_time", fixes[2])
    if cfg.attitude_output_interval_s is not None:
        ds = _with_attitude_stream(ds, cfg, att, to_time)
    ds.attrs = {
        "title": f"simulated cruise {cfg.cruise_id} (adcpkit.simulate, preset {preset!r})",
        "cruise_id": cfg.cruise_id,
        "instrument": cfg.instrument,
        "yearbase": int(cfg.yearbase),
        "ensemble_seconds": float(cfg.ensemble_seconds),
        "transducer_depth_m": float(cfg.transducer_depth_m),
        "bin_length_m": float(cfg.bin_m),
        "blank_m": float(cfg.blank_m),
        "attitude_kind": cfg.attitude_kind,
        "source": "adcpkit.simulate",
        "Conventions": CONVENTIONS,
        "adcpkit_version": __version__,
    }
    call = f"adcpkit.simulate.cruise(preset={preset!r}, seed={int(seed)}" + "".join(
        f", {k}={v!r}" for k, v in sorted(overrides.items())) + ("" if world is None else f", world={world!r}") + ")"
    ds = append_history(with_cf_attrs(with_dday(ds)), call)
    ds["heading_attitude"].attrs["comment"] = (
        f"circular mean of QC-passing samples; NaN where fewer than "
        f"{cfg.attitude_valid_fraction:.0%} of the expected samples are valid")
    check_cruise(ds)
    truth = _truth(cfg, preset, seed, kin, gy, oc, ens, att, time, to_time)
    if world is not None:
        truth.attrs.update(world.attrs())
    truth = append_history(truth, call)
    return ds, truth


def _measured(world, measure, cfg, rng, **noise_free):
    """``measure(cfg, rng)``; in a transformed world with its vector noise transformed
    (:func:`adcpkit.simulate.world.noise_transformed`, the noise-free call with `noise_free`)."""
    if world is None:
        return measure(cfg, rng)
    clean = cfg.replace(**noise_free)
    return noise_transformed(world, lambda r: measure(cfg, r), lambda r: measure(clean, r), rng)


# options added after the shipped samples were made: recorded only when not at their default, so
# that the samples' recorded configuration stays the one a default run gives
_OPTIONAL_FIELDS = ("survey_patterns", "survey_turn_deg", "amplitude_slope_per_100m",
                    "truth_gyro_components", "lawnmower_surveys", "lawnmower_line_km",
                    "lawnmower_spacing_km", "lawnmower_turn_rate_deg_s", "lawnmower_depth_m",
                    "gps_noise_model", "gps_white_sigma_m", "gps_noise_exponent", "ocean_model",
                    "ocean_spectrum_waves", "ocean_spectrum_wavelength_km", "ocean_spectrum_slope") + GYRO_FAMILY_FIELDS


def _config_record(cfg: SimConfig) -> dict:
    rec = dataclasses.asdict(cfg)
    default = SimConfig()
    for name in _OPTIONAL_FIELDS:
        if getattr(cfg, name) == getattr(default, name):
            rec.pop(name)
    return rec


def _with_attitude_stream(ds, cfg, att, to_time):
    m = max(1, int(round(cfg.attitude_output_interval_s * cfg.attitude_rate_hz)))
    idx = np.arange(0, att["time"].size, m)
    idx = idx[att["present"][idx]]
    ds = ds.assign_coords(attitude_time=to_time(att["time"][idx]))
    ds["attitude_heading"] = ("attitude_time", att["heading"][idx].astype(np.float32))
    ds["attitude_gyro_heading"] = ("attitude_time", att["gyro_heading"][idx].astype(np.float32))
    if cfg.attitude_kind == "ashtech":
        ds["attitude_mrms"] = ("attitude_time", att["mrms"][idx].astype(np.float32))
        ds["attitude_brms"] = ("attitude_time", att["brms"][idx].astype(np.float32))
        ds["attitude_reacq"] = ("attitude_time", att["reacq"][idx])
    else:
        ds["attitude_acc_heading"] = ("attitude_time", att["acc_heading"][idx].astype(np.float32))
        ds["attitude_gams"] = ("attitude_time", att["gams"][idx])
    ds["attitude_heading"].attrs["comment"] = (
        f"raw attitude stream at {cfg.attitude_rate_hz:g} Hz, stored every "
        f"{cfg.attitude_output_interval_s:g} s; no records inside outages")
    return ds


def _truth(cfg, preset, seed, kin, gy, oc, ens, att, time, to_time) -> xr.Dataset:
    from adcpkit.simulate._noise import block_mean, circular_mean_deg

    def ens_mean(x):
        return block_mean(x, ens.start, ens.count)

    eps = ens_mean(gy.total)
    u_ship = ens_mean(kin.u_ship)
    u_ref = ens_mean(oc.reference)
    ev_kind = kin.events["kind"]
    end = ens.start + ens.count - 1
    gaps = att["gaps"]
    truth = xr.Dataset(
        {
            "gyro_error": ("time", eps, {"units": "degree", "long_name": "true gyro error h_gyro - h_true, ensemble mean"}),
            "dh": ("time", eps - cfg.antenna_offset_deg,
                   {"units": "degree", "long_name": "true heading correction gyro - accurate heading, ensemble mean"}),
            "schuler_error": ("time", ens_mean(gy.schuler), {"units": "degree", "long_name": "Schuler part of the gyro error"}),
            "steaming_error": ("time", ens_mean(gy.steaming), {"units": "degree", "long_name": "residual steaming error part of the gyro error"}),
            "heading_true": ("time", circular_mean_deg(kin.heading, ens.start, ens.count),
                             {"units": "degree", "long_name": "true heading, clockwise from north", "standard_name": "platform_orientation"}),
            "u_ship": ("time", u_ship.real, {"units": "m s-1", "long_name": "true eastward ship velocity over ground"}),
            "v_ship": ("time", u_ship.imag, {"units": "m s-1", "long_name": "true northward ship velocity over ground"}),
            "u_ocean_ref": ("time", u_ref.real, {"units": "m s-1", "long_name": "true eastward ocean velocity, reference layer"}),
            "v_ocean_ref": ("time", u_ref.imag, {"units": "m s-1", "long_name": "true northward ocean velocity, reference layer"}),
            "bottom_depth": ("time", ens_mean(kin.bottom_depth), {"units": "m", "long_name": "true water depth"}),
            "lon_true": ("time", kin.lon[end], {"units": "degrees_east", "long_name": "true transducer longitude at ensemble end", "standard_name": "longitude"}),
            "lat_true": ("time", kin.lat[end], {"units": "degrees_north", "long_name": "true transducer latitude at ensemble end", "standard_name": "latitude"}),
            "attitude_valid_count": ("time", att["ensemble_count"].astype(np.int32),
                                     {"units": "1", "long_name": "QC-passing attitude samples in the ensemble"}),
            "event_time": ("event", to_time(kin.events["time"]), {"long_name": "time of a scheduled acceleration or turn"}),
            "event_kind": ("event", ev_kind.astype(np.int8),
                           {"units": "1", "long_name": "+1 acceleration, -1 deceleration, +2 right turn, -2 left turn"}),
            "gap_start": ("attitude_gap", to_time(gaps[:, 0]), {"long_name": "start of attitude outage"}),
            "gap_end": ("attitude_gap", to_time(gaps[:, 1]), {"long_name": "end of attitude outage"}),
            "bt_run_start": ("bt_run", to_time(kin.bt_windows[:, 0]), {"long_name": "start of bottom-track run"}),
            "bt_run_end": ("bt_run", to_time(kin.bt_windows[:, 1]), {"long_name": "end of bottom-track run"}),
            "station_arrival": ("station", to_time(kin.stations[:, 0]), {"long_name": "arrival on station (speed zero)"}),
            "station_departure": ("station", to_time(kin.stations[:, 1]), {"long_name": "departure from station"}),
        },
        coords={"time": time},
    )
    if cfg.truth_gyro_components:
        for name, part, what in (("wander_error", gy.wander, "slow (Ornstein-Uhlenbeck) wander"),
                                 ("harmonic_error", gy.harmonic, "heading-harmonic"),
                                 ("gyro_noise", gy.noise, "white-noise")):
            truth[name] = ("time", ens_mean(part),
                           {"units": "degree", "long_name": f"{what} part of the gyro error, ensemble mean"})
        truth["gyro_error"].attrs["comment"] = (
            "gyro_offset_deg + wander_error + harmonic_error + steaming_error + schuler_error + gyro_noise")
    truth.attrs = {
        "title": f"truth of simulated cruise {cfg.cruise_id}",
        "cruise_id": cfg.cruise_id,
        "preset": preset,
        "seed": int(seed),
        "yearbase": int(cfg.yearbase),
        "amplitude": float(cfg.amplitude),
        "amplitude_bt": float(cfg.amplitude * cfg.amplitude_bt_ratio),
        "phase_deg": float(cfg.transducer_phase_deg + cfg.antenna_offset_deg),
        "transducer_phase_deg": float(cfg.transducer_phase_deg),
        "antenna_offset_deg": float(cfg.antenna_offset_deg),
        "clock_offset_s": float(cfg.clock_offset_s),
        "lever_arm_starboard_m": float(cfg.lever_arm_m[0]),
        "lever_arm_forward_m": float(cfg.lever_arm_m[1]),
        "transducer_offset_starboard_m": float(cfg.lever_arm_m[0]),
        "transducer_offset_forward_m": float(cfg.lever_arm_m[1]),
        "amplitude_slope_per_100m": float(cfg.amplitude_slope_per_100m),
        "amplitude_reference_depth_m": float(_reference_depth(cfg)),
        "gps_sigma_m": float(cfg.gps_sigma_m),
        "gps_tau_s": float(cfg.gps_tau_s),
        "config_json": json.dumps(_config_record(cfg)),
        "Conventions": CONVENTIONS,
        "adcpkit_version": __version__,
    }
    return with_dday(truth)


def _reference_depth(cfg) -> float:
    """Centre depth of the reference bins, m (the depth where A(z) = `amplitude`)."""
    r0, r1 = cfg.reference_bins
    return float(bin_depths(cfg)[r0 - 1 : r1].mean())


def write_sample(preset: str, seed: int, directory: str | Path, *, name: str | None = None,
                 overwrite: bool = False, **overrides) -> tuple[Path, Path]:
    """Simulate and write ``<name>.nc`` and ``<name>_truth.nc`` with a compact encoding.

    Velocities are stored as int16 millimetres per second (the resolution of RDI raw data),
    percent good as int8, high-rate fixes as int32 at 1e-7 degree (1 cm); ensemble positions
    stay float64.

    Parameters
    ----------
    preset : {"p10", "modern"}
        Simulator preset.
    seed : int
        Random seed.
    directory : str or path-like
        Output folder.
    name : str, keyword-only
        File stem (default: the preset name).
    overwrite : bool, keyword-only
        Replace existing files.
    **overrides
        Simulator parameters.
    """
    from adcpkit.io import save_cruise

    ds, truth = cruise(preset, seed, **overrides)
    for var in ("u", "v", "bt_u", "bt_v"):
        ds[var].encoding.update(dtype="int16", scale_factor=0.001, _FillValue=np.int16(-32768))
    for var in ("heading", "heading_attitude", "bt_depth"):
        ds[var].encoding.update(dtype="float32")
    for var in ("fix_lon", "fix_lat"):
        if var in ds:  # 1e-7 degree (1 cm) resolution, int32 about the cruise mean
            ds[var].encoding.update(dtype="int32", scale_factor=1e-7, _FillValue=np.int32(-2**31),
                                    add_offset=float(np.round(float(ds[var].mean()))))
    directory = Path(directory)
    stem = name or preset
    p1 = save_cruise(ds, directory / f"{stem}.nc", overwrite=overwrite)
    p2 = save_cruise(truth, directory / f"{stem}_truth.nc", overwrite=overwrite)
    return p1, p2
