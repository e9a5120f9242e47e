"""The CODAS ``Btplot`` bottom-track estimator (compatibility mode; method notes §4.4).

Btplot (compatibility) reproduces pycurrents ``quick_mpl.Btplot``, fed by
``.btm``/``.ref``-equivalent rows built from the cruise: one row per ensemble, the fix
displacement over the ensemble, the BT displacement ``X·T``, and the gap (minutes) of missing
BT. Its quirks are kept: ddof 0 in the editing, N−1 in the reported std, and the ``tol_dt``
mask relative to the median interval (over a run mixing 5-min and 1-min ensembles the 5-min
intervals are all masked, as in CODAS; :class:`~adcpkit.stages.bottomtrack.BottomTrackResult`
therefore also runs it per segment).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.stages.bottomtrack.prepared import PreparedCruise
from adcpkit.stages.bottomtrack.segments import depth_limits

__all__ = ["BtplotOptions", "BtplotResult", "btplot_from_rows", "btplot_from_prepared", "fit_btplot"]


@dataclass(frozen=True)
class BtplotOptions:
    """The parameters of the CODAS Btplot estimator, with its defaults (method notes §4.4).

    Attributes
    ----------
    step : int
        Fix intervals per estimate (default 1).
    min_speed : float
        Minimum nav speed, m/s (default 2).
    max_sig : float
        Editing threshold, standard deviations (default 2.5).
    max_gap : float
        Longest BT gap in a row, minutes (default 0.1).
    tol_dt : float
        Allowed relative deviation of an interval from the median interval, fraction
        (default 0.02).
    """

    step: int = 1
    min_speed: float = 2.0
    max_sig: float = 2.5
    max_gap: float = 0.1
    tol_dt: float = 0.02


@dataclass(frozen=True, eq=False)
class BtplotResult:
    """The CODAS ``Btplot`` estimate (pycurrents ``quick_mpl.Btplot``; method notes §4.4).

    Attributes
    ----------
    amplitude_median, amplitude_mean, amplitude_std : float
        Statistics of the edited per-interval speed ratios ``|V_nav|/|V_bt|`` (dimensionless;
        std with N−1).
    phase_median_deg, phase_mean_deg, phase_std_deg : float
        Statistics of the edited per-interval angle differences, degrees counter-clockwise.
    n_unedited, n_edited : int
        Intervals after ``edit_points`` / surviving the speed, dt and sigma masks.
    ddrange : (float, float)
        First and last BT decimal day of the run, days.
    step, min_depth, max_depth, min_speed, max_sig, max_gap, tol_dt : float
        Parameters: fix intervals, m, m, m/s, std devs, minutes, fraction.
    dayuv : numpy.ndarray
        Interval mid-times, decimal days.
    amplitude, phase_deg : numpy.ndarray
        Per-interval ratio (dimensionless) and angle (degrees CCW, [−180, 180)).
    edited : numpy.ndarray of bool
        True for the intervals kept.
    speed_nav : numpy.ndarray
        Nav speed per interval, m/s.
    dt : numpy.ndarray
        Interval lengths, s.
    """

    amplitude_median: float
    amplitude_mean: float
    amplitude_std: float
    phase_median_deg: float
    phase_mean_deg: float
    phase_std_deg: float
    n_unedited: int
    n_edited: int
    ddrange: tuple[float, float]
    step: int
    min_depth: float
    max_depth: float
    min_speed: float
    max_sig: float
    max_gap: float
    tol_dt: float
    dayuv: np.ndarray = field(repr=False)
    amplitude: np.ndarray = field(repr=False)
    phase_deg: np.ndarray = field(repr=False)
    edited: np.ndarray = field(repr=False)
    speed_nav: np.ndarray = field(repr=False)
    dt: np.ndarray = field(repr=False)


def btplot_from_rows(day_ref, nav_disp, bt_disp, gap_min, day_bt, depth_bt, options: BtplotOptions, *,
                     min_depth: float, max_depth: float) -> BtplotResult:
    """Btplot on ``.ref``-like rows (day, fix displacement, BT displacement, gap minutes) and
    ``.btm``-like rows (day, depth); all arrays in days, m, minutes; BT depth range
    [`min_depth`, `max_depth`], m."""
    step, min_speed, max_sig = options.step, options.min_speed, options.max_sig
    max_gap, tol_dt = options.max_gap, options.tol_dt
    if day_bt.size < 2 or day_ref.size < 2:
        raise InsufficientDataError(f"Btplot needs at least 2 BT rows; found {day_bt.size}")
    ddrange = (float(day_bt[0]), float(day_bt[-1]))
    keep = (gap_min <= max_gap) & (day_ref >= ddrange[0]) & (day_ref <= ddrange[1])
    cal_depth = np.interp(day_ref, day_bt, depth_bt)
    with np.errstate(invalid="ignore"):
        good_depth = (cal_depth >= min_depth) & (cal_depth <= max_depth)
        xx = np.abs(nav_disp.real) + np.abs(nav_disp.imag) + np.abs(bt_disp.real) + np.abs(bt_disp.imag)
        bad_speed = np.isnan(xx) | (xx >= 10000)
    ok = keep & good_depth & ~bad_speed
    if ok.sum() <= 1:
        raise InsufficientDataError(
            f"Btplot: {int(ok.sum())} row(s) survive the gap, depth and bad-value editing; "
            "more than 1 is needed")
    day = day_ref[ok]
    nav_c = np.cumsum(nav_disp[ok])
    bt_c = np.cumsum(bt_disp[ok])
    i0 = np.arange(day.size - step)
    i1 = i0 + step
    dayuv = 0.5 * (day[i0] + day[i1])
    dt = (day[i1] - day[i0]) * 86400.0
    Vn = (nav_c[i1] - nav_c[i0]) / dt
    Vb = (bt_c[i1] - bt_c[i0]) / dt
    speed_nav = np.abs(Vn)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = speed_nav / np.abs(Vb)
    ph = np.rad2deg(np.arctan2(Vn.imag, Vn.real) - np.arctan2(Vb.imag, Vb.real))
    ph = (ph + 180.0) % 360.0 - 180.0
    med_dt = np.median(dt)
    with np.errstate(invalid="ignore"):
        bad = (speed_nav < min_speed) | (np.abs(dt - med_dt) / med_dt >= tol_dt)
    am, pm = ~bad, ~bad
    with np.errstate(invalid="ignore", divide="ignore"):
        for _ in range(2):  # two fixed passes, std with ddof = 0 (pycurrents)
            a_dev = np.abs(a - np.mean(a[am])) / np.std(a[am]) if am.any() else np.zeros_like(a)
            am = am & ~(a_dev > max_sig)
            ph_dev = np.abs(ph - np.mean(ph[pm])) / np.std(ph[pm]) if pm.any() else np.zeros_like(ph)
            badmask = (a_dev > max_sig) | (ph_dev > max_sig)
            am = am & ~badmask
            pm = pm & ~badmask
    kept = am & pm
    n = int(kept.sum())

    def stats(x):
        if n == 0:
            return np.nan, np.nan, np.nan
        v = x[kept]
        return (float(np.median(v)), float(np.mean(v)),
                float(np.std(v, ddof=1)) if n > 1 else np.nan)

    (amed, amean, astd), (pmed, pmean, pstd) = stats(a), stats(ph)
    if n == 0:
        warnings.warn(f"Btplot: no interval survives the editing in dday {ddrange[0]:.4f}-"
                      f"{ddrange[1]:.4f}; its statistics are NaN", CalibrationQualityWarning,
                      stacklevel=3)
    return BtplotResult(
        amplitude_median=amed, amplitude_mean=amean, amplitude_std=astd,
        phase_median_deg=pmed, phase_mean_deg=pmean, phase_std_deg=pstd,
        n_unedited=int(a.size), n_edited=n, ddrange=ddrange, step=int(step),
        min_depth=float(min_depth), max_depth=float(max_depth), min_speed=float(min_speed),
        max_sig=float(max_sig), max_gap=float(max_gap), tol_dt=float(tol_dt),
        dayuv=dayuv, amplitude=a, phase_deg=ph, edited=kept, speed_nav=speed_nav, dt=dt)


def btplot_from_prepared(prep: PreparedCruise, X: np.ndarray, dday_range, options: BtplotOptions, *,
                         min_depth: float, max_depth: float) -> BtplotResult:
    """Btplot of the BT velocities `X` (complex m/s, the cruise's or the unrotated ones) over the
    decimal-day range `dday_range` (days; None: all), fed by one ``.ref``/``.btm`` row per
    ensemble (module docstring); BT depth range [`min_depth`, `max_depth`], m."""
    finite = np.isfinite(X)
    depth = prep.depth if prep.depth is not None else np.zeros(X.size)
    lo, hi = dday_range if dday_range is not None else (-np.inf, np.inf)
    sel = (prep.dday_end >= lo - 1e-6) & (prep.dday_end <= hi + 1e-6)
    btm = sel & finite & np.isfinite(depth)
    # .ref rows: one per ensemble; the gap is the time without BT, minutes
    gap_before = np.concatenate([[0.0], np.maximum(prep.ts[1:] - prep.te[:-1], 0.0)])
    gap_min = (gap_before + np.where(finite, 0.0, prep.T)) / 60.0
    return btplot_from_rows(prep.dday_end[sel], prep.nav_disp[sel], (X * prep.T)[sel], gap_min[sel],
                            prep.dday_end[btm], depth[btm], options, min_depth=min_depth,
                            max_depth=max_depth)


def fit_btplot(cruise: xr.Dataset, ddrange: tuple[float, float] | None = None, *, step: int = 1,
               min_speed: float = 2.0, max_sig: float = 2.5, max_gap: float = 0.1,
               tol_dt: float = 0.02, min_depth: float | None = None,
               max_depth: float | None = None, max_fix_gap_s: float = 360.0) -> BtplotResult:
    """The CODAS ``Btplot`` bottom-track estimator (compatibility mode, method notes §4.4).

    Per fix interval (one ensemble in UHDAS): ``a = |V_nav|/|V_bt|`` and ``φ = arg V_nav −
    arg V_bt`` (degrees CCW, wrapped to [−180, 180)); initial masks on nav speed and on interval
    length; two fixed passes of ``max_sig`` editing (ddof 0); median, mean, std (N−1). Not a
    least-squares fit: no SEs, no weighting.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset with ``bt_u``, ``bt_v`` (m/s, ship over ground), ``bt_depth`` and positions.
    ddrange : (float, float) or None
        Decimal-day range, days (default None = all, the CODAS ``'all'``).
    step : int, keyword-only
        Fix intervals per estimate (default 1).
    min_speed : float, keyword-only
        Minimum nav speed, m/s (default 2).
    max_sig : float, keyword-only
        Editing threshold, standard deviations (default 2.5).
    max_gap : float, keyword-only
        Longest BT gap in a row, minutes (default 0.1).
    tol_dt : float, keyword-only
        Allowed relative deviation of an interval from the median interval (default 0.02).
    min_depth, max_depth : float, keyword-only
        BT depth range, m (default: per sonar, as :func:`bt_segments`).
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate across, s (default 360).

    Returns
    -------
    BtplotResult

    Raises
    ------
    InsufficientDataError
        Fewer than two rows survive the editing (Btplot writes nothing then).
    """
    prep = PreparedCruise(cruise, max_fix_gap_s=max_fix_gap_s)
    lo, hi, _ = depth_limits(cruise, min_depth, max_depth)
    if not np.isfinite(prep.X).any():
        raise InsufficientDataError("no bottom track: bt_u/bt_v are NaN in every ensemble")
    options = BtplotOptions(step=step, min_speed=min_speed, max_sig=max_sig, max_gap=max_gap, tol_dt=tol_dt)
    return btplot_from_prepared(prep, prep.X, ddrange, options, min_depth=lo, max_depth=hi)
