"""The calibration-history figure: φ and A of one instrument across cruises, with the flagged
jumps."""

from __future__ import annotations

import matplotlib
import matplotlib.ticker as mticker
import numpy as np

from adcpkit.report.figures.axes import EDITED_COLOR, FONT, new_figure, style_axes

__all__ = ["calibration_history_figure"]


def calibration_history_figure(history, *, platform: str | None = None, instrument: str | None = None,
                               fig=None) -> matplotlib.figure.Figure:
    """φ and A of one instrument against cruise start time with ±1 SE bars; flagged jumps drawn
    as vertical lines between the cruises (a :class:`~adcpkit.stages.history.CalibrationHistory`).

    Parameters
    ----------
    history : CalibrationHistory
        From :func:`adcpkit.stages.history.calibration_history`.
    platform, instrument : str, keyword-only
        Which series (default the first in the table).
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into.
    """
    t = history.table
    if platform is None or instrument is None:
        platform, instrument = history.instruments()[0]
    g = t[(t["platform"] == platform) & (t["instrument"] == instrument)]
    fig = new_figure(fig, 4.0)
    ax_p, ax_a = fig.subplots(2, 1, sharex=True)
    x = g["start_utc"].values
    for ax, col, se, yl, flag in ((ax_p, "phase_deg", "phase_se_deg", "phase φ [degree]", "phase_jump"),
                                  (ax_a, "amplitude", "amplitude_se", "amplitude A [1]", "amplitude_jump")):
        ax.errorbar(x, g[col].values, yerr=g[se].values, fmt="o", ms=3, lw=0.8, capsize=2, color=EDITED_COLOR)
        xs = g["start_utc"].values
        for i in np.flatnonzero(g[flag].values):
            if i > 0:
                mid = xs[i - 1] + (xs[i] - xs[i - 1]) / 2
                ax.axvline(mid, color="tab:red", lw=1.0, ls="--")
        ax.set_ylabel(yl, fontsize=FONT["label"])
        style_axes(ax)
    ax_a.yaxis.set_major_formatter(mticker.FormatStrFormatter("%.4f"))
    ax_a.set_xlabel("cruise start (UTC)", fontsize=FONT["label"])
    fig.autofmt_xdate()
    ax_p.set_title(f"{platform or 'ship'} {instrument}: {len(g)} cruises; dashed = jump (false-alarm rate "
                   f"{history.alpha:g} per test)", fontsize=FONT["title"], loc="left", pad=3)
    fig.subplots_adjust(left=0.13, right=0.97, top=0.92, bottom=0.16, hspace=0.1)
    return fig
