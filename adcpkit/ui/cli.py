"""Command line of adcpkit (``python -m adcpkit``, also installed as ``adcpkit``).

Subcommands are declared in one place each, with the :func:`subcommand` decorator::

    @subcommand("average", "average raw pings to ensembles",
                arg("raw", help="raw PD0 file", type=input_path("PD0")),
                arg("--out", help="output netCDF file"))
    def _average(args) -> int:
        ...
        return 0

Every subcommand gets the same treatment from :func:`main`: a bad argument, a missing, empty,
unreadable or wrong-format file and every adcpkit error print one line
(``adcpkit <command>: <reason>``) on stderr and exit 2; Ctrl-C exits 130; an unexpected error
prints one line and exits 3 (``ADCPKIT_TRACEBACK=1`` shows the traceback). Warnings print as one
line each.
"""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
import warnings
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["main", "subcommand", "arg", "input_path", "UsageError", "SUBCOMMANDS"]

DOCS_CONFIG = "docs/configuration.md"


class UsageError(ValueError):
    """A user error found by the command line itself (exit 2, one line)."""


@dataclass
class Subcommand:
    name: str
    help: str
    func: object
    args: tuple = ()
    description: str | None = None
    epilog: str | None = None


@dataclass(frozen=True)
class _Arg:
    flags: tuple
    kwargs: dict = field(default_factory=dict)


#: The subcommands, in the order of ``adcpkit --help``.
SUBCOMMANDS: dict[str, Subcommand] = {}


def arg(*flags, **kwargs) -> _Arg:
    """One argument of a subcommand (the arguments of ``ArgumentParser.add_argument``; every
    argument needs ``help``)."""
    if "help" not in kwargs:
        raise TypeError(f"argument {flags} needs a help line")
    return _Arg(flags, kwargs)


def subcommand(name: str, help: str, *args: _Arg, description: str | None = None, epilog: str | None = None):
    """Register a subcommand: ``func(args) -> exit code``, its help line and its arguments."""
    def register(func):
        SUBCOMMANDS[name] = Subcommand(name, help, func, args, description, epilog)
        return func
    return register


# ---------------------------------------------------------------------------------------------
# Input checks shared by every subcommand
# ---------------------------------------------------------------------------------------------

from adcpkit.io.inputs import sample_source  # noqa: E402 - the input forms, read in one place
from adcpkit.io.sample import SAMPLES  # noqa: E402
from adcpkit.io.sniff import is_netcdf, not_netcdf_reason  # noqa: E402 - one list of file signatures


def check_input_file(path: str | os.PathLike, kind: str) -> Path:
    """Raise :class:`UsageError` unless `path` is an existing, readable, non-empty file."""
    p = Path(path)
    if not p.exists():
        raise UsageError(f"{p}: no such file (expected {kind})")
    if p.is_dir():
        raise UsageError(f"{p} is a folder, not {kind}")
    if not os.access(p, os.R_OK):
        raise UsageError(f"{p}: permission denied (cannot read {kind})")
    if p.stat().st_size == 0:
        raise UsageError(f"{p} is empty (expected {kind})")
    return p


def check_netcdf_file(path: str | os.PathLike) -> Path:
    """Raise :class:`UsageError` unless `path` is a readable file that starts like netCDF."""
    p = check_input_file(path, "a netCDF cruise file")
    if not is_netcdf(p):
        raise UsageError(f"{p} {not_netcdf_reason(p)}")
    return p


def input_path(kind: str):
    """An argparse ``type`` for an input file (`kind`: what it should be, ``"netCDF"`` checks the
    format too)."""
    def check(text: str) -> Path:
        try:
            return check_netcdf_file(text) if kind == "netCDF" else check_input_file(text, kind)
        except UsageError as err:
            raise argparse.ArgumentTypeError(str(err)) from None
    check.__name__ = kind
    return check


def positive_int(text: str) -> int:
    """An argparse ``type``: a whole number >= 1 (argparse names the option in the message)."""
    return _whole_number(text, 1, "a positive whole number")


def non_negative_int(text: str) -> int:
    """An argparse ``type``: a whole number >= 0 (argparse names the option in the message)."""
    return _whole_number(text, 0, "a whole number >= 0")


def _whole_number(text: str, least: int, what: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, found {text!r}") from None
    if n < least:
        raise argparse.ArgumentTypeError(f"expected {what}, found {text!r}")
    return n


def shown_path(path) -> str:
    """A path as the command line prints it: normalised (no ``..``), relative to the working
    folder when it is inside it, else absolute."""
    p = Path(os.path.normpath(os.path.abspath(path)))
    try:
        return str(p.relative_to(Path.cwd())) or "."
    except ValueError:
        return str(p)


def _round_se(value, se) -> str:
    from adcpkit.report.summary import format_estimate

    return format_estimate(value, se)


def _run_config_epilog() -> str:
    from adcpkit.chain.config import RAW_CONFIG_KEYS, RUN_KEYS

    lines = ["configuration keys (YAML; full description and examples in "
             f"{DOCS_CONFIG}):"]
    for key, spec in {**RUN_KEYS, **RAW_CONFIG_KEYS}.items():
        default = "" if spec.default is None or spec.default in ({}, []) else f" (default: {_yaml(spec.default)})"
        text = f"{key}{' (required)' if spec.required else ''}: {spec.help}{default}"
        lines += textwrap.wrap(text, width=88, initial_indent="  ", subsequent_indent="      ",
                               break_long_words=False, break_on_hyphens=False)
    return "\n".join(lines)


def _yaml(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return "[" + ", ".join(map(str, value)) + "]"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _wrap(text: str | None) -> str | None:
    return None if text is None else "\n".join(textwrap.wrap(text, 88, break_long_words=False,
                                                             break_on_hyphens=False))


_SE_OF = {"amplitude": "amplitude_se", "phase_deg": "phase_se_deg", "check_amplitude": "amplitude_se",
          "check_phase_deg": "phase_se_deg"}


def _rounded_table(table):
    """The batch table with each estimate rounded by its standard error (as the tables are)."""
    import math

    out = table.copy().astype(object)
    for i, row in table.iterrows():
        for col, se_col in _SE_OF.items():
            v, se = row.get(col), row.get(se_col)
            if isinstance(v, (int, float)) and isinstance(se, (int, float)) and math.isfinite(se) and se > 0:
                value, _, err = _round_se(v, se).partition(" +/- ")
                out.at[i, col] = value
                if not col.startswith("check_"):  # the check uses the estimate's SE
                    out.at[i, se_col] = err
    return out


def _print_calibration(summary: dict, *, title: str) -> None:
    """The calibration of a run summary, numbers rounded by their standard errors."""
    print(title)
    print(f"  amplitude A = {_round_se(summary['amplitude'], summary['amplitude_se'])} "
          f"(from {summary.get('amplitude_source', 'water track')})")
    sources = list(summary.get("phase_sources") or [])
    how = (f"inverse-variance combination of {len(sources)} estimates: " + "; ".join(sources)
           if len(sources) > 1 else (f"from {sources[0]}" if sources else "")).strip()
    print(f"  phase phi   = {_round_se(summary['phase_deg'], summary['phase_se_deg'])} deg "
          f"(counter-clockwise), {how}")
    if "check_amplitude_se" in summary:
        print(f"  check on the rotated cruise: A = "
              f"{_round_se(summary['check_amplitude'], summary['check_amplitude_se'])}, phi = "
              f"{_round_se(summary['check_phase_deg'], summary['check_phase_se_deg'])} deg")
    if isinstance(summary.get("acquisition"), dict):
        print(f"  acquisition: {summary['acquisition']['text']}")
    line = _offset_line(summary)
    if line:
        print(f"  {line}")


def _offset_text(o: dict, *, residual: bool = False) -> str:
    """An estimated offset of summary.json in words: the numbers with SEs and whether the joint
    test of "no offset" finds one (significant or not), or "weak signal"."""
    import math

    ses = [o.get("starboard_se_m", float("nan")), o.get("forward_se_m", float("nan"))]
    if o.get("strength") == "weak" or not all(isinstance(v, (int, float)) and math.isfinite(v)
                                              for v in (o.get("starboard_m"), o.get("forward_m"))):
        se = max((v for v in ses if isinstance(v, (int, float)) and math.isfinite(v)), default=None)
        return (f"weak signal ({o.get('n_turns', 0)} turns" + (f", SE {se:.1f} m" if se is not None else "")
                + ")")
    what = "residual " if residual else ""
    numbers = (f"{what}starboard {_round_se(o['starboard_m'], ses[0])} m, forward "
               f"{_round_se(o['forward_m'], ses[1])} m")
    p = o.get("p_value")
    test = ("joint test p < 0.001" if isinstance(p, (int, float)) and p < 0.001
            else f"joint test p = {p:.2g}" if isinstance(p, (int, float)) and math.isfinite(p) else "")
    if o.get("strength") == "significant":
        return f"{numbers} (significant{', ' + test if test else ''})"
    if o.get("strength") == "not significant":
        turns = f"{o['n_turns']} turns" if isinstance(o.get("n_turns"), int) else ""
        why = ", ".join(t for t in (test, turns) if t)
        return f"{numbers}: not significant{' (' + why + ')' if why else ''}, no evidence of an offset"
    return f"{numbers} ({o.get('strength', '')})"


def _offset_line(summary: dict) -> str | None:
    """The transducer-offset line of a run summary: what was applied after stage 1
    (``transducer_offset_applied``) and the estimate of notebook 05 (``transducer_offset``)."""
    applied, est = summary.get("transducer_offset_applied"), summary.get("transducer_offset")
    if isinstance(applied, dict) and applied.get("applied", True):
        if applied.get("source") == "estimated":
            numbers = _offset_text(applied)
        else:
            numbers = f"starboard {applied['starboard_m']:.2f} m, forward {applied['forward_m']:.2f} m"
        line = f"transducer offset applied ({applied.get('source', 'given')}): {numbers}"
        if isinstance(est, dict):
            line += f"; estimate after it: {_offset_text(est, residual=True)}"
        return line
    if isinstance(applied, dict):  # "estimate" asked for, too weak to apply
        return f"transducer offset not applied: {_offset_text(applied)}"
    if isinstance(est, dict):
        text = _offset_text(est)
        hint = (" (notebook 01 parameter transducer_offset applies it)" if est.get("strength") == "significant"
                else "")
        return f"transducer offset (estimated, not applied): {text}{hint}"
    return None


# ---------------------------------------------------------------------------------------------
# Subcommands
# ---------------------------------------------------------------------------------------------

@subcommand("demo", "the main job: the notebook chain on a sample cruise",
            arg("--sample", default="p10", choices=SAMPLES, help="sample cruise (default p10)"),
            arg("--runs-dir", default=None, help="parent of the run folder (default: runs/)"),
            arg("--pdf", action="store_true", help="also write the figures as PDF"),
            arg("--no-progress", action="store_true", help="do not print each notebook's time"),
            description="Run the notebook chain (01-05) on a sample cruise and print the calibration. "
                        "A previous demo run's outputs move to runs/<cruise_id>/previous/<UTC time>/.")
def _demo(args) -> int:
    from adcpkit.chain.runner import run_chain
    from adcpkit.chain.workbench import default_runs_dir

    runs = args.runs_dir or str(default_runs_dir())
    if Path(runs).exists() and not Path(runs).is_dir():
        raise UsageError(f"--runs-dir {runs} is not a folder")
    config = {"cruise": sample_source(args.sample), "runs_dir": runs, "cell_timeout_s": 1800,
              "overwrite": True, "figure_formats": ["png", "pdf"] if args.pdf else ["png"]}
    summary = run_chain(config, progress=not args.no_progress)
    run_dir = shown_path(summary["run_dir"])
    _print_calibration(summary, title=f"calibration of sample {args.sample!r} ({summary['cruise_id']}):")
    ext = ".png, .pdf" if args.pdf else ".png"
    print(f"report outputs in {run_dir}/:")
    print("  tables/   table3 and table4 (.csv, .md, .tex)")
    print("  figures/  heading_correction, bottomtrack_residuals, watertrack_points, "
          f"watertrack_histograms, calibration_check, transducer_offset, calibration_by_depth ({ext})")
    print("  data/     cruise_rotated.nc (the rotated cruise) and the stage results")
    print("  codas/    ens_hcorr.asc/.ang, btcaluv.out, *.cal, adcpcal.out")
    print(f"  notebooks/ the executed notebooks; summary.json and manifest.json (run {summary['run_id']}, "
          f"wall time {summary['wall_time_s']:.1f} s)")
    _print_report_paths(Path(run_dir))
    return 0


def _print_report_paths(run_dir: Path) -> None:
    """The calibration section written at the end of a run (``report/``), if it was."""
    html = run_dir / "report" / "calibration.html"
    if html.exists():
        pdf = html.with_suffix(".pdf")
        print(f"cruise-report section: {html}" + (f" and {pdf.name}" if pdf.exists() else "")
              + " (rewrite it with adcpkit report RUN_DIR)")


@subcommand("report", "write the calibration section of a cruise report from a run folder",
            arg("run_dir", help="run folder written by adcpkit run or demo (runs/<cruise_id>/)"),
            arg("--no-pdf", action="store_true", help="write the HTML and LaTeX only (no pdflatex)"),
            description="Write RUN_DIR/report/: calibration.html (one self-contained page, readable "
                        "offline), calibration.tex and calibration.pdf (pdflatex): the text from the run's "
                        "numbers, Tables 3 and 4 and the figures with captions. The run's other files are "
                        "only read. adcpkit run and demo write it at their end.")
def _report(args) -> int:
    from adcpkit.report.section import write_report

    files = write_report(args.run_dir, pdf=not args.no_pdf)
    for path in (files.html, files.tex, files.pdf):
        if path is not None:
            print(path)
    return 0


@subcommand("verify-sample", "validate a sample cruise against the simulator",
            arg("--sample", default="p10", choices=SAMPLES, help="sample cruise (default p10)"))
def _verify_sample(args) -> int:
    import time

    import numpy as np

    from adcpkit import open_sample, simulate
    from adcpkit.report.summary import cruise_summary, truth_summary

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


@subcommand("run", "run the notebook chain for one cruise",
            arg("config", type=input_path("a YAML run configuration"), help="YAML run configuration file"),
            arg("--overwrite", action="store_true",
                help="reuse an existing run folder: its outputs move to previous/<UTC time>/"),
            arg("--engine", choices=("kernel", "papermill"), default=None,
                help="kernel: the chain in one kernel (default); papermill: a kernel per notebook"),
            arg("--no-progress", action="store_true", help="do not print each notebook's time"),
            description="Run the notebooks 01-05 for one cruise into runs/<cruise_id>/. The whole "
                        "configuration and every notebook's parameters are checked before the first "
                        "notebook runs.",
            epilog="__RUN_KEYS__")
def _run(args) -> int:
    from adcpkit.chain.runner import run_chain

    summary = run_chain(args.config, progress=not args.no_progress, overwrite=args.overwrite or None,
                        engine=args.engine)
    if "amplitude_se" in summary:
        _print_calibration(summary, title=f"{summary['cruise_id']} (run {summary['run_id']}):")
    print(f"run folder {shown_path(summary['run_dir'])} (summary.json, manifest.json, tables, figures); "
          f"wall time {summary['wall_time_s']:.1f} s")
    _print_report_paths(Path(summary["run_dir"]))
    return 0


@subcommand("batch", "run the chain for many cruises in parallel",
            arg("configs", nargs="+", type=input_path("a YAML run configuration"),
                help="YAML run configuration files, one per cruise"),
            arg("--workers", type=positive_int, default=None, help="worker processes (default: CPUs)"),
            arg("--scheduler", default=None, help="dask.distributed scheduler address (tcp://host:8786)"),
            arg("--summary", default=None, help="CSV file of the cross-cruise summary "
                                                "(default: <runs_dir>/batch_summary.csv)"),
            arg("--overwrite", action="store_true",
                help="reuse existing run folders: their outputs move to previous/<UTC time>/"),
            description="Run the chain for each configuration (all are checked before any runs) and "
                        "print the cross-cruise summary.",
            epilog=f"configuration keys: see adcpkit run --help and {DOCS_CONFIG}")
def _batch(args) -> int:
    import pandas as pd

    from adcpkit.chain.runner import run_batch

    table = run_batch(args.configs, workers=args.workers, scheduler=args.scheduler,
                      summary_csv=args.summary, overwrite=args.overwrite or None)
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(_rounded_table(table.drop(columns=["run_dir"])).to_string(index=False))
    n_bad = int((~table["ok"].astype(bool)).sum())
    if n_bad:
        print(f"{n_bad} of {len(table)} cruise(s) failed", file=sys.stderr)
    return 1 if n_bad else 0


@subcommand("history", "calibration history across cruises (CSV, Markdown, netCDF, trend figures)",
            arg("paths", nargs="+", metavar="RUN_DIR_OR_FILE",
                help="run folders (summary.json), summary.json files, CODAS adcpcal.out/btcaluv.out"),
            arg("--out", required=True, help="output folder"),
            arg("--yearbase", type=int, nargs="+", default=None, metavar="YEAR",
                help="year base of the CODAS files' decimal days, the year of the cruise's first day: one "
                     "for all, or one per CODAS file outside a run folder, in order (needed for those)"),
            arg("--alpha", type=float, default=0.01,
                help="false-alarm rate of the jump test, per test (default 0.01)"))
def _history(args) -> int:
    from adcpkit.report.history import write_history
    from adcpkit.stages.history import YearbaseError, calibration_history

    for path in args.paths:
        if not Path(path).exists():
            raise UsageError(f"{path}: no such run folder or file")
    if not 0 < args.alpha < 1:
        raise UsageError(f"--alpha must be between 0 and 1; found {args.alpha:g}")
    try:
        hist = calibration_history(args.paths, yearbase=args.yearbase, alpha=args.alpha)
    except YearbaseError as err:  # the library names the keyword; name the flag
        raise UsageError(str(err).replace("(yearbase=YYYY; adcpkit history --yearbase YYYY)",
                                          "with --yearbase YYYY")) from None
    print(hist.summary())
    for p in write_history(hist, args.out):
        print(shown_path(p))
    return 0


def _raw_input(text: str) -> Path:
    """An argparse ``type`` for ``average``: a UHDAS cruise directory, or an ENR file or log."""
    from adcpkit.io.inputs import looks_like_uhdas_dir

    if Path(text).is_dir():
        if looks_like_uhdas_dir(text):
            return Path(text)
        raise argparse.ArgumentTypeError(f"{text} is a folder but not a UHDAS cruise directory (no "
                                         "raw/<instrument>/*.raw); give ENR files and their logs instead")
    return input_path("an ENR file, an NMEA log or a UHDAS cruise directory")(text)


def _devices(items: list[str] | None) -> dict | None:
    """``--device role=name`` items as the ``devices`` mapping of :func:`average_pings`."""
    if not items:
        return None
    out = {}
    for item in items:
        role, sep, name = item.partition("=")
        if not sep or not role or not name:
            raise UsageError(f"--device expects role=device (e.g. attitude=posmv); found {item!r}")
        out[role] = name
    return out


@subcommand("average", "average raw pings (VmDas ENR with N1R/N2R logs, or a UHDAS cruise directory) to a "
            "cruise netCDF of ensembles",
            arg("paths", nargs="+", type=_raw_input,
                help="ENR files and their .N1R/.N2R (or plain NMEA) logs, any order; or one UHDAS cruise "
                     "directory (raw/<instrument>/*.raw with its rbin/ or text logs)"),
            arg("--instrument", default=None,
                help="UHDAS: the ADCP's folder under raw/ (e.g. os75; default: the only one); VmDas: the "
                     "sonar name (default from the files)"),
            arg("--device", action="append", metavar="ROLE=DEVICE",
                help="UHDAS: the device of a role (position, heading, attitude), e.g. --device "
                     "attitude=posmv or --device heading=gyro2; repeatable; 'none' for none"),
            arg("--ensemble-seconds", type=float, default=300.0, help="ensemble length, s (default 300)"),
            arg("--heading", default="attitude", choices=("attitude", "gyro"),
                help="per-ping accurate heading (default attitude) or gyro only (ensemble-level correction)"),
            arg("--cruise-id", default=None, help="cruise name (default: the first ENR file's stem)"),
            arg("--out", required=True, help="output cruise netCDF file"),
            arg("--overwrite", action="store_true", help="replace an existing output file"),
            arg("--stream-seconds", type=float, default=10.0,
                help="decimation of the kept attitude and fix streams, s (default 10; 0 keeps every ping's)"),
            arg("--log-workers", type=int, default=None,
                help="processes reading the NMEA logs ahead of the pings (1: none; default: 2 with "
                     "2 or more CPUs and more than 32 MB of logs, else 1)"),
            arg("--workers", type=int, default=1,
                help="spread the files over this many dask workers (default 1: serial)"),
            arg("--scheduler", default=None,
                help="dask scheduler: processes, threads, synchronous or a dask.distributed address"),
            arg("--n-chunks", type=int, default=None,
                help="time chunks of the cruise for the dask workers (default 2 x workers)"),
            arg("--no-progress", action="store_true", help="no progress bar"))
def _average(args) -> int:
    from adcpkit.io import save_cruise
    from adcpkit.stages.pings import average_pings

    if args.ensemble_seconds <= 0:
        raise UsageError(f"--ensemble-seconds must be positive; found {args.ensemble_seconds:g}")
    if args.stream_seconds < 0:
        raise UsageError(f"--stream-seconds must be 0 or positive; found {args.stream_seconds:g}")
    for name in ("log_workers", "workers", "n_chunks"):
        val = getattr(args, name)
        if val is not None and val < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be at least 1; found {val}")
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out} exists; give --overwrite to replace it")
    devices = _devices(args.device)
    if devices is not None and not (len(args.paths) == 1 and args.paths[0].is_dir()):
        raise UsageError("--device is for a UHDAS cruise directory; VmDas files name their logs")
    ds = average_pings(*args.paths, ensemble_seconds=args.ensemble_seconds, heading=args.heading,
                       progress=False if args.no_progress else None, cruise_id=args.cruise_id,
                       stream_seconds=args.stream_seconds, log_workers=args.log_workers,
                       workers=args.workers, scheduler=args.scheduler, n_chunks=args.n_chunks,
                       instrument=args.instrument, devices=devices)
    _check_averaged(ds, args.paths)
    path = save_cruise(ds, out, overwrite=args.overwrite)
    print(f"{ds.sizes['time']} ensembles of {args.ensemble_seconds:g} s from {ds.attrs['n_pings_used']} "
          f"pings ({ds.attrs['n_duplicate_pings']} duplicated, {ds.attrs['n_damaged_pings']} damaged "
          f"dropped; {ds.attrs['n_gaps']} time gap(s)); heading correction at the "
          f"{ds.attrs['heading_correction_level']} level -> {path}")
    if "uhdas_instrument" in ds.attrs:
        print(f"UHDAS {ds.attrs['uhdas_instrument']}: positions {ds.attrs['uhdas_position_device']}, gyro "
              f"{ds.attrs['uhdas_heading_device']}, attitude {ds.attrs['uhdas_attitude_device']} "
              f"({ds.attrs['uhdas_log_source']}); ping UTC from the clock fit of "
              f"{ds.attrs['uhdas_clock_segments']} segment(s), PC - UTC "
              f"{ds.attrs['uhdas_pc_minus_utc_min_s']:.1f} to {ds.attrs['uhdas_pc_minus_utc_max_s']:.1f} s")
    return 0


def _check_averaged(ds, paths) -> None:
    """Refuse to write averaged ensembles that are no cruise for the chain: without positions
    (ENR pings without their NMEA logs) or failing :func:`adcpkit.check_cruise`; nothing is
    written, the exit status is 2."""
    import numpy as np

    from adcpkit.core.schema import check_cruise
    from adcpkit.exceptions import CruiseFormatError
    from adcpkit.io.sniff import file_kind

    logs = [p for p in paths if file_kind(p) in ("nmea", "gzip", "text")]
    if ds.attrs.get("position_source") == "none" or not np.isfinite(ds["lon"].values).any():
        given = (f"the logs given ({', '.join(Path(p).name for p in logs)}) hold no GGA fixes"
                 if logs else "no NMEA log was given")
        raise UsageError(f"the averaged ensembles have no positions: {given} and the PD0 files have no "
                         "navigation block; give the ENR files with their .N1R (fixes) and .N2R (headings) "
                         "logs; nothing was written")
    try:
        check_cruise(ds)
    except CruiseFormatError as err:
        raise UsageError(f"the averaged ensembles are not a valid cruise ({_one_line(err)}); nothing was "
                         "written") from None


@subcommand("simulate", "simulate a cruise and write <name>.nc and <name>_truth.nc",
            arg("--preset", default="p10", choices=("p10", "modern"), help="simulator preset (default p10)"),
            arg("--seed", type=non_negative_int, default=0, help="random seed, a whole number >= 0 (default 0)"),
            arg("--out", default=".", help="output folder (default: the current folder)"),
            arg("--name", default=None, help="file stem (default: <preset>_seed<seed>)"),
            arg("--cruise-id", default=None, help="cruise_id attribute (default: <preset>sim_seed<seed>; "
                                                  "it names the run folder)"),
            arg("--overwrite", action="store_true", help="replace existing files"))
def _simulate(args) -> int:
    from adcpkit.simulate import write_sample

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    cruise_id = args.cruise_id or f"{args.preset}sim_seed{args.seed}"
    name = args.name or f"{args.preset}_seed{args.seed}"
    try:
        paths = write_sample(args.preset, args.seed, out, name=name, overwrite=args.overwrite,
                             cruise_id=cruise_id)
    except FileExistsError as err:  # the library's message names the keyword; name the flag
        path = str(err).split(" exists", 1)[0]
        raise UsageError(f"{path} exists; give --overwrite to replace it") from None
    for p in paths:
        print(shown_path(p))
    return 0


@subcommand("check", "open a cruise netCDF file and validate it against the data model",
            arg("path", type=input_path("netCDF"), help="cruise netCDF file"))
def _check(args) -> int:
    from adcpkit import open_cruise
    from adcpkit.chain.checks import damaged_text, truth_file_text
    from adcpkit.core.schema import check_cruise
    from adcpkit.exceptions import CruiseFormatError
    from adcpkit.report.summary import cruise_summary

    try:
        ds = open_cruise(args.path, check=False)
    except (OSError, RuntimeError) as err:  # it starts like netCDF (input_path): damaged
        raise UsageError(damaged_text(args.path, err)) from None
    try:
        check_cruise(ds)
    except CruiseFormatError:
        truth = truth_file_text(ds, args.path)
        if truth:
            raise UsageError(truth) from None
        raise
    print(cruise_summary(ds))
    print("check_cruise: OK")
    return 0


@subcommand("verify", "recheck a run folder's checksums and rerun its chain to compare the numbers",
            arg("run_dir", help="run folder written by adcpkit run (it has manifest.json)"),
            arg("--no-rerun", action="store_true", help="check the checksums only"),
            arg("--no-progress", action="store_true", help="do not print each notebook's time"))
def _verify(args) -> int:
    from adcpkit.chain.runner import verify_run

    res = verify_run(args.run_dir, rerun=not args.no_rerun, progress=not args.no_progress)
    for k, (a, b) in res["compared"].items():
        print(f"  {k}: recorded {a!r}, rerun {b!r}")
    if res["ok"]:
        what = "checksums match" + (" and the rerun gives the same numbers" if res.get("rerun") else "")
        if res.get("interactive") and not args.no_rerun:
            what += " (a folder written stage by stage interactively: no configuration to rerun)"
        print(f"verify {args.run_dir} (run {res['run_id']}): OK, {what}")
        return 0
    print(f"verify {args.run_dir} (run {res['run_id']}): FAILED: " + "; ".join(res["problems"]),
          file=sys.stderr)
    return 1


# ---------------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------------

class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Help lines wrapped between words only (never inside a word or at a hyphen)."""

    def _split_lines(self, text, width):
        return textwrap.wrap(" ".join(text.split()), width, break_long_words=False, break_on_hyphens=False)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text or type(err).__name__


def _show_warning(command):
    def show(message, category, filename, lineno, file=None, line=None):
        print(f"adcpkit {command}: {category.__name__}: {_one_line(message)}", file=sys.stderr)
    return show


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = _Parser(prog="adcpkit", description=_wrap("Shipboard ADCP calibration: the notebook chain, "
                     "batch runs, the simulator and file checks. Run configurations: "
                     f"{DOCS_CONFIG}."), formatter_class=_Formatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    for cmd in SUBCOMMANDS.values():
        epilog = _run_config_epilog() if cmd.epilog == "__RUN_KEYS__" else _wrap(cmd.epilog)
        description = _wrap(cmd.description or cmd.help[:1].upper() + cmd.help[1:] + ".")
        p = sub.add_parser(cmd.name, help=cmd.help, description=description,
                           epilog=epilog, formatter_class=_Formatter)
        for a in cmd.args:
            p.add_argument(*a.flags, **a.kwargs)
        p.set_defaults(func=cmd.func)
    return parser


def _release_interrupted(err: BaseException) -> None:
    """Free what an interrupted notebook left behind before the last line is printed: the
    notebook client's cancelled tasks, held by the interrupt's traceback and context, say
    "Task exception was never retrieved" on stderr when they are collected, which came after
    the one line the user should read last."""
    import gc

    err.__context__ = err.__cause__ = None
    err.__traceback__ = None
    gc.collect()


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code (0 ok, 1 a check or a batch cruise failed,
    2 a user error, 3 an unexpected error, 130 interrupted)."""
    from adcpkit.exceptions import AdcpkitError

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help (0) or a bad argument (2, one line already printed)
        return done.code if isinstance(done.code, int) else 2
    prefix = f"adcpkit {args.command}"
    if args.command in ("demo", "run", "batch", "verify"):
        from adcpkit.chain.runner import quick_notebook_imports

        quick_notebook_imports()
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning(args.command)
        try:
            return args.func(args)
        except KeyboardInterrupt as err:  # the runner's RunInterrupted says where, and what to do
            detail = _one_line(err) if str(err).strip() else ""
            _release_interrupted(err)
            print(f"{prefix}: interrupted" + (f" {detail}" if detail else ""), file=sys.stderr)
            return 130
        except (AdcpkitError, UsageError, ValueError, OSError, RuntimeError) as err:
            if os.environ.get("ADCPKIT_TRACEBACK"):
                raise
            print(f"{prefix}: {_one_line(err)}", file=sys.stderr)
            return 2
        except Exception as err:  # a bug: still one line, the traceback on request
            if os.environ.get("ADCPKIT_TRACEBACK"):
                raise
            print(f"{prefix}: unexpected error {type(err).__name__}: {_one_line(err)} (a bug; "
                  "ADCPKIT_TRACEBACK=1 shows the traceback)", file=sys.stderr)
            return 3


if __name__ == "__main__":
    sys.exit(main())
