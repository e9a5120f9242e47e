"""What the ping editing's fill fix changed (issue 18 §1): water-track A and φ of raw cruises
averaged with the fixed spike test and with the pre-fix one, in SE units.

    python benchmarks/mc_ping_fill.py [--seeds 8] [--days 1.5] [--preset-kind stations|default]
                                      [--old-simulator]

Per seed: :func:`adcpkit.simulate.raw.write_raw_pings` (``modern``; with ``stations`` a
station-rich meridional cruise, legs of 15-25 km and 0.5-1 h stations, 48 bins, 3-s pings, no
attitude gaps), :func:`adcpkit.average_pings` twice (the package's spike test, and the pre-fix
one kept below: ``np.where(acc, U, np.nan)``, whose rejected bins have a north part of 0), then
:func:`adcpkit.calibrate`. Prints per seed the water-track A and φ errors against the truth in
units of the water-track SE, the difference old − fixed, and the rejected shares; then the mean
and its SE over the seeds, and the worst seed. ``--old-simulator`` writes the pings without the
faults added in issue 18 (``dropout_fraction=0, burst_ping_fraction=0, range_jitter=0``), the
simulator the raw-mode tests ran on before. About 40 s per seed (two averagings of 1.5 days).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STATIONS = dict(ping_interval_s=3.0, n_bins=48, leg_km=(15.0, 25.0), station_hours=(0.5, 1.0),
                turn_probability=0.0, short_gaps_per_day=0.0)
OLD_SIMULATOR = dict(dropout_fraction=0.0, burst_ping_fraction=0.0, range_jitter=0.0)


def old_flag_spikes(U, code, g, pos, ne, m, edit):
    """The spike test before issue 18: the fill ``np.where(acc, U, np.nan)`` (nan + 0j)."""
    from adcpkit.stages.pings.accumulate import group_median
    from adcpkit.stages.pings.editing import edit_code

    nc = U.shape[1]
    acc = code == 0
    r0, r1 = edit.reference_bins
    ref = slice(r0 - 1, min(r1, nc))
    Ua = np.where(acc, U, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        uref = np.nanmean(Ua[:, ref].real, axis=1) + 1j * np.nanmean(Ua[:, ref].imag, axis=1)
        dev = Ua - uref[:, None]
        med_r = group_median(dev.real, g, pos, ne, m)
        med_i = group_median(dev.imag, g, pos, ne, m)
    d = np.abs(dev - (med_r[g] + 1j * med_i[g]))
    code = code.copy()
    code[acc & (d > edit.spike_max)] = edit_code("spike")
    return code


def one_seed(seed: int, days: float, kw: dict) -> dict:
    import adcpkit
    from adcpkit.simulate.raw import write_raw_pings
    from adcpkit.stages.pings import accumulate, average_pings

    fixed = accumulate.flag_spikes
    out = {}
    with tempfile.TemporaryDirectory(prefix="mc_fill_") as d:
        files, truth = write_raw_pings(d, "modern", seed, duration_days=days, pings_per_file=20000, **kw)
        paths = files["enr"] + files["n1r"] + files["n2r"]
        for name, fn in (("fixed", fixed), ("old", old_flag_spikes)):
            accumulate.flag_spikes = fn
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    ds = average_pings(*paths, progress=False)
                    res = adcpkit.calibrate(ds)
            finally:
                accumulate.flag_spikes = fixed
            tot = float(ds["n_pings"].sum()) * ds.sizes["depth_cell"]
            rejected_ref = 1.0 - float(ds["pg"].isel(depth_cell=slice(1, 20)).mean()) / 100.0  # bins 2-20
            wt = res.watertrack
            out[name] = dict(A=wt.amplitude, phi=wt.phase_deg, se_A=wt.amplitude_se, se_phi=wt.phase_se_deg,
                             n=wt.n_used, spike=float(ds["n_rejected_spike"].sum()) / tot,
                             rejected=1.0 - float(ds["n_accepted"].sum()) / tot, ref_rejected=rejected_ref)
    out["truth"] = dict(A=truth.attrs["amplitude"], phi=truth.attrs["phase_deg"])
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--days", type=float, default=1.5)
    p.add_argument("--preset-kind", choices=("stations", "default"), default="stations")
    p.add_argument("--old-simulator", action="store_true")
    args = p.parse_args(argv)
    kw = dict(STATIONS) if args.preset_kind == "stations" else {}
    if args.old_simulator:
        kw.update(OLD_SIMULATOR)
    print(f"modern, {args.days} d, {args.preset_kind}{' (old simulator)' if args.old_simulator else ''}: {kw}")
    print(f"{'seed':>4} {'n':>3} {'A fixed':>8} {'A old':>8} {'dA':>7} {'phi fix':>8} {'phi old':>8} {'dphi':>7} "
          f"{'spike fix':>9} {'spike old':>9} {'rejected':>8} {'ref rej':>7}   (errors and differences in SE)")
    rows = []
    t0 = time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        r = one_seed(seed, args.days, kw)
        f, o, t = r["fixed"], r["old"], r["truth"]
        row = dict(eA_fix=(f["A"] - t["A"]) / f["se_A"], eA_old=(o["A"] - t["A"]) / f["se_A"],
                   dA=(o["A"] - f["A"]) / f["se_A"], ep_fix=(f["phi"] - t["phi"]) / f["se_phi"],
                   ep_old=(o["phi"] - t["phi"]) / f["se_phi"], dphi=(o["phi"] - f["phi"]) / f["se_phi"],
                   dA_abs=o["A"] - f["A"])
        rows.append(row)
        print(f"{seed:4d} {f['n']:3d} {row['eA_fix']:+8.2f} {row['eA_old']:+8.2f} {row['dA']:+7.2f} {row['ep_fix']:+8.2f} "
              f"{row['ep_old']:+8.2f} {row['dphi']:+7.2f} {f['spike']:9.2%} {o['spike']:9.2%} {f['rejected']:8.2%} "
              f"{f['ref_rejected']:7.2%}",
              flush=True)
    print(f"{time.perf_counter() - t0:.0f} s")
    n = len(rows)
    for key, label in (("eA_fix", "A error, fixed"), ("eA_old", "A error, old fill"), ("dA", "A old - fixed"),
                       ("ep_fix", "phi error, fixed"), ("ep_old", "phi error, old fill"), ("dphi", "phi old - fixed")):
        x = np.array([r[key] for r in rows])
        worst = x[np.argmax(np.abs(x))]
        print(f"{label:22s} mean {x.mean():+.2f} SE (± {x.std(ddof=1) / np.sqrt(n) if n > 1 else np.nan:.2f} over seeds), "
              f"rms {np.sqrt(np.mean(x ** 2)):.2f}, worst {worst:+.2f}")
    dA = np.array([r["dA_abs"] for r in rows])
    print(f"A old - fixed, absolute: mean {dA.mean():+.5f}, min {dA.min():+.5f}, max {dA.max():+.5f}")


if __name__ == "__main__":
    main()
