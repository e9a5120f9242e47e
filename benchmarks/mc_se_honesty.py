"""Monte Carlo of the standard errors: z-scores of A and φ, water track and bottom track.

z = (estimate − truth)/SE over seeds for four scenarios on short p10-preset cruises (see
:func:`scenario`): ``corrected`` (attitude heading with the preset's short gaps),
``gyro`` (no heading correction: the truth is φ + a mean gyro error, pitfall 13),
``model`` (the attitude comes online after 60 % of the cruise, so most dh is model-filled) and
``clock`` (GPS stamps 30 s early, pitfall 5; the water-track median ``dt`` is estimated and
given to the bottom track as ``fix_time_offset_s``). In ``gyro`` the
water-track truth is φ plus the time-mean gyro error of the ship underway (≥ 2 m/s): the
constant that a gyro-only calibration should remove, since a heading error matters in
proportion to the ship's speed; weighted by ensemble length, because counting ensembles would
weigh the 1-min bottom-track ensembles five times (a difference of −0.27 ± 0.22 SE on seeds
0-11). The
water track recovers it after removing each event's predicted Schuler deflection
(``adcpkit.stages.watertrack``, "Gyro-only cruises"). The bottom-track truth is φ plus the mean gyro
error over the segment weighted as the fit weights it (``heading_weights``: the
displacement fit with intercept weights a straight run's middle most), and its A the truth
changed by the gyro error's variation along the track (``amplitude_heading_weights``). An honest
SE gives z-std ≈ 1 (sampling limits over 32 seeds: ±0.13 at one sd).

Usage: python benchmarks/mc_se_honesty.py [--seeds 32] [--first-seed 0] [--scenarios gyro]
[--sim schuler_gain=2.0 ...] [--wt schuler_correction=False ...]

``--sim`` overrides simulator options (e.g. other gyro parameters: ``schuler_gain``,
``schuler_damping_hours``), ``--wt`` water-track options (``schuler_correction=False`` gives the
CODAS phase, without the gyro-only Schuler correction).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import adcpkit
from adcpkit.core.rotation import rotate
from adcpkit.stages.bottomtrack import bottomtrack_calibration
from adcpkit.stages.heading import heading_correction
from adcpkit.stages.watertrack import watertrack_calibration

SCENARIOS = ("corrected", "gyro", "model", "clock")
BASE = dict(duration_days=2.0, dt=5.0, initial_transit_days=0.05, attitude_online_dday=None,
            n_long_gaps=0, forced_gaps_dday=(), leg_km=(25.0, 35.0), station_hours=(0.9, 1.3),
            bt_runs=((283.62, 21, 300.0), (284.55, 100, 60.0)))
#: Extra water-track options (``--wt``); empty: the defaults.
WT_OPTIONS: dict = {}


def sim_options(name: str) -> dict:
    """The simulator options of scenario `name` (``corrected`` and ``gyro`` share one cruise)."""
    over = dict(BASE)
    if name == "model":
        over["attitude_online_dday"] = 283.0 + 1.2
    if name == "clock":
        over["clock_offset_s"] = 30.0
    return over


def simulate_cruise(name: str, seed: int):
    """The p10-preset cruise of scenario `name` and `seed`: (cruise, truth)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return adcpkit.simulate.cruise("p10", seed=seed, **sim_options(name))


def zscores(name: str, ds, truth, *, wt_options: dict | None = None,
            bottom_track: bool = True) -> dict[str, list[float]]:
    """z-scores of scenario `name` on its cruise `ds` and `truth` (:func:`simulate_cruise`; they
    are only read): keys "WT A", "WT phi", "BT A", "BT phi" (BT: one per run; empty without
    `bottom_track`). `wt_options` are water-track options over :data:`WT_OPTIONS`."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if name == "gyro":
            cor = ds
        else:
            cor = rotate(ds, dh=heading_correction(ds))
        wt = watertrack_calibration(cor, **{**WT_OPTIONS, **(wt_options or {})})
        # pitfall 5: the water track estimates the GPS clock offset (its median dt); the bottom
        # track then evaluates the fixes at the corrected times. The water track itself stays
        # unshifted: with fixes only at the ensemble ends a shift interpolates positions across
        # the speed ramps and biases A low (z mean −2.1 over 8 seeds, against −0.2 unshifted).
        dt = wt.dt_median_s if name == "clock" else 0.0
        bt = bottomtrack_calibration(cor, btplot=False, fix_time_offset_s=dt) if bottom_track else None
    phi = truth.attrs["phase_deg"]  # φ + β
    eps = truth["gyro_error"].values
    if name == "gyro":  # WT: the time-mean gyro error of the ship underway (module docstring)
        underway = np.hypot(truth["u_ship"].values, truth["v_ship"].values) >= 2.0
        length = (ds["time"].values - ds["time_start"].values) / np.timedelta64(1, "s")
        phi_wt = truth.attrs["transducer_phase_deg"] + float(np.average(eps[underway],
                                                                        weights=length[underway]))
    else:
        phi_wt = phi
    out = {"WT A": [(wt.amplitude - truth.attrs["amplitude"]) / wt.amplitude_se],
           "WT phi": [(wt.phase_deg - phi_wt) / wt.phase_se_deg], "BT A": [], "BT phi": []}
    for f in bt.fits if bt is not None else ():
        if f.kind != "segment":
            continue
        truth_amp = truth.attrs["amplitude_bt"]
        if name == "gyro":
            # what the fit measures: φ + the fit-weighted mean gyro error of the segment, and A
            # changed by the part of the gyro error that varies along the curved track (the
            # fit's first-order heading weights, DisplacementFit.heading_weights; pitfall 13)
            e = eps[f.first:f.last + 1]
            truth_phi = truth.attrs["transducer_phase_deg"] + float(f.fit.heading_weights @ e)
            truth_amp *= float(np.exp(f.fit.amplitude_heading_weights @ np.deg2rad(e)))
        else:
            truth_phi = phi
        out["BT A"].append((f.fit.amplitude - truth_amp) / f.fit.amplitude_se)
        out["BT phi"].append((f.fit.phase_deg - truth_phi) / f.fit.phase_se_deg)
    return out


def scenario(name: str, seed: int) -> dict[str, list[float]]:
    """z-scores of one cruise: keys "WT A", "WT phi", "BT A", "BT phi" (BT: one per run)."""
    return zscores(name, *simulate_cruise(name, seed))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=32)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    parser.add_argument("--sim", nargs="*", default=[], metavar="KEY=VALUE",
                        help="simulator overrides, e.g. schuler_gain=2.0")
    parser.add_argument("--wt", nargs="*", default=[], metavar="KEY=VALUE",
                        help="water-track options, e.g. schuler_correction=False")
    args = parser.parse_args()
    import ast
    for target, items in ((BASE, args.sim), (WT_OPTIONS, args.wt)):
        for item in items:
            key, value = item.split("=", 1)
            target[key] = ast.literal_eval(value)
    if args.sim or args.wt:
        print(f"simulator overrides {args.sim}, water-track options {args.wt}")
    t0 = time.perf_counter()
    print(f"{'scenario':10s} {'estimate':7s} {'n':>4s} {'z mean':>7s} {'z std':>6s}")
    for name in args.scenarios.split(","):
        z: dict[str, list[float]] = {}
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            for k, v in scenario(name, seed).items():
                z.setdefault(k, []).extend(v)
        for k, v in z.items():
            v = np.asarray(v)
            print(f"{name:10s} {k:7s} {v.size:4d} {v.mean():+7.2f} {v.std(ddof=1):6.2f}", flush=True)
    print(f"elapsed {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
