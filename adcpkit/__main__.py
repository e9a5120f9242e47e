"""Command line: ``python -m adcpkit {demo,run,batch,verify-sample,simulate,check,average}``
(also installed as ``adcpkit``)."""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

__all__ = ["main"]


def _demo(args) -> int:
    """The main job: the notebook chain on a sample cruise, with the report outputs listed."""
    from .runner import run_chain
    from .workbench import default_runs_dir

    runs = args.runs_dir or str(default_runs_dir())
    config = {"cruise": f"sample:{args.sample}", "runs_dir": runs, "cell_timeout_s": 1800}
    summary = run_chain(config, progress=not args.no_progress)
    run_dir = summary["run_dir"]
    print(f"calibration of sample {args.sample!r} ({summary['cruise_id']}):")
    print(f"  amplitude A = {summary['amplitude']:.4f} +/- {summary['amplitude_se']:.4f}")
    print(f"  phase phi   = {summary['phase_deg']:.3f} +/- {summary['phase_se_deg']:.3f} deg "
          f"(counter-clockwise), water track {summary['n_wt_used']} of {summary['n_wt_total']} points")
    print(f"  check on the rotated cruise: A = {summary['check_amplitude']:.4f}, "
          f"phi = {summary['check_phase_deg']:.3f} deg")
    print(f"  acquisition: {summary['acquisition']['text']}")
    print(f"report outputs in {run_dir}/:")
    print("  tables/   table3 and table4 (.csv, .md, .tex)")
    print("  figures/  heading_correction, bottomtrack_residuals, watertrack_points, "
          "watertrack_histograms, calibration_check (.png, .pdf)")
    print("  data/     cruise_rotated.nc (the rotated cruise) and the stage results")
    print("  codas/    ens_hcorr.asc/.ang, btcaluv.out, *.cal, adcpcal.out")
    print(f"  notebooks/ the executed notebooks; summary.json (wall time {summary['wall_time_s']:.1f} s)")
    return 0


def _verify_sample(args) -> int:
    """Open the sample, validate it, re-simulate it from its recorded seed and compare."""
    from . import open_sample, simulate
    from .summary import cruise_summary, truth_summary

    name = args.sample
    ds = open_sample(name)
    truth = open_sample(name, truth=True)
    print(cruise_summary(ds))
    print(truth_summary(truth))
    t0 = time.perf_counter()
    sim, _ = simulate.cruise(truth.attrs["preset"], int(truth.attrs["seed"]))
    elapsed = time.perf_counter() - t0
    du = np.nanmax(np.abs(sim["u"].values - ds["u"].values))
    same_mask = bool((np.isnan(sim["u"].values) == np.isnan(ds["u"].values)).all())
    print(f"re-simulated {name} (preset {truth.attrs['preset']!r}, seed {truth.attrs['seed']}) "
          f"in {elapsed:.1f} s: max |u difference| {du * 1000:.2f} mm/s (storage resolution 1 mm/s), "
          f"same bad-value mask: {same_mask}")
    ok = same_mask and du <= 0.0006
    print("sample check: OK" if ok else "sample check: FAILED (the sample differs from the simulator)")
    return 0 if ok else 1


def _simulate(args) -> int:
    from .simulate import write_sample

    paths = write_sample(args.preset, args.seed, args.out, name=args.name, overwrite=args.overwrite)
    for p in paths:
        print(p)
    return 0


def _check(args) -> int:
    from . import open_cruise
    from .summary import cruise_summary

    ds = open_cruise(args.path)
    print(cruise_summary(ds))
    print("check_cruise: OK")
    return 0


def _run(args) -> int:
    from .runner import run_chain

    summary = run_chain(args.config, progress=not args.no_progress)
    keys = ("amplitude", "amplitude_se", "phase_deg", "phase_se_deg", "n_wt_used", "n_wt_total",
            "check_amplitude", "check_phase_deg")
    print(f"{summary['cruise_id']}: " + ", ".join(f"{k} {summary.get(k)}" for k in keys))
    print(f"run folder {summary['run_dir']} (summary.json, tables, figures); "
          f"wall time {summary['wall_time_s']:.1f} s")
    return 0


def _batch(args) -> int:
    from .runner import run_batch

    table = run_batch(args.configs, workers=args.workers, scheduler=args.scheduler,
                      summary_csv=args.summary)
    with __import__("pandas").option_context("display.width", 160, "display.max_columns", 20):
        print(table.drop(columns=["run_dir"]).to_string(index=False))
    n_bad = int((~table["ok"].astype(bool)).sum())
    if n_bad:
        print(f"{n_bad} of {len(table)} cruise(s) failed", file=sys.stderr)
    return 1 if n_bad else 0


def _average(args) -> int:
    """Raw pings (ENR + N1R/N2R) to a cruise netCDF of ensembles (adcpkit.pings.average_pings)."""
    from .io import save_cruise
    from .pings import average_pings

    ds = average_pings(*args.paths, ensemble_seconds=args.ensemble_seconds, heading=args.heading,
                       progress=False if args.no_progress else None, cruise_id=args.cruise_id)
    path = save_cruise(ds, args.out, overwrite=args.overwrite)
    print(f"{ds.sizes['time']} ensembles of {args.ensemble_seconds:g} s from {ds.attrs['n_pings_used']} "
          f"pings ({ds.attrs['n_duplicate_pings']} duplicated, {ds.attrs['n_damaged_pings']} damaged "
          f"dropped; {ds.attrs['n_gaps']} time gap(s)); heading correction at the "
          f"{ds.attrs['heading_correction_level']} level -> {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="adcpkit", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="the main job: the notebook chain on a sample cruise")
    p.add_argument("--sample", default="p10", choices=("p10", "modern"))
    p.add_argument("--runs-dir", default=None, help="parent of the run folder (default: runs/)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_demo)
    p = sub.add_parser("verify-sample", help="validate a sample cruise against the simulator")
    p.add_argument("--sample", default="p10", choices=("p10", "modern"))
    p.set_defaults(func=_verify_sample)
    p = sub.add_parser("run", help="run the notebook chain for one cruise (papermill)")
    p.add_argument("config", help="YAML run configuration")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)
    p = sub.add_parser("batch", help="run the chain for many cruises in parallel")
    p.add_argument("configs", nargs="+", help="YAML run configurations, one per cruise")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: CPUs)")
    p.add_argument("--scheduler", default=None, help="dask.distributed scheduler address")
    p.add_argument("--summary", default=None, help="CSV of the cross-cruise summary")
    p.set_defaults(func=_batch)
    p = sub.add_parser("simulate", help="simulate a cruise and write <name>.nc and <name>_truth.nc")
    p.add_argument("--preset", default="p10", choices=("p10", "modern"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=".", help="output folder")
    p.add_argument("--name", default=None, help="file stem (default: the preset name)")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_simulate)
    p = sub.add_parser("check", help="open a cruise netCDF file and run check_cruise")
    p.add_argument("path")
    p.set_defaults(func=_check)
    p = sub.add_parser("average", help="average raw pings (ENR with N1R/N2R logs) to ensembles")
    p.add_argument("paths", nargs="+", help="ENR files and their .N1R/.N2R (or plain NMEA) logs")
    p.add_argument("--ensemble-seconds", type=float, default=300.0, help="ensemble length, s (300)")
    p.add_argument("--heading", default="attitude", choices=("attitude", "gyro"),
                   help="per-ping accurate heading (default) or gyro only (ensemble-level correction)")
    p.add_argument("--cruise-id", default=None, help="cruise name (default: the first ENR file's stem)")
    p.add_argument("--out", required=True, help="output cruise netCDF")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_average)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, FileExistsError, RuntimeError) as err:
        print(f"adcpkit {args.command}: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
