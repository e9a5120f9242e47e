"""The calibration history written out: CSV, Markdown, netCDF and one trend figure per
instrument (the numbers are :class:`adcpkit.stages.history.CalibrationHistory`'s)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["history_markdown", "write_history"]


def history_markdown(history) -> str:
    """The history table as Markdown (times as ISO minutes, A to 4 and φ to 3 decimals), with
    the change-point test under it.

    Parameters
    ----------
    history : CalibrationHistory
        From :func:`adcpkit.stages.history.calibration_history`.
    """
    def fmt(v, nd):
        return "" if not np.isfinite(v) else f"{v:.{nd}f}"

    head = ["cruise", "platform", "instrument", "start UTC", "end UTC", "A", "SE(A)", "φ (°)",
            "SE(φ)", "methods", "check", "jump"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in history.table.iterrows():
        jump = ", ".join(q for q, c in (("φ", "phase_jump"), ("A", "amplitude_jump")) if r[c])
        t0 = "" if pd.isna(r["start_utc"]) else pd.Timestamp(r["start_utc"]).strftime("%Y-%m-%d %H:%M")
        t1 = "" if pd.isna(r["end_utc"]) else pd.Timestamp(r["end_utc"]).strftime("%Y-%m-%d %H:%M")
        cells = [r["cruise_id"], r["platform"], r["instrument"], t0, t1, fmt(r["amplitude"], 4),
                 fmt(r["amplitude_se"], 4), fmt(r["phase_deg"], 3), fmt(r["phase_se_deg"], 3),
                 str(r["methods"]).replace("|", "/"), str(r["check"]).replace("|", "/"), jump]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    lines.append("")
    lines.append(f"Jumps: change-point test per instrument, false-alarm rate {history.alpha:g} per test; "
                 f"systematic floors {history.floor_phase_deg:g}° and {history.floor_amplitude:g}.")
    untested = [" ".join(x for x in pair if x) or "the ADCP" for pair in history.instruments()
                if not history.tested(*pair)]
    if untested:
        lines.append(f"Too few cruises to test for jumps: {', '.join(untested)}.")
    return "\n".join(lines) + "\n"


def write_history(history, directory) -> list[Path]:
    """Write ``calibration_history.csv``, ``.md``, ``.nc`` and one trend figure per instrument
    (``calibration_history_<platform>_<instrument>.png``/``.pdf``, without the parts that are
    not known) into `directory`.

    Parameters
    ----------
    history : CalibrationHistory
        From :func:`adcpkit.stages.history.calibration_history`.
    directory : path-like
        Output folder (created if missing).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    import matplotlib.pyplot as plt

    from adcpkit.report.figures.files import write_png
    from adcpkit.report.figures.history import calibration_history_figure

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = [d / "calibration_history.csv", d / "calibration_history.md", d / "calibration_history.nc"]
    history.table.to_csv(out[0], index=False)
    out[1].write_text(history_markdown(history))
    ds = history.to_xarray()
    enc = {v: {"dtype": str} for v in ds.data_vars if ds[v].dtype == object}
    ds.to_netcdf(out[2], encoding=enc)
    for platform, instrument in history.instruments():
        fig = calibration_history_figure(history, platform=platform, instrument=instrument)
        name = "_".join(x for x in (platform, instrument) if x) or "adcp"
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", f"calibration_history_{name}")
        write_png(fig, d / f"{stem}.png", dpi=150, bbox_inches="tight")
        fig.savefig(d / f"{stem}.pdf", bbox_inches="tight")
        out += [d / f"{stem}.png", d / f"{stem}.pdf"]
        plt.close(fig)
    return out
