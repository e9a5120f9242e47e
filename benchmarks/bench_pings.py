"""Benchmarks of adcpkit.average_pings (issue 9): throughput and peak memory at cruise scale, and
the Monte Carlo of ping-level against ensemble-level heading correction.

Throughput (default)::

    python benchmarks/bench_pings.py [--sizes-gb 0.5 2] [--workdir /tmp/bench_pings] [--keep]
                                     [--log-workers 1]

builds an ENR set of each size from one simulated day of OS75 pings (``modern`` preset, 70 bins,
2 s, files of 7200 pings with their N1R/N2R logs) repeated with the clocks, ensemble numbers,
``$PADCP`` tags and ``$GPZDA`` dates advanced by one day per copy (checksums recomputed), then, each
in a fresh process, times ``read_pd0`` alone on every ENR file and ``average_pings`` end to end
(logs included) to 5-minute ensembles, and reports MB/s of ENR and the peak RSS (VmHWM) of the
process (VmHWM), the peak of the summed RSS of its descendants (the log workers of
``log_workers`` > 1, sampled every 0.2 s from /proc; forked workers share pages with the
process, so the sum overstates them), the CPU seconds of the process and its workers, the MB per CPU second of the
main process (the throughput with a free core per process: the machine is shared) and the load
average after each step. ``--repeat N`` runs each step N times.
Targets: >= 50 MB/s end to end; peak RSS <= 2 GB, independent of the input size.

Monte Carlo (``--mc [--seeds 8]``): a turn-rich one-day ``modern`` cruise per seed (a sharp turn on
every leg, stronger heading-dependent gyro error and Schuler gain, so that dh changes within the
ensembles of a turn) averaged both ways (``heading="attitude"``: each ping rotated by its own
accurate heading; ``heading="gyro"``: the chain's ensemble-level correction) and calibrated; prints
both RMSEs of φ about the truth.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from adcpkit.io.nmea_write import format_sentence  # noqa: E402

DAY_NS = 86400 * 10**9


def _base_day(work: Path) -> tuple[list[Path], list[Path], list[Path], int]:
    from adcpkit.simulate.raw import write_raw_pings

    base = work / "base"
    if not (base / "done.json").exists():
        shutil.rmtree(base, ignore_errors=True)
        files, truth = write_raw_pings(base, "modern", 0, stem="bench", duration_days=1.0,
                                       pings_per_file=7200)
        (base / "done.json").write_text(json.dumps({"n_pings": truth.attrs["n_pings"]}))
    n = json.loads((base / "done.json").read_text())["n_pings"]
    return (sorted(base.glob("*.ENR")), sorted(base.glob("*.N1R")), sorted(base.glob("*.N2R")), n)


def _shift_enr(blob: bytes, days: int, ens_add: int) -> bytes:
    b = np.frombuffer(blob, np.uint8)
    L = int(b[2]) | int(b[3]) << 8
    n = b.size // (L + 2)
    assert n * (L + 2) == b.size, "ensembles of unequal length"
    m = b.reshape(n, L + 2).copy()
    ndt = int(m[0, 5])
    offs = [int(m[0, 6 + 2 * k]) | int(m[0, 7 + 2 * k]) << 8 for k in range(ndt)]
    vl = next(o for o in offs if m[0, o] == 0x80 and m[0, o + 1] == 0x00)

    def shift_clock(cols, y2k):
        f = m[:, cols].astype(np.int64)
        if y2k:
            year, rest = f[:, 0] * 100 + f[:, 1], f[:, 2:]
        else:
            year, rest = np.where(f[:, 0] < 80, 2000 + f[:, 0], 1900 + f[:, 0]), f[:, 1:]
        day = (year.astype("U4").astype("datetime64[Y]")
               + (rest[:, 0] - 1).astype("timedelta64[M]")).astype("datetime64[D]") \
            + (rest[:, 1] - 1 + days).astype("timedelta64[D]")
        y = day.astype("datetime64[Y]").astype(int) + 1970
        mo = day.astype("datetime64[M]").astype(int) % 12 + 1
        d = (day - day.astype("datetime64[M]").astype("datetime64[D]")).astype(int) + 1
        if y2k:
            m[:, cols[0]], m[:, cols[1]] = y // 100, y % 100
            m[:, cols[2]], m[:, cols[3]] = mo, d
        else:
            m[:, cols[0]], m[:, cols[1]], m[:, cols[2]] = y % 100, mo, d

    shift_clock(list(range(vl + 4, vl + 11)), False)
    shift_clock(list(range(vl + 57, vl + 65)), True)
    ens = (m[:, vl + 2].astype(np.int64) | m[:, vl + 3].astype(np.int64) << 8
           | m[:, vl + 11].astype(np.int64) << 16) + ens_add
    m[:, vl + 2], m[:, vl + 3], m[:, vl + 11] = ens & 0xFF, (ens >> 8) & 0xFF, (ens >> 16) & 0xFF
    cs = m[:, :L].sum(axis=1, dtype=np.uint64) % 65536
    m[:, L], m[:, L + 1] = cs & 0xFF, cs >> 8
    return m.tobytes()


def _shift_log(text: str, days: int, ens_add: int) -> str:
    out = []
    for line in text.split("\r\n"):
        if line.startswith("$PADCP"):
            _, ens, date, tod, off = line.split(",")
            d = np.datetime64(f"{date[:4]}-{date[4:6]}-{date[6:8]}") + np.timedelta64(days, "D")
            line = f"$PADCP,{int(ens) + ens_add},{str(d).replace('-', '')},{tod},{off}"
        elif line.startswith("$GPZDA"):
            f = line.split("*")[0][1:].split(",")
            d = np.datetime64(f"{f[4]}-{f[3]}-{f[2]}") + np.timedelta64(days, "D")
            s = str(d)
            line = format_sentence(f"GPZDA,{f[1]},{s[8:10]},{s[5:7]},{s[0:4]},00,00")
        out.append(line)
    return "\r\n".join(out)


def build_set(work: Path, size_gb: float) -> tuple[Path, int]:
    enr, n1r, n2r, n_day = _base_day(work)
    day_bytes = sum(p.stat().st_size for p in enr)
    copies = max(1, int(round(size_gb * 1e9 / day_bytes)))
    out = work / f"set_{size_gb:g}gb"
    if (out / "done.json").exists():
        return out, int(json.loads((out / "done.json").read_text())["bytes"])
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    total = 0
    for c in range(copies):
        for k, (e, a, b) in enumerate(zip(enr, n1r, n2r)):
            stem = f"bench_{c * len(enr) + k:04d}_000000"
            blob = _shift_enr(e.read_bytes(), c, c * n_day)
            (out / f"{stem}.ENR").write_bytes(blob)
            total += len(blob)
            for src, ext in ((a, "N1R"), (b, "N2R")):
                text = _shift_log(src.read_bytes().decode("ascii"), c, c * n_day)
                (out / f"{stem}.{ext}").write_bytes(text.encode("ascii"))
    (out / "done.json").write_text(json.dumps({"bytes": total, "copies": copies}))
    return out, total


_CHILD = r"""
import sys, time, warnings, glob
warnings.simplefilter("ignore")

folder, what, workers = sys.argv[1], sys.argv[2], (None if sys.argv[3] == "auto" else int(sys.argv[3]))
files = sorted(glob.glob(folder + "/*.ENR"))
t0 = time.perf_counter()
if what == "read_pd0":
    from adcpkit.io.pd0 import read_pd0
    n = 0
    for f in files:
        n += read_pd0(f).sizes["time"]
    extra = f"pings {n}"
else:
    from adcpkit.pings import average_pings
    logs = sorted(glob.glob(folder + "/*.N1R")) + sorted(glob.glob(folder + "/*.N2R"))
    ds = average_pings(*files, *logs, ensemble_seconds=300.0, progress=False, log_workers=workers)
    extra = f"ensembles {ds.sizes['time']}, pings {ds.attrs['n_pings_used']}"
dt = time.perf_counter() - t0
import resource
cpu = time.process_time()
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
cpu_kids = kids.ru_utime + kids.ru_stime
# VmHWM: the peak RSS of this process image (ru_maxrss would include the forking parent's)
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1]
print(f"{dt:.2f} {int(hwm) / 1024:.0f} {cpu:.2f} {cpu_kids:.2f} {extra}")
"""


def _descendants(pid: int) -> dict[int, float]:
    """CPU seconds of every live descendant of `pid` (from /proc)."""
    import os

    tick = os.sysconf("SC_CLK_TCK")
    info = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                f = open(f"/proc/{d}/stat").read().rsplit(")", 1)[1].split()
                info[int(d)] = (int(f[1]), (int(f[11]) + int(f[12])) / tick)
            except (OSError, IndexError, ValueError):
                pass
    out, todo = {}, [pid]
    while todo:
        q = todo.pop()
        for c, (pp, cpu) in info.items():
            if pp == q and c not in out:
                out[c] = cpu
                todo.append(c)
    return out


def _rss_kb(pid: int) -> int:
    try:
        return int([x for x in open(f"/proc/{pid}/status") if x.startswith("VmRSS")][0].split()[1])
    except (OSError, IndexError):
        return 0


def run_child(folder: Path, what: str, workers="auto") -> tuple[float, float, float, float, float, str]:
    """Run one step in a fresh process; sample its descendants (the log workers, which may be
    forkserver processes and so not its children) every 0.2 s for their summed RSS and CPU."""
    import os

    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(folder), what, str(workers)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(ROOT),
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    peak, cpu_seen = 0, {}
    while proc.poll() is None:
        kids = _descendants(proc.pid)
        cpu_seen.update(kids)
        peak = max(peak, sum(_rss_kb(k) for k in kids))
        time.sleep(0.2)
    out, err = proc.communicate()
    if proc.returncode:
        raise RuntimeError(err[-2000:])
    dt, rss, cpu, cpu_kids, *rest = out.strip().splitlines()[-1].split(" ", 4)
    cpu_kids = max(float(cpu_kids), sum(cpu_seen.values()))
    return float(dt), float(rss), float(cpu), cpu_kids, peak / 1024, rest[0] if rest else ""


def _load() -> str:
    return " ".join(open("/proc/loadavg").read().split()[:3])


def throughput(args) -> None:
    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    print(f"{__import__('os').cpu_count()} CPUs; load average before: {_load()}; --log-workers {args.log_workers}")
    print(f"{'set':>8} {'ENR MB':>8} {'step':>14} {'time s':>8} {'MB/s':>7} {'CPU s':>7} {'MB/CPU s':>8} "
          f"{'peak RSS MB':>12} {'+ workers':>10}  detail")
    for size in args.sizes_gb:
        t0 = time.perf_counter()
        folder, nbytes = build_set(work, size)
        build = time.perf_counter() - t0
        logs = sum(p.stat().st_size for p in folder.glob("*.N?R"))
        mb = nbytes / 1e6
        for rep in range(args.repeat):
            for what in ("read_pd0", "average_pings"):
                dt, rss, cpu, cpu_kids, rss_kids, extra = run_child(folder, what, args.log_workers)
                # CPU s: this process and its log workers; MB/CPU s is what a machine with a free
                # core per process would give
                print(f"{size:>7g}G {mb:>8.0f} {what:>14} {dt:>8.1f} {mb / dt:>7.1f} {cpu + cpu_kids:>7.1f} "
                      f"{mb / max(cpu, 1e-9):>8.1f} {rss:>12.0f} {rss_kids:>10.0f}  {extra}"
                      + (f" (+ {logs / 1e6:.0f} MB of N1R/N2R logs)" if what == "average_pings" else "")
                      + f" [load {_load()}]", flush=True)
        print(f"{'':>8} (set built in {build:.0f} s)", flush=True)
        if not args.keep:
            shutil.rmtree(folder)


def _turn_error(ds, res, truth, min_turn_deg: float = 30.0) -> tuple[float, int]:
    """RMS error (m/s) of the heading-corrected reference-layer velocity relative to the ship in
    the ensembles where the ship turns by more than `min_turn_deg`, rotated with the TRUE A and
    φ + β (so only the heading correction differs between the two levels)."""
    import adcpkit

    rot = adcpkit.rotation.rotate(ds, amplitude=truth.attrs["amplitude"],
                                  phase_deg=truth.attrs["phase_deg"], dh=res.heading)
    Um = (rot["u"].isel(depth_cell=slice(4, 20)).mean("depth_cell")
          + 1j * rot["v"].isel(depth_cell=slice(4, 20)).mean("depth_cell"))
    tr = truth.reindex(time=ds["time"].values, method="nearest", tolerance=np.timedelta64(10, "s"))
    Ut = (tr["u_ocean_ref"] - tr["u_ship"]) + 1j * (tr["v_ocean_ref"] - tr["v_ship"])
    h = ds["heading"].values
    turn = np.abs((np.r_[h[1:], h[-1]] - np.r_[h[0], h[:-1]] + 180.0) % 360.0 - 180.0) / 2.0
    sel = (turn > min_turn_deg) & np.isfinite(Um.values) & np.isfinite(Ut.values)
    return float(np.sqrt(np.mean(np.abs(Um.values[sel] - Ut.values[sel]) ** 2))), int(sel.sum())


def monte_carlo(args) -> None:
    import tempfile

    import adcpkit
    from adcpkit.pings import average_pings
    from adcpkit.simulate.raw import write_raw_pings

    overrides = dict(duration_days=1.0, n_bins=30, turn_probability=1.0, turn_rate_deg_s=1.0,
                     gyro_harmonics_deg=(1.5, -1.0, 0.5, 0.25), schuler_gain=3.0)
    err = {"attitude": [], "gyro": []}
    terr = {"attitude": [], "gyro": []}
    print(f"turn-rich modern cruise, {overrides}")
    print(f"{'seed':>4} {'phi truth':>9} {'phi ping':>9} {'phi ens':>9} {'SE':>6}   "
          f"turn-ensemble ref-layer rms error, m/s: ping / ens (n)")
    for seed in range(args.seeds):
        with tempfile.TemporaryDirectory(prefix="mc_pings_") as tmp:
            files, truth = write_raw_pings(tmp, "modern", 100 + seed, pings_per_file=20000, **overrides)
            paths = files["enr"] + files["n1r"] + files["n2r"]
            row, trow = [], []
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for mode in ("attitude", "gyro"):
                    ds = average_pings(*paths, heading=mode, progress=False)
                    res = adcpkit.calibrate(ds)
                    err[mode].append(res.phase_deg - truth.attrs["phase_deg"])
                    row.append(res.phase_deg)
                    e, nsel = _turn_error(ds, res, truth)
                    terr[mode].append(e)
                    trow.append(e)
        print(f"{seed:>4} {truth.attrs['phase_deg']:>9.3f} {row[0]:>9.3f} {row[1]:>9.3f} "
              f"{res.phase_se_deg:>6.3f}   {trow[0]:.4f} / {trow[1]:.4f} ({nsel})", flush=True)
    rp = float(np.sqrt(np.mean(np.square(err["attitude"]))))
    re_ = float(np.sqrt(np.mean(np.square(err["gyro"]))))
    print(f"RMSE of phi over {args.seeds} seeds: ping-level {rp:.4f} deg, ensemble-level {re_:.4f} deg; "
          f"mean error {np.mean(err['attitude']):+.4f} / {np.mean(err['gyro']):+.4f} deg")
    print(f"turn ensembles, reference-layer velocity error (true A, phi): ping-level "
          f"{np.sqrt(np.mean(np.square(terr['attitude']))):.4f} m/s, ensemble-level "
          f"{np.sqrt(np.mean(np.square(terr['gyro']))):.4f} m/s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes-gb", type=float, nargs="+", default=[0.5, 2.0])
    ap.add_argument("--workdir", default="/tmp/bench_pings")
    ap.add_argument("--keep", action="store_true", help="keep the built ENR sets")
    ap.add_argument("--log-workers", default="auto",
                    help="average_pings(log_workers=...): a number, or auto (the default of average_pings)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each step per size")
    ap.add_argument("--mc", action="store_true", help="run the Monte Carlo instead")
    ap.add_argument("--seeds", type=int, default=8)
    args = ap.parse_args()
    monte_carlo(args) if args.mc else throughput(args)


if __name__ == "__main__":
    main()
