"""The lever arm between the GPS antenna and the transducer in water-track events (issue 18).

The fixes are of the antenna; the ADCP measures at the transducer, ``r = dx + i·dy`` (m, dx
starboard, dy forward) from it, i.e. at ``P + r·e^{−ih}`` in east + i·north (method notes §7).
A set's GPS velocity from the positions at its start and end is then that of the transducer
minus ``r·(e^{−ih_end} − e^{−ih_start})/T``: nothing while the heading is steady, but the sets
of a turn whose rotation spills into them, and the on-station sets of a stop with its heading
slew (0.5°/s: 0.25 m/s for r = 29 m), carry a velocity error of a few per cent of the jump that
the ADCP does not see. It has the same sign for every event of one kind (arrivals, departures,
right and left turns), so it is an error shared between events, not scatter. [DERIVED] With
``g_i = Δ_after(e^{−ih})/T_after − Δ_before(e^{−ih})/T_before`` (s⁻¹, complex; h the heading at
the set ends) the transducer's jump is ``ΔU_GPS,i + g_i·r``. adcpkit estimates r from the events
themselves, by complex least squares of ``ΔU_GPS,i + g_i·r = z·ΔU_R,i`` in (z, r) with a prior
``r ~ 0 ± LEVER_ARM_PRIOR_M`` on each component (so that a cruise whose sets never turn leaves r
at 0 and its uncertainty out of the SE), corrects every event, and adds the uncertainty of r to
the SEs of the means through their first-order sensitivities (the correction is common to all
events). The estimate is applied only when it is significant (:data:`LEVER_ARM_CHI2`).

The heading at the set ends
---------------------------
``g_i`` needs the **instantaneous** heading at the ensemble ends that bound the sets, and those
ends sit where a turn starts or stops: on a lawnmower survey (90° turns of 200-450 s, 2-min
ensembles, sets of ensembles 1-3 and 6-8) the turn spills into ensembles 3 and 6. The mean of
the two ensemble-mean headings on either side of an end is the heading there only when the
heading changes at a constant rate through both ensembles (or, as the synthetic tests build it,
steps at the end); where a turn begins or ends inside one of them it is off by up to half that
ensemble's heading change (10-25° here), and ``g_i·r`` with it by ``r·δh/T`` — 29 m × 0.3 rad /
360 s = 0.02 m/s, 3·10⁻³ of an 8-m/s turn. The error has one sign for every turn of a ship
whose arm lies along the keel (a mirror of the turn mirrors it, so left and right turns do not
cancel it in A), and it biased the lawnmower's A by +1.1·10⁻⁴ (0.12 SE over 256 seeds) and
its phase by ±0.06° by turn direction (``docs/validation.md``). [DERIVED] So
:func:`heading_at_ends` reads the heading from the high-rate gyro stream (``attitude_gyro_heading`` on ``attitude_time``) at the ensemble ends,
where the stream has samples at most 60 s apart, minus the heading correction
(:func:`adcpkit.stages.offset.heading_at`, the heading the fix translation uses); only without a
stream (or in its gaps) is it the mean of the two ensembles on either side.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.stages.offset import heading_at

__all__ = ["LEVER_ARM_PRIOR_M", "LEVER_ARM_CHI2", "heading_at_ends", "lever_regressor", "fit_lever_arm",
           "lever_sensitivities"]

#: Prior standard deviation of each lever-arm component, m ([ASSUMPTION]: antennas and
#: transducers of research ships are within some tens of metres).
LEVER_ARM_PRIOR_M = 50.0
#: The estimated lever arm is applied only when ``r̂ᵀ·Cov(r̂)⁻¹·r̂`` exceeds this (χ² on 2
#: degrees of freedom, p = 0.001): a cruise without a lever arm then keeps its events as they
#: are (an estimate of a zero arm would only add its noise), one with a 29-m arm and slewing
#: stops has χ² in the hundreds.
LEVER_ARM_CHI2 = 13.8


def heading_at_ends(cruise: xr.Dataset) -> np.ndarray:
    """Unwrapped heading at each ensemble end, radians clockwise from north, corrected by
    ``heading_correction`` when the cruise carries one (module docstring, "The heading at the
    set ends").

    From the gyro stream ``attitude_gyro_heading`` interpolated (circularly) to the ends where its
    samples are at most 60 s apart (:func:`adcpkit.stages.offset.heading_at`); elsewhere, and
    for a cruise without the stream, the circular mean of the headings of the ensemble and of the
    next (the last: its own).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (``heading``, ``time``, ``time_start``; optionally the attitude streams
        and ``heading_correction``).
    """
    h = cruise["heading"].values.astype(float)
    if "heading_correction" in cruise:
        h = h - cruise["heading_correction"].values.astype(float)
    h = np.unwrap(np.deg2rad(h))
    ends = np.r_[0.5 * (h[:-1] + h[1:]), h[-1:]] if h.size else h
    if h.size and "attitude_gyro_heading" in cruise and cruise.sizes.get("attitude_time", 0) >= 2:
        stream = np.deg2rad(heading_at(cruise, cruise["time"].values))
        # the stream's heading taken to within ±π of the ensemble-mean one, so that the unwrapped
        # branch (and every difference across a set) is kept
        ends = ends + np.angle(np.exp(1j * (stream - ends)))
    return ends


def lever_regressor(h_end: np.ndarray, t: np.ndarray, before: tuple[np.ndarray, np.ndarray],
                    after: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """``g_i`` of every event, s⁻¹ (complex; module docstring).

    Parameters
    ----------
    h_end : numpy.ndarray
        Heading at the ensemble ends, radians (:func:`heading_at_ends`).
    t : numpy.ndarray
        Ensemble end times, s.
    before, after : (numpy.ndarray, numpy.ndarray)
        Index of the ensemble whose end starts each event's set (its first ensemble − 1) and of
        its last ensemble, for the before and the after sets.
    """
    def rate(a, b):
        return (np.exp(-1j * h_end[b]) - np.exp(-1j * h_end[a])) / (t[b] - t[a])

    return rate(*after) - rate(*before)


def fit_lever_arm(dG: np.ndarray, dR: np.ndarray, g: np.ndarray, *, prior_m: float = LEVER_ARM_PRIOR_M,
                  schuler_deg: np.ndarray | None = None,
                  schuler_prior: tuple[float, float] = (1.0, 2.0)) -> tuple[complex, np.ndarray]:
    """The lever arm r (complex m, starboard + i·forward) and its 2×2 covariance (m²).

    Complex least squares of ``dG_i + g_i·r = z·dR_i`` (module docstring) over the events with
    finite values, in real form, with the prior ``r ~ N(0, prior_m²)`` per component; the
    residual variance from the fit's degrees of freedom (two passes).

    Parameters
    ----------
    dG, dR : numpy.ndarray of complex
        GPS (antenna) and ADCP jumps of the events, m/s.
    g : numpy.ndarray of complex
        :func:`lever_regressor`, s⁻¹.
    prior_m : float, keyword-only
        Prior sd of each component, m.
    schuler_deg : numpy.ndarray, keyword-only
        Gyro-only cruises: each event's predicted unit-gain Schuler phase deflection (degrees,
        :func:`~adcpkit.stages.watertrack.schuler.schuler_phase`), fitted jointly with gain K
        (``dG ≈ z·dR·(1 + i·K·s_i)``, prior `schuler_prior`) so that r does not absorb it: the
        deflection has one sign per kind of event, as the lever-arm error has.
    schuler_prior : (float, float), keyword-only
        Mean and sd of K.
    """
    ok = np.isfinite(dG) & np.isfinite(dR) & np.isfinite(g)
    if schuler_deg is not None:
        ok &= np.isfinite(schuler_deg)
    n = int(ok.sum())
    if n < 3:
        return 0j, np.diag([prior_m ** 2, prior_m ** 2])
    dG, dR, g = dG[ok], dR[ok], g[ok]
    z0 = np.sum(np.conj(dR) * dG) / np.sum(np.abs(dR) ** 2)    # first pass: z alone, for the noise
    # unknowns (zr, zi, dx, dy[, K]): z·dR − g·r [+ K·i·z0·dR·s] = dG, real and imaginary rows
    cols = [np.r_[dR.real, dR.imag], np.r_[-dR.imag, dR.real],
            np.r_[-g.real, -g.imag], np.r_[g.imag, -g.real]]
    prec, mean = [0.0, 0.0, prior_m ** -2, prior_m ** -2], [0.0, 0.0, 0.0, 0.0]
    if schuler_deg is not None:
        x = 1j * z0 * dR * np.deg2rad(schuler_deg[ok])
        cols.append(np.r_[x.real, x.imag])
        prec.append(schuler_prior[1] ** -2)
        mean.append(schuler_prior[0])
    X = np.stack(cols, axis=1)
    y = np.r_[dG.real, dG.imag]
    P, mu = np.diag(prec), np.asarray(mean)
    s2 = float(np.sum(np.abs(dG - z0 * dR) ** 2) / max(2 * n - 2, 1))
    for _ in range(2):
        s2 = max(s2, 1e-12)
        cov = np.linalg.inv(X.T @ X / s2 + P)
        beta = cov @ (X.T @ y / s2 + P @ mu)
        s2 = float(np.sum((y - X @ beta) ** 2) / max(2 * n - X.shape[1], 1))
    return complex(beta[2], beta[3]), cov[2:4, 2:4]


def lever_sensitivities(dG: np.ndarray, g: np.ndarray, amp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First-order changes of each event's amplitude and phase (degrees) per metre of dx and dy:
    ``δamp = amp·Re(g·δr/ΔU_GPS)``, ``δph = Im(g·δr/ΔU_GPS)`` (radians), as (event, 2) arrays."""
    with np.errstate(invalid="ignore", divide="ignore"):
        w = g / dG
    d_amp = amp[:, None] * np.stack([w.real, -w.imag], axis=1)
    d_ph = np.rad2deg(np.stack([w.imag, w.real], axis=1))
    return d_amp, d_ph
