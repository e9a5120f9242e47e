"""Import time of adcpkit and what the first ``calibrate`` imports, before and after (not a test).

Each measurement is a fresh interpreter (``python -c``; the operating system's file cache is warm,
the interpreter's module cache empty: what a user's ``import`` or ``adcpkit`` command pays),
repeated ``--repeat`` times alternating the working tree and the baseline, with the best and the
median wall time and the CPU time of the import. Rows:

- ``import xarray``: the floor (a calibration module needs xarray);
- ``import adcpkit``;
- ``import adcpkit.chain.calibration`` (where ``calibrate`` lives since issue 17; the baseline's
  ``adcpkit.calibration``), and whether it imported ``scipy.stats`` and ``scipy.signal``;
- ``import adcpkit.calibration`` in the working tree (the old path; it says what it became);
- the first ``calibrate`` of the p10 sample: the heavy modules it imports beyond the module's own
  (``scipy.stats``, ``scipy.signal``, ``scipy.optimize``, ``matplotlib``, ``pandas`` plotting).

Target (issue 19): ``import adcpkit.chain.calibration`` <= 1.0 s cold; no ``scipy.stats`` at import.

Usage: python benchmarks/bench_import.py [--baseline 4df5e66] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import json, resource, sys, time
mod = sys.argv[1]
c0 = resource.getrusage(resource.RUSAGE_SELF)
t0 = time.perf_counter()
try:
    __import__(mod)
    err = None
except ImportError as exc:
    err = f"{type(exc).__name__}: {exc}"
dt = time.perf_counter() - t0
c1 = resource.getrusage(resource.RUSAGE_SELF)
cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
heavy = [m for m in ("scipy.stats", "scipy.signal", "scipy.optimize", "matplotlib", "pandas") if m in sys.modules]
print(json.dumps({"wall": dt, "cpu": cpu, "heavy": heavy, "error": err}))
"""

_FIRST_CALIBRATE = r"""
import json, sys, time, warnings
warnings.simplefilter("ignore")
import adcpkit
calibrate = adcpkit.calibrate
ds = adcpkit.open_sample("p10")
before = set(sys.modules)
t0 = time.perf_counter()
calibrate(ds)
dt = time.perf_counter() - t0
heavy = [m for m in ("scipy.stats", "scipy.signal", "scipy.optimize", "scipy.interpolate", "matplotlib")
         if m in sys.modules and m not in before]
print(json.dumps({"wall": dt, "heavy": heavy}))
"""


def extract(rev: str) -> Path:
    """The tree of git revision `rev` in a temporary folder (removed by the caller)."""
    tmp = Path(tempfile.mkdtemp(prefix="adcpkit-import-baseline-"))
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
    return tmp


def child(tree: Path, code: str, *args: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND="Agg")
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=str(tree), env=env)
    if out.returncode:
        raise SystemExit(f"child failed in {tree}: {out.stderr[-1500:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="4df5e66", help="git revision to compare against")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    base = extract(args.baseline)
    try:
        trees = {"before": base, "after": ROOT}
        rows = [("import xarray", {"before": "xarray", "after": "xarray"}),
                ("import adcpkit", {"before": "adcpkit", "after": "adcpkit"}),
                ("import the calibration module", {"before": "adcpkit.calibration",
                                                   "after": "adcpkit.chain.calibration"}),
                ("import adcpkit.calibration", {"after": "adcpkit.calibration"})]
        print(f"{os.cpu_count()} CPUs, load average {' '.join(open('/proc/loadavg').read().split()[:3])}; "
              f"before = {args.baseline}, after = working tree; best / median of {args.repeat} fresh interpreters")
        print(f"{'':34s} {'before wall s':>14s} {'after wall s':>14s} {'before CPU s':>13s} {'after CPU s':>12s}  "
              "heavy modules imported (before | after)")
        for label, mods in rows:
            got: dict = {k: [] for k in mods}
            for _ in range(args.repeat):
                for k, mod in mods.items():
                    got[k].append(child(trees[k], _CHILD, mod))

            def cell(k, key):
                if k not in got:
                    return "-"
                v = sorted(r[key] for r in got[k])
                return f"{v[0]:.2f}/{v[len(v) // 2]:.2f}"

            note = " | ".join(",".join(got[k][0]["heavy"]) or "none" for k in ("before", "after") if k in got)
            errs = [f"{k}: {got[k][0]['error']}" for k in got if got[k][0]["error"]]
            print(f"{label + ' (' + mods.get('after', '') + ')':34.34s} {cell('before', 'wall'):>14s} "
                  f"{cell('after', 'wall'):>14s} {cell('before', 'cpu'):>13s} {cell('after', 'cpu'):>12s}  {note}"
                  + (f"  [{'; '.join(errs)}]" if errs else ""), flush=True)
        fc = {k: child(trees[k], _FIRST_CALIBRATE) for k in ("before", "after")}
        print(f"first calibrate of the p10 sample: before {fc['before']['wall']:.1f} s, imports "
              f"{','.join(fc['before']['heavy']) or 'none'}; after {fc['after']['wall']:.1f} s, imports "
              f"{','.join(fc['after']['heavy']) or 'none'}")
    finally:
        shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    main()
