"""Configuration of the cruise simulator and its presets.

Every default follows ``method-notes.md`` §9 ("Simulator design"); the field comments give the
section. :data:`PRESETS` holds the overrides of each named preset relative to the ``p10``
defaults.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["SimConfig", "PRESETS", "config_from_preset", "SCHULER_PERIOD_S", "OMEGA_R",
           "GYRO_FAMILY_FIELDS"]

# Standard constants (method notes §9.3): R = 6.371e6 m, g = 9.81 m/s2, Omega = 7.2921e-5 1/s.
EARTH_RADIUS_M = 6.371e6
GRAVITY = 9.81
OMEGA_EARTH = 7.2921e-5
SCHULER_PERIOD_S = 2 * 3.141592653589793 * (EARTH_RADIUS_M / GRAVITY) ** 0.5  # 5063 s = 84.4 min
OMEGA_R = 464.6  # m/s, Earth's rotation speed at the equator, as in the steaming-error formula


@dataclass(frozen=True)
class SimConfig:
    """All parameters of a simulated cruise (defaults: the ``p10`` preset).

    Angles are degrees, lengths metres, times seconds unless the name says otherwise.
    Headings and courses are clockwise from true north; the misalignment ``transducer_phase_deg``
    and the antenna offset ``antenna_offset_deg`` follow method notes §2.2 (φ counter-clockwise
    from the gyro forward axis to the transducer forward axis; β = h_accurate − h_true).
    """

    # --- identity and clock (§9.2)
    cruise_id: str = "p10sim"
    yearbase: int = 1993
    start_dday: float = 283.0
    duration_days: float = 30.0
    dt: float = 1.0  # kinematic grid step, s (§9.2: 1 s; 5 s adequate)
    ensemble_seconds: float = 300.0
    # BT runs: (start dday, number of ensembles, ensemble length s), [P10] Table 3
    bt_runs: tuple[tuple[float, int, float], ...] = (
        (284.556308, 21, 300.0),
        (284.865752, 48, 60.0),
        (312.11056, 71, 60.0),
        (312.196563, 163, 60.0),
    )
    bt_run_depth_m: tuple[float, float] = (150.0, 350.0)
    deep_depth_m: tuple[float, float] = (4000.0, 6000.0)
    bt_course_change_deg: float = 40.0
    bt_course_change_rate_deg_s: float = 0.05
    # survey patterns: (start dday, duration h, number of turns) at transit speed, the turns of
    # `survey_turn_deg` (positive: clockwise) at `turn_rate_deg_s`, equally spaced; stations keep
    # clear. Off by default. Combine with `forced_gaps_dday` to put an attitude gap over one.
    survey_patterns: tuple[tuple[float, float, int], ...] = ()
    survey_turn_deg: float = 90.0
    # lawnmower surveys (issue 18): (start dday, number of lines) at transit speed; lines of
    # `lawnmower_line_km` joined by crossing legs of `lawnmower_spacing_km` between pairs of 90°
    # turns (right, right, left, left, ...; a pair ~20 min apart at 6 m/s) at rates drawn from
    # `lawnmower_turn_rate_deg_s` (the lines are then spacing + 2 turn radii apart); the ship turns
    # back onto its course after the last line; stations keep clear. `lawnmower_depth_m`
    # (shallow, deep) puts the survey over a slope, so the side-lobe cut moves through the
    # reference layer (None: the deep ocean). Off by default.
    lawnmower_surveys: tuple[tuple[float, int], ...] = ()
    lawnmower_line_km: float = 28.0
    lawnmower_spacing_km: float = 6.0
    lawnmower_turn_rate_deg_s: tuple[float, float] = (0.2, 0.45)
    lawnmower_depth_m: tuple[float, float] | None = None

    # --- track and schedule (§9.2)
    start_lon: float = 149.0
    start_lat: float = -5.0
    course_deg: float = 355.0
    course_spread_deg: float = 10.0
    fold_lat: float = 40.0
    transit_speed: float = 6.0
    ramp_seconds: float = 300.0
    leg_km: tuple[float, float] = (45.0, 65.0)
    # [ASSUMPTION, tuned] the notes give U(2, 4) h; with it a month holds ~270 events, above the
    # 200-260 band of the notes' own estimate ("~250 events/month"); U(2.5, 4.5) h gives ~250.
    station_hours: tuple[float, float] = (2.5, 4.5)
    initial_transit_days: float = 1.5
    dp_jitter_sigma: float = 0.05
    dp_jitter_tau_s: float = 600.0
    station_heading_slew_deg: float = 90.0
    slew_rate_deg_s: float = 0.5
    turn_probability: float = 0.25
    turn_angle_deg: tuple[float, float] = (70.0, 120.0)
    turn_rate_deg_s: float = 0.5

    # --- gyro error (§9.3)
    gyro_offset_deg: float = 0.7
    gyro_wander_sigma_deg: float = 0.3
    gyro_wander_tau_hours: float = 12.0
    gyro_harmonics_deg: tuple[float, float, float, float] = (0.3, -0.2, 0.1, 0.05)  # a1, b1, a2, b2
    steaming_error_factor: float = 0.3  # k_s
    schuler_gain: float = 1.0  # K
    schuler_period_s: float = SCHULER_PERIOD_S
    schuler_damping_hours: float = 1.5
    schuler_design_lat: float | None = None  # set (e.g. 40) for T_S(lat) = T_S sqrt(cos lat_d / cos lat)
    gyro_noise_deg: float = 0.02
    # gyro-error families of other forms (issue 18 §2); the defaults are the §9.3 model above.
    # Wander: "ou" (gyro_wander_sigma_deg, gyro_wander_tau_hours), "random_walk" (variance
    # growing linearly from 0 at the start, gyro_wander_walk_deg_per_sqrt_hour) or "sinusoids"
    # (gyro_wander_n_sinusoids of equal amplitude, total rms gyro_wander_sigma_deg, periods
    # log-uniform in gyro_wander_sinusoid_hours, random phases).
    gyro_wander_kind: str = "ou"
    gyro_wander_walk_deg_per_sqrt_hour: float = 0.1
    gyro_wander_n_sinusoids: int = 3
    gyro_wander_sinusoid_hours: tuple[float, float] = (6.0, 48.0)
    # Motion errors: "schuler" (k_s·S at once + the Schuler oscillation driven by the north
    # acceleration, gain schuler_gain) or "settling": the spin axis follows the settling
    # meridian through the damped Schuler dynamics (natural period schuler_period_s, damping
    # ratio gyro_damping_ratio), deflected at once by gyro_ballistic_gain × the change of
    # steaming error (1: matched, no transient); the output error is
    # k_s·S + (b − 1)·(S − L_ζ S) with L_ζ the second-order low-pass (schuler_gain unused).
    # k_s = 1, b = 0: the whole steaming error reaches the gyro through its dynamics.
    gyro_motion_kind: str = "schuler"
    gyro_damping_ratio: float = 0.5
    gyro_ballistic_gain: float = 1.0
    # heading-dependent error with lag (first-order, e-folding minutes; 0: at once) and a
    # hysteresis offset +h after right turns, -h after left turns (held until the next turn)
    gyro_heading_lag_minutes: float = 0.0
    gyro_turn_hysteresis_deg: float = 0.0
    # gyro restarts: (dday, step in degrees) - the error steps by that much at that time
    gyro_restarts: tuple[tuple[float, float], ...] = ()
    # diagnostics (off by default): also store the ensemble means of the gyro error's wander,
    # heading-harmonic and white-noise parts in the truth (the Schuler and steaming parts are
    # always there), so a gap fill's error can be decomposed by component
    truth_gyro_components: bool = False

    # --- accurate (GPS-attitude) heading (§9.4)
    attitude_kind: str = "ashtech"  # "ashtech" (mrms/brms/reacq) or "posmv" (acc_heading/gams)
    antenna_offset_deg: float = 0.30  # beta
    attitude_noise_deg: float = 0.05
    # multipath: AR(1) attitude heading error on top of the white noise (issue 18 §2), sd
    # degrees and e-folding time s; 0 (default): none
    attitude_multipath_deg: float = 0.0
    attitude_multipath_tau_s: float = 120.0
    attitude_rate_hz: float = 2.0
    attitude_online_dday: float | None = 285.0
    short_gaps_per_day: float = 2.0
    short_gap_mean_minutes: float = 30.0
    n_long_gaps: int = 5
    long_gap_hours: tuple[float, float] = (8.0, 16.0)
    forced_gaps_dday: tuple[tuple[float, float], ...] = ((312.100, 312.133), (312.190, 312.264))
    qc_outlier_fraction: float = 0.005
    qc_outlier_deg: tuple[float, float] = (1.0, 5.0)
    qc_outlier_unflagged_fraction: float = 0.2  # share of outliers the QC fields miss (despiker)
    reacquisition_seconds: float = 10.0  # samples flagged (and biased) after each gap
    attitude_valid_fraction: float = 0.5  # ensemble mean needs this share of samples valid
    attitude_output_interval_s: float | None = 10.0  # stored raw stream interval; None: not stored

    # --- GPS fixes (§9.5)
    fix_interval_s: float | None = None  # None: one fix per ensemble end (SA era)
    gps_sigma_m: float = 30.0
    gps_tau_s: float = 180.0
    gps_outlier_probability: float = 0.0
    gps_outlier_sigma_m: float = 150.0
    # form of the fix error (issue 18): "ar1" (default: an AR(1) of gps_sigma_m, gps_tau_s on the
    # kinematic grid, as above); "white+ar1" (on a 1-s grid: that AR(1) plus white noise of
    # gps_white_sigma_m per 1-s fix); "powerlaw" (on a 1-s grid: spectrum ∝ (f² + f₀²)^(−α/2),
    # f₀ = 1/(2π gps_tau_s), α = gps_noise_exponent, std gps_sigma_m per component)
    gps_noise_model: str = "ar1"
    gps_white_sigma_m: float = 0.0
    gps_noise_exponent: float = 1.0
    clock_offset_s: float = 0.0  # fix stamped t was taken at t + clock_offset_s
    clock_jitter_s: float = 0.0
    lever_arm_m: tuple[float, float] = (0.0, 0.0)  # ADCP relative to GPS antenna: starboard, forward

    # --- ADCP (§9.6)
    instrument: str = "nb150"
    n_bins: int = 60
    bin_m: float = 8.0
    blank_m: float = 4.0
    transducer_depth_m: float = 5.0
    ping_interval_s: float = 1.3
    ping_noise: float = 0.30  # m/s per horizontal component per bin, single ping
    bin_noise_ma: float = 0.28  # MA(1) coefficient between adjacent bins: 16-bin independence 0.67
    pg_full_bins: int = 25
    pg_range_m: float = 350.0
    pg_underway_drop: float = 10.0
    sidelobe_fraction: float = 0.85
    bt_ping_noise: float = 0.05
    bt_range_m: tuple[float, float] = (40.0, 450.0)
    reference_bins: tuple[int, int] = (5, 20)  # 1-based, for the truth's ocean reference velocity

    # --- truth calibration (§9.6)
    amplitude: float = 0.9922
    transducer_phase_deg: float = 2.184
    amplitude_bt_ratio: float = 1.003
    # Optional depth-dependent water-track scale (off by default): A(z) = A·(1 + s·(z − z_ref)/100 m),
    # s = amplitude_slope_per_100m (e.g. 0.003 for 0.3 %/100 m), z_ref the reference-layer centre
    # (reference_bins), so the reference-layer A stays `amplitude`.
    amplitude_slope_per_100m: float = 0.0

    # --- ocean (§9.6)
    band_amplitude: float = 0.15
    band_wavelength_deg: float = 10.0
    n_eddy_waves: int = 40
    eddy_wavelength_km: tuple[float, float] = (80.0, 300.0)
    eddy_drift_west: float = 0.05
    eddy_rms: float = 0.15
    tide_m2_barotropic: float = 0.02
    tide_k1_barotropic: float = 0.01
    tide_m2_internal: float = 0.05
    internal_tide_scale_km: float = 150.0
    inertial_amplitude: float = 0.05
    inertial_min_lat: float = 5.0
    small_scale_sigma: float = 0.02
    small_scale_tau_s: float = 1800.0
    shear_sigma: float = 1e-3  # 1/s, random per leg
    # form of the ocean variability (issue 18): "modes" (default: the n_eddy_waves plane waves and
    # the small-scale OU process above); "spectrum": eddies from ocean_spectrum_waves nondivergent
    # plane waves with wavelengths log-spaced over ocean_spectrum_wavelength_km and a wavenumber
    # spectrum E(k) ∝ k^(−ocean_spectrum_slope) (rms eddy_rms per component, drifting west at
    # eddy_drift_west), and a time-varying part with a frequency spectrum ∝ ω^(−2) from the
    # inertial frequency (at least 1/day) to 1/(10 min) (internal-wave-like, rms small_scale_sigma)
    ocean_model: str = "modes"
    ocean_spectrum_waves: int = 400
    ocean_spectrum_wavelength_km: tuple[float, float] = (2.0, 500.0)
    ocean_spectrum_slope: float = 2.5

    def replace(self, **changes) -> SimConfig:
        """Return a copy with `changes` applied; unknown names raise ``TypeError``."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise TypeError(f"unknown simulator parameter(s) {sorted(unknown)}; "
                            "see adcpkit.simulate.SimConfig for the names")
        return dataclasses.replace(self, **changes)


#: The fields of the gyro-error families and of the attitude multipath (issue 18 §2): recorded
#: in a truth's ``config_json`` only when not at their default, so that a default run records
#: the configuration the shipped samples record.
GYRO_FAMILY_FIELDS = ("gyro_wander_kind", "gyro_wander_walk_deg_per_sqrt_hour",
                      "gyro_wander_n_sinusoids", "gyro_wander_sinusoid_hours", "gyro_motion_kind",
                      "gyro_damping_ratio", "gyro_ballistic_gain", "gyro_heading_lag_minutes",
                      "gyro_turn_hysteresis_deg", "gyro_restarts", "attitude_multipath_deg",
                      "attitude_multipath_tau_s")


PRESETS: dict[str, dict] = {
    # P10-like month: NB150, 5-min ensembles (1-min in BT runs 2-4), SA-era GPS at ensemble ends,
    # Ashtech online from dday 285 with gaps. The defaults of SimConfig.
    "p10": {},
    # Modern cruise: OS75 narrowband, 1-s GPS, POSMV-like attitude, modern noise (§9.5-9.7).
    "modern": dict(
        cruise_id="modernsim",
        yearbase=2024,
        start_dday=150.0,
        duration_days=2.5,
        bt_runs=((150.05, 40, 300.0),),
        bt_run_depth_m=(200.0, 600.0),
        start_lon=-158.0,
        start_lat=21.0,
        course_deg=5.0,
        initial_transit_days=0.0,
        gyro_wander_sigma_deg=0.2,
        attitude_kind="posmv",
        antenna_offset_deg=-0.45,
        attitude_noise_deg=0.02,
        attitude_rate_hz=1.0,
        attitude_online_dday=None,
        short_gaps_per_day=1.0,
        short_gap_mean_minutes=10.0,
        n_long_gaps=0,
        forced_gaps_dday=(),
        qc_outlier_fraction=0.002,
        reacquisition_seconds=5.0,
        attitude_output_interval_s=1.0,
        fix_interval_s=1.0,
        gps_sigma_m=3.0,
        gps_tau_s=60.0,
        instrument="os75nb",
        n_bins=70,
        bin_m=16.0,
        blank_m=8.0,
        transducer_depth_m=6.0,
        ping_interval_s=2.8,
        ping_noise=0.30,
        pg_full_bins=30,
        pg_range_m=800.0,
        bt_range_m=(40.0, 1000.0),
        amplitude=1.0061,
        transducer_phase_deg=-1.35,
        small_scale_sigma=0.035,
    ),
}
# Turn-rich survey cruise (issue 18): the modern cruise with 2-min ensembles and a lawnmower
# survey of 10 lines (18 turns in pairs 20 min apart at 0.2-0.45 deg/s, and the turn back) over a
# 250-600 m slope, a 29-m lever arm and A varying by 0.3 % per 100 m.
PRESETS["lawnmower"] = dict(
    PRESETS["modern"],
    cruise_id="lawnmowersim",
    duration_days=2.0,
    ensemble_seconds=120.0,
    bt_runs=(),
    lawnmower_surveys=((150.25, 10),),
    lawnmower_depth_m=(250.0, 600.0),
    lever_arm_m=(1.0, -29.0),
    amplitude_slope_per_100m=0.003,
)


def config_from_preset(preset: str = "p10", **overrides) -> SimConfig:
    """Build a :class:`SimConfig` from a named preset and keyword overrides.

    Parameters
    ----------
    preset : {"p10", "modern", "lawnmower"}
        Named preset.
    **overrides
        Any :class:`SimConfig` field.
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {sorted(PRESETS)}")
    return SimConfig().replace(**PRESETS[preset]).replace(**overrides)
