"""Monte-Carlo comparison of bottom-track estimators on simulated segments (not a test).

Per seed: a 2-day p10-preset cruise with two BT runs after the initial transit (21 x 5-min and
163 x 1-min ensembles, SA-era GPS at the ensemble ends), rotated with the true dh (a perfect
heading correction), so the truth is (A_bt, phi + beta). Estimators on the same segments:

- LS displacement: adcpkit default, [P10] eq. (4.3)-(4.5), with the AR(1)-inflated SE;
- LS velocity: eq. (4.1)-(4.2);
- Btplot mean / median: CODAS ``Btplot`` per-interval ratio and angle, edited (§4.4).

Prints RMSE, bias and (for LS) the mean reported SE per estimator and run.

Usage: python benchmarks/mc_bottomtrack.py [--seeds N] [--first-seed S]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import adcpkit
from adcpkit.bottomtrack import bottomtrack_calibration
from adcpkit.rotation import rotate

RUNS = ((284.6, 21, 300.0), (284.8, 163, 60.0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=32)
    parser.add_argument("--first-seed", type=int, default=1000)
    args = parser.parse_args()
    err: dict[tuple[str, str], list[tuple[float, float, float, float]]] = {}
    t0 = time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        ds, truth = adcpkit.simulate.cruise("p10", seed=seed, duration_days=2.0, bt_runs=RUNS)
        rot = rotate(ds, dh=truth["dh"])
        phi, amp = truth.attrs["phase_deg"], truth.attrs["amplitude_bt"]
        disp = bottomtrack_calibration(rot)
        vel = bottomtrack_calibration(rot, method="velocity", btplot=False)
        for d, v in zip(disp.fits, vel.fits):
            run = f"{d.n_ensembles} x {d.ensemble_seconds / 60:.0f} min"
            b = d.btplot
            rows = {
                "LS displacement": (d.fit.phase_deg, d.fit.amplitude, d.fit.phase_se_deg, d.fit.amplitude_se),
                "LS velocity": (v.fit.phase_deg, v.fit.amplitude, v.fit.phase_se_deg, v.fit.amplitude_se),
                "Btplot mean": (b.phase_mean_deg, b.amplitude_mean, np.nan, np.nan),
                "Btplot median": (b.phase_median_deg, b.amplitude_median, np.nan, np.nan),
            }
            for name, (p, a, sp, sa) in rows.items():
                err.setdefault((run, name), []).append((p - phi, a - amp, sp, sa))
    elapsed = time.perf_counter() - t0
    print(f"{args.seeds} seeds ({args.first_seed}..{args.first_seed + args.seeds - 1}), "
          f"perfect heading correction, {elapsed:.1f} s")
    head = (f"{'run':14s} {'estimator':16s} {'RMSE phi':>9s} {'bias phi':>9s} {'mean SE':>8s} "
            f"{'RMSE A':>8s} {'bias A':>8s} {'mean SE':>8s}")
    print(head)
    print("-" * len(head))
    for (run, name), vals in err.items():
        e = np.array(vals)
        rp, ra = np.sqrt(np.mean(e[:, 0] ** 2)), np.sqrt(np.mean(e[:, 1] ** 2))
        sp = f"{np.mean(e[:, 2]):8.4f}" if np.isfinite(e[:, 2]).all() else f"{'-':>8s}"
        sa = f"{np.mean(e[:, 3]):8.5f}" if np.isfinite(e[:, 3]).all() else f"{'-':>8s}"
        print(f"{run:14s} {name:16s} {rp:9.4f} {np.mean(e[:, 0]):+9.4f} {sp} "
              f"{ra:8.5f} {np.mean(e[:, 1]):+8.5f} {sa}")
    print("phi in degrees (counter-clockwise); A dimensionless; SE = reported (LS: AR(1)-inflated; "
          "velocity: white-noise formula with the AR(1) factor of its own residuals)")


if __name__ == "__main__":
    main()
