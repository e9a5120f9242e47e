"""The calibration-history figure: φ and A of one instrument across cruises, with the flagged
jumps."""

from __future__ import annotations

import matplotlib
import matplotlib.dates as mdates
import numpy as np
import pandas as pd

from adcpkit.report.figures.axes import EDITED_COLOR, FONT, even_ticks, new_figure, style_axes

__all__ = ["calibration_history_figure", "series_name"]

#: Shortest time axis, days: a single cruise (or cruises days apart) is shown on this span
#: around its dates, not on matplotlib's default of several years.
MIN_SPAN_DAYS = 60.0


def series_name(platform: str, instrument: str) -> str:
    """A series as a title names it: ``"R/V Melville os75nb"``, ``"os75nb"`` (no placeholder
    for a missing platform), ``"the ADCP"`` when neither is known."""
    return " ".join(x for x in (platform, instrument) if x) or "the ADCP"


def _time_limits(start, end):
    """x limits: the data padded by 5 %, and at least :data:`MIN_SPAN_DAYS` wide."""
    t0, t1 = start.min(), end.max()
    span = (t1 - t0) / np.timedelta64(1, "D")
    pad = max(0.05 * span, (MIN_SPAN_DAYS - span) / 2.0, 0.0)
    delta = np.timedelta64(int(round(pad * 86400)), "s")
    return t0 - delta, t1 + delta


def calibration_history_figure(history, *, platform: str | None = None, instrument: str | None = None,
                               fig=None) -> matplotlib.figure.Figure:
    """φ and A of one instrument against time with ±1 SE bars, a horizontal line for each
    cruise's duration; flagged jumps drawn as vertical lines between the cruises (a
    :class:`~adcpkit.stages.history.CalibrationHistory`).

    A series too short for the jump test says so in the title. The time axis spans the data
    (at least :data:`MIN_SPAN_DAYS`); the ticks of A and φ are round, evenly spaced values.

    Parameters
    ----------
    history : CalibrationHistory
        From :func:`adcpkit.stages.history.calibration_history`.
    platform, instrument : str, keyword-only
        Which series (default the first in the table).
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into.

    Returns
    -------
    matplotlib.figure.Figure
        Axes phase (top) and amplitude (bottom), sharing the time axis.
    """
    t = history.table
    if platform is None or instrument is None:
        platform, instrument = history.instruments()[0]
    g = t[(t["platform"] == platform) & (t["instrument"] == instrument)]
    g = g[g["start_utc"].notna()]
    fig = new_figure(fig, 4.0)
    ax_p, ax_a = fig.subplots(2, 1, sharex=True)
    start = pd.to_datetime(g["start_utc"]).values.astype("datetime64[ns]")
    end = pd.to_datetime(g["end_utc"].fillna(g["start_utc"])).values.astype("datetime64[ns]")
    for ax, col, se, yl, flag in ((ax_p, "phase_deg", "phase_se_deg", "phase φ [degree]", "phase_jump"),
                                  (ax_a, "amplitude", "amplitude_se", "amplitude A [1]", "amplitude_jump")):
        y = g[col].values.astype(float)
        ax.hlines(y, start, end, color=EDITED_COLOR, lw=2.0, alpha=0.5)
        ax.errorbar(start, y, yerr=g[se].values.astype(float), fmt="o", ms=3, lw=0.8, capsize=2,
                    color=EDITED_COLOR)
        for i in np.flatnonzero(g[flag].values):
            if i > 0:
                mid = end[i - 1] + (start[i] - end[i - 1]) / 2
                ax.axvline(mid, color="tab:red", lw=1.0, ls="--")
        ax.set_ylabel(yl, fontsize=FONT["label"])
        even_ticks(ax.yaxis)
        style_axes(ax)
    if start.size:
        ax_a.set_xlim(*_time_limits(start, end))
    locator = mdates.AutoDateLocator(minticks=3, maxticks=7)
    ax_a.xaxis.set_major_locator(locator)
    ax_a.xaxis.set_major_formatter(mdates.ConciseDateFormatter(locator))
    ax_a.xaxis.get_offset_text().set_fontsize(FONT["tick"])
    ax_a.set_xlabel("time (UTC); a line: the cruise, a point: its start", fontsize=FONT["label"])
    name = series_name(platform, instrument)
    n = len(g)
    if history.tested(platform, instrument):
        test = f"dashed = jump (false-alarm rate {history.alpha:g} per test)"
    else:
        test = "too few cruises to test for jumps"
    ax_p.set_title(f"{name}: {n} cruise{'s' if n != 1 else ''}; {test}", fontsize=FONT["title"], loc="left",
                   pad=3)
    fig.subplots_adjust(left=0.13, right=0.97, top=0.92, bottom=0.14, hspace=0.1)
    return fig
