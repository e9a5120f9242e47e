"""Wall time and peak memory of the whole calibration chain (not a test).

Heading correction, bottom track, water track (with re-averaging to 5 min), combination,
rotation and the check, on a simulated 30-day cruise with 1-minute ensembles (43,200 x 60 bins).

With ``--stages``: also each stage alone, best of N (the heading correction on the 1-min
ensembles; the bottom track on them, rotated by the true dh; the water track on them averaged
to 5 minutes). These are the stage budgets that unit tests do not time: heading < 1 s,
bottom track < 1 s, water track < 1.5 s.

Usage: python benchmarks/bench_chain.py [--repeat N] [--stages]
"""

from __future__ import annotations

import argparse
import resource
import time
import tracemalloc
import warnings

import adcpkit
from adcpkit.chain.calibration import calibrate

BT_RUNS_1MIN = ((284.556308, 105, 60.0), (284.865752, 48, 60.0), (312.11056, 71, 60.0),
                (312.196563, 163, 60.0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--stages", action="store_true", help="also time each stage alone")
    args = parser.parse_args()
    cruise, truth = adcpkit.simulate.cruise("p10", seed=0, ensemble_seconds=60.0, bt_runs=BT_RUNS_1MIN)
    print(f"cruise: {cruise.sizes['time']} ensembles x {cruise.sizes['depth_cell']} bins, "
          f"{cruise.sizes.get('attitude_time', 0)} attitude samples")
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    times = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            result = calibrate(cruise)
            times.append(time.perf_counter() - t0)
        tracemalloc.start()
        calibrate(cruise)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        if args.stages:
            stages(cruise, truth, args.repeat)
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"calibrate: best {min(times):.2f} s, mean {sum(times) / len(times):.2f} s over {args.repeat} runs")
    print(f"peak memory allocated by the chain (tracemalloc): {peak / 2**20:.0f} MB; "
          f"process peak RSS {rss1:.0f} MB (after simulating: {rss0:.0f} MB)")
    print(f"A = {result.amplitude:.4f} +/- {result.amplitude_se:.4f}, phi = {result.phase_deg:.3f} +/- "
          f"{result.phase_se_deg:.3f} deg; check A = {result.check.amplitude:.4f}, "
          f"phi = {result.check.phase_deg:.3f} deg")


def stages(cruise, truth, repeat: int) -> None:
    """Best-of-`repeat` wall time of each stage alone, printed against its budget."""
    from adcpkit.core.averaging import average_ensembles
    from adcpkit.core.rotation import rotate
    from adcpkit.stages.bottomtrack import bottomtrack_calibration
    from adcpkit.stages.heading import heading_correction
    from adcpkit.stages.watertrack import watertrack_calibration

    rot = rotate(cruise, dh=truth["dh"])
    avg = average_ensembles(rot, 300)
    cases = (("heading_correction, 1-min month", lambda: heading_correction(cruise), 1.0),
             ("bottomtrack_calibration, 1-min month", lambda: bottomtrack_calibration(rot), 1.0),
             ("watertrack_calibration, 5-min averages", lambda: watertrack_calibration(avg, average_seconds=None), 1.5))
    for name, func, budget in cases:
        best = float("inf")
        for _ in range(repeat):
            t0 = time.perf_counter()
            func()
            best = min(best, time.perf_counter() - t0)
        print(f"{name}: best {best:.2f} s of {repeat} (budget {budget:g} s)")


if __name__ == "__main__":
    main()
