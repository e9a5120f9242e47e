"""Monte Carlo of the heading-correction gap fill: error against gap length and turn count.

Per seed: a 3-day p10-preset cruise (5-s grid, attitude from the start, no random long gaps,
short gaps as the preset), with one forced attitude gap of ``L`` hours starting at relative
day 1.2, placed over a survey pattern of ``n`` 90° turns at transit speed (lawnmower:
+90, +90, −90, −90, ...; ``n = 0``: a straight course, stations kept clear). The gyro is not
the default one: Schuler gain K, damping e-folding time and wander time scale are set by
``--gyro`` (default ``K=2, damping 2.5 h, wander 24 h``). ``--slew 180`` lets the ship head
anywhere on station (preset ±90° about the line), so that every heading of the survey has been
seen with attitude: heading harmonics are identifiable only there. The heading correction runs with its
defaults (:func:`adcpkit.stages.heading.heading_correction`); the fill error is ``dh − dh_true`` on
the model-filled ensembles inside the forced gap, pooled over seeds: rms and mean, degrees, and
the ratio of that rms to the mean reported per-ensemble uncertainty ``dh_se`` of the same
ensembles (honest: ≈ 1), and the share of ensembles whose |error| exceeds 2·dh_se (honest:
≈ 5 %).

``--decompose`` also splits the fill error by the simulator's gyro-error parts (truth option
``truth_gyro_components``): for each part, its error is what the fill makes of it minus what it
is, both relative to the straight line between the gap edges (the anchoring), ``(m − L[m]) −
(q − L[q])``; the wander and the white noise are not modelled (m = 0), the model's harmonic and
dynamic (steaming + Schuler) parts are rebuilt from its coefficients (harmonics of the
ensemble-mean heading, so the split is approximate; "total" is exact).

Usage: python benchmarks/mc_heading_gaps.py [--seeds 16] [--gyro K,damping_h,wander_h]
       [--slew 90] [--cases 10:4,...] [--decompose]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import adcpkit
from adcpkit.stages.heading import (
    SOURCE_MODEL,
    heading_correction,
    schuler_regressor_deg,
    ship_velocity_from_positions,
    steaming_error_deg,
    wrap_deg,
)

START_DDAY = 283.0
GAP_START_DAY = 1.2


def one(seed: int, hours: float, turns: int, gyro: tuple[float, float, float], slew: float = 90.0,
        decompose: bool = False):
    """Fill errors and reported dh_se on the model-filled ensembles of the forced gap (and the
    error split by gyro-error part, or None)."""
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
            station_heading_slew_deg=slew, truth_gyro_components=decompose)
        hc = heading_correction(ds)
    dday = ds["dday"].values
    inside = (dday > d0) & (dday <= d1) & (hc.source.values == SOURCE_MODEL)
    err = wrap_deg(hc.dh.values - truth["dh"].values)[inside]
    se = hc.dh_se.values[inside] if hasattr(hc, "dh_se") else np.full(err.size, np.nan)
    parts = _decompose(ds, truth, hc, inside) if decompose else None
    return err, se, hc.model.name, hc.model.anchored, parts


def _decompose(ds, truth, hc, inside):
    """Fill error by gyro-error part on the `inside` ensembles, degrees (see the module doc)."""
    m = hc.model
    ok = hc.source.values == 0
    t = ds["dday"].values
    coef = dict(zip(m.regressors, m.coef))
    h = np.deg2rad(ds["heading"].values)
    harm = sum(coef.get(k, 0.0) * f for k, f in (("sin_h", np.sin(h)), ("cos_h", np.cos(h)),
                                                 ("sin_2h", np.sin(2 * h)), ("cos_2h", np.cos(2 * h))))
    ve, vn = ship_velocity_from_positions(ds)
    dyn = coef.get("steaming", 0.0) * steaming_error_deg(ve, vn, ds["lat"].values)
    if "schuler" in coef:
        damp = m.schuler_damping_hours if np.isfinite(m.schuler_damping_hours) else 1.5
        dyn = dyn + coef["schuler"] * schuler_regressor_deg(ds, damping_hours=damp)

    def bridge(x):
        return x - np.interp(t, t[ok], x[ok])

    q_dyn = truth["steaming_error"].values + truth["schuler_error"].values
    out = {"harmonic": bridge(harm) - bridge(truth["harmonic_error"].values),
           "dynamic": bridge(dyn) - bridge(q_dyn),
           "wander": -bridge(truth["wander_error"].values),
           "noise": -bridge(truth["gyro_noise"].values)}
    return {k: v[inside] for k, v in out.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--first-seed", type=int, default=500)
    parser.add_argument("--gyro", default="2,2.5,24", help="K,damping_hours,wander_tau_hours")
    parser.add_argument("--slew", type=float, default=90.0,
                        help="station heading slew range, degrees (preset 90; 180: every heading is "
                             "steamed with attitude somewhere)")
    parser.add_argument("--cases", default="2:0,2:2,5:0,5:2,10:0,10:2,10:4,10:6,16:4")
    parser.add_argument("--decompose", action="store_true",
                        help="also print the fill error's rms by gyro-error part")
    args = parser.parse_args()
    gyro = tuple(float(x) for x in args.gyro.split(","))
    cases = [(float(a), int(b)) for a, b in (c.split(":") for c in args.cases.split(","))]
    print(f"gyro: Schuler gain K = {gyro[0]:g}, damping {gyro[1]:g} h, wander tau {gyro[2]:g} h; "
          f"{args.seeds} seeds from {args.first_seed}; station slews ±{args.slew:g}°")
    print(f"{'gap h':>6} {'turns':>5} {'n':>6} {'rms':>7} {'mean':>7} {'p95|e|':>7} "
          f"{'rms/se':>7} {'>2se':>6}  models")
    t0 = time.perf_counter()
    for hours, turns in cases:
        errs, ses, names, parts = [], [], {}, {}
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            e, s, name, anch, split = one(seed, hours, turns, gyro, args.slew, args.decompose)
            for k, v in (split or {}).items():
                parts.setdefault(k, []).append(v)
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
        if parts:
            print("       by part, rms (mean): " + ", ".join(
                f"{k} {np.sqrt(np.mean(np.concatenate(v) ** 2)):.3f} ({np.mean(np.concatenate(v)):+.3f})"
                for k, v in parts.items()), flush=True)
    print(f"elapsed {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
