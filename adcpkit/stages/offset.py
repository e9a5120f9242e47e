"""Transducer position relative to the GPS antenna (method notes §7, pitfall 17).

On most ships the ADCP sits tens of metres from the GPS antenna. In a turn the antenna's
velocity is not the transducer's (``ω × r``), which biases the water-track points whose
before/after sets contain heading changes and the bottom-track fits that include turns.

Entry points
------------
- :func:`transducer_offset`: the starboard and forward offset (m) of the transducer relative to
  the antenna, with standard errors, the CODAS "signal", the number of turns used and a
  ``summary()`` (:class:`TransducerOffset`).
- :func:`apply_transducer_offset`: a new cruise whose fixes are moved from the antenna to the
  transducer (``P_xducer = P_antenna + (dx + i·dy)·e^{−i·h}``).
- :func:`heading_at`: the (heading-corrected) heading at arbitrary times, degrees clockwise from
  north: from the gyro samples of the attitude stream where there are some, else interpolated
  (circularly) between ensemble means.

Model (complex east + i·north, per ensemble k of ~5 min, ``grid: ensemble``)
----------------------------------------------------------------------------
``V_k`` is the antenna's velocity over ground from the fixes over the ensemble interval,
``U_R,k = −S_k`` the ship velocity relative to the reference layer (heading-corrected), and
``g_k = (e^{−i·h(t_k)} − e^{−i·h(t_start,k)}) / T_k`` the rate of change of the unit lever arm.
The transducer moves at ``V_k + r·g_k`` with ``r = dx + i·dy`` (starboard, forward), and the
ADCP sees ``A·e^{iφ}·U_R,k = V_k + r·g_k − U_ocean,k``, so::

    V_k = z·U_R,k − r·g_k + U_ocean,k + noise,        z = A·e^{iφ}

The ocean is removed by differencing consecutive ensembles ``ndiff`` times (only across
contiguous ensembles, spacing ≤ ``dtmax``).

- ``method="joint"`` (default, adcpkit): z and r are fitted together (four real unknowns), by
  iteratively reweighted least squares with Huber weights (``huber_k`` times a MAD scale), so
  a few ensembles with a real current change (fronts, eddies) do not pull the fit. Station
  arrivals and departures fix z; turns and the heading slews on station fix r.
- ``method="codas"``: pycurrents ``navcalc.xducer_offset``: z fixed at 1 (the raw absolute
  reference-layer velocity ``V + S``), plain least squares, no SE in CODAS (adcpkit adds the
  same HAC SE). With a scale error or misalignment the term ``(z − 1)·D(U_R)`` is left in the
  residual and, because ``U_R`` turns with the ship, it leaks into r in turns made under way.

Standard errors are heteroscedasticity- and autocorrelation-consistent (Newey–West, Bartlett
weights, ``ndiff + 2`` lags): differencing makes the residuals MA(ndiff) even for white noise.
``benchmarks/mc_offset.py`` is the Monte Carlo behind the default (bias, scatter and z-scores
of both methods and of ``ndiff`` 1 and 2).

Signal, significance and strength
---------------------------------
``signal`` is the CODAS number ``Σ|D(g)|²·median(T)²`` (dimensionless; it grows with the number
and size of heading changes). CODAS's thresholds (< 1000 weak, > 4000 strong) belong to its
own time grid and are not reused, and neither is a judgement on the SE alone: an offset of
1.5 ± 1.6 m is not evidence of an offset, however small its SE. The estimate is judged by its
significance: each component's ``z = offset/SE``, and the joint Wald test of "no offset",
``χ² = r·C⁻¹·r`` (r the two offsets, C their HAC covariance). The information on r comes
from the turns alone (the lever regressor is zero on a straight course), so C is estimated
from about ``n_turns`` independent pieces, and with a handful of turns χ² has a much heavier
tail than χ²₂ (a 1-day cruise with 3-8 turns and no offset gave 12 % "significant" at
alpha = 0.01 against χ²₂). The test therefore takes Hotelling's small-sample form with
``m = n_turns``: ``F = χ²·(m − 1)/(2m)`` on (2, m − 1) degrees of freedom, the p-value
``F.sf``; it tends to χ²₂ (``p = exp(−χ²/2)``) with many turns. ``strength`` is

- "significant": the joint test rejects "no offset" at ``alpha`` (default 0.01);
- "not significant": it does not; the numbers are kept in the result but belong to no
  acquisition setting (:func:`adcpkit.stages.combine.acquisition_with_offset`);
- "weak": fewer than ``min_turns`` turns in the data used; the offsets are NaN, not a number.

A turn is a run of consecutive used ensembles whose heading changes by more than 5° each and
by more than ``turn_min_deg`` in all. ``benchmarks/mc_offset_significance.py`` measures the
test's false-alarm rate on cruises without an offset and its power with one.

Limits: the offset is horizontal and constant; heave, pitch and roll lever effects are not
modelled. Without an attitude stream the heading at the ensemble ends is interpolated between
ensemble means, which smooths turns shorter than an ensemble and biases r towards zero.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import xarray as xr

from adcpkit.core.averaging import average_ensembles
from adcpkit.core.navigation import interpolation_gaps, ship_velocity_from_fixes, translated_positions
from adcpkit.core.reflayer import reference_layer
from adcpkit.core.schema import CONVENTIONS, append_history
from adcpkit.core.timeutil import ns_from_time
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError

__all__ = ["TransducerOffset", "transducer_offset", "apply_transducer_offset", "heading_at",
           "OFFSET_ALPHA", "STRENGTHS", "offset_significance"]

#: Default significance of the joint test of "no offset" (module docstring).
OFFSET_ALPHA = 0.01
#: The strength classes of an estimate (module docstring).
STRENGTHS = ("significant", "not significant", "weak")


def offset_significance(starboard_m: float, forward_m: float, starboard_se_m: float,
                        forward_se_m: float, correlation: float, n_turns: int | None = None) -> tuple[float, float]:
    """The joint Wald test of "no offset": ``(χ², p)``.

    Parameters
    ----------
    starboard_m, forward_m : float
        The offsets, m.
    starboard_se_m, forward_se_m : float
        Their standard errors, m.
    correlation : float
        The correlation of the two estimates (NaN taken as 0).
    n_turns : int, optional
        Turns the estimate rests on: the covariance is known from about that many independent
        pieces, and the p-value is Hotelling's ``F.sf(χ²·(m − 1)/(2m), 2, m − 1)`` with
        ``m = n_turns`` (module docstring); None: χ²₂, ``exp(−χ²/2)`` (the limit of many turns).

    Returns
    -------
    chi2 : float
        ``r·C⁻¹·r`` (dimensionless); NaN when an input is not finite or an SE is not positive.
    p_value : float
        The probability of a χ² at least as large without an offset; NaN with fewer than 2
        turns.

    Examples
    --------
    >>> chi2, p = offset_significance(1.5, 2.6, 1.6, 1.4, 0.0)
    >>> round(chi2, 2), round(p, 3)
    (4.33, 0.115)
    >>> round(offset_significance(1.5, 2.6, 1.6, 1.4, 0.0, n_turns=5)[1], 3)
    0.287
    """
    r = np.array([starboard_m, forward_m], float)
    se = np.array([starboard_se_m, forward_se_m], float)
    rho = float(correlation) if np.isfinite(correlation) else 0.0
    if not (np.isfinite(r).all() and np.isfinite(se).all() and (se > 0).all() and abs(rho) < 1):
        return float("nan"), float("nan")
    cov = np.array([[se[0] ** 2, rho * se[0] * se[1]], [rho * se[0] * se[1], se[1] ** 2]])
    chi2 = float(r @ np.linalg.solve(cov, r))
    if n_turns is None:
        return chi2, float(np.exp(-0.5 * chi2))
    m = int(n_turns)
    if m < 2:
        return chi2, float("nan")
    from scipy.special import fdtrc  # scipy.stats.f.sf's own function: no scipy.stats import (~1 s)

    return chi2, float(fdtrc(2, m - 1, chi2 * (m - 1) / (2.0 * m)))


def _dh_values(cruise: xr.Dataset, heading_correction) -> np.ndarray:
    if heading_correction is None:
        if "heading_correction" in cruise:  # an already corrected (rotated) cruise
            return np.nan_to_num(cruise["heading_correction"].values.astype(float))
        return np.zeros(cruise.sizes["time"])
    dh = getattr(heading_correction, "dh", heading_correction)
    dh = np.asarray(getattr(dh, "values", dh), dtype=float)
    if dh.shape != (cruise.sizes["time"],):
        raise ValueError(f"the heading correction has {dh.shape} values; the cruise has "
                         f"{cruise.sizes['time']} ensembles")
    return np.nan_to_num(dh)


def heading_at(cruise: xr.Dataset, times, *, heading_correction=None,
               max_stream_gap_s: float = 60.0) -> np.ndarray:
    """Heading-corrected heading at `times`, degrees clockwise from north (in [0, 360)).

    Gyro samples of the attitude stream (``attitude_gyro_heading`` on ``attitude_time``) are
    interpolated circularly where they are no more than `max_stream_gap_s` apart; elsewhere the
    ensemble-mean ``heading`` is interpolated circularly between ensemble mid-times. The
    correction ``dh`` (gyro − accurate, degrees), interpolated from the ensemble mid-times, is
    subtracted (heading used = gyro − dh).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md).
    times : array of datetime64
        Times, UTC.
    heading_correction : HeadingCorrection, DataArray or array, keyword-only
        dh per ensemble, degrees (default: the cruise's accumulated ``heading_correction`` if it
        has one, else none).
    max_stream_gap_s : float, keyword-only
        Longest interval between stream samples to interpolate across, s (default 60).
    """
    tq = ns_from_time(times)
    t_end = ns_from_time(cruise["time"].values)
    t_mid = (t_end + ns_from_time(cruise["time_start"].values)) // 2
    dh = _dh_values(cruise, heading_correction)
    z_ens = np.exp(1j * np.deg2rad(cruise["heading"].values.astype(float)))
    ok = np.isfinite(z_ens)
    z = np.interp(tq, t_mid[ok], z_ens[ok].real) + 1j * np.interp(tq, t_mid[ok], z_ens[ok].imag)
    if "attitude_gyro_heading" in cruise and cruise.sizes.get("attitude_time", 0) >= 2:
        ta = ns_from_time(cruise["attitude_time"].values)
        za = np.exp(1j * np.deg2rad(cruise["attitude_gyro_heading"].values.astype(float)))
        good = np.isfinite(za)
        ta, za = ta[good], za[good]
        if ta.size >= 2:
            zs = np.interp(tq, ta, za.real) + 1j * np.interp(tq, ta, za.imag)
            use = ~interpolation_gaps(tq, ta, max_stream_gap_s, outside_s=1.0)
            z = np.where(use, zs, z)
    h = np.rad2deg(np.angle(z)) - np.interp(tq, t_mid, dh)
    return np.mod(h, 360.0)


def apply_transducer_offset(cruise: xr.Dataset, starboard_m: float, forward_m: float, *,
                            heading_correction=None) -> xr.Dataset:
    """Move the fixes from the GPS antenna to the transducer; return a new cruise.

    ``P_xducer = P_antenna + (dx + i·dy)·e^{−i·h}`` (method notes §7: ``E = dx cos h + dy sin h``,
    ``N = −dx sin h + dy cos h``), with h from :func:`heading_at` at each position's own time:
    ensemble ends (``lon``, ``lat``), starts (``lon_start``, ``lat_start``) and high-rate fixes
    (``fix_lon``, ``fix_lat``).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset; not modified.
    starboard_m, forward_m : float
        Transducer position relative to the GPS antenna, m (starboard, forward).
    heading_correction : HeadingCorrection, DataArray or array, keyword-only
        dh per ensemble, degrees (see :func:`heading_at`).

    Returns
    -------
    xarray.Dataset
        The translated cruise; attrs ``transducer_offset_starboard_m`` and
        ``transducer_offset_forward_m`` accumulate the offsets applied; a history line.
    """
    dx, dy = float(starboard_m), float(forward_m)
    if not (np.isfinite(dx) and np.isfinite(dy)):
        raise ValueError(f"the transducer offset must be finite metres; found ({starboard_m!r}, "
                         f"{forward_m!r}) (a weak-signal estimate is NaN: give the offset, or none)")
    out = cruise.copy()
    moved = translated_positions(
        cruise, dx, dy,
        lambda t: np.deg2rad(heading_at(cruise, t, heading_correction=heading_correction)))
    for (lon_name, lat_name), (lon, lat) in moved.items():
        out[lon_name] = cruise[lon_name].copy(data=lon)
        out[lat_name] = cruise[lat_name].copy(data=lat)
        out[lon_name].encoding = {}
        out[lat_name].encoding = {}
    out.attrs = dict(cruise.attrs)
    out.attrs["transducer_offset_starboard_m"] = float(cruise.attrs.get("transducer_offset_starboard_m", 0.0)) + dx
    out.attrs["transducer_offset_forward_m"] = float(cruise.attrs.get("transducer_offset_forward_m", 0.0)) + dy
    return append_history(out, f"adcpkit.stages.offset.apply_transducer_offset(starboard_m={dx:.3f}, "
                               f"forward_m={dy:.3f})")


@dataclass(frozen=True)
class TransducerOffset:
    """Transducer position relative to the GPS antenna (result of :func:`transducer_offset`).

    Attributes
    ----------
    starboard_m, forward_m : float
        Offset of the transducer from the antenna, m (starboard, forward); NaN with a weak
        signal (fewer than ``min_turns`` turns).
    starboard_se_m, forward_se_m : float
        Their standard errors (HAC, module docstring), m.
    correlation : float
        Correlation of the two estimates.
    amplitude, phase_deg : float
        The scale factor and misalignment (degrees counter-clockwise) fitted jointly
        (``method="joint"``; 1 and 0 for ``"codas"``).
    signal : float
        CODAS ``Σ|D(g)|²·median(T)²`` (dimensionless).
    strength : {"significant", "not significant", "weak"}
        By the joint test of "no offset" (module docstring).
    n_turns : int
        Turns in the data used.
    n_used, n_total : int
        Differenced samples in the fit, and ensembles (after averaging).
    method : str
        "joint" or "codas".
    chi2, p_value : float
        The joint Wald test of "no offset" and its small-sample p-value for ``n_turns`` turns
        (:func:`offset_significance`); NaN when weak.
    alpha : float
        Its significance level.
    thresholds : dict
        Every option used.
    residuals : xarray.Dataset
        Per differenced sample: time, residual east/north (m/s), weight, lever regressor.
    """

    starboard_m: float
    forward_m: float
    starboard_se_m: float
    forward_se_m: float
    correlation: float
    amplitude: float
    phase_deg: float
    signal: float
    strength: str
    n_turns: int
    n_used: int
    n_total: int
    method: str
    chi2: float = float("nan")
    p_value: float = float("nan")
    alpha: float = OFFSET_ALPHA
    thresholds: dict = field(default_factory=dict)
    residuals: xr.Dataset | None = field(default=None, repr=False)

    @property
    def usable(self) -> bool:
        """True when the offsets are numbers (not a weak-signal NaN)."""
        return bool(np.isfinite(self.starboard_m) and np.isfinite(self.forward_m))

    @property
    def significant(self) -> bool:
        """True when the joint test rejects "no offset" (strength "significant")."""
        return self.strength == "significant"

    @property
    def z_starboard(self) -> float:
        """Starboard offset in units of its SE."""
        return float(self.starboard_m / self.starboard_se_m) if self.starboard_se_m > 0 else float("nan")

    @property
    def z_forward(self) -> float:
        """Forward offset in units of its SE."""
        return float(self.forward_m / self.forward_se_m) if self.forward_se_m > 0 else float("nan")

    def summary(self) -> str:
        """Text summary (the CODAS ``guess_xducerxy.out`` numbers plus SEs and strength)."""
        lines = [
            f"transducer offset relative to the GPS antenna ({self.method} fit, "
            f"reference bins {self.thresholds.get('reference_bins')}, ndiff {self.thresholds.get('ndiff')})",
            f"  starboard dx = {self.starboard_m:8.2f} +/- {self.starboard_se_m:.2f} m",
            f"  forward   dy = {self.forward_m:8.2f} +/- {self.forward_se_m:.2f} m   (corr {self.correlation:+.2f})",
            f"  joint test of no offset: chi2 = {self.chi2:.2f}, p = {self.p_value:.3g} ({self.n_turns} turns): "
            f"{self.strength}" + ("" if self.strength != "not significant" else " (no evidence of an offset)"),
            f"  signal = {self.signal:.1f}; {self.n_turns} turns; "
            f"{self.n_used} differenced samples of {self.n_total} ensembles",
        ]
        if self.method == "joint":
            lines.append(f"  joint fit: A = {self.amplitude:.4f}, phi = {self.phase_deg:.3f} deg counter-clockwise")
        lines += [f"xducer_dx = {self.starboard_m:f}", f"xducer_dy = {self.forward_m:f}",
                  f"signal = {self.signal:f}"]
        return "\n".join(lines)

    def scalars(self) -> dict:
        """The numbers as a JSON-ready dict (for ``summary.json``)."""
        return {"starboard_m": self.starboard_m, "forward_m": self.forward_m,
                "starboard_se_m": self.starboard_se_m, "forward_se_m": self.forward_se_m,
                "correlation": self.correlation, "signal": self.signal, "strength": self.strength,
                "chi2": self.chi2, "p_value": self.p_value, "alpha": self.alpha,
                "significant": self.significant, "n_turns": self.n_turns, "n_used": self.n_used, "n_total": self.n_total,
                "method": self.method, "amplitude_joint": self.amplitude,
                "phase_deg_joint": self.phase_deg}

    def to_xarray(self) -> xr.Dataset:
        """Residuals as variables, the estimates and options in attrs (CF)."""
        ds = self.residuals.copy() if self.residuals is not None else xr.Dataset()
        attrs = {k: (int(v) if isinstance(v, bool) else v if not isinstance(v, (tuple, list)) else str(v))
                 for k, v in self.scalars().items()}
        attrs.update({f"option_{k}": (v if isinstance(v, (int, float, str)) else str(v))
                      for k, v in self.thresholds.items()})
        ds.attrs = {"title": "transducer offset relative to the GPS antenna (adcpkit.stages.offset)",
                    "Conventions": CONVENTIONS, **attrs}
        return ds


def _diff(x: np.ndarray, ok: np.ndarray, n: int):
    """n-th difference along axis 0 and the validity of each (all inputs valid and contiguous)."""
    for _ in range(n):
        x = x[1:] - x[:-1]
        ok = ok[1:] & ok[:-1]
    return x, ok


def _hac(X: np.ndarray, e: np.ndarray, w: np.ndarray, lags: int) -> np.ndarray:
    """Newey–West covariance of the weighted LS estimate; X (T, 2, p), e (T, 2), w (T,)."""
    sw = np.sqrt(w)[:, None, None]
    Xw = X * sw
    bread = np.linalg.pinv(np.einsum("tip,tiq->pq", Xw, Xw))
    s = np.einsum("tip,ti->tp", Xw, e * np.sqrt(w)[:, None])  # score per time step
    meat = s.T @ s
    for lag in range(1, lags + 1):
        g = s[lag:].T @ s[:-lag]
        meat += (1.0 - lag / (lags + 1.0)) * (g + g.T)
    return bread @ meat @ bread


def _count_turns(dturn_deg: np.ndarray, used: np.ndarray, turn_min_deg: float) -> int:
    """Runs of consecutive used ensembles turning > 5° each and > turn_min_deg in all."""
    active = used & (np.abs(dturn_deg) > 5.0)
    n, total, k = 0, 0.0, 0
    while k < active.size:
        if active[k]:
            total = 0.0
            while k < active.size and active[k]:
                total += dturn_deg[k]
                k += 1
            n += abs(total) > turn_min_deg
        else:
            k += 1
    return int(n)


def transducer_offset(
    cruise: xr.Dataset,
    *,
    heading_correction=None,
    reference_bins: tuple[int, int] = (5, 20),
    pg_min: float = 30.0,
    method: Literal["joint", "codas"] = "joint",
    ndiff: int = 1,
    average_seconds: float | None = 300.0,
    dtmax: float = 360.0,
    robust: bool = True,
    huber_k: float = 2.0,
    min_turns: int = 2,
    turn_min_deg: float = 30.0,
    alpha: float = OFFSET_ALPHA,
) -> TransducerOffset:
    """Estimate the transducer position relative to the GPS antenna from the turns (§7).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md), fixes at the antenna; not modified.
    heading_correction : HeadingCorrection, DataArray or array, keyword-only
        dh per ensemble of `cruise` (degrees, gyro − accurate). The reference-layer velocities
        are rotated by it and the heading used is gyro − dh. Default: the cruise's own
        accumulated ``heading_correction`` (a rotated cruise) or none.
    reference_bins : (int, int), keyword-only
        Reference layer, 1-based inclusive bins (default 5–20 as the water track; CODAS used
        0–200 m).
    pg_min : float, keyword-only
        Percent-good threshold of the reference layer, percent (default 30).
    method : {"joint", "codas"}, keyword-only
        Joint fit of A·e^{iφ} and the offset, robust (default), or the CODAS regression with
        A·e^{iφ} = 1 (module docstring).
    ndiff : int, keyword-only
        Number of differences that remove the ocean (default 1, chosen by
        ``benchmarks/mc_offset.py``; CODAS uses 2).
    average_seconds : float or None, keyword-only
        Average shorter ensembles to this length first, s (default 300).
    dtmax : float, keyword-only
        Largest ensemble spacing that counts as contiguous, s (default 360).
    robust : bool, keyword-only
        Huber reweighting (default True; ignored by "codas", which is plain LS as CODAS).
    huber_k : float, keyword-only
        Huber threshold in units of the MAD scale of the residuals (default 2).
    min_turns : int, keyword-only
        Fewer turns than this gives NaN offsets and strength "weak" (default 2).
    turn_min_deg : float, keyword-only
        Heading change that counts as a turn, degrees (default 30).
    alpha : float, keyword-only
        Significance of the joint test of "no offset" that makes the strength "significant"
        (default 0.01; module docstring).

    Returns
    -------
    TransducerOffset

    Raises
    ------
    InsufficientDataError
        When fewer than 8 usable differenced samples remain.
    """
    if method not in ("joint", "codas"):
        raise ValueError(f"method must be 'joint' or 'codas'; found {method!r}")
    if int(ndiff) < 1:
        raise ValueError(f"ndiff must be >= 1 (differences that remove the ocean); found {ndiff!r}")
    ndiff = int(ndiff)
    base = cruise
    if heading_correction is not None:
        from adcpkit.core.rotation import rotate

        # the rotated cruise carries the accumulated heading_correction, which heading_at uses
        base = rotate(cruise, dh=_dh_values(cruise, heading_correction))
    ens = average_ensembles(base, average_seconds) if average_seconds is not None else base
    ref = reference_layer(ens, bins=tuple(reference_bins), pg_min=pg_min)
    UR = ref["u_ship_water"].values + 1j * ref["v_ship_water"].values
    V = ship_velocity_from_fixes(ens, max_gap_s=dtmax)
    Vc = V["u_ship"].values + 1j * V["v_ship"].values
    t_end, t_start = ens["time"].values, ens["time_start"].values
    h_end = np.deg2rad(heading_at(ens, t_end))
    h_start = np.deg2rad(heading_at(ens, t_start))
    T = (ns_from_time(t_end) - ns_from_time(t_start)) / 1e9
    g = (np.exp(-1j * h_end) - np.exp(-1j * h_start)) / T
    dturn = np.rad2deg(np.angle(np.exp(1j * (h_end - h_start))))  # heading change per ensemble

    # rows per ensemble: y = V; columns z_re, z_im, dx, dy (real and imaginary equations)
    X = np.empty((T.size, 2, 4))
    X[:, 0, :] = np.c_[UR.real, -UR.imag, -g.real, g.imag]
    X[:, 1, :] = np.c_[UR.imag, UR.real, -g.imag, -g.real]
    y = np.c_[Vc.real, Vc.imag]
    ok = np.isfinite(y).all(axis=1) & np.isfinite(X).all(axis=(1, 2))
    contiguous = np.r_[True, (ns_from_time(t_start[1:]) - ns_from_time(t_end[:-1])) / 1e9 <= 1.0] & \
        np.r_[True, np.diff(ns_from_time(t_end)) / 1e9 <= dtmax]
    # a difference across a gap is invalid: differenced sample j spans ensembles j..j+ndiff,
    # which must follow each other without a gap
    Xd, okx = _diff(np.where(ok[:, None, None], X, 0.0), ok, ndiff)
    yd, _ = _diff(np.where(ok[:, None], y, 0.0), ok, ndiff)
    brk = np.ones(okx.size, bool)
    for j in range(ndiff):
        brk &= contiguous[1 + j: 1 + j + okx.size]
    okd = okx & brk
    thresholds = dict(reference_bins=f"{reference_bins[0]}-{reference_bins[1]}", pg_min=float(pg_min),
                      method=method, ndiff=ndiff, dtmax=float(dtmax), robust=bool(robust),
                      huber_k=float(huber_k), min_turns=int(min_turns), turn_min_deg=float(turn_min_deg),
                      average_seconds=float("nan") if average_seconds is None else float(average_seconds),
                      heading=("corrected" if (heading_correction is not None or "heading_correction" in cruise)
                               else "gyro"))
    if okd.sum() < 8:
        raise InsufficientDataError(f"only {int(okd.sum())} usable differenced ensembles for the transducer "
                                    "offset (need 8): the cruise needs contiguous ensembles with fixes and a "
                                    "reference layer")
    used_ens = np.zeros(T.size, bool)
    for j in range(ndiff + 1):
        used_ens[j: j + okd.size] |= okd
    n_turns = _count_turns(dturn, used_ens, turn_min_deg)
    Xu, yu = Xd[okd], yd[okd]
    if method == "codas":
        yu = yu - Xu[:, :, 0]  # z fixed at 1: the raw absolute velocity V − U_R = V + S
        Xu = Xu[:, :, 2:]
    p = Xu.shape[2]
    signal = float(np.sum(np.abs(_diff(np.where(ok, g, 0), ok, ndiff)[0][okd]) ** 2) * np.median(T) ** 2)
    if n_turns < min_turns:
        warnings.warn(f"transducer offset: weak signal ({n_turns} turn(s) of > {turn_min_deg:g} deg in the "
                      f"data used, need {min_turns}); returning NaN", CalibrationQualityWarning, stacklevel=2)
        nan = float("nan")
        return TransducerOffset(nan, nan, nan, nan, nan, nan, nan, signal, "weak", n_turns, 0, int(T.size),
                                method, alpha=float(alpha), thresholds=thresholds)
    w = np.ones(yu.shape[0])
    A2 = Xu.reshape(-1, p)
    reweight = robust and method == "joint"
    for _ in range(20 if reweight else 1):
        sw = np.repeat(np.sqrt(w), 2)
        beta, *_ = np.linalg.lstsq(A2 * sw[:, None], yu.reshape(-1) * sw, rcond=None)
        e = yu - np.einsum("tip,p->ti", Xu, beta)
        if not reweight:
            break
        r = np.hypot(e[:, 0], e[:, 1])
        scale = 1.4826 * np.median(r) / np.sqrt(np.log(4.0))  # Rayleigh median → per-component sigma
        c = huber_k * max(scale, 1e-9) * np.sqrt(2.0)
        w_new = np.where(r <= c, 1.0, c / r)
        if np.max(np.abs(w_new - w)) < 1e-4:
            w = w_new
            break
        w = w_new
    cov = _hac(Xu, e, w, ndiff + 2)
    dof = max(2 * yu.shape[0] - p, 1)
    cov = cov * (2 * yu.shape[0]) / dof
    se = np.sqrt(np.diag(cov))
    ix, iy = p - 2, p - 1
    corr = float(cov[ix, iy] / (se[ix] * se[iy])) if se[ix] > 0 and se[iy] > 0 else float("nan")
    if method == "joint":
        zc = beta[0] + 1j * beta[1]
        amp, ph = float(abs(zc)), float(np.rad2deg(np.angle(zc)))
    else:
        amp, ph = 1.0, 0.0
    chi2, p_value = offset_significance(beta[ix], beta[iy], se[ix], se[iy], corr, n_turns)
    strength = "significant" if p_value < alpha else "not significant"
    times = t_end[ndiff:][okd]
    res = xr.Dataset(
        {"residual_u": ("sample", e[:, 0], {"units": "m s-1", "long_name": "eastward residual of the differenced fit"}),
         "residual_v": ("sample", e[:, 1], {"units": "m s-1", "long_name": "northward residual of the differenced fit"}),
         "weight": ("sample", w, {"units": "1", "long_name": "robust (Huber) weight"}),
         "lever_regressor": ("sample", np.abs(Xd[okd][:, 0, 2] + 1j * Xd[okd][:, 1, 2]),
                             {"units": "s-1", "long_name": "magnitude of the differenced lever regressor |D(g)|"})},
        coords={"sample": np.arange(times.size), "time": ("sample", times)})
    return TransducerOffset(
        starboard_m=float(beta[ix]), forward_m=float(beta[iy]), starboard_se_m=float(se[ix]),
        forward_se_m=float(se[iy]), correlation=corr, amplitude=amp, phase_deg=ph, signal=signal,
        strength=strength, n_turns=n_turns, n_used=int(yu.shape[0]), n_total=int(T.size), method=method,
        chi2=chi2, p_value=p_value, alpha=float(alpha), thresholds=thresholds, residuals=res)
