"""The calibration chain as one sequence of steps.

:func:`adcpkit.chain.calibration.calibrate` runs these steps in memory, one after the other; each
notebook stage of :mod:`adcpkit.chain.workbench` runs the same step between reading and writing
the run folder. Every decision of the chain (is there an accurate heading, which clock offset the
bottom track gets, which water-track selection is the estimate and the check) is made here, once.

1. :func:`heading_step`: the heading correction dh (:mod:`adcpkit.stages.heading`), and
   :func:`corrected_cruise`, the cruise rotated by it;
2. :func:`transducer_offset_step`: the offset a ``transducer_offset`` option asks to apply to the
   fixes (given, or estimated and not too weak; :mod:`adcpkit.stages.offset`);
3. :func:`watertrack_step`: water track on the heading-corrected cruise and, when there is a
   heading correction, on the cruise without it (:mod:`adcpkit.stages.watertrack`);
4. :func:`clock_offset_step`: the GPS clock offset for the bottom-track fixes, from the
   water-track median dt when it is significant (pitfall 5);
5. :func:`bottomtrack_step`: bottom track with and without heading correction
   (:mod:`adcpkit.stages.bottomtrack`);
6. :func:`adcpkit.chain.final.final_values`: the combination into the final A and φ;
7. :func:`rotation_step`: the whole cruise rotated by ``A·e^{iφ}·e^{i·dh}``, with a history line;
8. :func:`check_step`: water track on the rotated cruise (A ≈ 1, φ ≈ 0).

A step that finds too little data returns None and the reason (``(value, error)``), and its
caller words the note: ``calibrate`` warns, a notebook stage writes it into the run folder.
"""

from __future__ import annotations

import warnings

import numpy as np
import xarray as xr

from adcpkit.chain._helpers import add_note
from adcpkit.chain.final import wt_estimate_record
from adcpkit.core.rotation import rotate
from adcpkit.core.schema import append_history
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.stages.bottomtrack import bottomtrack_calibration
from adcpkit.stages.heading import heading_correction
from adcpkit.stages.watertrack import watertrack_calibration

__all__ = ["attempt", "heading_step", "corrected_cruise", "transducer_offset_step", "watertrack_on",
           "watertrack_step", "clock_offset_step", "bt_clock_offset", "CLOCK_OFFSET_SIGNIFICANCE",
           "CLOCK_OFFSET_MIN_S", "has_bottom_track", "NO_BOTTOM_TRACK", "bottomtrack_step", "rotation_step",
           "check_step"]

#: Significance (in SEs of the water-track median dt) above which ``calibrate`` gives the
#: water-track clock offset to the bottom track (``bt_clock_offset="watertrack"``).
CLOCK_OFFSET_SIGNIFICANCE = 3.0
#: Smallest water-track clock offset given to the bottom track, s (with the significance test).
CLOCK_OFFSET_MIN_S = 5.0
#: Why a cruise without ``bt_u``/``bt_v`` has no bottom-track calibration.
NO_BOTTOM_TRACK = "the cruise has no bottom-track variables"


def attempt(func):
    """``(func(), None)``, or ``(None, the reason)`` when it raises
    :class:`~adcpkit.exceptions.InsufficientDataError` (any other error propagates)."""
    try:
        return func(), None
    except InsufficientDataError as err:
        return None, str(err)


# ---------------------------------------------------------------------------------------------
# 1-2. heading correction and transducer offset
# ---------------------------------------------------------------------------------------------

def heading_step(cruise: xr.Dataset, params: dict):
    """``(HeadingCorrection or None, reason or None)``: the heading correction with `params`
    (:func:`adcpkit.stages.heading.heading_correction`); None without an accurate heading."""
    return attempt(lambda: heading_correction(cruise, **params))


def corrected_cruise(cruise: xr.Dataset, hc) -> xr.Dataset:
    """The cruise rotated by the heading correction `hc` (the cruise itself when `hc` is None)."""
    return rotate(cruise, dh=hc) if hc is not None else cruise


def transducer_offset_step(spec, estimate):
    """The transducer offset a ``transducer_offset`` option asks to apply to the fixes.

    Parameters
    ----------
    spec : (float, float), "estimate" or dict
        ``(starboard_m, forward_m)`` in metres; ``"estimate"``, or a dict of options of
        :func:`adcpkit.stages.offset.transducer_offset` (which means "estimate").
    estimate : callable
        ``estimate(options) -> TransducerOffset``: the estimate on the caller's cruise.

    Returns
    -------
    offset : (float, float) or None
        Starboard and forward offset to apply, m; None when the estimate is "not significant"
        (the joint test of no offset) or "weak" (NaN, too few turns) and is not applied.
    record : dict
        What was decided: ``source`` ("given" or "estimated"), ``starboard_m``, ``forward_m``,
        and for an estimate its numbers (:meth:`TransducerOffset.scalars`) and ``applied``.
    """
    if isinstance(spec, (str, dict)):
        if isinstance(spec, str) and spec != "estimate":
            raise ValueError(f"transducer_offset must be (starboard_m, forward_m), 'estimate' or a dict of "
                             f"options; found {spec!r}")
        est = estimate(spec if isinstance(spec, dict) else {})
        record = {"source": "estimated", **est.scalars()}
        record["applied"] = bool(est.usable and est.strength not in ("weak", "not significant"))
        return ((est.starboard_m, est.forward_m) if record["applied"] else None), record
    try:
        dx, dy = (float(v) for v in spec)
    except (TypeError, ValueError):
        raise ValueError(f"transducer_offset must be (starboard_m, forward_m) in metres, 'estimate' or a "
                         f"dict of options; found {spec!r}") from None
    return (dx, dy), {"source": "given", "starboard_m": dx, "forward_m": dy}


# ---------------------------------------------------------------------------------------------
# 3-5. water track, clock offset, bottom track
# ---------------------------------------------------------------------------------------------

def watertrack_on(cruise: xr.Dataset, params: dict, updn=None):
    """Water track of `cruise` with `params`; with `updn` (event types), the subset of those
    events, selected before editing (:meth:`WaterTrackResult.subset`)."""
    res = watertrack_calibration(cruise, **params)
    return res.subset(updn=updn, warn=False) if updn is not None else res


def watertrack_step(corrected: xr.Dataset, raw: xr.Dataset, params: dict, *, heading_corrected: bool,
                    updn=None):
    """``(wt, wt_raw, reason)``: water track on the heading-corrected cruise and, when it worked
    and there is a heading correction, on the cruise without it (Table 4 row 3); the reason
    (else None) of the first that found too little data."""
    wt, err = attempt(lambda: watertrack_on(corrected, params, updn))
    wt_raw = None
    if wt is not None and heading_corrected:
        wt_raw, err = attempt(lambda: watertrack_on(raw, params, updn))
    return wt, wt_raw, err


def clock_offset_step(spec, bt_params: dict, notes: list, *, wt=None, cruise: xr.Dataset | None = None,
                      warn: bool = True) -> dict:
    """The GPS clock offset for the bottom-track fixes (:func:`bt_clock_offset`).

    With ``spec="watertrack"``, no `wt` and a `cruise` (the notebook stage 2, which runs before
    the water track of stage 3), the water track runs first with its defaults on `cruise`,
    quietly; its median dt then decides as in :func:`bt_clock_offset`.
    """
    if wt is None and cruise is not None and spec == "watertrack" and "fix_time_offset_s" not in bt_params:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CalibrationQualityWarning)
            wt, _ = attempt(lambda: watertrack_calibration(cruise))
    return bt_clock_offset(spec, bt_params, wt, notes, warn=warn)


def bt_clock_offset(spec, bt_params: dict, wt, notes: list, *, warn: bool = True) -> dict:
    """The fix-time offset for the bottom track (``bt_clock_offset=`` of
    :func:`adcpkit.chain.calibration.calibrate`); a note (a warning too unless ``warn=False``)
    when the water track's is applied.

    [DERIVED] The water-track ``dt`` of an event is the shift that best aligns the GPS and
    ADCP velocity jumps ("fix − PC", method notes §5.6); its median over the edited points is
    the GPS clock offset (pitfall 5). Its SE is ``1.2533·std/√N`` (median of N Gaussian
    points). It is applied when ``|dt| > CLOCK_OFFSET_SIGNIFICANCE·SE`` and ``|dt| ≥
    CLOCK_OFFSET_MIN_S``: a true offset of tens of seconds is ten SEs (a 30-s offset on the
    ``p10`` preset: −26 ± 2.5 and −30 ± 2.5 s on two seeds), while without one the median is
    noise, or a small systematic of the dt estimate itself (−1.8 ± 0.5 s on a 1.5-day ``modern``
    cruise without an offset), whose shift would only add scatter to the BT fits; below 5 s
    the along-track shift (30 m at 6 m/s) is under the SA-era fix noise and an order below the
    30-s case that biases the BT phase by 2–3 SE.
    """
    rec = {"fix_time_offset_s": 0.0, "applied": False, "source": "none",
           "dt_median_s": np.nan, "dt_se_s": np.nan, "n_points": 0}
    if "fix_time_offset_s" in bt_params:  # given to the bottom track stage: that wins
        v = float(bt_params["fix_time_offset_s"])
        rec.update(fix_time_offset_s=v, applied=v != 0.0, source="given (bottomtrack)")
        return rec
    if spec is None:
        return rec
    if not isinstance(spec, str):
        try:
            v = float(spec)
        except (TypeError, ValueError):
            raise ValueError(f"bt_clock_offset must be 'watertrack', a number of seconds or None; "
                             f"found {spec!r}") from None
        if not np.isfinite(v):
            raise ValueError(f"bt_clock_offset must be finite; found {spec!r}")
        rec.update(fix_time_offset_s=v, applied=v != 0.0, source="given")
        return rec
    if spec != "watertrack":
        raise ValueError(f"bt_clock_offset must be 'watertrack', a number of seconds or None; found {spec!r}")
    rec["source"] = "water track (not significant)"
    if wt is None or wt.n_used < 3:
        rec["source"] = "none (no water track with at least 3 points for the clock offset)"
        return rec
    dt = np.asarray(wt.edited["dt"].values, float)
    dt = dt[np.isfinite(dt)]
    if dt.size < 3:
        rec["source"] = "none (no water-track dt for the clock offset)"
        return rec
    med = float(np.median(dt))
    se = float(1.2533 * np.std(dt, ddof=1) / np.sqrt(dt.size))
    rec.update(dt_median_s=med, dt_se_s=se, n_points=int(dt.size))
    if abs(med) > CLOCK_OFFSET_SIGNIFICANCE * se and abs(med) >= CLOCK_OFFSET_MIN_S:
        rec.update(fix_time_offset_s=med, applied=True, source="water track")
        add_note(notes, f"GPS clock offset: the water-track median dt is {med:+.1f} +/- {se:.1f} s "
                        f"({dt.size} points); the bottom-track fixes are evaluated at the ensemble "
                        "times corrected by it (pitfall 5)", warn=warn)
    return rec


def has_bottom_track(cruise: xr.Dataset) -> bool:
    """True when the cruise has the bottom-track variables ``bt_u`` and ``bt_v``."""
    return "bt_u" in cruise and "bt_v" in cruise


def bottomtrack_step(corrected: xr.Dataset, raw: xr.Dataset, params: dict):
    """``(BottomTrackResult or None, reason or None)``: bottom track on the heading-corrected
    cruise, with the same fits on the cruise without heading correction (`raw`, Table 3's
    bracketed values); :data:`NO_BOTTOM_TRACK` when there are no bottom-track variables."""
    if not has_bottom_track(corrected):
        return None, NO_BOTTOM_TRACK
    return attempt(lambda: bottomtrack_calibration(corrected, unrotated=raw, **params))


# ---------------------------------------------------------------------------------------------
# 7-8. rotation and check
# ---------------------------------------------------------------------------------------------

def rotation_step(cruise: xr.Dataset, final, dh, *, by: str, clock: dict | None = None) -> xr.Dataset:
    """The cruise rotated by ``A·e^{iφ}·e^{i·dh}`` (non-destructively,
    :func:`adcpkit.core.rotation.rotate`), with the history line ``<by>: A = ..., phi = ... deg``
    (and the bottom-track clock offset when `clock` says one was applied).

    Parameters
    ----------
    cruise : xarray.Dataset
        The cruise without heading correction.
    final : FinalValues
        The final amplitude and phase (:func:`adcpkit.chain.final.final_values`).
    dh : HeadingCorrection, or an object with ``dh`` and ``source``, or None
        The heading correction.
    by : str, keyword-only
        Who rotated it (the start of the history line).
    clock : dict, keyword-only
        The clock-offset record of :func:`bt_clock_offset`.
    """
    rotated = rotate(cruise, amplitude=final.amplitude, phase_deg=final.phase_deg, dh=dh)
    text = f"{by}: A = {final.amplitude:.5f}, phi = {final.phase_deg:.4f} deg"
    if clock is not None and clock["applied"]:
        text += f"; bottom-track fixes at time + {clock['fix_time_offset_s']:.1f} s ({clock['source']})"
    return append_history(rotated, text)


def check_step(rotated: xr.Dataset, params: dict, *, heading_corrected: bool, updn=None):
    """``(record or None, reason or None)``: water track on the rotated cruise with the
    water-track parameters, as the selection of :func:`adcpkit.chain.final.wt_estimate_record`
    (its ``"result"`` is the :class:`WaterTrackResult`)."""
    return attempt(lambda: wt_estimate_record(watertrack_on(rotated, params, updn), heading_corrected))
