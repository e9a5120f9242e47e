"""Simulated sensors: ADCP ensembles, bottom track, GPS fixes, gyro and attitude streams.

Measurement model (method notes §2.2, eq. 2.1):
``U_meas = (1/A)·e^{−i(φ + ε)}·U_rel`` for water velocity relative to the ship and
``U_bt = (1/A_bt)·e^{−i(φ + ε)}·U_ship`` for bottom track, averaged over each ensemble using the
gyro heading at each time step; ensemble noise is the single-ping noise over √(good pings).
The accurate heading is ``h_acc = h_true + β + noise``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adcpkit.simulate._noise import block_mean, circular_mean_deg, ou_process
from adcpkit.simulate.config import SimConfig
from adcpkit.simulate.track import Kinematics, metres_per_degree

__all__ = ["Ensembles", "ensembles_from_edges", "adcp_profiles", "bottom_track", "gps_fixes", "gps_error_1s",
           "attitude_stream", "attitude_ensemble_means", "bin_depths"]


@dataclass(frozen=True)
class Ensembles:
    """Ensemble bookkeeping: ensemble k averages grid points ``start[k] : start[k] + count[k]``."""

    t_start: np.ndarray  # s since cruise start
    t_end: np.ndarray
    start: np.ndarray  # grid index of the first point in the ensemble
    count: np.ndarray  # grid points in the ensemble

    @property
    def length(self) -> np.ndarray:
        return self.t_end - self.t_start


def ensembles_from_edges(edges: np.ndarray, dt: float) -> Ensembles:
    """Ensembles ``(edges[k], edges[k+1]]`` on a grid of step `dt`."""
    idx = np.round(edges / dt).astype(np.int64)
    return Ensembles(t_start=edges[:-1], t_end=edges[1:], start=idx[:-1] + 1, count=np.diff(idx))


def bin_depths(cfg: SimConfig) -> np.ndarray:
    """Depth of bin centres, m (transducer depth + blank + half a bin, then one bin each)."""
    return cfg.transducer_depth_m + cfg.blank_m + cfg.bin_m * (np.arange(cfg.n_bins) + 0.5)


def _phase_factor(cfg: SimConfig, eps_deg: np.ndarray, amplitude: float) -> np.ndarray:
    return np.exp(-1j * np.deg2rad(cfg.transducer_phase_deg + eps_deg)) / amplitude


def adcp_profiles(cfg: SimConfig, kin: Kinematics, ocean, eps_deg: np.ndarray, ens: Ensembles,
                  rng: np.random.Generator):
    """Ensemble-mean measured water velocity relative to the ship, per bin, and percent good.

    Returns
    -------
    (U, pg) : complex array (n_ens, n_bins) with NaN where no good pings, int8 array
    """
    z = bin_depths(cfg)
    r0, r1 = cfg.reference_bins
    z_ref = z[r0 - 1 : r1].mean()
    R = _phase_factor(cfg, eps_deg, cfg.amplitude)
    m1 = block_mean(R * (ocean.reference - kin.u_ship), ens.start, ens.count)
    m3 = block_mean(R * ocean.shear, ens.start, ens.count)
    U = m1[:, None] + m3[:, None] * (z - z_ref)[None, :]
    if cfg.amplitude_slope_per_100m:  # optional depth-dependent scale; off by default
        U = U / (1.0 + cfg.amplitude_slope_per_100m * (z - z_ref)[None, :] / 100.0)

    # percent good: 100 % down to bin pg_full_bins, linear to 0 at pg_range_m; -10 % underway;
    # side-lobe contamination below sidelobe_fraction of the water depth
    rng_m = z - cfg.transducer_depth_m
    full = rng_m[cfg.pg_full_bins - 1]
    pg0 = np.clip(100.0 * (cfg.pg_range_m - rng_m) / (cfg.pg_range_m - full), 0.0, 100.0)
    speed = block_mean(np.abs(kin.u_ship), ens.start, ens.count)
    depth = block_mean(kin.bottom_depth, ens.start, ens.count)
    pg = pg0[None, :] - cfg.pg_underway_drop * (speed[:, None] > 2.0)
    pg = pg + rng.normal(0.0, 2.0, pg.shape)
    pg = np.clip(np.round(pg), 0, 100)
    sidelobe = z[None, :] > cfg.transducer_depth_m + cfg.sidelobe_fraction * (depth[:, None] - cfg.transducer_depth_m)
    pg[sidelobe] = 0
    pg[pg0[None, :].repeat(pg.shape[0], 0) <= 0] = 0

    n_ping = ens.length / cfg.ping_interval_s
    n_good = n_ping[:, None] * pg / 100.0
    with np.errstate(divide="ignore", invalid="ignore"):
        sigma = cfg.ping_noise / np.sqrt(n_good)
    e = rng.standard_normal((2,) + U.shape + (1,))[..., 0]
    if cfg.bin_noise_ma:
        b = cfg.bin_noise_ma
        e[:, :, 1:] = (e[:, :, 1:] + b * e[:, :, :-1]) / np.sqrt(1 + b * b)
    U = U + sigma * (e[0] + 1j * e[1])
    U[n_good < 1.0] = np.nan + 1j * np.nan
    return U, pg.astype(np.int8), depth


def bottom_track(cfg: SimConfig, kin: Kinematics, eps_deg: np.ndarray, ens: Ensembles,
                 depth: np.ndarray, rng: np.random.Generator):
    """Ensemble-mean BT ship velocity over ground and BT depth; NaN outside the BT range.

    Returns
    -------
    (U_bt, bt_depth) : complex array (n_ens,), float array (n_ens,)
    """
    R = _phase_factor(cfg, eps_deg, cfg.amplitude * cfg.amplitude_bt_ratio)
    U = block_mean(R * kin.u_ship, ens.start, ens.count)
    n_ping = ens.length / cfg.ping_interval_s
    sigma = cfg.bt_ping_noise / np.sqrt(n_ping)
    U = U + sigma * (rng.standard_normal(U.size) + 1j * rng.standard_normal(U.size))
    dmin = np.minimum.reduceat(kin.bottom_depth[: ens.start[-1] + ens.count[-1]], ens.start)
    dmax = np.maximum.reduceat(kin.bottom_depth[: ens.start[-1] + ens.count[-1]], ens.start)
    lo, hi = cfg.bt_range_m
    valid = (dmin >= lo) & (dmax <= hi)
    bt_depth = depth - cfg.transducer_depth_m + rng.normal(0.0, 1.0, depth.size)
    U[~valid] = np.nan + 1j * np.nan
    bt_depth[~valid] = np.nan
    return U, bt_depth


def gps_fixes(cfg: SimConfig, kin: Kinematics, stamps: np.ndarray, rng: np.random.Generator):
    """GPS antenna fixes at the recorded time stamps `stamps` (s since start).

    The position of a fix stamped ``t`` is the antenna position at ``t + clock_offset_s``
    (+ jitter), plus an AR(1) position error per component and optional outliers. The antenna
    sits at ``−lever_arm`` (starboard, forward) from the transducer.

    Returns
    -------
    (lon, lat) : arrays of degrees
    """
    dx, dy = cfg.lever_arm_m
    h = np.deg2rad(kin.heading)
    off_e = dx * np.cos(h) + dy * np.sin(h)  # ADCP relative to antenna, east, m
    off_n = -dx * np.sin(h) + dy * np.cos(h)
    h_x, h_y = metres_per_degree(kin.lat)
    ant_lon = kin.lon - off_e / h_x
    ant_lat = kin.lat - off_n / h_y
    when = stamps + cfg.clock_offset_s
    if cfg.clock_jitter_s:
        when = when + rng.normal(0.0, cfg.clock_jitter_s, stamps.size)
    when = np.clip(when, kin.t[0], kin.t[-1])
    lon = np.interp(when, kin.t, ant_lon)
    lat = np.interp(when, kin.t, ant_lat)
    if cfg.gps_noise_model == "ar1":
        # AR(1) error on the grid, sampled at the stamps
        err = ou_process(kin.t.size, kin.t[1] - kin.t[0], cfg.gps_sigma_m, cfg.gps_tau_s, rng,
                         complex_valued=True)
        idx = np.clip(np.round(stamps / (kin.t[1] - kin.t[0])).astype(np.int64), 0, kin.t.size - 1)
        e = err[idx]
    else:
        k = np.clip(np.round(stamps).astype(np.int64), 0, None)
        e = gps_error_1s(cfg, int(k.max()) + 1, rng)[k]
    if cfg.gps_outlier_probability:
        hit = rng.uniform(size=stamps.size) < cfg.gps_outlier_probability
        e = e + hit * cfg.gps_outlier_sigma_m * (rng.standard_normal(stamps.size)
                                                 + 1j * rng.standard_normal(stamps.size))
    fx, fy = metres_per_degree(lat)
    return lon + e.real / fx, lat + e.imag / fy


def gps_error_1s(cfg: SimConfig, n: int, rng: np.random.Generator) -> np.ndarray:
    """Fix error at the `n` seconds 0, 1, …, n − 1 after the cruise start, complex metres (east +
    i·north), for the ``gps_noise_model`` forms other than "ar1" (:class:`SimConfig`).

    "white+ar1": an AR(1) of ``gps_sigma_m``, ``gps_tau_s`` plus white noise of
    ``gps_white_sigma_m`` per fix. "powerlaw": Gaussian noise with the spectrum
    ``(f² + f₀²)^(−α/2)``, ``f₀ = 1/(2π·gps_tau_s)``, ``α = gps_noise_exponent`` (α = 2 is the
    AR(1)'s Lorentzian; α = 1 a flicker-like noise whose slow part persists for hours), made by
    filtering white noise in the frequency domain and scaled to ``gps_sigma_m`` per component.
    """
    model = cfg.gps_noise_model
    if model == "white+ar1":
        e = ou_process(n, 1.0, cfg.gps_sigma_m, cfg.gps_tau_s, rng, complex_valued=True)
        return e + cfg.gps_white_sigma_m * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    if model == "powerlaw":
        m = 1 << int(np.ceil(np.log2(2 * n)))           # padded: no wrap-around correlation
        f = np.fft.rfftfreq(m, d=1.0)
        f0 = 1.0 / (2 * np.pi * cfg.gps_tau_s)
        gain = (f ** 2 + f0 ** 2) ** (-cfg.gps_noise_exponent / 4.0)
        # var of irfft(rfft(w)·g) for unit white w: the two-sided sum of g², over m (Parseval)
        scale = cfg.gps_sigma_m / np.sqrt((gain[0] ** 2 + 2 * np.sum(gain[1:-1] ** 2) + gain[-1] ** 2) / m)
        out = [np.fft.irfft(np.fft.rfft(rng.standard_normal(m)) * gain, m)[:n] * scale for _ in range(2)]
        return out[0] + 1j * out[1]
    raise ValueError(f"gps_noise_model must be 'ar1', 'white+ar1' or 'powerlaw'; found {model!r}")


def _gap_intervals(cfg: SimConfig, total: float, rng: np.random.Generator) -> np.ndarray:
    """Attitude outages (start, end), s since start: offline period, short, long and forced gaps."""
    gaps = []
    day = 86400.0
    online = 0.0
    if cfg.attitude_online_dday is not None:
        online = (cfg.attitude_online_dday - cfg.start_dday) * day
        if online > 0:
            gaps.append((0.0, online))
    lo = min(max(online, 0.0), total)  # attitude online after the cruise ended: no gaps after it
    span = total - lo
    n_short = rng.poisson(cfg.short_gaps_per_day * span / day) if span > 0 else 0
    starts = rng.uniform(lo, total, n_short)
    lengths = rng.exponential(cfg.short_gap_mean_minutes * 60.0, n_short)
    gaps += list(zip(starts, starts + lengths))
    for _ in range(cfg.n_long_gaps):
        length = rng.uniform(*cfg.long_gap_hours) * 3600.0
        s = rng.uniform(lo, max(total - length, lo + 1.0))
        gaps.append((s, s + length))
    for d0, d1 in cfg.forced_gaps_dday:
        gaps.append(((d0 - cfg.start_dday) * day, (d1 - cfg.start_dday) * day))
    g = np.array(sorted(gaps), dtype=float).reshape(-1, 2)
    return np.clip(g, 0.0, total)


def attitude_stream(cfg: SimConfig, kin: Kinematics, h_gyro: np.ndarray, ens: Ensembles,
                    rng: np.random.Generator) -> dict:
    """GPS-attitude heading samples with QC fields, gaps, outliers and reacquisitions.

    The heading error is white (``attitude_noise_deg``) plus an optional AR(1) multipath
    (``attitude_multipath_deg``, e-folding ``attitude_multipath_tau_s``).

    Returns a dict with the sample times (s), accurate and gyro headings (degrees), the QC
    fields, the validity of each sample by its QC fields, the ensemble circular mean of the
    valid samples (NaN where fewer than ``attitude_valid_fraction`` of the expected samples are
    valid) and the gap intervals.
    """
    total = kin.t[-1]
    ts = np.arange(0.0, total, 1.0 / cfg.attitude_rate_hz)
    gaps = _gap_intervals(cfg, total, rng)
    present = np.ones(ts.size, bool)
    since_gap = np.full(ts.size, np.inf)
    for g0, g1 in gaps:
        i0, i1 = np.searchsorted(ts, [g0, g1])
        present[i0:i1] = False
        j1 = np.searchsorted(ts, g1 + cfg.reacquisition_seconds)
        since_gap[i1:j1] = np.minimum(since_gap[i1:j1], ts[i1:j1] - g1)
    h_true = np.interp(ts, kin.t, kin.heading)
    gyro = np.interp(ts, kin.t, h_gyro)
    acc = h_true + cfg.antenna_offset_deg + rng.normal(0.0, cfg.attitude_noise_deg, ts.size)
    # multipath: AR(1) error at the stream rate (none by default, and then no draw)
    acc += ou_process(ts.size, 1.0 / cfg.attitude_rate_hz, cfg.attitude_multipath_deg,
                      cfg.attitude_multipath_tau_s, rng)
    n = ts.size
    outlier = rng.uniform(size=n) < cfg.qc_outlier_fraction
    acc[outlier] += rng.uniform(*cfg.qc_outlier_deg, outlier.sum()) * rng.choice([-1.0, 1.0], outlier.sum())
    flagged = outlier & (rng.uniform(size=n) >= cfg.qc_outlier_unflagged_fraction)
    reacq = np.isfinite(since_gap)
    acc[reacq] += rng.uniform(1.0, 5.0, reacq.sum())
    out = {"time": ts, "heading": acc % 360.0, "gyro_heading": gyro % 360.0, "gaps": gaps}
    if cfg.attitude_kind == "ashtech":
        mrms = np.abs(rng.normal(0.003, 0.001, n))
        brms = np.abs(rng.normal(0.03, 0.01, n))
        which = rng.uniform(size=n) < 0.5
        mrms[flagged & which] = rng.uniform(0.02, 0.1, (flagged & which).sum())
        brms[flagged & ~which] = rng.uniform(0.25, 1.0, (flagged & ~which).sum())
        out.update(mrms=mrms, brms=brms, reacq=reacq.astype(np.int8))
        valid = (mrms <= 0.015) & (brms <= 0.2) & ~reacq
    elif cfg.attitude_kind == "posmv":
        acc_h = np.abs(rng.normal(0.012, 0.002, n))
        acc_h[flagged] = rng.uniform(0.03, 0.2, flagged.sum())
        gams = np.ones(n, np.int8)
        gams[reacq] = 0
        out.update(acc_heading=acc_h, gams=gams)
        valid = (acc_h <= 0.02) & (gams > 0)
    else:
        raise ValueError(f"attitude_kind must be 'ashtech' or 'posmv'; found {cfg.attitude_kind!r}")
    valid &= present
    out["present"] = present
    out["valid"] = valid
    out["ensemble_mean"], out["ensemble_count"] = attitude_ensemble_means(cfg, ts, out["heading"], valid, ens)
    return out


def attitude_ensemble_means(cfg: SimConfig, ts: np.ndarray, heading: np.ndarray, valid: np.ndarray,
                            ens: Ensembles) -> tuple[np.ndarray, np.ndarray]:
    """Ensemble circular means of the valid attitude samples (what an acquisition system records
    per ensemble), degrees, NaN where fewer than ``attitude_valid_fraction`` of the expected
    samples are valid; and the counts."""
    k = np.searchsorted(ens.t_end, ts, side="left")
    inside = (k < ens.t_end.size) & (ts > ens.t_start[np.minimum(k, ens.t_end.size - 1)])
    sel = valid & inside
    zs = np.exp(1j * np.deg2rad(heading[sel]))
    n_ens = ens.t_end.size
    cnt = np.bincount(k[sel], minlength=n_ens)
    sre = np.bincount(k[sel], weights=zs.real, minlength=n_ens)
    sim = np.bincount(k[sel], weights=zs.imag, minlength=n_ens)
    expected = ens.length * cfg.attitude_rate_hz
    mean = np.rad2deg(np.arctan2(sim, sre)) % 360.0
    mean[cnt < cfg.attitude_valid_fraction * expected] = np.nan
    return mean, cnt


def gyro_ensemble_heading(h_gyro: np.ndarray, ens: Ensembles) -> np.ndarray:
    """Ensemble circular mean of the gyro heading, degrees in [0, 360)."""
    return circular_mean_deg(h_gyro, ens.start, ens.count)
