"""The entry point: :func:`average_pings`, a short driver of the plan, the chunks and the
Dataset."""

from __future__ import annotations

import os
import sys
from typing import Literal

import xarray as xr

from adcpkit.io.uhdas import is_uhdas_dir
from adcpkit.io.vmdas import classify_files
from adcpkit.stages.pings._helpers import NS, PingAverageError
from adcpkit.stages.pings.attitude import HeadingOptions
from adcpkit.stages.pings.chunk import average_chunk
from adcpkit.stages.pings.editing import EDIT_DEFAULTS, PingEditOptions
from adcpkit.stages.pings.options import AverageOptions
from adcpkit.stages.pings.output import cruise_from_chunks
from adcpkit.stages.pings.parallel import run_on_dask
from adcpkit.stages.pings.plan import log_spans, pd0_span, plan_chunks
from adcpkit.stages.pings.uhdas import uhdas_inputs

__all__ = ["average_pings"]


def _use_progress(progress: bool | None) -> bool:
    if progress is not None:
        return bool(progress)
    if "ipykernel" in sys.modules:
        return True
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


def _check_arguments(heading, gyro, ensemble_seconds, chunk_pings, stream_seconds, workers, n_chunks) -> None:
    if heading not in ("attitude", "gyro"):
        raise ValueError(f"heading must be 'attitude' or 'gyro'; found {heading!r}")
    if gyro not in ("auto", "hdt", "leader"):
        raise ValueError(f"gyro must be 'auto', 'hdt' or 'leader'; found {gyro!r}")
    if not ensemble_seconds > 0:
        raise ValueError(f"ensemble_seconds must be positive; found {ensemble_seconds!r}")
    if int(chunk_pings) < 100:
        raise ValueError(f"chunk_pings must be at least 100; found {chunk_pings!r}")
    if not float(stream_seconds) >= 0:
        raise ValueError(f"stream_seconds must be 0 or positive; found {stream_seconds!r}")
    if int(workers) < 1 or (n_chunks is not None and int(n_chunks) < 1):
        raise ValueError(f"workers and n_chunks must be at least 1; found {workers!r} and {n_chunks!r}")


def _serial(jobs, logs, opts, order, progress) -> list:
    """The chunks in this process, with a progress bar over the PD0 bytes."""
    bar = None
    if _use_progress(progress):
        from tqdm.auto import tqdm
        bar = tqdm(total=sum(p.stat().st_size for p in order), unit="B", unit_scale=True, desc="average_pings")
    try:
        return [average_chunk(f, own, logs, lo, hi, opts, bar) for f, own, lo, hi in jobs]
    finally:
        if bar is not None:
            bar.close()


def _inputs(paths, instrument, devices, cruise_id):
    """The PD0 files, the logs, their spans, the input's attributes, the instrument name and the
    cruise id: of a UHDAS cruise directory (:mod:`~adcpkit.stages.pings.uhdas`) or of ENR files
    and their logs (spans None: :func:`~adcpkit.stages.pings.plan.log_spans` needs the PD0
    files' spans)."""
    if not paths:
        raise PingAverageError("average_pings needs at least one ENR file (and its N1R/N2R logs)")
    if len(paths) == 1 and is_uhdas_dir(paths[0]):  # a UHDAS cruise directory
        uh = uhdas_inputs(paths[0], instrument, devices)
        return uh.files, uh.logs, uh.spans, uh.attrs, None, cruise_id or uh.cruise_id
    if devices is not None:
        raise ValueError("devices= is for a UHDAS cruise directory; VmDas files name their logs")
    pd0_paths, nmea_paths = classify_files(paths)
    if not pd0_paths:
        raise PingAverageError(f"no PD0 (ENR) file among {[str(p) for p in paths]}")
    return pd0_paths, nmea_paths, None, (), instrument, cruise_id


def average_pings(*paths: str | os.PathLike, ensemble_seconds: float = 300.0,
                  heading: Literal["attitude", "gyro"] = "attitude",
                  gyro: Literal["auto", "hdt", "leader"] = "auto",
                  ping: Literal["nb", "bb"] | None = None,
                  alignment: float | None = None, use_tilts: bool = True,
                  transducer_depth: float | None = None, pc_clock_offset: float | None = None,
                  correlation_min: float | None = None, pg_min: float = EDIT_DEFAULTS["pg_min"],
                  error_velocity_max: float | None = None,
                  sidelobe: bool = EDIT_DEFAULTS["sidelobe"], top_bins: int = EDIT_DEFAULTS["top_bins"],
                  weak_profile_percent: float | None = None,
                  reference_bins: tuple[int, int] = EDIT_DEFAULTS["reference_bins"],
                  spike_max: float = EDIT_DEFAULTS["spike_max"],
                  bt_error_velocity_max: float = EDIT_DEFAULTS["bt_error_velocity_max"],
                  weak_profile_method: Literal["reference", "uhdas"] = EDIT_DEFAULTS["weak_profile_method"],
                  amplitude_spike_max: float = EDIT_DEFAULTS["amplitude_spike_max"],
                  bottom_bump_min: float = EDIT_DEFAULTS["bottom_bump_min"],
                  wire_error_velocity_max: float = EDIT_DEFAULTS["wire_error_velocity_max"],
                  attitude_max_gap_s: float = 5.0, attitude_despike_window: int = 301,
                  attitude_despike_tol_deg: float = 1.0, attitude_min_fraction: float = 0.5,
                  heading_params: dict | None = None, max_fix_gap_s: float = 360.0,
                  gap_warn_s: float | None = None, chunk_pings: int = 20000,
                  stream_seconds: float = 10.0, log_workers: int | None = None, workers: int = 1,
                  scheduler: str | None = None, n_chunks: int | None = None,
                  clock_margin_s: float = 600.0, progress: bool | None = None,
                  cruise_id: str | None = None, instrument: str | None = None,
                  devices: dict | None = None) -> xr.Dataset:
    """Average raw pings (VmDas ENR and its N1R/N2R logs, or a UHDAS cruise directory) to a
    cruise Dataset of ensembles.

    Parameters
    ----------
    *paths : str or path-like
        ENR (or other single-ping PD0) files, any number, any order, and NMEA logs (``.N1R``,
        ``.N2R``, plain NMEA, ``.gz``); kind by extension, else by the first bytes. Or one UHDAS
        cruise directory (a folder with ``raw/<instrument>/*.raw``; docs/uhdas.md): its
        ``.raw`` files with their ping index, and the position, gyro and attitude devices'
        ``rbin`` files (else their text logs), with UTC from UHDAS's monotonic-clock fit
        (:mod:`adcpkit.stages.pings.uhdas`). Never modified.
    ensemble_seconds : float, keyword-only
        Ensemble length, s (300; boundaries at multiples of it since 00:00 UTC of the first day).
    heading : {"attitude", "gyro"}, keyword-only
        "attitude" (default): each ping rotated by its own accurate heading where it has one
        (module docstring); "gyro": pings averaged with the gyro heading, the heading correction
        left to the ensemble level.
    gyro : {"auto", "hdt", "leader"}, keyword-only
        Gyro heading of the pings: N2R ``HDT`` interpolated to the ping ("auto" when the logs
        have HDT) or the variable leader's heading.
    ping : {"nb", "bb"}, optional, keyword-only
        Profile of dual-profile Ocean Surveyor files.
    alignment : float, optional, keyword-only
        Transducer alignment EA, degrees clockwise from the bow to beam 3 (default: the file's).
    use_tilts : bool, keyword-only
        Use each ping's pitch and roll in the rotation (default True).
    transducer_depth : float, optional, keyword-only
        Transducer depth, m (default: median of the variable leader's).
    pc_clock_offset : float, optional, keyword-only
        PC clock minus UTC, s, where neither a navigation block nor a ``$PADCP`` tag gives it.
    correlation_min : float, optional, keyword-only
        Lowest correlation of any beam, counts (default by family, :data:`EDIT_DEFAULTS`;
        0 disables).
    pg_min : float, keyword-only
        Lowest percent good (beam coordinates: of any beam), percent (30; 0 disables).
    error_velocity_max : float, optional, keyword-only
        Largest absolute error velocity, m/s (default by family: OS 0.8, WH/NB 0.5).
    sidelobe : bool, keyword-only
        Reject bins reaching below ``cos(beam angle)`` times the ping's shallowest BT range
        (the side-lobe layer above the bottom), default True.
    top_bins : int, keyword-only
        Bins next to the transducer rejected (ringing), bins (1).
    weak_profile_percent : float or None, keyword-only
        Reject a whole ping with fewer good bins than this in the reference layer, percent
        (UHDAS ``weakprof_percent``; None: by instrument family, 50 for a Workhorse, 30 for the
        others, :data:`EDIT_DEFAULTS`).
    reference_bins : (int, int), keyword-only
        1-based first and last bin of the reference layer for the weak-profile and spike tests
        (2, 20: UHDAS ``rl_startbin``, ``rl_endbin``).
    spike_max : float, keyword-only
        Reject a bin whose deviation from its ping's reference-layer mean differs from the
        ensemble median of that deviation by more than this, m/s (1.0; UHDAS
        ``refavg_valcutoff``).
    bt_error_velocity_max : float, keyword-only
        Largest absolute BT error velocity, m/s (0.5).
    weak_profile_method : {"reference", "uhdas"}, keyword-only
        Weak profiles per ping on the reference layer (default) or UHDAS's test per ensemble.
    amplitude_spike_max : float, keyword-only
        UHDAS ``ampfilt`` against the neighbouring pings, counts (40; 0 disables).
    bottom_bump_min : float, keyword-only
        UHDAS's bottom in the echo amplitude (``bigtarget_ampthresh``), counts (55; 0 disables).
    wire_error_velocity_max : float, keyword-only
        CODAS wire test on station, m/s (0: disabled, as CODAS starts it; CODAS: 0.12). These
        four: :mod:`adcpkit.stages.pings.amplitude` (files without echo intensity skip the
        amplitude ones).
    attitude_max_gap_s : float, keyword-only
        Longest interval between valid attitude samples across which dh is interpolated to a
        ping, s (5).
    attitude_despike_window : int, keyword-only
        Running-median window of the attitude despike, samples (301, as the heading stage).
    attitude_despike_tol_deg : float, keyword-only
        Despike tolerance, degrees (1.0, as the heading stage).
    attitude_min_fraction : float, keyword-only
        Fraction of pings with an accurate heading for ``heading_attitude`` (0.5).
    heading_params : dict, optional, keyword-only
        Parameters of :func:`adcpkit.stages.heading.heading_correction` for the per-ensemble ``dh_k``
        (pass the same to ``calibrate(heading=...)``).
    max_fix_gap_s : float, keyword-only
        Longest fix gap across which positions are interpolated, s (360).
    gap_warn_s : float, optional, keyword-only
        Time gap between pings that gives a warning, s (default max(60, 10 ping intervals)).
    chunk_pings : int, keyword-only
        Pings per processing batch (bounds the memory with the size of one ENR file), pings
        (20000).
    stream_seconds : float, keyword-only
        Decimation of the streams kept for the downstream stages, s (10): the attitude stream
        (``attitude_time``) holds the mean over each block of this length within an ensemble
        (blocks where at least half the pings have an accurate heading) instead of one sample
        per ping, and ``fix_time`` the first fix of each such interval; 0 keeps every ping's
        sample and every fix (memory then grows with the cruise). The per-ensemble positions
        are interpolated from all fixes either way.
    log_workers : int, optional, keyword-only
        Processes reading the NMEA logs ahead of the pings (1: read in this process when the
        pings need them), processes. Default: 2 when the machine has at least 2 CPUs and the
        logs hold more than 32 MB, else 1 (a short run does not pay for the processes' start).
    workers : int, keyword-only
        Spread the files of the cruise over this many dask workers (1: serial, no dask; needs
        the ``dask`` extra). The cruise is split into `n_chunks` runs of consecutive files at
        ensemble boundaries; each worker averages its chunk (the pings with UTC in its range,
        from its files and the neighbouring files' overlap, and the logs of that window) and
        the chunks are concatenated: the same result as the serial run.
    scheduler : str, optional, keyword-only
        Dask scheduler for the chunks: "processes" (default when `workers` > 1), "threads",
        "synchronous" (in this process, for debugging and tests) or the address of a
        dask.distributed scheduler (``tcp://host:8786``).
    n_chunks : int, optional, keyword-only
        Number of chunks (default: 1 serial; 2 × `workers` with dask), chunks.
    clock_margin_s : float, keyword-only
        Largest PC clock offset from UTC assumed when deciding which files a chunk must read,
        s (600).
    progress : bool, optional, keyword-only
        Show a tqdm progress bar (default: in a terminal or notebook, not in batch runs).
    cruise_id : str, optional, keyword-only
        Cruise name (default: the first ENR file's stem).
    instrument : str, optional, keyword-only
        Sonar name as CODAS spells it (default from the fixed leader, e.g. ``os75nb``); for a
        UHDAS cruise directory the ADCP's ``raw/`` folder (``os75``; default: the only one), the
        name in the Dataset then coming from the fixed leader.
    devices : dict, optional, keyword-only
        UHDAS only: the device of each role, ``{"position": "gpsnav", "heading": "gyro",
        "attitude": "posmv"}`` (``"device:message"`` picks a message, ``"ashtech:adu"``; None or
        ``"none"``: no such device); roles not given are found from what is present
        (:func:`adcpkit.io.uhdas.scan_uhdas`). Named in the attributes ``uhdas_*_device``.

    Returns
    -------
    xarray.Dataset
        A cruise Dataset (docs/data-model.md) with ``u``, ``v``, ``pg``, ``heading``,
        ``heading_attitude``, ``bt_u``, ``bt_v``, ``bt_depth``, positions, the (decimated)
        fixes and attitude stream (`stream_seconds`), plus per ensemble ``n_pings``, ``n_bt_pings``,
        ``heading_attitude_fraction``, ``ping_dh`` (mean ping dh), ``ping_dh_reference`` and
        ``ping_dh_source`` (the heading stage's dh_k and source used), and
        ``n_rejected_<test>`` for each test of :data:`EDIT_TESTS` (ping-bins, counted under the
        first failing test) and ``n_accepted`` (ping-bins). Attributes record every threshold
        (``ping_edit_*``), the counts of duplicated, damaged, clock-less and clock-outlier pings
        (``n_clock_outlier_pings``), of pings with a damaged ``$PADCP`` tag (``n_bad_tag_pings``),
        of damaged and undated log lines (``n_bad_log_lines``, ``n_undated_log_lines``), the gaps
        (``n_gaps`` between pings; ``n_fix_gaps``, ``n_hdt_gaps``, ``n_attitude_gaps`` within
        the logs), ``gyro_source`` (with the fractions of pings on HDT and on the leader's
        heading) and ``heading_correction_level`` ("ping" or "ensemble").

    Raises
    ------
    PingAverageError
        No PD0 file, files of different configurations, no pings left.
    TimeSpanError
        The ensembles span more than a cruise plausibly does (:func:`adcpkit.check_cruise`:
        a file whose every ping is stamped in another year).
    FileNotFoundError
        A path is not a file (nor a UHDAS cruise directory).
    adcpkit.io.uhdas.UhdasError
        A UHDAS cruise directory without GPS positions, with several instruments and no
        `instrument`, or a `devices` choice it cannot meet.

    Warns
    -----
    CruiseQualityWarning
        No navigation (positions NaN: the Dataset then does not pass ``check_cruise``), no
        accurate heading, no UTC offset for the PC clock, duplicated pings dropped, time gaps
        (a missing file), damaged pings (from the PD0 reader), damaged log lines (bad or missing
        checksum, malformed, from the NMEA reader), clock outliers, damaged ``$PADCP`` tags, log
        lines nothing could date, logs that do not cover the pings (with each log's time span),
        all dropped and counted in the attributes (``docs/calibration.md``, "Damaged input").
    """
    _check_arguments(heading, gyro, ensemble_seconds, chunk_pings, stream_seconds, workers, n_chunks)
    pd0_paths, nmea_paths, logs, source_attrs, instrument, cruise_id = _inputs(paths, instrument, devices,
                                                                               cruise_id)

    # the plan: where each file lies, the ping interval, the chunks
    spans = sorted((pd0_span(p) for p in pd0_paths), key=lambda s: (s.pc0, str(s.path)))
    order = [s.path for s in spans]
    if logs is None:  # VmDas logs: their spans, and date references from the PD0 files
        logs = log_spans(nmea_paths, spans)
    ens_ns = int(round(float(ensemble_seconds) * NS))
    dts = [s.dt for s in spans if s.dt > 0]
    use_dask = int(workers) > 1 or scheduler is not None
    if log_workers is None:
        big = sum(p.stat().st_size for p in nmea_paths) > 32_000_000
        lw = 2 if big and (os.cpu_count() or 1) >= 2 else 1
    else:
        lw = max(int(log_workers), 1)
    nch = int(n_chunks) if n_chunks is not None else (2 * int(workers) if use_dask else 1)
    jobs = plan_chunks(spans, nch, ens_ns, int(float(clock_margin_s) * NS))
    opts = AverageOptions(
        ensemble_seconds=float(ensemble_seconds), stream_seconds=float(stream_seconds),
        heading=HeadingOptions(mode=heading, gyro=gyro, attitude_max_gap_s=attitude_max_gap_s,
                               despike_window=attitude_despike_window, despike_tol_deg=attitude_despike_tol_deg,
                               attitude_min_fraction=attitude_min_fraction, heading_params=heading_params),
        edit=PingEditOptions(correlation_min=correlation_min, pg_min=pg_min, error_velocity_max=error_velocity_max,
                             sidelobe=sidelobe, top_bins=top_bins, weak_profile_percent=weak_profile_percent,
                             reference_bins=reference_bins, spike_max=spike_max,
                             bt_error_velocity_max=bt_error_velocity_max, weak_profile_method=weak_profile_method,
                             amplitude_spike_max=amplitude_spike_max, bottom_bump_min=bottom_bump_min,
                             wire_error_velocity_max=wire_error_velocity_max),
        ping=ping, alignment=None if alignment is None else float(alignment), use_tilts=bool(use_tilts),
        pc_clock_offset=pc_clock_offset, max_fix_gap_s=float(max_fix_gap_s), gap_warn_s=gap_warn_s,
        chunk_pings=int(chunk_pings), ping_dt=int(dts[0]) if dts else ens_ns, log_workers=1 if use_dask else lw,
        transducer_depth=transducer_depth, cruise_id=cruise_id, instrument=instrument,
        source_attrs=source_attrs)

    # the chunks, in this process or on dask workers, then the whole-cruise Dataset
    if not use_dask:
        parts = _serial(jobs, logs, opts, order, progress)
    else:
        parts = run_on_dask(jobs, logs, opts, int(workers), scheduler, _use_progress(progress))
    return cruise_from_chunks(parts, opts, order=order, nmea_paths=nmea_paths, n_chunks=len(jobs))
