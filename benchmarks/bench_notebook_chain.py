"""Wall and CPU time of the notebook chain, before and after (not a test).

Runs, in one go and interleaved (so both see the same machine load):

- ``adcpkit run`` on the p10 sample, as a new user would (a fresh process each time):
  *before* = one papermill kernel per notebook with PNG and PDF figures (the old behaviour,
  ``engine: papermill``, ``figure_formats: [png, pdf]``); *after* = the chain in one kernel,
  PNG only (today's defaults);
- ``adcpkit batch`` of N cruises (the p10 sample under N cruise ids) at 2 workers, before and
  after, reporting the wall time per cruise (batch wall / N) and each cruise's own wall time.

CPU time is user + system of the command and its children (kernels, workers): on a loaded
machine the wall time grows with the load, the CPU time much less, so both are printed with the
load average.

Usage: python benchmarks/bench_notebook_chain.py [--repeat 2] [--batch 10] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(cmd: list[str], env: dict) -> tuple[float, float]:
    c0, t0 = _cpu_children(), time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - c0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return wall, cpu


VARIANTS = {
    "before (papermill, kernel per notebook, PNG+PDF)": {"engine": "papermill", "figure_formats": ["png", "pdf"]},
    "after (one kernel, PNG)": {"engine": "kernel", "figure_formats": ["png"]},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=2, help="runs of each single-cruise variant")
    parser.add_argument("--batch", type=int, default=10, help="cruises in the batch (0: no batch)")
    parser.add_argument("--workers", type=int, default=2, help="batch workers")
    args = parser.parse_args()
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    py = [sys.executable, "-m", "adcpkit"]
    print(f"machine: {os.cpu_count()} CPUs, load average at start {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory(prefix="bench-chain-") as tmp:
        tmp = Path(tmp)
        results = {name: [] for name in VARIANTS}
        for i in range(args.repeat):
            for name, extra in VARIANTS.items():
                cfg = tmp / f"single_{len(results[name])}_{extra['engine']}.yaml"
                cfg.write_text(yaml.safe_dump({"cruise": "sample:p10", "cruise_id": cfg.stem,
                                               "runs_dir": str(tmp / "runs"), **extra}))
                wall, cpu = _timed([*py, "run", str(cfg), "--no-progress"], env)
                results[name].append((wall, cpu, os.getloadavg()[0]))
        if args.repeat:
            print("p10 chain, `adcpkit run` (fresh process; wall s / CPU s / load average):")
        for name, rows in ((n, r) for n, r in results.items() if r):
            cells = ", ".join(f"{w:.1f} / {c:.1f} / {ld:.1f}" for w, c, ld in rows)
            print(f"  {name}: best wall {min(r[0] for r in rows):.1f} s, best CPU "
                  f"{min(r[1] for r in rows):.1f} s  [{cells}]")
        if args.batch:
            print(f"batch of {args.batch} p10 cruises at {args.workers} workers:")
            for name, extra in VARIANTS.items():
                d = tmp / f"batch_{extra['engine']}"
                d.mkdir()
                paths = []
                for k in range(args.batch):
                    p = d / f"c{k:02d}.yaml"
                    p.write_text(yaml.safe_dump({"cruise": "sample:p10", "cruise_id": f"c{k:02d}",
                                                 "runs_dir": str(d / "runs"), **extra}))
                    paths.append(str(p))
                wall, cpu = _timed([*py, "batch", *paths, "--workers", str(args.workers),
                                    "--summary", str(d / "summary.csv")], env)
                own = [json.loads((d / "runs" / f"c{k:02d}" / "summary.json").read_text())["wall_time_s"]
                       for k in range(args.batch)]
                print(f"  {name}: {wall:.1f} s wall, {wall / args.batch:.1f} s per cruise "
                      f"(each cruise's own wall time {min(own):.1f}-{max(own):.1f} s, median "
                      f"{sorted(own)[len(own) // 2]:.1f} s); CPU {cpu:.1f} s, {cpu / args.batch:.1f} s "
                      f"per cruise; load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
