"""Monte Carlo of the heading-correction gap fill over gyro-error families of other forms.

Per family, case and seed: a 3-day p10-preset cruise (5-s grid, attitude from the start, no
random long gaps, short gaps as the preset, attitude multipath AR(1) of 0.03° with an
e-folding time drawn per seed from 30–600 s), with one forced attitude gap of ``L`` hours at
relative day 1.2 over a survey of ``n`` 90° turns at transit speed (lawnmower +90, +90, −90,
−90, ...; ``n = 0``: a straight course, stations kept clear). The gyro error is one of
:data:`FAMILIES` (``adcpkit.simulate`` options; per-seed parameters drawn from the seed).

For each cruise :func:`~adcpkit.stages.heading.heading_correction` runs with its defaults
("auto") and once per fixed candidate model; the fill error ``dh − dh_true`` on the
model-filled ensembles of the forced gap is pooled over seeds. Printed per family and case:

- ``auto``: rms of the default's fill error, degrees, and its mean;
- ``best fixed``: the lowest pooled rms of any one fixed model over the seeds, and which;
- ``oracle``: the generating form fitted by least squares to the same attitude-covered
  ensembles (:func:`oracle_fill`), then filled and anchored as the package fills a gap;
- ``auto/best``, ``auto/oracle``: the targets (≤ 1.1 and ≤ 1.25);
- ``e/se``: rms(error)/rms(dh_se) and ``z``: rms(error/dh_se) on the filled ensembles
  (target 0.8–1.2 for both);
- ``att z``: rms(error/dh_se) on the attitude-covered ensembles;
- ``±z``, ``±att``: the standard errors of ``z`` and ``att z`` over the seeds (the sd of
  their values over 400 bootstrap resamplings of the seeds, :func:`seed_bootstrap_se`): one
  gap per seed, its ensembles correlated, so ``z`` of 16 seeds is uncertain by 10-25 %;
- ``cv``: the CV-predicted fill rms of the chosen model (rms over seeds) against its actual
  fill rms, and the chosen models.

``--models`` prints, per family and case, the CV-predicted against the actual fill rms of
every candidate model. ``--averages stack,inverse_ms,none`` runs auto once per
``model_average`` rule on the same cruises and prints a line for each (the first is the
``auto`` of the columns above; default: the package default only); ``chosen`` is then the
candidate of the largest weight, and ``cv`` the combination's held-out rms.

Usage: python benchmarks/mc_heading_gaps.py [--seeds 16] [--families a,b,...]
       [--cases 2:0,5:2,10:0,10:4,16:4] [--fixed auto|all|a,b,...] [--models]
       [--averages stack,inverse_ms,none]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import adcpkit
from adcpkit.simulate import config_from_preset
from adcpkit.simulate._noise import block_mean
from adcpkit.simulate.gyro import (
    first_order_lag,
    schuler_response_deg,
    settling_lowpass_deg,
    steaming_error_deg,
    turn_memory,
)
from adcpkit.simulate.sensors import ensembles_from_edges
from adcpkit.simulate.track import ensemble_edges, kinematics
from adcpkit.stages.heading import AUTO_MODELS, MODEL_NAMES, SOURCE_ATTITUDE, SOURCE_MODEL, heading_correction, wrap_deg

START_DDAY = 283.0
GAP_START_DAY = 1.2
_STREAMS = ("track", "gyro", "ocean", "adcp", "bt", "gps", "attitude")  # as adcpkit.simulate.cruise


def _family(name: str, seed: int, d0: float, d1: float) -> dict:
    """Simulator overrides of gyro family `name` for `seed` (per-seed parameters from the seed)."""
    r = np.random.default_rng([seed, sum(map(ord, name))])
    if name == "default":  # method notes §9.3: OU wander σ 0.3° τ 12 h, K = 1, damping 1.5 h
        return {}
    if name == "schuler_k2":  # the issue-13 Monte Carlo gyro: K = 2, damping 2.5 h, τ 24 h
        return dict(schuler_gain=2.0, schuler_damping_hours=2.5, gyro_wander_tau_hours=24.0)
    if name == "random_walk":
        return dict(gyro_wander_kind="random_walk", gyro_wander_walk_deg_per_sqrt_hour=0.1)
    if name == "ou_fast":
        return dict(gyro_wander_sigma_deg=0.2, gyro_wander_tau_hours=3.0)
    if name == "ou_slow":
        return dict(gyro_wander_sigma_deg=0.6, gyro_wander_tau_hours=72.0)
    if name == "sinusoids":
        return dict(gyro_wander_kind="sinusoids", gyro_wander_n_sinusoids=3,
                    gyro_wander_sinusoid_hours=(6.0, 48.0))
    if name == "settling":  # the whole steaming error through the damped dynamics
        return dict(gyro_motion_kind="settling", steaming_error_factor=1.0, gyro_ballistic_gain=0.0,
                    gyro_damping_ratio=float(r.uniform(0.3, 1.0)))
    if name == "ballistic":  # ballistic gain off the matched one, either way
        b = 1.0 + float(r.choice([-1.0, 1.0]) * r.uniform(0.5, 1.5))
        return dict(gyro_motion_kind="settling", gyro_ballistic_gain=b,
                    gyro_damping_ratio=float(r.uniform(0.3, 1.0)))
    if name == "heading_lag":
        return dict(gyro_heading_lag_minutes=float(r.uniform(10.0, 40.0)), gyro_turn_hysteresis_deg=0.15)
    if name == "harmonic2":  # second heading harmonic larger than the first
        return dict(gyro_harmonics_deg=(0.1, -0.05, 0.3, -0.25))
    if name == "restart":  # a restart inside the gap: a step of 0.3-0.8° either way
        t_r = d0 + (d1 - d0) * float(r.uniform(0.2, 0.8))
        return dict(gyro_restarts=((t_r, float(r.choice([-1.0, 1.0]) * r.uniform(0.3, 0.8))),))
    raise ValueError(f"unknown family {name!r}")


FAMILIES = ("default", "schuler_k2", "random_walk", "ou_fast", "ou_slow", "sinusoids", "settling",
            "ballistic", "heading_lag", "harmonic2", "restart")


def simulate(family: str, seed: int, hours: float, turns: int):
    """(cruise, truth, overrides, gap bounds in dday) of one Monte Carlo cruise."""
    d0 = START_DDAY + GAP_START_DAY
    d1 = d0 + hours / 24.0
    r = np.random.default_rng([seed, 7])
    over = dict(duration_days=3.0, dt=5.0, attitude_online_dday=None, initial_transit_days=0.1, bt_runs=(),
                n_long_gaps=0, forced_gaps_dday=((d0, d1),), survey_patterns=((d0, hours, turns),),
                attitude_multipath_deg=0.03, attitude_multipath_tau_s=float(np.exp(r.uniform(np.log(30), np.log(600)))))
    over.update(_family(family, seed, d0, d1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, truth = adcpkit.simulate.cruise("p10", seed=seed, **over)
    return ds, truth, over, (d0, d1)


def _oracle_regressors(over: dict, seed: int) -> np.ndarray:
    """The generating form's regressors (unit coefficients) per ensemble, from the true motion.

    Harmonics of the true heading (through the true lag), the turn memory (hysteresis), the
    steaming error, the true motion dynamics (Schuler band-pass with the true damping, or the
    settling transient ``S − L_ζ S`` with the true ζ), the sinusoid wander at its true periods.
    """
    cfg = config_from_preset("p10", **over)
    rngs = dict(zip(_STREAMS, (np.random.default_rng(s)
                               for s in np.random.SeedSequence(int(seed)).spawn(len(_STREAMS)))))
    kin = kinematics(cfg, rngs["track"])
    ens = ensembles_from_edges(ensemble_edges(cfg), cfg.dt)
    h = np.deg2rad(kin.heading)
    cols = [np.sin(h), np.cos(h), np.sin(2 * h), np.cos(2 * h)]
    if cfg.gyro_heading_lag_minutes > 0:
        cols = [first_order_lag(c, cfg.dt, cfg.gyro_heading_lag_minutes * 60.0) for c in cols]
    if cfg.gyro_turn_hysteresis_deg:
        cols.append(turn_memory(kin.heading, cfg.dt))
    S = steaming_error_deg(kin.u_ship, kin.lat)
    cols.append(S)
    if cfg.gyro_motion_kind == "schuler":
        cols.append(schuler_response_deg(np.gradient(kin.u_ship.imag, cfg.dt), kin.lat, cfg.dt, gain=1.0,
                                         period_s=cfg.schuler_period_s, damping_hours=cfg.schuler_damping_hours))
    else:
        cols.append(S - settling_lowpass_deg(S, cfg.dt, period_s=cfg.schuler_period_s,
                                             damping_ratio=cfg.gyro_damping_ratio))
    if cfg.gyro_wander_kind == "sinusoids":
        # the periods are the gyro stream's first draws (adcpkit.simulate.gyro.sinusoid_wander)
        g = rngs["gyro"]
        lo, hi = np.log(cfg.gyro_wander_sinusoid_hours[0]), np.log(cfg.gyro_wander_sinusoid_hours[1])
        periods = np.exp(g.uniform(lo, hi, cfg.gyro_wander_n_sinusoids)) * 3600.0
        for p in periods:
            cols += [np.sin(2 * np.pi * kin.t / p), np.cos(2 * np.pi * kin.t / p)]
    X = np.column_stack(cols)
    return block_mean(X, ens.start, ens.count)


def oracle_fill(hc, over: dict, seed: int) -> np.ndarray:
    """dh of the oracle at every ensemble, degrees.

    The generating form (:func:`_oracle_regressors`) fitted by least squares to the attitude-
    covered dh: coefficients on first differences of consecutive covered ensembles (at most
    15 min apart; least squares of increments is the GLS of a random-walk wander), the
    constant the mean residual; every uncovered ensemble filled as the package fills a gap,
    the model plus the residuals at the two covered edges interpolated linearly in time. The
    wander (OU, random walk) and a restart step have no deterministic form: they are left to
    that anchoring (for a step at an unknown time inside a gap, the straight line between the
    edges is the least-squares fill under a uniform prior on the time).
    """
    X = _oracle_regressors(over, seed)
    ok = hc.source.values == SOURCE_ATTITUDE
    y = hc.dh.values
    t = hc.dh["dday"].values * 86400.0
    i = np.flatnonzero(ok)
    a, b = i[:-1], i[1:]
    keep = (t[b] - t[a]) <= 900.0
    D = X[b[keep]] - X[a[keep]]
    dy = wrap_deg(y[b[keep]] - y[a[keep]])
    coef = np.linalg.lstsq(D, dy, rcond=None)[0]
    pred = X @ coef
    res = wrap_deg(y[ok] - pred[ok])
    res = res - 0.0  # constant and wander: anchored
    return pred + np.interp(t, t[ok], res)


def one(family: str, seed: int, hours: float, turns: int, fixed: tuple[str, ...], averages=(None,)):
    """Fill errors of auto, of each fixed model and of the oracle on the gap's model-filled
    ensembles; dh_se there; attitude-ensemble errors and dh_se; the chosen model and its CV.

    `averages`: the ``model_average`` rules of auto (None: the default); the first is "auto",
    the others are under keys ``"avg:<rule>"`` (a dict of the same fields)."""
    ds, truth, over, (d0, d1) = simulate(family, seed, hours, turns)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hcs = [heading_correction(ds) if a is None else heading_correction(ds, model_average=a) for a in averages]
        hc = hcs[0]
        forced = {m: heading_correction(ds, model=m, anchor=True) for m in fixed}
    dday = ds["dday"].values
    src = hc.source.values
    inside = (dday > d0) & (dday <= d1) & (src == SOURCE_MODEL)
    true = truth["dh"].values
    out = {"auto": wrap_deg(hc.dh.values - true)[inside], "se": hc.dh_se.values[inside]}
    for m, f in forced.items():
        out[m] = wrap_deg(f.dh.values - true)[inside]
    out["oracle"] = wrap_deg(oracle_fill(hc, over, seed) - true)[inside]
    att = src == SOURCE_ATTITUDE
    out["att_err"] = wrap_deg(hc.dh.values - true)[att]
    out["att_se"] = hc.dh_se.values[att]
    name, cv = _chosen(hc.model)
    for a, h in zip(averages[1:], hcs[1:]):
        inside_a = (dday > d0) & (dday <= d1) & (h.source.values == SOURCE_MODEL)
        att_a = h.source.values == SOURCE_ATTITUDE
        out[f"avg:{a}"] = dict(err=wrap_deg(h.dh.values - true)[inside_a], se=h.dh_se.values[inside_a],
                               att_err=wrap_deg(h.dh.values - true)[att_a], att_se=h.dh_se.values[att_a],
                               chosen=_chosen(h.model))
    cv_all = {k: f.model.cv_rms_anchored.get(k, np.nan) for k, f in forced.items()}
    return out, name, float(cv), cv_all


def _chosen(m):
    """(name, CV-predicted fill rms) of a fill: the model (the largest weight's candidate with
    "~" for a weighted mean) and its held-out rms (the combination's for a weighted mean)."""
    if len(getattr(m, "weights", {})) > 1:
        return "~" + m.name, float(m.cv_rms_average)
    name = m.name + ("" if m.anchored else " (plain)")
    return name, float((m.cv_rms_anchored if m.anchored else m.cv_rms).get(m.name, np.nan))


def seed_bootstrap_se(per_seed, n_boot=400, seed=0) -> float:
    """Standard error of the pooled rms of `per_seed` (a list of arrays, one per seed), from
    `n_boot` resamplings of the seeds with replacement (NaN with fewer than two seeds)."""
    if len(per_seed) < 2:
        return float("nan")
    ms = np.array([np.sum(np.square(a)) for a in per_seed])
    cnt = np.array([a.size for a in per_seed], float)
    k = np.random.default_rng(seed).integers(0, len(per_seed), size=(n_boot, len(per_seed)))
    with np.errstate(invalid="ignore", divide="ignore"):
        return float(np.nanstd(np.sqrt(ms[k].sum(1) / cnt[k].sum(1)), ddof=1))


def _rms(x) -> float:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--first-seed", type=int, default=500)
    parser.add_argument("--families", default=",".join(FAMILIES))
    parser.add_argument("--cases", default="2:0,5:2,10:0,10:4,16:4")
    parser.add_argument("--fixed", default="auto",
                        help="fixed models to compare: 'auto' (AUTO_MODELS), 'all' (MODEL_NAMES) or a comma list")
    parser.add_argument("--models", action="store_true",
                        help="print the CV-predicted against the actual fill rms of every model")
    parser.add_argument("--averages", default="",
                        help="model_average rules of auto to compare, comma list (first = the auto columns)")
    args = parser.parse_args()
    averages = tuple(args.averages.split(",")) if args.averages else (None,)
    families = args.families.split(",")
    cases = [(float(a), int(b)) for a, b in (c.split(":") for c in args.cases.split(","))]
    fixed = (AUTO_MODELS if args.fixed == "auto" else MODEL_NAMES if args.fixed == "all"
             else tuple(args.fixed.split(",")))
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"{args.seeds} seeds from {args.first_seed}; attitude multipath 0.03°, τ 30–600 s")
    print(f"{'family':12s} {'gap h':>5} {'turns':>5} {'n':>5} {'auto':>6} {'mean':>7} {'best fixed':>27} "
          f"{'oracle':>6} {'a/best':>6} {'a/orc':>6} {'e/se':>5} {'z':>5} {'±z':>5} {'att z':>5} {'±att':>5} "
          f"{'cv':>6}  chosen")
    t0 = time.perf_counter()
    for fam in families:
        for hours, turns in cases:
            pool: dict[str, list] = {}
            names: dict[str, int] = {}
            cvs, cv_models = [], {}
            alt: dict[str, dict] = {a: {"err": [], "se": [], "att_err": [], "att_se": [], "names": {}, "cv": []}
                                    for a in averages[1:]}
            for seed in seeds:
                out, name, cv, cv_all = one(fam, seed, hours, turns, fixed, averages)
                for a in averages[1:]:
                    r = out.pop(f"avg:{a}")
                    for k in ("err", "se", "att_err", "att_se"):
                        alt[a][k].append(r[k])
                    nm = r["chosen"][0]
                    alt[a]["names"][nm] = alt[a]["names"].get(nm, 0) + 1
                    alt[a]["cv"].append(r["chosen"][1])
                for k, v in out.items():
                    pool.setdefault(k, []).append(v)
                names[name] = names.get(name, 0) + 1
                cvs.append(cv)
                for k, v in cv_all.items():
                    cv_models.setdefault(k, []).append(v)
            e = {k: np.concatenate(v) for k, v in pool.items()}
            auto = _rms(e["auto"])
            fixed_rms = {m: _rms(e[m]) for m in fixed}
            best = min(fixed_rms, key=fixed_rms.get)
            orc = _rms(e["oracle"])
            se = e["se"]
            z = _rms(e["auto"] / se)
            att_z = _rms(e["att_err"] / e["att_se"])
            z_se = seed_bootstrap_se([a / b for a, b in zip(pool["auto"], pool["se"])])
            att_se_z = seed_bootstrap_se([a / b for a, b in zip(pool["att_err"], pool["att_se"])])
            top = ", ".join(f"{k} {v}" for k, v in sorted(names.items(), key=lambda kv: -kv[1])[:3])
            label = f"{fam}" if averages[0] is None else f"{fam}[{averages[0]}]"
            print(f"{label:12s} {hours:5.0f} {turns:5d} {e['auto'].size:5d} {auto:6.3f} {e['auto'].mean():+7.3f} "
                  f"{best:>20s} {fixed_rms[best]:6.3f} {orc:6.3f} {auto / fixed_rms[best]:6.2f} {auto / orc:6.2f} "
                  f"{auto / _rms(se):5.2f} {z:5.2f} {z_se:5.2f} {att_z:5.2f} {att_se_z:5.2f} {_rms(cvs):6.3f}  {top}",
                  flush=True)
            for a, r in alt.items():
                ea, sa = np.concatenate(r["err"]), np.concatenate(r["se"])
                ra = _rms(ea)
                top = ", ".join(f"{k} {v}" for k, v in sorted(r["names"].items(), key=lambda kv: -kv[1])[:3])
                print(f"{fam + '[' + a + ']':12s} {hours:5.0f} {turns:5d} {ea.size:5d} {ra:6.3f} {ea.mean():+7.3f} "
                      f"{best:>20s} {fixed_rms[best]:6.3f} {orc:6.3f} {ra / fixed_rms[best]:6.2f} {ra / orc:6.2f} "
                      f"{ra / _rms(sa):5.2f} {_rms(ea / sa):5.2f} "
                      f"{_rms(np.concatenate(r['att_err']) / np.concatenate(r['att_se'])):5.2f} "
                      f"{_rms(r['cv']):6.3f}  {top}", flush=True)
            if args.models:
                print("      CV-predicted / actual fill rms: " + ", ".join(
                    f"{m} {_rms(cv_models[m]):.3f}/{fixed_rms[m]:.3f}" for m in fixed), flush=True)
    print(f"elapsed {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
