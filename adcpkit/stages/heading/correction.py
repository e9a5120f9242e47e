"""The heading correction driver: attitude dh per ensemble, acceptance, gap filling, uncertainty.

:func:`heading_correction` runs the steps of the subpackage in order — the attitude samples
(:mod:`~adcpkit.stages.heading.attitude`), their ensemble means and acceptance
(:mod:`~adcpkit.stages.heading.ensembles`), the gap filling
(:mod:`~adcpkit.stages.heading.gaps`, :mod:`~adcpkit.stages.heading.gyro_model`,
:mod:`~adcpkit.stages.heading.physics`) and the uncertainty
(:mod:`~adcpkit.stages.heading.uncertainty`) — and returns a :class:`HeadingCorrection`.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Literal

import numpy as np
import xarray as xr

from adcpkit.core.timeutil import dday_from_time
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.stages.heading.angles import wrap_deg
from adcpkit.stages.heading.attitude import AttitudeQCOptions
from adcpkit.stages.heading.ensembles import AcceptanceOptions, EnsembleDh, despike_ensembles, ensemble_dh
from adcpkit.stages.heading.gap_cv import AVERAGE_RULES
from adcpkit.stages.heading.gaps import GapFill, fill_gaps
from adcpkit.stages.heading.gyro_model import MODEL_NAMES, GapModelOptions
from adcpkit.stages.heading.physics import SCHULER_DAMPING_GRID_HOURS
from adcpkit.stages.heading.result import (
    FLAG_MEANINGS,
    FLAG_VALUES,
    SOURCE_ATTITUDE,
    SOURCE_INTERPOLATED,
    SOURCE_MODEL,
    SOURCE_NONE,
    HeadingCorrection,
)
from adcpkit.stages.heading.uncertainty import attitude_se, dh_uncertainty, heldout_scale

__all__ = ["heading_correction"]


def heading_correction(
    cruise: xr.Dataset,
    *,
    source: Literal["auto", "stream", "ensemble"] = "auto",
    qc: Literal["auto", "ashtech", "posmv", "none"] = "auto",
    mrms_max: float = 0.015,
    brms_max: float = 0.2,
    acc_heading_max: float = 0.02,
    despike_window: int = 301,
    despike_tol_deg: float = 1.0,
    min_valid_fraction: float = 0.5,
    min_samples: int = 2,
    max_std_deg: float = 2.0,
    ens_despike_window: int = 5,
    ens_despike_tol_deg: float = 0.5,
    ens_max_turn_deg: float | None = 20.0,
    interp_max_hours: float = 1.0,
    interp_residual: bool = True,
    model: Literal["auto", "none", "constant", "harmonic", "harmonic+steaming", "full",
                   "harmonic+steaming+schuler", "full+schuler", "physics", "dynamics"] = "auto",
    anchor: bool | Literal["auto"] = "auto",
    model_average: Literal["none", "hedge", "stack", "inverse_ms", "one_se_set", "bootstrap"] = "none",
    cv_block_hours: float = 24.0,
    schuler_period_s: float = 5063.0,
    schuler_damping_hours: float = 1.5,
    schuler_damping_grid_hours: tuple[float, ...] = SCHULER_DAMPING_GRID_HOURS,
    min_attitude_fraction: float = 0.2,
) -> HeadingCorrection:
    """Heading correction ``dh = gyro − accurate heading`` per ensemble (method notes §3).

    The result is applied as the counter-clockwise rotation ``e^{+i·dh}`` of the velocities
    (heading used = gyro − dh). The input is not modified.

    Parameters
    ----------
    cruise : xarray.Dataset
        Cruise Dataset (docs/data-model.md). Uses the attitude stream on ``attitude_time``
        (``attitude_heading``, ``attitude_gyro_heading`` and QC fields, degrees clockwise from
        north) when present, else ensemble-level ``heading_attitude`` and ``heading`` (degrees
        clockwise from north); ``time``, ``time_start``, ``heading``, ``lon``, ``lat`` for the
        gap-filling model.
    source : {"auto", "stream", "ensemble"}, keyword-only
        Where dh comes from: the raw stream (per-sample dh, preferred by "auto") or the
        ensemble means (``heading − heading_attitude``).
    qc : {"auto", "ashtech", "posmv", "none"}, keyword-only
        Attitude QC; "auto" picks it from the QC fields present.
    mrms_max : float, keyword-only
        Ashtech phase-measurement rms above which a sample is masked, m (UHDAS 0.015).
    brms_max : float, keyword-only
        Ashtech baseline rms above which a sample is masked, m (UHDAS 0.2). Samples with
        ``attitude_reacq`` = 1 are masked too.
    acc_heading_max : float, keyword-only
        POSMV heading accuracy above which a sample is masked, degrees (UHDAS 0.02); samples with
        ``attitude_gams`` < 0.5 are masked too.
    despike_window : int, keyword-only
        Running-median window over the QC-passing samples, samples (pycurrents ``Hcorr`` 301).
    despike_tol_deg : float, keyword-only
        Samples with ``|dh − running median| >= despike_tol_deg`` are masked, degrees (1).
    min_valid_fraction : float, keyword-only
        An ensemble needs at least this fraction of its expected samples (ensemble length ×
        stream rate) accepted, dimensionless (0.5; UHDAS uses 0.2).
    min_samples : int, keyword-only
        Absolute minimum of accepted samples per ensemble (replaces the UHDAS ``n > 20``, which
        low-rate stored streams cannot meet), samples.
    max_std_deg : float, keyword-only
        Ensembles whose sample std of dh is not below this are rejected, degrees (UHDAS 2).
    ens_despike_window : int, keyword-only
        Running-median window over the accepted ensembles for the ensemble-level despike,
        ensembles (odd; 5).
    ens_despike_tol_deg : float, keyword-only
        Ensembles whose dh differs from that running median by more than this are rejected,
        degrees (0.5). Catches ensemble-mean mismatches when the heading slews while attitude
        samples are missing.
    ens_max_turn_deg : float or None, keyword-only
        Ensemble-level input only: reject ensembles whose gyro heading turns by more than this
        within the ensemble (estimated as half the change between the neighbouring ensemble
        means), degrees (20; None disables). There the gyro mean over all pings and the
        attitude mean over the valid samples may cover different parts of the turn; the stream
        input computes dh per sample and needs no such screen.
    interp_max_hours : float, keyword-only
        Gaps up to this length are filled by linear interpolation in time, hours (1.0).
    interp_residual : bool, keyword-only
        If True (default), short gaps interpolate the residual ``dh − model`` and add the model
        back, so that what the model explains (Schuler oscillation, heading harmonics) is not
        smeared by the interpolation; with a constant model this is plain linear interpolation.
        False interpolates dh itself (UHDAS ``patch_hcorr``).
    model : {"auto", "none", or one of MODEL_NAMES}, keyword-only
        Gyro-error model for longer gaps and for the ends: "auto" picks among
        :data:`AUTO_MODELS` ("constant", "physics", "constant+periodic", "dynamics",
        "physics+periodic", "dynamics+periodic", all anchored at the gap edges) by holding out
        blocks of covered ensembles shaped like the gaps being filled (same span, same edges,
        the most similar turning), filling them as a gap is filled, and keeping the simplest
        candidate whose held-out mean square is within one standard error of the best
        (:mod:`~adcpkit.stages.heading.gap_cv`), its fill optionally combined with the others'
        (`model_average`); a name of :data:`MODEL_NAMES` forces it;
        "none" leaves those ensembles without a correction (dh NaN, source −1).
    anchor : bool or "auto", keyword-only
        Fill long gaps with the model plus the fit residuals at the gap edges interpolated
        linearly in time (True), with the model alone (False: "auto" then chooses among the
        plain :data:`MODEL_SETS`), or as the held-out blocks choose ("auto"). Source flag 2
        either way.
    model_average : {"hedge", "none", "stack", "inverse_ms", "one_se_set", "bootstrap"}, keyword-only
        ``model="auto"`` only: fill with a weighted mean of the candidates' fills, the weights
        from the same held-out blocks (:func:`~adcpkit.stages.heading.gap_cv.average_weights`;
        the weights are in ``model.weights``, dh_se is the mixture's, calibrated on its
        held-out errors). "none" (default): the one-SE choice alone; "hedge": half on the
        one-SE choice, half spread ∝ 1/held-out mean square over all candidates (the best rule
        by the worst case of the gap Monte Carlo); "stack": on the
        simplex, minimising the held-out mean square of the combined fill (stacked
        generalisation; overfits a few blocks); "inverse_ms": ∝ 1/held-out mean square;
        "one_se_set": the same over the candidates within one SE of the best; "bootstrap": how
        often each candidate is the best over a Bayesian bootstrap of the blocks
        (docs/validation.md, issue 18 §2).
    cv_block_hours : float, keyword-only
        Length of the held-out blocks when the cruise has no gap to shape them after, hours
        (24); shortened to a fifth of the covered span when that holds fewer than five.
    schuler_period_s : float, keyword-only
        Schuler period of the ``schuler`` regressor, s (5063 s = 84.4 min).
    schuler_damping_hours : float, keyword-only
        e-folding damping time of the ``schuler`` regressor of the :data:`MODEL_SETS`, hours
        (1.5).
    schuler_damping_grid_hours : tuple of float, keyword-only
        Damping times tried for the "physics" model, hours (:data:`SCHULER_DAMPING_GRID_HOURS`);
        the one with the least-squares best differenced fit is used.
    min_attitude_fraction : float, keyword-only
        Warn (:class:`~adcpkit.exceptions.CalibrationQualityWarning`) when fewer than this
        fraction of the ensembles have an attitude value, dimensionless.

    Returns
    -------
    HeadingCorrection
        Per-ensemble dh, source flag, std, sample count, uncertainty ``dh_se``
        (:func:`dh_uncertainty`), the model and the thresholds.

    Raises
    ------
    adcpkit.exceptions.InsufficientDataError
        If there is no accurate heading at all (no stream and ``heading_attitude`` absent or all
        NaN, or nothing passes QC): callers should fall back to a gyro-only calibration rather
        than invent a correction.
    ValueError
        For invalid options.

    Warns
    -----
    adcpkit.exceptions.CalibrationQualityWarning
        When acquisition-system zeros were found (treated as missing) or when the attitude
        covers less than `min_attitude_fraction` of the ensembles.
    """
    _check_options(source, model, anchor, min_valid_fraction, despike_window, ens_despike_window)
    if model_average not in AVERAGE_RULES:
        raise ValueError(f"model_average must be one of {list(AVERAGE_RULES)}; found {model_average!r}")
    attitude_qc = AttitudeQCOptions(qc=qc, mrms_max=mrms_max, brms_max=brms_max, acc_heading_max=acc_heading_max,
                                    despike_window=despike_window, despike_tol_deg=despike_tol_deg)
    acceptance = AcceptanceOptions(
        min_valid_fraction=min_valid_fraction, min_samples=min_samples, max_std_deg=max_std_deg,
        ens_despike_window=ens_despike_window, ens_despike_tol_deg=ens_despike_tol_deg,
        ens_max_turn_deg=ens_max_turn_deg)
    gap_model = GapModelOptions(
        model=model, anchor=anchor, cv_block_hours=cv_block_hours, schuler_period_s=schuler_period_s,
        schuler_damping_hours=schuler_damping_hours, schuler_damping_grid_hours=schuler_damping_grid_hours,
        model_average=model_average)
    thresholds = _thresholds(source, attitude_qc, acceptance, gap_model, interp_max_hours, interp_residual,
                             min_attitude_fraction)

    ens = despike_ensembles(ensemble_dh(cruise, source, attitude_qc, acceptance), acceptance)
    _check_coverage(ens, min_attitude_fraction)
    filled = fill_gaps(cruise, ens, gap_model, interp_max_hours=interp_max_hours,
                       interp_residual=interp_residual)
    att_se = attitude_se(ens.dh, ens.ok, ens.std, ens.n_samples, from_stream=ens.input == "stream",
                         noise=filled.attitude_noise)
    step_s = float(np.median(ens.length_s[ens.ok]))
    scale = heldout_scale(filled.cv, filled.chosen, ens.mid_time_s, ens.ok, filled.residual, filled.design,
                          filled.cov, filled.anchored, step_s=step_s)
    if filled.model is not None:
        filled = dataclasses.replace(filled, model=dataclasses.replace(filled.model, dh_se_scale=scale))
    dh_se = dh_uncertainty(ens.mid_time_s, filled.source, ens.ok, filled.residual, filled.design, filled.cov,
                           filled.anchored, att_se, step_s=step_s, fill_scale=scale,
                           scaled_source=filled.calibrated_source)
    return _result(cruise, ens, filled, dh_se, thresholds)


def _check_options(source, model, anchor, min_valid_fraction, despike_window, ens_despike_window) -> None:
    """ValueError for an invalid option of :func:`heading_correction`."""
    if source not in ("auto", "stream", "ensemble"):
        raise ValueError(f"source must be 'auto', 'stream' or 'ensemble'; found {source!r}")
    if model not in ("auto", "none", *MODEL_NAMES):
        raise ValueError(f"model must be 'auto', 'none' or one of {list(MODEL_NAMES)}; found {model!r}")
    if anchor not in ("auto", True, False):
        raise ValueError(f"anchor must be True, False or 'auto'; found {anchor!r}")
    if not 0.0 <= min_valid_fraction <= 1.0:
        raise ValueError(f"min_valid_fraction must be within [0, 1]; found {min_valid_fraction!r}")
    if int(despike_window) < 1 or int(ens_despike_window) < 1:
        raise ValueError("despike_window and ens_despike_window must be positive; found "
                         f"{despike_window!r} and {ens_despike_window!r}")


def _thresholds(source, qc: AttitudeQCOptions, acc: AcceptanceOptions, gm: GapModelOptions,
                interp_max_hours, interp_residual, min_attitude_fraction) -> dict:
    """Every threshold and option used, by keyword name (:attr:`HeadingCorrection.thresholds`)."""
    return dict(
        source=source, mrms_max=float(qc.mrms_max), brms_max=float(qc.brms_max),
        acc_heading_max=float(qc.acc_heading_max), despike_window=int(qc.despike_window),
        despike_tol_deg=float(qc.despike_tol_deg), min_valid_fraction=float(acc.min_valid_fraction),
        min_samples=int(acc.min_samples), max_std_deg=float(acc.max_std_deg),
        ens_despike_window=int(acc.ens_despike_window), ens_despike_tol_deg=float(acc.ens_despike_tol_deg),
        ens_max_turn_deg=float("nan") if acc.ens_max_turn_deg is None else float(acc.ens_max_turn_deg),
        interp_max_hours=float(interp_max_hours), interp_residual=bool(interp_residual),
        anchor=str(gm.anchor), model=gm.model, model_average=gm.model_average, cv_block_hours=float(gm.cv_block_hours),
        min_attitude_fraction=float(min_attitude_fraction),
        schuler_period_s=float(gm.schuler_period_s), schuler_damping_hours=float(gm.schuler_damping_hours),
        schuler_damping_grid_hours=" ".join(f"{float(d):g}" for d in gm.schuler_damping_grid_hours),
    )


def _check_coverage(ens: EnsembleDh, min_attitude_fraction) -> None:
    """Warn about acquisition zeros, raise without an accepted ensemble, warn on low coverage.

    Called only by :func:`heading_correction`: ``stacklevel=3`` points the warnings at its caller.
    """
    if ens.n_zero:
        warnings.warn(f"{ens.n_zero} attitude value(s) were exact zeros (accurate heading 0.0 or dh 0.0 "
                      "in a run), as acquisition systems write in gaps; treated as missing",
                      CalibrationQualityWarning, stacklevel=3)
    if not ens.ok.any():
        raise InsufficientDataError(
            "no accurate heading: no ensemble has an acceptable attitude dh after QC "
            f"(input {ens.input}, qc {ens.qc}); fall back to a "
            "gyro-only calibration")
    frac = ens.ok.mean()
    if frac < min_attitude_fraction:
        warnings.warn(f"attitude heading covers only {frac:.1%} of the ensembles (fewer than "
                      f"{min_attitude_fraction:.0%}); most of dh comes from gap filling",
                      CalibrationQualityWarning, stacklevel=3)


def _result(cruise: xr.Dataset, ens: EnsembleDh, filled: GapFill, dh_se, thresholds) -> HeadingCorrection:
    """The :class:`HeadingCorrection`: absolute dh and the per-ensemble fields with CF attributes."""
    ref = ens.ref
    rel, src, nacc = filled.dh, filled.source, ens.n_samples
    dh = wrap_deg(rel + ref)
    dh_measured = np.where(np.isfinite(ens.dh), wrap_deg(ens.dh + ref), np.nan)
    dh_model = wrap_deg(filled.prediction + ref)
    name = filled.model.name if filled.model is not None else "none"
    std = np.where(nacc > 0, ens.std, np.nan)
    yearbase = int(cruise.attrs.get("yearbase", 1970))
    coords = {"time": cruise["time"].values}
    dday = (cruise["dday"].values if "dday" in cruise.coords
            else dday_from_time(cruise["time"].values, yearbase))
    coords["dday"] = ("time", dday, {"units": "days",
                                     "long_name": "decimal day of ensemble end since yearbase-01-01 00:00 UTC"})

    def da(values, name, attrs):
        return xr.DataArray(values, dims=("time",), coords=coords, name=name, attrs=attrs)

    conv = ("dh = gyro - accurate heading, applied as counter-clockwise rotation e^{+i dh} "
            "(heading used = gyro - dh)")
    return HeadingCorrection(
        dh=da(dh, "dh", {"units": "degree", "long_name": "heading correction, gyro minus accurate heading",
                         "comment": conv}),
        source=da(src, "dh_source", {"units": "1", "long_name": "source of the heading correction",
                                     "flag_values": FLAG_VALUES, "flag_meanings": FLAG_MEANINGS}),
        dh_std=da(std, "dh_std", {"units": "degree",
                                  "long_name": "standard deviation of accepted per-sample dh in the ensemble"}),
        n_samples=da(nacc.astype(np.int32), "dh_n", {"units": "1",
                                                     "long_name": "accepted attitude samples in the ensemble"}),
        dh_measured=da(dh_measured, "dh_measured",
                       {"units": "degree", "long_name": "ensemble attitude dh before acceptance and gap filling"}),
        dh_model=da(dh_model, "dh_model", {"units": "degree",
                                           "long_name": f"gyro-error model prediction of dh ({name})"}),
        heading_mean=da(ens.heading, "heading", {"units": "degree", "standard_name": "platform_orientation",
                                             "long_name": "gyro heading, ensemble circular mean, clockwise from true north"}),
        heading_last=da(ens.heading_last, "heading_last",
                        {"units": "degree", "standard_name": "platform_orientation",
                         "long_name": "last gyro heading of the ensemble, clockwise from true north"}),
        model=filled.model,
        input=ens.input,
        qc=ens.qc,
        thresholds=thresholds,
        n_attitude=int(np.sum(src == SOURCE_ATTITUDE)),
        n_interpolated=int(np.sum(src == SOURCE_INTERPOLATED)),
        n_model=int(np.sum(src == SOURCE_MODEL)),
        n_none=int(np.sum(src == SOURCE_NONE)),
        qc_counts=ens.counts,
        yearbase=yearbase,
        dh_se=da(dh_se, "dh_se", {"units": "degree",
                                  "long_name": "standard uncertainty of the heading correction",
                                  "comment": "attitude: sampling error of the ensemble mean; "
                                             "interpolated/model: expected fill error (residual "
                                             "variogram across the gap + model coefficient covariance)"}),
    )
