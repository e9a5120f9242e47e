"""Cruise-report figures. Every function takes a result (or its Dataset), an optional ``fig``
(or ``ax``) and returns the :class:`matplotlib.figure.Figure`; none computes anything beyond
picking what to draw. Axes are labelled "long name [units]"; time axes are decimal days with the
UTC date (ticks at midnights, or UTC clock times for periods shorter than a day and a half) on a
secondary axis along the top.

Entry points
------------
- :func:`heading_correction`: gyro − attitude heading per ensemble by source (notebook 01).
- :func:`bottomtrack_residuals`: east/north fit residuals per segment and attitude sub-period,
  heading-corrected (top) and unrotated (bottom), [P10] Fig. 11 (notebook 02).
- :func:`fit_residuals`: the residuals of one :class:`~adcpkit.stages.bottomtrack.DisplacementFit`.
- :func:`watertrack_points`: amplitude and phase of every water-track point vs time, all and
  edited, with the edit windows; heading-corrected and unrotated, [P10] Fig. 12 (notebook 03).
- :func:`watertrack_histograms`: histograms of the edited phase, scale factor and dt, and dt vs
  time (CODAS ``wtcal2``).
- :func:`calibration_check`: phase and amplitude estimates with their combination, and the
  check on the rotated cruise (notebook 04).

Angles are degrees counter-clockwise (gyro forward axis to transducer forward axis); the
amplitude A multiplies the measured velocity.
"""

from __future__ import annotations

import matplotlib
import matplotlib.pyplot as plt
import matplotlib.ticker as mticker
import numpy as np
import xarray as xr
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from adcpkit.core.timeutil import NS_PER_DAY, dday_from_time, time_from_dday

__all__ = ["heading_correction", "bottomtrack_residuals", "fit_residuals", "watertrack_points",
           "watertrack_histograms", "calibration_check", "label", "dday_label"]

SOURCE_STYLE = {0: ("attitude", "tab:blue"), 1: ("interpolated", "tab:orange"), 2: ("model", "tab:red")}
EVENT_TYPES = {1: "acceleration", -1: "deceleration", 2: "right turn", -2: "left turn"}
REPORT_WIDTH_IN = 6.5
FONT = {"label": 8, "tick": 7, "legend": 6.5, "title": 8}
EDITED_COLOR = "tab:blue"
ALL_COLOR = "0.55"
WINDOW_COLOR = "0.9"


def label(da: xr.DataArray, fallback: str = "") -> str:
    """``"long_name [units]"`` from a DataArray's attributes."""
    name = da.attrs.get("long_name", fallback or da.name or "")
    units = da.attrs.get("units")
    return f"{name} [{units}]" if units else str(name)


def dday_label(yearbase: int) -> str:
    """The decimal-day axis label, ``"decimal day [days since YYYY-01-01 00:00 UTC]"``."""
    return f"decimal day [days since {int(yearbase):04d}-01-01 00:00 UTC]"


# --------------------------------------------------------------------------------------------
# date axis
# --------------------------------------------------------------------------------------------

class _MidnightLocator(mticker.Locator):
    """Ticks of a decimal-day axis at UTC midnights (integer days), or at round clock times
    (hours or minutes) when the view is shorter than 1.5 days."""

    def __init__(self, nbins: int = 6):
        self.nbins = nbins

    def __call__(self):
        lo, hi = self.axis.get_view_interval()
        return self.tick_values(lo, hi)

    def tick_values(self, vmin, vmax):
        lo, hi = sorted((float(vmin), float(vmax)))
        if hi - lo >= 1.5:
            ticks = mticker.MaxNLocator(self.nbins, integer=True, steps=[1, 2, 5, 7, 10]).tick_values(lo, hi)
        else:
            # hours or minutes counted from the UTC midnight before the view, so that the
            # ticks are round clock times (MaxNLocator would otherwise offset large values)
            day = np.floor(lo)
            if hi - lo >= 2 / 24:
                per, steps = 24.0, [1, 1.2, 2, 3, 4, 6, 8, 10]  # 1, 2, 3, 4, 6, 8, 12 hours
            else:
                per, steps = 1440.0, [1, 1.5, 2, 3, 6, 10]  # 10, 15, 20, 30, 60 minutes
            ticks = day + np.round(mticker.MaxNLocator(self.nbins, steps=steps).tick_values(
                (lo - day) * per, (hi - day) * per), 6) / per
        return ticks[(ticks >= lo - 1e-9) & (ticks <= hi + 1e-9)]


class _InnerLocator(mticker.Locator):
    """Another locator's ticks, without those within `margin` (fraction of the view) of the
    view edges, so that tick labels of adjacent narrow panels do not collide."""

    def __init__(self, base: mticker.Locator, margin: float = 0.1):
        self.base, self.margin = base, margin

    def set_axis(self, axis):
        super().set_axis(axis)
        self.base.set_axis(axis)

    def __call__(self):
        lo, hi = sorted(self.axis.get_view_interval())
        ticks = np.asarray(self.base())
        m = self.margin * (hi - lo)
        return ticks[(ticks >= lo + m) & (ticks <= hi - m)]


def _date_formatter(yearbase: int) -> mticker.FuncFormatter:
    def fmt(d, pos=None):
        d = round(float(d) * 1440.0) / 1440.0  # the nearest minute (no 02:39 for 02:40 - 1 ns)
        t = time_from_dday(d, yearbase).astype("datetime64[m]")
        s = str(t)
        if abs(d - round(d)) < 1e-6:
            return s[5:10]  # MM-DD at midnight
        return s[11:16]  # HH:MM

    return mticker.FuncFormatter(fmt)


class _DdayFormatter(mticker.Formatter):
    """Decimal days with as many decimals as the tick spacing needs (150.083, 150.125)."""

    _ticks = ()

    def set_locs(self, locs):
        self._ticks = tuple(locs)

    def __call__(self, x, pos=None):
        locs = np.asarray(self._ticks, float)
        step = np.min(np.diff(np.sort(locs))) if locs.size > 1 else 1.0
        nd = 0 if step >= 0.999 else int(min(4, max(1, np.ceil(-np.log10(step)) + 1)))
        return f"{x:.{nd}f}"


def _date_axis(ax, yearbase: int, *, nbins: int = 6, show_label: bool = True):
    """A secondary x axis along the top with UTC dates for a decimal-day axis.

    Ticks sit at UTC midnights (labelled MM-DD) for views of 1.5 days or more, else at round
    clock times (HH:MM) with the date in the axis label.
    """
    sec = ax.secondary_xaxis("top")
    sec.xaxis.set_major_locator(_MidnightLocator(nbins))
    sec.xaxis.set_major_formatter(_date_formatter(yearbase))
    sec.tick_params(labelsize=FONT["tick"] - 0.5, length=2.5, pad=1.5)
    if show_label:
        lo, hi = ax.get_xlim()
        d0, d1 = (str(time_from_dday(x, yearbase).astype("datetime64[D]")) for x in (lo, hi))
        if hi - lo >= 1.5:
            text = f"UTC date (MM-DD, {int(yearbase)})"
        else:
            text = f"UTC {d0}" if d0 == d1 else f"UTC {d0} to {d1}"
        sec.set_xlabel(text, fontsize=FONT["tick"], labelpad=2)
    return sec


def _style(ax, *, grid: bool = True):
    ax.tick_params(labelsize=FONT["tick"])
    if grid:
        ax.grid(alpha=0.3, lw=0.5)


def _as_dataset(obj) -> xr.Dataset:
    return obj.to_xarray() if hasattr(obj, "to_xarray") and not isinstance(obj, xr.Dataset) else obj


def _new_figure(fig, height: float):
    return fig if fig is not None else plt.figure(figsize=(REPORT_WIDTH_IN, height))


# --------------------------------------------------------------------------------------------
# heading correction
# --------------------------------------------------------------------------------------------

def heading_correction(hc, *, truth: xr.Dataset | None = None, fig=None) -> matplotlib.figure.Figure:
    """Gyro minus attitude heading per ensemble, coloured by source, with the gap fill.

    Parameters
    ----------
    hc : HeadingCorrection or xarray.Dataset
        Result of :func:`adcpkit.stages.heading.heading_correction` (or its ``to_xarray()``); dh in
        degrees (gyro − accurate heading, clockwise).
    truth : xarray.Dataset, keyword-only
        Simulator truth, to overlay the true dh (degrees; simulated cruises only).
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into (default: a new report-width figure, 6.5 × 4.2 in).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: dh [degree] vs decimal day (measured grey, applied dh by source), and the
        source flag as a step line.
    """
    ds = _as_dataset(hc)
    fig = _new_figure(fig, 4.2)
    ax, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    dday = ds["dday"].values
    dh, meas = ds["dh"].values, ds["dh_measured"].values
    src = ds["dh_source"].values
    # measured values that the correction does not use (QC, despiking, gaps): the others lie
    # under the applied dh and would only add an invisible legend entry
    unused = np.isfinite(meas) & ~(np.abs(meas - dh) <= 1e-9)
    if unused.any():
        k = _stride(int(unused.sum()))
        ax.plot(dday[unused][::k], meas[unused][::k], ".", ms=1.5, color="0.6",
                label=_thin_label(f"measured, not used (n = {int(unused.sum())})", k))
    for flag, (name, color) in SOURCE_STYLE.items():
        sel = src == flag
        if sel.any():
            k = _stride(int(sel.sum()))
            ax.plot(dday[sel][::k], dh[sel][::k], ".", ms=2 if k == 1 else 1.5, color=color,
                    label=_thin_label(f"dh: {name}", k, int(sel.sum())))
    if truth is not None:
        ax.plot(truth["dday"].values, truth["dh"].values, "-", lw=0.6, color="k", label="truth")
    ax.set_ylabel(f"gyro − accurate heading dh [{ds['dh'].attrs.get('units', 'degree')}]",
                  fontsize=FONT["label"])
    _style(ax)
    ax2.step(dday, src, where="mid", lw=0.8, color="k")
    ax2.set_yticks([0, 1, 2], ["attitude", "interp.", "model"], fontsize=FONT["tick"])
    ax2.set_ylim(-0.4, 2.4)  # the step line clear of the frame
    ax2.set_ylabel("dh source", fontsize=FONT["label"])
    yearbase = int(ds.attrs.get("yearbase", 1970))
    ax2.set_xlabel(dday_label(yearbase), fontsize=FONT["label"])
    _style(ax2)
    # the legend above the axes (off the data), only entries with something drawn
    fig.legend(*ax.get_legend_handles_labels(), loc="upper center", ncol=4, markerscale=4,
               fontsize=FONT["legend"], frameon=False, bbox_to_anchor=(0.5, 1.0),
               handletextpad=0.2, columnspacing=1.2)
    fig.subplots_adjust(top=0.86, bottom=0.1, left=0.11, right=0.98, hspace=0.12)
    _date_axis(ax, yearbase)
    fig.align_ylabels()
    return fig


MAX_POINTS = 2500
"""Most points drawn per series in a time-series panel; longer series are thinned (every k-th
point, said in the legend)."""


def _stride(n: int) -> int:
    return max(1, int(np.ceil(n / MAX_POINTS)))


def _thin_label(label: str, k: int, n: int | None = None) -> str:
    if k == 1:
        return label
    return f"{label} (1 in {k}" + (f" of {n}" if n is not None else "") + " shown)"


# --------------------------------------------------------------------------------------------
# bottom track
# --------------------------------------------------------------------------------------------

def _yearbase_of(start_time, start_dday: float) -> int:
    """Year base of a decimal-day clock from one (time, dday) pair."""
    origin = np.datetime64(start_time, "ns") - np.timedelta64(int(round(start_dday * NS_PER_DAY)), "ns")
    # 1 January 00:00 up to rounding: move half a day forward before taking the year
    return int(str((origin + np.timedelta64(NS_PER_DAY // 2, "ns")).astype("datetime64[Y]")))


def _fit_yearbase(fit) -> int:
    return _yearbase_of(fit.start_time, fit.start_dday)


def fit_residuals(fit, *, yearbase: int, ax=None, style: str = "-", east_color: str = "tab:blue",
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
    _style(ax)
    return ax.figure


def bottomtrack_residuals(bt, *, segments=None, cruise: xr.Dataset | None = None,
                          fig=None) -> matplotlib.figure.Figure:
    """Bottom-track fit residuals per segment: heading-corrected (top row) and unrotated
    (bottom row), [P10] Fig. 11.

    One column per segment. Each panel shows the east (blue) and north (orange) residuals of
    the fit ``navigation = A·e^{iφ}·BT`` over the whole segment (solid) and over its
    attitude-only sub-period (dashed, on a grey band), with the 2-D rms of each fit in the
    legend. Rotated and unrotated rows share the y scale so the residual sizes compare directly.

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
    ncols = len(numbers)
    fig = _new_figure(fig, 4.6 if cruise is None else 7.4)
    outer = fig.add_gridspec(2 if cruise is not None else 1, 1, hspace=0.32,
                             height_ratios=[2, 1.15] if cruise is not None else [1],
                             left=0.11, right=0.985, top=0.88 if cruise is None else 0.92,
                             bottom=0.19 if cruise is None else 0.07)
    gs = outer[0].subgridspec(2, ncols, hspace=0.12, wspace=0.1)
    gs_track = outer[1].subgridspec(1, ncols, wspace=0.25) if cruise is not None else None
    axes = np.empty((2, ncols), object)
    for c in range(ncols):
        for r in range(2):
            axes[r, c] = fig.add_subplot(gs[r, c], sharex=axes[0, c] if r else None,
                                         sharey=axes[0, 0] if (r or c) else None)
    rows = (("fit", "heading-corrected"), ("fit_unrotated", "unrotated (gyro only)"))
    with_att = [c for c, n in enumerate(numbers) if any(f.segment == n and f.kind == "attitude" for f in fits)]
    legend_col = with_att[0] if with_att else 0
    for c, number in enumerate(numbers):
        seg = [f for f in fits if f.segment == number and f.kind == "segment"]
        att = [f for f in fits if f.segment == number and f.kind == "attitude"]
        yearbase = _fit_yearbase((seg or att)[0])
        for r, (which, name) in enumerate(rows):
            ax = axes[r, c]
            rms = []
            for a in att:
                ax.axvspan(a.start_dday, a.end_dday, color=WINDOW_COLOR, lw=0, zorder=0)
            for f in seg:
                fr = getattr(f, which)
                fit_residuals(fr, yearbase=yearbase, ax=ax, style="-")
                rms.append(f"rms {fr.rms_2d_m:.1f} m")
            for a in att:
                fr = getattr(a, which)
                fit_residuals(fr, yearbase=yearbase, ax=ax, style="--", east_color="navy",
                              north_color="saddlebrown", label="attitude part")
                rms.append(f"att. {fr.rms_2d_m:.1f} m")
            # the 2-D rms of each fit as text (a legend would need meaningless line keys)
            ax.text(0.03, 0.96, "\n".join(rms), transform=ax.transAxes, va="top", ha="left",
                    fontsize=FONT["legend"], linespacing=1.2, zorder=5,
                    bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="0.8", lw=0.5, alpha=0.85))
            # ticks at round UTC clock times (the same as the top axis), labelled in decimal days
            ax.xaxis.set_major_locator(_InnerLocator(_MidnightLocator(3), margin=0.06))
            ax.xaxis.set_major_formatter(_DdayFormatter())
            _style(ax)
            if c == 0:
                ax.set_ylabel(f"{name}\nfit residual [m]", fontsize=FONT["label"])
            else:
                ax.tick_params(labelleft=False)
            if r == 0:
                src = (seg or att)[0].heading_source
                ax.tick_params(labelbottom=False)
                _date_axis(ax, yearbase, nbins=3)
                ax.set_title(f"segment {number} (dh: {src})", fontsize=FONT["title"], pad=4)
        if cruise is not None:
            ax = fig.add_subplot(gs_track[0, c])
            _track_panel(ax, cruise, seg or att, att, yearbase, legend=c == legend_col)
            if c == 0:
                ax.set_ylabel("north [km]", fontsize=FONT["label"])
    lo, hi = axes[1, 0].get_ylim()
    axes[1, 0].set_ylim(lo, hi + 0.25 * (hi - lo))  # room for the legends
    y0 = axes[1, 0].get_position().y0
    fig.text(0.55, y0 - 0.33 / fig.get_figheight(), dday_label(_fit_yearbase(fits[0])),
             ha="center", va="top", fontsize=FONT["label"])
    keys = [Line2D([], [], color="tab:blue", lw=0.8, label="east, segment fit"),
            Line2D([], [], color="tab:orange", lw=0.8, label="north, segment fit"),
            Line2D([], [], color="navy", lw=0.8, ls="--", label="east, attitude-part fit"),
            Line2D([], [], color="saddlebrown", lw=0.8, ls="--", label="north, attitude-part fit"),
            Patch(color=WINDOW_COLOR, label="attitude-only period")]
    if not with_att:
        keys = keys[:2]
    y_leg = 0.035 if cruise is None else y0 - 0.9 / fig.get_figheight()
    fig.legend(handles=keys, loc="lower center", ncol=5,
               fontsize=FONT["legend"], frameon=False, handlelength=1.6, columnspacing=0.8,
               bbox_to_anchor=(0.55, y_leg), borderaxespad=0.2)
    fig.text(0.55, y_leg, "unrotated: the same fits on the cruise without heading correction "
             "(gyro heading); rms: 2-D rms of the fit residuals", ha="center", va="top",
             fontsize=FONT["legend"], color="0.3")
    return fig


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
    _style(ax)


# --------------------------------------------------------------------------------------------
# water track
# --------------------------------------------------------------------------------------------

def _window_center(values: np.ndarray, valid: np.ndarray) -> float:
    """The centre of an edit window: the median over the NaN-free rows (as edit_points)."""
    return float(np.median(values[valid])) if valid.sum() >= 2 else np.nan


def _points_panel(ax, t, y, keep, center, clip, *, mean, se, fmt, units, mean_label="edited mean"):
    ok = np.isfinite(y)
    if np.isfinite(center):
        ax.axhspan(center - clip, center + clip, color=WINDOW_COLOR, lw=0, zorder=0,
                   label=f"edit window: median ± {clip:g}{units}")
        ax.axhline(center, color="0.35", lw=0.8, ls="--", label=f"median {center:{fmt}}{units}")
    ax.plot(t[ok], y[ok], "o", ms=3.2, mfc="none", mec=ALL_COLOR, mew=0.6, ls="none",
            label=f"all points (N = {int(ok.sum())})", zorder=2)
    ax.plot(t[keep], y[keep], "o", ms=2.6, color=EDITED_COLOR, mec="none", ls="none",
            label=f"edited (n = {int(keep.sum())})", zorder=3)
    if np.isfinite(mean):
        ax.axhline(mean, color=EDITED_COLOR, lw=1.0,
                   label=f"{mean_label} {mean:{fmt}} ± {se:{fmt}}{units}")
    _style(ax)


def _wt_title(wt, name):
    return f"{name}{wt.selection}: {wt.n_used} of {wt.n_total} points kept"


def _wt_selection(wt, selection):
    """The points a figure shows: with ``"auto"``, the selection the final calibration uses
    (:func:`adcpkit.chain.calibration.wt_estimate_record`: "no attitude gaps" when the points carry
    heading sources and it leaves two or more, else all points); None: `wt` as given."""
    if selection is None or wt is None:
        return wt
    if selection != "auto":
        raise ValueError(f"selection must be 'auto' or None; found {selection!r}")
    if wt.selection != "all points" or not (wt.events["source_max"].values >= 0).any():
        return wt
    sub = wt.subset(source_max=1, label="no attitude gaps (as used for the calibration)", warn=False)
    return sub if sub.n_used >= 2 else wt


def watertrack_points(wt, *, unrotated=None, selection: str | None = "auto",
                      fig=None) -> matplotlib.figure.Figure:
    """Water-track amplitude and phase vs time, all and edited points, [P10] Fig. 12.

    Each panel shows all points (open grey circles), the points kept by the editing (filled
    blue), the edit window (median ± clip, grey band, dashed median) and the edited mean (blue
    line, legend with its SE). With `unrotated`, a second pair of panels below shows the same
    for the cruise without heading correction.

    Parameters
    ----------
    wt : WaterTrackResult
        From :func:`adcpkit.stages.watertrack.watertrack_calibration` (normally on the heading-corrected
        cruise): amplitude (1, multiplies the velocity) and phase (degrees counter-clockwise).
    unrotated : WaterTrackResult, keyword-only
        The same on the cruise without heading correction (Table 4 row 3).
    selection : {"auto"} or None, keyword-only
        "auto" (default): show the selection the final calibration uses, "no attitude gaps"
        when the points carry heading sources (the title says which); None: the results as
        given.
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into (default: a new 6.5-in wide figure).

    Returns
    -------
    matplotlib.figure.Figure
        Axes in order amplitude, phase (, amplitude unrotated, phase unrotated), sharing x;
        the legends sit right of the axes, off the data.
    """
    wt, unrotated = _wt_selection(wt, selection), _wt_selection(unrotated, selection)
    results = [(wt, "heading-corrected, " if unrotated is not None else "")]
    if unrotated is not None:
        results.append((unrotated, "unrotated, "))
    fig = _new_figure(fig, 2.9 * len(results) + 0.5)
    axes = fig.subplots(2 * len(results), 1, sharex=True)
    yearbase = int(wt.events.attrs.get("yearbase", 1970))
    for i, (res, name) in enumerate(results):
        ev = res.events
        t = ev["t"].values
        keep = ev["edited"].values.astype(bool)
        amp, ph = ev["amp"].values, ev["ph"].values
        valid = (np.isfinite(ev["du"].values) & np.isfinite(ev["dv"].values)
                 & np.isfinite(amp) & np.isfinite(ph))
        ax_a, ax_p = axes[2 * i], axes[2 * i + 1]
        _points_panel(ax_a, t, amp, keep, _window_center(amp, valid), res.clip_amp,
                      mean=res.amplitude, se=res.amplitude_se, fmt=".4f", units="")
        ax_a.set_ylabel(f"amplitude A [{ev['amp'].attrs.get('units', '1')}]", fontsize=FONT["label"])
        # a gyro-only result's mean is of the Schuler-corrected phases (watertrack module
        # docstring); the points and the edit window are the CODAS phases it edits on
        schuler = bool(getattr(res, "schuler_corrected", False))
        _points_panel(ax_p, t, ph, keep, _window_center(ph, valid), res.clip_ph,
                      mean=res.phase_deg, se=res.phase_se_deg, fmt=".3f", units="°",
                      mean_label=(f"edited mean after the predicted Schuler\ndeflection (K = "
                                  f"{res.schuler_gain:.2f} ± {res.schuler_gain_se:.2f})"
                                  if schuler else "edited mean"))
        ax_p.set_ylabel(f"phase φ [{ev['ph'].attrs.get('units', 'degree')}]", fontsize=FONT["label"])
        ax_a.set_title(_wt_title(res, name), fontsize=FONT["title"], loc="left", pad=3)
        for ax in (ax_a, ax_p):
            ax.legend(fontsize=FONT["legend"], loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      markerscale=1.2, handlelength=1.5, borderaxespad=0.0, frameon=False,
                      labelspacing=0.35)
    axes[-1].set_xlabel(dday_label(yearbase), fontsize=FONT["label"])
    _date_axis(axes[0], yearbase)
    fig.align_ylabels()
    fig.subplots_adjust(left=0.1, right=0.7, top=0.86 if unrotated is None else 0.91,
                        bottom=0.12 if unrotated is None else 0.07, hspace=0.3)
    return fig


def watertrack_histograms(wt, *, selection: str | None = "auto", fig=None) -> matplotlib.figure.Figure:
    """Histograms of the edited water-track points and dt vs time (CODAS ``wtcal2``).

    Panels: edited phase (degrees), scale factor ``100·(A − 1)`` (percent), time shift dt
    (s, fix − PC) of the edited points, each with its mean marked; and dt vs decimal day for
    all (open grey) and edited (filled) points.

    Parameters
    ----------
    wt : WaterTrackResult
        From :func:`adcpkit.stages.watertrack.watertrack_calibration`.
    selection : {"auto"} or None, keyword-only
        "auto" (default): the selection the final calibration uses ("no attitude gaps" when
        the points carry heading sources; the title says which); None: `wt` as given.
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into (default: a new 6.5 × 5 in figure).

    Returns
    -------
    matplotlib.figure.Figure
        Four axes: phase histogram, scale-factor histogram, dt histogram, dt vs time; each
        legend sits above its axes, off the data.
    """
    wt = _wt_selection(wt, selection)
    fig = _new_figure(fig, 5.0)
    (ax_p, ax_a), (ax_d, ax_t) = fig.subplots(2, 2)
    ev = wt.events
    keep = ev["edited"].values.astype(bool)
    ph, amp, dt, t = (ev[k].values for k in ("ph", "amp", "dt", "t"))
    specs = (
        (ax_p, ph[keep], f"phase φ [{ev['ph'].attrs.get('units', 'degree')}]",
         wt.phase_deg, wt.phase_se_deg, "{:.3f}", "°"),
        (ax_a, 100.0 * (amp[keep] - 1.0), "scale factor 100·(A − 1) [%]",
         100.0 * (wt.amplitude - 1.0), 100.0 * wt.amplitude_se, "{:.2f}", " %"),
        (ax_d, dt[keep], f"time shift dt, fix − PC [{ev['dt'].attrs.get('units', 's')}]",
         float(wt.stats.loc["dt", "mean"]), None, "{:.1f}", " s"),
    )
    for ax, x, xlabel, mean, se, fmt, units in specs:
        x = x[np.isfinite(x)]
        if x.size:
            ax.hist(x, bins="auto", color=EDITED_COLOR, alpha=0.8, edgecolor="white", lw=0.4,
                    label=f"edited (n = {x.size})")
        if np.isfinite(mean):
            text = fmt.format(mean) + (" ± " + fmt.format(se) if se is not None else "") + units
            ax.axvline(mean, color="k", lw=0.9, label=f"mean {text}")
        ax.set_xlabel(xlabel, fontsize=FONT["label"])
        ax.set_ylabel("number of points", fontsize=FONT["label"])
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=FONT["legend"], loc="lower left", bbox_to_anchor=(0.0, 1.0),
                      ncol=2, frameon=False, borderaxespad=0.2, handlelength=1.5)
        _style(ax)
    ok = np.isfinite(dt)
    ax_t.plot(t[ok], dt[ok], "o", ms=3.2, mfc="none", mec=ALL_COLOR, mew=0.6, ls="none",
              label=f"all points (N = {int(ok.sum())})")
    ax_t.plot(t[keep], dt[keep], "o", ms=2.6, color=EDITED_COLOR, mec="none", ls="none",
              label=f"edited (n = {int(keep.sum())})")
    if np.isfinite(wt.dt_median_s):
        ax_t.axhline(wt.dt_median_s, color="0.35", ls="--", lw=0.8,
                     label=f"edited median {wt.dt_median_s:.1f} s")
    yearbase = int(ev.attrs.get("yearbase", 1970))
    ax_t.set_xlabel(dday_label(yearbase).replace(" [", "\n["), fontsize=FONT["label"])
    ax_t.set_ylabel(f"dt, fix − PC [{ev['dt'].attrs.get('units', 's')}]", fontsize=FONT["label"])
    _style(ax_t)
    _date_axis(ax_t, yearbase, nbins=4)
    ax_t.legend(fontsize=FONT["legend"], loc="lower left", bbox_to_anchor=(0.0, 1.25), ncol=2,
                frameon=False, borderaxespad=0.2, handlelength=1.5)
    fig.suptitle(_wt_title(wt, "water track, "), fontsize=FONT["title"])
    fig.tight_layout(h_pad=1.2, w_pad=1.0)
    return fig


# --------------------------------------------------------------------------------------------
# combination and check
# --------------------------------------------------------------------------------------------

def _errorbar_rows(ax, values, ses, totals, labels, colors, *, extra_rows: float = 0.0):
    y = np.arange(len(values))[::-1]
    for yi, v, s, tot, c in zip(y, values, ses, totals, colors):
        # the total-SE whisker for every estimate (equal to the statistical SE without a floor)
        tot = s if tot is None or not np.isfinite(tot) else max(tot, s)
        if np.isfinite(tot):
            ax.errorbar(v, yi, xerr=tot, fmt="none", ecolor=c, elinewidth=0.8, capsize=3, alpha=0.7)
        ax.errorbar(v, yi, xerr=s, fmt="o", color=c, ms=4, elinewidth=2.2, capsize=0)
    # every whisker inside the axes, with room for its cap
    ends = [(v - w, v + w) for v, s, tot in zip(values, ses, totals)
            for w in [s if tot is None or not np.isfinite(tot) else max(tot, s)] if np.isfinite(v)]
    ends = [e for pair in ends for e in pair if np.isfinite(e)]
    if ends:
        lo, hi = min(ends), max(ends)
        pad = 0.06 * (hi - lo) if hi > lo else max(abs(lo) * 1e-4, 1e-6)
        x0, x1 = ax.get_xlim()
        ax.set_xlim(min(x0, lo - pad), max(x1, hi + pad))
    ax.set_yticks(y, labels, fontsize=FONT["tick"])
    ax.set_ylim(-0.6, len(values) - 0.4 + extra_rows)
    return y


def _amplitude_rows(result, amplitude_estimates):
    """(label, A, SE, colour) rows of the amplitude panel."""
    if amplitude_estimates is None:
        amplitude_estimates = (result.params or {}).get("amplitude_estimates")
    if amplitude_estimates is not None:
        rows = []
        for e in amplitude_estimates:
            lab = e["label"]
            rows.append((lab, float(e["amplitude"]), float(e["amplitude_se"]),
                         "tab:blue" if lab.startswith("WT") else "tab:red"))
        return rows
    rows = []
    if result.watertrack is not None:
        # the selection the final amplitude uses ("no attitude gaps" when there are sources)
        wt = _wt_selection(result.watertrack, "auto")
        name = "no attitude gaps" if wt is not result.watertrack else wt.selection
        rows.append(("WT " + name, wt.amplitude, wt.amplitude_se, "tab:blue"))
    if result.watertrack_unrotated is not None:
        u = result.watertrack_unrotated
        rows.append(("WT " + u.selection + ", unrotated", u.amplitude, u.amplitude_se, "tab:cyan"))
    if result.bottomtrack is not None:
        for f in result.bottomtrack.fits:
            name = (f"BT segment {f.segment} (attitude part)" if f.kind == "attitude"
                    else f"BT segment {f.segment} (dh {f.heading_source})")
            rows.append((name, f.fit.amplitude, f.fit.amplitude_se, "tab:red"))
    return rows


def calibration_check(result, *, amplitude_estimates=None, fig=None) -> matplotlib.figure.Figure:
    """The final calibration at a glance: phase estimates and their combination, amplitude
    estimates, and the check on the rotated cruise.

    Panels: (top) each phase estimate that entered the combination with its statistical SE
    (thick bar) and total SE including the systematic floor (thin bar with caps), the combined
    value ± SE as a band and the plain mean as a dotted line; (bottom left) amplitude
    estimates like the phases (statistical SE bar, total-SE whisker): water track
    (heading-corrected, unrotated) and every bottom-track row, with the final amplitude ± SE as
    a band; (bottom right) the water-track check on the rotated cruise, amplitude vs phase with
    their SEs, against the target (φ, A) = (0°, 1).

    Parameters
    ----------
    result : CalibrationResult
        From :func:`adcpkit.calibrate` or :func:`adcpkit.chain.workbench.stage_final_rotation`;
        amplitudes are dimensionless multipliers, phases degrees counter-clockwise.
    amplitude_estimates : sequence of mapping, keyword-only
        Rows of the amplitude panel, each with ``label``, ``amplitude`` and ``amplitude_se``
        (1). Default: ``result.params["amplitude_estimates"]`` when present (the workbench
        stage records them), else from the water- and bottom-track results in `result`.
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into (default: a new 6.5-in wide figure).

    Returns
    -------
    matplotlib.figure.Figure
        Axes in order: phase estimates, amplitude estimates, check.
    """
    comb = result.combination
    if comb is not None:
        estimates = list(comb.estimates)
        p_labels = [e.label for e in estimates]
        p_vals = [e.phase_deg for e in estimates]
        p_se = [e.se_deg for e in estimates]
        p_tot = [e.total_se_deg for e in estimates]
    else:
        p_labels = [", ".join(result.phase_sources) or "phase"]
        p_vals, p_se, p_tot = [result.phase_deg], [result.phase_se_deg], [None]
    a_rows = _amplitude_rows(result, amplitude_estimates)
    n = max(len(p_vals), len(a_rows), 2)
    fig = _new_figure(fig, 1.5 + 0.25 * (len(p_vals) + n + 2))
    gs = fig.add_gridspec(2, 2, width_ratios=[1.9, 1], height_ratios=[len(p_vals) + 1.8, n + 1.4],
                          hspace=0.5, wspace=0.08)
    ax_p = fig.add_subplot(gs[0, :])
    ax_a = fig.add_subplot(gs[1, 0])
    ax_c = fig.add_subplot(gs[1, 1])

    colors = ["tab:blue" if lab.startswith("WT") else "tab:red" for lab in p_labels]
    ax_p.axvspan(result.phase_deg - result.phase_se_deg, result.phase_deg + result.phase_se_deg,
                 color="tab:green", alpha=0.2, lw=0,
                 label=f"combined φ = {result.phase_deg:.3f} ± {result.phase_se_deg:.3f}°")
    ax_p.axvline(result.phase_deg, color="tab:green", lw=1)
    if comb is not None:
        ax_p.axvline(comb.plain_mean_deg, color="k", ls=":", lw=1,
                     label=f"plain mean {comb.plain_mean_deg:.3f}°")
    _errorbar_rows(ax_p, p_vals, p_se, p_tot, p_labels, colors, extra_rows=1.3)
    handles, labels_ = ax_p.get_legend_handles_labels()
    handles += [Line2D([], [], color="0.3", lw=2.2, label="statistical SE"),
                Line2D([], [], color="0.3", lw=0.8, marker="|", ms=6, label="total SE (with systematic floor)")]
    title = "phase estimates"
    if comb is not None and comb.dof > 0:
        title += (f" (χ² = {comb.chi2:.2f} on {comb.dof} dof, p = {comb.p_value:.2f}: "
                  f"{'consistent' if comb.consistent else 'INCONSISTENT'})")
    ax_p.set_title(title, fontsize=FONT["title"], loc="left", pad=3)
    ax_p.legend(handles=handles, fontsize=FONT["legend"], loc="upper center", ncol=2,
                borderaxespad=0.3, framealpha=0.85, handlelength=1.6, columnspacing=1.0)
    ax_p.set_xlabel("phase φ, counter-clockwise [degree]", fontsize=FONT["label"])
    _style(ax_p)

    ax_a.axvspan(result.amplitude - result.amplitude_se, result.amplitude + result.amplitude_se,
                 color="tab:green", alpha=0.2, lw=0,
                 label=f"final A = {result.amplitude:.4f} ± {result.amplitude_se:.4f}")
    ax_a.axvline(result.amplitude, color="tab:green", lw=1)
    if a_rows:
        _errorbar_rows(ax_a, [a for _, a, _, _ in a_rows], [se for _, _, se, _ in a_rows],
                       [None] * len(a_rows), [lab for lab, _, _, _ in a_rows],
                       [c for _, _, _, c in a_rows], extra_rows=0.8)
    else:
        # no estimates to show: the final value ± 4 SE, not an empty 0-1 axis
        ax_a.set_yticks([])
        half = 4 * result.amplitude_se if np.isfinite(result.amplitude_se) and result.amplitude_se > 0 else 0.01
        ax_a.set_xlim(result.amplitude - half, result.amplitude + half)
        ax_a.set_ylim(-0.6, 1.2)
    ax_a.set_xlabel("amplitude A [1]", fontsize=FONT["label"])
    ax_a.set_title("amplitude estimates", fontsize=FONT["title"], loc="left", pad=3)
    ax_a.legend(fontsize=FONT["legend"], loc="upper center", borderaxespad=0.3, framealpha=0.85)
    ax_a.xaxis.set_major_locator(mticker.MaxNLocator(4))
    _style(ax_a)

    ax_c.plot([0], [1], "+", color="k", ms=12, mew=1.2, label="target (0°, 1)")
    chk = result.check
    if chk is not None:
        ax_c.errorbar(chk.phase_deg, chk.amplitude, xerr=chk.phase_se_deg, yerr=chk.amplitude_se,
                      fmt="o", color="tab:green", ms=4, capsize=3, elinewidth=1,
                      label=f"A = {chk.amplitude:.4f} ± {chk.amplitude_se:.4f}\n"
                            f"φ = {chk.phase_deg:.3f} ± {chk.phase_se_deg:.3f}°")
        sx = max(3 * chk.phase_se_deg, abs(chk.phase_deg) * 1.5, 0.05) if np.isfinite(chk.phase_se_deg) else 1
        sy = max(3 * chk.amplitude_se, abs(chk.amplitude - 1) * 1.5, 5e-4) if np.isfinite(chk.amplitude_se) else 0.01
        ax_c.set_xlim(-sx, sx)
        ax_c.set_ylim(1 - sy, 1 + 1.6 * sy)
        ax_c.set_title(f"check, rotated ({chk.n_used} of {chk.n_total})",
                       fontsize=FONT["title"], loc="left", pad=3)
    else:
        ax_c.set_title("check, rotated: none", fontsize=FONT["title"], loc="left", pad=3)
    ax_c.set_xlabel("phase φ [degree]", fontsize=FONT["label"])
    ax_c.set_ylabel("amplitude A [1]", fontsize=FONT["label"])
    ax_c.yaxis.set_label_position("right")
    ax_c.yaxis.tick_right()
    ax_c.yaxis.set_major_formatter(mticker.FormatStrFormatter("%.4f"))
    ax_c.xaxis.set_major_locator(mticker.MaxNLocator(4))
    ax_c.legend(fontsize=FONT["legend"], loc="upper center", framealpha=0.8)
    _style(ax_c)
    fig.subplots_adjust(left=0.26, right=0.88, top=0.95, bottom=0.08)
    return fig


# --------------------------------------------------------------------------------------------
# beyond CODAS (issue 10): calibration by depth, transducer offset, calibration history.
# Appended here; their names join __all__ below.
# --------------------------------------------------------------------------------------------

def calibration_by_depth(by_depth: xr.Dataset, *, fig=None) -> matplotlib.figure.Figure:
    """A and φ against depth with ±1 SE bars, the reference layer shaded, the slope test in the
    title (the Dataset of :func:`adcpkit.stages.bydepth.calibrate_by_depth`).

    Parameters
    ----------
    by_depth : xarray.Dataset
        On ``depth`` with ``amplitude``, ``amplitude_se``, ``phase_deg``, ``phase_se_deg``.
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into (default a new report-width one).
    """
    fig = _new_figure(fig, 3.6)
    ax_a, ax_p = fig.subplots(1, 2, sharey=True)
    z = by_depth["depth"].values
    a = by_depth.attrs
    for ax, var, se, xl in ((ax_a, "amplitude", "amplitude_se", "amplitude A [1]"),
                            (ax_p, "phase_deg", "phase_se_deg", "phase φ [degree]")):
        ax.axhspan(a.get("reference_depth_top", np.nan), a.get("reference_depth_bottom", np.nan),
                   color=WINDOW_COLOR, zorder=0, label="reference layer")
        ax.errorbar(by_depth[var].values, z, xerr=by_depth[se].values, fmt="o", ms=3, lw=0.8,
                    color=EDITED_COLOR, capsize=2, label="layer ± 1 SE")
        ax.set_xlabel(xl, fontsize=FONT["label"])
        _style(ax)
    ax_a.invert_yaxis()
    ax_a.set_ylabel(label(by_depth["depth"], "depth [m]"), fontsize=FONT["label"])
    ax_a.xaxis.set_major_formatter(mticker.FormatStrFormatter("%.4f"))
    ax_a.xaxis.set_major_locator(mticker.MaxNLocator(4))
    ax_a.legend(fontsize=FONT["legend"], loc="lower left", framealpha=0.8)
    s, sse = a.get("amplitude_slope_per_100m", np.nan), a.get("amplitude_slope_per_100m_se", np.nan)
    ps, pse = a.get("phase_slope_deg_per_100m", np.nan), a.get("phase_slope_deg_per_100m_se", np.nan)
    ax_a.set_title(f"slope {100 * s:+.3f} ± {100 * sse:.3f} %/100 m; χ² p = {a.get('p_amplitude', np.nan):.2g}",
                   fontsize=FONT["title"], loc="left", pad=3)
    ax_p.set_title(f"slope {ps:+.3f} ± {pse:.3f}°/100 m; χ² p = {a.get('p_phase', np.nan):.2g}",
                   fontsize=FONT["title"], loc="left", pad=3)
    fig.subplots_adjust(left=0.11, right=0.97, top=0.9, bottom=0.14, wspace=0.08)
    return fig


def transducer_offset(offset, *, fig=None) -> matplotlib.figure.Figure:
    """The transducer offset (starboard, forward) relative to the GPS antenna: the geometry
    (left, antenna at the origin) and a zoom on the estimate with its 1- and 2-SE ellipses
    (right), for a :class:`~adcpkit.stages.offset.TransducerOffset`.

    Parameters
    ----------
    offset : TransducerOffset
        Result of :func:`adcpkit.stages.offset.transducer_offset`.
    fig : matplotlib.figure.Figure, keyword-only
        Figure to draw into (default a new one).
    """
    fig = fig if fig is not None else plt.figure(figsize=(REPORT_WIDTH_IN, 3.2))
    ax, ax_z = fig.subplots(1, 2)
    ax.plot([0], [0], marker="^", color="k", ls="none", label="GPS antenna")
    if offset.usable:
        sx, sy, r = offset.starboard_se_m, offset.forward_se_m, offset.correlation
        r = 0.0 if not np.isfinite(r) else r
        cov = np.array([[sx * sx, r * sx * sy], [r * sx * sy, sy * sy]])
        vals, vecs = np.linalg.eigh(cov)
        t = np.linspace(0, 2 * np.pi, 100)
        circle = np.stack([np.cos(t), np.sin(t)])
        lab = f"transducer ({offset.starboard_m:.1f} ± {sx:.1f}, {offset.forward_m:.1f} ± {sy:.1f}) m"
        for a in (ax, ax_z):
            a.plot([offset.starboard_m], [offset.forward_m], "o", color=EDITED_COLOR, ms=4,
                   label=lab if a is ax else None)
        for k, ls in ((1, "-"), (2, "--")):
            e = vecs @ (k * np.sqrt(np.maximum(vals, 0))[:, None] * circle)
            ax_z.plot(offset.starboard_m + e[0], offset.forward_m + e[1], ls=ls, lw=0.8, color=EDITED_COLOR,
                      label=f"{k} SE")
        span = max(abs(offset.starboard_m), abs(offset.forward_m)) * 1.2 + 5
        zs = 3 * max(sx, sy)
        ax_z.set_xlim(offset.starboard_m - zs, offset.starboard_m + zs)
        ax_z.set_ylim(offset.forward_m - zs, offset.forward_m + zs)
        ax_z.legend(fontsize=FONT["legend"], loc="upper right", framealpha=0.8)
    else:
        ax_z.text(0.5, 0.5, "weak signal: no estimate", transform=ax_z.transAxes, ha="center",
                  fontsize=FONT["label"])
        span = 10.0
    ax.set_xlim(-span, span)
    ax.set_ylim(-span, span)
    for a in (ax, ax_z):
        a.set_aspect("equal", adjustable="box")
        a.set_xlabel("starboard [m]", fontsize=FONT["label"])
        _style(a)
    ax.set_ylabel("forward [m]", fontsize=FONT["label"])
    ax.legend(fontsize=FONT["legend"], loc="upper left", framealpha=0.8)
    ax.set_title(f"{offset.method} fit: {offset.n_turns} turns, {offset.strength}", fontsize=FONT["title"],
                 loc="left", pad=3)
    ax_z.set_title("zoom on the estimate", fontsize=FONT["title"], loc="left", pad=3)
    return fig


def calibration_history(history, *, platform: str | None = None, instrument: str | None = None,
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
    fig = _new_figure(fig, 4.0)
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
        _style(ax)
    ax_a.yaxis.set_major_formatter(mticker.FormatStrFormatter("%.4f"))
    ax_a.set_xlabel("cruise start (UTC)", fontsize=FONT["label"])
    fig.autofmt_xdate()
    ax_p.set_title(f"{platform or 'ship'} {instrument}: {len(g)} cruises; dashed = jump (false-alarm rate "
                   f"{history.alpha:g} per test)", fontsize=FONT["title"], loc="left", pad=3)
    fig.subplots_adjust(left=0.13, right=0.97, top=0.92, bottom=0.16, hspace=0.1)
    return fig


__all__ += ["calibration_by_depth", "transducer_offset", "calibration_history"]
