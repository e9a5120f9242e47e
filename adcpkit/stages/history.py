"""Calibration history across cruises: one row per cruise, and jumps between cruises.

A calibration is judged against the ship's history: a φ that jumps between cruises means the
transducer was moved or the gyro replaced.

Entry points
------------
- :func:`calibration_history`: run folders (``summary.json``), ``summary.json`` files and CODAS
  ``adcpcal.out`` / ``btcaluv.out`` files → :class:`CalibrationHistory` (one row per cruise:
  cruise id, platform, instrument, start/end UTC, A, φ with SEs, methods, check), with
  ``.to_xarray()`` (CF netCDF) and the change points per instrument. The files (CSV, Markdown,
  netCDF, a trend figure per instrument) are written by
  :func:`adcpkit.report.history.write_history`.
- :func:`change_points`: the jump test on one series.
- :func:`summary_from_result`: a ``summary.json``-like dict from a
  :class:`~adcpkit.chain.calibration.CalibrationResult` and its cruise (for batch scripts and tests).

CODAS files
-----------
The **last** block of the file is read (CODAS appends one per run; method notes §8.2, §8.4).
``adcpcal.out``: "Time range", "Number of edited points: N out of M", the amplitude and phase
lines (median mean std) → A and φ = the means, SEs ``std/√N``. ``btcaluv.out``: "Time range",
"edited: N points", the amplitude and phase lines. Decimal days need a year base, which the
files do not hold: a CODAS file inside an adcpkit run folder (``<run>/codas/adcpcal.out``)
takes the year base, cruise id, platform and instrument of its run (``data/cruise.nc``);
any other needs ``yearbase`` (the year of the cruise's first day, one for all files or one per
file), and its absence is an error (:class:`YearbaseError`), not a row without times. The
instrument is taken from the path (a component like ``os75nb``, ``nb150``, ``wh300``), the
cruise id from the folder above ``proc`` (else the nearest folder that is not a CODAS
processing folder such as ``cal``, ``watertrk`` or ``codas``); ``metadata`` overrides either.

The same calibration twice (a file given twice, a copy, a run folder found twice) is used once,
with a :class:`~adcpkit.exceptions.CalibrationQualityWarning`; a folder searched for files
skips the CODAS files of the adcpkit run folders whose ``summary.json`` it finds, and the
``previous/`` outputs of earlier runs.

Change-point test
-----------------
Per instrument (platform and instrument), cruises in time order; for A and φ separately. The
variance of each value is its SE² plus a systematic floor² (``floor_phase_deg`` 0.1°,
``floor_amplitude`` 0.001: cruise-to-cruise differences of the method that the SEs do not hold;
[ASSUMPTION], method notes §6.2). The statistic for a single step between cruises k and k+1 is
``T_k = (m_left − m_right)² / (1/W_left + 1/W_right)`` (inverse-variance means and weights of
the two sides); ``T = max_k T_k``. Its null distribution (no step, Gaussian errors with those
variances) is computed by Monte Carlo (``n_mc`` draws, fixed seed), and a step is flagged when
T exceeds the ``1 − alpha`` quantile: a **false-alarm rate alpha per series** (default 0.01).
After a flagged step both sides are tested again in the same way (binary segmentation), each at
alpha. Series shorter than 3 cruises are not tested, and the summary says so ("too few
cruises to test") rather than count no jump.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from adcpkit.core.schema import CONVENTIONS
from adcpkit.core.timeutil import time_from_dday
from adcpkit.exceptions import AdcpkitError, CalibrationQualityWarning, InsufficientDataError

__all__ = ["CalibrationHistory", "calibration_history", "change_points", "summary_from_result",
           "read_adcpcal_out", "read_btcaluv_out", "HISTORY_COLUMNS", "MIN_CRUISES", "YearbaseError"]

#: Fewest cruises of one instrument that the jump test is run on.
MIN_CRUISES = 3


class YearbaseError(AdcpkitError):
    """CODAS calibration files whose decimal days have no year base to turn them into times."""

#: Columns of the history table, in order.
HISTORY_COLUMNS = ("cruise_id", "platform", "instrument", "start_utc", "end_utc", "amplitude",
                   "amplitude_se", "phase_deg", "phase_se_deg", "methods", "check", "source")

_SONAR = re.compile(r"^(nb|bb|os|wh|ec|pn|sv)\d{2,3}[a-z]*$", re.IGNORECASE)
# folders of a CODAS processing tree (and adcpkit's codas/), never a cruise name
_PROCESSING = {"cal", "calib", "watertrk", "botmtrk", "rotate", "codas", "proc", "adcp", "sadcp"}
_NUM = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|nan)"


def _f(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def _last_block(text: str, marker: str) -> str:
    if marker not in text:
        raise InsufficientDataError(f"no '{marker}' block in the file")
    return text.rsplit(marker, 1)[1]


def _stats_line(block: str, label: str) -> tuple[float, float, float]:
    m = re.search(rf"^{label}\s+{_NUM}\s+{_NUM}\s+{_NUM}", block, re.MULTILINE)
    if not m:
        raise InsufficientDataError(f"no '{label}' statistics line in the block")
    return tuple(float(g) for g in m.groups())


def _run_folder_of(path: Path) -> Path | None:
    """The adcpkit run folder a CODAS file sits in (``<run>/codas/<file>``), or None."""
    for d in list(path.resolve().parents)[:2]:
        if (d / "manifest.json").is_file() or (d / "summary.json").is_file():
            return d
    return None


def _run_meta(run: Path) -> dict:
    """cruise_id, platform, instrument and year base of an adcpkit run folder (its summary.json
    and data/cruise.nc); only the keys found."""
    meta = {}
    try:
        s = json.loads((run / "summary.json").read_text())
        meta["cruise_id"] = s.get("cruise_id") or None
    except (OSError, ValueError):
        pass
    meta.setdefault("cruise_id", None)
    meta["cruise_id"] = meta["cruise_id"] or run.name
    cruise_nc = run / "data" / "cruise.nc"
    if cruise_nc.exists():
        with xr.open_dataset(cruise_nc) as c:
            for key, names in (("instrument", ("instrument",)), ("platform", ("platform", "ship"))):
                value = next((str(c.attrs[n]) for n in names if c.attrs.get(n)), "")
                if value:
                    meta[key] = value
            if "yearbase" in c.attrs:
                meta["yearbase"] = int(c.attrs["yearbase"])
    return meta


def _path_meta(path: Path) -> dict:
    """cruise_id and instrument of a CODAS file from its path (module docstring)."""
    parts = path.resolve().parts
    instrument = next((p for p in reversed(parts[:-1]) if _SONAR.match(p)), "")
    folders = parts[:-1]
    cruise = next((p for p in reversed(folders) if p.lower() not in _PROCESSING and not _SONAR.match(p)),
                  path.parent.name)
    if "proc" in parts:
        i = len(parts) - 1 - parts[::-1].index("proc")
        if i > 0:
            cruise = parts[i - 1]
    return {"cruise_id": cruise, "instrument": instrument}


def _utc(dday: float, yearbase: int | None):
    if yearbase is None or not np.isfinite(dday):
        return pd.NaT
    return pd.Timestamp(time_from_dday(float(dday), int(yearbase)))


def _codas_row(p: Path, block: str, n: int, yearbase: int | None, methods: str) -> dict:
    """A history row from the last block of a CODAS calibration file: its time range and the
    amplitude and phase statistics of its `n` edited points (SE = std/√n); cruise id,
    platform, instrument and year base of its adcpkit run folder when it sits in one."""
    m = re.search(rf"Time range\s+{_NUM}\s+to\s+{_NUM}", block)
    d0, d1 = (float(m.group(1)), float(m.group(2))) if m else (np.nan, np.nan)
    _, a_mean, a_std = _stats_line(block, "amplitude")
    _, p_mean, p_std = _stats_line(block, "phase")
    root = math.sqrt(n) if n > 1 else float("nan")
    meta = {**_path_meta(p), "platform": ""}
    run = _run_folder_of(p)
    if run is not None:
        found = _run_meta(run)
        yearbase = found.pop("yearbase", yearbase)
        meta.update(found)
    return {**meta, "start_utc": _utc(d0, yearbase), "end_utc": _utc(d1, yearbase),
            "amplitude": a_mean, "amplitude_se": a_std / root, "phase_deg": p_mean,
            "phase_se_deg": p_std / root, "methods": methods, "check": "", "source": str(p)}


def read_adcpcal_out(path, *, yearbase: int | None = None) -> dict:
    """The last block of a CODAS ``adcpcal.out`` as a history row (module docstring).

    Parameters
    ----------
    path : path-like
        The file.
    yearbase : int, keyword-only
        Year base of the decimal days (None: times NaT).
    """
    p = Path(path)
    block = _last_block(p.read_text(), "ADCP watertrack calibration")
    m = re.search(r"Number of edited points:\s*(\d+)\s+out of\s+(\d+)", block)
    if not m:
        raise InsufficientDataError(f"{p}: no 'Number of edited points' line in the last block")
    n, n_tot = int(m.group(1)), int(m.group(2))
    return _codas_row(p, block, n, yearbase, f"water track (CODAS adcpcal, {n} of {n_tot} points)")


def read_btcaluv_out(path, *, yearbase: int | None = None) -> dict:
    """The last block of a CODAS ``btcaluv.out`` as a history row (module docstring).

    Parameters
    ----------
    path : path-like
        The file.
    yearbase : int, keyword-only
        Year base of the decimal days (None: times NaT).
    """
    p = Path(path)
    block = _last_block(p.read_text(), "bottomtrack calibration")
    m = re.search(r"edited:\s*(\d+)\s+points", block)
    if not m:
        raise InsufficientDataError(f"{p}: no 'edited:' line in the last block")
    n = int(m.group(1))
    return _codas_row(p, block, n, yearbase, f"bottom track (CODAS Btplot, {n} points)")


def _check_text(s: dict) -> str:
    ca, cp = _f(s.get("check_amplitude")), _f(s.get("check_phase_deg"))
    if not (np.isfinite(ca) and np.isfinite(cp)):
        return ""
    sa, sp = _f(s.get("check_amplitude_se")), _f(s.get("check_phase_se_deg"))
    ok = abs(ca - 1) < 3 * sa and abs(cp) < 3 * sp if np.isfinite(sa) and np.isfinite(sp) else None
    verdict = "" if ok is None else ("; ok" if ok else "; FAILED (residual > 3 SE)")
    return f"A' = {ca:.4f} +/- {sa:.4f}, phi' = {cp:.3f} +/- {sp:.3f}{verdict}"


def _from_summary(path: Path, meta: dict) -> dict:
    s = json.loads(path.read_text())
    run = path.parent
    info = {"cruise_id": s.get("cruise_id") or run.name, "platform": s.get("platform", ""),
            "instrument": s.get("instrument", ""), "start_utc": s.get("start_utc"), "end_utc": s.get("end_utc")}
    cruise_nc = run / "data" / "cruise.nc"
    if (not info["start_utc"] or not info["instrument"] or not info["platform"]) and cruise_nc.exists():
        with xr.open_dataset(cruise_nc) as c:
            info["instrument"] = info["instrument"] or str(c.attrs.get("instrument", ""))
            info["platform"] = info["platform"] or str(c.attrs.get("platform", c.attrs.get("ship", "")))
            if not info["start_utc"] and c.sizes.get("time", 0):
                info["start_utc"] = str(pd.Timestamp(c["time_start"].values.min()))
                info["end_utc"] = str(pd.Timestamp(c["time"].values.max()))
    methods = s.get("phase_sources") or []
    methods = "; ".join(methods) if isinstance(methods, list) else str(methods)
    if s.get("amplitude_source"):
        methods = f"A: {s['amplitude_source']}; phi: {methods}"
    off = s.get("transducer_offset_applied")  # a run folder: the offset used by the fits
    if not (isinstance(off, dict) and off.get("applied", True)):
        off = s.get("transducer_offset")
    if isinstance(off, dict) and off.get("starboard_m") is not None:
        methods += f"; transducer offset {off.get('source', '')} ({_f(off['starboard_m']):.1f}, {_f(off['forward_m']):.1f}) m"
    return {**info, "amplitude": _f(s.get("amplitude")), "amplitude_se": _f(s.get("amplitude_se")),
            "phase_deg": _f(s.get("phase_deg")), "phase_se_deg": _f(s.get("phase_se_deg")),
            "methods": methods, "check": _check_text(s), "source": str(path)}


def summary_from_result(result, cruise: xr.Dataset) -> dict:
    """A ``summary.json``-like dict (the keys :func:`calibration_history` reads) from a
    :class:`~adcpkit.chain.calibration.CalibrationResult` and the cruise it calibrated.

    Parameters
    ----------
    result : CalibrationResult
        From :func:`adcpkit.calibrate`.
    cruise : xarray.Dataset
        The cruise (for the id, platform, instrument and times).
    """
    chk = result.check
    out = {"cruise_id": str(cruise.attrs.get("cruise_id", "")),
           "platform": str(cruise.attrs.get("platform", cruise.attrs.get("ship", ""))),
           "instrument": str(cruise.attrs.get("instrument", "")),
           "start_utc": str(pd.Timestamp(cruise["time_start"].values.min())),
           "end_utc": str(pd.Timestamp(cruise["time"].values.max())),
           "amplitude": result.amplitude, "amplitude_se": result.amplitude_se,
           "amplitude_source": result.amplitude_source, "phase_deg": result.phase_deg,
           "phase_se_deg": result.phase_se_deg, "phase_sources": list(result.phase_sources),
           "check_amplitude": chk.amplitude if chk is not None else float("nan"),
           "check_amplitude_se": chk.amplitude_se if chk is not None else float("nan"),
           "check_phase_deg": chk.phase_deg if chk is not None else float("nan"),
           "check_phase_se_deg": chk.phase_se_deg if chk is not None else float("nan"),
           "notes": list(result.notes)}
    from adcpkit.stages.combine import acquisition_settings, acquisition_with_offset

    out["acquisition"] = acquisition_settings(result.phase_deg, result.amplitude)
    off = getattr(result, "transducer_offset", None)
    if off is not None:
        out["transducer_offset"] = dict(off)
        applied = off if off.get("applied", True) else None
        out["acquisition"] = acquisition_with_offset(out["acquisition"], None if applied else off, applied)
    return out


def _step_stat(y: np.ndarray, var: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T_k for every split k (left = y[:k+1]); y and var of shape (..., n)."""
    w = 1.0 / var
    cw, cwy = np.cumsum(w, axis=-1), np.cumsum(w * y, axis=-1)
    W, WY = cw[..., -1:], cwy[..., -1:]
    wl, wr = cw[..., :-1], W - cw[..., :-1]
    ml, mr = cwy[..., :-1] / wl, (WY - cwy[..., :-1]) / wr
    return (ml - mr) ** 2 / (1.0 / wl + 1.0 / wr), None


def _threshold(var: np.ndarray, alpha: float, n_mc: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    sims = rng.standard_normal((n_mc, var.size)) * np.sqrt(var)
    T, _ = _step_stat(sims, np.broadcast_to(var, sims.shape))
    return float(np.quantile(T.max(axis=1), 1.0 - alpha))


def change_points(values, ses, *, floor: float = 0.0, alpha: float = 0.01, n_mc: int = 4000,
                  seed: int = 0, min_size: int = 3) -> list[dict]:
    """Steps in a series of calibration values (module docstring: max-T test, binary segmentation).

    Parameters
    ----------
    values, ses : array
        Values in time order and their standard errors (same units).
    floor : float, keyword-only
        Systematic floor added in quadrature to every SE (same units).
    alpha : float, keyword-only
        False-alarm rate of each test (default 0.01).
    n_mc : int, keyword-only
        Monte Carlo draws of the null distribution (default 4000).
    seed : int, keyword-only
        Seed of those draws.
    min_size : int, keyword-only
        Shortest segment that is tested (default 3).

    Returns
    -------
    list of dict
        One per flagged step: ``after_index`` (the step lies between cruise i and i+1),
        ``step`` (right minus left mean), ``statistic``, ``threshold``.
    """
    y = np.asarray(values, float)
    var = np.asarray(ses, float) ** 2 + float(floor) ** 2
    ok = np.isfinite(y) & np.isfinite(var) & (var > 0)
    index = np.flatnonzero(ok)
    found: list[dict] = []

    def segment(lo: int, hi: int) -> None:
        idx = index[lo:hi]
        if idx.size < min_size:
            return
        T, _ = _step_stat(y[idx], var[idx])
        k = int(np.argmax(T))
        thr = _threshold(var[idx], alpha, n_mc, seed + lo * 1000 + hi)
        if T[k] <= thr:
            return
        w = 1.0 / var[idx]
        left = np.sum(w[:k + 1] * y[idx][:k + 1]) / np.sum(w[:k + 1])
        right = np.sum(w[k + 1:] * y[idx][k + 1:]) / np.sum(w[k + 1:])
        found.append({"after_index": int(idx[k]), "step": float(right - left),
                      "statistic": float(T[k]), "threshold": thr})
        segment(lo, lo + k + 1)
        segment(lo + k + 1, hi)

    segment(0, index.size)
    return sorted(found, key=lambda d: d["after_index"])


@dataclass(frozen=True)
class CalibrationHistory:
    """One row per cruise and the flagged jumps per instrument (see :func:`calibration_history`).

    Attributes
    ----------
    table : pandas.DataFrame
        Columns :data:`HISTORY_COLUMNS` plus ``phase_jump`` and ``amplitude_jump`` (True on the
        first cruise after a flagged step), time ordered within each platform/instrument.
    jumps : pandas.DataFrame
        One row per flagged step: platform, instrument, quantity, after/before cruise ids, step,
        statistic, threshold.
    alpha : float
        False-alarm rate per test.
    floor_phase_deg, floor_amplitude : float
        Systematic floors, degrees and 1.
    """

    table: pd.DataFrame
    jumps: pd.DataFrame
    alpha: float
    floor_phase_deg: float
    floor_amplitude: float
    notes: tuple[str, ...] = field(default=())

    def instruments(self) -> list[tuple[str, str]]:
        """(platform, instrument) pairs in the table."""
        return list(dict.fromkeys(zip(self.table["platform"], self.table["instrument"])))

    def to_xarray(self) -> xr.Dataset:
        """CF netCDF-ready Dataset on a ``cruise`` dimension."""
        t = self.table
        def col(name):
            return t[name].astype(str).values.astype(object)
        ds = xr.Dataset(
            {
                "cruise_id": ("cruise", col("cruise_id"), {"long_name": "cruise identifier"}),
                "platform": ("cruise", col("platform"), {"long_name": "ship or platform"}),
                "instrument": ("cruise", col("instrument"), {"long_name": "sonar (CODAS name)"}),
                "start_time": ("cruise", pd.to_datetime(t["start_utc"]).values.astype("datetime64[ns]"),
                               {"long_name": "start of the cruise data (UTC)", "standard_name": "time"}),
                "end_time": ("cruise", pd.to_datetime(t["end_utc"]).values.astype("datetime64[ns]"),
                             {"long_name": "end of the cruise data (UTC)"}),
                "amplitude": ("cruise", t["amplitude"].values.astype(float), {"units": "1", "long_name": "scale factor A (multiplier)"}),
                "amplitude_se": ("cruise", t["amplitude_se"].values.astype(float), {"units": "1", "long_name": "standard error of A"}),
                "phase_deg": ("cruise", t["phase_deg"].values.astype(float), {"units": "degree", "long_name": "misalignment phi, counter-clockwise"}),
                "phase_se_deg": ("cruise", t["phase_se_deg"].values.astype(float), {"units": "degree", "long_name": "standard error of phi"}),
                "methods": ("cruise", col("methods"), {"long_name": "methods the values came from"}),
                "check": ("cruise", col("check"), {"long_name": "check on the rotated cruise"}),
                "phase_jump": ("cruise", t["phase_jump"].values.astype(np.int8), {"units": "1", "long_name": "1 on the first cruise after a flagged phase step"}),
                "amplitude_jump": ("cruise", t["amplitude_jump"].values.astype(np.int8), {"units": "1", "long_name": "1 on the first cruise after a flagged amplitude step"}),
                "source": ("cruise", col("source"), {"long_name": "file the row was read from"}),
            },
            coords={"cruise": np.arange(len(t))},
        )
        ds.attrs = {"title": "ADCP calibration history (adcpkit.stages.history)", "Conventions": CONVENTIONS,
                    "change_point_alpha": self.alpha, "floor_phase_deg": self.floor_phase_deg,
                    "floor_amplitude": self.floor_amplitude,
                    "change_point_test": "max two-sample step statistic, Monte Carlo null, binary segmentation"}
        return ds

    def tested(self, platform: str, instrument: str) -> bool:
        """True when the series of (`platform`, `instrument`) has enough cruises with A and φ
        for the jump test (:data:`MIN_CRUISES`)."""
        t = self.table
        g = t[(t["platform"] == platform) & (t["instrument"] == instrument)]
        n = int((np.isfinite(g["phase_deg"].astype(float)) & np.isfinite(g["phase_se_deg"].astype(float))).sum())
        return n >= MIN_CRUISES

    def summary(self) -> str:
        """One line per cruise, then per instrument the jump test's outcome: the jumps flagged,
        none, or "too few cruises to test"."""
        lines = [f"calibration history: {len(self.table)} cruise(s) of {len(self.instruments())} instrument(s)"]
        for _, r in self.table.iterrows():
            when = "" if pd.isna(r["start_utc"]) else f" {pd.Timestamp(r['start_utc']):%Y-%m-%d}"
            lines.append(f"  {r['cruise_id']:<16s} {r['instrument'] or '?':<8s}{when} A = {r['amplitude']:.4f} +/- "
                         f"{r['amplitude_se']:.4f}, phi = {r['phase_deg']:.3f} +/- {r['phase_se_deg']:.3f} deg")
        for platform, instrument in self.instruments():
            name = " ".join(x for x in (platform, instrument) if x) or "the ADCP"
            n = int(((self.table["platform"] == platform) & (self.table["instrument"] == instrument)).sum())
            if not self.tested(platform, instrument):
                lines.append(f"  {name}: {n} cruise(s): too few cruises to test for jumps (the test needs "
                             f"{MIN_CRUISES})")
                continue
            j = self.jumps[(self.jumps["platform"] == platform) & (self.jumps["instrument"] == instrument)]
            lines.append(f"  {name}: {n} cruises: {len(j)} jump(s) flagged (false-alarm rate {self.alpha:g} per test)")
            for _, row in j.iterrows():
                lines.append(f"    jump in {row['quantity']} of {row['step']:+.4g} between {row['before']} and "
                             f"{row['after']}")
        return "\n".join(lines)


def _search(folder: Path) -> list[Path]:
    """The calibration files under `folder`: every run folder's summary.json (not those of
    ``previous/``), and the CODAS files that are not in one of those run folders."""
    def kept(f: Path) -> bool:
        rel = f.relative_to(folder).parts
        return "previous" not in rel[:-1]

    summaries = [f for f in sorted(folder.rglob("summary.json")) if kept(f)]
    runs = {f.parent.resolve() for f in summaries}
    codas = [f for name in ("adcpcal.out", "btcaluv.out") for f in sorted(folder.rglob(name))
             if kept(f) and not any(d in runs for d in list(f.resolve().parents)[:2])]
    return summaries + codas


def _expand(paths) -> list[Path]:
    files = []
    for p in ([paths] if isinstance(paths, (str, Path)) else paths):
        p = Path(p)
        if p.is_dir():
            if (p / "summary.json").exists():
                files.append(p / "summary.json")
            else:
                found = _search(p)
                if not found:
                    raise FileNotFoundError(f"{p}: no summary.json, adcpcal.out or btcaluv.out in it")
                files += found
        elif p.exists():
            files.append(p)
        else:
            raise FileNotFoundError(f"{p} does not exist")
    return _unique(files)


def _unique(files: list[Path]) -> list[Path]:
    """`files` with each calibration once: a path given twice (or found twice) and a file with
    the same bytes as one before it are left out, with a warning naming both."""
    import hashlib

    out, seen_path, seen_bytes, dropped = [], {}, {}, []
    for f in files:
        key = f.resolve()
        if key in seen_path:
            dropped.append(f"{f} (given twice)")
            continue
        digest = hashlib.sha256(f.read_bytes()).hexdigest()
        if digest in seen_bytes:
            dropped.append(f"{f} (the same content as {seen_bytes[digest]})")
            continue
        seen_path[key] = f
        seen_bytes[digest] = f
        out.append(f)
    if dropped:
        warnings.warn("calibration history: the same calibration twice, used once: " + "; ".join(dropped),
                      CalibrationQualityWarning, stacklevel=3)
    return out


def _needs_yearbase(f: Path) -> bool:
    """A CODAS file whose run folder (if any) gives no year base."""
    if f.name.endswith(".json"):
        return False
    run = _run_folder_of(f)
    return run is None or "yearbase" not in _run_meta(run)


def _yearbases(files: list[Path], yearbase, meta: dict) -> dict:
    """Year base of each CODAS file outside a run folder: `metadata`'s ``yearbase``, else
    `yearbase` (one for all, or one per such file in order); :class:`YearbaseError` for any
    left without one."""
    need = [f for f in files if _needs_yearbase(f) and "yearbase" not in meta.get(str(f.resolve()), {})]
    if isinstance(yearbase, (list, tuple)):
        if len(yearbase) == 1:
            yearbase = yearbase[0]
        elif len(yearbase) != len(need):
            raise YearbaseError(f"{len(yearbase)} year bases given for {len(need)} CODAS file(s) outside run "
                                f"folders ({', '.join(map(str, need))}): give one for all, or one per file in "
                                "that order")
    if yearbase is None and need:
        raise YearbaseError(f"the CODAS file(s) {', '.join(map(str, need))} count time in decimal days without "
                            "a year: give the year base, the year of the cruise's first day (yearbase=YYYY; "
                            "adcpkit history --yearbase YYYY)")
    out = {f: (yearbase[i] if isinstance(yearbase, (list, tuple)) else yearbase) for i, f in enumerate(need)}
    for f in files:
        m = meta.get(str(f.resolve()), {})
        if "yearbase" in m:
            out[f] = m["yearbase"]
    for f, y in out.items():
        if isinstance(y, bool) or not isinstance(y, (int, np.integer)) or not 1950 <= int(y) <= 2100:
            raise YearbaseError(f"{f}: year base {y!r}: expected a year such as 2024")
    return {f: int(y) for f, y in out.items()}


def calibration_history(paths, *, yearbase: int | None = None, metadata: dict | None = None,
                        alpha: float = 0.01, floor_phase_deg: float = 0.1,
                        floor_amplitude: float = 0.001, n_mc: int = 4000) -> CalibrationHistory:
    """Collect calibrations of many cruises into one table and flag jumps (module docstring).

    Parameters
    ----------
    paths : path-like or list of them
        Run folders (holding ``summary.json``), ``summary.json`` files, CODAS ``adcpcal.out`` /
        ``btcaluv.out`` files, or folders searched for them.
    yearbase : int or sequence of int, keyword-only
        Year base of the CODAS files' decimal days (the year of each cruise's first day): one
        for all, or one per CODAS file outside a run folder, in order. Needed for every such
        file (:class:`YearbaseError` otherwise); files in run folders take their run's.
    metadata : dict, keyword-only
        Overrides per source file: ``{path: {"cruise_id": ..., "platform": ..., "instrument":
        ..., "yearbase": ...}}`` (keys are compared as resolved paths).
    alpha : float, keyword-only
        False-alarm rate of the change-point test, per test (default 0.01).
    floor_phase_deg, floor_amplitude : float, keyword-only
        Systematic floors added in quadrature to the SEs, degrees and 1 (defaults 0.1°, 0.001).
    n_mc : int, keyword-only
        Monte Carlo draws of the test's null distribution (default 4000).

    Returns
    -------
    CalibrationHistory

    Raises
    ------
    YearbaseError
        A CODAS file outside a run folder without a year base.

    Warns
    -----
    CalibrationQualityWarning
        The same calibration given twice (used once).
    """
    meta = {str(Path(k).resolve()): v for k, v in (metadata or {}).items()}
    files = _expand(paths)
    for f in files:
        if not (f.name.endswith(".json") or "btcaluv" in f.name or "adcpcal" in f.name):
            raise ValueError(f"{f}: not a summary.json, adcpcal.out or btcaluv.out file")
    years = _yearbases(files, yearbase, meta)
    rows = []
    for f in files:
        if f.name.endswith(".json"):
            row = _from_summary(f, meta)
        elif "btcaluv" in f.name:
            row = read_btcaluv_out(f, yearbase=years.get(f))
        else:
            row = read_adcpcal_out(f, yearbase=years.get(f))
        row.update({k: v for k, v in meta.get(str(f.resolve()), {}).items() if k != "yearbase"})
        rows.append(row)
    if not rows:
        raise InsufficientDataError("no calibrations found in the given paths")
    t = pd.DataFrame(rows, columns=list(HISTORY_COLUMNS))
    t["start_utc"] = pd.to_datetime(t["start_utc"])
    t["end_utc"] = pd.to_datetime(t["end_utc"])
    for c in ("platform", "instrument", "methods", "check"):
        t[c] = t[c].fillna("").astype(str)
    t = t.sort_values(["platform", "instrument", "start_utc"], kind="stable").reset_index(drop=True)
    t["phase_jump"] = False
    t["amplitude_jump"] = False
    jumps = []
    for (platform, instrument), g in t.groupby(["platform", "instrument"], sort=False):
        ix = g.index.to_numpy()
        for quantity, col, se, floor, flag in (("phase_deg", "phase_deg", "phase_se_deg", floor_phase_deg, "phase_jump"),
                                               ("amplitude", "amplitude", "amplitude_se", floor_amplitude, "amplitude_jump")):
            for cp in change_points(g[col].values, g[se].values, floor=floor, alpha=alpha, n_mc=n_mc,
                                    min_size=MIN_CRUISES):
                k = int(cp["after_index"])
                t.loc[ix[k + 1], flag] = True
                jumps.append({"platform": platform, "instrument": instrument, "quantity": quantity,
                              "before": t.loc[ix[k], "cruise_id"], "after": t.loc[ix[k + 1], "cruise_id"],
                              **{kk: cp[kk] for kk in ("step", "statistic", "threshold")}})
    jumps_df = pd.DataFrame(jumps, columns=["platform", "instrument", "quantity", "before", "after", "step",
                                            "statistic", "threshold"])
    return CalibrationHistory(table=t, jumps=jumps_df, alpha=float(alpha), floor_phase_deg=float(floor_phase_deg),
                              floor_amplitude=float(floor_amplitude))
