"""Ocean currents along the ship track (method notes §9.6).

Reference-layer velocity = zonal mean bands + nondivergent eddies (random plane waves drifting
west) + barotropic and internal tides + inertial oscillations + small-scale Ornstein-Uhlenbeck
noise; a vertical shear, random per transit leg, gives the profile
``U(z) = U_ref + shear·(z − z_ref)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adcpkit.simulate._noise import ou_process
from adcpkit.simulate.config import OMEGA_EARTH, SimConfig
from adcpkit.simulate.track import metres_per_degree

__all__ = ["Ocean", "ocean_along_track"]

M2_PERIOD_S = 12.4206012 * 3600.0
K1_PERIOD_S = 23.9344697 * 3600.0


@dataclass(frozen=True)
class Ocean:
    """Ocean velocity on the simulation grid (complex m/s, east + i north)."""

    reference: np.ndarray  # at z_ref, the centre of the reference layer
    shear: np.ndarray  # dU/dz, 1/s (complex), positive down: U(z) = U_ref + shear (z - z_ref)


def ocean_along_track(cfg: SimConfig, t: np.ndarray, lon: np.ndarray, lat: np.ndarray,
                      leg: np.ndarray, rng: np.random.Generator) -> Ocean:
    """Evaluate the ocean model at the ship positions.

    The smooth parts are evaluated every 10 s and interpolated to the grid.

    Parameters
    ----------
    cfg : SimConfig
        Simulator configuration.
    t : array
        Grid times, s since the cruise start.
    lon, lat : array
        Ship position, degrees.
    leg : array of int
        Transit-leg index per grid point.
    rng : numpy.random.Generator
        Source of randomness.
    """
    step = max(1, int(round(10.0 / cfg.dt)))
    tc, lonc, latc = t[::step], lon[::step], lat[::step]
    h_x, h_y = metres_per_degree(np.mean(lat))
    x = (lonc - cfg.start_lon) * h_x
    y = (latc - cfg.start_lat) * h_y

    u = cfg.band_amplitude * np.sin(2 * np.pi * latc / cfg.band_wavelength_deg) + 0j

    spectral = cfg.ocean_model == "spectrum"
    if cfg.ocean_model not in ("modes", "spectrum"):
        raise ValueError(f"ocean_model must be 'modes' or 'spectrum'; found {cfg.ocean_model!r}")
    # eddies: nondivergent plane waves, psi = (a/|k|) cos(theta); u = -psi_y, v = psi_x
    n_w = cfg.n_eddy_waves
    if spectral:
        u += _spectral_eddies(cfg, tc, x, y, rng)
    elif n_w:
        lam = rng.uniform(*cfg.eddy_wavelength_km, n_w) * 1e3
        direction = rng.uniform(0, 2 * np.pi, n_w)
        kx = 2 * np.pi / lam * np.cos(direction)
        ky = 2 * np.pi / lam * np.sin(direction)
        phase0 = rng.uniform(0, 2 * np.pi, n_w)
        amp = cfg.eddy_rms / np.sqrt(n_w / 4.0)  # per-component rms of the sum = eddy_rms
        kabs = np.hypot(kx, ky)
        for j in range(n_w):
            theta = kx[j] * (x + cfg.eddy_drift_west * tc) + ky[j] * y + phase0[j]
            s = amp * np.sin(theta)
            u += s * (ky[j] / kabs[j]) - 1j * s * (kx[j] / kabs[j])

    # barotropic tides (rotary ellipses, random orientation)
    for a, period in ((cfg.tide_m2_barotropic, M2_PERIOD_S), (cfg.tide_k1_barotropic, K1_PERIOD_S)):
        if a:
            p1, p2 = rng.uniform(0, 2 * np.pi, 2)
            u += a * (np.cos(2 * np.pi * tc / period + p1) + 1j * np.cos(2 * np.pi * tc / period + p2))
    # internal M2, phase varying on cfg.internal_tide_scale_km
    if cfg.tide_m2_internal:
        d = rng.uniform(0, 2 * np.pi)
        k = 2 * np.pi / (cfg.internal_tide_scale_km * 1e3)
        ph = 2 * np.pi * tc / M2_PERIOD_S - k * (x * np.cos(d) + y * np.sin(d)) + rng.uniform(0, 2 * np.pi)
        u += cfg.tide_m2_internal * np.exp(-1j * ph)
    # inertial: clockwise in the northern hemisphere, only poleward of inertial_min_lat
    if cfg.inertial_amplitude:
        f = 2 * OMEGA_EARTH * np.sin(np.deg2rad(latc))
        taper = np.clip((np.abs(latc) - cfg.inertial_min_lat) / 2.0, 0.0, 1.0)
        u += cfg.inertial_amplitude * taper * np.exp(-1j * (f * tc + rng.uniform(0, 2 * np.pi)))

    if spectral:
        u += _internal_wave_noise(cfg, tc, float(np.mean(latc)), rng)
    reference = np.interp(t, tc, u.real) + 1j * np.interp(t, tc, u.imag)
    if not spectral:
        reference += ou_process(t.size, cfg.dt, cfg.small_scale_sigma, cfg.small_scale_tau_s, rng,
                                complex_valued=True)
    n_leg = int(leg.max()) + 1
    shear_leg = cfg.shear_sigma * (rng.standard_normal(n_leg) + 1j * rng.standard_normal(n_leg))
    return Ocean(reference=reference, shear=shear_leg[leg])


def _spectral_eddies(cfg: SimConfig, tc, x, y, rng) -> np.ndarray:
    """Eddy velocity with a power-law wavenumber spectrum (``ocean_model="spectrum"``), m/s.

    ``ocean_spectrum_waves`` nondivergent plane waves with wavenumbers log-spaced (jittered) over
    ``ocean_spectrum_wavelength_km``, random directions and phases, drifting west at
    ``eddy_drift_west``; the energy of a wave is ``E(k)·k·Δln k`` with ``E ∝ k^(−slope)``, scaled
    so that the per-component rms is ``eddy_rms``.
    """
    n_w = int(cfg.ocean_spectrum_waves)
    lam_lo, lam_hi = (w * 1e3 for w in cfg.ocean_spectrum_wavelength_km)
    lnk = np.linspace(np.log(2 * np.pi / lam_hi), np.log(2 * np.pi / lam_lo), n_w)
    dlnk = lnk[1] - lnk[0] if n_w > 1 else 1.0
    kabs = np.exp(lnk + rng.uniform(-0.5, 0.5, n_w) * dlnk)
    direction = rng.uniform(0, 2 * np.pi, n_w)
    phase0 = rng.uniform(0, 2 * np.pi, n_w)
    energy = kabs ** (1.0 - cfg.ocean_spectrum_slope)       # E(k)·k per unit ln k
    amp = 2.0 * cfg.eddy_rms * np.sqrt(energy / energy.sum())  # per-component rms eddy_rms
    u = np.zeros(tc.size, complex)
    for j in range(n_w):
        kx, ky = kabs[j] * np.cos(direction[j]), kabs[j] * np.sin(direction[j])
        sj = amp[j] * np.sin(kx * (x + cfg.eddy_drift_west * tc) + ky * y + phase0[j])
        u += sj * (np.sin(direction[j]) - 1j * np.cos(direction[j]))
    return u


def _internal_wave_noise(cfg: SimConfig, tc, lat_deg: float, rng) -> np.ndarray:
    """Time-varying velocity with a frequency spectrum ∝ ω^(−2) from the inertial frequency (at
    least 1/day) to 1/(10 min) and nothing outside (``ocean_model="spectrum"``), rms
    ``small_scale_sigma`` per component, m/s, on the times `tc` (s, regular)."""
    if not cfg.small_scale_sigma or tc.size < 2:
        return np.zeros(tc.size, complex)
    step = float(tc[1] - tc[0])
    m = 1 << int(np.ceil(np.log2(2 * tc.size)))
    f = np.fft.rfftfreq(m, d=step)
    f_lo = max(abs(2 * OMEGA_EARTH * np.sin(np.deg2rad(lat_deg))) / (2 * np.pi), 1.0 / 86400.0)
    gain = np.where((f >= f_lo) & (f <= 1.0 / 600.0), 1.0 / np.maximum(f, f_lo), 0.0)
    var = (gain[0] ** 2 + 2 * np.sum(gain[1:-1] ** 2) + gain[-1] ** 2) / m
    out = [np.fft.irfft(np.fft.rfft(rng.standard_normal(m)) * gain, m)[:tc.size] for _ in range(2)]
    return (out[0] + 1j * out[1]) * (cfg.small_scale_sigma / np.sqrt(var))
