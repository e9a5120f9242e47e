"""The result of a water-track calibration (:class:`WaterTrackResult`, method notes §5.7–5.9)
and its CODAS renderings: Table 4 ([P10]), the ``.cal`` file, ``adcpcal.out`` and the edited
points (:func:`table4`, :func:`markdown_table` and the ``*_text`` methods; they move to
:mod:`adcpkit.report` with the layout of issue 17).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import xarray as xr

from adcpkit.stages.watertrack.cal_table import EVENT_ATTRS
from adcpkit.stages.watertrack.options import EditOptions
from adcpkit.stages.watertrack.schuler import SCHULER_GAIN_PRIOR

__all__ = ["WaterTrackResult"]


@dataclass(frozen=True)
class WaterTrackResult:
    """Result of :func:`watertrack_calibration` (method notes §5.7–5.9).

    Angles are degrees counter-clockwise (gyro forward axis to transducer forward axis); the
    amplitude multiplies the measured velocity. "Edited points" are the points kept by the
    editing (CODAS wording).

    Attributes
    ----------
    events : xarray.Dataset
        Every calibration point of the selection (:func:`watertrack_events` columns) with the
        boolean ``edited`` mask (True = kept).
    parameters : Mapping
        Event-search and estimate parameters (the events' attrs).
    clip_amp, clip_ph, clip_var, clip_dt : float
        Editing thresholds: amplitude (1), phase (degrees), ``mvar`` ((m/s)²), dt (s).
    clip_u, clip_v : (float, float)
        Open bounds of ``du``, ``dv`` (m/s).
    selection : str
        Which points entered the editing ("all points", or the subset description).
    n_used, n_total : int
        Points kept by the editing, of points in the selection.
    amplitude, amplitude_se : float
        Mean of the edited amplitudes and its SE (default estimate):
        ``hypot(SE_scatter, amplitude_se_depth, amplitude_se_lever)``, the scatter part
        cluster-robust over `n_clusters` clusters of events with the t factor (package docstring,
        "Standard errors of the means").
    phase_deg, phase_se_deg : float
        Mean of the edited phases and its SE, degrees: the root sum of squares of the
        cluster-robust scatter part with the t factor (``s/√N`` times ``√((N − 1)/(N − 3))``
        when every point is its own cluster),
        `phase_se_heading_deg`, `phase_se_schuler_deg` and `phase_se_lever_deg`.
    amplitude_std, phase_std_deg : float
        Standard deviations (N − 1) of the edited points.
    amplitude_median, amplitude_median_se, phase_median_deg, phase_median_se_deg : float
        Medians and their SE: 1.2533 × the scatter term of the mean's SE (Gaussian), the other
        terms as there.
    amplitude_ls, amplitude_ls_se, phase_ls_deg, phase_ls_se_deg : float
        Pooled least squares ``ẑ = Σ conj(ΔU_R)·ΔU_GPS / Σ|ΔU_R|²`` over the edited points and
        SE ``σ_v/√Σ|ΔU_R|²`` (σ_v the per-component residual rms, 2N − 2 degrees of freedom).
    t_mean : float
        Mean decimal day of the edited points (the trend origin t̄).
    amplitude_intercept, phase_intercept_deg : float
        Trend values at t̄.
    amplitude_slope_per_day, amplitude_slope_per_day_se : float
        Linear trend of the amplitude, 1/day, and its SE (residual-based).
    phase_slope_per_day, phase_slope_per_day_se : float
        Linear trend of the phase, degrees/day, and its SE.
    amplitude_n_eff, phase_n_eff : float
        Effective numbers of independent points from the lag-1 autocorrelation.
    dt_median_s : float
        Median time shift of the edited points, s ("fix − PC").
    stats : pandas.DataFrame
        median, mean, std of amp, ph, dt, var, mvar, du, dv over the edited points (the
        ``adcpcal.out`` table).
    by_type : pandas.DataFrame
        Per event type (updn): n of N, mean and std of amp and ph (diagnostic).
    phase_se_heading_deg : float
        Heading-correction part of `phase_se_deg`, degrees: from the events' ``ph_hdg_se``
        (the cruise's ``heading_correction_se``), fully correlated within one filled run of the
        heading correction (``hdg_gap``), independent otherwise; 0 when the cruise records no
        heading uncertainty; NaN when an edited point has none (``ph_hdg_se`` NaN).
    schuler_gain, schuler_gain_se : float
        Gyro-only cruises (``parameters["schuler_correction"]`` 1): the posterior gain K of the
        predicted Schuler deflection and its sd (dimensionless); the phases entering every
        phase statistic are ``ph − K·ph_schuler``. NaN when the correction is off.
    phase_se_schuler_deg : float
        Part of `phase_se_deg` from the uncertainty of K, ``|mean ph_schuler|·sd(K)``, degrees
        (0 when the correction is off).
    amplitude_se_depth : float
        Part of `amplitude_se` from the uncertainty of the depth slope of A that refers every
        event to the nominal reference-layer centre (:mod:`~adcpkit.stages.watertrack.layer`);
        0 when no correction was made.
    amplitude_se_lever, phase_se_lever_deg : float
        Parts of the SEs from the uncertainty of the lever arm estimated from the events
        (:mod:`~adcpkit.stages.watertrack.lever`), dimensionless and degrees; 0 when none.
    n_clusters : int
        Clusters of the edited points in the scatter parts of the SEs (events
        :data:`~adcpkit.stages.watertrack.estimators.EVENT_CLUSTER_GAP_S` apart or less share one).
    notes : tuple of str
        Why an SE is withheld (NaN): fewer than :data:`MIN_POINTS_FOR_SE` edited points, a
        point without a heading uncertainty, a trend over fewer than
        :data:`MIN_POINTS_FOR_TREND` points or :data:`MIN_DAYS_FOR_TREND` day. Also in
        ``summary()`` and Table 4's ``attrs["notes"]``.
    """

    events: xr.Dataset
    parameters: Mapping
    clip_amp: float
    clip_ph: float
    clip_var: float
    clip_dt: float
    clip_u: tuple[float, float]
    clip_v: tuple[float, float]
    selection: str
    n_used: int
    n_total: int
    amplitude: float
    amplitude_se: float
    phase_deg: float
    phase_se_deg: float
    amplitude_std: float
    phase_std_deg: float
    amplitude_median: float
    amplitude_median_se: float
    phase_median_deg: float
    phase_median_se_deg: float
    amplitude_ls: float
    amplitude_ls_se: float
    phase_ls_deg: float
    phase_ls_se_deg: float
    t_mean: float
    amplitude_intercept: float
    phase_intercept_deg: float
    amplitude_slope_per_day: float
    amplitude_slope_per_day_se: float
    phase_slope_per_day: float
    phase_slope_per_day_se: float
    amplitude_n_eff: float
    phase_n_eff: float
    dt_median_s: float
    stats: pd.DataFrame = field(repr=False)
    by_type: pd.DataFrame = field(repr=False)
    phase_se_heading_deg: float = 0.0
    schuler_gain: float = float("nan")
    schuler_gain_se: float = float("nan")
    phase_se_schuler_deg: float = 0.0
    amplitude_se_depth: float = 0.0
    amplitude_se_lever: float = 0.0
    phase_se_lever_deg: float = 0.0
    n_clusters: int = 0
    notes: tuple[str, ...] = ()

    # ---- derived quantities
    @property
    def amplitude_slope_30d(self) -> float:
        """Amplitude trend over 30 days, ``30·a₁`` ([P10] Table 4 "slope")."""
        return 30.0 * self.amplitude_slope_per_day

    @property
    def amplitude_slope_30d_se(self) -> float:
        """SE of the 30-day amplitude trend (10.1)."""
        return 30.0 * self.amplitude_slope_per_day_se

    @property
    def phase_slope_30d_deg(self) -> float:
        """Phase trend over 30 days, degrees."""
        return 30.0 * self.phase_slope_per_day

    @property
    def phase_slope_30d_se_deg(self) -> float:
        """SE of the 30-day phase trend, degrees."""
        return 30.0 * self.phase_slope_per_day_se

    @property
    def amplitude_se_eff(self) -> float:
        """SE of the mean amplitude with N_eff (correlated points, §5.9)."""
        return self.amplitude_std / np.sqrt(self.amplitude_n_eff) if self.amplitude_n_eff > 0 else np.nan

    @property
    def phase_se_eff_deg(self) -> float:
        """SE of the mean phase with N_eff, degrees."""
        return self.phase_std_deg / np.sqrt(self.phase_n_eff) if self.phase_n_eff > 0 else np.nan

    @property
    def schuler_corrected(self) -> bool:
        """Whether the phase statistics remove ``K·ph_schuler`` (gyro-only cruise)."""
        return bool(self.parameters.get("schuler_correction", 0)) and np.isfinite(self.schuler_gain)

    def phases_used(self, events: xr.Dataset | None = None) -> np.ndarray:
        """The per-point phases every phase statistic uses, degrees counter-clockwise: ``ph``,
        minus ``schuler_gain·ph_schuler`` on a Schuler-corrected (gyro-only) result.

        Parameters
        ----------
        events : xarray.Dataset, optional
            Points of this result (default: all of ``events``).
        """
        ev = self.events if events is None else events
        ph = ev["ph"].values.astype(float)
        if self.schuler_corrected and "ph_schuler" in ev:
            ph = ph - self.schuler_gain * ev["ph_schuler"].values
        return ph

    @property
    def keep_rate(self) -> float:
        """n_used / n_total."""
        return self.n_used / self.n_total if self.n_total else np.nan

    @property
    def edited(self) -> xr.Dataset:
        """The edited (kept) points."""
        return self.events.isel(event=np.flatnonzero(self.events["edited"].values))

    # ---- subsets
    def subset(self, *, source_max: int | None = None, updn: int | Sequence[int] | None = None,
               time_range: tuple[float, float] | None = None, label: str | None = None,
               warn: bool = True) -> WaterTrackResult:
        """Re-edit and re-summarise a subset of the points (as [P10] did: select, then edit).

        Parameters
        ----------
        source_max : int, keyword-only
            Keep events whose worst heading-correction source is at most this (1: "no
            attitude gaps", i.e. no ensemble of the window filled by the model).
        updn : int or sequence of int, keyword-only
            Keep these event types (+1, −1, +2, −2).
        time_range : (float, float), keyword-only
            Keep ``t0 <= t <= t1`` (decimal days).
        label : str, keyword-only
            Description of the selection (default: built from the criteria).
        warn : bool, keyword-only
            Warn when no point survives (default True).
        """
        from adcpkit.stages.watertrack.statistics import summarise  # which builds results: a late import

        ev = self.events
        keep = np.ones(ev.sizes["event"], bool)
        desc = []
        if source_max is not None:
            keep &= ev["source_max"].values <= source_max
            desc.append(f"source <= {source_max}")
        if updn is not None:
            keep &= np.isin(ev["updn"].values, np.atleast_1d(updn))
            desc.append(f"updn in {list(np.atleast_1d(updn))}")
        if time_range is not None:
            keep &= (ev["t"].values >= time_range[0]) & (ev["t"].values <= time_range[1])
            desc.append(f"t in [{time_range[0]}, {time_range[1]}]")
        label = label or (", ".join(desc) if desc else self.selection)
        sub = ev.isel(event=np.flatnonzero(keep)).drop_vars("edited", errors="ignore")
        return summarise(sub, self.edit_options, label, warn=warn)

    @property
    def thresholds(self) -> dict:
        """The editing thresholds as keyword arguments of :func:`edit_points`."""
        return dict(clip_amp=self.clip_amp, clip_ph=self.clip_ph, clip_var=self.clip_var,
                    clip_dt=self.clip_dt, clip_u=self.clip_u, clip_v=self.clip_v)

    @property
    def edit_options(self) -> EditOptions:
        """The editing thresholds as an :class:`~adcpkit.stages.watertrack.options.EditOptions`."""
        return EditOptions(**self.thresholds)

    def scalars(self) -> dict:
        """The scalar results as a dict (names as the fields and properties)."""
        names = ["n_used", "n_total", "amplitude", "amplitude_se", "phase_deg", "phase_se_deg",
                 "amplitude_std", "phase_std_deg", "amplitude_median", "amplitude_median_se",
                 "phase_median_deg", "phase_median_se_deg", "amplitude_ls", "amplitude_ls_se",
                 "phase_ls_deg", "phase_ls_se_deg", "t_mean", "amplitude_intercept",
                 "phase_intercept_deg", "amplitude_slope_per_day", "amplitude_slope_per_day_se",
                 "phase_slope_per_day", "phase_slope_per_day_se", "amplitude_slope_30d",
                 "amplitude_slope_30d_se", "phase_slope_30d_deg", "phase_slope_30d_se_deg",
                 "amplitude_n_eff", "phase_n_eff", "amplitude_se_eff", "phase_se_eff_deg",
                 "dt_median_s", "clip_amp", "clip_ph", "clip_var", "clip_dt", "phase_se_heading_deg",
                 "schuler_gain", "schuler_gain_se", "phase_se_schuler_deg", "amplitude_se_depth",
                 "amplitude_se_lever", "phase_se_lever_deg", "n_clusters"]
        return {k: getattr(self, k) for k in names}

    def to_xarray(self) -> xr.Dataset:
        """The points as a netCDF-ready Dataset (``edited`` as int8 0/1), scalar results and
        thresholds in attrs: ``result.to_xarray().to_netcdf(path)``."""
        ds = self.events.copy()
        ds["edited"] = ("event", ds["edited"].values.astype(np.int8),
                        dict(EVENT_ATTRS["edited"], flag_values=np.array([0, 1], np.int8),
                             flag_meanings="rejected kept"))
        attrs = dict(ds.attrs)
        for k, v in self.scalars().items():
            attrs[k] = int(v) if isinstance(v, (int, np.integer)) else float(v)
        attrs["clip_u"] = np.asarray(self.clip_u, float)
        attrs["clip_v"] = np.asarray(self.clip_v, float)
        attrs["selection"] = self.selection
        attrs["notes"] = "; ".join(self.notes)
        ds.attrs = attrs
        return ds

    def summary(self) -> str:
        """A short text report: counts, the three estimators, scatter, trends, dt, per type."""
        s = self
        lines = [
            f"water-track calibration ({s.selection}): {s.n_used} of {s.n_total} points kept "
            f"(clip_amp {s.clip_amp:g}, clip_ph {s.clip_ph:g} deg, clip_var {s.clip_var:g} (m/s)^2, "
            f"clip_dt {s.clip_dt:g} s)",
            f"  amplitude  mean {s.amplitude:.4f} +- {s.amplitude_se:.4f}   median "
            f"{s.amplitude_median:.4f} +- {s.amplitude_median_se:.4f}   pooled LS "
            f"{s.amplitude_ls:.4f} +- {s.amplitude_ls_se:.4f}   std {s.amplitude_std:.4f}",
            f"  phase      mean {s.phase_deg:.3f} +- {s.phase_se_deg:.3f}   median "
            f"{s.phase_median_deg:.3f} +- {s.phase_median_se_deg:.3f}   pooled LS "
            f"{s.phase_ls_deg:.3f} +- {s.phase_ls_se_deg:.3f}   std {s.phase_std_deg:.3f}  "
            "(degrees counter-clockwise)",
            f"  trend over 30 days: amplitude {s.amplitude_slope_30d:+.4f} +- "
            f"{s.amplitude_slope_30d_se:.4f}, phase {s.phase_slope_30d_deg:+.3f} +- "
            f"{s.phase_slope_30d_se_deg:.3f} deg (t - {s.t_mean:.1f})",
            f"  N_eff: amplitude {s.amplitude_n_eff:.1f}, phase {s.phase_n_eff:.1f}; "
            f"median dt (fix - PC) {s.dt_median_s:.1f} s",
            "  by event type:",
        ]
        lines += ["    " + ln for ln in s.by_type.to_string().splitlines()]
        if s.parameters.get("schuler_correction", 0) and np.isfinite(s.schuler_gain):
            lines.append(f"  gyro only: phases corrected for the predicted Schuler deflection, gain K = "
                         f"{s.schuler_gain:.2f} +- {s.schuler_gain_se:.2f} (prior "
                         f"{SCHULER_GAIN_PRIOR[0]:g} +- {SCHULER_GAIN_PRIOR[1]:g}); its uncertainty "
                         f"adds {s.phase_se_schuler_deg:.3f} deg to the phase SE")
        lines += [f"  note: {n}" for n in s.notes]
        return "\n".join(lines)
