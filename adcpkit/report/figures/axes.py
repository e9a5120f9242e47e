"""What every report figure shares: the report width, fonts and colours, axis labels, and the
decimal-day time axis with the UTC date along the top.

A decimal-day axis is labelled :func:`dday_label`; :func:`add_date_axis` adds a secondary x
axis with UTC dates (ticks at midnights, or at round UTC clock times for views shorter than a
day and a half: :class:`MidnightLocator`, :func:`date_formatter`); :class:`DdayFormatter`
labels the decimal days with the decimals the tick spacing needs, and :class:`InnerLocator`
drops ticks at the edges of narrow panels.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import matplotlib.ticker as mticker
import numpy as np
import xarray as xr

from adcpkit.core.timeutil import NS_PER_DAY, time_from_dday

__all__ = ["REPORT_WIDTH_IN", "FONT", "EDITED_COLOR", "ALL_COLOR", "WINDOW_COLOR", "label_from_attrs",
           "dday_label", "MidnightLocator", "InnerLocator", "date_formatter", "DdayFormatter",
           "StepFormatter", "even_ticks",
           "add_date_axis", "style_axes", "new_figure", "yearbase_from_fit"]

REPORT_WIDTH_IN = 6.5
"""Width of a report figure, inches (a page's text width)."""
FONT = {"label": 8, "tick": 7, "legend": 6.5, "title": 8}
"""Font sizes, points: axis labels, tick labels, legends, titles."""
EDITED_COLOR = "tab:blue"
"""Colour of the points kept by an editing (and of the estimates drawn from them)."""
ALL_COLOR = "0.55"
"""Colour of all points before an editing (open symbols)."""
WINDOW_COLOR = "0.9"
"""Colour of bands: edit windows, attitude-only periods, reference layers."""


def label_from_attrs(da: xr.DataArray, fallback: str = "") -> str:
    """``"long_name [units]"`` from a DataArray's attributes.

    Parameters
    ----------
    da : xarray.DataArray
        Its ``long_name`` (else `fallback`, else its name) and ``units`` attributes are used.
    fallback : str
        Name used when `da` has no ``long_name``.
    """
    name = da.attrs.get("long_name", fallback or da.name or "")
    units = da.attrs.get("units")
    return f"{name} [{units}]" if units else str(name)


def dday_label(yearbase: int) -> str:
    """The decimal-day axis label, ``"decimal day [days since YYYY-01-01 00:00 UTC]"``."""
    return f"decimal day [days since {int(yearbase):04d}-01-01 00:00 UTC]"


# --------------------------------------------------------------------------------------------
# date axis
# --------------------------------------------------------------------------------------------

class MidnightLocator(mticker.Locator):
    """Ticks of a decimal-day axis at UTC midnights (integer days), or at round clock times
    (hours or minutes) when the view is shorter than 1.5 days.

    Parameters
    ----------
    nbins : int
        Most ticks wanted (as :class:`matplotlib.ticker.MaxNLocator`).
    """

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


class InnerLocator(mticker.Locator):
    """Another locator's ticks, without those within `margin` (fraction of the view) of the
    view edges, so that tick labels of adjacent narrow panels do not collide.

    Parameters
    ----------
    base : matplotlib.ticker.Locator
        The locator whose ticks are thinned.
    margin : float
        Fraction of the view at each edge left without ticks.
    """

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


def date_formatter(yearbase: int) -> mticker.FuncFormatter:
    """Tick labels of a decimal-day axis as UTC dates: ``MM-DD`` at midnights, else ``HH:MM``
    (to the nearest minute).

    Parameters
    ----------
    yearbase : int
        Year base of the decimal days.
    """
    def fmt(d, pos=None):
        d = round(float(d) * 1440.0) / 1440.0  # the nearest minute (no 02:39 for 02:40 - 1 ns)
        t = time_from_dday(d, yearbase).astype("datetime64[m]")
        s = str(t)
        if abs(d - round(d)) < 1e-6:
            return s[5:10]  # MM-DD at midnight
        return s[11:16]  # HH:MM

    return mticker.FuncFormatter(fmt)


class StepFormatter(mticker.Formatter):
    """Tick labels with as many decimals as the tick spacing needs, the same for every tick
    (0.990, 0.992, 0.994; never 0.9912, 0.9925, 0.9938 from a fixed format).

    Parameters
    ----------
    max_decimals : int
        Most decimals printed.
    """

    _ticks = ()

    def __init__(self, max_decimals: int = 6):
        self.max_decimals = max_decimals

    def set_locs(self, locs):
        self._ticks = tuple(locs)

    def decimals(self) -> int:
        locs = np.asarray(self._ticks, float)
        step = np.min(np.diff(np.sort(locs))) if locs.size > 1 else 1.0
        if not np.isfinite(step) or step <= 0:
            return 0
        # the decimals of the step itself: 0.002 -> 3, 0.0025 -> 4, 0.5 -> 1, 2 -> 0
        for nd in range(self.max_decimals + 1):
            if abs(round(step, nd) - step) <= 1e-9 * max(1.0, abs(step)):
                return nd
        return self.max_decimals

    def __call__(self, x, pos=None):
        text = f"{x:.{self.decimals()}f}"
        return "0" + text[2:] if text.startswith("-0") and float(text) == 0 else text


def even_ticks(axis, *, nbins: int = 5) -> None:
    """Ticks at round, evenly spaced values (steps of 1, 2 or 5 times a power of ten) labelled
    with the decimals the spacing needs (:class:`StepFormatter`).

    Parameters
    ----------
    axis : matplotlib.axis.Axis
        ``ax.xaxis`` or ``ax.yaxis``.
    nbins : int, keyword-only
        Most intervals wanted.
    """
    axis.set_major_locator(mticker.MaxNLocator(nbins, steps=[1, 2, 5, 10]))
    axis.set_major_formatter(StepFormatter())


class DdayFormatter(mticker.Formatter):
    """Decimal days with as many decimals as the tick spacing needs (150.083, 150.125)."""

    _ticks = ()

    def set_locs(self, locs):
        self._ticks = tuple(locs)

    def __call__(self, x, pos=None):
        locs = np.asarray(self._ticks, float)
        step = np.min(np.diff(np.sort(locs))) if locs.size > 1 else 1.0
        nd = 0 if step >= 0.999 else int(min(4, max(1, np.ceil(-np.log10(step)) + 1)))
        return f"{x:.{nd}f}"


def add_date_axis(ax, yearbase: int, *, nbins: int = 6, show_label: bool = True):
    """A secondary x axis along the top with UTC dates for a decimal-day axis.

    Ticks sit at UTC midnights (labelled MM-DD) for views of 1.5 days or more, else at round
    clock times (HH:MM) with the date in the axis label.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes whose x axis is in decimal days (its limits set: the label reads them).
    yearbase : int
        Year base of the decimal days.
    nbins : int, keyword-only
        Most ticks wanted.
    show_label : bool, keyword-only
        Label the axis with the date or year (default True).

    Returns
    -------
    matplotlib.axes.Axes
        The secondary axis.
    """
    sec = ax.secondary_xaxis("top")
    sec.xaxis.set_major_locator(MidnightLocator(nbins))
    sec.xaxis.set_major_formatter(date_formatter(yearbase))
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


def style_axes(ax, *, grid: bool = True) -> None:
    """The report style of an axes: tick label size, and a light grid (`grid`, default True)."""
    ax.tick_params(labelsize=FONT["tick"])
    if grid:
        ax.grid(alpha=0.3, lw=0.5)


def new_figure(fig, height: float):
    """`fig`, or a new report-width figure `height` inches high when `fig` is None."""
    return fig if fig is not None else plt.figure(figsize=(REPORT_WIDTH_IN, height))


def _yearbase_of(start_time, start_dday: float) -> int:
    """Year base of a decimal-day clock from one (time, dday) pair."""
    origin = np.datetime64(start_time, "ns") - np.timedelta64(int(round(start_dday * NS_PER_DAY)), "ns")
    # 1 January 00:00 up to rounding: move half a day forward before taking the year
    return int(str((origin + np.timedelta64(NS_PER_DAY // 2, "ns")).astype("datetime64[Y]")))


def yearbase_from_fit(fit) -> int:
    """Year base of the decimal days of a bottom-track row (a
    :class:`~adcpkit.stages.bottomtrack.SegmentFit`: its ``start_time`` and ``start_dday``)."""
    return _yearbase_of(fit.start_time, fit.start_dday)
