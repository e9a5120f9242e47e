"""Gyro-compass error model (method notes §9.3).

``ε(t) = ε₀ + ε_w(t) + Σ_m (a_m sin m·h + b_m cos m·h) + k_s·S(t) + ε_Sch(t) + n_g(t)``,
``ε = h_gyro − h_true`` in degrees: a constant, an Ornstein-Uhlenbeck wander, heading harmonics,
the residual steaming error, a damped Schuler oscillation excited by north accelerations, and
white noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete, lfilter

from adcpkit.simulate._noise import ou_process
from adcpkit.simulate.config import OMEGA_R, SimConfig

__all__ = ["GyroError", "gyro_error", "steaming_error_deg", "schuler_response_deg"]


@dataclass(frozen=True)
class GyroError:
    """Gyro error and its parts on the simulation grid, degrees.

    ``total = offset + wander + harmonic + steaming + schuler + noise`` (the constant offset is
    ``SimConfig.gyro_offset_deg``).
    """

    total: np.ndarray
    schuler: np.ndarray
    steaming: np.ndarray
    harmonic: np.ndarray
    wander: np.ndarray
    noise: np.ndarray | None = None


def steaming_error_deg(u_ship: np.ndarray, lat_deg: np.ndarray) -> np.ndarray:
    """Theoretical gyro steaming error ``S = (180/π)·v_N/(ΩR·cos(lat) + v_E)``, degrees.

    Northward speed makes the gyro read high (method notes §9.3).

    Parameters
    ----------
    u_ship : array of complex
        Ship velocity over ground, m/s (east + i north).
    lat_deg : array
        Latitude, degrees north.
    """
    return np.rad2deg(u_ship.imag / (OMEGA_R * np.cos(np.deg2rad(lat_deg)) + u_ship.real))


def schuler_response_deg(a_north: np.ndarray, lat_deg: np.ndarray, dt: float, *,
                         gain: float = 1.0, period_s: float = 5063.0,
                         damping_hours: float = 1.5,
                         design_lat: float | None = None) -> np.ndarray:
    """Damped Schuler oscillation driven by north acceleration, degrees.

    Solves ``ε̈ + 2ζω ε̇ + ω² ε = γ a_N`` with ``ω = 2π/period_s``, ``ζ = 1/(ω·τ_d)`` and
    ``γ = K ω/(ΩR cos lat)``, so that the peak response to a step of north speed is about `gain`
    times the steady-state change of steaming error.

    Parameters
    ----------
    a_north : array
        North acceleration, m/s², on a regular grid.
    lat_deg : array
        Latitude, degrees north.
    dt : float
        Grid step, s.
    gain : float, keyword-only
        K (dimensionless).
    period_s : float, keyword-only
        Schuler period at the design latitude, s (84.4 min).
    damping_hours : float, keyword-only
        e-folding time of the oscillation envelope, h.
    design_lat : float or None, keyword-only
        If given, the period varies as ``T·sqrt(cos lat_d / cos lat)`` (then integrated by
        semi-implicit Euler on a 10-s grid).
    """
    omega = 2 * np.pi / period_s
    tau_d = damping_hours * 3600.0
    forcing = gain * omega / (OMEGA_R * np.cos(np.deg2rad(lat_deg))) * a_north  # rad/s2
    if design_lat is None:
        zeta = 1.0 / (omega * tau_d)
        num, den, _ = cont2discrete(([1.0], [1.0, 2 * zeta * omega, omega**2]), dt, method="zoh")
        eps = lfilter(np.ravel(num), np.ravel(den), forcing)
        return np.rad2deg(eps)
    # latitude-dependent period: integrate on a coarse grid (the oscillation is slow)
    step = max(1, int(round(10.0 / dt)))
    f = forcing[::step] if step == 1 else np.add.reduceat(forcing, np.arange(0, forcing.size, step)) / step
    lat_c = lat_deg[::step]
    h = dt * step
    w = omega * np.sqrt(np.cos(np.deg2rad(lat_c)) / np.cos(np.deg2rad(design_lat)))
    e = np.zeros(f.size)
    ed = 0.0
    x = 0.0
    for k in range(f.size):
        ed += h * (f[k] - 2.0 / tau_d * ed - w[k] ** 2 * x)
        x += h * ed
        e[k] = x
    tc = np.arange(f.size) * h
    return np.rad2deg(np.interp(np.arange(a_north.size) * dt, tc, e))


def gyro_error(cfg: SimConfig, t: np.ndarray, heading_true: np.ndarray, u_ship: np.ndarray,
               lat: np.ndarray, rng: np.random.Generator) -> GyroError:
    """Gyro error ε(t) = h_gyro − h_true on the grid, degrees.

    Parameters
    ----------
    cfg : SimConfig
        Simulator configuration.
    t : array
        Grid times, s.
    heading_true : array
        True heading, degrees clockwise from north.
    u_ship : array of complex
        Ship velocity over ground, m/s.
    lat : array
        Latitude, degrees north.
    rng : numpy.random.Generator
        Source of randomness.
    """
    n = t.size
    h = np.deg2rad(heading_true)
    a1, b1, a2, b2 = cfg.gyro_harmonics_deg
    harmonic = a1 * np.sin(h) + b1 * np.cos(h) + a2 * np.sin(2 * h) + b2 * np.cos(2 * h)
    wander = ou_process(n, cfg.dt, cfg.gyro_wander_sigma_deg, cfg.gyro_wander_tau_hours * 3600.0, rng)
    steaming = cfg.steaming_error_factor * steaming_error_deg(u_ship, lat)
    a_north = np.gradient(u_ship.imag, cfg.dt)
    schuler = schuler_response_deg(a_north, lat, cfg.dt, gain=cfg.schuler_gain,
                                   period_s=cfg.schuler_period_s,
                                   damping_hours=cfg.schuler_damping_hours,
                                   design_lat=cfg.schuler_design_lat)
    noise = rng.standard_normal(n) * cfg.gyro_noise_deg
    total = cfg.gyro_offset_deg + wander + harmonic + steaming + schuler + noise
    return GyroError(total=total, schuler=schuler, steaming=steaming, harmonic=harmonic, wander=wander,
                     noise=noise)
