"""Monte Carlo of the transducer-offset significance test (adcpkit.stages.offset, issue 21 §2).

The strength of an offset estimate is judged by the joint Wald test of "no offset" (χ² on 2
dof, p = exp(−χ²/2), significant at alpha = 0.01), not by its SE. This script measures, per
cruise family:

- without an offset (lever arm 0): the false-alarm rate (fraction "significant"; 0.01 expected
  with honest SEs, less with conservative ones) and the z-score scatter of each component;
- with an offset: the power (fraction "significant") and the same z-scores about the truth.

"signif." is the fraction significant by the test the package uses (Hotelling's small-sample
form for the number of turns), "chi2(2)" the fraction a plain χ²₂ reference would flag.

Families differ in form, not only in parameters: 1-s GPS cruises of 1 day (few turns) and of 5
days with a sharp turn on every leg (modern preset), the same with a large calibration error
(A = 1.02, φ = 4°: the joint fit must absorb it), and the SA-era p10 preset (5-min ensembles,
AR(1) GPS error of ~50 m). The worst false-alarm rate is printed last.

Run: PYTHONPATH=. python benchmarks/mc_offset_significance.py [n_seeds [family]] (default 20
seeds; the p10 family runs a quarter of them, each costs ~25 s; `family`: only the families
whose label contains it)
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np

import adcpkit
from adcpkit.stages import heading, offset

FAMILIES = [
    # label, preset, simulator options, true (starboard, forward) m, share of n_seeds
    ("modern 1 d, no offset", "modern", dict(duration_days=1.0), (0.0, 0.0), 1.0),
    ("modern 5 d turns, no offset", "modern", dict(duration_days=5.0, turn_probability=1.0), (0.0, 0.0), 0.5),
    ("modern 1 d, A 1.02 phi 4, no offset", "modern",
     dict(duration_days=1.0, amplitude=1.02, transducer_phase_deg=4.0), (0.0, 0.0), 1.0),
    ("p10 (SA-era GPS), no offset", "p10", {}, (0.0, 0.0), 0.25),
    ("modern 1 d, offset (8, -35)", "modern", dict(duration_days=1.0), (8.0, -35.0), 0.5),
    ("modern 1 d, offset (2, -3)", "modern", dict(duration_days=1.0), (2.0, -3.0), 0.5),
    ("modern 5 d turns, offset (2, -3)", "modern", dict(duration_days=5.0, turn_probability=1.0),
     (2.0, -3.0), 0.5),
]


def _interval(k: int, n: int) -> tuple[float, float]:
    """Wilson 95 % interval of a binomial fraction k/n."""
    if n == 0:
        return float("nan"), float("nan")
    z, p = 1.96, k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def main(n_seeds: int = 20, only: str = "") -> None:
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    print(f"{'family':38s} {'seeds':>5s} {'signif.':>8s} {'95 % interval':>15s} {'chi2(2)':>8s} "
          f"{'z dx mean/std':>14s} {'z dy mean/std':>14s} {'SE dx':>6s} {'SE dy':>6s} {'turns':>9s}")
    worst = (0.0, "")
    for family, (label, preset, options, truth, share) in enumerate(FAMILIES):
        if only and only not in label:
            continue
        n = max(3, int(round(n_seeds * share)))
        rows = []
        for seed in range(n):  # independent seeds per family
            ds, _ = adcpkit.simulate.cruise(preset, seed=1000 * (family + 1) + seed, lever_arm_m=truth, **options)
            hc = heading.heading_correction(ds)
            r = offset.transducer_offset(ds, heading_correction=hc)
            if not r.usable:
                rows.append((np.nan, np.nan, np.nan, np.nan, False, r.n_turns, False))
                continue
            plain = np.exp(-0.5 * r.chi2) < offset.OFFSET_ALPHA  # the chi2(2) reference, for comparison
            rows.append(((r.starboard_m - truth[0]) / r.starboard_se_m, (r.forward_m - truth[1]) / r.forward_se_m,
                         r.starboard_se_m, r.forward_se_m, r.significant, r.n_turns, plain))
        a = np.array(rows, dtype=float)
        k = int(np.nansum(a[:, 4]))
        lo, hi = _interval(k, n)
        zx, zy = a[:, 0][np.isfinite(a[:, 0])], a[:, 1][np.isfinite(a[:, 1])]
        print(f"{label:38s} {n:5d} {k / n:8.3f} {f'[{lo:.3f}, {hi:.3f}]':>15s} {np.nanmean(a[:, 6]):8.3f} "
              f"{f'{zx.mean():+.2f}/{zx.std(ddof=1):.2f}':>14s} {f'{zy.mean():+.2f}/{zy.std(ddof=1):.2f}':>14s} "
              f"{np.nanmean(a[:, 2]):6.2f} {np.nanmean(a[:, 3]):6.2f} "
              f"{f'{int(np.min(a[:, 5]))}-{int(np.max(a[:, 5]))}':>9s}", flush=True)
        if truth == (0.0, 0.0) and k / n >= worst[0]:
            worst = (k / n, label)
    print(f"\nworst false-alarm rate (alpha = {offset.OFFSET_ALPHA}): {worst[0]:.3f} ({worst[1]})")
    print(f"wall time {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20, sys.argv[2] if len(sys.argv) > 2 else "")
