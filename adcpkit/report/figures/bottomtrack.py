"""Bottom-track figures (notebook 02): the east/north residuals of the displacement fits per
segment and attitude-only sub-period, heading-corrected and with no heading correction (gyro
only), [P10] Fig. 11."""

from __future__ import annotations

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from adcpkit.core.timeutil import dday_from_time
from adcpkit.report.figures.axes import (
    FONT,
    REPORT_WIDTH_IN,
    WINDOW_COLOR,
    DdayFormatter,
    InnerLocator,
    MidnightLocator,
    add_date_axis,
    dday_label,
    new_figure,
    style_axes,
    yearbase_from_fit,
)

__all__ = ["fit_residuals_figure", "bottomtrack_residuals_figure"]

_ROWS = (("fit", "heading-corrected"), ("fit_unrotated", "no heading correction\n(gyro only)"))


def fit_residuals_figure(fit, *, yearbase: int, ax=None, style: str = "-", east_color: str = "tab:blue",
                         north_color: str = "tab:orange", label: str | None = None):
    """East and north residuals of one bottom-track fit vs decimal day.

    Parameters
    ----------
    fit : DisplacementFit
        From :func:`adcpkit.stages.bottomtrack.fit_displacement` (or ``SegmentFit.fit``); its
        ``residuals`` hold ``east_m``, ``north_m`` (m) and ``used`` on ``fix_time``.
    yearbase : int, keyword-only
        Year base of the decimal-day axis.
    ax : matplotlib.axes.Axes, keyword-only
        Axes to draw into (default: a new report-width figure).
    style : str, keyword-only
        Line style (default solid).
    east_color, north_color : str, keyword-only
        Colours of the two components.
    label : str, keyword-only
        Prefix of the line labels (default none: "east", "north").

    Returns
    -------
    matplotlib.figure.Figure
        Lines labelled "... east" and "... north"; points not used by the fit are marked ×.
    """
    if ax is None:
        ax = plt.figure(figsize=(REPORT_WIDTH_IN, 2.6)).add_subplot()
    res = fit.residuals
    dday = dday_from_time(res["fix_time"].values, yearbase)
    marker = "." if dday.size <= 300 else None
    prefix = f"{label} " if label else ""
    for name, comp, color in (("east", "east_m", east_color), ("north", "north_m", north_color)):
        y = res[comp].values
        ax.plot(dday, y, linestyle=style, marker=marker, ms=2.5, lw=0.8, color=color,
                label=f"{prefix}{name}")
        unused = ~res["used"].values.astype(bool)
        if unused.any():
            ax.plot(dday[unused], y[unused], "x", ms=3.5, color="k", lw=0.6,
                    label=f"{prefix}{name} (rejected)")
    ax.axhline(0, color="k", lw=0.5)
    style_axes(ax)
    return ax.figure


def bottomtrack_residuals_figure(bt, *, segments=None, cruise: xr.Dataset | None = None,
                                 fig=None) -> matplotlib.figure.Figure:
    """Bottom-track fit residuals per segment: heading-corrected (top row) and with no heading
    correction, gyro only (bottom row), [P10] Fig. 11.

    One column per segment. Each panel shows the east (blue) and north (orange) residuals of
    the fit ``navigation = A·e^{iφ}·BT`` over the whole segment (solid) and over its
    attitude-only sub-period (dashed, on a grey band), with the 2-D rms of each fit in the
    legend. Both rows share the y scale so the residual sizes compare directly; it fits the
    residuals (with room for the rms text at the top), not a round number beyond them.

    Parameters
    ----------
    bt : BottomTrackResult
        From :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration` (or ``CalibrationResult
        .bottomtrack``).
    segments : sequence of int, keyword-only
        Segment numbers to draw (default: all).
    cruise : xarray.Dataset, keyword-only
        The cruise the fits were made on; when given, a bottom row shows each segment's ship
        track (ensemble-end positions) in km east and north of its first position.
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into (default: a new 6.5-in wide figure).

    Returns
    -------
    matplotlib.figure.Figure
        Axes ``2 × n_segments`` (``3 × n_segments`` with the track), the residual axes first,
        row by row.
    """
    fits = [f for f in bt.fits if segments is None or f.segment in set(segments)]
    if not fits:
        raise ValueError(f"no bottom-track fit for segments {segments}; the result has "
                         f"{sorted({f.segment for f in bt.fits})}")
    numbers = list(dict.fromkeys(f.segment for f in fits))
    fig = new_figure(fig, 4.6 if cruise is None else 7.4)
    axes, gs_track = _residual_grid(fig, len(numbers), with_track=cruise is not None)
    with_att = [c for c, n in enumerate(numbers) if any(f.segment == n and f.kind == "attitude" for f in fits)]
    legend_col = with_att[0] if with_att else 0
    for c, number in enumerate(numbers):
        seg = [f for f in fits if f.segment == number and f.kind == "segment"]
        att = [f for f in fits if f.segment == number and f.kind == "attitude"]
        yearbase = yearbase_from_fit((seg or att)[0])
        for r, (which, name) in enumerate(_ROWS):
            ax = axes[r, c]
            _residual_panel(ax, seg, att, which, yearbase)
            if c == 0:
                ax.set_ylabel(f"{name}\nfit residual [m]", fontsize=FONT["label"])
            else:
                ax.tick_params(labelleft=False)
            if r == 0:
                src = (seg or att)[0].heading_source
                ax.tick_params(labelbottom=False)
                add_date_axis(ax, yearbase, nbins=3)
                ax.set_title(f"segment {number} (dh: {src})", fontsize=FONT["title"], pad=4)
        if cruise is not None:
            ax = fig.add_subplot(gs_track[0, c])
            _track_panel(ax, cruise, seg or att, att, yearbase, legend=c == legend_col)
            if c == 0:
                ax.set_ylabel("north [km]", fontsize=FONT["label"])
    _residual_legend(fig, axes, yearbase_from_fit(fits[0]), with_att=bool(with_att),
                     with_track=cruise is not None)
    return fig


def _residual_grid(fig, ncols: int, *, with_track: bool):
    """The ``2 × ncols`` residual axes (sharing x per column, y across all) and the gridspec of
    the track row (None without it)."""
    outer = fig.add_gridspec(2 if with_track else 1, 1, hspace=0.32,
                             height_ratios=[2, 1.15] if with_track else [1],
                             left=0.11, right=0.985, top=0.88 if not with_track else 0.92,
                             bottom=0.19 if not with_track else 0.07)
    gs = outer[0].subgridspec(2, ncols, hspace=0.12, wspace=0.1)
    gs_track = outer[1].subgridspec(1, ncols, wspace=0.25) if with_track else None
    axes = np.empty((2, ncols), object)
    for c in range(ncols):
        for r in range(2):
            axes[r, c] = fig.add_subplot(gs[r, c], sharex=axes[0, c] if r else None,
                                         sharey=axes[0, 0] if (r or c) else None)
    return axes, gs_track


def _residual_panel(ax, seg, att, which: str, yearbase: int) -> None:
    """The residuals of a segment's fits (`which`: "fit" or "fit_unrotated"), its attitude-only
    sub-periods on grey bands, and the 2-D rms of each fit as text."""
    rms = []
    for a in att:
        ax.axvspan(a.start_dday, a.end_dday, color=WINDOW_COLOR, lw=0, zorder=0)
    for f in seg:
        fr = getattr(f, which)
        fit_residuals_figure(fr, yearbase=yearbase, ax=ax, style="-")
        rms.append(f"rms {fr.rms_2d_m:.1f} m")
    for a in att:
        fr = getattr(a, which)
        fit_residuals_figure(fr, yearbase=yearbase, ax=ax, style="--", east_color="navy",
                             north_color="saddlebrown", label="attitude part")
        rms.append(f"att. {fr.rms_2d_m:.1f} m")
    # the 2-D rms of each fit as text (a legend would need meaningless line keys)
    ax.text(0.03, 0.96, "\n".join(rms), transform=ax.transAxes, va="top", ha="left",
            fontsize=FONT["legend"], linespacing=1.2, zorder=5,
            bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="0.8", lw=0.5, alpha=0.85))
    # ticks at round UTC clock times (the same as the top axis), labelled in decimal days
    ax.xaxis.set_major_locator(InnerLocator(MidnightLocator(3), margin=0.06))
    ax.xaxis.set_major_formatter(DdayFormatter())
    style_axes(ax)


def _residual_limits(axes) -> None:
    """The shared y limits: the residuals drawn (every line of every panel) padded by 5 %
    below and by 22 % above, where the rms text sits (two lines of the legend font)."""
    ys = [np.asarray(ln.get_ydata(), float) for ax in axes.ravel() for ln in ax.lines]
    ys = np.concatenate([y[np.isfinite(y)] for y in ys if y.size]) if ys else np.array([])
    if not ys.size:
        return
    lo, hi = float(ys.min()), float(ys.max())
    span = hi - lo if hi > lo else 1.0
    axes[0, 0].set_ylim(lo - 0.05 * span, hi + 0.22 * span)


def _residual_legend(fig, axes, yearbase: int, *, with_att: bool, with_track: bool) -> None:
    """The shared decimal-day label, the figure legend and its footnote below the residuals."""
    _residual_limits(axes)
    y0 = axes[1, 0].get_position().y0
    fig.text(0.55, y0 - 0.33 / fig.get_figheight(), dday_label(yearbase),
             ha="center", va="top", fontsize=FONT["label"])
    keys = [Line2D([], [], color="tab:blue", lw=0.8, label="east, segment fit"),
            Line2D([], [], color="tab:orange", lw=0.8, label="north, segment fit"),
            Line2D([], [], color="navy", lw=0.8, ls="--", label="east, attitude-part fit"),
            Line2D([], [], color="saddlebrown", lw=0.8, ls="--", label="north, attitude-part fit"),
            Patch(color=WINDOW_COLOR, label="attitude-only period")]
    if not with_att:
        keys = keys[:2]
    y_leg = 0.035 if not with_track else y0 - 0.9 / fig.get_figheight()
    fig.legend(handles=keys, loc="lower center", ncol=5,
               fontsize=FONT["legend"], frameon=False, handlelength=1.6, columnspacing=0.8,
               bbox_to_anchor=(0.55, y_leg), borderaxespad=0.2)
    fig.text(0.55, y_leg, "no heading correction (gyro only): the same fits on the cruise with the gyro "
             "heading alone; rms: 2-D rms of the fit residuals", ha="center", va="top",
             fontsize=FONT["legend"], color="0.3")


def _track_panel(ax, cruise, seg_fits, att_fits, yearbase, *, legend=True):
    """Ship track of a segment (ensemble-end positions) in km from its first position."""
    from adcpkit.core.navigation import local_metres_from_lonlat

    d = dday_from_time(cruise["time"].values, yearbase)
    lon, lat = cruise["lon"].values, cruise["lat"].values
    first = seg_fits[0]
    sel0 = (d >= first.start_dday - 1e-6) & (d <= first.end_dday + 1e-6)
    if not sel0.any():
        return
    lon0, lat0 = lon[sel0][0], lat[sel0][0]
    for fits, color, lw, name in ((seg_fits, "k", 0.8, "segment"), (att_fits, "tab:green", 2.5, "attitude part")):
        for f in fits:
            sel = (d >= f.start_dday - 1e-6) & (d <= f.end_dday + 1e-6)
            x, y = local_metres_from_lonlat(lon[sel], lat[sel], lon0=lon0, lat0=lat0)
            ax.plot(x / 1e3, y / 1e3, "-", color=color, lw=lw, label=name,
                    zorder=3 if fits is seg_fits else 2)
    ax.plot([0], [0], "o", color="k", ms=3, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [km]", fontsize=FONT["label"])
    if legend:
        ax.legend(fontsize=FONT["legend"], loc="best", borderpad=0.3, labelspacing=0.2)
    style_axes(ax)
