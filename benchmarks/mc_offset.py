"""Monte Carlo of the transducer-offset estimators (adcpkit.stages.offset), behind the default choice.

For each seed a modern-preset cruise (1-s GPS, sigma 3 m) of 5 days with a sharp turn on every
leg and the transducer at (8, -35) m (starboard, forward) from the antenna is simulated; the
offset is estimated with the joint robust fit and with the CODAS regression, each with 1 and 2
differences. Printed per estimator: mean error, scatter of the error, mean formal SE and the
mean and std of the z-scores (error / SE) for both components. A second scenario has a large
calibration error (A = 1.02, phi = 4 deg), which the CODAS regression (A e^{i phi} fixed at 1)
leaves in its residual.

Run: PYTHONPATH=. python benchmarks/mc_offset.py [n_seeds]
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np

import adcpkit
from adcpkit.stages import heading, offset

TRUE = (8.0, -35.0)
SCENARIOS = {
    "modern, A 1.0061, phi -1.35 deg": {},
    "modern, A 1.02, phi +4 deg": dict(amplitude=1.02, transducer_phase_deg=4.0),
}
ESTIMATORS = [("joint", 1), ("joint", 2), ("codas", 1), ("codas", 2)]


def main(n_seeds: int = 12) -> None:
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    for label, extra in SCENARIOS.items():
        rows = {k: [] for k in ESTIMATORS}
        turns = []
        for seed in range(n_seeds):
            ds, _ = adcpkit.simulate.cruise("modern", seed=seed, lever_arm_m=TRUE, duration_days=5.0,
                                            turn_probability=1.0, **extra)
            hc = heading.heading_correction(ds)
            for method, nd in ESTIMATORS:
                r = offset.transducer_offset(ds, heading_correction=hc, method=method, ndiff=nd)
                rows[(method, nd)].append((r.starboard_m - TRUE[0], r.forward_m - TRUE[1],
                                           r.starboard_se_m, r.forward_se_m))
                turns.append(r.n_turns)
        print(f"\n{label}: {n_seeds} seeds, truth (starboard, forward) = {TRUE} m, "
              f"turns per cruise {min(turns)}-{max(turns)}")
        print(f"{'estimator':12s} {'bias dx':>8s} {'sd dx':>7s} {'SE dx':>7s} {'z dx':>11s} "
              f"{'bias dy':>8s} {'sd dy':>7s} {'SE dy':>7s} {'z dy':>11s}  rms err")
        for key, vals in rows.items():
            a = np.array(vals)
            z = a[:, :2] / a[:, 2:]
            rms = np.sqrt(np.mean(a[:, 0] ** 2 + a[:, 1] ** 2))
            print(f"{key[0]:6s} n={key[1]}  {a[:, 0].mean():8.2f} {a[:, 0].std(ddof=1):7.2f} {a[:, 2].mean():7.2f} "
                  f"{z[:, 0].mean():+5.2f}/{z[:, 0].std(ddof=1):4.2f} {a[:, 1].mean():8.2f} {a[:, 1].std(ddof=1):7.2f} "
                  f"{a[:, 3].mean():7.2f} {z[:, 1].mean():+5.2f}/{z[:, 1].std(ddof=1):4.2f}  {rms:6.2f} m")
    print(f"\nwall time {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 12)
