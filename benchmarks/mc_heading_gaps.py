"""Monte Carlo of the heading-correction gap fill: error against gap length and turn count.

Per seed: a 3-day p10-preset cruise (5-s grid, attitude from the start, no random long gaps,
short gaps as the preset), with one forced attitude gap of ``L`` hours starting at relative
day 1.2, placed over a survey pattern of ``n`` 90° turns at transit speed (lawnmower:
+90, +90, −90, −90, ...; ``n = 0``: a straight course, stations kept clear). The gyro is not
the default one: Schuler gain K, damping e-folding time and wander time scale are set by
``--gyro`` (default ``K=2, damping 2.5 h, wander 24 h``). ``--slew 180`` lets the ship head
anywhere on station (preset ±90° about the line), so that every heading of the survey has been
seen with attitude: heading harmonics are identifiable only there. The heading correction runs with its
defaults (:func:`adcpkit.heading.heading_correction`); the fill error is ``dh − dh_true`` on
the model-filled ensembles inside the forced gap, pooled over seeds: rms and mean, degrees, and
the ratio of that rms to the mean reported per-ensemble uncertainty ``dh_se`` of the same
ensembles (honest: ≈ 1), and the share of ensembles whose |error| exceeds 2·dh_se (honest:
≈ 5 %).

Usage: python benchmarks/mc_heading_gaps.py [--seeds 16] [--gyro K,damping_h,wander_h]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import adcpkit
from adcpkit.heading import SOURCE_MODEL, heading_correction, wrap_deg

START_DDAY = 283.0
GAP_START_DAY = 1.2


def one(seed: int, hours: float, turns: int, gyro: tuple[float, float, float], slew: float = 90.0):
    """Fill errors and reported dh_se on the model-filled ensembles of the forced gap."""
    d0 = START_DDAY + GAP_START_DAY
    d1 = d0 + hours / 24.0
    K, damp, wander = gyro
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, truth = adcpkit.simulate.cruise(
            "p10", seed=seed, duration_days=3.0, dt=5.0, attitude_online_dday=None,
            initial_transit_days=0.1, bt_runs=(), n_long_gaps=0,
            forced_gaps_dday=((d0, d1),), survey_patterns=((d0, hours, turns),),
            schuler_gain=K, schuler_damping_hours=damp, gyro_wander_tau_hours=wander,
            station_heading_slew_deg=slew)
        hc = heading_correction(ds)
    dday = ds["dday"].values
    inside = (dday > d0) & (dday <= d1) & (hc.source.values == SOURCE_MODEL)
    err = wrap_deg(hc.dh.values - truth["dh"].values)[inside]
    se = hc.dh_se.values[inside] if hasattr(hc, "dh_se") else np.full(err.size, np.nan)
    return err, se, hc.model.name, hc.model.anchored


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--first-seed", type=int, default=500)
    parser.add_argument("--gyro", default="2,2.5,24", help="K,damping_hours,wander_tau_hours")
    parser.add_argument("--slew", type=float, default=90.0,
                        help="station heading slew range, degrees (preset 90; 180: every heading is "
                             "steamed with attitude somewhere)")
    parser.add_argument("--cases", default="2:0,2:2,5:0,5:2,10:0,10:2,10:4,10:6,16:4")
    args = parser.parse_args()
    gyro = tuple(float(x) for x in args.gyro.split(","))
    cases = [(float(a), int(b)) for a, b in (c.split(":") for c in args.cases.split(","))]
    print(f"gyro: Schuler gain K = {gyro[0]:g}, damping {gyro[1]:g} h, wander tau {gyro[2]:g} h; "
          f"{args.seeds} seeds from {args.first_seed}; station slews ±{args.slew:g}°")
    print(f"{'gap h':>6} {'turns':>5} {'n':>6} {'rms':>7} {'mean':>7} {'p95|e|':>7} "
          f"{'rms/se':>7} {'>2se':>6}  models")
    t0 = time.perf_counter()
    for hours, turns in cases:
        errs, ses, names = [], [], {}
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            e, s, name, anch = one(seed, hours, turns, gyro, args.slew)
            errs.append(e)
            ses.append(s)
            key = name + ("+anchor" if anch else "")
            names[key] = names.get(key, 0) + 1
        e = np.concatenate(errs)
        s = np.concatenate(ses)
        rms = float(np.sqrt(np.mean(e**2)))
        ratio = rms / float(np.sqrt(np.mean(s**2))) if np.isfinite(s).all() else np.nan
        out = float(np.mean(np.abs(e) > 2 * s)) if np.isfinite(s).all() else np.nan
        top = ", ".join(f"{k} {v}" for k, v in sorted(names.items(), key=lambda kv: -kv[1])[:3])
        print(f"{hours:6.1f} {turns:5d} {e.size:6d} {rms:7.3f} {e.mean():+7.3f} "
              f"{np.percentile(np.abs(e), 95):7.3f} {ratio:7.2f} {100 * out:5.1f}%  {top}", flush=True)
    print(f"elapsed {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
