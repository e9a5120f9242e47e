"""The attitude stream: QC per device, acquisition zeros, the sample despike, per-sample dh.

``dh = wrap(h_gyro − h_accurate)`` per sample, before any averaging (pitfall 7). QC follows
UHDAS per device (Ashtech mrms/brms/reacquisition, POSMV heading accuracy/GAMS); the QC-passing
samples inside ensembles are despiked against their running median (pycurrents ``Hcorr``).
The assumptions (sample-to-ensemble assignment, acquisition zeros, NaN QC fields) are in the
design choices of :mod:`adcpkit.stages.heading`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from adcpkit.exceptions import InsufficientDataError
from adcpkit.stages.heading.angles import circular_mean_deg, wrap_deg

__all__ = [
    "AttitudeQCOptions",
    "AttitudeSamples",
    "has_stream",
    "choose_qc",
    "zero_runs",
    "dh_from_stream",
    "ensemble_of_samples",
    "attitude_samples",
]


@dataclass(frozen=True)
class AttitudeQCOptions:
    """Quality control and despike of the attitude samples (keywords of :func:`heading_correction`).

    Attributes
    ----------
    qc : {"auto", "ashtech", "posmv", "none"}
        Attitude QC; "auto" picks it from the QC fields present.
    mrms_max : float
        Ashtech phase-measurement rms above which a sample is masked, m (UHDAS 0.015).
    brms_max : float
        Ashtech baseline rms above which a sample is masked, m (UHDAS 0.2).
    acc_heading_max : float
        POSMV heading accuracy above which a sample is masked, degrees (UHDAS 0.02).
    despike_window : int
        Running-median window over the QC-passing samples, samples (pycurrents ``Hcorr`` 301).
    despike_tol_deg : float
        Samples with ``|dh − running median| >= despike_tol_deg`` are masked, degrees (1).
    """

    qc: str = "auto"
    mrms_max: float = 0.015
    brms_max: float = 0.2
    acc_heading_max: float = 0.02
    despike_window: int = 301
    despike_tol_deg: float = 1.0


@dataclass(frozen=True)
class AttitudeSamples:
    """The accepted attitude samples of a cruise, assigned to its ensembles.

    Attributes
    ----------
    qc : {"ashtech", "posmv", "none"}
        The QC applied.
    heading_last : numpy.ndarray
        Last gyro heading sample of each ensemble (the ensemble mean where there is none),
        degrees clockwise from north.
    counts : dict of str to int
        ``samples_in_ensembles``, ``samples_qc_rejected``, ``samples_zero`` and (when any
        sample passed QC) ``samples_despiked``.
    n_zero : int
        Acquisition zeros inside the ensembles, samples.
    ref : float
        Circular mean of the QC-passing dh, degrees (0 when none passed); `dh` is relative to it.
    time_s : numpy.ndarray or None
        Times of the accepted samples, s since 1970 (None when no sample passed QC).
    ensemble : numpy.ndarray of int or None
        Ensemble index of each accepted sample.
    dh : numpy.ndarray or None
        dh of each accepted sample relative to `ref`, wrapped, degrees.
    gyro_heading : numpy.ndarray or None
        Gyro heading of each accepted sample, degrees clockwise from north in [0, 360).
    interval_ns : float
        Median sampling interval of the stream, ns (inf for a single sample).
    """

    qc: str
    heading_last: np.ndarray
    counts: dict
    n_zero: int
    ref: float = 0.0
    time_s: np.ndarray | None = None
    ensemble: np.ndarray | None = None
    dh: np.ndarray | None = None
    gyro_heading: np.ndarray | None = None
    interval_ns: float = np.inf


def has_stream(cruise: xr.Dataset) -> bool:
    """Whether the cruise holds a non-empty attitude stream (accurate and gyro heading samples)."""
    return ("attitude_heading" in cruise and "attitude_gyro_heading" in cruise
            and cruise["attitude_heading"].size > 0)


def choose_qc(cruise: xr.Dataset, qc: str) -> str:
    """The attitude QC to apply: `qc` checked against the fields present, or picked for "auto".

    Raises
    ------
    ValueError
        For an unknown `qc`.
    adcpkit.exceptions.InsufficientDataError
        If the QC fields that `qc` needs are missing.
    """
    if qc != "auto":
        needed = {"ashtech": ("attitude_mrms", "attitude_brms"),
                  "posmv": ("attitude_acc_heading",), "none": ()}
        if qc not in needed:
            raise ValueError(f"qc must be 'auto', 'ashtech', 'posmv' or 'none'; found {qc!r}")
        missing = [v for v in needed[qc] if v not in cruise]
        if missing:
            raise InsufficientDataError(
                f"qc={qc!r} needs the attitude QC variable(s) {missing}, which the cruise lacks; "
                "use qc='auto' or qc='none'")
        return qc
    if "attitude_mrms" in cruise or "attitude_brms" in cruise:
        return "ashtech"
    if "attitude_acc_heading" in cruise or "attitude_gams" in cruise:
        return "posmv"
    return "none"


def zero_runs(x: np.ndarray) -> np.ndarray:
    """Mask of exact zeros that belong to a run of two or more consecutive zeros."""
    z = x == 0.0
    prev = np.r_[False, z[:-1]]
    nxt = np.r_[z[1:], False]
    return z & (prev | nxt)


def dh_from_stream(cruise: xr.Dataset, qc: str, options: AttitudeQCOptions):
    """Per-sample times (ns), wrapped dh, gyro heading, validity masks and counts.

    Returns ``(t_ns, dh_deg, gyro_heading_deg, valid, finite, zeros, bad_qc)``: `valid` is
    finite, not an acquisition zero and not rejected by the `qc` fields (limits in `options`).
    """
    ts = cruise["attitude_time"].values.astype("datetime64[ns]").astype(np.int64)
    acc = cruise["attitude_heading"].values.astype(np.float64)
    gyr = cruise["attitude_gyro_heading"].values.astype(np.float64)
    dh = wrap_deg(gyr - acc)
    finite = np.isfinite(dh)
    zeros = finite & ((acc == 0.0) | zero_runs(np.where(finite, dh, np.nan)))
    bad_qc = np.zeros(ts.size, bool)
    if qc == "ashtech":
        for name, lim in (("attitude_mrms", options.mrms_max), ("attitude_brms", options.brms_max)):
            if name in cruise:
                bad_qc |= cruise[name].values.astype(float) > lim
        if "attitude_reacq" in cruise:
            r = cruise["attitude_reacq"].values.astype(float)
            bad_qc |= np.isfinite(r) & (r != 0)
    elif qc == "posmv":
        if "attitude_acc_heading" in cruise:
            bad_qc |= cruise["attitude_acc_heading"].values.astype(float) > options.acc_heading_max
        if "attitude_gams" in cruise:
            bad_qc |= cruise["attitude_gams"].values.astype(float) < 0.5
    valid = finite & ~zeros & ~bad_qc
    return ts, dh, gyr, valid, finite, zeros, bad_qc


def ensemble_of_samples(ts, t_start, t_end):
    """Ensemble index of each sample (−1 outside every ensemble).

    [ASSUMPTION] A sample at time t belongs to ensemble k when ``t_start[k] < t <= t_end[k]``
    (the ensemble interval, time stamped at its end; pitfall 5). Times in one unit (ns).
    """
    k = np.searchsorted(t_end, ts, side="left")
    kc = np.minimum(k, t_end.size - 1)
    inside = (k < t_end.size) & (ts > t_start[kc])
    return np.where(inside, kc, -1)


def attitude_samples(cruise: xr.Dataset, t_start, t_end, heading,
                     options: AttitudeQCOptions) -> AttitudeSamples:
    """The QC-passing, despiked attitude samples inside the ensembles of `cruise`.

    Parameters
    ----------
    cruise : xarray.Dataset
        Cruise with the attitude stream on ``attitude_time`` (:func:`has_stream`).
    t_start, t_end : numpy.ndarray of int64
        Ensemble bounds, ns since 1970.
    heading : numpy.ndarray
        Ensemble gyro heading, degrees clockwise from north (for ensembles without a sample).
    options : AttitudeQCOptions
        QC limits and the despike window and tolerance.

    Returns
    -------
    AttitudeSamples
    """
    qc = choose_qc(cruise, options.qc)
    ts, dh_s, gyr, valid, finite, zeros, bad_qc = dh_from_stream(cruise, qc, options)
    k = ensemble_of_samples(ts, t_start, t_end)
    inside = k >= 0
    n_zero = int(np.sum(zeros & inside))
    # last gyro sample of each ensemble
    last = np.searchsorted(ts, t_end, side="right") - 1
    has_last = (last >= 0) & (ts[np.maximum(last, 0)] > t_start) & np.isfinite(gyr[np.maximum(last, 0)])
    heading_last = np.where(has_last, gyr[np.maximum(last, 0)] % 360.0, heading)
    sel = valid & inside
    counts = dict(samples_in_ensembles=int(inside.sum()),
                  samples_qc_rejected=int((bad_qc & finite & inside).sum()),
                  samples_zero=n_zero)
    if not sel.any():
        return AttitudeSamples(qc=qc, heading_last=heading_last, counts=counts, n_zero=n_zero)
    ref = circular_mean_deg(dh_s[sel])
    d = wrap_deg(dh_s[sel] - ref)
    # running-median despike over the QC-passing samples
    from scipy.ndimage import median_filter  # (imported here: seconds at import, issue 19)
    med = median_filter(d, size=int(options.despike_window), mode="nearest")
    spike = np.abs(d - med) >= options.despike_tol_deg
    counts["samples_despiked"] = int(spike.sum())
    return AttitudeSamples(
        qc=qc, heading_last=heading_last, counts=counts, n_zero=n_zero, ref=ref,
        time_s=ts[sel][~spike] / 1e9, ensemble=k[sel][~spike], dh=d[~spike],
        gyro_heading=gyr[sel][~spike] % 360.0,
        interval_ns=float(np.median(np.diff(ts))) if ts.size > 1 else np.inf)
