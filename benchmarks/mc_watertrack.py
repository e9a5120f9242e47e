"""Monte Carlo of the water-track estimators: adcpkit versus the CODAS approach.

On the same simulated P10-like cruises (``adcpkit.simulate.cruise("p10", seed)``), heading-
corrected with the ensemble-level attitude where it exists and the simulator's true dh elsewhere
(so the target is the truth ``phase_deg`` = φ + β), compare the root-mean-square error over
seeds of

- adcpkit defaults: [P10] window (9 ensembles, 1:3, 6:8), ``var_scale="median"`` (the window
  variance computed after scaling U_R by the median ratio), editing 0.04 / 3° / mvar < 0.05,
  then the edited **mean** (default), the edited **median**, and the **pooled least squares**
  ``ẑ = Σ conj(ΔU_R) ΔU_GPS / Σ|ΔU_R|²``; also the mean over the "no attitude gaps" subset and
  with ``clip_var`` 0.07;
- the timslip variance (``var_scale="none"``, method notes §5.6 as written) with the same
  estimators, showing the selection bias of the mvar edit;
- CODAS: timslip ratios + adcpcal median-based editing + the **median**, with the [P10]
  settings (window 9, ``clip_var`` 0.07) and the quick_adcp defaults (``wtrk_step`` 7: window
  7, 1:2, 5:6; Wtplot ``clip_var`` 0.05);
- the plain reference written from the method notes alone (``benchmarks/wt_reference.py``:
  native ensembles, timslip variance, edited mean and ``s/√N``).

Run::

    .venv/bin/python benchmarks/mc_watertrack.py --seeds 16

Columns: bias and RMSE of A and φ (degrees counter-clockwise) over seeds, the mean formal SE
of the estimator (when it has one), and the mean number of points kept of the total.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import adcpkit
from adcpkit.core.rotation import rotate
from adcpkit.stages.watertrack import watertrack_calibration

sys.path.insert(0, str(Path(__file__).resolve().parent))
from wt_reference import reference_calibration  # noqa: E402


class _HC:
    def __init__(self, dh, source):
        self.dh, self.source = dh, source


def corrected(ds, truth):
    """Ensemble attitude where present (source 0), true dh elsewhere (source 2)."""
    dh_att = ((ds["heading"] - ds["heading_attitude"] + 180.0) % 360.0 - 180.0).values
    ok = np.isfinite(dh_att)
    return rotate(ds, dh=_HC(np.where(ok, dh_att, truth["dh"].values), np.where(ok, 0, 2).astype(np.int8)))


def _row(r, kind="mean", codas=False):
    if kind == "mean":
        est = (r.amplitude, r.amplitude_se, r.phase_deg, r.phase_se_deg)
    elif kind == "median":
        est = (r.amplitude_median, r.amplitude_median_se, r.phase_median_deg, r.phase_median_se_deg)
    else:
        est = (r.amplitude_ls, r.amplitude_ls_se, r.phase_ls_deg, r.phase_ls_se_deg)
    if codas:  # CODAS reports no standard error
        est = (est[0], np.nan, est[2], np.nan)
    return est + (r.n_used, r.n_total)


def estimators(cruise):
    """name -> (A, se_A, φ, se_φ, n_used, n_total) for every estimator on one cruise."""
    dflt = watertrack_calibration(cruise)                        # var_scale median, clip_var 0.05
    d07 = watertrack_calibration(cruise, clip_var=0.07)
    raw07 = watertrack_calibration(cruise, clip_var=0.07, var_scale="none")
    raw05 = watertrack_calibration(cruise, var_scale="none")
    q7 = watertrack_calibration(cruise, n_refs=7, i_ref=(1, 2, 5, 6), var_scale="none")
    return {
        "adcpkit default: edited mean": _row(dflt),
        "adcpkit default: edited median": _row(dflt, "median"),
        "adcpkit default: pooled LS": _row(dflt, "ls"),
        "adcpkit default: mean, no attitude gaps": _row(dflt.subset(source_max=1)),
        "adcpkit, clip_var 0.07: edited mean": _row(d07),
        "timslip var, clip_var 0.07: edited mean": _row(raw07),
        "timslip var, clip_var 0.07: pooled LS": _row(raw07, "ls"),
        "timslip var, clip_var 0.05: edited mean": _row(raw05),
        "CODAS [P10] (9, 1:3 6:8, 0.07): median": _row(raw07, "median", codas=True),
        "CODAS quick_adcp (7, 1:2 5:6, 0.05): median": _row(q7, "median", codas=True),
        "plain reference (wt_reference.py): mean": reference_calibration(cruise),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--days", type=float, default=30.0, help="cruise length (default 30 days)")
    args = ap.parse_args(argv)
    rows: dict[str, list] = {}
    t0 = time.perf_counter()
    t_wt = 0.0
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        ds, truth = adcpkit.simulate.cruise("p10", seed=seed, duration_days=args.days)
        c = corrected(ds, truth)
        t1 = time.perf_counter()
        res = estimators(c)
        t_wt += time.perf_counter() - t1
        A, P = truth.attrs["amplitude"], truth.attrs["phase_deg"]
        for name, (a, sa, p, sp, n, N) in res.items():
            rows.setdefault(name, []).append((a - A, sa, p - P, sp, n, N))
    print(f"# {args.seeds} seeds x {args.days:g}-day p10 cruises; truth A 0.9922, phi+beta 2.484 deg; "
          f"total {time.perf_counter() - t0:.0f} s, water track {t_wt:.1f} s")
    head = (f"{'estimator':46s} {'bias A':>8s} {'RMSE A':>8s} {'mean SE A':>9s} "
            f"{'bias φ':>7s} {'RMSE φ':>7s} {'mean SE φ':>9s} {'n of N':>11s}")
    print(head)
    print("-" * len(head))
    for name, vals in rows.items():
        v = np.array(vals, dtype=float)
        ba, rmse_a = v[:, 0].mean(), np.sqrt(np.mean(v[:, 0] ** 2))
        bp, rmse_p = v[:, 2].mean(), np.sqrt(np.mean(v[:, 2] ** 2))
        se_a = np.nanmean(v[:, 1]) if np.isfinite(v[:, 1]).any() else np.nan
        se_p = np.nanmean(v[:, 3]) if np.isfinite(v[:, 3]).any() else np.nan
        print(f"{name:46s} {ba:+8.5f} {rmse_a:8.5f} {se_a:9.5f} {bp:+7.3f} {rmse_p:7.3f} {se_p:9.3f} "
              f"{v[:, 4].mean():5.0f} of {v[:, 5].mean():3.0f}")


if __name__ == "__main__":
    main()
