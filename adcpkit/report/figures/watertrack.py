"""Water-track figures (notebook 03): amplitude and phase of every calibration point vs time,
all and edited, with the edit windows ([P10] Fig. 12), and the histograms of CODAS ``wtcal2``.

By default both show the points the final calibration uses (:func:`select_for_figure`).
"""

from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.lines import Line2D

from adcpkit.report.figures.axes import (
    ALL_COLOR,
    EDITED_COLOR,
    FONT,
    add_date_axis,
    dday_label,
    new_figure,
    style_axes,
)
from adcpkit.report.tables import GYRO_ONLY

__all__ = ["watertrack_points_figure", "watertrack_histograms_figure", "select_for_figure", "WINDOW_LABEL",
           "GYRO_SWING_NOTE"]


def _window_center(values: np.ndarray, valid: np.ndarray) -> float:
    """The centre of an edit window: the median over the NaN-free rows (as ``edit_points``)."""
    return float(np.median(values[valid])) if valid.sum() >= 2 else np.nan


def _view(y: np.ndarray, lo: float, hi: float) -> tuple[float, float]:
    """y limits of a points panel: the finite points padded by 8 %, widened to the edit window
    (`lo`, `hi`) when that adds less than half the points' range (else the window lines sit
    outside the view and the title gives the window)."""
    ok = y[np.isfinite(y)]
    if not ok.size:
        return (lo, hi) if np.isfinite(lo) and np.isfinite(hi) else (0.0, 1.0)
    a, b = float(ok.min()), float(ok.max())
    span = b - a if b > a else max(abs(a) * 1e-3, 1e-6)
    if np.isfinite(lo) and np.isfinite(hi) and (max(b, hi) - min(a, lo)) <= 1.5 * span:
        a, b = min(a, lo), max(b, hi)
        span = b - a
    return a - 0.08 * span, b + 0.08 * span


def _points_panel(ax, t, y, keep, center, clip, *, mean, se, fmt, units, mean_note=""):
    """All points (open), the points kept (filled), the edit window's limits (dashed), the
    median (dotted) and the edited mean (solid); the numbers in the title (returned)."""
    ok = np.isfinite(y)
    if np.isfinite(center):
        for edge in (center - clip, center + clip):
            ax.axhline(edge, color=WINDOW_EDGE_COLOR, lw=0.9, ls="--", zorder=1, label=WINDOW_LABEL)
        ax.axhline(center, color="0.35", lw=0.8, ls=":", zorder=1, label="median")
    ax.plot(t[ok], y[ok], "o", ms=3.2, mfc="none", mec=ALL_COLOR, mew=0.6, ls="none",
            label=f"all points (N = {int(ok.sum())})", zorder=2)
    ax.plot(t[keep], y[keep], "o", ms=2.6, color=EDITED_COLOR, mec="none", ls="none",
            label=f"edited (n = {int(keep.sum())})", zorder=3)
    if np.isfinite(mean):
        ax.axhline(mean, color=EDITED_COLOR, lw=1.0, label="edited mean", zorder=4)
    ax.set_ylim(*_view(y, center - clip, center + clip))
    style_axes(ax)
    text = f"edited mean {mean:{fmt}} ± {se:{fmt}}{units}" if np.isfinite(mean) else "no edited mean"
    if np.isfinite(center):
        text += f"; median {center:{fmt}}{units}, edit window ± {clip:g}{units}"
    return text + (f"\n{mean_note}" if mean_note and np.isfinite(mean) else "")


#: Label of the edit window's limits (median ± the clip limit) in the figure legend.
WINDOW_LABEL = "edit window (median ± limit)"
#: Colour of the edit window's limits.
WINDOW_EDGE_COLOR = "0.45"
#: Plain words for the gyro-only phase mean, which is corrected for the predicted Schuler
#: deflection of the gyro compass (the watertrack module docstring).
GYRO_SWING_NOTE = "(the mean is corrected for the gyro compass's swing after speed changes)"


def _wt_title(wt, name):
    return f"{name}{wt.selection}: {wt.n_used} of {wt.n_total} points kept"


def _legend_keys():
    """The keys of the water-track points figure, drawn once for all panels."""
    return [Line2D([], [], marker="o", ms=3.2, mfc="none", mec=ALL_COLOR, mew=0.6, ls="none", label="all points"),
            Line2D([], [], marker="o", ms=2.6, color=EDITED_COLOR, mec="none", ls="none",
                   label="kept by the editing"),
            Line2D([], [], color=WINDOW_EDGE_COLOR, lw=0.9, ls="--", label=WINDOW_LABEL),
            Line2D([], [], color="0.35", lw=0.8, ls=":", label="median"),
            Line2D([], [], color=EDITED_COLOR, lw=1.0, label="edited mean")]


def select_for_figure(wt, selection: str | None):
    """The points a figure shows.

    Parameters
    ----------
    wt : WaterTrackResult or None
        From :func:`adcpkit.stages.watertrack.watertrack_calibration` (None is returned as is).
    selection : {"auto"} or None
        "auto": the selection the final calibration uses
        (:func:`adcpkit.chain.calibration.wt_estimate_record`: "no attitude gaps" when the
        points carry heading sources and it leaves two or more, else all points); None: `wt`
        as given.

    Returns
    -------
    WaterTrackResult or None
    """
    if selection is None or wt is None:
        return wt
    if selection != "auto":
        raise ValueError(f"selection must be 'auto' or None; found {selection!r}")
    if wt.selection != "all points" or not (wt.events["source_max"].values >= 0).any():
        return wt
    sub = wt.subset(source_max=1, label="no attitude gaps (as used for the calibration)", warn=False)
    return sub if sub.n_used >= 2 else wt


def watertrack_points_figure(wt, *, unrotated=None, selection: str | None = "auto",
                             fig=None) -> matplotlib.figure.Figure:
    """Water-track amplitude and phase vs time, all and edited points, [P10] Fig. 12.

    Each panel shows all points (open grey circles), the points kept by the editing (filled
    blue), the limits of the edit window (median ± clip, dashed), the median (dotted) and the
    edited mean (blue line); its title gives the numbers (the mean with its SE, the median,
    the window). One legend below the panels serves them all. The y axis fits the points (and
    the window where it adds little). With `unrotated`, a second pair of panels below shows
    the same for the cruise with no heading correction (gyro only); its phase mean is
    corrected for the gyro compass's predicted swing after speed changes (Schuler).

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
        Axes in order amplitude, phase (, amplitude and phase gyro only), sharing x; one figure
        legend below them, off the data.
    """
    wt, unrotated = select_for_figure(wt, selection), select_for_figure(unrotated, selection)
    results = [(wt, "heading-corrected, " if unrotated is not None else "")]
    if unrotated is not None:
        results.append((unrotated, f"{GYRO_ONLY}, "))
    fig = new_figure(fig, 3.1 * len(results) + 0.7)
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
        text_a = _points_panel(ax_a, t, amp, keep, _window_center(amp, valid), res.clip_amp,
                               mean=res.amplitude, se=res.amplitude_se, fmt=".4f", units="")
        ax_a.set_ylabel(f"amplitude A [{ev['amp'].attrs.get('units', '1')}]", fontsize=FONT["label"])
        # a gyro-only result's mean is of the Schuler-corrected phases (watertrack module
        # docstring); the points and the edit window are the CODAS phases it edits on
        schuler = bool(getattr(res, "schuler_corrected", False))
        text_p = _points_panel(ax_p, t, ph, keep, _window_center(ph, valid), res.clip_ph,
                               mean=res.phase_deg, se=res.phase_se_deg, fmt=".3f", units="°",
                               mean_note=GYRO_SWING_NOTE if schuler else "")
        ax_p.set_ylabel(f"phase φ [{ev['ph'].attrs.get('units', 'degree')}]", fontsize=FONT["label"])
        # the first panel's title clears the UTC date axis along its top
        ax_a.set_title(f"{_wt_title(res, name)}\nA: {text_a}", fontsize=FONT["title"], loc="left",
                       pad=24 if i == 0 else 3)
        ax_p.set_title(f"φ: {text_p}", fontsize=FONT["title"], loc="left", pad=3)
    axes[-1].set_xlabel(dday_label(yearbase), fontsize=FONT["label"])
    add_date_axis(axes[0], yearbase)
    fig.align_ylabels()
    height = fig.get_figheight()
    fig.subplots_adjust(left=0.1, right=0.97, top=1 - 0.8 / height, bottom=0.72 / height,
                        hspace=0.55 if unrotated is None else 0.7)
    fig.legend(handles=_legend_keys(), loc="lower center", ncol=5, fontsize=FONT["legend"], frameon=False,
               handlelength=1.8, columnspacing=1.2, bbox_to_anchor=(0.53, 0.0))
    return fig


def _mean_se(x: np.ndarray) -> float:
    """Standard error of the mean of the finite values of `x` (std with N − 1, over √N); NaN
    for fewer than two."""
    x = x[np.isfinite(x)]
    return float(np.std(x, ddof=1) / np.sqrt(x.size)) if x.size >= 2 else float("nan")


def watertrack_histograms_figure(wt, *, selection: str | None = "auto", fig=None) -> matplotlib.figure.Figure:
    """Histograms of the edited water-track points and dt vs time (CODAS ``wtcal2``).

    Panels: edited phase (degrees), scale factor ``100·(A − 1)`` (percent), time shift dt
    (s, fix − PC) of the edited points, each with its mean and that mean's standard error in
    the legend (the water track's SEs for φ and A; std/√n for dt); and dt vs decimal day for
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
    wt = select_for_figure(wt, selection)
    fig = new_figure(fig, 5.0)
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
         float(wt.stats.loc["dt", "mean"]), _mean_se(dt[keep]), "{:.1f}", " s"),
    )
    for ax, x, xlabel, mean, se, fmt, units in specs:
        x = x[np.isfinite(x)]
        if x.size:
            ax.hist(x, bins="auto", color=EDITED_COLOR, alpha=0.8, edgecolor="white", lw=0.4,
                    label=f"edited (n = {x.size})")
        if np.isfinite(mean):
            text = fmt.format(mean) + (" ± " + fmt.format(se) if np.isfinite(se) else "") + units
            ax.axvline(mean, color="k", lw=0.9, label=f"mean {text}")
        ax.set_xlabel(xlabel, fontsize=FONT["label"])
        ax.set_ylabel("number of points", fontsize=FONT["label"])
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=FONT["legend"], loc="lower left", bbox_to_anchor=(0.0, 1.0),
                      ncol=2, frameon=False, borderaxespad=0.2, handlelength=1.5)
        style_axes(ax)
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
    style_axes(ax_t)
    add_date_axis(ax_t, yearbase, nbins=4)
    ax_t.legend(fontsize=FONT["legend"], loc="lower left", bbox_to_anchor=(0.0, 1.25), ncol=2,
                frameon=False, borderaxespad=0.2, handlelength=1.5)
    fig.suptitle(_wt_title(wt, "water track, "), fontsize=FONT["title"])
    fig.tight_layout(h_pad=1.2, w_pad=1.0)
    return fig
