"""A plain water-track calibration written from the method notes alone (§1, §2.3, §5.4-5.7, §10.1).

A second implementation to hold adcpkit's water track against (issue 18 §3): no adcpkit
internals, only numpy and the cruise Dataset's variables (docs/data-model.md). It runs the
CODAS recipe on the ensembles **as recorded**: reference layer bins 5-20 with pg >= 30
(``U_R = -S``); positions at the ensemble ends (interpolated from ``fix_*`` when the cruise has
them); local metres by the American Practical Navigator factors; windows of 9 ensembles, sets
1-3 and 6-8; +1/-1 on a set-mean speed change > 3 m/s, +-2 on a course change > 60 deg at
>= 2 m/s; gaps > dtmax reject; the largest step |U_R[j+1] - U_R[j]| of the window must be the
middle one; jump ahead 9 after an event; ``z = dU_GPS/dU_R`` (5.1); edit amplitude +-0.04 and
phase +-3 deg about the medians and ``mvar < 0.05`` (the variance of ``V_k + S_k`` over the
window, minimised over fix time shifts of +-120 s in 2.5-s steps, §5.6); the edited mean and
``s/sqrt(N)``.
"""

from __future__ import annotations

import numpy as np


def _metres(lon, lat):
    """Local metres about the first point (method notes §1, lonlat_metrics)."""
    lat_m = np.deg2rad(np.nanmean(lat))
    hx = 111415.13 * np.cos(lat_m) - 94.55 * np.cos(3 * lat_m)
    hy = 111132.09 - 566.05 * np.cos(2 * lat_m) + 1.2 * np.cos(4 * lat_m)
    return (lon - lon[0]) * hx + 1j * (lat - lat[0]) * hy


def reference_calibration(ds, *, bins=(5, 20), pg_min=30.0, n=9, sets=(1, 3, 6, 8), up=3.0, down=3.0,
                          turn_speed=2.0, turn_thresh=60.0, dtmax=360.0, clip_amp=0.04, clip_ph=3.0,
                          clip_var=0.05, shift_range_s=120.0, shift_step_s=2.5):
    """(A, SE A, phi deg CCW, SE phi deg, N edited, N events) of a heading-corrected cruise."""
    shifts = np.arange(-shift_range_s, shift_range_s + 0.5 * shift_step_s, shift_step_s)
    sl = slice(bins[0] - 1, bins[1])
    U = ds["u"].values[:, sl] + 1j * ds["v"].values[:, sl]
    good = np.isfinite(U) & (ds["pg"].values[:, sl] >= pg_min)
    ngood = good.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        UR = -np.where(good, U, 0).sum(axis=1) / ngood
    UR[ngood < 3] = np.nan
    t = (ds["time"].values - ds["time"].values[0]) / np.timedelta64(1, "s")
    if "fix_time" in ds:
        tf = (ds["fix_time"].values - ds["time"].values[0]) / np.timedelta64(1, "s")
        flon, flat = ds["fix_lon"].values, ds["fix_lat"].values
    else:  # fixes at the ensemble ends only
        tf, flon, flat = t, ds["lon"].values, ds["lat"].values

    def pos(tq):  # positions (complex metres) at times tq, NaN outside the fixes
        p = np.interp(tq, tf, flon) + 1j * np.interp(tq, tf, flat)
        return np.where((tq >= tf[0]) & (tq <= tf[-1]), p, np.nan)

    l0, l1, r0, r1 = sets
    jc = (n - 1) // 2
    rows = []
    k = 0
    while k + n <= t.size:
        w = slice(k, k + n)
        tw, uw = t[w], UR[w]
        before, after = uw[l0:l1 + 1].mean(), uw[r0:r1 + 1].mean()
        sb, sa = abs(before), abs(after)
        dc = (np.angle(before / after, deg=True) + 180) % 360 - 180  # course change, clockwise
        kind = 1 if sa - sb > up else -1 if sb - sa > down else \
            2 * np.sign(dc) if min(sb, sa) >= turn_speed and abs(dc) > turn_thresh else 0
        steps = np.abs(np.diff(uw))
        ok = (np.diff(tw).max() <= dtmax and np.isfinite(uw).all() and kind != 0
              and np.nanargmax(steps) == jc)
        if not ok:
            k += 1
            continue
        p = pos(tw)
        lonlat = _metres(p.real, p.imag)
        vel = np.diff(lonlat) / np.diff(tw)                    # V_k, k = 1..n-1
        dG = (lonlat[r1] - lonlat[r0 - 1]) / (tw[r1] - tw[r0 - 1]) - \
             (lonlat[l1] - lonlat[l0 - 1]) / (tw[l1] - tw[l0 - 1])
        mvar = np.inf
        for d in shifts:                                       # timslip var(δ), minimised
            q = pos(tw + d)
            Q = np.diff(_metres(q.real, q.imag)) / np.diff(tw) - uw[1:]
            if np.isfinite(Q).all():
                mvar = min(mvar, np.mean(np.abs(Q - Q.mean()) ** 2))
        if np.isfinite(vel).all():
            z = dG / (after - before)
            rows.append((abs(z), np.angle(z, deg=True), mvar))
        k += n
    r = np.array(rows).reshape(-1, 3)
    if len(r) < 2:
        return (np.nan,) * 4 + (0, len(r))
    amp, ph, mvar = r.T
    keep = (np.abs(amp - np.median(amp)) < clip_amp) & (np.abs(ph - np.median(ph)) < clip_ph) & (mvar < clip_var)
    N = int(keep.sum())
    se = np.sqrt(N) if N else np.nan
    return (amp[keep].mean(), amp[keep].std(ddof=1) / se, ph[keep].mean(), ph[keep].std(ddof=1) / se, N, len(r))
