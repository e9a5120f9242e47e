"""Per-ensemble dh and its acceptance, from the attitude stream or the ensemble means.

Statistics relative to the cruise circular mean of dh; acceptance after UHDAS
``Pingavg.ens_hcorr_hbin``, relaxed for low-rate streams; the ensemble-level despike
(:func:`despike_ensembles`) in place of the UHDAS persistence tests. The reasons are in the
design choices of :mod:`adcpkit.stages.heading`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import xarray as xr

from adcpkit.exceptions import InsufficientDataError
from adcpkit.stages.heading.angles import circular_mean_deg, wrap_deg
from adcpkit.stages.heading.attitude import AttitudeQCOptions, AttitudeSamples, attitude_samples, has_stream, zero_runs

__all__ = ["AcceptanceOptions", "EnsembleDh", "ensemble_dh", "despike_ensembles"]


@dataclass(frozen=True)
class AcceptanceOptions:
    """Acceptance of an ensemble's attitude dh (keywords of :func:`heading_correction`).

    Attributes
    ----------
    min_valid_fraction : float
        An ensemble needs at least this fraction of its expected samples (ensemble length ×
        stream rate) accepted, dimensionless (0.5; UHDAS uses 0.2).
    min_samples : int
        Absolute minimum of accepted samples per ensemble, samples (2).
    max_std_deg : float
        Ensembles whose sample std of dh is not below this are rejected, degrees (UHDAS 2).
    ens_despike_window : int
        Running-median window over the accepted ensembles for the ensemble-level despike,
        ensembles (odd; 5).
    ens_despike_tol_deg : float
        Ensembles whose dh differs from that running median by more than this are rejected,
        degrees (0.5).
    ens_max_turn_deg : float or None
        Ensemble-level input only: reject ensembles whose gyro heading turns by more than this
        within the ensemble, degrees (20; None disables).
    """

    min_valid_fraction: float = 0.5
    min_samples: int = 2
    max_std_deg: float = 2.0
    ens_despike_window: int = 5
    ens_despike_tol_deg: float = 0.5
    ens_max_turn_deg: float | None = 20.0


@dataclass(frozen=True)
class EnsembleDh:
    """Per-ensemble attitude dh of a cruise, before gap filling.

    Attributes
    ----------
    t_start, t_end : numpy.ndarray of int64
        Ensemble bounds, ns since 1970.
    heading : numpy.ndarray
        Gyro heading, ensemble circular mean, degrees clockwise from north in [0, 360).
    dh : numpy.ndarray
        The ensemble's own dh relative to `ref`, degrees (NaN where no valid sample).
    ok : numpy.ndarray of bool
        Ensembles whose dh is accepted.
    std : numpy.ndarray
        Std (ddof 0) of the accepted per-sample dh, degrees (NaN for the ensemble-level input).
    n_samples : numpy.ndarray of int64
        Accepted samples per ensemble (0 for the ensemble-level input).
    heading_last : numpy.ndarray
        Last gyro heading sample of the ensemble (the mean where there is none), degrees
        clockwise from north.
    ref : float
        Cruise circular mean of dh, degrees; absolute dh is ``wrap(dh + ref)``.
    input : {"stream", "ensemble"}
        Where dh came from.
    qc : {"ashtech", "posmv", "none"}
        The attitude QC applied.
    counts : dict of str to int
        Sample and ensemble bookkeeping (:attr:`HeadingCorrection.qc_counts`).
    n_zero : int
        Acquisition zeros found (samples or ensembles), treated as missing.
    samples : AttitudeSamples or None
        The accepted stream samples (None for the ensemble-level input).
    """

    t_start: np.ndarray
    t_end: np.ndarray
    heading: np.ndarray
    dh: np.ndarray
    ok: np.ndarray
    std: np.ndarray
    n_samples: np.ndarray
    heading_last: np.ndarray
    ref: float
    input: str
    qc: str
    counts: dict
    n_zero: int
    samples: AttitudeSamples | None = None

    @property
    def mid_time_s(self) -> np.ndarray:
        """Ensemble mid times, s since 1970."""
        return 0.5 * (self.t_start + self.t_end) / 1e9

    @property
    def length_s(self) -> np.ndarray:
        """Ensemble lengths, s."""
        return (self.t_end - self.t_start) / 1e9


def ensemble_dh(cruise: xr.Dataset, source: str, qc: AttitudeQCOptions,
                acceptance: AcceptanceOptions) -> EnsembleDh:
    """Per-ensemble dh from the stream (preferred by ``source="auto"``) or the ensemble means.

    With ``source="auto"`` a stream of which no ensemble is accepted falls back to the
    ensemble means when the cruise has them (keeping the stream's sample counts).

    Parameters
    ----------
    cruise : xarray.Dataset
        Cruise with ``time``, ``time_start``, ``heading`` (degrees clockwise from north) and the
        attitude stream and/or ``heading_attitude``.
    source : {"auto", "stream", "ensemble"}
        The input to use.
    qc : AttitudeQCOptions
        Sample QC and despike (stream input).
    acceptance : AcceptanceOptions
        Ensemble acceptance (``ens_max_turn_deg`` for the ensemble-level input).

    Returns
    -------
    EnsembleDh
        Before the ensemble despike (:func:`despike_ensembles`).

    Raises
    ------
    adcpkit.exceptions.InsufficientDataError
        If the requested input, or any accurate heading at all, is missing.
    """
    t_end = cruise["time"].values.astype("datetime64[ns]").astype(np.int64)
    t_start = cruise["time_start"].values.astype("datetime64[ns]").astype(np.int64)
    heading = cruise["heading"].values.astype(np.float64) % 360.0
    have_stream = has_stream(cruise)
    have_ens = "heading_attitude" in cruise and bool(np.isfinite(cruise["heading_attitude"].values).any())
    if source == "stream" and not have_stream:
        raise InsufficientDataError("no accurate heading: source='stream' but the cruise has no "
                                    "attitude stream (attitude_heading, attitude_gyro_heading); "
                                    "use source='auto' or fall back to a gyro-only calibration")
    if source == "ensemble" and not have_ens:
        raise InsufficientDataError("no accurate heading: source='ensemble' but heading_attitude is "
                                    "absent or all NaN; fall back to a gyro-only calibration")
    if not have_stream and not have_ens:
        raise InsufficientDataError(
            "no accurate heading at all: the cruise has no attitude stream and heading_attitude "
            "is absent or all NaN; fall back to a gyro-only calibration (do not invent a "
            "heading correction)")
    counts: dict[str, int] = {}
    if have_stream and source in ("auto", "stream"):
        ens = _dh_from_samples(attitude_samples(cruise, t_start, t_end, heading, qc),
                               t_start, t_end, heading, acceptance)
        if ens.ok.any() or source != "auto" or not have_ens:
            return ens
        counts = ens.counts  # nothing usable in the stream: fall back to the ensemble means
    return _dh_from_means(cruise, t_start, t_end, heading, acceptance.ens_max_turn_deg, counts)


def _dh_from_samples(samples: AttitudeSamples, t_start, t_end, heading,
                     acceptance: AcceptanceOptions) -> EnsembleDh:
    """Ensemble means, std and acceptance of the accepted stream samples."""
    n_ens = t_end.size
    dh = np.full(n_ens, np.nan)
    ok = np.zeros(n_ens, bool)
    std = np.full(n_ens, np.nan)
    n = np.zeros(n_ens, np.int64)
    counts = dict(samples.counts)
    if samples.ensemble is not None:
        kk, d = samples.ensemble, samples.dh
        n = np.bincount(kk, minlength=n_ens)
        s1 = np.bincount(kk, weights=d, minlength=n_ens)
        with np.errstate(invalid="ignore", divide="ignore"):
            dh = s1 / n
            s2 = np.bincount(kk, weights=(d - dh[kk]) ** 2, minlength=n_ens)
            std = np.sqrt(s2 / n)
        expected = (t_end - t_start) / samples.interval_ns
        need = np.maximum(np.ceil(acceptance.min_valid_fraction * expected - 1e-9),
                          max(int(acceptance.min_samples), 1))
        enough = n >= need
        steady = std < acceptance.max_std_deg
        ok = (n > 0) & enough & steady
        counts.update(ensembles_with_samples=int((n > 0).sum()),
                      ensembles_too_few=int(((n > 0) & ~enough).sum()),
                      ensembles_std=int(((n > 0) & enough & ~steady).sum()))
    keep = samples if samples.ensemble is not None and samples.ensemble.size else None
    return EnsembleDh(t_start=t_start, t_end=t_end, heading=heading, dh=dh, ok=ok, std=std,
                      n_samples=n, heading_last=samples.heading_last, ref=samples.ref,
                      input="stream", qc=samples.qc, counts=counts, n_zero=samples.n_zero,
                      samples=keep)


def _dh_from_means(cruise: xr.Dataset, t_start, t_end, heading, ens_max_turn_deg,
                   counts: dict) -> EnsembleDh:
    """dh = heading − heading_attitude of the ensemble means, zeros and turns rejected."""
    n_ens = t_end.size
    counts = dict(counts)
    ha = cruise["heading_attitude"].values.astype(np.float64)
    zero_ha = ha == 0.0
    dh_e = wrap_deg(heading - ha)
    zero_dh = zero_runs(np.where(np.isfinite(dh_e), dh_e, np.nan))
    miss = zero_ha | zero_dh
    n_zero = int(miss.sum())
    counts.update(ensembles_zero=n_zero)
    dh_e[miss] = np.nan
    okk = np.isfinite(dh_e)
    ref = circular_mean_deg(dh_e[okk]) if okk.any() else 0.0
    dh = wrap_deg(dh_e - ref)
    ok = okk.copy()
    # heading change across the ensemble, from the neighbouring ensemble means: where the
    # ship turns, the gyro mean (all pings) and the attitude mean (valid samples only)
    # average over different parts of the turn
    if ens_max_turn_deg is not None and n_ens >= 2:
        hp = np.r_[heading[0], heading[:-1]]
        hn = np.r_[heading[1:], heading[-1]]
        span = np.r_[1.0, np.full(max(n_ens - 2, 0), 2.0), 1.0][:n_ens]
        turn = np.abs(wrap_deg(hn - hp)) / span
        turning = ok & (turn > ens_max_turn_deg)
        ok &= ~turning
        counts["ensembles_turning"] = int(turning.sum())
    return EnsembleDh(t_start=t_start, t_end=t_end, heading=heading, dh=dh, ok=ok,
                      std=np.full(n_ens, np.nan), n_samples=np.zeros(n_ens, np.int64),
                      heading_last=heading.copy(), ref=ref, input="ensemble", qc="none",
                      counts=counts, n_zero=n_zero)


def despike_ensembles(ens: EnsembleDh, acceptance: AcceptanceOptions) -> EnsembleDh:
    """Reject accepted ensembles whose dh departs from the running median of their neighbours.

    The median runs over the accepted ensembles only (``ens_despike_window`` of them); those
    differing from it by more than ``ens_despike_tol_deg`` are rejected. It catches
    ensemble-mean mismatches when the heading slews while attitude samples are missing. The
    count goes to ``counts["ensembles_despiked"]``.
    """
    ok = ens.ok.copy()
    n_spike = 0
    if ok.sum() >= 3 and acceptance.ens_despike_window > 1:
        idx_ok = np.flatnonzero(ok)
        m = ens.dh[idx_ok]
        from scipy.ndimage import median_filter  # (imported here, not at import: issue 19)
        med = median_filter(m, size=int(acceptance.ens_despike_window), mode="nearest")
        spike = np.abs(m - med) > acceptance.ens_despike_tol_deg
        ok[idx_ok[spike]] = False
        n_spike = int(spike.sum())
    return dataclasses.replace(ens, ok=ok, counts={**ens.counts, "ensembles_despiked": n_spike})
