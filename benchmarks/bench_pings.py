"""Benchmarks of adcpkit.average_pings (issue 9): throughput and peak memory at cruise scale, and
the Monte Carlo of ping-level against ensemble-level heading correction.

Throughput (default)::

    python benchmarks/bench_pings.py [--sizes-gb 0.5 2] [--workdir /tmp/bench_pings] [--keep]
                                     [--log-workers 1] [--workers 1 2] [--baseline REV]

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
``--workers 1 2`` also runs ``average_pings(workers=2)`` (dask processes) and prints its speed-up;
``--baseline REV`` runs every step with the adcpkit of git revision REV too (its tree extracted
and imported by path), in the same run. Each size ends with the ratio of average_pings' throughput
to read_pd0's (wall and CPU).
Targets: >= 50 MB/s end to end; peak RSS <= 2 GB, independent of the input size; average_pings
>= 0.6 x read_pd0's throughput (issue 19); workers=N >= 0.7 N x with N free cores.

UHDAS (issue 22; ``--uhdas``, default on): the same simulated day written as a UHDAS cruise
directory (``adcpkit.simulate.uhdas``: 2-h ``.raw`` files with ``.raw.log.bin``, ``rbin/`` and the
``$UNIXD``-tagged text logs of ``gpsnav``, ``gyro``, ``posmv``; no echo intensity, as the VmDas
set) and repeated with the same number of copies (clocks, ensemble numbers, time tags, rbin
columns and file names advanced by one day per copy), then ``average_pings(cruise_dir)`` timed
twice in fresh processes: with ``rbin/`` and with ``rbin/`` moved aside (the text logs read).
MB/s are of ``.raw`` bytes; the rows stand beside the VmDas rows of the same run.

UHDAS ping times (``--clock [--seeds 2]``): 12-h UHDAS directories of the ``modern`` preset under
clocks of several kinds (``CLOCK_CASES``: the defaults of ``adcpkit.simulate.uhdas`` with a reboot,
a fast and wandering monotonic clock, slow serial lines, sparse fixes, short files, a late ping
stamp), and per case the worst and mean error of the fitted ping UTC against the simulated truth,
and the worst error of the PC clock taken as UTC (``clock_study``).

Monte Carlo (``--mc [--seeds 8]``): a turn-rich one-day ``modern`` cruise per seed (a sharp turn on
every leg, six 90° turns inside the bottom-track run, stronger heading-dependent gyro error and
Schuler gain, so that dh changes within the ensembles of a turn; ``MC_OVERRIDES``) averaged both
ways (``heading="attitude"``: each ping rotated by its own accurate heading; ``heading="gyro"``: the
chain's ensemble-level correction) and calibrated. Per estimate (the combined φ, the water track,
the bottom-track segment and attitude-only fits, the reference-layer error of the turn ensembles)
it prints both RMSEs, the paired difference of the squared errors with its SE over seeds, the
paired difference of the estimates and both biases (``monte_carlo``). About 6 s per seed.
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
dask_workers = int(sys.argv[4]) if len(sys.argv) > 4 else 1
files = sorted(glob.glob(folder + "/*.ENR"))
t0 = time.perf_counter()
if what.startswith("uhdas"):
    from adcpkit.stages.pings import average_pings
    ds = average_pings(folder, ensemble_seconds=300.0, progress=False, log_workers=workers)
    extra = f"ensembles {ds.sizes['time']}, pings {ds.attrs['n_pings_used']}, logs {ds.attrs['uhdas_log_source']}"
elif what == "read_pd0":
    from adcpkit.io.pd0 import read_pd0
    n = 0
    for f in files:
        n += read_pd0(f).sizes["time"]
    extra = f"pings {n}"
else:
    try:
        from adcpkit.stages.pings import average_pings
    except ImportError:  # a tree from before issue 17 (the baseline)
        from adcpkit.pings import average_pings
    logs = sorted(glob.glob(folder + "/*.N1R")) + sorted(glob.glob(folder + "/*.N2R"))
    kw = dict(workers=dask_workers, scheduler="processes") if dask_workers > 1 else {}
    ds = average_pings(*files, *logs, ensemble_seconds=300.0, progress=False, log_workers=workers, **kw)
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


def _uhdas_base_day(work: Path) -> tuple[Path, int]:
    from adcpkit.simulate.uhdas import write_uhdas_cruise

    base = work / "uhdas_base" / "bench"
    if not (base.parent / "done.json").exists():
        shutil.rmtree(base.parent, ignore_errors=True)
        _, truth = write_uhdas_cruise(base, "modern", 0, duration_days=1.0, echo=False, text_index=False)
        (base.parent / "done.json").write_text(json.dumps({"n_pings": int(truth.sizes["ping"]),
                                                           "rate_ppm": truth.attrs["monotonic_rate_ppm"]}))
    info = json.loads((base.parent / "done.json").read_text())
    return base, info["n_pings"], info["rate_ppm"]


def _shift_uhdas_file(src: Path, dst: Path, days: int, ens_add: int, m_days: float) -> int:
    """Copy one file of the UHDAS base day `days` days later, its monotonic clock `m_days` days
    later (a day of the PC's fast monotonic clock), and return the .raw bytes written."""
    from adcpkit.io.uhdas import read_binfile, write_binfile

    name = src.name
    if name.endswith(".raw"):
        blob = _shift_enr(src.read_bytes(), days, ens_add)
        dst.write_bytes(blob)
        return len(blob)
    if name.endswith((".bin", ".rbin")):  # .rbin and .raw.log.bin: the day columns and the ensemble numbers
        bf = read_binfile(src)
        data = bf.data.copy()
        for j, c in enumerate(bf.columns):
            if c in ("u_dday", "dday", "unix_dday", "instrument_dday"):
                data[:, j] += days
            elif c in ("m_dday", "monotonic_dday"):
                data[:, j] += m_days
            elif c == "pingnum":
                data[:, j] += ens_add
        write_binfile(dst, bf.columns, data, name=bf.name, dtype_line="little" if bf.name == "ser_bin_log" else "<f8")
        return 0
    out = []
    for line in src.read_text().split("\n"):  # the $UNIXD tags; the sentences keep their time of day
        if line.startswith("$UNIXD,"):
            _, u, m = line.split(",")
            line = f"$UNIXD,{float(u) + days:.7f},{float(m) + m_days:.7f}"
        out.append(line)
    dst.write_text("\n".join(out))
    return 0


def build_uhdas_set(work: Path, copies: int) -> tuple[Path, int]:
    """The UHDAS base day repeated `copies` times, one day apart, as one cruise directory."""
    from adcpkit.io.uhdas import parse_uhdas_name

    base, n_day, rate_ppm = _uhdas_base_day(work)
    out = work / f"uhdas_set_{copies}" / "bench"
    if (out.parent / "done.json").exists():
        return out, int(json.loads((out.parent / "done.json").read_text())["bytes"])
    shutil.rmtree(out.parent, ignore_errors=True)
    total = 0
    srcs = sorted(p for p in base.rglob("*") if p.is_file())
    day0 = min(parse_uhdas_name(p.name).yday for p in srcs)
    # the base day's last ping or two fall in a file of the next day (the PC clock runs ahead), whose
    # name the next copy's first file takes: left out (one ping a day fewer than the VmDas set)
    srcs = [p for p in srcs if parse_uhdas_name(p.name).yday == day0]
    for c in range(copies):
        for src in srcs:
            nm = parse_uhdas_name(src.name)
            rel = src.relative_to(base).parent
            new = f"{nm.prefix}{nm.year:04d}_{nm.yday + c:03d}_{nm.second:05d}{nm.ext}"
            (out / rel).mkdir(parents=True, exist_ok=True)
            total += _shift_uhdas_file(src, out / rel / new, c, c * n_day, c * (1 + rate_ppm * 1e-6))
    (out.parent / "done.json").write_text(json.dumps({"bytes": total, "copies": copies}))
    return out, total


#: The clock cases of ``--clock``: name -> write_uhdas_cruise options.
CLOCK_CASES = {
    "defaults + reboot at 7.3 h": dict(reboot_hours=7.3),
    "monotonic 200 ppm fast, wander 0.2 s": dict(monotonic_rate_ppm=200.0, monotonic_wander_s=0.2),
    "PC drift 500 ppm, no NTP, +60 s step": dict(pc_drift_ppm=500.0, pc_ntp_hours=0.0, pc_jumps=((3.0, 60.0),)),
    "fix latency mean 0.5 s": dict(gps_latency_s=0.5),
    "fixes every 5 s": dict(fix_interval_s=5.0),
    "30-min files, 10-min reboot at 2.1 h": dict(file_hours=0.5, reboot_hours=2.1, reboot_gap_s=600.0),
    "ping stamp 0.4 s late": dict(ping_latency_s=0.4),
}


def clock_study(args) -> None:
    """Worst and mean ping-time errors of the UHDAS clock fit over CLOCK_CASES (module docstring)."""
    from adcpkit.io.uhdas import open_uhdas
    from adcpkit.simulate.uhdas import write_uhdas_cruise

    work = Path(args.workdir) / "clock"
    print(f"{'case':<40} {'seed':>4} {'pings':>6} {'worst s':>8} {'mean s':>8} {'PC worst s':>10} "
          f"{'segments':>8} {'pieces':>6}")
    t0 = time.perf_counter()
    for name, opts in CLOCK_CASES.items():
        for seed in range(args.seeds):
            root = work / f"c{seed}"
            shutil.rmtree(root, ignore_errors=True)
            kw = dict(duration_days=0.5, n_bins=30, echo=False, text_index=False)
            kw.update(opts)
            _, truth = write_uhdas_cruise(root, "modern", seed, **kw)
            cruise = open_uhdas(root)
            te = truth["ping_ensemble_number"].values
            tt = truth["ping_time"].values.astype("datetime64[ns]").astype(np.int64)
            err, pc = [], []
            for b in cruise.bases:
                pt = cruise.ping_times(b)
                i = np.searchsorted(te, pt["pingnum"].astype(np.int64))
                err.append((pt["utc"] - tt[i]) / 1e9)
                pc.append((pt["pc"] - tt[i]) / 1e9)
            e, p = np.concatenate(err), np.concatenate(pc)
            pieces = len({id(c.fit) for c in cruise.clocks.values()})
            segs = len({c.segment for c in cruise.clocks.values()})
            print(f"{name:<40} {seed:>4} {e.size:>6} {np.abs(e).max():>8.3f} {e.mean():>8.3f} "
                  f"{np.abs(p).max():>10.2f} {segs:>8} {pieces:>6}", flush=True)
            shutil.rmtree(root, ignore_errors=True)
    print(f"({time.perf_counter() - t0:.0f} s)")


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


def run_child(folder: Path, what: str, workers="auto", dask_workers: int = 1,
              tree: Path = ROOT) -> tuple[float, float, float, float, float, str]:
    """Run one step in a fresh process (the adcpkit of `tree`); sample its descendants (the log
    or dask workers, which may be forkserver processes and so not its children) every 0.2 s for
    their summed RSS and CPU."""
    import os

    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(folder), what, str(workers), str(dask_workers)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(tree),
                            env={**os.environ, "PYTHONPATH": str(tree)})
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


def _extract(rev: str) -> Path:
    """The tree of git revision `rev` in a temporary folder (the caller removes it)."""
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="adcpkit-pings-baseline-"))
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
    return tmp


def throughput(args) -> None:
    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    trees = {"": ROOT}
    if args.baseline:
        trees = {"before ": _extract(args.baseline), "": ROOT}
    print(f"{__import__('os').cpu_count()} CPUs; load average before: {_load()}; --log-workers {args.log_workers}"
          + (f"; 'before' rows: {args.baseline}, the others the working tree" if args.baseline else ""))
    print(f"{'set':>8} {'ENR MB':>8} {'step':>22} {'time s':>8} {'MB/s':>7} {'CPU s':>7} {'MB/CPU s':>8} "
          f"{'peak RSS MB':>12} {'+ workers':>10}  detail")
    try:
        for size in args.sizes_gb:
            t0 = time.perf_counter()
            folder, nbytes = build_set(work, size)
            build = time.perf_counter() - t0
            logs = sum(p.stat().st_size for p in folder.glob("*.N?R"))
            mb = nbytes / 1e6
            steps = [(label, tree, "read_pd0", 1) for label, tree in trees.items()]
            steps += [(label, tree, "average_pings", k) for k in args.workers for label, tree in trees.items()]
            best: dict = {}
            for _rep in range(args.repeat):
                for label, tree, what, k in steps:
                    dt, rss, cpu, cpu_kids, rss_kids, extra = run_child(folder, what, args.log_workers, k, tree)
                    name = label + what + (f" w={k}" if what == "average_pings" else "")
                    best[name] = min(best.get(name, (np.inf,)), (dt, cpu + cpu_kids))
                    # CPU s: this process and its log workers; MB/CPU s is what a machine with a free
                    # core per process would give
                    print(f"{size:>7g}G {mb:>8.0f} {name:>22} {dt:>8.1f} {mb / dt:>7.1f} {cpu + cpu_kids:>7.1f} "
                          f"{mb / max(cpu, 1e-9):>8.1f} {rss:>12.0f} {rss_kids:>10.0f}  {extra}"
                          + (f" (+ {logs / 1e6:.0f} MB of N1R/N2R logs)" if what == "average_pings" else "")
                          + f" [load {_load()}]", flush=True)
            for label in trees:
                rd = best[label + "read_pd0"]
                for k in args.workers:
                    av = best[f"{label}average_pings w={k}"]
                    print(f"{'':>8} {label or 'after '}average_pings w={k} / read_pd0 throughput: {rd[0] / av[0]:.2f} "
                          f"wall, {rd[1] / av[1]:.2f} CPU (target >= 0.6)")
                if len(args.workers) > 1:
                    w1 = best[f"{label}average_pings w={args.workers[0]}"][0]
                    for k in args.workers[1:]:
                        sp = w1 / best[f"{label}average_pings w={k}"][0]
                        print(f"{'':>8} {label or 'after '}workers={k}: {sp:.2f}x the wall speed of workers="
                              f"{args.workers[0]} ({sp / k * args.workers[0]:.2f} of linear; target >= 0.7 "
                              f"with a free core per worker)")
            print(f"{'':>8} (set built in {build:.0f} s)", flush=True)
            if args.uhdas:
                copies = int(json.loads((folder / "done.json").read_text())["copies"])
                t0 = time.perf_counter()
                ufolder, ubytes = build_uhdas_set(work, copies)
                ubuild = time.perf_counter() - t0
                umb = ubytes / 1e6
                ulogs = sum(p.stat().st_size for p in ufolder.rglob("*") if p.is_file() and ".raw" not in p.name)
                for rep in range(args.repeat):
                    for what in ("uhdas rbin", "uhdas text"):
                        off = ufolder / "rbin_aside"
                        if what == "uhdas text":
                            (ufolder / "rbin").rename(off)
                        try:
                            dt, rss, cpu, cpu_kids, rss_kids, extra = run_child(ufolder, what, args.log_workers)
                        finally:
                            if off.exists():
                                off.rename(ufolder / "rbin")
                        print(f"{size:>7g}G {umb:>8.0f} {what:>22} {dt:>8.1f} {umb / dt:>7.1f} {cpu + cpu_kids:>7.1f} "
                              f"{umb / max(cpu, 1e-9):>8.1f} {rss:>12.0f} {rss_kids:>10.0f}  {extra} "
                              f"(+ {ulogs / 1e6:.0f} MB of rbin and text logs) [load {_load()}]", flush=True)
                print(f"{'':>8} (UHDAS set of {copies} day(s) built in {ubuild:.0f} s)", flush=True)
                if not args.keep:
                    shutil.rmtree(ufolder.parent)
            if not args.keep:
                shutil.rmtree(folder)
    finally:
        for label, tree in trees.items():
            if tree != ROOT:
                shutil.rmtree(tree, ignore_errors=True)


def _turn_error(ds, res, truth, min_turn_deg: float = 30.0) -> tuple[float, int]:
    """RMS error (m/s) of the heading-corrected reference-layer velocity relative to the ship in
    the ensembles where the ship turns by more than `min_turn_deg`, rotated with the TRUE A and
    φ + β (so only the heading correction differs between the two levels)."""
    import adcpkit

    rot = adcpkit.core.rotation.rotate(ds, amplitude=truth.attrs["amplitude"],
                                  phase_deg=truth.attrs["phase_deg"], dh=res.heading)
    Um = (rot["u"].isel(depth_cell=slice(4, 20)).mean("depth_cell")
          + 1j * rot["v"].isel(depth_cell=slice(4, 20)).mean("depth_cell"))
    tr = truth.reindex(time=ds["time"].values, method="nearest", tolerance=np.timedelta64(10, "s"))
    Ut = (tr["u_ocean_ref"] - tr["u_ship"]) + 1j * (tr["v_ocean_ref"] - tr["v_ship"])
    h = ds["heading"].values
    turn = np.abs((np.r_[h[1:], h[-1]] - np.r_[h[0], h[:-1]] + 180.0) % 360.0 - 180.0) / 2.0
    sel = (turn > min_turn_deg) & np.isfinite(Um.values) & np.isfinite(Ut.values)
    return float(np.sqrt(np.mean(np.abs(Um.values[sel] - Ut.values[sel]) ** 2))), int(sel.sum())


def _paired(sq_p, sq_e) -> tuple[float, float, int]:
    """Mean and standard error over seeds of the paired difference of squared errors,
    ping level minus ensemble level (seeds without the estimate at both levels dropped)."""
    d = np.array([p - e for p, e in zip(sq_p, sq_e) if np.isfinite(p) and np.isfinite(e)])
    if d.size < 2:
        return float("nan"), float("nan"), int(d.size)
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size)), int(d.size)


def _se_of_mean(x) -> float:
    """Standard error of the mean of the finite values of `x` (same unit as `x`)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.std(ddof=1) / np.sqrt(x.size)) if x.size > 1 else float("nan")


#: The turn-rich cruise of the Monte Carlo: SimConfig overrides of the ``modern`` preset.
MC_OVERRIDES = dict(
    duration_days=1.0, n_bins=30,
    # a sharp turn (1 deg/s) on every leg, outside the BT run
    turn_probability=1.0, turn_rate_deg_s=1.0,
    # strong heading-dependent gyro error and Schuler gain: dh changes within a turn's ensemble
    gyro_harmonics_deg=(1.5, -1.0, 0.5, 0.25), schuler_gain=3.0,
    # inside the BT run (dday 150.05, 40 ensembles of 300 s): six 90-degree lawnmower turns at
    # 1 deg/s instead of the gentle 40-degree course change, so the BT segment fits hold turns
    bt_course_change_deg=0.0, survey_patterns=((150.06, 3.0, 6),))


def monte_carlo(args) -> None:
    """Ping-level (``heading="attitude"``) against ensemble-level (``heading="gyro"``) heading
    correction on a turn-rich cruise, seed by seed, through ``average_pings`` → ``calibrate``.

    Per estimate, the errors about the truth at both levels: the combined φ of ``calibrate``,
    the water track's φ and A (its windows skip the turn ensembles), the bottom-track fits
    (``res.bottomtrack.fits`` of kind "segment" and "attitude": their ensembles hold the turns;
    truth φ + β = ``truth.attrs["phase_deg"]`` and ``amplitude_bt``, as
    benchmarks/mc_se_honesty.py for a heading-corrected cruise), and the reference-layer
    velocity error of the turn ensembles (true A, φ). Prints each estimate's RMSE both ways and
    the paired difference of the squared errors (ping − ensemble) with its standard error over
    seeds (per seed: the mean over that seed's fits of the kind, fits paired by segment, kind and
    ensemble range); a negative difference favours the ping level, |t| > 2 makes it significant.
    Then the paired difference of the estimates (ping − ensemble: the part of the ensemble-level
    error that is systematic shows as a mean much larger than its SE) and each level's mean error
    (bias) with the SE of a mean over the seeds.
    """
    import tempfile

    import adcpkit
    from adcpkit.simulate.raw import write_raw_pings
    from adcpkit.stages.pings import average_pings

    modes = ("attitude", "gyro")
    keys = ("combined phi", "WT phi", "WT A", "BT segment phi", "BT segment A",
            "BT attitude phi", "BT attitude A", "turn-ens ref-layer")
    units = {"A": "", "phi": "deg", "ref-layer": "m/s"}
    sq = {k: {m: [] for m in modes} for k in keys}  # per seed: mean squared error (nan if none)
    err = {k: {m: [] for m in modes} for k in keys}  # per seed: mean error (nan if none)
    print(f"turn-rich modern cruise, {MC_OVERRIDES}")
    print(f"{'seed':>4} {'phi truth':>9} {'comb ping':>9} {'comb ens':>9} {'SE':>6} {'WT ping':>8} {'WT ens':>8} "
          f"{'WT SE':>6}  BT fits (kind first-last: ping / ens, SE)   turn-ens rms m/s ping / ens (n)")
    t_start = time.perf_counter()
    for seed in range(args.seeds):
        with tempfile.TemporaryDirectory(prefix="mc_pings_") as tmp:
            files, truth = write_raw_pings(tmp, "modern", 100 + seed, pings_per_file=20000, **MC_OVERRIDES)
            paths = files["enr"] + files["n1r"] + files["n2r"]
            phi, amp_bt, amp = (truth.attrs[k] for k in ("phase_deg", "amplitude_bt", "amplitude"))
            out = {}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for mode in modes:
                    ds = average_pings(*paths, heading=mode, progress=False)
                    res = adcpkit.calibrate(ds)
                    wt = res.watertrack
                    bt = {(f.segment, f.kind, f.first, f.last): f.fit
                          for f in (res.bottomtrack.fits if res.bottomtrack is not None else ())}
                    out[mode] = dict(res=res, wt=wt, bt=bt, turn=_turn_error(ds, res, truth))
        for mode in modes:
            o = out[mode]
            vals = {"combined phi": [o["res"].phase_deg - phi],
                    "WT phi": [o["wt"].phase_deg - phi] if o["wt"] is not None else [],
                    "WT A": [o["wt"].amplitude - amp] if o["wt"] is not None else [],
                    "turn-ens ref-layer": [o["turn"][0]]}
            other = out[modes[1] if mode == modes[0] else modes[0]]["bt"]
            for kind in ("segment", "attitude"):
                fits = [f for key, f in o["bt"].items() if key[1] == kind and key in other]
                vals[f"BT {kind} phi"] = [f.phase_deg - phi for f in fits]
                vals[f"BT {kind} A"] = [f.amplitude - amp_bt for f in fits]
            for k, v in vals.items():
                sq[k][mode].append(float(np.mean(np.square(v))) if len(v) else float("nan"))
                err[k][mode].append(float(np.mean(v)) if len(v) else float("nan"))
        p, e = out["attitude"], out["gyro"]
        fits = "; ".join(f"{key[1][:3]} {key[2]}-{key[3]}: {p['bt'][key].phase_deg:.3f} / "
                         f"{e['bt'][key].phase_deg:.3f}, {p['bt'][key].phase_se_deg:.3f}"
                         for key in p["bt"] if key in e["bt"]) or "none"
        wtp = p["wt"].phase_deg if p["wt"] is not None else float("nan")
        wte = e["wt"].phase_deg if e["wt"] is not None else float("nan")
        wts = p["wt"].phase_se_deg if p["wt"] is not None else float("nan")
        print(f"{seed:>4} {phi:>9.3f} {p['res'].phase_deg:>9.3f} {e['res'].phase_deg:>9.3f} "
              f"{p['res'].phase_se_deg:>6.3f} {wtp:>8.3f} {wte:>8.3f} {wts:>6.3f}  {fits}   "
              f"{p['turn'][0]:.4f} / {e['turn'][0]:.4f} ({p['turn'][1]})", flush=True)
    print(f"{args.seeds} seeds in {time.perf_counter() - t_start:.0f} s")
    print(f"{'estimate':>20} {'unit':>4} {'RMSE ping':>10} {'RMSE ens':>10} "
          f"{'mean d(err^2) ping-ens':>23} {'SE':>9} {'t':>6} {'seeds':>5}   "
          f"{'mean(ping-ens)':>14} {'SE':>8} {'std':>8}   {'bias ping ± SE':>18} {'bias ens ± SE':>18}")
    for k in keys:
        unit = units[k.split()[-1]]
        rms = [float(np.sqrt(np.nanmean(sq[k][m]))) if np.isfinite(sq[k][m]).any() else float("nan")
               for m in modes]
        mean, se, n = _paired(sq[k]["attitude"], sq[k]["gyro"])
        # the paired difference of the estimates themselves (the error at the ensemble level
        # the ping level removes, if systematic; the turn row: of the rms errors)
        diff = np.array(err[k]["attitude"]) - np.array(err[k]["gyro"])
        diff = diff[np.isfinite(diff)]
        dse = diff.std(ddof=1) / np.sqrt(diff.size) if diff.size > 1 else float("nan")
        print(f"{k:>20} {unit:>4} {rms[0]:>10.5f} {rms[1]:>10.5f} {mean:>+23.3e} {se:>9.2e} "
              f"{mean / se if se > 0 else float('nan'):>+6.2f} {n:>5}   "
              f"{diff.mean() if diff.size else float('nan'):>+14.5f} {dse:>8.5f} "
              f"{diff.std(ddof=1) if diff.size > 1 else float('nan'):>8.5f}   "
              + ("" if k.startswith("turn") else " ".join(
                  f"{np.nanmean(err[k][m]):>+9.5f}±{_se_of_mean(err[k][m]):.5f}" for m in modes)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes-gb", type=float, nargs="+", default=[0.5, 2.0])
    ap.add_argument("--workdir", default="/tmp/bench_pings")
    ap.add_argument("--keep", action="store_true", help="keep the built ENR sets")
    ap.add_argument("--log-workers", default="auto",
                    help="average_pings(log_workers=...): a number, or auto (the default of average_pings)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each step per size")
    ap.add_argument("--workers", type=int, nargs="+", default=[1],
                    help="average_pings(workers=k) for each k (dask processes; 1: serial)")
    ap.add_argument("--baseline", default=None, help="git revision to compare against (its tree by path)")
    ap.add_argument("--mc", action="store_true", help="run the Monte Carlo instead")
    ap.add_argument("--clock", action="store_true", help="the UHDAS ping-time study instead")
    ap.add_argument("--no-uhdas", dest="uhdas", action="store_false",
                    help="leave out the UHDAS rows (the same pings as a UHDAS cruise directory)")
    ap.add_argument("--seeds", type=int, default=8, help="Monte Carlo seeds (100, 101, ...); --clock: seeds 0, 1, ...")
    args = ap.parse_args()
    if args.clock:
        clock_study(args)
    else:
        monte_carlo(args) if args.mc else throughput(args)


if __name__ == "__main__":
    main()
