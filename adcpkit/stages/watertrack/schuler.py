"""The Schuler deflection of gyro-only event phases: its prediction per event and the fitted gain
K (package docstring, "Gyro-only cruises"; method notes §9.3).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.stages.heading import schuler_filtered, schuler_forcing, ship_velocity_from_positions
from adcpkit.stages.watertrack.windows import SetMeans

__all__ = ["SCHULER_GAIN_PRIOR", "SCHULER_PERIOD_S", "SCHULER_DAMPING_HOURS", "schuler_phase", "schuler_gain"]

#: Prior of the gyro's Schuler gain K for the gyro-only correction (method notes §9.3: K = 1 is a
#: compass whose transient peak equals the steady-state change of steaming error; badly tuned
#: gyros reach K ≈ 2.5-3), [ASSUMPTION] mean and sd: weak, so that the data decide (package
#: docstring "Gyro-only cruises").
SCHULER_GAIN_PRIOR = (1.0, 2.0)
#: Schuler period (s) and damping e-folding time (h) of the predicted deflection (method notes
#: §9.3: 84.4 min; "two or three hours" to settle, e-folding 1.5 h), [ASSUMPTION] for the damping.
SCHULER_PERIOD_S = 5063.0
SCHULER_DAMPING_HOURS = 1.5


def schuler_phase(cruise: xr.Dataset, UR: np.ndarray, length: np.ndarray, starts: np.ndarray,
                  sets: tuple[int, int, int, int], dU_R: np.ndarray, *, underway_speed: float,
                  damping_hours: float) -> np.ndarray:
    """Predicted Schuler deflection of each event phase for unit gain, degrees.

    [DERIVED] With a gyro error ε_k (radians, small) the measured ``U_R,k`` is the true one
    rotated by ``e^{−iε_k}``, so the set difference is ``ΔU_R − i·D`` with ``D = ⟨ε U_R⟩_after −
    ⟨ε U_R⟩_before`` (length-weighted set means) and the event phase moves by
    ``Re(D·conj(ΔU_R))/|ΔU_R|²``: the after-set error for an acceleration from rest, the
    before-set error for a stop, a mixture for turns. ε is the unit-gain Schuler response to
    the GPS north velocity (:func:`adcpkit.stages.heading.schuler_regressor_deg`, started in steady
    state at the first north velocity); the value returned
    is relative to its length-weighted mean over the ensembles underway (GPS speed ≥
    `underway_speed`), the part of the gyro error a constant calibration keeps.

    Parameters
    ----------
    cruise : xarray.Dataset
        The cruise the events were found in (its fixes drive the Schuler filter).
    UR : numpy.ndarray of complex
        Ship velocity relative to the reference layer per ensemble, m/s (NaN where none).
    length : numpy.ndarray
        Ensemble lengths, s.
    starts : numpy.ndarray of int
        First ensemble of each event's window.
    sets : (l0, l1, r0, r1)
        Before and after sets, 0-based window indices.
    dU_R : numpy.ndarray of complex
        ``ΔU_R`` of each event, m/s.
    underway_speed : float, keyword-only
        GPS speed from which an ensemble counts as underway, m/s.
    damping_hours : float, keyword-only
        e-folding time of the Schuler oscillation, hours.
    """
    # the heading stage's unit-gain Schuler filter (heading.schuler_regressor_deg), but started
    # in steady state at the first north velocity: a record that begins underway has no step at
    # its start (from rest, the filter would see one; on 2-day cruises starting at 6 m/s north
    # that put the mean underway 9 % high)
    l0, l1, r0, r1 = sets
    forcing = schuler_forcing(cruise, 60.0)
    if forcing is None:
        return np.zeros(starts.size)
    grid_s, u1, gm, tm = forcing
    eps = schuler_filtered((grid_s, u1 - u1[0], gm, tm), SCHULER_PERIOD_S, damping_hours)
    eps = np.where(np.isfinite(eps), eps, 0.0)
    ve, vn = ship_velocity_from_positions(cruise)
    under = np.hypot(ve, vn) >= underway_speed
    wu = np.where(under & np.isfinite(length), length, 0.0)
    m = float(np.sum(wu * eps) / np.sum(wu)) if np.sum(wu) > 0 else 0.0
    eps_means = SetMeans(eps * UR, length, np.isfinite(UR))
    D = eps_means(starts, r0, r1) - eps_means(starts, l0, l1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ph = (D * np.conj(dU_R)).real / np.abs(dU_R) ** 2
    return np.where(np.isfinite(ph), ph - m, 0.0)


def schuler_gain(g: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Posterior mean and sd of the Schuler gain K in ``y_i = a + K·g_i + e_i`` (flat prior on
    a, :data:`SCHULER_GAIN_PRIOR` on K, e_i white with the residual variance).

    [DERIVED] Conjugate normal regression: ``var(K) = 1/(S_gg/s² + 1/σ_K²)``, ``K =
    var(K)·(S_gy/s² + K₀/σ_K²)`` with centred sums; ``s²`` is re-estimated from the
    residuals of the posterior mean twice. Zero residuals (noise-free points): the exact least
    squares gain when the g_i differ, else the prior.

    Parameters
    ----------
    g : numpy.ndarray
        Predicted unit-gain deflections ``ph_schuler`` of the points, degrees.
    y : numpy.ndarray
        Their phases, degrees counter-clockwise.
    """
    k0, sk = SCHULER_GAIN_PRIOR
    gc, yc = g - g.mean(), y - y.mean()
    sgg, sgy = float(np.sum(gc * gc)), float(np.sum(gc * yc))
    n = y.size
    if n < 2:
        return k0, sk
    # exact points (zero scatter to round-off): the least-squares gain, or the prior without
    # any spread of g
    k_ls = sgy / sgg if sgg > 0 else 0.0
    tiny = (1e-12 * max(1.0, float(np.max(np.abs(y))))) ** 2 * n
    if float(np.sum((yc - k_ls * gc) ** 2)) <= tiny:
        return (float(k_ls), 0.0) if sgg > 0 else (k0, sk)
    k = k0
    var_k = sk ** 2
    for _ in range(3):
        s2 = max(float(np.sum((yc - k * gc) ** 2)) / max(n - 1, 1), tiny / n)
        var_k = 1.0 / (sgg / s2 + 1.0 / sk ** 2)
        k = var_k * (sgy / s2 + k0 / sk ** 2)
    return float(k), float(np.sqrt(var_k))
