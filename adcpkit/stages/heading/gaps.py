"""Gap filling: short gaps interpolated in time, long ones and the ends by the gyro-error model.

Gaps up to ``interp_max_hours`` (from the end of the last covered ensemble to the start of the
next) are interpolated between ensemble mid times — the residual ``dh − model`` with the model
added back, by default; the rest get the model (:func:`fit_gyro_error_model`), anchored at the
gap edges when the CV says so. See the design choices of :mod:`adcpkit.stages.heading`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from adcpkit.stages.heading.attitude_noise import EnsembleNoise, SampleNoise, attitude_noise_from_residuals
from adcpkit.stages.heading.ensembles import EnsembleDh
from adcpkit.stages.heading.gap_cv import CVResult
from adcpkit.stages.heading.gyro_model import GapModelOptions, fit_gyro_error_model
from adcpkit.stages.heading.result import (
    SOURCE_ATTITUDE,
    SOURCE_INTERPOLATED,
    SOURCE_MODEL,
    SOURCE_NONE,
    GyroErrorModel,
)

__all__ = ["GapFill", "short_gaps", "fill_gaps"]


@dataclass(frozen=True)
class GapFill:
    """dh with its gaps filled, and what the uncertainty of the fills needs.

    Attributes
    ----------
    dh : numpy.ndarray
        dh relative to the cruise mean (:attr:`EnsembleDh.ref`), degrees; NaN where `source`
        is −1.
    source : numpy.ndarray of int8
        Source flag per ensemble (0 attitude, 1 interpolated, 2 model, −1 none).
    model : GyroErrorModel or None
        The gap-filling model (None with ``model="none"``).
    prediction : numpy.ndarray
        Model prediction relative to the cruise mean, degrees (NaN without a model).
    design : numpy.ndarray or None
        The model's regressors at every ensemble (None without a model).
    cov : numpy.ndarray or None
        Covariance of the model coefficients (None without a model).
    residual : numpy.ndarray
        ``dh − model`` on the covered ensembles (``dh − mean dh`` without a model), degrees.
    anchored : bool
        Whether model fills add the edge residuals (True without a model).
    cv : CVResult or None
        The held-out blocks of the model choice and every candidate's errors there.
    chosen : int
        Index of the chosen candidate in `cv` (−1: none).
    calibrated_source : int
        The source flag whose fills the held-out blocks were shaped after (2 model, 1
        interpolated).
    attitude_noise : SampleNoise or EnsembleNoise or None
        The error of the attitude ensemble means (:func:`attitude_noise_from_residuals`, of the
        model residuals; of dh less its mean without a model).
    """

    dh: np.ndarray
    source: np.ndarray
    model: GyroErrorModel | None
    prediction: np.ndarray
    design: np.ndarray | None
    cov: np.ndarray | None
    residual: np.ndarray
    anchored: bool
    cv: CVResult | None = None
    chosen: int = -1
    calibrated_source: int = SOURCE_MODEL
    attitude_noise: SampleNoise | EnsembleNoise | None = None


def short_gaps(ok, t_start, t_end, interp_max_hours):
    """Mask of uncovered ensembles inside gaps of at most `interp_max_hours` (hours).

    A gap runs from the end of the last covered ensemble before it to the start of the first
    covered one after it (`t_start`, `t_end` in ns); the cruise ends are not gaps.
    """
    n_ens = ok.size
    idx = np.arange(n_ens)
    prev = np.maximum.accumulate(np.where(ok, idx, -1))
    nxt = np.minimum.accumulate(np.where(ok, idx, n_ens)[::-1])[::-1]
    both = ~ok & (prev >= 0) & (nxt < n_ens)
    gap_ns = np.where(both, t_start[np.minimum(nxt, n_ens - 1)] - t_end[np.maximum(prev, 0)], np.inf)
    return both & (gap_ns <= interp_max_hours * 3600e9)


def fill_gaps(cruise: xr.Dataset, ens: EnsembleDh, model_options: GapModelOptions, *,
              interp_max_hours: float, interp_residual: bool, noise_var=None) -> GapFill:
    """Fill the ensembles of `ens` that have no accepted dh (module docstring).

    Parameters
    ----------
    cruise : xarray.Dataset
        The cruise (positions and times for the model's regressors).
    ens : EnsembleDh
        Per-ensemble dh and acceptance (at least one ensemble accepted).
    model_options : GapModelOptions
        The gyro-error model (``model="none"``: only short gaps are filled).
    interp_max_hours : float, keyword-only
        Longest gap filled by interpolation in time, hours.
    interp_residual : bool, keyword-only
        Interpolate ``dh − model`` and add the model back (True) or interpolate dh itself.
    noise_var : numpy.ndarray or None, keyword-only
        Attitude noise variance of each covered ensemble's dh, degrees² (for the model choice;
        None: from the error fitted over neighbouring ensembles, :class:`EnsembleNoise`).

    Returns
    -------
    GapFill
    """
    ok = ens.ok
    rel = np.where(ok, ens.dh, np.nan)  # relative to ref
    src = np.where(ok, SOURCE_ATTITUDE, SOURCE_NONE).astype(np.int8)
    tmid = ens.mid_time_s
    interp = short_gaps(ok, ens.t_start, ens.t_end, interp_max_hours)
    if model_options.model == "none":
        if interp.any():
            rel[interp] = np.interp(tmid[interp], tmid[ok], rel[ok])
            src[interp] = SOURCE_INTERPOLATED
        resid = rel[ok] - np.mean(rel[ok])
        noise = attitude_noise_from_residuals(ens, resid)
        return GapFill(dh=rel, source=src, model=None, prediction=np.full(ok.size, np.nan), design=None,
                       cov=None, residual=resid, anchored=True, attitude_noise=noise)
    # the model is chosen for the gaps it fills: the long ones, else the short ones it bridges
    model_rows = ~ok & ~interp
    calibrated = SOURCE_MODEL
    if not model_rows.any() and interp_residual and interp.any():
        model_rows, calibrated = interp, SOURCE_INTERPOLATED
    fit = fit_gyro_error_model(cruise, ens, model_options, fill=model_rows if model_rows.any() else None,
                               noise_var=noise_var)
    pred_rel = fit.prediction
    resid_interp = np.interp(tmid, tmid[ok], rel[ok] - pred_rel[ok])  # held at the ends
    if interp.any():
        base = pred_rel + resid_interp if interp_residual else np.interp(tmid, tmid[ok], rel[ok])
        rel[interp] = base[interp]
        src[interp] = SOURCE_INTERPOLATED
    rest = src == SOURCE_NONE
    fill = pred_rel + resid_interp if fit.model.anchored else pred_rel
    rel[rest] = fill[rest]
    src[rest] = SOURCE_MODEL
    return GapFill(dh=rel, source=src, model=fit.model, prediction=pred_rel, design=fit.design,
                   cov=fit.cov, residual=rel[ok] - pred_rel[ok], anchored=fit.model.anchored,
                   cv=fit.cv, chosen=fit.chosen, calibrated_source=calibrated, attitude_noise=fit.attitude_noise)
