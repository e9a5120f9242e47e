"""Gyro-compass error model (method notes §9.3) and gyro-error families of other forms.

``ε(t) = ε₀ + ε_w(t) + Σ_m (a_m sin m·h + b_m cos m·h) + k_s·S(t) + ε_Sch(t) + n_g(t)``,
``ε = h_gyro − h_true`` in degrees: a constant, an Ornstein-Uhlenbeck wander, heading harmonics,
the residual steaming error, a damped Schuler oscillation excited by north accelerations, and
white noise. That is the default family.

Families that differ in form, not only in parameters (issue 18 §2), each selected by
:class:`~adcpkit.simulate.SimConfig` fields and off by default (a default run is bit-identical
to one made before they existed):

- wander (``gyro_wander_kind``): an Ornstein-Uhlenbeck process on any time scale, a random
  walk (:func:`~adcpkit.simulate._noise.random_walk`, variance growing linearly from zero at the start), or a few slow
  sinusoids (:func:`sinusoid_wander`);
- motion errors (``gyro_motion_kind="settling"``): the spin axis follows the settling
  meridian — offset by the full steaming error S — through its damped Schuler dynamics
  (:func:`settling_lowpass_deg`, damping ratio ``gyro_damping_ratio``), deflected at once by a
  ballistic gain b times the change of S (b = 1 is the matched gyro, which moves straight to
  the new settling point); the speed correction removes (1 − k_s)·S at once, so the output
  error is ``k_s·S + (b − 1)·(S − L_ζ S)``. k_s = 1, b = 0: the whole steaming error reaches
  the gyro through its dynamics, overshooting for ζ < 1;
- a heading-dependent error that lags the heading (``gyro_heading_lag_minutes``: the
  harmonics pass a first-order low-pass) and a hysteresis after turns
  (``gyro_turn_hysteresis_deg``: +h after a right turn, −h after a left one, held in between,
  :func:`turn_memory`);
- steps after gyro restarts (``gyro_restarts``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import cont2discrete, lfilter, lfilter_zi

from adcpkit.simulate._noise import ou_process, random_walk
from adcpkit.simulate.config import OMEGA_R, SimConfig

__all__ = ["GyroError", "gyro_error", "steaming_error_deg", "schuler_response_deg", "random_walk",
           "sinusoid_wander", "settling_lowpass_deg", "first_order_lag", "turn_memory"]

WANDER_KINDS = ("ou", "random_walk", "sinusoids")
MOTION_KINDS = ("schuler", "settling")


@dataclass(frozen=True)
class GyroError:
    """Gyro error and its parts on the simulation grid, degrees.

    ``total = offset + wander + harmonic + steaming + schuler + noise`` (the constant offset is
    ``SimConfig.gyro_offset_deg``). With the "settling" motion kind, `steaming` is k_s·S and
    `schuler` the transient ``(b − 1)·(S − L_ζ S)``; the turn hysteresis is in `harmonic` (it
    depends on the heading history), the restart steps are in `wander` (slow parts).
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


def sinusoid_wander(t: np.ndarray, sigma: float, n_waves: int, period_hours: tuple[float, float],
                    rng: np.random.Generator) -> np.ndarray:
    """A few slow sinusoids of equal amplitude, total rms `sigma`.

    Periods are log-uniform in `period_hours`, phases uniform.

    Parameters
    ----------
    t : array
        Grid times, s.
    sigma : float
        Total rms, units of the result.
    n_waves : int
        Number of sinusoids.
    period_hours : (float, float)
        Range of the periods, hours.
    rng : numpy.random.Generator
        Source of randomness.
    """
    if sigma == 0 or n_waves < 1:
        return np.zeros(t.size)
    lo, hi = np.log(period_hours[0]), np.log(period_hours[1])
    periods = np.exp(rng.uniform(lo, hi, n_waves)) * 3600.0
    phases = rng.uniform(0.0, 2 * np.pi, n_waves)
    amp = sigma * np.sqrt(2.0 / n_waves)
    return amp * np.sin(2 * np.pi * t[:, None] / periods[None, :] + phases[None, :]).sum(axis=1)


def settling_lowpass_deg(x: np.ndarray, dt: float, *, period_s: float, damping_ratio: float) -> np.ndarray:
    """Second-order low-pass ``L_ζ x``: ``y'' + 2ζω y' + ω² y = ω² x``, starting in equilibrium.

    The response of a damped gyrocompass whose settling point moves as `x` (the spin axis
    follows it with natural period `period_s` and damping ratio ζ; ζ < 1 overshoots).

    Parameters
    ----------
    x : array
        Input on a regular grid (e.g. the steaming error, degrees).
    dt : float
        Grid step, s.
    period_s : float, keyword-only
        Undamped natural period, s (the Schuler period).
    damping_ratio : float, keyword-only
        ζ, dimensionless (> 0).
    """
    if damping_ratio <= 0:
        raise ValueError(f"gyro_damping_ratio must be positive; found {damping_ratio!r}")
    w = 2 * np.pi / period_s
    num, den, _ = cont2discrete(([w * w], [1.0, 2 * damping_ratio * w, w * w]), dt, method="zoh")
    b, a = np.ravel(num), np.ravel(den)
    y, _ = lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])
    return y


def first_order_lag(x: np.ndarray, dt: float, tau_s: float) -> np.ndarray:
    """First-order low-pass ``τ y' + y = x`` on a regular grid, starting in equilibrium."""
    if tau_s <= 0:
        return np.asarray(x, float)
    r = np.exp(-dt / tau_s)
    y, _ = lfilter([1.0 - r], [1.0, -r], x, zi=[r * x[0]])
    return y


def turn_memory(heading_deg: np.ndarray, dt: float, *, min_rate_deg_s: float = 0.05,
                tau_s: float = 120.0) -> np.ndarray:
    """Memory of the last turn's direction: +1 after a right turn, −1 after a left, 0 before any.

    While the heading turns faster than `min_rate_deg_s` the state relaxes toward the sign of
    the turn with e-folding time `tau_s`; in between it is held (a hysteresis: the gyro's state
    depends on where it came from, not only on where it points).

    Parameters
    ----------
    heading_deg : array
        Heading, degrees clockwise from north, unwrapped, on a regular grid.
    dt : float
        Grid step, s.
    min_rate_deg_s : float, keyword-only
        Turn rate that counts as turning, degrees per second.
    tau_s : float, keyword-only
        e-folding time of the change of state while turning, s.
    """
    rate = np.gradient(np.asarray(heading_deg, float), dt)
    turning = np.abs(rate) > min_rate_deg_s
    # the sign of the latest turn, held between turns (0 before the first)
    idx = np.maximum.accumulate(np.where(turning, np.arange(rate.size), -1))
    held = np.where(idx >= 0, np.sign(rate[np.maximum(idx, 0)]), 0.0)
    return first_order_lag(held, dt, tau_s)


def gyro_error(cfg: SimConfig, t: np.ndarray, heading_true: np.ndarray, u_ship: np.ndarray,
               lat: np.ndarray, rng: np.random.Generator) -> GyroError:
    """Gyro error ε(t) = h_gyro − h_true on the grid, degrees.

    Parameters
    ----------
    cfg : SimConfig
        Simulator configuration (the family fields select the forms, module docstring).
    t : array
        Grid times, s.
    heading_true : array
        True heading, degrees clockwise from north (unwrapped).
    u_ship : array of complex
        Ship velocity over ground, m/s.
    lat : array
        Latitude, degrees north.
    rng : numpy.random.Generator
        Source of randomness.
    """
    if cfg.gyro_wander_kind not in WANDER_KINDS:
        raise ValueError(f"gyro_wander_kind must be one of {WANDER_KINDS}; found {cfg.gyro_wander_kind!r}")
    if cfg.gyro_motion_kind not in MOTION_KINDS:
        raise ValueError(f"gyro_motion_kind must be one of {MOTION_KINDS}; found {cfg.gyro_motion_kind!r}")
    n = t.size
    h = np.deg2rad(heading_true)
    a1, b1, a2, b2 = cfg.gyro_harmonics_deg
    harmonic = a1 * np.sin(h) + b1 * np.cos(h) + a2 * np.sin(2 * h) + b2 * np.cos(2 * h)
    if cfg.gyro_heading_lag_minutes > 0:
        harmonic = first_order_lag(harmonic, cfg.dt, cfg.gyro_heading_lag_minutes * 60.0)
    if cfg.gyro_turn_hysteresis_deg:
        harmonic = harmonic + cfg.gyro_turn_hysteresis_deg * turn_memory(heading_true, cfg.dt)
    if cfg.gyro_wander_kind == "ou":
        wander = ou_process(n, cfg.dt, cfg.gyro_wander_sigma_deg, cfg.gyro_wander_tau_hours * 3600.0, rng)
    elif cfg.gyro_wander_kind == "random_walk":
        wander = random_walk(n, cfg.dt, cfg.gyro_wander_walk_deg_per_sqrt_hour, rng)
    else:
        wander = sinusoid_wander(t, cfg.gyro_wander_sigma_deg, cfg.gyro_wander_n_sinusoids,
                                 cfg.gyro_wander_sinusoid_hours, rng)
    for dday, step in cfg.gyro_restarts:
        wander = wander + step * (t >= (dday - cfg.start_dday) * 86400.0)
    if cfg.gyro_motion_kind == "schuler":
        steaming = cfg.steaming_error_factor * steaming_error_deg(u_ship, lat)
        a_north = np.gradient(u_ship.imag, cfg.dt)
        schuler = schuler_response_deg(a_north, lat, cfg.dt, gain=cfg.schuler_gain,
                                       period_s=cfg.schuler_period_s,
                                       damping_hours=cfg.schuler_damping_hours,
                                       design_lat=cfg.schuler_design_lat)
    else:
        S = steaming_error_deg(u_ship, lat)
        steaming = cfg.steaming_error_factor * S
        settled = settling_lowpass_deg(S, cfg.dt, period_s=cfg.schuler_period_s,
                                       damping_ratio=cfg.gyro_damping_ratio)
        schuler = (cfg.gyro_ballistic_gain - 1.0) * (S - settled)
    noise = rng.standard_normal(n) * cfg.gyro_noise_deg
    total = cfg.gyro_offset_deg + wander + harmonic + steaming + schuler + noise
    return GyroError(total=total, schuler=schuler, steaming=steaming, harmonic=harmonic, wander=wander,
                     noise=noise)
