"""Benchmark of adcpkit.io.pd0.read_pd0: throughput and peak memory on a ~30 MB PD0 file.

The file is made of the complete ensembles of ../shared/data/vmdas01_wh.ENX repeated (or, when
that folder is absent, of ensembles from adcpkit's PD0 writer with the same layout). Targets:
>= 200 MB/s and peak traced memory <= 3x the file size on a 2-core machine.

Usage::

    python benchmarks/bench_pd0.py [--size-mb 30] [--repeat 3] [--fuzz N] [--dolfyn]
                                   [--baseline REV]

``--baseline REV`` also loads the PD0 reader (``adcpkit/io/pd0.py``, or the subpackage
``adcpkit/io/pd0/``) as it was at git revision REV (for example the commit before a change) and
times both readers on the same file in the same run, alternating, with their peak memory and
CPU time: the before/after comparison of a change (issue 19: >= 1.6x the speed of 4df5e66).

``--fuzz N`` runs N random mutations of a small file through the reader (no exception other
than PD0FormatError allowed). ``--dolfyn`` installs dolfyn (or mhkit) into a throwaway virtual
environment under /tmp (never a project dependency), times its reader on the same file and
prints the speed ratio; it is skipped with a message when the install fails or takes too long.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

from adcpkit.exceptions import CruiseQualityWarning
from adcpkit.io.pd0 import PD0FormatError, read_pd0, read_pd0_profiles, scan_pd0

SHARED = Path(os.environ.get("ADCPKIT_SHARED_DATA",
                             Path(__file__).resolve().parents[2] / "shared" / "data"))


def ensemble_block() -> tuple[bytes, str]:
    """Bytes of whole ensembles to repeat, and where they came from."""
    real = SHARED / "vmdas01_wh.ENX"
    if real.is_file():
        rep = scan_pd0(real)
        raw = real.read_bytes()
        end = rep.anomalies[0][0] if rep.anomalies else len(raw)  # stop before the truncated tail
        return raw[:end], f"{real.name} ({rep.n_ensembles} ensembles)"
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_io_pd0 import make_ensembles  # noqa: E402

    from adcpkit.io.pd0 import encode_pd0
    return encode_pd0(make_ensembles(n=3713, nc=28, seed=0)), "adcpkit writer (shared data absent)"


def build_file(size_mb: float, directory: Path) -> tuple[Path, str]:
    block, source = ensemble_block()
    reps = max(1, int(round(size_mb * 1e6 / len(block))))
    path = directory / "bench.ENX"
    with open(path, "wb") as fh:
        for _ in range(reps):
            fh.write(block)
    return path, source


def time_read(path: Path, repeat: int, reader=read_pd0) -> tuple[float, int]:
    best = np.inf
    n = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        ds = reader(path)
        best = min(best, time.perf_counter() - t0)
        n = ds.sizes["time"]
        del ds
    return best, n


def peak_memory(path: Path, reader=read_pd0) -> int:
    tracemalloc.start()
    ds = reader(path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    del ds
    return peak


def baseline_reader(rev: str):
    """``read_pd0`` of the PD0 reader as it was at git revision `rev`, loaded beside the current
    one: ``adcpkit/io/pd0.py`` (before the reader became a subpackage) or the subpackage
    ``adcpkit/io/pd0/`` (its modules are imported under their own names while the current ones
    are set aside, then the current ones are put back)."""
    import importlib.util
    root = Path(__file__).resolve().parents[1]

    def show(path: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(root), "show", f"{rev}:{path}"], capture_output=True, text=True)

    flat = show("adcpkit/io/pd0.py")
    if flat.returncode == 0:
        name = "adcpkit.io._pd0_baseline"
        spec = importlib.util.spec_from_loader(name, loader=None)
        mod = importlib.util.module_from_spec(spec)
        mod.__package__ = "adcpkit.io"
        sys.modules[name] = mod
        exec(compile(flat.stdout, f"{rev}:adcpkit/io/pd0.py", "exec"), mod.__dict__)
        return mod.read_pd0
    tmp = Path(tempfile.mkdtemp(prefix="adcpkit-pd0-baseline-"))
    archive = subprocess.run(["git", "-C", str(root), "archive", rev, "adcpkit/io/pd0"], capture_output=True,
                             check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
    pkg = "adcpkit.io.pd0"
    current = {k: v for k, v in sys.modules.items() if k == pkg or k.startswith(pkg + ".")}
    for k in current:
        del sys.modules[k]
    try:
        where = tmp / "adcpkit" / "io" / "pd0"
        spec = importlib.util.spec_from_file_location(pkg, where / "__init__.py",
                                                      submodule_search_locations=[str(where)])
        mod = importlib.util.module_from_spec(spec)
        sys.modules[pkg] = mod
        spec.loader.exec_module(mod)
        reader = mod.read_pd0
    finally:
        for k in [k for k in sys.modules if k == pkg or k.startswith(pkg + ".")]:
            del sys.modules[k]
        sys.modules.update(current)
        shutil.rmtree(tmp, ignore_errors=True)
    return reader


def compare(path: Path, rev: str, repeat: int) -> None:
    """Time the reader at `rev` and the current one alternately on the same file (wall and CPU
    time of this process: on a shared machine the CPU time is the steadier of the two)."""
    old = baseline_reader(rev)
    size = path.stat().st_size
    best = {"before": np.inf, "after": np.inf}
    cpu = {"before": np.inf, "after": np.inf}
    for _ in range(repeat):
        for label, reader in (("before", old), ("after", read_pd0)):
            c0 = time.process_time()
            t, _ = time_read(path, 1, reader)
            cpu[label] = min(cpu[label], time.process_time() - c0)
            best[label] = min(best[label], t)
    peaks = {"before": peak_memory(path, old), "after": peak_memory(path, read_pd0)}
    for label in ("before", "after"):
        print(f"{label:6s} ({rev if label == 'before' else 'working tree'}): best of {repeat} "
              f"{best[label]:.3f} s = {size / 1e6 / best[label]:.0f} MB/s ({cpu[label]:.3f} CPU s = "
              f"{size / 1e6 / cpu[label]:.0f} MB per CPU s), peak {peaks[label] / 1e6:.1f} MB = "
              f"{peaks[label] / size:.2f} x file size")
    print(f"cost of the change: {100 * (best['after'] / best['before'] - 1):+.1f} % time, "
          f"{100 * (peaks['after'] / peaks['before'] - 1):+.1f} % peak memory; speed after / before: "
          f"{best['before'] / best['after']:.2f}x wall, {cpu['before'] / cpu['after']:.2f}x CPU (target >= 1.6)")


def fuzz(n: int, seed: int = 0) -> None:
    block, _ = ensemble_block()
    base = block[: 10 * 808] if len(block) > 8080 else block
    rng = np.random.default_rng(seed)
    counts = {"ok": 0, "PD0FormatError": 0}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.pd0"
        for _ in range(n):
            data = bytearray(base)
            for _ in range(rng.integers(1, 8)):
                i = int(rng.integers(0, max(1, len(data))))
                op = rng.integers(0, 5)
                if op == 0 and data:
                    data[i % len(data)] ^= int(rng.integers(1, 256))
                elif op == 1:
                    k = int(rng.integers(1, 64))
                    data[i:i + k] = bytes(len(data[i:i + k]))
                elif op == 2:
                    data[i:i] = rng.integers(0, 256, int(rng.integers(1, 100)), dtype=np.uint8).tobytes()
                elif op == 3:
                    del data[i:i + int(rng.integers(1, 200))]
                else:
                    del data[i:]
            path.write_bytes(bytes(data))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", CruiseQualityWarning)
                try:
                    read_pd0_profiles(path)
                    counts["ok"] += 1
                except PD0FormatError:
                    counts["PD0FormatError"] += 1
    print(f"fuzz: {n} mutated files, outcomes {counts}, no other exception")


_IMPORT = "try:\n    from mhkit import dolfyn\nexcept ImportError:\n    import dolfyn\n"
_DOLFYN_SCRIPT = _IMPORT + """
import sys, time
t0 = time.perf_counter()
ds = dolfyn.read(sys.argv[1])
print(time.perf_counter() - t0)
"""


def run_dolfyn(path: Path, ours: float, timeout: float = 300.0) -> None:
    venv = Path(tempfile.gettempdir()) / "adcpkit-dolfyn-venv"
    py = venv / "bin" / "python"
    try:
        if not py.exists():
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
        ok = subprocess.run([str(py), "-c", _IMPORT], capture_output=True).returncode == 0
        for pkg in ("mhkit", "dolfyn"):
            if ok:
                break
            subprocess.run([str(py), "-m", "pip", "install", "-q", pkg], check=False,
                           timeout=timeout, capture_output=True)
            ok = subprocess.run([str(py), "-c", _IMPORT], capture_output=True).returncode == 0
        if not ok:
            print("dolfyn: could not be installed into the throwaway venv; comparison skipped")
            return
        res = subprocess.run([str(py), "-c", _DOLFYN_SCRIPT, str(path)], capture_output=True,
                             text=True, timeout=1800)
        if res.returncode != 0:
            print(f"dolfyn: its reader failed on the file; comparison skipped ({res.stderr[-300:]})")
            return
        theirs = float(res.stdout.strip().splitlines()[-1])
        print(f"dolfyn.read: {theirs:.2f} s; adcpkit is {theirs / ours:.1f}x faster")
    except (subprocess.TimeoutExpired, OSError, subprocess.CalledProcessError) as exc:
        print(f"dolfyn: comparison skipped ({type(exc).__name__}: {exc})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size-mb", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fuzz", type=int, default=0)
    ap.add_argument("--dolfyn", action="store_true")
    ap.add_argument("--baseline", default=None, help="git revision to compare against")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path, source = build_file(args.size_mb, Path(tmp))
        size = path.stat().st_size
        read_pd0(path)  # warm the page cache
        best, n = time_read(path, args.repeat)
        peak = peak_memory(path)
        rate = size / 1e6 / best
        print(f"file: {size / 1e6:.1f} MB, {n} ensembles, from {source}")
        print(f"read_pd0: best of {args.repeat} {best:.3f} s = {rate:.0f} MB/s (target >= 200)")
        print(f"peak traced memory: {peak / 1e6:.1f} MB = {peak / size:.2f} x file size (target <= 3)")
        if args.baseline:
            compare(path, args.baseline, args.repeat)
        if args.dolfyn:
            run_dolfyn(path, best)
    if args.fuzz:
        fuzz(args.fuzz)
    return 0


if __name__ == "__main__":
    sys.exit(main())
