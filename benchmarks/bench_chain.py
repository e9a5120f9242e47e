"""Wall time of the calibration chain, in units of a fixed numpy workload timed in the same run
(not a test).

Issue 19 §1: ``calibrate`` in linear time. Each time is printed in seconds and as a multiple of
:func:`numpy_workload` (sorting, interpolation, searches and ufuncs on 1.5 M floats: 0.3 s of CPU
on the 2-core machine the targets were set on), best of ``--repeat`` runs each, so that
the ratios hold on a shared machine. Cases and targets:

- ``p10``: the p10 sample (``data/sample/p10.nc``: 30 days of 5-min ensembles, SA-era fixes at
  the ensemble ends, four BT segments): ≤ 1.0 s where the workload takes 0.3 s, **3.3 units**;
- ``11 d``: ``modern`` preset, 11 days, 1-Hz fixes and attitude, 2-min ensembles and one BT run
  of 60 × 2 min every 0.9 day (12 runs; 7,920 ensembles, 0.95 M fixes): ≤ 2.5 s there,
  **8.3 units**;
- ``40 d``: the same survey for 40 days (44 runs, 3.5 M fixes): ≤ **4 ×** the 11-day time (3.64
  is linear).

``--baseline REV``: the same cases, on the same files (the cruises are simulated once by this
checkout and written to netCDF), with the adcpkit of git revision REV (``git archive`` into a
temporary directory, run in a subprocess with it first on ``PYTHONPATH``; 4df5e66 is the
revision issue 19 was measured on), side by side, and the largest relative difference of the
Table 3 numbers and the final A, φ and SEs of the two samples (``p10``, ``modern``) between the
two. ``--dense``: also time each case with the bottom track's dense REML
(``GpsNoise.reml_grid_dense``, the O(M³) reference) in place of the O(M) one.

``--month [--stages]``: instead, the earlier chain benchmark: wall time and peak memory on a
simulated 30-day cruise with 1-minute ensembles (43,200 × 60 bins); with ``--stages`` each stage
alone (budgets: heading < 1 s, bottom track < 1 s, water track < 1.5 s).

Usage: python benchmarks/bench_chain.py [--repeat N] [--baseline REV] [--dense] [--cases p10,11d,40d]
       python benchmarks/bench_chain.py --month [--stages] [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: The targets of issue 19 §1, in workload units (1.0 s and 2.5 s where the workload takes 0.3 s).
TARGET_UNITS = {"p10": 1.0 / 0.3, "11d": 2.5 / 0.3}
#: Largest 40-day / 11-day time ratio (linear cost: 40/11 = 3.64).
TARGET_LINEAR = 4.0

BT_RUNS_1MIN = ((284.556308, 105, 60.0), (284.865752, 48, 60.0), (312.11056, 71, 60.0),
                (312.196563, 163, 60.0))


def numpy_workload() -> float:
    """A fixed numpy workload (single-threaded: sort, interpolation, searches, ufuncs and
    reductions on 1.5 M floats), the unit of time of this benchmark."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal(1_500_000)
    t = np.cumsum(rng.uniform(0.5, 1.5, x.size))
    tq = np.sort(rng.uniform(t[0], t[-1], x.size // 2))
    acc = 0.0
    for _ in range(2):
        y = np.sort(x)
        acc += float(np.interp(tq, t, y).sum())
        acc += float(np.exp(-np.abs(x)).sum())
        acc += int(np.searchsorted(t, tq).sum())
        acc += float(np.add.reduceat(x, np.arange(0, x.size, 100)).sum())
        acc += float(np.cumsum(x * x).sum())
    return acc


def survey(days: float):
    """The 11-day (or `days`) survey of the module docstring: (cruise, truth)."""
    import adcpkit

    runs = tuple((150.3 + 0.9 * k, 60, 120.0) for k in range(int(days / 0.9)))
    return adcpkit.simulate.cruise("modern", seed=0, duration_days=float(days), ensemble_seconds=120.0,
                                   bt_runs=runs)


def sample_numbers(name: str) -> dict[str, float]:
    """Every Table 3 number (A, φ, their SEs, rms, rotated and unrotated) and the final A, φ and
    SEs of ``calibrate`` on sample `name`, by key (the attribute names of both layouts)."""
    import xarray as xr

    import adcpkit

    path = ROOT / "data" / "sample" / f"{name}.nc"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = adcpkit.calibrate(xr.load_dataset(path))
    out = {f"final.{k}": float(getattr(res, k))
           for k in ("amplitude", "amplitude_se", "phase_deg", "phase_se_deg")}
    for i, row in enumerate(res.bottomtrack.fits):
        for tag, fit in (("rot", row.fit), ("unrot", row.fit_unrotated)):
            for k in ("amplitude", "phase_deg", "amplitude_se", "phase_se_deg", "rms_2d_m"):
                out[f"bt{i}.{tag}.{k}"] = float(getattr(fit, k))
    return out


def time_cases(files: dict[str, str], repeat: int, dense: bool = False) -> dict:
    """Best-of-`repeat` wall times (s) of the workload and of ``calibrate`` on each file,
    interleaved (workload, then every case, `repeat` times), and under ``"cpu"`` the best CPU
    times of the process (s, every thread); with `dense` the BT REML by dense Cholesky."""
    import xarray as xr

    import adcpkit

    cruises = {name: xr.load_dataset(path) for name, path in files.items()}
    if dense:
        from adcpkit.stages.bottomtrack.noise import GpsNoise
        GpsNoise.reml_grid = GpsNoise.reml_grid_dense
    best = {"workload": np.inf, **{name: np.inf for name in cruises}}
    cpu = dict(best)

    def run(name, func):
        t0, c0 = time.perf_counter(), time.process_time()
        func()
        best[name] = min(best[name], time.perf_counter() - t0)
        cpu[name] = min(cpu[name], time.process_time() - c0)

    numpy_workload()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        adcpkit.calibrate(next(iter(cruises.values())))  # warm-up: imports, caches
        for _ in range(repeat):
            run("workload", numpy_workload)
            for name, ds in cruises.items():
                run(name, lambda: adcpkit.calibrate(ds))
    return {**best, "cpu": cpu}


def worker(args) -> None:
    """``--worker``: time the cases of the JSON file list and print JSON (the adcpkit on the path
    is whichever ``PYTHONPATH`` gives: the baseline's)."""
    import adcpkit

    files = json.loads(args.worker)
    out = {"adcpkit": str(Path(adcpkit.__file__).parent), "times": time_cases(files, args.repeat)}
    out["numbers"] = {name: sample_numbers(name) for name in ("p10", "modern")}
    print(json.dumps(out))


def baseline(rev: str, files: dict[str, str], repeat: int) -> dict:
    """The worker's output for the adcpkit of git revision `rev` (module docstring)."""
    tmp = Path(tempfile.mkdtemp(prefix="adcpkit-chain-baseline-"))
    try:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "adcpkit"], capture_output=True,
                                 check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
        env = dict(os.environ, PYTHONPATH=str(tmp), MPLBACKEND="Agg")
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(files),
                               "--repeat", str(repeat)], capture_output=True, text=True, env=env, cwd=str(tmp))
        if proc.returncode:
            raise RuntimeError(f"baseline {rev} failed:\n{proc.stderr[-3000:]}")
        out = json.loads(proc.stdout.strip().splitlines()[-1])
        if not out["adcpkit"].startswith(str(tmp)):
            raise RuntimeError(f"the baseline imported {out['adcpkit']}, not the archive of {rev}")
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def largest_difference(a: dict, b: dict) -> tuple[float, str]:
    """Largest relative difference between the numbers of `a` and `b` (NaN in both: equal)."""
    worst, where = 0.0, "-"
    for key in sorted(set(a) | set(b)):
        x, y = a.get(key, np.nan), b.get(key, np.nan)
        if np.isnan(x) and np.isnan(y):
            continue
        rel = abs(x - y) / abs(x) if x else abs(y)
        if not rel <= worst:
            worst, where = rel, key
    return worst, where


def report(now: dict, label: str, before: dict | None = None, before_label: str = "") -> None:
    """Print the wall times, their units (and the CPU-time units), and the targets."""
    w = now["workload"]
    print(f"numpy workload: {w:.3f} s wall, {now['cpu']['workload']:.3f} s CPU ({label})" +
          (f"; {before['workload']:.3f} s, {before['cpu']['workload']:.3f} s ({before_label})" if before else ""))
    head = f"{'case':6s} {'now s':>7s} {'units':>6s} {'(CPU)':>6s}"
    if before:
        head += f" {'before s':>9s} {'units':>6s} {'(CPU)':>6s} {'speed-up':>8s}"
    print(head + f" {'target':>14s}")

    def units(d, name):
        return d[name] / d["workload"], d["cpu"][name] / d["cpu"]["workload"]

    for name in [k for k in now if k not in ("workload", "cpu")]:
        u, uc = units(now, name)
        line = f"{name:6s} {now[name]:7.2f} {u:6.2f} {uc:6.2f}"
        if before and name in before:
            b, bc = units(before, name)
            line += f" {before[name]:9.2f} {b:6.2f} {bc:6.2f} {b / u:7.1f}x"
        target = TARGET_UNITS.get(name)
        if target is not None:
            line += f" {'<= %.1f units' % target:>14s} {'ok' if u <= target else 'MISSED'}"
        print(line)
    if "11d" in now and "40d" in now:
        ratio = now["40d"] / now["11d"]
        print(f"40 d / 11 d: {ratio:.2f} wall, {now['cpu']['40d'] / now['cpu']['11d']:.2f} CPU (linear 3.64; "
              f"target <= {TARGET_LINEAR:g}) {'ok' if ratio <= TARGET_LINEAR else 'MISSED'}" +
              (f"; before {before['40d'] / before['11d']:.2f}" if before and "40d" in before else ""))


def targets(args) -> None:
    """The issue 19 §1 cases, with the baseline and the dense REML when asked."""
    cases = args.cases.split(",")
    tmp = Path(tempfile.mkdtemp(prefix="adcpkit-chain-"))
    try:
        files = {}
        for name in cases:
            if name == "p10":
                files[name] = str(ROOT / "data" / "sample" / "p10.nc")
                continue
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ds, _ = survey(float(name.rstrip("d")))
            files[name] = str(tmp / f"{name}.nc")
            ds.to_netcdf(files[name])
            print(f"{name}: {ds.sizes['time']} ensembles, {ds.sizes['fix_time']} fixes, "
                  f"{ds.sizes['attitude_time']} attitude samples (simulated and written in "
                  f"{time.perf_counter() - t0:.0f} s)", flush=True)
            del ds
        now = time_cases(files, args.repeat)
        before = label = None
        if args.baseline:
            before = baseline(args.baseline, files, args.repeat)
            label = f"adcpkit {args.baseline}"
        report(now, "this checkout", before and before["times"], label or "")
        if args.dense:
            code = ("import json, sys; sys.path.insert(0, %r); import bench_chain as b; "
                    "print(json.dumps(b.time_cases(json.loads(sys.argv[1]), %d, dense=True)))"
                    % (str(Path(__file__).resolve().parent), args.repeat))
            proc = subprocess.run([sys.executable, "-c", code, json.dumps(files)], capture_output=True,
                                  text=True, check=True, env=dict(os.environ, MPLBACKEND="Agg"))
            print("\nthe same with the dense REML (GpsNoise.reml_grid_dense) as before:")
            report(now, "this checkout", json.loads(proc.stdout.strip().splitlines()[-1]), "dense REML run")
        if before:
            for name in ("p10", "modern"):
                rel, key = largest_difference(sample_numbers(name), before["numbers"][name])
                print(f"sample {name}: largest relative difference of the Table 3 and final numbers "
                      f"from {args.baseline}: {rel:.1e} ({key})")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def month(args) -> None:
    """The 30-day, 1-minute-ensemble chain with memory (module docstring, ``--month``)."""
    import resource
    import tracemalloc

    import adcpkit
    from adcpkit.chain.calibration import calibrate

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--cases", default="p10,11d,40d", help="comma-separated: p10, 11d, 40d (or Nd)")
    parser.add_argument("--baseline", default=None, help="git revision to compare against (e.g. 4df5e66)")
    parser.add_argument("--dense", action="store_true", help="also time the dense REML path")
    parser.add_argument("--month", action="store_true", help="the 30-day 1-min chain with memory instead")
    parser.add_argument("--stages", action="store_true", help="with --month: also time each stage alone")
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args)
    elif args.month:
        month(args)
    else:
        targets(args)


if __name__ == "__main__":
    main()
