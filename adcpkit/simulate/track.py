"""Ship schedule and kinematics of a simulated cruise (method notes §9.2).

A meridional line of CTD stations (stop, hold 2-4 h, restart) with transit legs, occasional
sharp turns mid-leg, a fold at ``fold_lat``, and bottom-track runs placed at fixed times during
transit with one gentle course change each. Everything is on a regular grid of step ``cfg.dt``
seconds counted from the cruise start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adcpkit.core.navigation import metres_per_degree
from adcpkit.simulate._noise import ou_process
from adcpkit.simulate.config import SimConfig

__all__ = ["Kinematics", "ensemble_edges", "kinematics", "metres_per_degree"]

DAY = 86400.0


@dataclass(frozen=True)
class Kinematics:
    """True ship motion on the simulation grid (all arrays of length n)."""

    t: np.ndarray  # s since cruise start
    u_ship: np.ndarray  # complex ship velocity over ground at the transducer, m/s (east + i north)
    heading: np.ndarray  # true heading, degrees clockwise from north, unwrapped
    lon: np.ndarray  # transducer longitude, degrees east (continuous)
    lat: np.ndarray  # transducer latitude, degrees north
    bottom_depth: np.ndarray  # m
    leg: np.ndarray  # int, index of the transit leg (changes at each station)
    events: np.ndarray  # structured: time (s), kind (+1 accel, -1 decel, +2 right, -2 left turn)
    bt_windows: np.ndarray  # (n_runs, 2): start, end (s)
    stations: np.ndarray  # (n_stations, 2): arrival, departure (s)


def _bt_windows(cfg: SimConfig) -> np.ndarray:
    rows = []
    for start_dday, n_ens, ens_len in cfg.bt_runs:
        s = round((start_dday - cfg.start_dday) * DAY / cfg.dt) * cfg.dt
        rows.append((s, s + n_ens * ens_len, ens_len))
    return np.array(rows, dtype=float).reshape(-1, 3)


def ensemble_edges(cfg: SimConfig) -> np.ndarray:
    """Ensemble boundaries, s since the cruise start (ensemble k spans ``(e[k], e[k+1]]``).

    Regular ``cfg.ensemble_seconds`` ensembles, replaced inside each bottom-track run by that
    run's ensembles; regular edges closer than 60 s to a run edge are dropped so that no
    ensemble is shorter than a minute.
    """
    total = cfg.duration_days * DAY
    step = cfg.ensemble_seconds
    regular = np.arange(0.0, total + 0.5 * cfg.dt, step)
    keep = np.ones(regular.size, bool)
    fine = []
    for s, e, length in _bt_windows(cfg):
        if s < 0 or e > total:
            continue
        keep &= ~((regular > s - 60.0) & (regular < e + 60.0))
        fine.append(s + length * np.arange(round((e - s) / length) + 1))
    edges = np.concatenate([regular[keep]] + fine)
    edges = np.unique(np.round(edges / cfg.dt) * cfg.dt)
    return edges


def _survey_windows(cfg: SimConfig) -> list[tuple[float, float, int]]:
    """Survey patterns as (start, end, number of turns), s since the cruise start."""
    out = []
    for start_dday, hours, n_turns in cfg.survey_patterns:
        s = round((start_dday - cfg.start_dday) * DAY / cfg.dt) * cfg.dt
        out.append((s, s + hours * 3600.0, int(n_turns)))
    return out


def lawnmower_duration_s(cfg: SimConfig, n_lines: int) -> float:
    """Length of a lawnmower survey of `n_lines` lines, s, with every turn at the slowest rate of
    ``lawnmower_turn_rate_deg_s`` (the window that stations keep clear of)."""
    V = cfg.transit_speed
    slow = min(cfg.lawnmower_turn_rate_deg_s)
    n_pairs = max(int(n_lines) - 1, 0)
    back = 180.0 if n_pairs % 2 else 0.0  # an odd number of U-turns ends on the reverse course
    return (n_lines * cfg.lawnmower_line_km * 1e3 / V
            + n_pairs * (cfg.lawnmower_spacing_km * 1e3 / V + 180.0 / slow) + back / slow + 600.0)


def _lawnmower_windows(cfg: SimConfig) -> list[tuple[float, float, int]]:
    """Lawnmower surveys as (start, end, number of lines), s since the cruise start."""
    out = []
    for start_dday, n_lines in cfg.lawnmower_surveys:
        s = round((start_dday - cfg.start_dday) * DAY / cfg.dt) * cfg.dt
        out.append((s, s + lawnmower_duration_s(cfg, int(n_lines)), int(n_lines)))
    return out


def _lawnmower_knots(cfg: SimConfig, s: float, n_lines: int, base: float, rng) -> tuple[list, list]:
    """Course knots and turn events of one lawnmower survey starting at `s` on course `base`.

    Lines of ``lawnmower_line_km`` at transit speed; between lines a 90° turn, a crossing leg of
    ``lawnmower_spacing_km`` and a second 90° turn the same way (a U-turn: right, right, then
    left, left, ...), each turn at a rate drawn from ``lawnmower_turn_rate_deg_s``; after the last
    line the ship turns back onto `base` (180° when the survey ends on the reverse course).
    """
    V = cfg.transit_speed
    knots, events = [], []
    t = s
    cum = 0.0

    def turn(t0, step):
        rate = rng.uniform(*cfg.lawnmower_turn_rate_deg_s)
        d = abs(step) / rate
        knots.extend([(t0, base + cum), (t0 + d, base + cum + step)])
        events.append((t0 + d / 2, 2 if step > 0 else -2))
        return t0 + d

    for j in range(n_lines):
        t += cfg.lawnmower_line_km * 1e3 / V
        if j == n_lines - 1:
            break
        sign = 1.0 if j % 2 == 0 else -1.0
        t = turn(t, 90.0 * sign)
        cum += 90.0 * sign
        t += cfg.lawnmower_spacing_km * 1e3 / V
        t = turn(t, 90.0 * sign)
        cum += 90.0 * sign
    if cum:
        turn(t, -cum)
    return knots, events


def _overlaps(a0, a1, intervals) -> float | None:
    """End of the first interval overlapping [a0, a1], or None."""
    for b0, b1 in intervals:
        if a0 < b1 and b0 < a1:
            return b1
    return None


def kinematics(cfg: SimConfig, rng: np.random.Generator) -> Kinematics:
    """Build the schedule and integrate the true ship motion.

    Parameters
    ----------
    cfg : SimConfig
        Simulator configuration.
    rng : numpy.random.Generator
        Source of randomness for the schedule, DP jitter and bathymetry.
    """
    total = cfg.duration_days * DAY
    V = cfg.transit_speed
    ramp = cfg.ramp_seconds
    bt = _bt_windows(cfg)
    # stations must keep clear of the BT runs (with ramps and a 10-min margin)
    blocked = [(s - ramp - 600.0, e + 600.0) for s, e, _ in bt]
    surveys = _survey_windows(cfg)
    blocked += [(s - ramp - 600.0, e + 600.0) for s, e, _ in surveys]
    mowing = _lawnmower_windows(cfg)
    blocked += [(s - ramp - 600.0, e + 600.0) for s, e, _ in mowing]

    main = cfg.course_deg
    folded = False
    lat_est = cfg.start_lat + cfg.initial_transit_days * DAY * V * np.cos(np.deg2rad(cfg.course_deg)) / 111e3
    course = main + rng.uniform(-cfg.course_spread_deg, cfg.course_spread_deg)
    spd_k = [(0.0, V)]
    crs_k = [(0.0, course)]
    hdg_k = [(0.0, course)]
    events = []
    stations = []
    t_free = cfg.initial_transit_days * DAY  # earliest time a leg's distance starts to count
    while True:
        dist = rng.uniform(*cfg.leg_km) * 1e3
        leg_start = t_free
        arrival = leg_start + dist / V + ramp / 2
        hold = rng.uniform(*cfg.station_hours) * 3600.0
        while (end := _overlaps(arrival - ramp, arrival + hold + ramp, blocked)) is not None:
            arrival = end + ramp
        departure = arrival + hold
        if departure + ramp > total:
            break
        # a sharp turn mid-leg, clear of the BT runs and the station windows
        t_course = leg_start  # time since which the ship has steamed on `course`
        if rng.uniform() < cfg.turn_probability:
            t_turn = 0.5 * (leg_start + arrival - ramp)
            delta = rng.uniform(*cfg.turn_angle_deg) * rng.choice([-1.0, 1.0])
            dur = abs(delta) / cfg.turn_rate_deg_s
            margin = 3600.0
            if (t_turn - margin > leg_start and t_turn + dur + margin < arrival - ramp
                    and _overlaps(t_turn - margin, t_turn + dur + margin, blocked) is None):
                crs_k += [(t_turn, course), (t_turn + dur, course + delta)]
                hdg_k += [(t_turn, course), (t_turn + dur, course + delta)]
                events.append((t_turn + dur / 2, 2 if delta > 0 else -2))
                lat_est += (t_turn - leg_start) * V * np.cos(np.deg2rad(course)) / 111e3
                course += delta
                t_course = t_turn
        lat_est += (arrival - ramp / 2 - t_course) * V * np.cos(np.deg2rad(course)) / 111e3
        if not folded and ((main % 360 > 270 or main % 360 < 90) and lat_est >= cfg.fold_lat):
            main += 180.0
            folded = True
        # arrival: decelerate, slew into the wind, hold, slew to the new course, accelerate
        new_course = main + rng.uniform(-cfg.course_spread_deg, cfg.course_spread_deg)
        # keep the unwrapped course continuous: choose the equivalent closest to the old one
        new_course = course + ((new_course - course + 180.0) % 360.0 - 180.0)
        off = rng.uniform(-cfg.station_heading_slew_deg, cfg.station_heading_slew_deg)
        slew_in = abs(off) / cfg.slew_rate_deg_s
        slew_out = abs(new_course - course - off) / cfg.slew_rate_deg_s
        spd_k += [(arrival - ramp, V), (arrival, 0.0), (departure, 0.0), (departure + ramp, V)]
        crs_k += [(arrival, course), (departure, new_course)]
        hdg_k += [(arrival, course), (arrival + slew_in, course + off),
                  (max(arrival + slew_in, departure - slew_out), course + off), (departure, new_course)]
        events += [(arrival - ramp / 2, -1), (departure + ramp / 2, +1)]
        stations.append((arrival, departure))
        course = new_course
        t_free = departure + ramp / 2

    # gentle course change in the middle of each BT run
    for s, e, _ in bt:
        if e <= 0 or s >= total:
            continue
        delta = cfg.bt_course_change_deg * rng.choice([-1.0, 1.0])
        dur = abs(delta) / cfg.bt_course_change_rate_deg_s
        t0 = 0.5 * (s + e) - dur / 2
        c_now = np.interp(t0, *np.array(sorted(crs_k)).T)
        crs_k += [(t0, c_now), (t0 + dur, c_now + delta)]
        hdg_k += [(t0, c_now), (t0 + dur, c_now + delta)]
        # the rest of that leg keeps the new course: shift later knots up to the next station
        nxt = [a for a, _ in stations if a > t0 + dur]
        t_next = nxt[0] if nxt else total + 1
        crs_k = [(tk, ck + delta) if t0 + dur < tk < t_next else (tk, ck) for tk, ck in crs_k]
        hdg_k = [(tk, hk + delta) if t0 + dur < tk < t_next else (tk, hk) for tk, hk in hdg_k]

    # survey patterns (lawnmower): equally spaced turns of +δ, +δ, −δ, −δ, ... at transit speed
    # about the line course (stations were kept clear); an odd count turns back after the window
    for s, e, n_turns in surveys:
        if e <= 0 or s >= total or n_turns < 1:
            continue
        delta = cfg.survey_turn_deg
        dur = abs(delta) / cfg.turn_rate_deg_s
        base = float(np.interp(s, *np.array(sorted(crs_k)).T))
        cum = 0.0
        times = [s + j * (e - s) / (n_turns + 1) - dur / 2 for j in range(1, n_turns + 1)]
        signs = [1.0 if (j // 2) % 2 == 0 else -1.0 for j in range(n_turns)]
        if n_turns % 2:
            times.append(e)
            signs.append(None)
        for t0, sign in zip(times, signs):
            step = -cum if sign is None else sign * delta
            d = abs(step) / cfg.turn_rate_deg_s
            crs_k += [(t0, base + cum), (t0 + d, base + cum + step)]
            hdg_k += [(t0, base + cum), (t0 + d, base + cum + step)]
            events.append((t0 + d / 2, 2 if step > 0 else -2))
            cum += step

    # lawnmower surveys (issue 18): 90° turns in pairs, lines `lawnmower_spacing_km` apart
    for s, e, n_lines in mowing:
        if e <= 0 or s >= total or n_lines < 1:
            continue
        base = float(np.interp(s, *np.array(sorted(crs_k)).T))
        knots, turns = _lawnmower_knots(cfg, s, n_lines, base, rng)
        crs_k += knots
        hdg_k += knots
        events += turns

    n = int(round(total / cfg.dt)) + 1
    t = np.arange(n) * cfg.dt
    spd_k.append((total + 1.0, spd_k[-1][1]))
    sk = np.array(sorted(spd_k))
    ck = np.array(sorted(crs_k))
    hk = np.array(sorted(hdg_k))
    speed = np.interp(t, sk[:, 0], sk[:, 1])
    course_t = np.interp(t, ck[:, 0], ck[:, 1])
    heading = np.interp(t, hk[:, 0], hk[:, 1])
    # underway the ship heads along its course; on station the heading knots rule
    crad = np.deg2rad(course_t)
    u_ship = speed * (np.sin(crad) + 1j * np.cos(crad))
    jitter_w = np.clip(1.0 - speed / V, 0.0, 1.0)
    u_ship = u_ship + jitter_w * ou_process(n, cfg.dt, cfg.dp_jitter_sigma, cfg.dp_jitter_tau_s,
                                            rng, complex_valued=True)

    # positions: integrate with metric factors updated with latitude (two passes)
    lat = np.full(n, cfg.start_lat)
    for _ in range(2):
        _, h_y = metres_per_degree(lat)
        lat = cfg.start_lat + np.concatenate([[0.0], np.cumsum(u_ship.imag[1:] * cfg.dt / h_y[1:])])
    h_x, _ = metres_per_degree(lat)
    lon = cfg.start_lon + np.concatenate([[0.0], np.cumsum(u_ship.real[1:] * cfg.dt / h_x[1:])])

    depth = _bathymetry(cfg, t, bt, rng)
    if mowing and cfg.lawnmower_depth_m is not None:
        depth = _survey_bathymetry(cfg, t, lon, lat, u_ship, depth, mowing)
    st = np.array(stations, dtype=float).reshape(-1, 2)
    leg = np.searchsorted(st[:, 0], t) if st.size else np.zeros(n, int)
    ev = np.array(sorted(events), dtype=[("time", "f8"), ("kind", "i1")])
    return Kinematics(t=t, u_ship=u_ship, heading=heading, lon=lon, lat=lat, bottom_depth=depth,
                      leg=leg, events=ev, bt_windows=bt[:, :2], stations=st)


def _survey_bathymetry(cfg: SimConfig, t, lon, lat, u_ship, depth, windows) -> np.ndarray:
    """Water depth over the lawnmower surveys: a slope across the lines, from the first to the
    second value of ``lawnmower_depth_m`` over the survey's width, plus a 10 % undulation along
    them (so the side-lobe cut, and the reference layer under it, changes along the track);
    30-min ramps from the deep ocean before and after."""
    lo, hi = cfg.lawnmower_depth_m
    h_x, h_y = metres_per_degree(lat)
    out = depth.copy()
    ramp = 1800.0
    for s, e, n_lines in windows:
        i0 = int(np.clip(np.searchsorted(t, s), 0, t.size - 1))
        x = (lon - lon[i0]) * h_x[i0]
        y = (lat - lat[i0]) * h_y[i0]
        c0 = np.arctan2(u_ship[i0].real, u_ship[i0].imag)  # course of the first line, clockwise from north
        along = x * np.sin(c0) + y * np.cos(c0)        # metres along the first line
        across = -x * np.cos(c0) + y * np.sin(c0)      # metres to the left of it
        width = max((n_lines - 1) * cfg.lawnmower_spacing_km * 1e3, 1.0)
        frac = np.clip(np.abs(across) / width, 0.0, 1.0)
        line = cfg.lawnmower_line_km * 1e3
        d = (lo + (hi - lo) * frac) * (1.0 + 0.1 * np.sin(2 * np.pi * along / line))
        inside = (t >= s) & (t <= e)
        out[inside] = d[inside]
        for edge, sign in ((s, -1.0), (e, 1.0)):
            near = (sign * (t - edge) > 0) & (sign * (t - edge) < ramp)
            w = np.abs(t[near] - edge) / ramp
            j = int(np.clip(np.searchsorted(t, edge), 0, t.size - 1))
            out[near] = d[j] + (depth[near] - d[j]) * w
    return out


def _bathymetry(cfg: SimConfig, t: np.ndarray, bt: np.ndarray, rng) -> np.ndarray:
    """Deep ocean everywhere, shelf-like depths during the BT runs, steep slopes around them."""
    lo, hi = cfg.deep_depth_m
    knots = np.arange(0.0, t[-1] + 6 * 3600.0, 6 * 3600.0)
    depth = np.interp(t, knots, rng.uniform(lo, hi, knots.size))
    edge = cfg.bt_range_m[1] + 100.0
    slope = 1800.0
    for s, e, _ in bt:
        base = rng.uniform(*cfg.bt_run_depth_m)
        amp = 0.1 * base
        inside = (t > s - cfg.dt) & (t <= e + cfg.dt)
        depth[inside] = base + amp * np.sin(2 * np.pi * (t[inside] - s) / max(e - s, 1.0))
        before = (t > s - slope) & (t <= s - cfg.dt)
        after = (t > e + cfg.dt) & (t < e + slope)
        depth[before] = edge + (depth[before] - edge) * (s - t[before]) / slope
        depth[after] = edge + (depth[after] - edge) * (t[after] - e) / slope
    return depth
