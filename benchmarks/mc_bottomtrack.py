"""Monte-Carlo comparison of bottom-track estimators on simulated segments (not a test).

Per seed: a 2-day p10-preset cruise with two BT runs after the initial transit (21 x 5-min and
163 x 1-min ensembles, SA-era GPS at the ensemble ends), rotated with the true dh (a perfect
heading correction), so the truth is (A_bt, phi + beta). Estimators on the same segments:

- LS displacement: adcpkit default, [P10] eq. (4.3)-(4.5), with the default noise-model SE
  (AR(1) GPS variance + the integrated-BT random walk, ``se="model"``);
- LS velocity: eq. (4.1)-(4.2);
- Btplot mean / median: CODAS ``Btplot`` per-interval ratio and angle, edited (§4.4).

Prints RMSE, bias and (for LS) the mean reported SE per estimator and run.

``--positions``: instead, the LS displacement fit with ``positions="edges"``, ``"fixes"`` and
the default ``"auto"`` on cruises with high-rate fixes (issue 13: which positions the fit
compares with the integrated BT): the ``modern`` preset (1-s fixes, σ 3 m, τ 60 s; one
40 × 5-min run) and the ``p10`` preset with 10-s fixes (σ 30 m, τ 180 s; 21 × 5-min and
100 × 1-min runs, a 40° course change in each), true dh applied; z = (estimate − truth)/SE
with the default (noise-model) SE.

``--runs 10x60,20x60,30x60,6x300``: instead, cruises with these BT runs (ensembles x seconds,
0.15 day apart from dday 283.9, ``min_ensembles=6``), true dh applied; z-scores of the LS
displacement fit per run with the GPS correlation pooled over the cruise's segments (the
default, ``gps_correlation="cruise"``) and with each segment's own (``"segment"``, before).
``--with-long`` adds the 21 x 5-min and 163 x 1-min runs of the default comparison first.

``--variants [NAMES]``: instead, the z-scores of the default fit on the cruises of
:data:`VARIANTS` (issue 18 §3: p10 and modern presets, 1-Hz fixes, a 29-m lever arm, lawn-mower
surveys with ship yaw; true dh applied), per variant and run; NAMES joined by ";" (default
all), ``--bt KEY=VALUE ...`` passes ``bottomtrack_calibration`` options. Tables in
docs/validation.md, "Bottom-track standard errors (issue 18 §3)".

Usage: python benchmarks/mc_bottomtrack.py [--seeds N] [--first-seed S] [--positions]
[--runs NxS,...] [--with-long] [--variants [NAMES]] [--bt KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import adcpkit
from adcpkit.core.rotation import rotate
from adcpkit.stages.bottomtrack import bottomtrack_calibration

RUNS = ((284.6, 21, 300.0), (284.8, 163, 60.0))


POSITION_CASES = {
    "modern, 1-s fixes": ("modern", dict(duration_days=1.0, dt=5.0)),
    "p10, 10-s fixes": ("p10", dict(duration_days=2.0, dt=5.0, fix_interval_s=10.0,
                                    bt_runs=((283.62, 21, 300.0), (284.55, 100, 60.0)),
                                    initial_transit_days=0.05, leg_km=(25.0, 35.0),
                                    station_hours=(0.9, 1.3))),
}


def positions_mc(seeds) -> None:
    import warnings

    print(f"{len(seeds)} seeds ({seeds[0]}..{seeds[-1]}), true dh applied; z = (estimate - truth)/SE")
    head = (f"{'case':18s} {'positions':9s} {'n':>4s} {'z phi mean/std':>15s} {'z A mean/std':>13s} "
            f"{'RMSE phi':>9s} {'mean SE':>8s} {'RMSE A':>8s} {'mean SE':>8s}")
    print(head)
    print("-" * len(head))
    for case, (preset, kw) in POSITION_CASES.items():
        rows: dict[str, list] = {"edges": [], "fixes": [], "auto": []}
        for seed in seeds:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ds, truth = adcpkit.simulate.cruise(preset, seed=seed, **kw)
                rot = rotate(ds, dh=truth["dh"])
                for pos in rows:
                    for f in bottomtrack_calibration(rot, btplot=False, positions=pos).fits:
                        if f.kind == "segment":
                            rows[pos].append((f.fit.phase_deg - truth.attrs["phase_deg"],
                                              f.fit.amplitude - truth.attrs["amplitude_bt"],
                                              f.fit.phase_se_deg, f.fit.amplitude_se))
        for pos, v in rows.items():
            e = np.array(v)
            zp, za = e[:, 0] / e[:, 2], e[:, 1] / e[:, 3]
            print(f"{case:18s} {pos:9s} {len(e):4d} {zp.mean():+6.2f} / {zp.std(ddof=1):5.2f}  "
                  f"{za.mean():+5.2f} / {za.std(ddof=1):5.2f} {np.sqrt(np.mean(e[:, 0] ** 2)):9.4f} "
                  f"{np.mean(e[:, 2]):8.4f} {np.sqrt(np.mean(e[:, 1] ** 2)):8.5f} {np.mean(e[:, 3]):8.5f}",
                  flush=True)


def runs_mc(seeds, runs, with_long=False) -> None:
    import warnings

    spec = [(283.9 + 0.15 * k, n, s) for k, (n, s) in enumerate(runs)]
    if with_long:
        spec = [(283.3, 21, 300.0), (283.5, 163, 60.0)] + spec
    print(f"{len(seeds)} seeds ({seeds[0]}..{seeds[-1]}), true dh applied, runs {spec}")
    rows: dict[tuple[str, str], list] = {}
    taus = []
    for seed in seeds:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds, truth = adcpkit.simulate.cruise("p10", seed=seed, duration_days=2.0,
                                                bt_runs=tuple(spec))
            rot = rotate(ds, dh=truth["dh"])
            for mode in ("cruise", "segment"):
                res = bottomtrack_calibration(rot, btplot=False, min_ensembles=6,
                                              gps_correlation=mode)
                if mode == "cruise":
                    taus.append(res.thresholds["gps_tau_s"])
                for f in res.fits:
                    if f.kind != "segment":
                        continue
                    run = f"{f.n_ensembles} x {f.ensemble_seconds / 60:.0f} min"
                    rows.setdefault((run, mode), []).append(
                        (f.fit.phase_deg - truth.attrs["phase_deg"],
                         f.fit.amplitude - truth.attrs["amplitude_bt"],
                         f.fit.phase_se_deg, f.fit.amplitude_se, f.fit.rho_used))
    print(f"pooled GPS correlation time: median {np.median(taus):.0f} s, "
          f"quartiles {np.percentile(taus, 25):.0f}-{np.percentile(taus, 75):.0f} s")
    head = (f"{'run':14s} {'rho from':8s} {'n':>4s} {'z phi mean/std':>15s} {'z A mean/std':>13s} "
            f"{'mean rho':>8s} {'RMSE phi':>9s} {'mean SE':>8s} {'RMSE A':>8s} {'mean SE':>8s}")
    print(head)
    print("-" * len(head))
    for (run, mode), v in sorted(rows.items()):
        e = np.array(v)
        zp, za = e[:, 0] / e[:, 2], e[:, 1] / e[:, 3]
        print(f"{run:14s} {mode:8s} {len(e):4d} {zp.mean():+6.2f} / {zp.std(ddof=1):5.2f}  "
              f"{za.mean():+5.2f} / {za.std(ddof=1):5.2f} {np.mean(e[:, 4]):8.2f} "
              f"{np.sqrt(np.mean(e[:, 0] ** 2)):9.4f} {np.mean(e[:, 2]):8.4f} "
              f"{np.sqrt(np.mean(e[:, 1] ** 2)):8.5f} {np.mean(e[:, 3]):8.5f}", flush=True)


# --------------------------------------------------------------------------------------------
# issue 18 §3: BT standard errors on cruises of other error structures (``--variants``)
# --------------------------------------------------------------------------------------------

#: The p10 cruise of benchmarks/mc_se_honesty.py (2 days, dense stations, BT runs of 21 x 5 min
#: and 100 x 1 min with their 40° course change, SA-era GPS at the ensemble ends).
P10_BASE = dict(duration_days=2.0, dt=5.0, initial_transit_days=0.05, attitude_online_dday=None,
                n_long_gaps=0, forced_gaps_dday=(), leg_km=(25.0, 35.0), station_hours=(0.9, 1.3),
                bt_runs=((283.62, 21, 300.0), (284.55, 100, 60.0)))
#: A modern cruise of 0.6 day on a 1-s grid (1-Hz fixes: σ 3 m, τ 60 s, independent each second).
MODERN_BASE = dict(duration_days=0.6, dt=1.0, initial_transit_days=0.0)
#: A lawn-mower survey on bottom track: 150 x 2-min ensembles (5 h) holding 10 turns of 90°.
SURVEY = dict(MODERN_BASE, bt_runs=((150.05, 150, 120.0),), survey_patterns=((150.06, 4.6, 10),))
#: The lever arm of the turn-rich variants: ADCP 1 m to starboard and 29 m aft of the antenna.
LEVER_ARM_M = (1.0, -29.0)

#: name -> (preset, simulator overrides, benchmark options): ``yaw_deg`` adds ship yaw (the
#: heading and the course over ground swing together: three sinusoids of random periods 40-150 s
#: and phases, rms `yaw_deg`), which the BT measures and the fixes follow.
VARIANTS: dict[str, tuple[str, dict, dict]] = {
    "p10": ("p10", P10_BASE, {}),
    "p10, 1-Hz fixes": ("p10", dict(P10_BASE, dt=1.0, fix_interval_s=1.0), {}),
    "p10, lever arm": ("p10", dict(P10_BASE, lever_arm_m=LEVER_ARM_M), {}),
    "modern": ("modern", dict(MODERN_BASE, bt_runs=((150.05, 40, 300.0),)), {}),
    "modern, 6 runs": ("modern", dict(MODERN_BASE, bt_runs=tuple((150.05 + 0.09 * k, 30, 120.0)
                                                                 for k in range(6))), {}),
    "survey": ("modern", SURVEY, {}),
    "survey, lever arm": ("modern", dict(SURVEY, lever_arm_m=LEVER_ARM_M), {}),
    "survey, yaw": ("modern", SURVEY, {"yaw_deg": 1.5}),
    "survey, arm, yaw, 0.3°/s": ("modern", dict(SURVEY, lever_arm_m=LEVER_ARM_M, turn_rate_deg_s=0.3),
                                 {"yaw_deg": 1.5}),
}


def _with_yaw(kinematics, yaw_deg: float, seed: int):
    """`kinematics` (the simulator's) with ship yaw added (``VARIANTS``): heading and course
    over ground rotated by δ(t), the positions integrated again as the simulator does."""
    import dataclasses

    from adcpkit.simulate.track import metres_per_degree

    def patched(cfg, rng):
        kin = kinematics(cfg, rng)
        r = np.random.default_rng([seed, 18])
        periods, phases = r.uniform(40.0, 150.0, 3), r.uniform(0.0, 2 * np.pi, 3)
        delta = np.sqrt(2.0 / 3.0) * yaw_deg * np.sum(
            np.sin(2 * np.pi * kin.t[:, None] / periods + phases), axis=1)
        u = kin.u_ship * np.exp(-1j * np.deg2rad(delta))  # clockwise heading = clockwise course
        lat = np.full(kin.t.size, cfg.start_lat)
        for _ in range(2):
            _, h_y = metres_per_degree(lat)
            lat = cfg.start_lat + np.concatenate([[0.0], np.cumsum(u.imag[1:] * cfg.dt / h_y[1:])])
        h_x, _ = metres_per_degree(lat)
        lon = cfg.start_lon + np.concatenate([[0.0], np.cumsum(u.real[1:] * cfg.dt / h_x[1:])])
        return dataclasses.replace(kin, u_ship=u, heading=kin.heading + delta, lon=lon, lat=lat)

    return patched


def variant_cruise(name: str, seed: int):
    """(cruise rotated with the true dh, truth) of variant `name` (:data:`VARIANTS`)."""
    import warnings

    import adcpkit.simulate as sim

    preset, over, opts = VARIANTS[name]
    original = sim.kinematics
    if opts.get("yaw_deg"):
        sim.kinematics = _with_yaw(original, opts["yaw_deg"], seed)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds, truth = sim.cruise(preset, seed=seed, **over)
    finally:
        sim.kinematics = original
    return rotate(ds, dh=truth["dh"]), truth


def variant_z(name: str, seed: int, **bt_options) -> list[tuple]:
    """Per BT segment of one cruise of variant `name`: (run label, z A, z φ, error A, error φ °,
    SE A, SE φ °) of the default fit (true dh applied, so the truth is (A_bt, φ + β))."""
    import warnings

    rot, truth = variant_cruise(name, seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = bottomtrack_calibration(rot, btplot=False, subperiods=None, **bt_options)
    out = []
    for row in res.fits:
        f = row.fit
        e_a, e_p = f.amplitude - truth.attrs["amplitude_bt"], f.phase_deg - truth.attrs["phase_deg"]
        out.append((f"{row.n_ensembles} x {row.ensemble_seconds / 60:g} min", e_a / f.amplitude_se,
                    e_p / f.phase_se_deg, e_a, e_p, f.amplitude_se, f.phase_se_deg))
    return out


def variants_mc(seeds, names, bt_options) -> None:
    t0 = time.perf_counter()
    print(f"{len(seeds)} seeds ({seeds[0]}..{seeds[-1]}), true dh applied; BT options {bt_options}")
    head = (f"{'variant':26s} {'run':15s} {'n':>4s} {'z A mean/std':>13s} {'z phi mean/std':>15s} "
            f"{'RMSE A':>8s} {'mean SE':>8s} {'RMSE phi':>9s} {'mean SE':>8s}")
    print(head)
    print("-" * len(head))
    for name in names:
        rows = [row for seed in seeds for row in variant_z(name, seed, **bt_options)]
        runs = sorted({r[0] for r in rows}, key=lambda label: [float(x) for x in label.replace(" min", "").split(" x ")])
        for run in runs + (["all"] if len(runs) > 1 else []):
            e = np.array([r[1:] for r in rows if run in ("all", r[0])], float)
            print(f"{name:26s} {run:15s} {len(e):4d} {e[:, 0].mean():+5.2f} / {e[:, 0].std(ddof=1):5.2f}  "
                  f"{e[:, 1].mean():+6.2f} / {e[:, 1].std(ddof=1):5.2f} {np.sqrt(np.mean(e[:, 2] ** 2)):8.5f} "
                  f"{np.mean(e[:, 4]):8.5f} {np.sqrt(np.mean(e[:, 3] ** 2)):9.4f} {np.mean(e[:, 5]):8.4f}",
                  flush=True)
    print(f"elapsed {time.perf_counter() - t0:.0f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=32)
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--positions", action="store_true",
                        help="compare positions='edges'/'fixes'/'auto' on cruises with high-rate fixes")
    parser.add_argument("--runs", default=None, help="BT runs NxSECONDS,... (see the docstring)")
    parser.add_argument("--with-long", action="store_true",
                        help="with --runs: add the 21 x 5-min and 163 x 1-min runs")
    parser.add_argument("--variants", nargs="?", const="all", default=None,
                        help="the BT SE variants (issue 18 §3): 'all' or names joined by ';'")
    parser.add_argument("--bt", nargs="*", default=[], metavar="KEY=VALUE",
                        help="with --variants: bottomtrack_calibration options")
    args = parser.parse_args()
    if args.variants:
        import ast
        names = list(VARIANTS) if args.variants == "all" else args.variants.split(";")
        opts = {k: ast.literal_eval(v) for k, v in (item.split("=", 1) for item in args.bt)}
        variants_mc(list(range(args.first_seed, args.first_seed + args.seeds)), names, opts)
        return
    if args.runs:
        runs = [(int(a), float(b)) for a, b in (r.split("x") for r in args.runs.split(","))]
        runs_mc(list(range(args.first_seed, args.first_seed + args.seeds)), runs, args.with_long)
        return
    if args.positions:
        positions_mc(list(range(args.first_seed, args.first_seed + args.seeds)))
        return
    err: dict[tuple[str, str], list[tuple[float, float, float, float]]] = {}
    t0 = time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        ds, truth = adcpkit.simulate.cruise("p10", seed=seed, duration_days=2.0, bt_runs=RUNS)
        rot = rotate(ds, dh=truth["dh"])
        phi, amp = truth.attrs["phase_deg"], truth.attrs["amplitude_bt"]
        disp = bottomtrack_calibration(rot)
        vel = bottomtrack_calibration(rot, method="velocity", btplot=False)
        for d, v in zip(disp.fits, vel.fits):
            run = f"{d.n_ensembles} x {d.ensemble_seconds / 60:.0f} min"
            b = d.btplot
            rows = {
                "LS displacement": (d.fit.phase_deg, d.fit.amplitude, d.fit.phase_se_deg, d.fit.amplitude_se),
                "LS velocity": (v.fit.phase_deg, v.fit.amplitude, v.fit.phase_se_deg, v.fit.amplitude_se),
                "Btplot mean": (b.phase_mean_deg, b.amplitude_mean, np.nan, np.nan),
                "Btplot median": (b.phase_median_deg, b.amplitude_median, np.nan, np.nan),
            }
            for name, (p, a, sp, sa) in rows.items():
                err.setdefault((run, name), []).append((p - phi, a - amp, sp, sa))
    elapsed = time.perf_counter() - t0
    print(f"{args.seeds} seeds ({args.first_seed}..{args.first_seed + args.seeds - 1}), "
          f"perfect heading correction, {elapsed:.1f} s")
    head = (f"{'run':14s} {'estimator':16s} {'RMSE phi':>9s} {'bias phi':>9s} {'mean SE':>8s} "
            f"{'RMSE A':>8s} {'bias A':>8s} {'mean SE':>8s}")
    print(head)
    print("-" * len(head))
    for (run, name), vals in err.items():
        e = np.array(vals)
        rp, ra = np.sqrt(np.mean(e[:, 0] ** 2)), np.sqrt(np.mean(e[:, 1] ** 2))
        sp = f"{np.mean(e[:, 2]):8.4f}" if np.isfinite(e[:, 2]).all() else f"{'-':>8s}"
        sa = f"{np.mean(e[:, 3]):8.5f}" if np.isfinite(e[:, 3]).all() else f"{'-':>8s}"
        print(f"{run:14s} {name:16s} {rp:9.4f} {np.mean(e[:, 0]):+9.4f} {sp} "
              f"{ra:8.5f} {np.mean(e[:, 1]):+8.5f} {sa}")
    print("phi in degrees (counter-clockwise); A dimensionless; SE = reported (LS: noise model, "
          "AR(1) GPS + BT random walk; velocity: the same with its own residuals' AR(1) factor)")


if __name__ == "__main__":
    main()
