"""Wall and CPU time of the notebook chain and of ``adcpkit verify``, before and after (not a test).

Runs, in one go and interleaved (so both see the same machine load), as a new user would (a fresh
``python -m adcpkit`` process each time, today's defaults: one kernel, PNG figures):

- ``adcpkit run`` on the p10 sample;
- ``adcpkit verify`` of that run folder (checksums, then the chain rerun into a temporary folder
  and its numbers compared);

for the working tree ("after") and, with ``--baseline REV``, for the tree of git revision REV
("before", extracted with ``git archive`` and imported by path: PYTHONPATH and the working folder
point at it, so its own notebooks and sample run). Optionally (``--batch N``) ``adcpkit batch`` of
N cruises (the p10 sample under N cruise ids) at ``--workers`` workers, after only.

The kernels draw their figures with the backend a new user's kernel has (``MPLBACKEND`` unset:
the inline backend, figures shown in the executed notebooks); ``--backend agg`` sets
``MPLBACKEND=Agg`` for the commands and their kernels (no figure in the executed notebooks, as
this benchmark measured before its ``--backend`` option).

CPU time is user + system of the command and its children (kernels, workers): on a loaded machine
the wall time grows with the load, the CPU time much less, so both are printed with the load
average. Targets (issue 19): p10 chain <= 8 s; verify <= 1.5 x the chain.

Usage: python benchmarks/bench_notebook_chain.py [--baseline 4df5e66] [--repeat 2] [--batch 0]
                                                 [--workers 2] [--backend inline|agg]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(cmd: list[str], env: dict, cwd: Path) -> tuple[float, float]:
    c0, t0 = _cpu_children(), time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=str(cwd))
    wall, cpu = time.perf_counter() - t0, _cpu_children() - c0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return wall, cpu


def _extract(rev: str) -> Path:
    tmp = Path(tempfile.mkdtemp(prefix="adcpkit-chain-baseline-"))
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
    return tmp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--baseline", default=None, help="git revision to compare against (e.g. 4df5e66)")
    parser.add_argument("--repeat", type=int, default=2, help="runs of each tree")
    parser.add_argument("--batch", type=int, default=0, help="cruises in the batch (0: no batch)")
    parser.add_argument("--workers", type=int, default=2, help="batch workers")
    parser.add_argument("--backend", choices=("inline", "agg"), default="inline",
                        help="the kernels' matplotlib backend: inline (MPLBACKEND unset, a new user's) or agg")
    args = parser.parse_args()

    def env_for(tree: Path) -> dict:
        env = dict(os.environ, PYTHONPATH=str(tree))
        env.pop("MPLBACKEND", None)
        if args.backend == "agg":
            env["MPLBACKEND"] = "Agg"
        return env

    trees = {"after": ROOT}
    if args.baseline:
        trees = {"before": _extract(args.baseline), "after": ROOT}
    load = " ".join(open("/proc/loadavg").read().split()[:3])
    print(f"machine: {os.cpu_count()} CPUs, load average at start {load}; "
          f"before = {args.baseline or '-'}, after = working tree; kernels' backend: {args.backend}")
    rows: dict = {k: [] for k in trees}
    try:
        with tempfile.TemporaryDirectory(prefix="bench-chain-") as tmp:
            tmp = Path(tmp)
            for i in range(args.repeat):
                for label, tree in trees.items():
                    env = env_for(tree)
                    py = [sys.executable, "-m", "adcpkit"]
                    cfg = tmp / f"{label}_{i}.yaml"
                    cfg.write_text(yaml.safe_dump({"cruise": "sample:p10", "cruise_id": cfg.stem,
                                                   "runs_dir": str(tmp / "runs")}))
                    run = _timed([*py, "run", str(cfg), "--no-progress"], env, tree)
                    run_dir = tmp / "runs" / cfg.stem
                    ver = _timed([*py, "verify", str(run_dir), "--no-progress"], env, tree)
                    rows[label].append((run, ver, os.getloadavg()[0]))
                    print(f"  {label} run {i + 1}: chain {run[0]:.1f} s wall / {run[1]:.1f} s CPU, verify "
                          f"{ver[0]:.1f} s / {ver[1]:.1f} s CPU (load {rows[label][-1][2]:.1f})", flush=True)
            print("p10 chain and verify, fresh processes (best of the runs; wall s / CPU s):")
            print(f"  {'':8s} {'chain':>14s} {'verify':>14s} {'verify/chain':>13s}")
            for label, rs in rows.items():
                cw, cc = min(r[0][0] for r in rs), min(r[0][1] for r in rs)
                vw, vc = min(r[1][0] for r in rs), min(r[1][1] for r in rs)
                print(f"  {label:8s} {cw:6.1f} / {cc:5.1f} {vw:6.1f} / {vc:5.1f} {vw / cw:8.2f} wall "
                      f"(target: chain <= 8 s, verify <= 1.5 x chain)")
            if "before" in rows:
                b, a = rows["before"], rows["after"]
                print(f"  speed-up of the chain: {min(r[0][0] for r in b) / min(r[0][0] for r in a):.2f}x wall, "
                      f"{min(r[0][1] for r in b) / min(r[0][1] for r in a):.2f}x CPU; of verify: "
                      f"{min(r[1][0] for r in b) / min(r[1][0] for r in a):.2f}x wall")
            if args.batch:
                env = env_for(ROOT)
                d = tmp / "batch"
                d.mkdir()
                paths = []
                for k in range(args.batch):
                    p = d / f"c{k:02d}.yaml"
                    p.write_text(yaml.safe_dump({"cruise": "sample:p10", "cruise_id": f"c{k:02d}",
                                                 "runs_dir": str(d / "runs")}))
                    paths.append(str(p))
                wall, cpu = _timed([sys.executable, "-m", "adcpkit", "batch", *paths, "--workers", str(args.workers),
                                    "--summary", str(d / "summary.csv")], env, ROOT)
                own = [json.loads((d / "runs" / f"c{k:02d}" / "summary.json").read_text())["wall_time_s"]
                       for k in range(args.batch)]
                print(f"batch of {args.batch} p10 cruises at {args.workers} workers: {wall:.1f} s wall, "
                      f"{wall / args.batch:.1f} s per cruise (each cruise's own wall time {min(own):.1f}-"
                      f"{max(own):.1f} s); CPU {cpu:.1f} s; load average {os.getloadavg()[0]:.1f}")
    finally:
        if "before" in trees:
            shutil.rmtree(trees["before"], ignore_errors=True)


if __name__ == "__main__":
    main()
