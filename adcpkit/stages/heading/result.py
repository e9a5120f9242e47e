"""The result of the heading correction: source flags, the gap-filling model, per-ensemble dh.

Source flag per ensemble (method notes §3.5): 0 = attitude, 1 = interpolated in time, 2 = gyro-
error model; −1 = no value (only with ``model="none"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import xarray as xr

from adcpkit.core.schema import CONVENTIONS
from adcpkit.stages.heading.angles import wrap_deg

__all__ = [
    "HeadingCorrection",
    "GyroErrorModel",
    "segment_label",
    "SOURCE_ATTITUDE",
    "SOURCE_INTERPOLATED",
    "SOURCE_MODEL",
    "SOURCE_NONE",
    "FLAG_VALUES",
    "FLAG_MEANINGS",
]

SOURCE_ATTITUDE = 0
SOURCE_INTERPOLATED = 1
SOURCE_MODEL = 2
SOURCE_NONE = -1
#: CF ``flag_values`` and ``flag_meanings`` of the ``dh_source`` variable.
FLAG_VALUES = np.array([SOURCE_NONE, SOURCE_ATTITUDE, SOURCE_INTERPOLATED, SOURCE_MODEL], np.int8)
FLAG_MEANINGS = "none attitude interpolated model"


def segment_label(source_flags) -> Literal["attitude", "mix", "model"]:
    """Label a set of ensembles by the source of their heading correction (method notes §3.5).

    Parameters
    ----------
    source_flags : array-like of int
        Per-ensemble source flags (0 attitude, 1 interpolated, 2 model, −1 none), dimensionless.

    Returns
    -------
    {"attitude", "mix", "model"}
        "attitude" if every flag is 0, "model" if every flag is 2, "mix" otherwise. Reports in
        the [P10] style print "attitude" as "Ashtech".

    Raises
    ------
    ValueError
        If `source_flags` is empty.
    """
    f = np.asarray(source_flags).ravel()
    if f.size == 0:
        raise ValueError("segment_label needs at least one source flag; found an empty array")
    if np.all(f == SOURCE_ATTITUDE):
        return "attitude"
    if np.all(f == SOURCE_MODEL):
        return "model"
    return "mix"


@dataclass(frozen=True)
class GyroErrorModel:
    """The gyro-error regression model used to fill long gaps (method notes §3.4, option 2).

    ``dh(t) ≈ Σ_j coef[j]·x_j(t)`` fitted by weighted least squares on the attitude-covered
    ensembles.

    Attributes
    ----------
    name : str
        Name of the chosen regressor set (a key of :data:`MODEL_SETS`).
    regressors : tuple of str
        Regressor names, in the order of `coef` (see :data:`MODEL_SETS` for their units).
    coef : numpy.ndarray
        Coefficients, degrees per unit of each regressor (``steaming``: dimensionless; ``lat``:
        degrees per degree of latitude; ``tau``, ``tau2``: degrees).
    coef_se : numpy.ndarray
        Standard errors of `coef`, same units, inflated for residual autocorrelation.
    cv_rms : dict of str to float
        Held-out fill rms of every candidate set filled with the model alone, degrees (NaN: not
        fitted): blocks of covered ensembles shaped like the gaps being filled are held out,
        the model refitted without them, and the blocks filled as gaps are; the mean square
        is weighted by the share of filled ensembles each gap holds, and the attitude noise of
        the held-out ensembles is subtracted. It predicts the rms fill error.
    cv_rms_anchored : dict of str to float
        The same for the anchored fills (the model plus the fit residuals at the block's
        covered edges interpolated linearly in time, held where one edge is missing), and for
        "physics" and "dynamics" (always anchored), degrees.
    anchored : bool
        Whether long gaps are filled with the anchored variant (model + linearly interpolated
        residual) rather than the model alone.
    fit_rms : float
        Weighted rms residual of the chosen fit on the covered ensembles, degrees.
    n_fit : int
        Number of covered ensembles used in the fit.
    cv_blocks : int
        Number of held-out blocks.
    cv_block_hours : float
        Span of the gaps the blocks are shaped after (mean weighted by their filled
        ensembles), hours.
    autocorrelation : float
        Lag-1 autocorrelation of the fit residuals between consecutive covered ensembles.
    chosen_by : str
        "cross-validation" (``model="auto"``: the simplest candidate, in the order of
        :data:`~adcpkit.stages.heading.MODEL_NAMES`, whose held-out mean square is within one
        standard error of the best's) or "user".
    schuler_damping_hours : float
        Damping e-folding time of the ``schuler`` (and ``settling``) regressor, hours: fitted
        (the grid value with the best differenced likelihood) for the "physics" and
        "dynamics" models, the ``schuler_damping_hours`` keyword otherwise (NaN without a
        Schuler regressor).
    heading_lag_minutes : float
        e-folding time of the lag of the heading harmonics of the "dynamics" model, minutes
        (fitted on a grid; NaN for the other models).
    wander_periods_hours : tuple of float
        Periods of the sinusoids of the periodic wander ("+periodic" models), hours (empty
        otherwise).
    dh_se_scale : float
        Factor on the fill variance of `dh_se` that makes the predicted variance of the
        held-out blocks match their fill errors (1: not calibrated), dimensionless.
    weights : dict of str to float
        The candidates whose fills are combined and their weights (summing to 1), from the
        held-out blocks (``model="auto"``, :func:`~adcpkit.stages.heading.gap_cv.average_weights`);
        ``{name: 1.0}`` for a single model. With more than one, the fill and `dh_model` are the
        weighted mean of the candidates' fills; `name`, `regressors`, `coef`, `coef_se`,
        `schuler_damping_hours`, `heading_lag_minutes` and `wander_periods_hours` describe the
        candidate of the largest weight, and `fit_rms`, `autocorrelation` the combination.
    average : str
        How the weights were set: "stack", "inverse_ms" (:data:`~adcpkit.stages.heading.gap_cv.AVERAGE_RULES`)
        or "none" (one model).
    cv_choice : str
        The candidate the one-standard-error rule picks (:func:`~adcpkit.stages.heading.gap_cv.one_se_choice`;
        the fill of ``average="none"``), or `name` without CV.
    cv_rms_average : float
        Held-out fill rms of the combination, degrees, with the weights chosen on the same
        blocks (optimistic; NaN for one model).
    """

    name: str
    regressors: tuple[str, ...]
    coef: np.ndarray
    coef_se: np.ndarray
    cv_rms: dict[str, float]
    cv_rms_anchored: dict[str, float]
    anchored: bool
    fit_rms: float
    n_fit: int
    cv_blocks: int
    cv_block_hours: float
    autocorrelation: float
    chosen_by: str
    schuler_damping_hours: float = float("nan")
    heading_lag_minutes: float = float("nan")
    wander_periods_hours: tuple = ()
    dh_se_scale: float = 1.0
    weights: dict[str, float] = field(default_factory=dict)
    average: str = "none"
    cv_choice: str = ""
    cv_rms_average: float = float("nan")

    def coefficients(self) -> dict[str, tuple[float, float]]:
        """Return ``{regressor: (coefficient, standard error)}``, units as in `coef`."""
        return {r: (float(c), float(s)) for r, c, s in zip(self.regressors, self.coef, self.coef_se)}


@dataclass(frozen=True)
class HeadingCorrection:
    """Per-ensemble heading correction of a cruise (result of :func:`heading_correction`).

    Every per-ensemble field is an :class:`xarray.DataArray` on the cruise ``time`` dimension
    (with the ``dday`` coordinate) carrying CF attributes.

    Attributes
    ----------
    dh : xarray.DataArray
        Heading correction, degrees: gyro minus accurate heading, applied as the
        counter-clockwise rotation ``e^{+i·dh}`` (heading used = gyro − dh). Filled in gaps as
        `source` says; NaN only where `source` is −1.
    source : xarray.DataArray of int8
        Source of `dh`: 0 attitude, 1 interpolated in time, 2 gyro-error model, −1 none
        (``flag_values``/``flag_meanings`` attributes).
    dh_std : xarray.DataArray
        Standard deviation (ddof 0) of the accepted per-sample dh in the ensemble, degrees; NaN
        where the ensemble has no accepted samples or the input is ensemble-level.
    n_samples : xarray.DataArray of int32
        Accepted attitude samples in the ensemble (0 where none, or unknown for the
        ensemble-level input).
    dh_measured : xarray.DataArray
        The ensemble's own attitude dh before acceptance and gap filling, degrees (NaN where no
        valid sample); useful to see what was rejected.
    dh_model : xarray.DataArray
        Gyro-error model prediction at every ensemble, degrees (NaN if no model was fitted).
    heading_mean : xarray.DataArray
        Gyro heading, ensemble circular mean (the cruise ``heading``), degrees clockwise from
        north.
    heading_last : xarray.DataArray
        Last gyro heading sample of the ensemble from the attitude stream (the mean where there
        is none), degrees clockwise from north.
    model : GyroErrorModel or None
        The gap-filling model (None with ``model="none"``).
    input : {"stream", "ensemble"}
        Whether dh came from the raw attitude stream or from ensemble-level
        ``heading_attitude``.
    qc : {"ashtech", "posmv", "none"}
        The attitude QC applied.
    thresholds : dict
        Every threshold and option used (names as the keywords of :func:`heading_correction`,
        units as documented there).
    n_attitude, n_interpolated, n_model, n_none : int
        Ensembles by source.
    qc_counts : dict of str to int
        Sample and ensemble bookkeeping: samples in ensembles, rejected by QC fields,
        acquisition zeros, despiked; ensembles with samples, rejected by count, by std, by the
        ensemble despike.
    yearbase : int
        Year base of ``dday``.
    dh_se : xarray.DataArray or None
        Standard uncertainty of `dh` per ensemble, degrees (:func:`dh_uncertainty`): the
        sampling error of the ensemble mean for attitude ensembles; for interpolated and
        model-filled ones the expected error of the fill, from the empirical variogram of the
        model residual (the wander left after the model) across the gap and the coefficient
        covariance of the model. NaN where `dh` is NaN.
    """

    dh: xr.DataArray
    source: xr.DataArray
    dh_std: xr.DataArray
    n_samples: xr.DataArray
    dh_measured: xr.DataArray
    dh_model: xr.DataArray
    heading_mean: xr.DataArray
    heading_last: xr.DataArray
    model: GyroErrorModel | None
    input: str
    qc: str
    thresholds: dict = field(default_factory=dict)
    n_attitude: int = 0
    n_interpolated: int = 0
    n_model: int = 0
    n_none: int = 0
    qc_counts: dict = field(default_factory=dict)
    yearbase: int = 1970
    dh_se: xr.DataArray | None = None

    # ----------------------------------------------------------------------------------------
    def to_xarray(self) -> xr.Dataset:
        """Return a Dataset with every per-ensemble variable and the parameters in attrs.

        Variables: ``dh``, ``dh_source``, ``dh_std``, ``dh_n``, ``dh_measured``, ``dh_model``,
        ``heading``, ``heading_last``, ``dh_se`` (units and meanings in their attributes). Attributes:
        ``hcorr_<threshold>`` for every threshold, ``hcorr_input``, ``hcorr_qc``, counts, and the
        model (``hcorr_model``, ``hcorr_model_coef_<regressor>``,
        ``hcorr_model_coef_se_<regressor>``, ``hcorr_model_cv_rms_<set>``).
        """
        ds = xr.Dataset({
            "dh": self.dh,
            "dh_source": self.source,
            "dh_std": self.dh_std,
            "dh_n": self.n_samples,
            "dh_measured": self.dh_measured,
            "dh_model": self.dh_model,
            "heading": self.heading_mean,
            "heading_last": self.heading_last,
        })
        if self.dh_se is not None:
            ds["dh_se"] = self.dh_se
        attrs = {
            "title": "adcpkit heading correction (gyro minus accurate heading)",
            "Conventions": CONVENTIONS,
            "yearbase": int(self.yearbase),
            "hcorr_input": self.input,
            "hcorr_qc": self.qc,
            "hcorr_n_attitude": int(self.n_attitude),
            "hcorr_n_interpolated": int(self.n_interpolated),
            "hcorr_n_model": int(self.n_model),
            "hcorr_n_none": int(self.n_none),
        }
        for k, v in self.thresholds.items():
            attrs[f"hcorr_{k}"] = v if not isinstance(v, bool) else int(v)
        for k, v in self.qc_counts.items():
            attrs[f"hcorr_count_{k}"] = int(v)
        if self.model is not None:
            m = self.model
            attrs["hcorr_model"] = m.name
            attrs["hcorr_model_chosen_by"] = m.chosen_by
            attrs["hcorr_model_regressors"] = " ".join(m.regressors)
            for r, c, s in zip(m.regressors, m.coef, m.coef_se):
                attrs[f"hcorr_model_coef_{r}"] = float(c)
                attrs[f"hcorr_model_coef_se_{r}"] = float(s)
            for k, v in m.cv_rms.items():
                attrs[f"hcorr_model_cv_rms_{k}"] = float(v)
            for k, v in m.cv_rms_anchored.items():
                attrs[f"hcorr_model_cv_rms_anchored_{k}"] = float(v)
            attrs["hcorr_model_anchored"] = int(m.anchored)
            attrs["hcorr_model_fit_rms"] = float(m.fit_rms)
            attrs["hcorr_model_n_fit"] = int(m.n_fit)
            attrs["hcorr_model_cv_blocks"] = int(m.cv_blocks)
            attrs["hcorr_model_cv_block_hours"] = float(m.cv_block_hours)
            attrs["hcorr_model_schuler_damping_hours"] = float(m.schuler_damping_hours)
            attrs["hcorr_model_heading_lag_minutes"] = float(m.heading_lag_minutes)
            attrs["hcorr_model_dh_se_scale"] = float(m.dh_se_scale)
            attrs["hcorr_model_wander_periods_hours"] = " ".join(f"{p:.4g}" for p in m.wander_periods_hours)
            attrs["hcorr_model_average"] = m.average
            attrs["hcorr_model_cv_choice"] = m.cv_choice
            for k, v in m.weights.items():
                attrs[f"hcorr_model_weight_{k}"] = float(v)
            attrs["hcorr_model_cv_rms_average"] = float(m.cv_rms_average)
        else:
            attrs["hcorr_model"] = "none"
        ds.attrs = attrs
        return ds

    def rms_by_source(self, reference) -> dict[str, float]:
        """Rms of ``dh − reference`` by source (e.g. against simulator truth), degrees.

        Parameters
        ----------
        reference : array-like or xarray.DataArray
            Reference dh per ensemble, degrees (gyro minus accurate).
        """
        ref = np.asarray(reference, float)
        d = wrap_deg(self.dh.values - ref)
        s = self.source.values
        out = {}
        for name, flag in (("attitude", 0), ("interpolated", 1), ("model", 2)):
            sel = (s == flag) & np.isfinite(d)
            out[name] = float(np.sqrt(np.mean(d[sel] ** 2))) if sel.any() else float("nan")
        return out

    def summary(self) -> str:
        """Text summary: input, QC, counts by source, and the gap-filling model."""
        n = self.dh.size
        th = self.thresholds
        lines = [
            "Heading correction dh = gyro - accurate heading (applied as CCW rotation e^{+i dh})",
            f"  input: {self.input} (QC {self.qc}); {n} ensembles",
            f"  attitude     {self.n_attitude:7d} ({100 * self.n_attitude / max(n, 1):5.1f} %)",
            f"  interpolated {self.n_interpolated:7d} ({100 * self.n_interpolated / max(n, 1):5.1f} %)"
            f"  gaps <= {th.get('interp_max_hours', float('nan')):g} h",
            f"  model        {self.n_model:7d} ({100 * self.n_model / max(n, 1):5.1f} %)",
        ]
        if self.n_none:
            lines.append(f"  none         {self.n_none:7d} ({100 * self.n_none / max(n, 1):5.1f} %)")
        if self.qc_counts:
            c = self.qc_counts
            lines.append("  samples: " + ", ".join(f"{k.replace('samples_', '')} {v}" for k, v in c.items()
                                                   if k.startswith("samples")))
            lines.append("  ensembles: " + ", ".join(f"{k.replace('ensembles_', '')} {v}" for k, v in c.items()
                                                     if k.startswith("ensembles")))
        sel = self.source.values == SOURCE_ATTITUDE
        if sel.any():
            d = self.dh.values[sel]
            line = f"  attitude dh: mean {d.mean():.3f} deg, std {d.std():.3f} deg"
            sd = self.dh_std.values[sel]
            if np.isfinite(sd).any():
                line += f", median ensemble std {np.nanmedian(sd):.3f} deg"
            lines.append(line)
        m = self.model
        if m is not None:
            lines.append(f"  model '{m.name}' ({m.chosen_by}; {m.n_fit} ensembles, fit rms "
                         f"{m.fit_rms:.3f} deg, lag-1 autocorrelation {m.autocorrelation:.2f})")
            for r, c, s in zip(m.regressors, m.coef, m.coef_se):
                lines.append(f"    {r:10s} {c:9.4f} +/- {s:.4f}")
            lines.append(f"  long gaps: model {'+ residual anchored at the gap edges' if m.anchored else 'alone'}")
            mixed = len(m.weights) > 1
            if mixed:
                lines.append(f"  fill: weighted mean of {len(m.weights)} candidates ({m.average}; coefficients above "
                             f"are of '{m.name}', the largest weight; one-SE choice '{m.cv_choice}'), held-out "
                             f"rms {m.cv_rms_average:.4f} deg")
            lines.append(f"  held-out fill rms, deg ({m.cv_blocks} blocks shaped like gaps of "
                         f"{m.cv_block_hours:.3g} h):   plain  anchored" + ("  weight" if mixed else ""))
            for k, va in m.cv_rms_anchored.items():
                v = m.cv_rms.get(k, float("nan"))
                if mixed:
                    mark = f"  {m.weights.get(k, 0.0):6.3f}"
                else:
                    mark = ("  <- chosen (anchored)" if m.anchored else "  <- chosen") if k == m.name else ""
                lines.append(f"    {k:26s} {v:7.4f} {va:8.4f}{mark}")
        else:
            lines.append("  model: none (long gaps left without correction)")
        return "\n".join(lines)

