"""Wall time and peak memory of the whole calibration chain (not a test).

Heading correction, bottom track, water track (with re-averaging to 5 min), combination,
rotation and the check, on a simulated 30-day cruise with 1-minute ensembles (43,200 x 60 bins).

Usage: python benchmarks/bench_chain.py [--repeat N]
"""

from __future__ import annotations

import argparse
import resource
import time
import tracemalloc
import warnings

import adcpkit
from adcpkit.calibration import calibrate

BT_RUNS_1MIN = ((284.556308, 105, 60.0), (284.865752, 48, 60.0), (312.11056, 71, 60.0),
                (312.196563, 163, 60.0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    cruise, _ = adcpkit.simulate.cruise("p10", seed=0, ensemble_seconds=60.0, bt_runs=BT_RUNS_1MIN)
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
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"calibrate: best {min(times):.2f} s, mean {sum(times) / len(times):.2f} s over {args.repeat} runs")
    print(f"peak memory allocated by the chain (tracemalloc): {peak / 2**20:.0f} MB; "
          f"process peak RSS {rss1:.0f} MB (after simulating: {rss0:.0f} MB)")
    print(f"A = {result.amplitude:.4f} +/- {result.amplitude_se:.4f}, phi = {result.phase_deg:.3f} +/- "
          f"{result.phase_se_deg:.3f} deg; check A = {result.check.amplitude:.4f}, "
          f"phi = {result.check.phase_deg:.3f} deg")


if __name__ == "__main__":
    main()
