"""The heading-correction figure (notebook 01): gyro − attitude heading per ensemble by source."""

from __future__ import annotations

import matplotlib
import numpy as np
import xarray as xr

from adcpkit.report.figures.axes import FONT, add_date_axis, dday_label, new_figure, style_axes

__all__ = ["heading_correction_figure", "SOURCE_STYLE", "MAX_POINTS"]

SOURCE_STYLE = {0: ("attitude", "tab:blue"), 1: ("interpolated", "tab:orange"), 2: ("model", "tab:red")}
"""Name and colour of each heading-correction source flag."""

MAX_POINTS = 2500
"""Most points drawn per series in a time-series panel; longer series are thinned (every k-th
point, said in the legend)."""


def _stride(n: int) -> int:
    return max(1, int(np.ceil(n / MAX_POINTS)))


def _thin_label(label: str, k: int, n: int | None = None) -> str:
    if k == 1:
        return label
    return f"{label} (1 in {k}" + (f" of {n}" if n is not None else "") + " shown)"


def _as_dataset(obj) -> xr.Dataset:
    return obj.to_xarray() if hasattr(obj, "to_xarray") and not isinstance(obj, xr.Dataset) else obj


def heading_correction_figure(hc, *, truth: xr.Dataset | None = None, fig=None) -> matplotlib.figure.Figure:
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
    fig = new_figure(fig, 4.2)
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
    style_axes(ax)
    ax2.step(dday, src, where="mid", lw=0.8, color="k")
    ax2.set_yticks([0, 1, 2], ["attitude", "interp.", "model"], fontsize=FONT["tick"])
    ax2.set_ylim(-0.4, 2.4)  # the step line clear of the frame
    ax2.set_ylabel("dh source", fontsize=FONT["label"])
    yearbase = int(ds.attrs.get("yearbase", 1970))
    ax2.set_xlabel(dday_label(yearbase), fontsize=FONT["label"])
    style_axes(ax2)
    # the legend above the axes (off the data), only entries with something drawn
    fig.legend(*ax.get_legend_handles_labels(), loc="upper center", ncol=4, markerscale=4,
               fontsize=FONT["legend"], frameon=False, bbox_to_anchor=(0.5, 1.0),
               handletextpad=0.2, columnspacing=1.2)
    fig.subplots_adjust(top=0.86, bottom=0.1, left=0.11, right=0.98, hspace=0.12)
    add_date_axis(ax, yearbase)
    fig.align_ylabels()
    return fig
