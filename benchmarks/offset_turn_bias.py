"""What a 30-m transducer offset does to the water-track points, and that applying it removes it.

Paired simulations: the same seed with the transducer 30 m forward of the GPS antenna and with
no offset share every noise draw, so per-event phase differences isolate the lever effect.
Printed per turn rate: the turn points' and the acceleration/deceleration points' phase
difference from the no-offset cruise (mean, max |.|), before and after
``apply_transducer_offset``, and the shift of the whole-cruise water-track mean phase.

The set means of the water track telescope to positions at the set ends, so a point is biased
only when the heading changes inside its before or after set: slow turns (the turn spills into
the sets) and heading slews on station next to arrivals and departures.

Run: PYTHONPATH=. python benchmarks/offset_turn_bias.py
"""

from __future__ import annotations

import warnings

import numpy as np

import adcpkit
from adcpkit.core.averaging import average_ensembles
from adcpkit.core.rotation import rotate
from adcpkit.stages.heading import heading_correction
from adcpkit.stages.offset import apply_transducer_offset
from adcpkit.stages.watertrack import watertrack_calibration


def main() -> None:
    warnings.simplefilter("ignore")
    print(f"{'turn rate':>10s} {'seed':>4s} {'case':8s} {'turn dphi mean':>15s} {'max':>6s} "
          f"{'acc/dec dphi mean':>18s} {'max':>6s} {'WT mean dphi':>13s}")
    for rate in (0.5, 0.2, 0.1):
        for seed in (3, 4, 5):
            kw = dict(duration_days=3.0, turn_probability=1.0, turn_rate_deg_s=rate)
            d0, _ = adcpkit.simulate.cruise("modern", seed=seed, **kw)
            d1, _ = adcpkit.simulate.cruise("modern", seed=seed, lever_arm_m=(0.0, 30.0), **kw)
            hc = heading_correction(d1)
            fixed = apply_transducer_offset(d1, 0.0, 30.0, heading_correction=hc)
            res = {k: watertrack_calibration(average_ensembles(rotate(c, dh=hc), 300))
                   for k, c in (("zero", d0), ("before", d1), ("after", fixed))}
            e0 = res["zero"].events
            turn = np.abs(e0["updn"].values) == 2
            for case in ("before", "after"):
                e = res[case].events
                if not np.array_equal(e["i_start"].values, e0["i_start"].values):
                    print(f"{rate:10.1f} {seed:4d} {case:8s} (different events found)")
                    continue
                d = e["ph"].values - e0["ph"].values
                dm = res[case].phase_deg - res["zero"].phase_deg
                print(f"{rate:8.1f}°/s {seed:4d} {case:8s} {d[turn].mean():+15.3f} {np.abs(d[turn]).max():6.3f} "
                      f"{d[~turn].mean():+18.3f} {np.abs(d[~turn]).max():6.3f} {dm:+13.3f}   ({turn.sum()} turns)")


if __name__ == "__main__":
    main()
