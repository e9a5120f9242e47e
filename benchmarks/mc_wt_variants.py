"""Monte Carlo of the water track on error structures of other forms (issue 18 §3).

For each variant (:data:`VARIANTS`: a simulator preset and overrides that change the form of one
error source, or of several), over seeds: the z-scores ``(estimate − truth)/SE`` of the default
water-track A and φ, and the RMSE of adcpkit's estimate against the plain reference written from
the method notes (``benchmarks/wt_reference.py``, run on the ensembles as recorded, its SE
``s/√N``) and against adcpkit with the previous default (ensembles averaged to 5 min, each
ensemble's own bins, no depth correction: "adcpkit 5-min CODAS layer"). Every cruise is
heading-corrected with :func:`adcpkit.stages.heading.heading_correction` first (the same input
for all three), so the truth is φ + β (``truth.attrs["phase_deg"]``) and A at the nominal
reference-layer centre (``truth.attrs["amplitude"]``).

Usage::

    python benchmarks/mc_wt_variants.py [--seeds 64] [--first-seed 0] [--variants lawnmower,p10]
                                        [--save results.npz]

An honest SE gives z-std 1 (sampling sd 0.13 over 32 seeds, 0.09 over 64).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import adcpkit
from adcpkit.core.rotation import rotate
from adcpkit.stages.heading import heading_correction
from adcpkit.stages.watertrack import watertrack_calibration

sys.path.insert(0, str(Path(__file__).resolve().parent))
from wt_reference import reference_calibration  # noqa: E402

#: 2-day p10-like cruise with dense stations (``benchmarks/mc_se_honesty.py``'s base): SA-era GPS
#: (AR(1), 30 m, 180 s) at the ensemble ends, 5-min ensembles, OU small-scale ocean.
P10 = dict(duration_days=2.0, dt=5.0, initial_transit_days=0.05, attitude_online_dday=None,
           n_long_gaps=0, forced_gaps_dday=(), leg_km=(25.0, 35.0), station_hours=(0.9, 1.3),
           bt_runs=((283.62, 21, 300.0), (284.55, 100, 60.0)))
#: GPS of the SA era on a 1-s grid with a power-law spectrum (α = 1: a slow part that persists
#: for hours), instead of an AR(1) at the ensemble ends.
GPS_1S_SA = dict(fix_interval_s=1.0, gps_noise_model="powerlaw", gps_noise_exponent=1.0)
#: Modern GPS on a 1-s grid: 1.5 m white noise per fix on top of the AR(1).
GPS_1S_WHITE = dict(gps_noise_model="white+ar1", gps_white_sigma_m=1.5)
OCEAN = dict(ocean_model="spectrum")
MODERN = dict(duration_days=2.0, dt=5.0)
MOW = dict(dt=5.0)

#: name -> (preset, overrides)
VARIANTS: dict[str, tuple[str, dict]] = {
    "p10": ("p10", P10),
    "p10 gps-1s-powerlaw": ("p10", {**P10, **GPS_1S_SA}),
    "p10 ocean-spectrum": ("p10", {**P10, **OCEAN}),
    "p10 high-latitude": ("p10", {**P10, "start_lat": 58.0, "fold_lat": 75.0}),
    "modern": ("modern", MODERN),
    "modern gps-1s-white ocean-spectrum": ("modern", {**MODERN, **GPS_1S_WHITE, **OCEAN}),
    "lawnmower": ("lawnmower", MOW),
    "lawnmower no lever arm or A(z)": ("lawnmower", {**MOW, "lever_arm_m": (0.0, 0.0),
                                                         "amplitude_slope_per_100m": 0.0}),
    "lawnmower gps-1s-powerlaw": ("lawnmower", {**MOW, "gps_noise_model": "powerlaw", "gps_noise_exponent": 1.0}),
    "lawnmower ocean-spectrum": ("lawnmower", {**MOW, **OCEAN}),
}

#: The ocean switched off (eddies, tides, inertial, band, small scales, shear, station jitter).
OCEAN_OFF = dict(n_eddy_waves=0, tide_m2_internal=0.0, tide_m2_barotropic=0.0, tide_k1_barotropic=0.0,
                 inertial_amplitude=0.0, band_amplitude=0.0, small_scale_sigma=0.0, shear_sigma=0.0,
                 dp_jitter_sigma=0.0)
#: The sensor noise switched off (pings, GPS, attitude, gyro, attitude outliers).
SENSOR_OFF = dict(ping_noise=0.0, gps_sigma_m=0.0, attitude_noise_deg=0.0, gyro_noise_deg=0.0,
                  qc_outlier_fraction=0.0)

#: Diagnostic variants (one ocean component each, or error sources split; not run by default;
#: ``--variants`` names them).
DIAGNOSTIC_VARIANTS: dict[str, tuple[str, dict]] = {
    "lawnmower OU ocean only": ("lawnmower", {**MOW, "lever_arm_m": (0.0, 0.0), "amplitude_slope_per_100m": 0.0,
                                              "n_eddy_waves": 0, "tide_m2_internal": 0.0, "tide_m2_barotropic": 0.0,
                                              "tide_k1_barotropic": 0.0, "inertial_amplitude": 0.0,
                                              "band_amplitude": 0.0}),
    "lawnmower eddies only": ("lawnmower", {**MOW, "lever_arm_m": (0.0, 0.0), "amplitude_slope_per_100m": 0.0,
                                            "small_scale_sigma": 0.0, "tide_m2_internal": 0.0,
                                            "tide_m2_barotropic": 0.0, "tide_k1_barotropic": 0.0,
                                            "inertial_amplitude": 0.0, "band_amplitude": 0.0}),
    # no heading correction: the turns' amplitudes see the change of the gyro error with heading
    "lawnmower gyro only": ("lawnmower", MOW),
    # the lever arm without A(z); and the error sources split (issue 18 §3, the lawnmower A):
    # no ocean (sensor noise only), no sensor noise (ocean only), neither (the estimator's
    # deterministic part: every event exact but for the metric factors, 2e-5)
    "lawnmower no A(z)": ("lawnmower", {**MOW, "amplitude_slope_per_100m": 0.0}),
    "lawnmower sensor noise only": ("lawnmower", {**MOW, **OCEAN_OFF}),
    "lawnmower ocean only": ("lawnmower", {**MOW, **SENSOR_OFF}),
    "lawnmower noise-free": ("lawnmower", {**MOW, **OCEAN_OFF, **SENSOR_OFF}),
}
ALL_VARIANTS = {**VARIANTS, **DIAGNOSTIC_VARIANTS}

ESTIMATORS = ("adcpkit", "reference", "adcpkit 5-min CODAS layer")


def run(variant: str, seed: int) -> dict[str, tuple]:
    """estimator -> (A − truth, SE A, φ − truth (degrees), SE φ, n used, n total) on one cruise."""
    preset, over = ALL_VARIANTS[variant]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, truth = adcpkit.simulate.cruise(preset, seed=seed, **over)
        A, P = truth.attrs["amplitude"], truth.attrs["phase_deg"]
        if variant.endswith("gyro only"):
            # the phase truth of a gyro-only cruise: φ + the time-mean gyro error underway
            # (benchmarks/mc_se_honesty.py)
            cor = ds
            underway = np.hypot(truth["u_ship"].values, truth["v_ship"].values) >= 2.0
            length = (ds["time"].values - ds["time_start"].values) / np.timedelta64(1, "s")
            P = truth.attrs["transducer_phase_deg"] + float(np.average(truth["gyro_error"].values[underway],
                                                                       weights=length[underway]))
        else:
            cor = rotate(ds, dh=heading_correction(ds))
        out = {}
        r = watertrack_calibration(cor)
        out["adcpkit"] = (r.amplitude - A, r.amplitude_se, r.phase_deg - P, r.phase_se_deg, r.n_used, r.n_total)
        a, sa, p, sp, n, N = reference_calibration(cor)
        out["reference"] = (a - A, sa, p - P, sp, n, N)
        r = watertrack_calibration(cor, average_seconds=300.0, common_bins=False)
        out["adcpkit 5-min CODAS layer"] = (r.amplitude - A, r.amplitude_se, r.phase_deg - P, r.phase_se_deg,
                                            r.n_used, r.n_total)
    return out


def summarise(rows: dict[str, list]) -> list[str]:
    """Table lines of one variant from ``rows[estimator]`` = list of :func:`run` tuples."""
    lines = []
    for name, vals in rows.items():
        v = np.array(vals, float)
        za, zp = v[:, 0] / v[:, 1], v[:, 2] / v[:, 3]
        lines.append(f"  {name:28s} RMSE A {np.sqrt(np.mean(v[:, 0] ** 2)):.5f}  mean SE A {np.nanmean(v[:, 1]):.5f}  "
                     f"z A {np.nanmean(za):+5.2f}/{np.nanstd(za, ddof=1):4.2f}   RMSE φ {np.sqrt(np.mean(v[:, 2] ** 2)):.4f}  "
                     f"mean SE φ {np.nanmean(v[:, 3]):.4f}  z φ {np.nanmean(zp):+5.2f}/{np.nanstd(zp, ddof=1):4.2f}   "
                     f"n {v[:, 4].mean():5.1f} of {v[:, 5].mean():5.1f}")
    return lines


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=64)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--save", default=None, help="write every row to this .npz")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    saved = {}
    for variant in args.variants.split(","):
        t1 = time.perf_counter()
        rows: dict[str, list] = {k: [] for k in ESTIMATORS}
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            for k, v in run(variant, seed).items():
                rows[k].append(v)
        print(f"{variant} ({args.seeds} seeds from {args.first_seed}, {time.perf_counter() - t1:.0f} s; "
              "z mean/std)", flush=True)
        print("\n".join(summarise(rows)), flush=True)
        for k, v in rows.items():
            saved[f"{variant}|{k}"] = np.array(v, float)
    if args.save:
        np.savez(args.save, **saved)
    print(f"elapsed {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
