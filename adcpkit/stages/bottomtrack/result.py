"""The results of the bottom-track calibration: one fit, one table row, the cruise's table.

Fits return frozen, documented dataclasses: :class:`DisplacementFit` (one least-squares fit
over one period), :class:`SegmentFit` (one row of Table 3: a segment or its attitude-only
sub-period, fitted with and without the heading correction, with its CODAS Btplot estimate)
and :class:`BottomTrackResult` (every row, the segments table, the thresholds used). The
Btplot estimate itself is :class:`adcpkit.stages.bottomtrack.btplot.BtplotResult`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import xarray as xr

from adcpkit.exceptions import InsufficientDataError
from adcpkit.stages.bottomtrack.btplot import BtplotResult

__all__ = ["DisplacementFit", "SegmentFit", "BottomTrackResult"]


def _ensemble_length_label(seconds: float) -> str:
    if np.isfinite(seconds) and abs(seconds / 60 - round(seconds / 60)) < 0.02 and seconds >= 60:
        return f"{round(seconds / 60):d} min"
    return f"{seconds:.0f} s"


@dataclass(frozen=True, eq=False)
class DisplacementFit:
    """A complex least-squares bottom-track fit ``navigation = A·e^{iφ}·BT`` over one period.

    Attributes
    ----------
    method : {"displacement", "velocity"}
        Displacement (integrated, [P10]) form (4.3)–(4.5) or velocity form (4.1)–(4.2).
    amplitude : float
        Scale factor A that multiplies the BT velocity (dimensionless).
    phase_deg : float
        φ, degrees counter-clockwise (gyro forward axis to transducer forward axis, plus the
        heading correction's reference: φ + β after an attitude correction).
    amplitude_se, phase_se_deg : float
        Standard errors of A (dimensionless) and φ (degrees) by `se_method`.
    se_method : {"model", "white", "ar1", "bootstrap"}
        How `amplitude_se` and `phase_se_deg` were computed ("model": the fitted GPS + BT
        random-walk noise model with its small-sample inflation, the default; "ar1" also when
        that fit failed).
    amplitude_se_white, phase_se_deg_white : float
        White-noise SEs, eq. (4.5) (or (4.2)).
    amplitude_se_ar1, phase_se_deg_ar1 : float
        The white SEs times `ar1_inflation`.
    rho : float
        Lag-1 autocorrelation of the complex residual series (as estimated, dimensionless).
    rho_used : float
        ρ used in the inflation: bias-corrected and clipped (:mod:`~adcpkit.stages.bottomtrack.noise`).
    ar1_inflation : float
        ``√((1+ρ)/(1−ρ))`` with ρ = `rho_used`, dimensionless.
    s : float
        Per-component residual standard deviation, m (displacement form, ``√(Σ|r|²/(2M−4))``)
        or m/s (velocity form, ``√(Σ|r|²/(2N−2))``).
    rms_2d_m : float
        2-D rms fit residual ``√(mean |r|²)``, m (velocity form: of the per-interval
        displacement misfit ``r·Δt``).
    intercept_m : complex
        Fitted start position c (east + i·north, m, in the local frame of `residuals`); 0 for
        the velocity form.
    n_used, n_total : int
        Fixes (displacement form) or fix intervals (velocity form) used / available.
    n_ensembles : int
        Ensembles in the period.
    reject_sigma : float or None
        Threshold of the iterative rejection, in units of the 2-D rms (None: off).
    start_time, end_time : numpy.datetime64
        Start of the first and end of the last ensemble (UTC).
    radius_of_gyration_m : float
        R_g of the BT-integrated track about its centroid, m (SE(φ) = s/(A·√M·R_g)).
    lat_ref : float
        Mean latitude of the fixes, degrees north (for reference: the positions are path
        metres on WGS84 with the radii at each fix interval, not one metric factor).
    lever_arm_starboard_m, lever_arm_forward_m : float
        The transducer's offset from the GPS antenna fitted with the displacement, m
        (starboard, forward; :mod:`~adcpkit.stages.bottomtrack.lever_arm`); NaN when the fit
        carries no lever-arm term.
    se_note : str
        Empty, or why every SE is NaN: too few effective degrees of freedom
        (:data:`MIN_SE_DOF`) for an honest SE; the estimate is kept.
    positions : {"edges", "fixes"}
        The positions compared with the integrated BT (``positions="auto"`` resolved).
    heading_weights : numpy.ndarray
        One per ensemble of the period (dimensionless, summing to 1): to first order the fitted
        phase is ``φ + Σ_k g_k·ε_k`` for a heading error ε_k in ensemble k (a gyro error, or
        a heading-correction error). The recovered φ carries this weighted mean, not the plain
        mean over the segment (pitfall 13): the displacement fit with intercept weights a
        straight run's middle most (``g ∝ t(T − t)``), the velocity form by ``|X|²``.
    amplitude_heading_weights : numpy.ndarray
        One per ensemble (summing to 0): ``ln A`` moves by ``Σ_k h_k·ε_k`` (ε in radians); a
        heading error that varies along a curved track changes A, a constant one does not.
    residuals : xarray.Dataset
        ``east_m``, ``north_m`` (fit residual, m) and ``used`` on ``fix_time`` (interval
        mid-times for the velocity form), for plotting.
    amplitude_se_model, phase_se_deg_model : float
        SEs of A (dimensionless) and φ (degrees, before the heading term) from the noise model
        (``se="model"``; NaN otherwise): ``√(v_p + β·W)·dof_inflation``, v_p the AR(1)
        variance of the GPS-residual SE (`amplitude_se_ar1`²) and ``β·W`` the variance the
        integrated-BT random walk gives the estimate (:mod:`~adcpkit.stages.bottomtrack.noise`,
        "Noise model").
    bt_walk_m2_s : float
        β, the growth rate of the integrated-BT random walk per component, m² s⁻¹, from the
        BT velocity scatter (a BT velocity noise of √(β/T) m/s per component in an ensemble
        of T s).
    effective_dof : float
        Satterthwaite degrees of freedom of the model variance (dimensionless).
    dof_inflation : float
        ``√(ν/(ν − 2))`` with ν = max(`effective_dof`, :data:`MIN_EFFECTIVE_DOF`) when ν <
        :data:`INFLATE_BELOW_DOF`, else 1: the factor that gives a t-distributed z a unit
        standard deviation (dimensionless).
    gps_tau_s : float
        The cruise's pooled GPS correlation time, s, when this fit's GPS variance used it (a
        short fit of :func:`bottomtrack_calibration`, :mod:`~adcpkit.stages.bottomtrack.noise`);
        NaN when the fit kept
        its own ρ (the AR(1) factor).
    """

    method: str
    amplitude: float
    phase_deg: float
    amplitude_se: float
    phase_se_deg: float
    se_method: str
    amplitude_se_white: float
    phase_se_deg_white: float
    amplitude_se_ar1: float
    phase_se_deg_ar1: float
    rho: float
    rho_used: float
    ar1_inflation: float
    s: float
    rms_2d_m: float
    intercept_m: complex
    n_used: int
    n_total: int
    n_ensembles: int
    reject_sigma: float | None
    start_time: np.datetime64
    end_time: np.datetime64
    radius_of_gyration_m: float
    lat_ref: float
    lever_arm_starboard_m: float
    lever_arm_forward_m: float
    se_note: str
    positions: str
    heading_weights: np.ndarray = field(repr=False)
    amplitude_heading_weights: np.ndarray = field(repr=False)
    residuals: xr.Dataset = field(repr=False)
    amplitude_se_model: float = np.nan
    phase_se_deg_model: float = np.nan
    bt_walk_m2_s: float = np.nan
    effective_dof: float = np.nan
    dof_inflation: float = np.nan
    gps_tau_s: float = np.nan
    _gps_noise: object = field(default=None, repr=False, compare=False)

    @property
    def z(self) -> complex:
        """The complex factor ``A·e^{iφ}`` (dimensionless)."""
        return self.amplitude * np.exp(1j * np.deg2rad(self.phase_deg))


@dataclass(frozen=True, eq=False)
class SegmentFit:
    """One row of the bottom-track table: a segment or the attitude-only part of one.

    Attributes
    ----------
    segment : int
        Segment number (1, 2, … as in :func:`bt_segments`).
    kind : {"segment", "attitude"}
        The whole segment, or its longest attitude-only sub-period.
    first, last : int
        0-based positions of the first and last ensemble (inclusive).
    start_time, end_time : numpy.datetime64
        Start of the first and end of the last ensemble (UTC).
    start_dday, end_dday : float
        The same in decimal days, days.
    n_ensembles : int
        Ensembles in the period.
    ensemble_seconds : float
        Median ensemble length, s.
    heading_source : {"model", "mix", "attitude", "none", "unknown"}
        Source of the heading correction applied over the period
        (:mod:`~adcpkit.stages.bottomtrack.calibration`).
    fit : DisplacementFit
        The fit on the (heading-corrected) cruise.
    fit_unrotated : DisplacementFit
        The same fit with the heading correction undone ([P10] Table 3 brackets).
    btplot : BtplotResult or None
        The CODAS Btplot estimate over the period (None if it could not be computed).
    """

    segment: int
    kind: str
    first: int
    last: int
    start_time: np.datetime64
    end_time: np.datetime64
    start_dday: float
    end_dday: float
    n_ensembles: int
    ensemble_seconds: float
    heading_source: str
    fit: DisplacementFit
    fit_unrotated: DisplacementFit
    btplot: BtplotResult | None


@dataclass(frozen=True, eq=False)
class BottomTrackResult:
    """Bottom-track calibration of a cruise: one row per segment and attitude-only sub-period.

    Attributes
    ----------
    segments : pandas.DataFrame
        The segments (:func:`bt_segments` table).
    fits : tuple of SegmentFit
        The rows, in time order (each segment followed by its sub-period).
    btplot : BtplotResult or None
        CODAS Btplot over the whole span of the segments (``ddrange`` of the first to the last
        segment), as CODAS runs it with ``ddrange='all'``.
    thresholds : dict
        Every threshold and option used (depth range m, min speed m/s, max gap s, min ensembles,
        max fix gap s, method, se, reject_sigma, Btplot parameters).
    cruise_id : str
        ``cruise.attrs["cruise_id"]`` (or "ADCP").
    notes : tuple of str
        Rows whose SEs are NaN because too few effective degrees of freedom remain for an
        honest one (:data:`MIN_SE_DOF`; the row's ``fit.se_note`` says why). Shown by
        ``summary()``.
    """

    segments: pd.DataFrame
    fits: tuple[SegmentFit, ...]
    btplot: BtplotResult | None
    thresholds: dict
    cruise_id: str = "ADCP"
    notes: tuple[str, ...] = ()

    def to_xarray(self) -> xr.Dataset:
        """The table and the residuals as a Dataset (dimension ``row``; residuals on
        ``residual_point`` with ``residual_row``), thresholds in attrs, CF units."""
        se = self.thresholds.get("se")
        # name: (getter, units, long_name)
        spec = {
            "segment": (lambda f: f.segment, "1", "segment number"),
            "kind": (lambda f: f.kind, None, "segment or attitude-only sub-period"),
            "start_time": (lambda f: f.start_time, None, "start of the first ensemble (UTC)"),
            "end_time": (lambda f: f.end_time, None, "end of the last ensemble (UTC)"),
            "start_dday": (lambda f: f.start_dday, "days", "decimal day of the start"),
            "n_ensembles": (lambda f: f.n_ensembles, "1", "ensembles"),
            "ensemble_seconds": (lambda f: f.ensemble_seconds, "s", "median ensemble length"),
            "heading_source": (lambda f: f.heading_source, None, "heading-correction source"),
            "amplitude": (lambda f: f.fit.amplitude, "1", "BT scale factor A (multiplies BT)"),
            "phase": (lambda f: f.fit.phase_deg, "degree", "BT phase, counter-clockwise"),
            "amplitude_se": (lambda f: f.fit.amplitude_se, "1", f"SE of A ({se})"),
            "phase_se": (lambda f: f.fit.phase_se_deg, "degree", f"SE of phase ({se})"),
            "amplitude_se_white": (lambda f: f.fit.amplitude_se_white, "1", "SE of A, white noise"),
            "phase_se_white": (lambda f: f.fit.phase_se_deg_white, "degree", "SE of phase, white noise"),
            "amplitude_se_ar1": (lambda f: f.fit.amplitude_se_ar1, "1", "SE of A, AR(1)-inflated"),
            "phase_se_ar1": (lambda f: f.fit.phase_se_deg_ar1, "degree", "SE of phase, AR(1)-inflated"),
            "rho": (lambda f: f.fit.rho, "1", "lag-1 autocorrelation of the residuals"),
            "rms_2d": (lambda f: f.fit.rms_2d_m, "m", "2-D rms fit residual"),
            "lever_arm_starboard": (lambda f: f.fit.lever_arm_starboard_m, "m",
                                    "fitted transducer offset from the GPS antenna, starboard"),
            "lever_arm_forward": (lambda f: f.fit.lever_arm_forward_m, "m",
                                  "fitted transducer offset from the GPS antenna, forward"),
            "n_used": (lambda f: f.fit.n_used, "1", "points used"),
            "n_total": (lambda f: f.fit.n_total, "1", "points available"),
            "amplitude_unrotated": (lambda f: f.fit_unrotated.amplitude, "1",
                                    "A without heading correction"),
            "phase_unrotated": (lambda f: f.fit_unrotated.phase_deg, "degree",
                                "phase without heading correction, counter-clockwise"),
            "rms_2d_unrotated": (lambda f: f.fit_unrotated.rms_2d_m, "m",
                                 "2-D rms residual without heading correction"),
        }
        data = {}
        for name, (get, units, long_name) in spec.items():
            values = np.array([get(f) for f in self.fits])
            if values.dtype.kind == "M":
                values = values.astype("datetime64[ns]")
            elif values.dtype.kind in "OU":
                values = values.astype(str)
            attrs = {"long_name": long_name, **({"units": units} if units else {})}
            data[name] = ("row", values, attrs)
        ds = xr.Dataset(data, coords={"row": np.arange(len(self.fits))})
        res = [f.fit.residuals.assign(
                   residual_row=("fix_time", np.full(f.fit.residuals.sizes["fix_time"], i)))
               for i, f in enumerate(self.fits)]
        if res:
            r = xr.concat(res, dim="fix_time")
            ds["residual_time"] = ("residual_point", r["fix_time"].values,
                                   {"long_name": "fix time of the residual (UTC)"})
            for name, new in (("east_m", "residual_east"), ("north_m", "residual_north"),
                              ("used", "residual_used"), ("residual_row", "residual_row")):
                ds[new] = ("residual_point", r[name].values, dict(r[name].attrs))
        ds.attrs = {k: (str(v) if v is None or isinstance(v, (tuple, list, dict)) else v)
                    for k, v in self.thresholds.items()}
        ds.attrs["cruise_id"] = self.cruise_id
        ds.attrs["title"] = "bottom-track calibration (adcpkit.stages.bottomtrack)"
        return ds

    def summary(self) -> str:
        """CODAS-like text summary: thresholds, then one line per row (view of the result)."""
        th = self.thresholds
        lines = [
            f"{self.cruise_id} bottomtrack calibration (adcpkit, {th['method']} least squares, "
            f"SE: {th['se']})",
            f"    depth: {th['min_depth_m']:g} to {th['max_depth_m']:g} m ({th['depth_range_source']})"
            f"   min_speed: {th['min_speed_m_s']:.1f} m/s   max_gap: {th['max_gap_s']:g} s"
            f"   min_ensembles: {th['min_ensembles']}",
            f"    reject_sigma: {th['reject_sigma']}   unrotated: {th['unrotated']}",
            "seg  start dday    n   ens     amplitude (unrot)           phase deg (unrot)"
            "          resid m (unrot)  heading",
        ]
        for f in self.fits:
            a, u = f.fit, f.fit_unrotated
            lines.append(
                f"{f.segment:3d}  {f.start_dday:10.6f} {f.n_ensembles:4d} "
                f"{_ensemble_length_label(f.ensemble_seconds):>6s}  "
                f"{a.amplitude:.4f}±{a.amplitude_se:.4f} ({u.amplitude:.4f})  "
                f"{a.phase_deg:7.3f}±{a.phase_se_deg:.3f} ({u.phase_deg:7.3f})  "
                f"{a.rms_2d_m:5.1f} ({u.rms_2d_m:5.1f})  {f.heading_source}")
        for n in self.notes:
            lines.append(f"note: {n}")
        if self.btplot is not None:
            b = self.btplot
            lines.append(f"Btplot (all): edited {b.n_edited} of {b.n_unedited}; amplitude median "
                         f"{b.amplitude_median:.4f} mean {b.amplitude_mean:.4f}; phase median "
                         f"{b.phase_median_deg:.4f} mean {b.phase_mean_deg:.4f}")
        return "\n".join(lines) + "\n"

    def btplot_for(self, segment: int | None = None) -> BtplotResult:
        """The CODAS Btplot estimate of the whole span, or of one segment.

        Parameters
        ----------
        segment : int, optional
            A segment number (default: the whole span).

        Returns
        -------
        BtplotResult
            Raises InsufficientDataError where it could not be computed.
        """
        if segment is None:
            b = self.btplot
        else:
            rows = [f for f in self.fits if f.segment == segment and f.kind == "segment"]
            if not rows:
                raise ValueError(f"segment {segment} is not in the result "
                                 f"({sorted({f.segment for f in self.fits})})")
            b = rows[0].btplot
        if b is None:
            raise InsufficientDataError("the Btplot estimate could not be computed for "
                                        f"{'the cruise' if segment is None else f'segment {segment}'}")
        return b

