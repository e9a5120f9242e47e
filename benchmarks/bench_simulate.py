"""Wall time and peak memory of the simulator presets (not a test).

Usage: python benchmarks/bench_simulate.py [--repeat N]
"""

from __future__ import annotations

import argparse
import resource
import time

import adcpkit


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    for preset in ("p10", "modern"):
        times = []
        for seed in range(args.repeat):
            t0 = time.perf_counter()
            ds, _ = adcpkit.simulate.cruise(preset, seed=seed)
            times.append(time.perf_counter() - t0)
        print(f"{preset:7s} {ds.sizes['time']:6d} ensembles x {ds.sizes['depth_cell']} bins: "
              f"best {min(times):.2f} s, mean {sum(times) / len(times):.2f} s over {args.repeat} seeds")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory {peak:.0f} MB")


if __name__ == "__main__":
    main()
